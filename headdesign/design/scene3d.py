"""A design assembled as a 3-D scene, for any viewer: every link's visual geometry (the URDF's
own, as yourdfpy loads it into trimesh: boxes, cylinders, meshes), placed at a joint state by
the URDF's forward kinematics, in metres.

Written as GLB (glTF binary: one node per link that has geometry, named as the link, its
transform the link's pose, its mesh in the link's frame) or as STL (one mesh in the base frame:
STL has no nodes). Both store vertices as float32, as their formats prescribe (glTF's POSITION
accessor, STL's facets): a coordinate 0.3 m from its frame is kept to 1.2e-8 m; the GLB's node
transforms are doubles. Of a :class:`~headdesign.design.UrdfDesign`, its own URDF and meshes
(``package://`` resolved in its ``package_dirs``), its joints named by their roles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import DesignError

FORMATS = ("glb", "stl")


def loaded_urdf(design):
    """yourdfpy's URDF of the design, meshes loaded; ``{role: URDF joint name}``."""
    import yourdfpy

    from .urdf_design import UrdfDesign, resolve_mesh

    if isinstance(design, UrdfDesign):
        path = design.geometry_urdf()

        def handler(fname, path=path):
            found = resolve_mesh(fname, path, design.package_dirs)
            return str(found) if found is not None else fname

        names = dict(design.joint_map)
    else:
        from .urdf import materialized_urdf

        path = materialized_urdf(design)
        handler = None  # yourdfpy's own: mesh paths relative to the URDF
        names = None
    extra = {"filename_handler": handler} if handler else {}
    try:
        u = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=True, load_collision_meshes=False, **extra)
    except Exception as e:  # yourdfpy raises several exception types
        raise DesignError(design.source_file, "urdf", f"its geometry does not load in yourdfpy: {e}") from None
    return u, names or {j: j for j in u.actuated_joint_names}


def assembled_scene(design, q_rad: dict | None = None):
    """The design at joint angles ``q_rad`` ({joint: rad}, joints by the design's names; the
    others at 0) as a trimesh Scene: one node per link with visual geometry, named as the link."""
    import trimesh

    u, names = loaded_urdf(design)
    q_rad = dict(q_rad or {})
    unknown = sorted(set(q_rad) - set(names))
    if unknown:
        raise DesignError(design.source_file, "joints", f"no joint {unknown[0]!r} in design {design.name!r}; it has "
                                                        f"{', '.join(names)}")
    for j, v in q_rad.items():
        lim = u.joint_map[names[j]].limit
        if lim is not None and lim.lower is not None and lim.upper is not None and not lim.lower - 1e-12 <= v <= lim.upper + 1e-12:
            raise DesignError(design.source_file, f"joints.{j}", f"{np.degrees(v):.6g} deg is outside its range "
                                                               f"[{np.degrees(lim.lower):.6g}, {np.degrees(lim.upper):.6g}] deg")
    u.update_cfg({names[j]: float(v) for j, v in q_rad.items()})
    g = u.scene.graph
    by_link: dict[str, list] = {}
    for node in g.nodes_geometry:
        link = g.transforms.parents[node]
        by_link.setdefault(link, []).append(node)
    out = trimesh.Scene()
    for link in u.robot.links:
        nodes = by_link.get(link.name)
        if not nodes:
            continue
        T_link = g.get(link.name)[0]
        inv = np.linalg.inv(T_link)
        parts = []
        for node in nodes:
            T_node, geom = g.get(node)
            m = u.scene.geometry[geom].copy()
            m.apply_transform(inv @ T_node)  # into the link's frame
            parts.append(m)
        mesh = trimesh.util.concatenate(parts)
        out.add_geometry(mesh, node_name=link.name, geom_name=link.name, transform=T_link)
    return out


def scene_bytes(scene, fmt: str) -> bytes:
    """The scene as GLB (its nodes) or STL (one mesh in the base frame), bytes."""
    import trimesh

    if fmt == "glb":
        return scene.export(file_type="glb")
    if fmt == "stl":
        return trimesh.util.concatenate(scene.dump()).export(file_type="stl")
    raise ValueError(f"format {fmt!r}: one of {FORMATS}")


def model_path(design, out_dir: str | Path, fmt: str) -> Path:
    return Path(out_dir) / f"{design.name}.{fmt}"
