"""Where the parts are and what the tilt load weighs, computed by hand from the design files'
numbers (box formulas and the parallel-axis theorem, none of headdesign's assembly or inertia
code), against the generated URDF (read by yourdfpy), Pinocchio's frames and RNEA, and the
Fig. 12 fit.

The frames (README, Sec. 3 of the paper): in the tilt link the origin is on the tilt axis, z
up; the frame's bottom (the top face of its bottom bar) is ``H = tilt_axis_height_m`` below
it. The left pan servo stands on the bottom bar; in the BBCPD the right one hangs upside down
from the top bar, in the low-CoG device it stands like the left. Each pose module sits on its
servo's shaft and the camera's optical centre is ``optical_center_height_m`` above the frame's
bottom, on the pan axis, ``pan_offset_m`` either side of the centre.
"""

from __future__ import annotations

import io
import math

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from headdesign.design import build_urdf
from headdesign.dynamics import build_head_model, build_ramp_cruise, compute_readouts

G = 9.81  # Pinocchio's default gravity, m/s^2


def hand_parts(d):
    """{part: (mass kg, size (x, y, z) m, centre (x, y, z) m in the tilt link)} of the tilt load
    at pans 0, and the joint placement of each pan link in the tilt link."""
    c, lay = d.catalogue, d.layout
    H, p, h_oc = lay.tilt_axis_height_m, lay.pan_offset_m, lay.optical_center_height_m
    fr, sv, pm, cam = c.transmission_frame, c.servo, c.pose_module, c.camera
    x0, y0, z0 = fr.size_m
    t = fr.bar_thickness_m
    inner_h = z0 - 2 * t
    zf = -H + inner_h / 2  # the frame's box centre
    bars = {"bottom": ((x0, y0, t), (0, 0, zf - (z0 - t) / 2)), "top": ((x0, y0, t), (0, 0, zf + (z0 - t) / 2)),
            "left": ((x0, t, z0 - 2 * t), (0, (y0 - t) / 2, zf)), "right": ((x0, t, z0 - 2 * t), (0, -(y0 - t) / 2, zf))}
    vol = {k: np.prod(s) for k, (s, _) in bars.items()}
    parts = {f"frame_{k}": (fr.mass_kg * vol[k] / sum(vol.values()), s, ctr) for k, (s, ctr) in bars.items()}
    s_z, m_z = sv.size_m[2], pm.size_m[2]
    upside_down = {"left": False, "right": d.principle == "center_symmetric"}
    for side, y in (("left", p), ("right", -p)):
        down = upside_down[side]
        shaft = -H + inner_h - s_z if down else -H + s_z  # the shaft's end, where the pan link starts
        k = -1.0 if down else 1.0
        parts[f"{side}_pan_servo"] = (sv.mass_kg, sv.size_m, (0, y, shaft - k * s_z / 2))
        parts[f"{side}_pose_module"] = (pm.mass_kg, pm.size_m, (0, y, shaft + k * m_z / 2))
        oc = np.array([0.0, y, -H + h_oc])
        box = oc - (np.diag([1, -1, -1]) if down else np.eye(3)) @ np.asarray(cam.optical_center_m)
        parts[f"{side}_camera"] = (cam.mass_kg, cam.size_m, tuple(box))
        parts[f"{side}_shaft"] = (0.0, (0, 0, 0), (0, y, shaft))
    return parts


def hand_tilt_load(d):
    """(m, CoM height above the tilt axis, J about the tilt axis) of the load, by hand."""
    parts = [v for k, v in hand_parts(d).items() if not k.endswith("_shaft")]
    m = sum(pm for pm, _, _ in parts)
    z = sum(pm * c[2] for pm, _, c in parts) / m
    J = sum(pm * (s[0] ** 2 + s[2] ** 2) / 12 + pm * (c[0] ** 2 + c[2] ** 2) for pm, s, c in parts)
    return m, z, J


def test_parts_sit_where_the_layout_puts_them(design):
    """Every part's box in the generated URDF, placed in the tilt link through its joint, is
    where the layout says; the optical frames are on the pan axes at the optical-centre height."""
    urdf = yourdfpy.URDF.load(io.BytesIO(build_urdf(design).encode()), build_scene_graph=False, load_meshes=False)
    want = hand_parts(design)
    for side in ("left", "right"):
        jnt = urdf.joint_map[f"{side}_pan"]
        np.testing.assert_allclose(jnt.origin[:3, 3], want[f"{side}_shaft"][2], atol=1e-9,
                                   err_msg=f"{side} pan shaft is not where the layout puts it")
        visuals = {v.name: v for v in urdf.link_map[f"{side}_camera"].collisions}
        for part in ("camera", "pose_module"):
            got = (jnt.origin @ visuals[f"{side}_{part}"].origin)[:3, 3]
            np.testing.assert_allclose(got, want[f"{side}_{part}"][2], atol=1e-9,
                                       err_msg=f"{design.name}: the {side} {part} is not where the layout puts it")
    frame_visuals = {v.name: v for v in urdf.link_map["transmission_frame"].collisions}
    for side in ("left", "right"):
        np.testing.assert_allclose(frame_visuals[f"{side}_pan_servo"].origin[:3, 3], want[f"{side}_pan_servo"][2], atol=1e-9)
    head = build_head_model(design)
    pin.forwardKinematics(head.model, head.data, head.neutral())
    pin.updateFramePlacements(head.model, head.data)
    lay = design.layout
    for side, y in (("left", lay.pan_offset_m), ("right", -lay.pan_offset_m)):
        oMf = head.data.oMf[head.model.getFrameId(f"{side}_camera_optical")]
        np.testing.assert_allclose(oMf.translation, [0.0, y, lay.tilt_axis_above_base_m - lay.tilt_axis_height_m + lay.optical_center_height_m],
                                   atol=1e-9, err_msg=f"{side} optical centre misplaced")


def test_fig12_torques_are_eq3_of_the_hand_mass_properties(design):
    """The paper's run from rest: at 0 deg only J·alpha acts, at 90 deg (cruising) only m·g·D.
    J, m and the CoM height computed by hand; the torques by Pinocchio's RNEA on the URDF."""
    m, z, J = hand_tilt_load(design)
    head = build_head_model(design)
    tr = build_ramp_cruise("tilt", math.pi / 3, 0.5, math.radians(90), joints=head.joint_names)
    got = compute_readouts(head, tr, "tilt", [0, 90])
    alpha = (math.pi / 3) / 0.5
    assert got["0"] == pytest.approx(J * alpha, rel=1e-9), f"{design.name}: tilt torque at 0 deg is not J·alpha of the hand-computed J"
    assert abs(got["90"]) == pytest.approx(m * G * abs(z), rel=1e-9), f"{design.name}: tilt torque at 90 deg is not m·g·D of the hand-computed load"


def test_the_fit_recovers_masses_it_did_not_see(root, tmp_path, bbcpd, low_cog):
    """Paper numbers made by hand (Eq. 3 of the hand mass properties) for known masses and shaft
    heights: the fit, started elsewhere, finds those values."""
    from headdesign.checks import load_study, run_fig12

    known = {"catalogue.transmission_frame.mass_kg": 0.42, "catalogue.pose_module.mass_kg": 0.71,
             "bbcpd": 0.1835, "low_cog": 0.2710}
    alpha = (math.pi / 3) / 0.5
    paper = {}
    for d in (bbcpd, low_cog):
        dd = d.with_values({"catalogue.transmission_frame.mass_kg": known["catalogue.transmission_frame.mass_kg"],
                            "catalogue.pose_module.mass_kg": known["catalogue.pose_module.mass_kg"],
                            "layout.tilt_axis_height_m": known[d.name]})
        m, z, J = hand_tilt_load(dd)
        paper[d.name] = (J * alpha, m * G * abs(z))
    text = (root / "studies" / "fig12.toml").read_text()
    text = text.replace('unit = "N·mm"', 'unit = "N·m"')
    text = text.replace('bbcpd = { "0" = 46.9, "90" = 49.5 }', 'bbcpd = {{ "0" = {:.17g}, "90" = {:.17g} }}'.format(*paper["bbcpd"]))
    text = text.replace('low_cog = { "0" = 129.8, "90" = 3565.8 }', 'low_cog = {{ "0" = {:.17g}, "90" = {:.17g} }}'.format(*paper["low_cog"]))
    p = tmp_path / "fig12.toml"
    p.write_text(text.replace('"designs/', f'"{root}/studies/designs/'))
    res = run_fig12(load_study(p))
    got = {(q["path"], q["design"]): q["value"] for q in res.fit["parameters"]}
    assert got[("catalogue.transmission_frame.mass_kg", "all")] == pytest.approx(0.42, rel=1e-5)
    assert got[("catalogue.pose_module.mass_kg", "all")] == pytest.approx(0.71, rel=1e-5)
    assert got[("layout.tilt_axis_height_m", "bbcpd")] == pytest.approx(0.1835, rel=1e-5)
    assert got[("layout.tilt_axis_height_m", "low_cog")] == pytest.approx(0.2710, rel=1e-5)
