"""Placing the catalogue's components: one catalogue, two assembly principles.

Frames (ROS REP-103: x forward along the optical axes, y left, z up, at the initial position):

- ``base``: origin at the centre of the base plate's top face.
- ``transmission_frame`` (the tilt link): origin on the tilt axis, in the frame's mid-plane;
  the ``tilt`` joint turns it about -y, so a positive tilt looks up.
- ``left_camera`` / ``right_camera`` (the pan links): origin at the pan servo's shaft end on
  the pan axis, z along the shaft, pointing away from the servo body. Positive pan turns the
  camera to the left (counter-clockwise seen from above) for both cameras.
- ``*_camera_optical``: at the optical centre, z forward, x right, y down in the image (the
  OpenCV convention) as the camera is physically mounted.

``center_symmetric`` (the BBCPD, Sec. 3 and Fig. 3-4): the left servo stands on the bottom
bar of the transmission frame, the right servo hangs upside down from the top bar, so the two
pan stacks are point-symmetric about the frame centre and their weights cancel about the tilt
axis. The right camera is therefore mounted upside down (its image is rotated by 180 deg) and
the right servo's shaft points down: its drive direction is reversed (``drive_direction``).

``low_cog`` (Fig. 11): both pan stacks stand on the bottom bar, both cameras upright; the
whole load hangs below the tilt shaft when ``tilt_axis_height_m`` exceeds the optical-centre
height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .._frozen import freeze_fields
from ..errors import DesignError
from .inertia import Solid, compose

LINKS = ("base", "transmission_frame", "left_camera", "right_camera")
"""Bodies of the head, parent before child."""

COLORS = {
    "camera": (0.15, 0.15, 0.18, 1.0),
    "servo": (0.10, 0.20, 0.55, 1.0),
    "pose_module": (0.75, 0.55, 0.20, 1.0),
    "transmission_frame": (0.70, 0.72, 0.75, 1.0),
    "braced_frame": (0.55, 0.57, 0.60, 1.0),
    "calibration_object": (0.85, 0.15, 0.15, 1.0),
    "base": (0.35, 0.35, 0.38, 1.0),
}


def stack_reaches(design) -> dict[str, float]:
    """Distance along each pan link's z from the servo's shaft end to the optical centre, m.

    Left: the servo stands on the bottom bar. Right: likewise in ``low_cog``; in
    ``center_symmetric`` it hangs from the top bar, its optical centre at the same height."""
    lay, frame, s_z = design.layout, design.catalogue.transmission_frame, design.catalogue.servo.size_m[2]
    left = lay.optical_center_height_m - s_z
    right = frame.inner_height_m - s_z - lay.optical_center_height_m if design.principle == "center_symmetric" else left
    return {"left": left, "right": right}


def _rx(angle: float) -> np.ndarray:
    return pin.utils.rotate("x", angle)


@dataclass(frozen=True)
class Part:
    """One component placed in a link.

    Attributes:
        name: Unique part name, e.g. ``left_pan_servo``.
        component: Catalogue key of the component.
        link: The link it is rigidly fixed to.
        placement: Pose of the component's frame (its box centre) in the link frame.
        solids: Its mass, as solids expressed in the link frame.
    """

    name: str
    component: str
    link: str
    placement: pin.SE3
    solids: tuple[Solid, ...]

    def __post_init__(self):
        freeze_fields(self)

    @property
    def inertia(self) -> pin.Inertia:
        """Spatial inertia in the link frame."""
        return compose(self.solids)

    @property
    def mass_kg(self) -> float:
        return float(sum(s.mass_kg for s in self.solids))


@dataclass(frozen=True)
class JointSpec:
    """A revolute joint: placement of the child frame in the parent at q = 0, and its axis."""

    name: str
    parent: str
    child: str
    origin: pin.SE3
    axis: np.ndarray
    lower_rad: float
    upper_rad: float
    effort_Nm: float
    velocity_rad_s: float
    drive_direction: int = 1
    """+1 when a positive joint angle is a positive rotation of the servo about its own shaft
    (the shaft points along the servo's +z), -1 when the servo is mounted reversed."""

    def __post_init__(self):
        freeze_fields(self)


@dataclass(frozen=True)
class Assembly:
    """The placed parts, the joints and the optical frames of a design."""

    parts: tuple[Part, ...]
    joints: tuple[JointSpec, ...]
    optical_frames: dict[str, tuple[str, pin.SE3]] = field(default_factory=dict)

    def __post_init__(self):
        freeze_fields(self)

    def link_parts(self, link: str) -> list[Part]:
        return [p for p in self.parts if p.link == link]

    def link_inertia(self, link: str) -> pin.Inertia:
        """Composite inertia of one link in its own frame (from the parameters)."""
        return compose(s for p in self.link_parts(link) for s in p.solids)

    def joint(self, name: str) -> JointSpec:
        return next(j for j in self.joints if j.name == name)

    def link_placement(self, link: str) -> pin.SE3:
        """Pose of a link frame in the ``base`` frame at q = 0."""
        M = pin.SE3.Identity()
        chain = []
        current = link
        while current != "base":
            j = next(j for j in self.joints if j.child == current)
            chain.append(j.origin)
            current = j.parent
        for origin in reversed(chain):
            M = M * origin
        return M

    @property
    def total_mass_kg(self) -> float:
        return float(sum(p.mass_kg for p in self.parts))


def _place(name: str, component, link: str, placement: pin.SE3) -> Part:
    solids = tuple(s.moved(placement) for s in component.solids())
    return Part(name, component.name, link, placement, solids)


def build_assembly(design) -> Assembly:
    """Place every component of ``design`` (see the module docstring for the frames)."""
    cat, lay = design.catalogue, design.layout
    cam, servo, module, frame = cat.camera, cat.servo, cat.pose_module, cat.transmission_frame
    brace, ring, base = cat.braced_frame, cat.calibration_object, cat.base
    H = lay.tilt_axis_height_m
    p = lay.pan_offset_m
    s_z = servo.size_m[2]
    inner_h = frame.inner_height_m
    I3 = np.eye(3)
    parts: list[Part] = []

    # Tilt link: the frame and the two pan-servo bodies.
    frame_center = np.array([0.0, 0.0, -H + inner_h / 2])
    parts.append(_place("transmission_frame", frame, "transmission_frame", pin.SE3(I3, frame_center)))

    reach = stack_reaches(design)
    stacks = {"left": dict(y=p, shaft_z=-H + s_z, R=I3, up=1.0, reach=reach["left"])}
    if design.principle == "center_symmetric":
        # Right stack: upside down under the top bar.
        stacks["right"] = dict(y=-p, shaft_z=-H + inner_h - s_z, R=_rx(math.pi), up=-1.0, reach=reach["right"])
    else:
        stacks["right"] = dict(y=-p, shaft_z=-H + s_z, R=I3, up=1.0, reach=reach["right"])

    joints = []
    optical = {}
    for side, st in stacks.items():
        servo_center = np.array([0.0, st["y"], st["shaft_z"] - st["up"] * s_z / 2])
        parts.append(_place(f"{side}_pan_servo", servo, "transmission_frame", pin.SE3(st["R"], servo_center)))
        link = f"{side}_camera"
        # Inside the pan link everything is upright in the link's own frame.
        parts.append(_place(f"{side}_pose_module", module, link, pin.SE3(I3, np.array([0.0, 0.0, module.size_m[2] / 2]))))
        oc = np.asarray(cam.optical_center_m, dtype=float)
        oc_in_link = np.array([0.0, 0.0, st["reach"]])
        parts.append(_place(f"{side}_camera", cam, link, pin.SE3(I3, oc_in_link - oc)))
        # Optical frame: z forward (+x of the link), x right (-y), y down (-z).
        R_opt = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
        optical[f"{side}_camera_optical"] = (link, pin.SE3(R_opt, oc_in_link))
        lim = design.joints[f"{side}_pan"]
        joints.append(
            JointSpec(
                name=f"{side}_pan",
                parent="transmission_frame",
                child=link,
                origin=pin.SE3(st["R"], np.array([0.0, st["y"], st["shaft_z"]])),
                # Keep "positive = turn left" in the tilt frame whichever way the servo points.
                axis=np.array([0.0, 0.0, st["up"]]),
                lower_rad=lim.lower_rad,
                upper_rad=lim.upper_rad,
                effort_Nm=servo.stall_torque_Nm,
                velocity_rad_s=servo.no_load_speed_rad_s,
                drive_direction=int(st["up"]),
            )
        )

    # Base: plate, braced frames, tilt servo body, calibration rings (all fixed).
    parts.append(_place("base", base, "base", pin.SE3(I3, np.array([0.0, 0.0, -base.size_m[2] / 2]))))
    half_w = frame.size_m[1] / 2
    z_axis = lay.tilt_axis_above_base_m
    bz = brace.size_m[2]
    clearance = 0.005  # bearing gap between the frame and the left bracket, m
    # Tilt servo on the right side: shaft along +y into the frame's right bar.
    tilt_servo_center = np.array([0.0, -(half_w + s_z / 2), z_axis])
    parts.append(_place("tilt_servo", servo, "base", pin.SE3(_rx(-math.pi / 2), tilt_servo_center)))
    # Brackets: the vertical plate at the inner side (towards the frame), foot outwards.
    y_left_plate = half_w + clearance
    y_right_plate = half_w + s_z
    for side, y_inner, sign in (("left", y_left_plate, 1.0), ("right", y_right_plate, -1.0)):
        R = I3 if sign > 0 else pin.utils.rotate("z", math.pi)
        center = np.array([0.0, sign * (y_inner + brace.size_m[1] / 2), bz / 2])
        parts.append(_place(f"{side}_braced_frame", brace, "base", pin.SE3(R, center)))
    for side, y in (("left", p), ("right", -p)):
        center = np.array([lay.calibration_distance_m, y, ring.size_m[2] / 2])
        parts.append(_place(f"{side}_calibration_object", ring, "base", pin.SE3(I3, center)))

    tl = design.joints["tilt"]
    joints.insert(
        0,
        JointSpec(
            name="tilt",
            parent="base",
            child="transmission_frame",
            origin=pin.SE3(I3, np.array([0.0, 0.0, z_axis])),
            axis=np.array([0.0, -1.0, 0.0]),
            lower_rad=tl.lower_rad,
            upper_rad=tl.upper_rad,
            effort_Nm=servo.stall_torque_Nm,
            velocity_rad_s=servo.no_load_speed_rad_s,
            # The servo's shaft points along +y; a positive tilt turns about -y.
            drive_direction=-1,
        ),
    )
    return Assembly(tuple(parts), tuple(joints), optical)


def check_layout(design) -> None:
    """Geometric feasibility that no URDF parser checks. Raises :class:`DesignError`.

    - the pose modules reach the optical-centre height within their travel;
    - the pan stacks fit inside the transmission frame and clear its side bars over the pan
      range, and clear each other;
    - the braced frames reach the tilt shaft; the tilt load clears the base over the tilt
      range; the calibration objects and brackets stand on the base plate.
    """
    f = design.source_file
    cat, lay = design.catalogue, design.layout
    cam, servo, module, frame = cat.camera, cat.servo, cat.pose_module, cat.transmission_frame
    H, h_oc = lay.tilt_axis_height_m, lay.optical_center_height_m
    inner_h = frame.inner_height_m
    if H >= frame.size_m[2] - frame.bar_thickness_m:
        raise DesignError(f, "layout.tilt_axis_height_m", f"{H} m puts the tilt shaft above the transmission frame (inner height {inner_h:.4g} m)")
    # Stack height: servo + module + camera, camera lifted by the module's z stage.
    oc = cam.optical_center_m
    for side, reach in stack_reaches(design).items():
        cam_bottom = reach - oc[2] - cam.size_m[2] / 2
        lift = cam_bottom - module.size_m[2]
        if abs(lift) > module.travel_m[2] + 1e-12:
            raise DesignError(
                f, "layout.optical_center_height_m",
                f"the {side} pose module would have to move the camera {lift * 1e3:+.1f} mm up-down to put its optical centre "
                f"{h_oc * 1e3:.1f} mm above the frame bottom; its travel is +-{module.travel_m[2] * 1e3:.1f} mm",
            )
        top = reach - oc[2] + cam.size_m[2] / 2 + servo.size_m[2]
        if top > inner_h + 1e-12:
            raise DesignError(f, "layout.optical_center_height_m", f"the {side} camera stack ({top * 1e3:.1f} mm) does not fit in the frame's {inner_h * 1e3:.1f} mm opening")
    # Sweep of the pan stacks about their axes over the pan range: y-extent of the footprints.
    half_inner_w = frame.inner_width_m / 2
    for side in ("left", "right"):
        lim = design.joints[f"{side}_pan"]
        angles = np.linspace(lim.lower_rad, lim.upper_rad, 73)
        reach_y = 0.0
        footprints = ((module.size_m, (0.0, 0.0), angles), (cam.size_m, (-oc[0], -oc[1]), angles), (servo.size_m, (0.0, 0.0), [0.0]))
        for size, center, sweep in footprints:
            xs = center[0] + np.array([-1, -1, 1, 1]) * size[0] / 2
            ys = center[1] + np.array([-1, 1, -1, 1]) * size[1] / 2
            for a in sweep:
                yr = xs * math.sin(a) + ys * math.cos(a)
                reach_y = max(reach_y, float(np.max(np.abs(yr))))
        if lay.pan_offset_m + reach_y > half_inner_w + 1e-12:
            raise DesignError(
                f, "layout.pan_offset_m",
                f"the {side} camera stack sweeps {reach_y * 1e3:.1f} mm about its pan axis and hits the frame's side bar "
                f"({(half_inner_w - lay.pan_offset_m) * 1e3:.1f} mm away) within the pan range",
            )
        if reach_y > lay.pan_offset_m + 1e-12:
            raise DesignError(f, "layout.pan_offset_m", f"the two camera stacks ({reach_y * 1e3:.1f} mm sweep radius) collide at {lay.pan_offset_m * 1e3:.1f} mm from the centre")
    # Supports: brackets reach the shaft; the tilt load clears the base over the tilt range.
    if cat.braced_frame.size_m[2] < lay.tilt_axis_above_base_m:
        raise DesignError(f, "catalogue.braced_frame.size_m[2]", f"{cat.braced_frame.size_m[2]} m brackets do not reach the tilt shaft {lay.tilt_axis_above_base_m} m above the base")
    asm = build_assembly(design)
    moving = [s for p in asm.parts if p.link != "base" for s in _solids_in_tilt_frame(asm, p)]
    corners = np.vstack([s.corners() for s in moving])
    tl = design.joints["tilt"]
    lowest = math.inf
    for a in np.linspace(tl.lower_rad, tl.upper_rad, 181):
        R = pin.utils.rotate("y", -a)
        lowest = min(lowest, float(np.min((corners @ R.T)[:, 2])))
    if lay.tilt_axis_above_base_m + lowest < 0:
        raise DesignError(
            f, "layout.tilt_axis_above_base_m",
            f"the tilt load reaches {-lowest * 1e3:.1f} mm below the tilt shaft within the tilt range and hits the base "
            f"({lay.tilt_axis_above_base_m * 1e3:.1f} mm below it)",
        )
    bx, by = cat.base.size_m[0] / 2, cat.base.size_m[1] / 2
    for p in asm.parts:
        if p.link == "base" and p.component in ("braced_frame", "calibration_object"):
            c = np.vstack([s.corners() for s in p.solids])
            if np.any(np.abs(c[:, 0]) > bx + 1e-9) or np.any(np.abs(c[:, 1]) > by + 1e-9):
                raise DesignError(f, "catalogue.base.size_m", f"{p.name} stands off the {cat.base.size_m[0]} x {cat.base.size_m[1]} m base plate")


def _solids_in_tilt_frame(asm: Assembly, part: Part):
    if part.link == "transmission_frame":
        return part.solids
    j = next(j for j in asm.joints if j.child == part.link)
    return [s.moved(j.origin) for s in part.solids]
