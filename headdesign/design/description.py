"""The design description: a catalogue, its arrangement (layout, assembly principle) and joint limits.

A :class:`Design` is validated when it is made, geometry included: the layout checks place the
parts (:func:`headdesign.design.assembly.check_layout`). Fits and sweeps vary a design by
dotted paths (:meth:`Design.get`, :meth:`Design.with_values`). SI inside (m, kg, rad).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields, replace
from typing import Any

from .._frozen import freeze_fields
from ..errors import DesignError, InputError
from ._validate import check_finite, check_positive
from .assembly import build_assembly, check_layout
from .components import Catalogue

PRINCIPLES = ("center_symmetric", "low_cog")
"""Assembly principles: the BBCPD's symmetric distribution about the frame centre (Fig. 3-4),
or the classical symmetric low centre of gravity (Fig. 11)."""

JOINTS = ("tilt", "left_pan", "right_pan")
"""Joint names, in the order of the Pinocchio configuration vector."""


@dataclass(frozen=True)
class Layout:
    """Where the components sit (Sec. 3). Lengths in m.

    Attributes:
        pan_offset_m: Each pan axis from the centre of the transmission frame (paper: 64 mm).
        tilt_axis_height_m: Tilt shaft above the bottom of the transmission frame (paper: 180 mm).
        optical_center_height_m: Optical centres above the bottom of the frame; the pose modules
            take up the difference to the stack height within their travel. Defaults to
            ``tilt_axis_height_m``: the tilt shaft passes through both optical centres.
        tilt_axis_above_base_m: Tilt shaft above the top face of the base.
        calibration_distance_m: Calibration rings in front of the tilt axis, along x.
    """

    pan_offset_m: float = 0.064
    tilt_axis_height_m: float = 0.180
    optical_center_height_given_m: float | None = None
    tilt_axis_above_base_m: float = 0.32
    calibration_distance_m: float = 0.25

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                check_positive(f.name.replace("_given", ""), v)

    @property
    def optical_center_height_m(self) -> float:
        """The given optical-centre height, or the tilt shaft's when none is given (so that a
        fit or sweep moving the shaft moves the optical centres with it)."""
        return self.tilt_axis_height_m if self.optical_center_height_given_m is None else self.optical_center_height_given_m


@dataclass(frozen=True)
class JointLimits:
    """Range of one joint, in rad. Effort and velocity limits come from the servo."""

    lower_rad: float
    upper_rad: float

    def __post_init__(self):
        check_finite("range_deg[0]", self.lower_rad)
        check_finite("range_deg[1]", self.upper_rad)
        if not self.lower_rad < self.upper_rad:
            raise DesignError(None, "range_deg", f"lower {math.degrees(self.lower_rad):g} deg must be below upper {math.degrees(self.upper_rad):g} deg")


DEFAULT_JOINT_RANGE_DEG = {"tilt": (-100.0, 100.0), "left_pan": (-60.0, 60.0), "right_pan": (-60.0, 60.0)}


@dataclass(frozen=True)
class Design:
    """A complete head design.

    Attributes:
        name: Short name, also the URDF's robot name and file stem.
        principle: ``center_symmetric`` or ``low_cog``.
        catalogue: The components.
        layout: Where they sit.
        joints: Limits of ``tilt``, ``left_pan``, ``right_pan``.
        description: Free text.
        source_file: The file it was loaded from (for error messages), or None.
    """

    name: str
    principle: str
    catalogue: Catalogue
    layout: Layout
    joints: dict[str, JointLimits]
    description: str = ""
    source_file: str | None = field(default=None, compare=False)

    def __post_init__(self):
        freeze_fields(self)
        if self.principle not in PRINCIPLES:
            raise DesignError(self.source_file, "assembly.principle", f"unknown assembly {self.principle!r}; expected one of {', '.join(PRINCIPLES)}")
        if not self.name or not all(c.isalnum() or c in "_-" for c in self.name):
            raise DesignError(self.source_file, "name", f"{self.name!r} must be non-empty letters, digits, '_' or '-' (it names the URDF file)")
        servo = self.catalogue.servo
        for j in JOINTS:
            if j not in self.joints:
                raise DesignError(self.source_file, f"joints.{j}", "missing")
            lim = self.joints[j]
            if lim.lower_rad < servo.range_rad[0] - 1e-12 or lim.upper_rad > servo.range_rad[1] + 1e-12:
                raise DesignError(
                    self.source_file,
                    f"joints.{j}.range_deg",
                    f"[{math.degrees(lim.lower_rad):g}, {math.degrees(lim.upper_rad):g}] deg exceeds the {servo.model} range "
                    f"[{math.degrees(servo.range_rad[0]):g}, {math.degrees(servo.range_rad[1]):g}] deg",
                )
        # The geometry checks need the placed parts; they live with the assembly.
        check_layout(self)

    @property
    def roles(self) -> tuple[str, ...]:
        """The joints, in :data:`JOINTS` order (every one: a catalogue design has all three)."""
        return JOINTS

    @property
    def calibration_distance_m(self) -> float:
        """The calibration rings in front of the tilt axis, m (``layout.calibration_distance_m``)."""
        return self.layout.calibration_distance_m

    def drive_direction(self, joint: str) -> int:
        """+1 or -1: the servo's turn per positive joint angle, as the assembly mounts it."""
        return build_assembly(self).joint(joint).drive_direction

    # -- parameter access by dotted path (used by fits and sweeps) ---------------------------
    def get(self, path: str) -> float:
        """Value of a numeric field by dotted path, e.g. ``catalogue.camera.mass_kg`` or
        ``catalogue.transmission_frame.com_m[2]``.

        Raises:
            DesignError: naming the path, when it is not a numeric field of the design.
        """
        obj: Any = self
        for part, index in _split_path(path):
            if isinstance(obj, dict):
                if part not in obj:
                    raise DesignError(self.source_file, path, f"no field {part!r} there")
                obj = obj[part]
            elif part.startswith("_") or not hasattr(obj, part):
                raise DesignError(self.source_file, path, f"no field {part!r} there")
            else:
                obj = getattr(obj, part)
            if index is not None:
                if not isinstance(obj, tuple) or index >= len(obj):
                    raise DesignError(self.source_file, path, f"{part} has no element {index}")
                obj = obj[index]
        if isinstance(obj, bool) or not isinstance(obj, (int, float)):
            raise DesignError(self.source_file, path, f"not a numeric field (it holds {obj!r})")
        return float(obj)

    def with_values(self, values: dict[str, float]) -> "Design":
        """A copy with the fields at the given dotted paths replaced (validated again).

        The parts below the design (components, layout, joint limits) are replaced and
        validated path by path; the design itself is made and validated once, with every value
        in. When that fails, the paths are applied one design at a time, as the error has
        always been reported (the first design on the way that fails)."""
        if len(values) > 1:
            try:
                return self._with_values_at_once(values)
            except Exception:  # noqa: BLE001 - replayed one design at a time below, which raises as it always did
                pass
        out = self
        for path, value in values.items():
            out = _set_path(out, list(_split_path(path)), value, path)
        return out

    def _with_values_at_once(self, values: dict[str, float]) -> "Design":
        children: dict[str, Any] = {}
        for path, value in values.items():
            parts = list(_split_path(path))
            name = parts[0][0]
            if name.startswith("_") or name not in {f.name for f in fields(self)}:
                raise DesignError(None, path, "no such field")
            child = children[name] if name in children else getattr(self, name)
            children[name] = _new_child(child, parts, value, path)
        return replace(self, **children)


_PATH_PART = re.compile(r"([A-Za-z_]\w*)(?:\[(\d+)\])?")


def _split_path(path: str) -> list[tuple[str, int | None]]:
    """``a.b[2].c`` -> ``[("a", None), ("b", 2), ("c", None)]``; DesignError when malformed."""
    out = []
    for part in path.split("."):
        m = _PATH_PART.fullmatch(part)
        if m is None:
            raise DesignError(None, path, f"malformed path: {part!r} is not NAME or NAME[INDEX]")
        out.append((m.group(1), int(m.group(2)) if m.group(2) is not None else None))
    return out


def _new_child(child, parts, value, full):
    """``child`` (the field ``parts[0]`` of its owner) with the value at ``parts`` set."""
    index, rest = parts[0][1], parts[1:]
    if rest:
        return _set_path(child, rest, value, full)
    if index is not None:
        seq = list(child)
        seq[index] = float(value)
        return tuple(seq)
    return type(child)(value) if isinstance(child, (int, float)) and not isinstance(child, bool) else value


def _set_path(obj, parts, value, full):
    name = parts[0][0]
    if isinstance(obj, dict):
        if name not in obj:
            raise DesignError(None, full, "no such field")
        child = obj[name]
    else:
        if not hasattr(obj, name):
            raise DesignError(None, full, "no such field")
        child = getattr(obj, name)
    new_child = _new_child(child, parts, value, full)
    if isinstance(obj, dict):
        return {**obj, name: new_child}
    try:
        return replace(obj, **{name: new_child})
    except InputError as e:
        raise DesignError(getattr(obj, "source_file", None), full, e.reason) from None
