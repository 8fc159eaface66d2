"""Firmware export: schema, register ranges, IDs, drive direction."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from headdesign.servo.firmware import ExportError, build_firmware_config, count_to_joint, joint_to_count, validate_firmware


@pytest.fixture(scope="module")
def tuning(root, tmp_path_factory):
    from headdesign.cli import main

    d = tmp_path_factory.mktemp("tune")
    out = d / "tune.json"
    assert main(["tune", str(root / "studies/pid.toml"), "--json", str(out), "--figure-dir", str(d), "-q"]) == 0
    return out


def test_export_validates_and_carries_everything(tuning, bbcpd):
    doc = build_firmware_config(json.loads(tuning.read_text()), bbcpd, tuning)
    validate_firmware(doc)
    by = {s["joint"]: s for s in doc["servos"]}
    assert {s["id"] for s in doc["servos"]} == {1, 2, 3}
    assert by["right_pan"]["drive_direction"] == -1 and by["left_pan"]["drive_direction"] == 1
    for s in doc["servos"]:
        lo, hi = s["angle_limits_rad"]
        r = s["registers"]
        assert r["min_angle_limit"] < 8192 < r["max_angle_limit"]
        assert s["zero_offset_rad"] == 0.0 and r["position_offset"] == 0
        assert s["torque_limit_Nm"] > 0 and s["max_speed_rad_s"] > 0


def test_angle_counts_round_trip(servo_params):
    for d in (1, -1):
        for a in (-1.0, 0.0, 0.7):
            assert count_to_joint(joint_to_count(a, servo_params, d), servo_params, d) == pytest.approx(a, abs=servo_params.resolution_rad)


@pytest.fixture(scope="module")
def servo_params(root):
    from headdesign.servo import load_servo_model

    return load_servo_model(root / "studies/servos/ht_s_4315.toml").parameters


def test_out_of_range_gain_is_bad_input(tuning, bbcpd):
    t = json.loads(tuning.read_text())
    t["servos"]["tilt"]["Kp"] = 1e6
    with pytest.raises(ExportError) as info:
        build_firmware_config(t, bbcpd, tuning)
    assert info.value.field == "servos.tilt.p_gain"


@pytest.mark.parametrize("ids, field", [({"left_pan": 1, "tilt": 1, "right_pan": 3}, "ids.tilt"),
                                        ({"left_pan": 1, "tilt": 254, "right_pan": 3}, "ids.tilt"),
                                        ({"left_pan": 1, "tilt": 2}, "ids.right_pan")])
def test_bad_ids(tuning, bbcpd, ids, field):
    with pytest.raises(ExportError) as info:
        build_firmware_config(json.loads(tuning.read_text()), bbcpd, tuning, ids=ids)
    assert info.value.field == field


def test_wrong_design(tuning, low_cog):
    with pytest.raises(ExportError, match="for design 'bbcpd'"):
        build_firmware_config(json.loads(tuning.read_text()), low_cog, tuning)


def test_export_cli(tuning, root, tmp_path, capsys):
    from headdesign.cli import main

    out = tmp_path / "fw.json"
    assert main(["export", str(tuning), "--design", str(root / "studies/designs/bbcpd.toml"), "-o", str(out), "-q"]) == 0
    validate_firmware(json.loads(out.read_text()))
    bad = tmp_path / "bad.json"
    assert main(["export", str(tuning), "--design", str(root / "studies/designs/bbcpd.toml"), "-o", str(bad), "--ids", "tilt=x"]) == 2
    assert not bad.exists()
    assert main(["export", str(tuning), "--design", str(root / "studies/designs/bbcpd.toml"), "--port", "/dev/nope"]) == 2
    assert "cannot open" in capsys.readouterr().err


def test_the_json_schemas_hold_the_gains_and_limits_to_the_inputs_ranges(tmp_path):
    """A tuning file is foreign input too: a finite but absurd gain (1e300) or load is refused by
    its one validator, naming the field, with the same bounds as a study's (headdesign._ranges);
    so is a firmware file's."""
    import json
    import math

    from headdesign import _ranges as R
    from headdesign.servo.firmware import ExportError, load_schema, load_tuning

    tuning, firmware = load_schema("tuning"), load_schema("firmware")
    assert tuning["$defs"]["gain"]["maximum"] == R.GAIN.hi
    spec = tuning["$defs"]["servo"]["properties"]["spec"]["properties"]
    assert spec["band_rad"]["maximum"] == pytest.approx(math.radians(R.BAND_DEG.hi))
    assert spec["amplitude_rad"]["maximum"] == pytest.approx(math.radians(R.STEP_AMPLITUDE_DEG.hi))
    assert spec["duration_s"]["maximum"] == R.STEP_TIME_S.hi
    servo = firmware["properties"]["servos"]["items"]["properties"]
    assert servo["max_speed_rad_s"]["maximum"] == R.SPEED_RAD_S.hi
    assert servo["torque_limit_Nm"]["maximum"] == R.TORQUE_NM.hi
    assert servo["max_acceleration_rad_s2"]["maximum"] == pytest.approx(math.radians(R.ACCEL_DEG_S2.hi))

    from conftest import STUDIES

    good = json.loads((STUDIES / "gains" / "bbcpd_tuning.json").read_text())
    for path, value in ((("servos", "tilt", "Kp"), 1e300), (("servos", "tilt", "firmware", "Kd"), 1e300),
                        (("servos", "left_pan", "load", "inertia_kgm2"), 1e12)):
        doc = json.loads(json.dumps(good))
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
        f = tmp_path / "t.json"
        f.write_text(json.dumps(doc))
        with pytest.raises(ExportError) as e:
            load_tuning(f)
        assert e.value.field == ".".join(path), (e.value.field, path)


def _copy_servos(root, tmp_path, old=None, new=None):
    """studies/servos in a folder of its own, the register map with one edit."""
    import shutil

    d = tmp_path / "servos"
    shutil.copytree(root / "studies/servos", d)
    if old is not None:
        m = d / "registers_sms_sts.toml"
        text = m.read_text()
        assert old in text
        m.write_text(text.replace(old, new, 1))
    return d


def test_a_read_only_gain_register_is_not_written(root, tmp_path, bbcpd):
    """Outside testing: a map whose ``registers.p_gain.access`` is ``"r"`` was taken and the
    export wrote p_gain anyway; the build refuses, naming the map and the field."""
    from headdesign.servo import load_tuning

    block = '[registers.p_gain]\naddress = 96\nsize = 2\narea = "eeprom"\naccess = "rw"'
    d = _copy_servos(root, tmp_path, block, block.replace('"rw"', '"r"'))
    tf = root / "studies/gains/bbcpd_tuning.json"
    t = load_tuning(tf)
    for s in t["servos"].values():
        s["servo_model"] = str(d / "ht_s_4315.toml")
    with pytest.raises(ExportError) as info:
        build_firmware_config(t, bbcpd, tf)
    assert info.value.field == "registers.p_gain.access" and Path(info.value.file).name == "registers_sms_sts.toml"


@pytest.mark.parametrize("gain, value", [("Kp", 5.0), ("Ki", 1.0), ("Kd", 0.9)])
def test_firmware_gains_that_contradict_the_si_gains_are_refused(root, bbcpd, gain, value):
    """Outside testing: the tuning's ``firmware`` gains were copied unchecked, so a firmware
    file's ``gains_firmware`` could contradict its registers (firmware Kp 5 beside a p_gain
    register of 12856). The firmware gains must be the SI gains in the model's firmware
    units, to the register's rounding; the shipped tuning passes."""
    from headdesign.servo import load_tuning

    tf = root / "studies/gains/bbcpd_tuning.json"
    doc = build_firmware_config(load_tuning(tf), bbcpd, tf)  # the shipped tuning passes
    for s in doc["servos"]:
        assert round(s["gains_firmware"]["Kp"] * 100) == s["registers"]["p_gain"]
        assert round(s["gains_firmware"]["Ki"] * 100) == s["registers"]["i_gain"]
        assert round(s["gains_firmware"]["Kd"] * 100) == s["registers"]["d_gain"]
    t = load_tuning(tf)
    t["servos"]["tilt"]["firmware"][gain] = value
    with pytest.raises(ExportError) as info:
        build_firmware_config(t, bbcpd, tf)
    assert info.value.field == f"servos.tilt.firmware.{gain}"
    t = load_tuning(tf)  # within half a register count: the same register, taken
    t["servos"]["tilt"]["firmware"]["Kp"] += 0.004
    build_firmware_config(t, bbcpd, tf)


def test_an_exported_zero_offset_makes_the_servo_count_from_the_joints_true_zero(root, bbcpd):
    """The shipped gains exported with Sec. 4.2's zeros (the joint stands at the reported angle
    plus the zero), written to emulated servos: each then reports the joint's true angle —
    its shaft's angle in the joint's sense plus the zero — for a servo mounted either way
    round, and a goal of 0 puts the joint at 0. Truth: the emulator's shaft."""
    import math

    from headdesign.servo import Bus, EmulatedServo, Emulator, PtyServer, ServoLoad, load_register_map, load_servo_model
    from headdesign.servo.bus import write_configuration
    from headdesign.servo.firmware import load_tuning

    tuning_file = root / "studies" / "gains" / "bbcpd_tuning.json"
    zeros = {"tilt": math.radians(3.7), "left_pan": math.radians(-12.4), "right_pan": math.radians(8.9)}
    doc = build_firmware_config(load_tuning(tuning_file), bbcpd, tuning_file, zero_offsets_rad=zeros)
    model = load_servo_model(root / "studies" / "servos" / "ht_s_4315.toml")
    rmap = load_register_map(model.register_map)
    res = model.parameters.resolution_rad
    servos = {s["joint"]: EmulatedServo(s["id"], rmap, model, ServoLoad(s["joint"], 0.02, 0.0, 0.0)) for s in doc["servos"]}
    with PtyServer(Emulator(list(servos.values()))) as srv, Bus(srv.path, rmap) as bus:
        for s in doc["servos"]:
            assert write_configuration(bus, s).status == "configured"
        for s in doc["servos"]:
            j, d = s["joint"], s["drive_direction"]
            theta = 0.31 * d  # the shaft, turned by hand
            servos[j].place(theta)
            reported = count_to_joint(bus.read(s["id"], "present_position"), model.parameters, d)
            assert reported == pytest.approx(d * theta + zeros[j], abs=res)
            # a goal of 0: the firmware's loop aims the shaft where the joint stands at 0 (d·θ + zero = 0)
            bus.write(s["id"], "goal_position", joint_to_count(0.0, model.parameters, d))
            aim = count_to_joint(servos[j].peek("goal_position") + servos[j].peek("position_offset"), model.parameters)
            assert aim == pytest.approx(-d * zeros[j], abs=res)
