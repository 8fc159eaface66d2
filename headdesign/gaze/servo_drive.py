"""The three servos moving the rig: each joint reaches where the servo simulation with the
shipped gains leaves it — the static error of Sec. 6.2.4, not an assumed number.

A command is the joint angle each servo is told (its encoder's frame); the joint stands at the
servo's own angle plus its zero offset (:class:`~headdesign.gaze.rig.RigErrors`). Every move
starts where the last one ended: the firmware loop of :mod:`headdesign.servo.simulate` runs
from the servo's present angle to the command for ``move_s``, each servo carrying its load from
the multibody model at the present posture (inertia, gravity ``A·sin(θ + φ)``, with φ shifted by
the servo's zero offset), all three in parallel (Sec. 5.3: "driven in parallel").
"""

from __future__ import annotations

from dataclasses import fields, replace

import numpy as np

from .rig import JOINTS

_LOAD_FIELDS = ("inertia_kgm2", "gravity_amplitude_Nm", "gravity_phase_rad")


class ServoDrive:
    """Moves the rig's joints through the servo simulation.

    Args:
        rig: The rig (its head model gives the loads, its errors the zero offsets).
        gains: A tuning result or firmware file (``shipped_gains``) with the three servos, or
            what ``shipped_gains``/``tuned_gains`` return: ``{joint: (Gains, spec, model path)}``.
        move_s: How long each move runs before the image is taken, s.
    """

    def __init__(self, rig, gains, move_s: float = 0.6):
        from ..servo import load_servo_model
        from ..servo.firmware import shipped_gains

        self.rig = rig
        self.move_s = float(move_s)
        shipped = gains if isinstance(gains, dict) else shipped_gains(gains)
        missing = [j for j in JOINTS if j not in shipped]
        if missing:
            raise ValueError(f"{gains}: no gains for {', '.join(missing)}")
        self.gains = {j: shipped[j][0] for j in JOINTS}
        self.params = {j: load_servo_model(shipped[j][2]).parameters for j in JOINTS}
        self.servo_angle = np.zeros(3)
        """Each servo's own (encoder-frame) angle now, rad."""
        self.command = np.zeros(3)
        """The last command: the servos are at rest where it left them."""

    @property
    def zeros(self) -> np.ndarray:
        return np.array([self.rig.errors.servo_zero_rad.get(j, 0.0) for j in JOINTS])

    def at(self, command) -> "ServoDrive":
        """Put the servos at rest after ``command`` (a test's or a calibration's start): where
        the firmware loop settles for it (:func:`~headdesign.servo._loop.settled_start`)."""
        self.command = np.asarray(command, float).copy()
        loads = [self._load(i, self.command + self.zeros) for i in range(3)]
        if self._one_period():
            self.servo_angle[:] = self._simulate(loads, np.tile(self.command, (2, 1))).position_rad[0]
        else:
            self.servo_angle[:] = [self._simulate_one(i, loads[i], np.full(2, self.command[i]))[0] for i in range(3)]
        return self

    def __call__(self, command) -> np.ndarray:
        """Move to ``command`` (rad, tilt/left_pan/right_pan) from where the servos are; return
        the joints' physical angles reached."""
        return self.moves([command])[0]

    def moves(self, commands) -> np.ndarray:
        """Each of ``commands`` (n, 3) from where the servos are now, as ``n`` separate moves
        from this same state (each what :meth:`__call__` would reach from it); the joints'
        physical angles reached (n, 3). The servos are left where the last move left them.
        All in one batch of the servo simulation (the three joints of every move side by
        side: elementwise, the same numbers as one joint at a time)."""
        cmds = np.array([np.asarray(c, float) for c in commands]).reshape(-1, 3)
        n = len(cmds)
        q_now = self.servo_angle + self.zeros
        loads = [self._load(i, q_now) for i in range(3)]
        # settled after the last command (the loop's state where it left it), then the new one
        if self._one_period():
            K = self._samples(JOINTS[0])
            r = self._simulate(loads * n, np.broadcast_to(cmds.reshape(1, 3 * n), (K, 3 * n)), np.tile(self.command, n))
            reached = r.position_rad[-1].reshape(n, 3)
        else:  # joints of different firmware periods cannot share a batch: one at a time
            reached = np.array([[self._simulate_one(i, loads[i], np.full(self._samples(JOINTS[i]), c[i]), self.command[i])[-1]
                                 for i in range(3)]
                                for c in cmds]).reshape(n, 3)
        self.servo_angle, self.command = reached[-1].copy(), cmds[-1].copy()
        return reached + self.zeros

    def _simulate(self, loads, command, theta0=None):
        """The servo simulation of a batch of joints (columns: JOINTS in turn, repeated as
        ``loads`` is), each with its own parameters, gains and load."""
        from ..servo import simulate

        B = len(loads)
        js = [JOINTS[k % 3] for k in range(B)]
        names = [f.name for f in fields(self.params[JOINTS[0]])]
        params = {f: np.array([getattr(self.params[j], f) for j in js], float) for f in names}
        load = {f: np.array([getattr(ld, f) for ld in loads], float) for f in _LOAD_FIELDS}
        gains = tuple(np.array([getattr(self.gains[j], g) for j in js], float) for g in ("kp", "ki", "kd"))
        return simulate(params, load, gains, command, theta0_rad=theta0)

    def _simulate_one(self, i: int, load, command, theta0=None) -> np.ndarray:
        """One joint alone: its position at each sample of ``command`` (K,)."""
        from ..servo import simulate

        g = self.gains[JOINTS[i]]
        return simulate(self.params[JOINTS[i]], load, (g.kp, g.ki, g.kd), command, theta0_rad=theta0).position_rad[:, 0]

    def _samples(self, joint: str) -> int:
        """Firmware samples of one move (``move_s``), the first included."""
        return int(round(self.move_s / self.params[joint].sample_period_s)) + 1

    def _one_period(self) -> bool:
        """The three servos' firmware share one sample period (then they run as one batch)."""
        return len({self.params[j].sample_period_s for j in JOINTS}) == 1

    def _load(self, i: int, joints):
        from ..servo import compute_servo_load

        load = compute_servo_load(self.rig.head, JOINTS[i], self._q(joints))
        return replace(load, gravity_phase_rad=load.gravity_phase_rad + self.zeros[i])

    def move(self, start, command) -> np.ndarray:
        """From rest at ``start`` to ``command``: the physical angles reached."""
        return self.at(start)(command)

    def _q(self, joints) -> np.ndarray:
        head = self.rig.head
        q = head.neutral().copy()
        for j, v in zip(JOINTS, joints):
            q[head.q_index(j)] = v
        return q
