"""The head's three servos on the bus, as the gaze stage drives them: joint angles in, joint
angles out, on the driver's code path (:class:`~headdesign.servo.bus.Bus`).

A joint angle is the servo's reported count turned into the joint's sense (the design's drive
direction; :func:`~headdesign.servo.firmware.count_to_joint`), from the servo's zero as its
``position_offset`` register sets it: before the zero calibration of Sec. 4.2 that is not the
joint's true zero. All three are commanded in one SYNC_WRITE (Sec. 5.3: "driven in parallel")
and read in one SYNC_READ.

A move is over when every servo says it has stopped (its ``moving`` register 0) and its position
reads the same for ``quiet_s``: a servo that has not started yet also reads "not moving", so the
flag alone does not end a move. A servo that never says so within ``timeout_s`` is a
:class:`NotStopped` naming it.
"""

from __future__ import annotations

import time

import numpy as np

from ..design import JOINTS
from ..servo.bus import Bus, BusError
from ..servo.firmware import count_to_joint, joint_to_count

QUIET_S = 0.05
"""How long every servo must read the same count, not moving, for a move to be over (50 firmware
samples at 1 kHz; longer than any gap between two of the loop's position updates)."""
STOP_TIMEOUT_S = 5.0
"""How long a move may take: the BBCPD's largest calibration move (40 deg) takes 0.3 s at the
servo's no-load speed; five seconds is a servo that is not going to stop."""


GOAL_TOLERANCE_RAD = 0.0174533
"""How far from its goal a servo may stop (1 deg): the static error of Sec. 6.2.4 is hundredths of
a degree with the shipped gains; a servo that stops farther off has its torque off, is blocked,
or clamps the goal, and a move that ends there is not the move that was asked for."""


class NotStopped(BusError):
    """A servo that did not report that it had stopped."""


class BusHead:
    """The servos of a head on a bus.

    Args:
        bus: The open bus.
        ids: ``{joint: bus ID}`` of the three servos.
        params: ``{joint: ServoParameters}`` (the encoder's counts).
        directions: ``{joint: +1 or -1}``, the design's drive directions.
    """

    def __init__(self, bus: Bus, ids: dict, params: dict, directions: dict):
        self.bus = bus
        self.ids = {j: int(ids[j]) for j in JOINTS}
        self.params = {j: params[j] for j in JOINTS}
        self.directions = {j: int(directions.get(j, 1)) for j in JOINTS}
        self.moves = 0

    def reading(self) -> np.ndarray:
        """(tilt, left_pan, right_pan), rad: where the servos report they stand."""
        return self._joints(self.bus.sync_read(["present_position"], list(self.ids.values())))

    def _joints(self, got: dict) -> np.ndarray:
        """The joint angles of a SYNC_READ of ``present_position``, rad."""
        return np.array([count_to_joint(got[self.ids[j]]["present_position"], self.params[j], self.directions[j]) for j in JOINTS])

    def command(self, q, attempts: int = 3) -> None:
        """Send the three joint angles (rad) in one SYNC_WRITE, and read the goals back: a
        SYNC_WRITE has no reply, and one lost on the line would leave a servo where it was,
        reporting "stopped" (sent again, up to ``attempts`` times).

        Raises:
            BusError: a servo whose goal does not read what was sent (a goal beyond its angle
                limits, which the servo holds at the limit).
        """
        q = np.asarray(q, float)
        goals = {self.ids[j]: joint_to_count(q[k], self.params[j], self.directions[j]) for k, j in enumerate(JOINTS)}
        for _ in range(attempts):
            self.bus.sync_write("goal_position", goals)
            got = self.bus.sync_read(["goal_position"], list(goals))
            wrong = {i: got[i]["goal_position"] for i in goals if got[i]["goal_position"] != goals[i]}
            if not wrong:
                return
        i, v = next(iter(wrong.items()))
        raise BusError(i, "goal_position", f"reads {v}, sent {goals[i]} ({attempts} tries): a goal beyond the servo's angle "
                                           "limits is held at the limit")

    def torque(self, on: bool) -> None:
        """Torque on (holding where each servo stands: its goal set there first) or off."""
        if on:
            got = self.bus.sync_read(["present_position"], list(self.ids.values()))
            self.bus.sync_write("goal_position", {i: got[i]["present_position"] for i in self.ids.values()})
        self.bus.sync_write("torque_enable", {i: int(on) for i in self.ids.values()})

    def wait_stopped(self, timeout_s: float = STOP_TIMEOUT_S, quiet_s: float = QUIET_S) -> np.ndarray:
        """Wait until every servo has stopped (see the module docstring); the reading then.

        Raises:
            NotStopped: a servo still moving (or still reading another count) after ``timeout_s``.
        """
        ids = list(self.ids.values())
        start = time.monotonic()
        last, since = None, start
        while True:
            now = time.monotonic()
            pos = self.bus.sync_read(["present_position"], ids)
            moving = self.bus.sync_read(["moving"], ids) if "moving" in self.bus.rmap.registers else {i: {"moving": 0} for i in ids}
            counts = tuple(pos[i]["present_position"] for i in ids)
            busy = [i for i in ids if moving[i]["moving"]]
            if busy or counts != last:
                last, since = counts, now
            elif now - since >= quiet_s:
                return self._joints(pos)  # what has read the same for quiet_s
            if now - start > timeout_s:
                names = [j for j in JOINTS if self.ids[j] in busy] or [j for j in JOINTS]
                what = "reports it is still moving" if busy else "still changes its position"
                raise NotStopped(", ".join(str(self.ids[j]) for j in names), "moving",
                                 f"{' and '.join(names)} {what} {timeout_s:g} s after the command")
            time.sleep(0.002)

    def move(self, q, timeout_s: float = STOP_TIMEOUT_S) -> np.ndarray:
        """Command ``q`` (rad), wait until the servos stop; the reading then (rad).

        Raises:
            BusError: a servo that stopped more than :data:`GOAL_TOLERANCE_RAD` from its goal.
        """
        q = np.asarray(q, float)
        self.command(q)
        time.sleep(QUIET_S)  # the command is on its way: a servo that has not started reads "stopped"
        self.moves += 1
        reached = self.wait_stopped(timeout_s)
        off = [k for k in range(len(JOINTS)) if abs(reached[k] - q[k]) > GOAL_TOLERANCE_RAD]
        if off:
            k = off[0]
            j = JOINTS[k]
            raise BusError(self.ids[j], "present_position", f"{j} stopped at {np.degrees(reached[k]):.2f} deg, its goal "
                                                            f"{np.degrees(q[k]):.2f} deg: is its torque on? is it blocked?")
        return reached
