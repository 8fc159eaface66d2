"""Stage 6, the drawings: each design as an engineer checks it before its numbers, in
orthographic front, side and top views.

Takes in a design (its URDF's own visual geometry through :mod:`headdesign.design.scene3d`),
its Pinocchio model (:mod:`headdesign.dynamics`: joint axes, the tilt load's centre of mass,
the optical frames) and its collision model (:mod:`headdesign.collision`: the smallest
clearance). Gives out :class:`Drawing`: the figure (matplotlib, no OpenGL context: triangles
projected and drawn far to near) and the numbers it shows. Imports the design, dynamics and
collision stages.

Modules: :mod:`~.views`.
"""

from .views import Drawing, draw_design

__all__ = ["Drawing", "draw_design"]
