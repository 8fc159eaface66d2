"""Live cooperative gaze (Sec. 5.3, 6.2.4) on a head: the two cameras' frames, the three servos
on the bus — the loop of :func:`~headdesign.gaze.cooperative.gaze_loop` that the virtual trials
run, with frames grabbed instead of rendered and the servos moved instead of simulated.

Each step: the interest point (FT saliency on the left frame, Algorithm 1's match in the right
one; after the first move its template tracked in both), the three joint commands that bring it
to both principal points (triangulated and aimed first, then the depth-free visual servo), sent
together in one SYNC_WRITE; the frames again once the servos report they stopped; until the
re-detected point is within ``tol_px`` of both principal points or ``max_iterations`` moves.

The head is taken as calibrated (``headdesign calibrate --write-zeros``, the pose modules turned
by its adjustment): the controller believes the design, and a servo's reading is its joint's
angle. E_g per step is measured on the re-detected point (Eq. 19 with what the cameras see): a
real head does not know the true one. A bench that does (the emulator's) passes ``locate`` and
``score`` to have the true E_g too.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from .cooperative import GazeResult, gaze_loop
from .rig import SIDES
from .sources import grab_all


@dataclass
class LiveGaze:
    """One live gaze: the loop's result and its timing."""

    result: GazeResult
    seconds: float
    """From the first grab to the last re-detection, s."""
    moving_s: float
    """Of which the servos were moving (command sent to every servo stopped), s."""

    @property
    def steps(self) -> int:
        return len(self.result.commands_rad)

    @property
    def loop_hz(self) -> float:
        """Steps per second, the servos' moves included."""
        return self.steps / self.seconds if self.seconds > 0 else float("nan")

    @property
    def vision_hz(self) -> float:
        """Steps per second of what is not the servos' moving: grabbing, finding, solving."""
        rest = self.seconds - self.moving_s
        return self.steps / rest if rest > 0 else float("nan")


def live_gaze(head, cameras: dict, model, w_t: int = 30, max_iterations: int = 5, tol_px: float = 1.0, locate=None, score=None,
              on_step=None) -> LiveGaze:
    """Gaze at the most salient point the cameras see now.

    Args:
        head: A :class:`~headdesign.gaze.bus_head.BusHead` (torque on).
        cameras: ``{side: CameraSource}``.
        model: The rig the controller believes in (:class:`~headdesign.gaze.rig.Rig` of the design).
        locate, score: See :func:`~headdesign.gaze.cooperative.gaze_loop` (a bench's truth).
        on_step: Called with the result after each move's re-detection.
    """
    moving = [0.0]

    def images(_state):
        return grab_all({s: cameras[s] for s in SIDES}, settled=True)

    def move(command):
        t = time.monotonic()
        q = head.move(command)
        moving[0] += time.monotonic() - t
        return q

    start = head.reading()
    t0 = time.monotonic()
    res = gaze_loop(model, start, start, images, move, method="exact", closed_loop=True, w_t=w_t, max_iterations=max_iterations,
                    tol_px=tol_px, locate=locate, score=score, measure_last=True, on_step=on_step)
    return LiveGaze(res, time.monotonic() - t0, moving[0])
