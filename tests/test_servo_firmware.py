"""Firmware export: schema, register ranges, IDs, drive direction."""

from __future__ import annotations

import json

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
