"""What a servo's output shaft carries, from the multibody model: inertia and gravity torque."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class ServoLoad:
    """What the servo's output shaft carries, from the multibody model.

    Attributes:
        joint: Joint name.
        inertia_kgm2: Load inertia about the joint axis (CRBA diagonal at the posture).
        gravity_amplitude_Nm, gravity_phase_rad: gravity torque ``A·sin(θ + φ)`` the servo must
            supply to hold the joint at angle θ (other joints fixed).
        source: Where it comes from.
    """

    joint: str
    inertia_kgm2: float
    gravity_amplitude_Nm: float = 0.0
    gravity_phase_rad: float = 0.0
    source: str = ""

    def gravity_Nm(self, theta):
        return self.gravity_amplitude_Nm * np.sin(np.asarray(theta) + self.gravity_phase_rad)


def compute_servo_load(head, joint: str, q=None, source: str = "") -> ServoLoad:
    """The load of ``joint`` from a Pinocchio model at posture ``q`` (default neutral).

    J is the CRBA diagonal entry; the gravity torque of a single revolute joint with the others
    fixed is exactly ``A sin(θ + φ)``, identified from ``computeGeneralizedGravity`` at two angles.
    """
    q = head.neutral() if q is None else np.asarray(q, dtype=float).copy()
    iv, iq = head.v_index(joint), head.q_index(joint)
    M = pin.crba(head.model, head.data, q)
    J = float(M[iv, iv])
    g = []
    for th in (0.0, math.pi / 2):
        qq = q.copy()
        qq[iq] = th
        g.append(float(pin.computeGeneralizedGravity(head.model, head.data, qq)[iv]))
    A = math.hypot(g[0], g[1])
    phi = math.atan2(g[0], g[1]) if A > 0 else 0.0
    return ServoLoad(joint, J, A, phi, source or f"Pinocchio model {head.name!r}")
