"""Servo model files (TOML): every parameter ``{ value = ..., source = "..." }``, SI.

Paths inside a file (``register_map``) are relative to that file.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from .. import _ranges as R
from .._io import relative_to_file, write_text
from .._toml import Reader, open_versioned
from ..errors import InputError
from .parameters import RATINGS, FirmwareScale, ServoModel, ServoModelError, ServoParameters


PARAMETER_RANGES = {
    "supply_voltage_V": R.SUPPLY_V, "resistance_ohm": R.RESISTANCE_OHM, "torque_constant_Nm_A": R.TORQUE_CONSTANT_NM_A,
    "gear_ratio": R.GEAR_RATIO, "gear_efficiency": R.GEAR_EFFICIENCY, "rotor_inertia_kgm2": R.ROTOR_INERTIA_KGM2,
    "viscous_friction_Nms_rad": R.VISCOUS_NMS_RAD, "coulomb_friction_Nm": R.FRICTION_NM, "static_friction_Nm": R.FRICTION_NM,
    "current_limit_A": R.CURRENT_A, "pwm_deadband": R.DEADBAND, "encoder_counts": R.ENCODER_COUNTS,
    "sample_period_s": R.FIRMWARE_PERIOD_S, "latency_s": R.LATENCY_S,
}
"""The physical range of every ``[parameters]`` value (the README's servo-model table gives
them beside the parameters); an identify study's ``truth.value`` is held to them too."""
RATING_RANGES = {"rated_torque_Nm": R.TORQUE_NM, "continuous_torque_Nm": R.TORQUE_NM, "rated_speed_rad_s": R.SPEED_RAD_S}
FIRMWARE_RANGES = {"kp_unit": R.GAIN_UNIT, "ki_unit": R.GAIN_UNIT, "kd_unit": R.GAIN_UNIT, "register_scale": R.REGISTER_SCALE}


def load_servo_model(path: str | Path) -> ServoModel:
    """Load a servo model TOML; every parameter is ``{value = ..., source = "..."}``."""
    path = Path(path)
    doc, r = open_versioned(path, ServoModelError, {"model", "parameters", "firmware", "provenance", "register_map", "ratings"})
    pt = r.table("parameters")
    names = [f.name for f in fields(ServoParameters)]
    Reader(path, pt, "parameters.", ServoModelError).allow(set(names))
    values, sources = {}, {}
    for n in names:
        if n not in pt:
            raise ServoModelError(path, f"parameters.{n}", "missing")
        entry = pt[n]
        if not isinstance(entry, dict):
            raise ServoModelError(path, f"parameters.{n}", "must be { value = ..., source = \"...\" }")
        er = Reader(path, entry, f"parameters.{n}.", ServoModelError)
        er.allow({"value", "source", "std"})
        values[n] = er.int("value", within=R.ENCODER_COUNTS) if n == "encoder_counts" else er.float("value", within=PARAMETER_RANGES[n])
        if "std" in entry:  # a standard deviation in the parameter's unit
            er.float("std", within=R.Range(0.0, PARAMETER_RANGES[n].hi, PARAMETER_RANGES[n].unit))
        src = er.str("source")
        if not src.strip():
            raise ServoModelError(path, f"parameters.{n}.source", "say where the value comes from")
        sources[n] = src
    try:
        params = ServoParameters(**values)
    except InputError as e:
        raise ServoModelError(path, e.field, e.reason) from None
    ft = Reader(path, r.table("firmware"), "firmware.", ServoModelError)
    ft.allow({"kp_unit", "ki_unit", "kd_unit", "register_bits", "register_scale", "source"})
    scale = {}
    for n in ("kp_unit", "ki_unit", "kd_unit", "register_scale"):
        scale[n] = ft.float(n, 100.0 if n == "register_scale" else Reader._REQUIRED, within=FIRMWARE_RANGES[n])
    bits = ft.int("register_bits", 16)
    if bits not in (8, 16, 32):
        raise ServoModelError(path, "firmware.register_bits", f"gain registers are whole bytes: 8, 16 or 32 bits, got {bits}")
    fw = FirmwareScale(scale["kp_unit"], scale["ki_unit"], scale["kd_unit"], bits, scale["register_scale"], ft.str("source", ""))
    prov = r.table("provenance", default={})
    rmap = r.str("register_map", default=None)
    if rmap is not None:
        rp = (path.parent / rmap).resolve()
        if not rp.is_file():
            raise ServoModelError(path, "register_map", f"register map file {rmap!r} not found (looked for {rp})")
        rmap = str(rp)
    ratings = {}
    rt = Reader(path, r.table("ratings", default={}), "ratings.", ServoModelError)
    rt.allow(set(RATINGS))
    for n in rt.t:
        if not isinstance(rt.t[n], dict):
            raise ServoModelError(path, f"ratings.{n}", "must be { value = ..., source = \"...\" }")
        er = Reader(path, rt.t[n], f"ratings.{n}.", ServoModelError)
        er.allow({"value", "source"})
        v = er.float("value", within=RATING_RANGES[n])
        src = er.str("source")
        if not src.strip():
            raise ServoModelError(path, f"ratings.{n}.source", "say where the value comes from")
        ratings[n] = (v, src)
    return ServoModel(r.str("model"), params, sources, fw, dict(prov), str(path), rmap, ratings)


def save_servo_model(model: ServoModel, path: str | Path) -> Path:
    """Write a servo model TOML (atomically, with tomlkit), with sources and provenance; the
    register map's path is written relative to the new file."""
    return write_text(path, servo_model_text(model, path))


def servo_model_text(model: ServoModel, path: str | Path) -> str:
    """The TOML text of a servo model file to be written at ``path`` (the register map's path
    is relative to it)."""
    import tomlkit

    doc = tomlkit.document()
    doc.add(tomlkit.comment("Servo model written by headdesign. SI units (see headdesign/servo/parameters.py)."))
    doc["schema_version"] = 1
    doc["model"] = model.model
    if model.register_map:
        doc["register_map"] = relative_to_file(model.register_map, path)

    def entry(value, source):
        t = tomlkit.inline_table()
        t.update({"value": value, "source": source})
        return t

    params = tomlkit.table()
    for f in fields(ServoParameters):
        v = getattr(model.parameters, f.name)
        params[f.name] = entry(int(v) if f.name == "encoder_counts" else float(v), model.sources.get(f.name, "unknown"))
    doc["parameters"] = params
    fw = model.firmware
    doc["firmware"] = {"kp_unit": fw.kp_unit, "ki_unit": fw.ki_unit, "kd_unit": fw.kd_unit, "register_bits": fw.register_bits,
                       "register_scale": fw.register_scale, "source": fw.source}
    if model.ratings:
        ratings = tomlkit.table()
        for k, (v, src) in model.ratings.items():
            ratings[k] = entry(float(v), src)
        doc["ratings"] = ratings
    prov = tomlkit.table()
    for k, v in model.provenance.items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            prov[k] = v
        elif isinstance(v, (list, tuple)):
            prov[k] = [str(x) for x in v]
        else:
            prov[k] = str(v)
    doc["provenance"] = prov
    return tomlkit.dumps(doc)
