"""The collision stage (after dynamics, before servo): self-collision and clearance of a head
(or any robot) from its URDF.

Takes in a design (from :mod:`headdesign.design`, through its generated URDF) or any URDF file
with its meshes and, optionally, an SRDF. Gives out a :class:`CollisionModel` (Pinocchio's
``GeometryModel`` with coal shapes, reduced to the studied joints, the checked pairs and why
every other pair is not checked), the signed distances of the checked pairs at a
configuration, the :class:`Clearance` along a motion and the :class:`UsableRange` of a joint
before two parts touch. Imports :mod:`headdesign.design` and :mod:`headdesign.dynamics` of the
stages.

Modules: :mod:`~.model` (building the model; the pair rule), :mod:`~.clearance` (clearance
along configurations, usable joint ranges), :mod:`~.scene` (the objects as a trimesh scene, for
a 3-D model of what fails).
"""

from .clearance import (Clearance, RangeEnd, UsableRange, VariantClearance, clearance_along, clearance_of_variants,
                        path_configurations, usable_range)
from .model import CONTACT_M, CollisionModel, collision_model_for_design, collision_model_from_urdf
from .scene import collision_scene

__all__ = [
    "CONTACT_M",
    "Clearance", "CollisionModel", "RangeEnd", "UsableRange", "VariantClearance",
    "clearance_along", "clearance_of_variants", "collision_model_for_design", "collision_scene", "collision_model_from_urdf", "path_configurations",
    "usable_range",
]
