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

from dataclasses import replace

import numpy as np

from .rig import JOINTS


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
        from ..servo import simulate

        self.command = np.asarray(command, float).copy()
        for i, j in enumerate(JOINTS):
            g, p = self.gains[j], self.params[j]
            r = simulate(p, self._load(i, self.command + self.zeros), (g.kp, g.ki, g.kd), np.full(2, self.command[i]))
            self.servo_angle[i] = r.position_rad[0, 0]
        return self

    def __call__(self, command) -> np.ndarray:
        """Move to ``command`` (rad, tilt/left_pan/right_pan) from where the servos are; return
        the joints' physical angles reached."""
        from ..servo import simulate

        cmd = np.asarray(command, float)
        q_now = self.servo_angle + self.zeros
        reached = np.empty(3)
        for i, j in enumerate(JOINTS):
            p, g = self.params[j], self.gains[j]
            K = int(round(self.move_s / p.sample_period_s)) + 1
            # settled after the last command (the loop's state where it left it), then the new one
            r = simulate(p, self._load(i, q_now), (g.kp, g.ki, g.kd), np.full(K, cmd[i]), theta0_rad=self.command[i])
            reached[i] = r.position_rad[-1, 0]
        self.servo_angle, self.command = reached, cmd.copy()
        return reached + self.zeros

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
