"""Stage 7, the viewer: a design as a live 3-D model in a web browser (viser, on 127.0.0.1).

Takes in a design (its URDF's own visual geometry, loaded by yourdfpy through
:mod:`headdesign.design.scene3d` and drawn by viser's ``ViserUrdf``), its Pinocchio model
(:mod:`headdesign.dynamics`: the optical frames, the tilt load's centre of mass, RNEA torques),
the cameras' intrinsics (:mod:`headdesign.gaze.camera`: the frusta) and motions (the paper's
Fig. 12 run, seed 002's Example 2 gaze shift, any torque study's profile). Gives out
:class:`HeadViewer`: a slider per joint (degrees at the edge), the frusta and the centre of mass
following them, and each motion played back with its joint torques read out (N·m). Imports the
design, dynamics and gaze stages.

Modules: :mod:`~.motions`, :mod:`~.app`.
"""

from .app import HeadViewer, PortInUse
from .motions import Motion, default_motions, study_motion

__all__ = ["HeadViewer", "Motion", "PortInUse", "default_motions", "study_motion"]
