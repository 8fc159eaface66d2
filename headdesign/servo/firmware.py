"""Firmware configuration export: everything each servo needs, per bus ID, in one checked file.

Built from a tuning result (``headdesign tune --json``), the design (joint limits, drive
directions: a catalogue design's from its assembly, a URDF design's from its file) and each servo's model file (speed, acceleration and torque limits, firmware gain
units, register map). Every register value is range-checked against the map before anything is
written; the file is validated against ``headdesign/schemas/firmware.schema.json``.

Positions: the encoder's mid-range count is the joint's zero; a servo mounted reversed
(``drive_direction = -1``, the BBCPD's upside-down right pan servo) counts the other way. The
zero-position calibration of Sec. 4.2 finds each servo's zero offset (the joint stands at the
angle the servo reports plus it: ``zero_offset_rad``); the ``position_offset`` register holds
it as the STS firmware uses it (:func:`offset_count`): subtracted from the encoder's count in
every position the servo reports and added to every goal, so that the servo counts from the
joint's true zero. The angle limits are in that corrected count: the joint's limits as they are.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

from .._io import read_json, relative_to_file
from ..errors import InputError
from .model_file import load_servo_model
from .bus import READ_ONLY_IN_CONFIG
from .protocol import load_register_map

FORMAT = "headdesign-firmware"
SCHEMA_VERSION = 1
DEFAULT_IDS = {"left_pan": 1, "tilt": 2, "right_pan": 3}
"""Bus IDs by joint: left, upper, right, the order the paper names the servos (Sec. 6.2.2)."""
EXPORT_REGISTERS = ("id", "baud_rate", "p_gain", "i_gain", "d_gain", "min_angle_limit", "max_angle_limit", "position_offset",
                    "max_torque", "torque_limit")
"""The registers of every servo's configuration, the complete set an export writes (``id`` and
``baud_rate`` checked, not written: ``bus.READ_ONLY_IN_CONFIG``). A journal holds exactly these
(:func:`~headdesign.servo.journal.check_journal`)."""
GAIN_REGISTERS = {"Kp": "p_gain", "Ki": "i_gain", "Kd": "d_gain"}


class ExportError(InputError):
    """A configuration cannot be built: out-of-range values, bad IDs, an inconsistent tuning."""


def load_schema(name: str = "firmware") -> dict:
    """The JSON Schema of the firmware file (or of the ``tuning`` file)."""
    return json.loads(resources.files("headdesign").joinpath(f"schemas/{name}.schema.json").read_text(encoding="utf-8"))


def validate_schema(doc, file, name: str, error: type[InputError] = None) -> None:
    """Raise ``error`` (default :class:`ExportError`) naming the file and the deepest field
    unless ``doc`` validates against ``headdesign/schemas/<name>.schema.json``."""
    import jsonschema

    schema = load_schema(name)
    errors = sorted(jsonschema.validators.validator_for(schema)(schema).iter_errors(doc), key=lambda e: (len(e.absolute_path), list(map(str, e.absolute_path))))
    if errors:
        e = errors[-1]  # the deepest: it names the field
        path = [str(p) for p in e.absolute_path]
        if e.validator == "required" and isinstance(e.instance, dict):  # name the missing field itself
            missing = next(k for k in e.validator_value if k not in e.instance)
            raise (error or ExportError)(file, ".".join([*path, missing]), f"missing (the {name} schema requires it)")
        raise (error or ExportError)(file, ".".join(path) or "(root)", f"does not match the {name} schema: {e.message}")


_validate = validate_schema


def validate_firmware(doc: dict, file=None) -> None:
    """Raise :class:`ExportError` unless ``doc`` validates against the firmware schema."""
    _validate(doc, file, "firmware")


def load_tuning(path) -> dict:
    """Read a tuning result (``headdesign tune --json``) and validate the whole document against
    ``headdesign/schemas/tuning.schema.json`` before any of it is used; each servo's
    ``servo_model`` is resolved relative to the file."""
    path = Path(path)
    doc = read_json(path, ExportError)
    _validate(doc, path, "tuning")
    for s in doc["servos"].values():
        s["servo_model"] = str((path.parent / s["servo_model"]).resolve())
    return doc


def check_bus_ids(ids: dict, error) -> None:
    """Bus IDs by joint: integers 0..253 (254 is broadcast), no two the same. ``error(joint,
    reason)`` makes the error to raise, so that a file and a flag each name themselves."""
    seen = {}
    for j, i in ids.items():
        if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i <= 253:
            raise error(j, f"bus IDs are 0..253 (254 is broadcast), got {i!r}")
        if i in seen:
            raise error(j, f"ID {i} is also {seen[i]}'s")
        seen[i] = j


def encoder_center(params) -> int:
    """The encoder count of the servo's own zero: mid-range (8192 of 16384)."""
    return int(params.encoder_counts) // 2


def joint_to_count(angle_rad: float, params, direction: int = 1) -> int:
    """Encoder count of a joint angle: centre + direction·angle/count."""
    return encoder_center(params) + direction * int(round(angle_rad / params.resolution_rad))


def count_to_joint(count: int, params, direction: int = 1) -> float:
    """Inverse of :func:`joint_to_count`, in rad."""
    return direction * (count - encoder_center(params)) * params.resolution_rad


def offset_count(zero_rad: float, params, direction: int = 1, present: int = 0) -> int:
    """The ``position_offset`` register (counts) that makes a servo count from its joint's true
    zero: the joint stands at the angle the servo reports plus ``zero_rad`` (Sec. 4.2's zero
    offset, measured while the register held ``present``). The firmware subtracts the register
    from the encoder's count, so a reading that is ``zero_rad`` short asks for ``direction ·
    zero / count`` fewer."""
    return int(present) - direction * int(round(zero_rad / params.resolution_rad))


def _check_firmware_gains(fw: dict, t: dict, model, rmap, registers: dict, tuning_file, field: str) -> None:
    """The tuning's ``firmware`` gains are its SI gains in the model's firmware units, to the
    gain register's rounding (half a register count): the firmware file carries both, and
    its registers are the SI gains'."""
    units = {"Kp": model.firmware.kp_unit, "Ki": model.firmware.ki_unit, "Kd": model.firmware.kd_unit}
    for k, name in GAIN_REGISTERS.items():
        reg = rmap.registers[name]
        count = units[k] / reg.scale  # register counts per firmware unit
        si_fw = float(t[k]) / units[k]
        if not math.isfinite(fw[k]) or abs(fw[k] - si_fw) * count > 0.5 + 1e-9:
            raise ExportError(tuning_file, f"{field}.firmware.{k}",
                              f"{fw[k]!r} is not the SI {k} {float(t[k])!r} in the {model.model} model's firmware units "
                              f"({si_fw:.6g}, register {registers[name]})")


def build_firmware_config(tuning: dict, design, tuning_file=None, ids: dict | None = None, baud_rate: int = 1_000_000,
                          zero_offsets_rad: dict | None = None) -> dict:
    """The firmware configuration of every servo of ``design`` from a tuning result.
    ``zero_offsets_rad``: ``{joint: zero}``, Sec. 4.2's zero offsets (rad; the joint stands at
    the servo's reported angle plus it), written to ``position_offset`` (:func:`offset_count`).

    Raises:
        ExportError: naming the tuning file and the servo/field for anything out of range.
    """
    ids = dict(DEFAULT_IDS if ids is None else ids)
    zero = dict(zero_offsets_rad or {})
    if tuning.get("design") != design.name:
        raise ExportError(tuning_file, "design", f"the tuning is for design {tuning.get('design')!r}, not {design.name!r}")
    servos_in = tuning.get("servos")
    if not isinstance(servos_in, dict) or not servos_in:
        raise ExportError(tuning_file, "servos", "no servos in the tuning file")
    check_bus_ids(ids, lambda j, reason: ExportError(tuning_file, f"ids.{j}", reason))
    out = []
    for joint in (j for j in ("left_pan", "tilt", "right_pan") if j in design.roles):
        if joint not in servos_in:
            raise ExportError(tuning_file, f"servos.{joint}", "missing from the tuning file")
        if joint not in ids:
            raise ExportError(tuning_file, f"ids.{joint}", "no bus ID for this servo")
        t = servos_in[joint]
        field = f"servos.{joint}"
        if "servo_model" not in t:
            raise ExportError(tuning_file, f"{field}.servo_model", "missing: the tuning file must name the servo model")
        model_path = Path(t["servo_model"])
        if not model_path.is_absolute() and tuning_file is not None:  # a path inside a file is relative to that file
            model_path = Path(tuning_file).parent / model_path
        if not model_path.is_file():
            raise ExportError(tuning_file, f"{field}.servo_model", f"{t['servo_model']}: file not found (relative to the tuning file)")
        model = load_servo_model(model_path)
        if model.register_map is None:
            raise ExportError(model.path, "register_map", "the servo model names no register map file")
        rmap = load_register_map(model.register_map)
        js = design.joints[joint]
        direction = design.drive_direction(joint)
        p = model.parameters
        pos_reg = rmap.registers.get("present_position")
        if pos_reg is not None and abs(pos_reg.scale - p.resolution_rad) > 1e-12 * p.resolution_rad:
            raise ExportError(rmap.path, "registers.present_position.scale",
                              f"{pos_reg.scale} rad per count, but the {model.model} model has {p.resolution_rad} ({p.encoder_counts} counts)")
        try:
            fw = {k: float(t["firmware"][k]) for k in ("Kp", "Ki", "Kd")}
        except (KeyError, TypeError, ValueError):
            raise ExportError(tuning_file, f"{field}.firmware", "needs numeric Kp, Ki, Kd") from None
        offset = float(zero.get(joint, 0.0))
        lo_raw = joint_to_count(js.lower_rad, p, direction)  # in the count the offset corrects
        hi_raw = joint_to_count(js.upper_rad, p, direction)
        lo_raw, hi_raw = min(lo_raw, hi_raw), max(lo_raw, hi_raw)
        load_J = t.get("load", {}).get("inertia_kgm2")
        accel = p.max_torque_Nm / (float(load_J) + p.armature_kgm2) if load_J else None
        values = {  # exactly EXPORT_REGISTERS
            "id": ids[joint],
            "baud_rate": baud_rate,
            # gain registers count in SI (duty/rad ... per count, see the map)
            "p_gain": float(t["Kp"]),
            "i_gain": float(t["Ki"]),
            "d_gain": float(t["Kd"]),
            "min_angle_limit": lo_raw,
            "max_angle_limit": hi_raw,
            "position_offset": offset_count(offset, p, direction),
            "max_torque": p.max_torque_Nm / p.stall_torque_Nm,
            "torque_limit": p.max_torque_Nm / p.stall_torque_Nm,
        }
        assert tuple(values) == EXPORT_REGISTERS
        registers = {}
        for name, v in values.items():
            reg = rmap.registers.get(name)
            if reg is None:
                raise ExportError(rmap.path, f"registers.{name}", f"the {rmap.family} map has no {name} register, which the export needs")
            if not reg.writable and name not in READ_ONLY_IN_CONFIG:
                raise ExportError(rmap.path, f"registers.{name}.access",
                                  f"{reg.access!r}: read-only in the map, but the export writes {name}")
            try:
                raw = int(v) if name in ("id", "min_angle_limit", "max_angle_limit", "position_offset") else (
                    rmap.encode_baud(v) if name == "baud_rate" else reg.to_raw(v))
                if not reg.min <= raw <= reg.max:
                    raise ValueError(f"register {name} holds {reg.min}..{reg.max}, got {raw}")
            except ValueError as e:
                raise ExportError(tuning_file, f"{field}.{name}", str(e)) from None
            registers[name] = raw
        _check_firmware_gains(fw, t, model, rmap, registers, tuning_file, field)
        out.append({
            "joint": joint,
            "id": ids[joint],
            "model": model.model,
            "servo_model_file": str(Path(model.path).resolve()),
            "drive_direction": direction,
            "gains_firmware": fw,
            "gains_si": {k: float(t[k]) for k in ("Kp", "Ki", "Kd")},
            "zero_offset_rad": offset,
            "angle_limits_rad": [js.lower_rad, js.upper_rad],
            "max_speed_rad_s": p.no_load_speed_rad_s,
            "max_acceleration_rad_s2": accel,
            "torque_limit_Nm": p.max_torque_Nm,
            "registers": registers,
        })
    doc = {
        "schema_version": SCHEMA_VERSION,
        "format": FORMAT,
        "design": design.name,
        "tuning_file": str(Path(tuning_file).resolve()) if tuning_file else None,
        "units": "SI (rad, rad/s, rad/s^2, N·m); gains_firmware in the servo model's firmware units; registers raw",
        "bus": {"baud_rate": baud_rate, "register_map": str(Path(rmap.path).resolve()), "family": rmap.family},
        "servos": out,
    }
    validate_firmware(doc, tuning_file)
    return doc


def load_firmware(path) -> dict:
    """Read and validate a firmware file; its paths (relative to it) resolved."""
    path = Path(path)
    doc = read_json(path, ExportError)
    validate_firmware(doc, path)
    return _rebase(doc, lambda p: str((path.parent / p).resolve()))


def firmware_file_doc(doc: dict, path) -> dict:
    """The firmware document as written at ``path``: every path in it relative to the file."""
    return _rebase(doc, lambda p: relative_to_file(p, path))


def _rebase(doc: dict, move) -> dict:
    import copy

    out = copy.deepcopy(doc)
    if out.get("tuning_file"):
        out["tuning_file"] = move(out["tuning_file"])
    out["bus"]["register_map"] = move(out["bus"]["register_map"])
    for s in out["servos"]:
        s["servo_model_file"] = move(s["servo_model_file"])
    return out


def shipped_gains(path) -> dict:
    """The gains a team ships, from a tuning result (``headdesign tune --json``) or a firmware
    file (``headdesign export -o``): ``{joint: (Gains, StepSpec, servo model path)}``.

    A tuning result carries each servo's spec; a firmware file does not, and its gains are held
    to the paper's (:class:`StepSpec` defaults: a 20 deg step within ±0.022 deg)."""
    from .simulate import Gains
    from .step_metrics import StepSpec

    path = Path(path)
    doc = read_json(path, ExportError)
    out = {}
    if isinstance(doc, dict) and doc.get("format") == FORMAT:
        doc = load_firmware(path)
        for s in doc["servos"]:
            g = s["gains_si"]
            out[s["joint"]] = (Gains(g["Kp"], g["Ki"], g["Kd"]), StepSpec(), Path(s["servo_model_file"]).resolve())
        return out
    doc = load_tuning(path)
    for j, s in doc["servos"].items():
        sp = s.get("spec")
        spec = StepSpec() if sp is None else StepSpec(sp["amplitude_rad"], sp["band_rad"], sp["duration_s"], sp["hold_s"], sp["t_step_s"],
                                                      sp["min_phase_margin_deg"], sp["min_gain_margin_db"], tuple(sp["postures_rad"]))
        out[j] = (Gains(s["Kp"], s["Ki"], s["Kd"]), spec, Path(s["servo_model"]).resolve())
    return out

