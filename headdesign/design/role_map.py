"""A first guess of a URDF head's role map, from its kinematics: which joint tilts, which pan,
which frames are the cameras' (``headdesign init DIR --urdf PACKAGE`` writes it into a design
file and prints it for the user to check).

The rule, at the URDF's neutral configuration (ROS REP-103: x forward, y left, z up):

- a *tilt* turns about the lateral axis (its axis within 25° of ±y), a *pan* about the vertical
  (within 25° of ±z);
- the tilt is, of the lateral joints, the first by: a camera frame below it (a frame named
  ``optical`` or ``camera``: a whole robot's head is where its cameras are), a name that says
  head, neck, eye or tilt, the most pans below it in the chain (up to two: a head's pans ride on
  its tilt, and this package's validator refuses pans above the tilt), the deepest in the chain
  (nearest the cameras);
- of the pans below it, the two nearest the tilt in the chain; the left one is the one further
  along +y (one pan alone is ``left_pan``: a pan-tilt unit); with none below it, the nearest pan
  above it (a neck's yaw carrying its pitch: a pan-tilt unit), else a tilt-only map;
- a camera is a frame whose name says ``optical`` below each mapped pan of a two-pan head (a
  pan-tilt unit has none: gaze needs two cameras), the first in the file's order; it must follow the OpenCV optical convention
  (z forward, x right, y down), which a ``*_optical_frame`` of a ROS camera does.

Nothing is guessed silently: every choice comes with the reason printed beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .._io import captured_stderr
from ..errors import DesignError

REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
"""Pinocchio's one-angle revolute joints (a continuous joint is two numbers, cos and sin)."""
AXIS_COS = math.cos(math.radians(25.0))
"""A joint counts as turning about y (tilt) or z (pan) when its axis is within 25° of it."""


@dataclass(frozen=True)
class RoleGuess:
    """The guessed map: ``joints`` role -> URDF joint, ``cameras`` side -> frame, and ``why``
    one line per choice."""

    robot: str
    joints: dict
    cameras: dict
    why: tuple = field(default_factory=tuple)


def guess_roles(urdf: str | Path, package_dirs=()) -> RoleGuess:
    """Guess the role map of a URDF file (see the module docstring).

    Raises:
        DesignError: when no joint of the URDF turns about the lateral axis (no tilt).
    """
    urdf = Path(urdf)
    with captured_stderr():
        try:
            model = pin.buildModelFromUrdf(str(urdf))
        except Exception as e:  # Pinocchio raises ValueError/RuntimeError for malformed URDFs
            raise DesignError(urdf, "", f"Pinocchio cannot read it: {' '.join(str(e).split())}") from None
    data = model.createData()
    q0 = pin.neutral(model)
    pin.forwardKinematics(model, data, q0)
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, q0)

    def axis(j):
        J = np.asarray(pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)).reshape(6, -1)
        a = J[3:, model.joints[j].idx_v]
        return a / np.linalg.norm(a)

    def ancestors(j):
        out = []
        while j > 0:
            j = model.parents[j]
            out.append(j)
        return out

    def depth(j):
        return len(ancestors(j))

    revolute = [j for j in range(1, model.njoints) if model.joints[j].shortname() in REVOLUTE]
    tilts = [j for j in revolute if abs(axis(j)[1]) >= AXIS_COS]
    pans = [j for j in revolute if abs(axis(j)[2]) >= AXIS_COS]
    if not tilts:
        turning = ", ".join(f"{model.names[j]} about {np.round(axis(j), 3).tolist()}" for j in revolute) or "none"
        raise DesignError(urdf, "joints", f"no revolute joint turns about the lateral axis (y) to be the tilt; its revolute joints: {turning}")
    below = {t: sorted((p for p in pans if t in ancestors(p)), key=lambda p: (depth(p), p)) for t in tilts}
    bodies = [f for f in model.frames if f.type == pin.FrameType.BODY]
    cams = {t: any(("optical" in f.name.lower() or "camera" in f.name.lower()) and (f.parentJoint == t or t in ancestors(f.parentJoint))
                   for f in bodies) for t in tilts}
    hint = {t: any(k in model.names[t].lower() for k in ("head", "neck", "eye", "tilt")) for t in tilts}
    tilt = max(tilts, key=lambda t: (cams[t], hint[t], min(len(below[t]), 2), depth(t), -t))
    why = [f"tilt = {model.names[tilt]}: turns about {np.round(axis(tilt), 3).tolist()} (lateral) with "
           f"{len(below[tilt])} pan joint(s) below it"]
    joints = {"tilt": model.names[tilt]}
    chosen = below[tilt][:2]
    if len(chosen) == 2:
        y = {p: float(data.oMi[p].translation[1]) for p in chosen}
        left, right = sorted(chosen, key=lambda p: -y[p])
        joints["left_pan"], joints["right_pan"] = model.names[left], model.names[right]
        why.append(f"left_pan = {model.names[left]} (y = {y[left] * 1e3:.1f} mm), right_pan = {model.names[right]} "
                   f"(y = {y[right] * 1e3:.1f} mm): the two pans nearest the tilt, the left one further along +y")
    elif len(chosen) == 1:
        joints["left_pan"] = model.names[chosen[0]]
        why.append(f"left_pan = {model.names[chosen[0]]}: the one pan below the tilt (a pan-tilt unit)")
    else:
        above = [p for p in ancestors(tilt) if p in pans]
        if above:  # a neck: its yaw carries its pitch (a pan-tilt unit may have its pan above the tilt)
            joints["left_pan"] = model.names[above[0]]
            why.append(f"left_pan = {model.names[above[0]]}: no pan below the tilt; the nearest pan above it carries it "
                       "(a neck's yaw and pitch: a pan-tilt unit)")
        else:
            why.append("no pan below or above the tilt: a tilt-only head")
    cameras = {}
    # Cameras below each pan of a binocular head; a pan-tilt unit has none (no gaze: it needs two).
    carriers = {}
    if "right_pan" in joints:
        carriers = {"left": model.getJointId(joints["left_pan"]), "right": model.getJointId(joints["right_pan"])}
    for side, j in carriers.items():
        frame = next((f for f in bodies if "optical" in f.name.lower()
                      and (f.parentJoint == j or j in ancestors(f.parentJoint))), None)
        if frame is not None:
            cameras[side] = frame.name
            why.append(f"{side} camera = {frame.name}: the first frame named *optical* below {model.names[j]} "
                       "(must be z forward, x right, y down)")
        else:
            named = [f.name for f in bodies if "camera" in f.name.lower() and (f.parentJoint == j or j in ancestors(f.parentJoint))]
            why.append(f"no {side} camera: no frame named *optical* below {model.names[j]} (no gaze without cameras)"
                       + (f"; {', '.join(named[:4])} may be one: map it by hand if it is z forward, x right, y down" if named else ""))
    return RoleGuess(model.name or urdf.stem, joints, cameras, tuple(why))
