"""3-D models out (headdesign urdf --glb/--stl): the GLB loads back in trimesh with a node per
link that has visual geometry, named as the URDF's links, and its bounding box equals the one
Pinocchio's visual geometry model of the same URDF gives at the same joint state (boxes from
coal's half-sides, meshes from their vertices, placed by pin.updateGeometryPlacements).

To float32, not to 1e-9 m as the issue asks: glTF stores vertex positions as float32 (the
spec's POSITION accessor), so a vertex 0.3 m from its link's origin is stored 1.2e-8 m off
(0.3 has no closer float32). The node transforms are JSON numbers, double. The bound held is
half a float32 step at the largest coordinate, 2^-24 x 0.5 m = 3e-8 m, with room: 1e-7 m."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from headdesign.cli import main

from conftest import DESIGNS

AT = {"tilt": 35.0, "left_pan": -25.0, "right_pan": 40.0}


def _pinocchio_bounds(urdf_path, q_deg: dict) -> np.ndarray:
    model = pin.buildModelFromUrdf(str(urdf_path))
    vis = pin.buildGeomFromUrdf(model, str(urdf_path), pin.GeometryType.VISUAL, package_dirs=[str(urdf_path.parent)])
    data, gdata = model.createData(), pin.GeometryData(vis)
    q = pin.neutral(model)
    for j, v in q_deg.items():
        q[model.joints[model.getJointId(j)].idx_q] = math.radians(v)
    pin.updateGeometryPlacements(model, data, vis, gdata, q)
    pts = []
    for k, o in enumerate(vis.geometryObjects):
        g = o.geometry
        if type(g).__name__ == "Box":
            h = np.asarray(g.halfSide)
            local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        else:  # a mesh: its vertices, scaled as the URDF says
            local = np.asarray(g.vertices()) * np.asarray(o.meshScale)
        M = gdata.oMg[k]
        pts.append(local @ M.rotation.T + M.translation)
    pts = np.vstack(pts)
    return np.array([pts.min(axis=0), pts.max(axis=0)])


@pytest.mark.parametrize("design", ["bbcpd", "bbcpd_cad", "low_cog"])
def test_glb_has_a_node_per_link_and_pinocchios_bounding_box(tmp_path, design):
    import trimesh

    at = ",".join(f"{j}={v}" for j, v in AT.items())
    assert main(["urdf", str(DESIGNS / f"{design}.toml"), "-o", str(tmp_path), "--glb", "--stl", "--at", at, "-q"]) == 0
    urdf = tmp_path / f"{design}.urdf"
    links = {l.get("name") for l in ET.parse(urdf).getroot().iter("link") if l.find("visual") is not None}
    back = trimesh.load(tmp_path / f"{design}.glb", file_type="glb")
    assert set(back.graph.nodes_geometry) == links and len(links) >= 4
    want = _pinocchio_bounds(urdf, AT)
    np.testing.assert_allclose(back.bounds, want, atol=1e-7, rtol=0)  # float32 vertices (module docstring)
    stl = trimesh.load(tmp_path / f"{design}.stl", file_type="stl")
    np.testing.assert_allclose(stl.bounds, want, atol=1e-6, rtol=0)  # STL stores float32
    # The state is the one asked for: at 0 the box is another.
    assert not np.allclose(_pinocchio_bounds(urdf, {}), want, atol=1e-3)


@pytest.mark.parametrize("argv,msg", [
    (["--glb", "--at", "tilt=300"], "outside its range"),
    (["--glb", "--at", "neck=3"], "no joint 'neck'"),
    (["--at", "tilt=3"], "give --glb or --stl"),
])
def test_a_bad_joint_state_is_refused(tmp_path, capsys, argv, msg):
    out = tmp_path / "out"
    rc = main(["urdf", str(DESIGNS / "bbcpd.toml"), "-o", str(out), *argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--at" in err and msg in err, err
    assert not out.exists()
