"""The sweep table's metrics of one design, computed plainly: a loop of ``pin.rnea`` at every
sample of every motion on the design's own model, and numpy's reductions of those torques
(no regressor, no base parameters, no bounds, no quadratic forms). The truth the batched,
pruned reductions of :mod:`headdesign.checks.reduce` are held to (tests and
``benchmarks/sweep.py``).

Definitions, as the README states them: the servo torque at the output is the load's RNEA
torque plus ``N² J_rotor q̈ + b q̇ + τ_c sign(q̇)``; peaks and torque-speed use over each
motion's peak-time grid; the RMS over the Gauss-Legendre nodes of each motion, each motion
followed by ``dwell_s`` at its end posture at rest; the energy of a motion integrates (trapezoid,
peak-time grid) the positive part of ``i² R + k_e q̇ i``, ``i = τ / (η N k_t)``, summed over the
servos; holding power: the largest ``Σ i² R`` at rest over the posture grid (41 tilt angles
across its range, each pan at its ends and centre); load mass and D from Pinocchio's subtree
CoM (:func:`headdesign.dynamics.compute_load_properties`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def _servo(servo):
    """The servo's terms at its output, from a ServoModel (or the ServoTerms made of one)."""
    if hasattr(servo, "parameters"):
        p = servo.parameters
        return dict(arm=p.armature_kgm2, visc=p.viscous_friction_Nms_rad, coul=p.coulomb_friction_Nm, stall=p.stall_torque_Nm,
                    w0=p.no_load_speed_rad_s, tmax=p.max_torque_Nm, kt=p.gear_efficiency * p.gear_ratio * p.torque_constant_Nm_A,
                    ke=p.gear_ratio * p.torque_constant_Nm_A, R=p.resistance_ohm)
    return dict(arm=servo.armature_kgm2, visc=servo.viscous_Nms_rad, coul=servo.coulomb_Nm, stall=servo.stall_torque_Nm,
                w0=servo.no_load_speed_rad_s, tmax=servo.max_torque_Nm, kt=servo.torque_per_amp_Nm_A, ke=servo.emf_Vs_rad,
                R=servo.resistance_ohm)


def _rnea(head, q, v, a):
    return np.array([pin.rnea(head.model, head.data, q[k], v[k], a[k]) for k in range(len(q))])


def rnea_metrics(head, motions, servos: dict, dt_s: float, dwell_s: float, posture_steps: int = 41) -> dict:
    """``{servo: {column: value}}`` of one design (SI), every joint driven by that servo
    (``servos``: {name: ServoModel or ServoTerms}). ``head``: the design's model, its inertias
    as they are; ``motions``: its motion set."""
    joints = head.joint_names
    model = head.model
    runs = []
    for mo in motions:
        traj = mo.trajectory
        perm = head.trajectory_columns(traj)
        t = traj.peak_times(dt_s)
        q, v, a = traj.q(t)[:, perm], traj.v(t)[:, perm], traj.a(t)[:, perm]
        tn, wn = traj.quadrature(dt_s)
        qn, vn, an = traj.q(tn)[:, perm], traj.v(tn)[:, perm], traj.a(tn)[:, perm]
        qe = traj.q(traj.breakpoints_s[-1])[0, perm]
        tau_e = pin.rnea(model, head.data, qe, np.zeros(model.nv), np.zeros(model.nv))
        runs.append((mo.gaze_shift, t, v, a, _rnea(head, q, v, a), wn, vn, an, _rnea(head, qn, vn, an), tau_e))
    # Holding: every posture of the grid at rest.
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    axes = [np.linspace(lo[i], hi[i], posture_steps if joints[i] == "tilt" or model.nq == 1 else 3) for i in range(model.nq)]
    postures = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, model.nq)
    z = np.zeros((len(postures), model.nv))
    tau_hold = _rnea(head, postures, z, z)
    out = {}
    for name, servo in servos.items():
        sv = _servo(servo)
        peak = {j: 0.0 for j in joints}
        use = {j: 0.0 for j in joints}
        sq = {j: 0.0 for j in joints}
        energies = []
        for shift, t, v, a, tau, wn, vn, an, tau_n, tau_e in runs:
            power = np.zeros(len(t))
            for j in joints:
                k = head.v_index(j)
                ts = tau[:, k] + sv["arm"] * a[:, k] + sv["visc"] * v[:, k] + sv["coul"] * np.sign(v[:, k])
                peak[j] = max(peak[j], float(np.max(np.abs(ts))))
                w = np.abs(v[:, k])
                motoring = ts * v[:, k] >= 0
                avail = np.minimum(np.where(motoring, sv["stall"] * (1 - w / sv["w0"]), sv["stall"] * (1 + w / sv["w0"])), sv["tmax"])
                u = np.where(avail > 0, np.abs(ts) / np.where(avail > 0, avail, 1), np.inf)
                use[j] = max(use[j], float(np.max(u)))
                tsn = tau_n[:, k] + sv["arm"] * an[:, k] + sv["visc"] * vn[:, k] + sv["coul"] * np.sign(vn[:, k])
                sq[j] += float(wn @ tsn**2) + dwell_s * float(tau_e[k]) ** 2
                cur = ts / sv["kt"]
                power += np.maximum(cur**2 * sv["R"] + sv["ke"] * v[:, k] * cur, 0.0)  # the supply takes nothing back
            energies.append((shift, float(np.trapezoid(power, t))))
        T = sum(m.trajectory.duration_s for m in motions) + dwell_s * len(motions)
        hold = np.sum((tau_hold / sv["kt"]) ** 2 * sv["R"], axis=1)
        shifts = [e for g, e in energies if g]
        row = {"holding_power_W": float(hold.max()), "gaze_shift_energy_J": max(shifts) if shifts else float("nan"),
               "energy_J": [e for _, e in energies]}
        for j in joints:
            row[f"peak_torque_Nm.{j}"] = peak[j]
            row[f"torque_speed_use.{j}"] = use[j]
            row[f"rms_torque_Nm.{j}"] = float(np.sqrt(sq[j] / T))
        out[name] = row
    return out


def torque_scale(row: dict) -> float:
    """The largest torque of a row (N·m): the scale round-off in any joint's torque is relative to."""
    return max(v for k, v in row.items() if k.startswith("peak_torque_Nm."))
