"""The optimal binocular gaze of Ghosh & Athukorallage (seed 002): human-like gaze shifts a
binocular head is asked to perform.

Takes in fixation points (in eye separations, as the paper). Gives out minimum-energy gaze
shifts on LBIN, Listing's law with binocular coplanarity (:mod:`.lbin`: the paper's chart and
a regular one, the metric, the Euler-Lagrange equations), solved as the boundary-value problem
of Pontryagin's principle (:mod:`.shift`, scipy's ``solve_bvp``; the initial value problem of
Eq. 30) and checked by direct transcription (:mod:`.transcription`); the pyramid lookup table
(:mod:`.lut`); the study (:mod:`.study`, ``kind = "optimal_gaze"``). It imports no other stage.
"""

from .lbin import Model, PaperChart, PlaneChart
from .shift import GazeShift, replay, solve_shift
from .study import OptimalGazeResult, OptimalGazeStudy, load_optimal_gaze_study, run_optimal_gaze_study

__all__ = ["GazeShift", "Model", "OptimalGazeResult", "OptimalGazeStudy", "PaperChart", "PlaneChart", "load_optimal_gaze_study",
           "replay", "run_optimal_gaze_study", "solve_shift"]
