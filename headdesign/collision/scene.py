"""A collision model's objects as a 3-D scene (trimesh): what coal checks, where it checks it.

Each collision object (a coal box or mesh, named as the URDF's part) is a node, placed by
Pinocchio's ``updateGeometryPlacements`` at a configuration and moved by an optional offset in
its joint's frame (a part's placement tolerance on its link, as the clearance of variants moves
it); the closest pair's nearest points are a node of their own (``nearest_points``, a segment).
Metres, the model's base frame.
"""

from __future__ import annotations

import numpy as np

from .model import CollisionModel


def _mesh_of(geometry):
    """The coal shape as a trimesh mesh in its own frame."""
    import trimesh

    if hasattr(geometry, "halfSide"):
        return trimesh.creation.box(extents=2 * np.asarray(geometry.halfSide))
    if hasattr(geometry, "tri_indices"):
        v = np.asarray(geometry.vertices(), dtype=float)
        f = np.array([[t[0], t[1], t[2]] for t in (geometry.tri_indices(i) for i in range(geometry.num_tris))], dtype=np.int64)
        return trimesh.Trimesh(v, f, process=False)
    raise TypeError(f"no mesh for a coal {type(geometry).__name__}")


def collision_scene(cm: CollisionModel, q, offsets_m: np.ndarray | None = None, nearest=None):
    """The objects of ``cm`` at configuration ``q`` (rad), object ``g`` moved by
    ``offsets_m[g]`` (m, its joint's frame; default none), as a trimesh Scene: a node per
    object named as it; ``nearest`` (two points, m, base frame) drawn as a segment."""
    import trimesh

    cm.place(q, offsets_m)
    out = trimesh.Scene()
    for g, obj in enumerate(cm.geom_model.geometryObjects):
        T = np.asarray(cm.geom_data.oMg[g].homogeneous)
        out.add_geometry(_mesh_of(obj.geometry), node_name=obj.name, geom_name=obj.name, transform=T)
    if nearest is not None and all(p is not None for p in nearest):
        out.add_geometry(trimesh.load_path(np.array([nearest[0], nearest[1]], dtype=float)), node_name="nearest_points",
                         geom_name="nearest_points")
    return out
