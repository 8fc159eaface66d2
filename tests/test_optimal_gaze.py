"""Seed 002's optimal binocular gaze: LBIN, the BVP, its independent check, the lookup table.

Independent truths: the identities of the geometry (Mᵀ M = 4 G, the gaze map against its
inverse, two charts of one manifold, the metric's closed form); a second implementation that
shares nothing with the BVP but the problem (direct transcription in the other chart); the
first integral of an autonomous optimal control problem (the Hamiltonian is constant); the
torque history replayed through the plant lands on the target; the mirror symmetry of the
two eyes (torques are axial vectors); barycentric interpolation is exact for linear fields.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from headdesign.optimal_gaze import lut as LUT
from headdesign.optimal_gaze.lbin import E, Model, PaperChart, PlaneChart, gaze, gaze_error_rad
from headdesign.optimal_gaze.shift import _hamiltonian, replay, solve_shift
from headdesign.optimal_gaze.transcription import transcribe

HEADDESIGN = str(Path(sys.executable).with_name("headdesign"))
C0 = (1.0, 2.0, 1.0)
EXAMPLES = {"example_2": (5.7, -0.5, 2.3), "example_3": (6.0, 0.0, 4.0)}

points = st.tuples(st.floats(0.3, 6.0), st.floats(-3.0, 3.0), st.floats(0.8, 6.0))


@pytest.fixture(scope="module")
def shifts():
    return {name: solve_shift(C0, D) for name, D in EXAMPLES.items()}


# --------------------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(points)
def test_two_charts_of_one_manifold(P):
    """Both charts put both eyes' gaze on P (the gaze map against its inverse), with the same
    quaternions, and each is Listing's rotation for its eye's direction to P (scipy: the turn
    about z × g by the angle between them, which turns +z onto g); Eq. 13's φR is the right eye's
    own angle; the gazes are coplanar with the eyes' axis (Eq. 10)."""
    from scipy.spatial.transform import Rotation

    pc, pl = PaperChart(), PlaneChart()
    x, y = pc.from_point(P), pl.from_point(P)
    assert np.allclose(pc.point(x), P, atol=1e-9) and np.allclose(pl.point(y), P, atol=1e-9)
    qa, qb = pc.q(x), pl.q(y)
    assert np.allclose(qa, qb, atol=1e-12)
    z = np.array([0.0, 0.0, 1.0])
    for qe, centre in ((qa[:4], np.zeros(3)), (qa[4:], E)):
        g = (np.asarray(P) - centre) / np.linalg.norm(np.asarray(P) - centre)
        axis = np.cross(z, g)
        L = Rotation.from_rotvec(axis / np.linalg.norm(axis) * math.acos(g[2]))
        got = Rotation.from_quat([qe[1], qe[2], qe[3], qe[0]])
        assert (got.inv() * L).magnitude() < 1e-9
        assert np.allclose(got.apply(z), g, atol=1e-12)
    gR = (np.asarray(P) - E) / np.linalg.norm(np.asarray(P) - E)
    assert pc.phi_R(x) == pytest.approx(math.atan2(math.hypot(gR[0], gR[1]), gR[2]), abs=1e-12)
    assert abs(np.linalg.det(np.column_stack((gaze(qa[:4]), gaze(qa[4:]), E)))) < 1e-12


@settings(max_examples=30, deadline=None)
@given(points)
def test_metric_identities(P):
    """Mᵀ M = 4 G (Eq. 19) in both charts; the paper chart's metric in closed form,
    diag(sin²(φL/2), ¼, sin²(φR/2)) + ¼ ∇φR ∇φRᵀ (derived by hand from Eq. 12-14); the
    quaternions' derivatives against central differences."""
    for chart in (PaperChart(), PlaneChart()):
        x = chart.from_point(P)
        m = Model(chart)
        G, M = m.G(x), m.M(x)
        assert np.allclose(M.T @ M, 4 * G, atol=1e-12)
        h = 1e-6
        fd = np.stack([(chart.q(x + h * e) - chart.q(x - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
        assert np.allclose(chart.dq(x), fd, atol=1e-8)
    pc = PaperChart()
    x = pc.from_point(P)
    g = pc.grad_phi_R(x)
    closed = np.diag([math.sin(x[1] / 2) ** 2, 0.25, math.sin(pc.phi_R(x) / 2) ** 2]) + 0.25 * np.outer(g, g)
    assert np.allclose(Model(pc).G(x), closed, atol=1e-12)


def test_christoffel_symbols_make_geodesics_of_the_quaternions_metric():
    """A path solving ẍ = −Γ(ẋ, ẋ) with the package's Γ is a geodesic of the metric the
    quaternions induce, checked with the quaternions alone (``chart.q``, differenced in time;
    neither G nor Γ): |q̇| is constant along it, and its energy ∫|q̇|² is stationary under a
    variation that keeps its ends (while a path that is not a geodesic, the straight line in
    the chart's coordinates between the same ends, is not)."""
    from scipy.integrate import solve_ivp

    for chart, P in ((PaperChart(), (3.0, 0.4, 2.5)), (PlaneChart(), (1.0, -0.5, 2.0))):
        m = Model(chart)
        x0 = chart.from_point(P)
        v0 = np.array([0.4, -0.3, 0.5])
        sol = solve_ivp(lambda t, y: np.concatenate((y[3:], m.acceleration(y[:3], y[3:], np.zeros(3)))), (0, 1),
                        np.concatenate((x0, v0)), method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
        t = np.linspace(0, 1, 2001)
        x = sol.sol(t)[:3]

        def energy(path):
            dq = np.diff(chart.q(path), axis=1) / np.diff(t)
            return np.sum(dq**2, axis=0), float(np.sum(dq**2) * (t[1] - t[0]))

        speed, E0 = energy(x)
        assert np.ptp(speed) < 1e-5 * speed.mean()
        eta = np.sin(np.pi * t) * np.array([[1.0], [-0.7], [0.4]])
        eps = 1e-4
        dE = (energy(x + eps * eta)[1] - energy(x - eps * eta)[1]) / (2 * eps)
        line = x[:, :1] + (x[:, -1:] - x[:, :1]) * t
        dE_line = (energy(line + eps * eta)[1] - energy(line - eps * eta)[1]) / (2 * eps)
        assert abs(dE) < 1e-5 * E0 and abs(dE_line) > 1e-3 * E0, (abs(dE) / E0, abs(dE_line) / E0)


# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(EXAMPLES))
def test_examples_bvp_and_transcription_agree(shifts, name):
    """Examples 2 and 3: the BVP (paper chart, costates, solve_bvp) and the direct
    transcription (plane chart, no costates) agree on T(0) and the cost to 1e-6; so does the
    BVP posed in the other chart (the optimum does not depend on the coordinates)."""
    s, D = shifts[name], EXAMPLES[name]
    tr = transcribe(C0, D)
    assert np.max(np.abs(tr.T0 - s.T0)) < 1e-6 and abs(tr.cost - s.cost) < 1e-6
    assert np.max(np.abs(tr.T1 - s.T1)) < 1e-6
    other = solve_shift(C0, D, chart=PlaneChart())
    assert np.max(np.abs(other.T0 - s.T0)) < 1e-7 and abs(other.cost - s.cost) < 1e-9


@pytest.mark.parametrize("seed", [3, 4])
def test_shifts_not_in_the_paper_agree_with_the_independent_method(seed):
    rng = np.random.default_rng(seed)
    C = (rng.uniform(0.5, 4), rng.uniform(-2, 3), rng.uniform(1, 5))
    D = (rng.uniform(0.5, 4), rng.uniform(-2, 3), rng.uniform(1, 5))
    s, tr = solve_shift(C, D), transcribe(C, D)
    assert np.max(np.abs(tr.T0 - s.T0)) < 1e-6 and abs(tr.cost - s.cost) < 1e-6, (C, D)


def test_solution_identities(shifts):
    """Along Example 2's solution: the Hamiltonian is constant (an autonomous problem's first
    integral); ∫½|T|² of the torque equals the cost the BVP integrated; the torque history
    replayed through the plant (Eq. 30) fixates D and leaves the eyes at rest there (the BVP's
    own end conditions are what solve_bvp imposes: not checked)."""
    s = shifts["example_2"]
    t = np.linspace(0, 1, 201)
    x, dx, L1, L2 = s.state(t)
    H = _hamiltonian(s.model, x, dx, L1, L2)
    assert np.ptp(H) < 1e-6 * np.max(np.abs(H))
    xg, wg = np.polynomial.legendre.leggauss(80)
    T = s.torque((xg + 1) / 2)
    assert np.sum(wg / 2 * 0.5 * np.sum(T**2, axis=0)) == pytest.approx(s.cost, rel=1e-7)
    sol, q = replay(C0, lambda tt: s.torque(tt)[:, 0])
    assert math.degrees(gaze_error_rad(q, EXAMPLES["example_2"])) < 1e-5
    assert np.allclose(sol.y[3:, -1], 0, atol=1e-6) and np.max(np.abs(sol.y[3:])) > 0.1  # moved, and stopped


def test_mirror_symmetry_swaps_the_eyes():
    """Reflecting the scene in the plane y = ½ swaps the eyes; torques are axial vectors, so
    the mirrored shift's left torque is the right one's with x and z negated, and the cost is
    the same."""
    C, D = (2.0, 1.8, 2.0), (3.0, -0.5, 3.0)
    m = lambda p: (p[0], 1 - p[1], p[2])  # noqa: E731
    a, b = solve_shift(C, D), solve_shift(m(C), m(D))
    flip = np.array([-1.0, 1.0, -1.0])
    assert b.cost == pytest.approx(a.cost, rel=1e-8)
    assert np.allclose(b.T0[:3], flip * a.T0[3:], atol=1e-6) and np.allclose(b.T0[3:], flip * a.T0[:3], atol=1e-6)


def test_small_shifts_are_nearly_linear():
    """Sec. 5's straight lines: the nonlinearity is the Christoffel term, second order in the
    velocity against the first-order acceleration, so the linearity error is proportional to
    the shift's size: halving a small shift halves it (ratio ½ to first order)."""
    D = np.array([2.0, 0.5, 3.0])
    v = np.array([0.6, -0.8, 0.5])
    e = [solve_shift(D, D + k * v).linearity_error() for k in (0.1, 0.05)]
    assert e[1] / e[0] == pytest.approx(0.5, abs=0.05), e


# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,paper", [
    ("example_2", [(5, -1, 2), (7, -1, 2), (7, 1, 2), (7, 1, 4)]),   # Sec. 6.2, Example 2
    ("example_3", [(5, -1, 2), (5, -1, 4), (7, -1, 4), (7, 1, 4)]),  # Example 3, on a face
])
def test_the_pyramids_of_examples_2_and_3_are_the_papers(name, paper):
    _, corners, mu = LUT.pyramid_of(EXAMPLES[name], (5, -1, 2), 2.0)
    assert sorted(map(tuple, corners.tolist())) == sorted(map(lambda c: tuple(map(float, c)), paper))
    assert np.all(mu >= -1e-12) and np.allclose(mu @ corners, EXAMPLES[name])


@settings(max_examples=200, deadline=None)
@given(st.tuples(*[st.floats(0, 1)] * 3))
def test_six_pyramids_tile_the_cube(u):
    """Every point of the cube is in its pyramid (weights ≥ 0, summing to 1, reproducing it);
    no other pyramid holds it as an interior point; each pyramid has a sixth of the volume."""
    i = LUT.pyramid_index(u)
    mu = LUT.weights(u, LUT.ARRAY_II[i])
    assert np.all(mu >= -1e-9) and np.allclose(mu @ LUT.ARRAY_II[i], u)
    gaps = [abs(a - b) for a, b in ((u[0], u[1]), (u[1], u[2]), (u[0], u[2]))] + [min(v, 1 - v) for v in u]
    if min(gaps) > 1e-6:  # strictly inside one pyramid (Theorem 1's distinct offsets, off the cube's faces)
        inside = [k for k in range(6) if np.all(LUT.weights(u, LUT.ARRAY_II[k]) > 1e-9)]
        assert inside == [i]


def test_each_pyramid_holds_a_sixth_of_the_cube():
    """Array II's pyramids by volume (|det|/6 each) and by where ``pyramid_index`` puts uniform
    random points of the cube (each a sixth, to 4 standard errors)."""
    for P in LUT.ARRAY_II:
        assert abs(np.linalg.det(P[1:] - P[0])) / 6 == pytest.approx(1 / 6)
    u = np.random.default_rng(0).uniform(0, 1, (3000, 3))
    share = np.bincount([LUT.pyramid_index(p) for p in u], minlength=6) / len(u)
    assert np.all(np.abs(share - 1 / 6) < 4 * math.sqrt(1 / 6 * 5 / 6 / len(u))), share


@settings(max_examples=50, deadline=None)
@given(st.tuples(st.floats(5, 7), st.floats(-1, 1), st.floats(2, 4)))
def test_the_lookup_is_exact_for_a_linear_field(D):
    """Barycentric interpolation reproduces any affine T0(D) (a closed form), at corners too."""
    A = np.arange(18.0).reshape(6, 3) / 7 - 1
    b = np.linspace(-1, 1, 6)
    shape = (2, 2, 2)
    lower = np.array([5.0, -1.0, 2.0])
    T0 = np.empty((3, 3, 3, 6))
    for idx in np.ndindex(3, 3, 3):
        T0[idx] = A @ (lower + np.array(idx)) + b
    table = LUT.LookupTable(np.array(C0), lower, 1.0, shape, T0)
    _, _, T = table.lookup(D)
    assert np.allclose(T, A @ np.asarray(D) + b, atol=1e-12)
    with pytest.raises(ValueError, match="outside"):
        table.lookup((8.0, 0.0, 3.0))


# --------------------------------------------------------------------------------------------
def test_optimal_gaze_cli_writes_the_issue_json(tmp_path):
    """The command on a small study, from another folder: the JSON's fields; the shift outside
    the table gets null lookup fields."""
    study = tmp_path / "og.toml"
    study.write_text('''schema_version = 1
kind = "optimal_gaze"
[shifts.example_2]
C = [1.0, 2.0, 1.0]
D = [5.7, -0.5, 2.3]
[shifts.elsewhere]
C = [2.0, 0.0, 3.0]
D = [1.0, 1.5, 2.0]
[lut]
C = [1.0, 2.0, 1.0]
lower = [5.0, -1.0, 2.0]
upper = [7.0, 1.0, 4.0]
edge = 2.0
error_map = 1
''')
    out = tmp_path / "out" / "og.json"
    r = subprocess.run([HEADDESIGN, "optimal-gaze", str(study), "--json", str(out), "--workers", "1", "-q"], cwd=tmp_path.parent,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "Warning" not in r.stderr, r.stderr  # a one-sample error map is drawn without matplotlib's identical-limits warning
    d = json.loads(out.read_text())
    s = d["shifts"]["example_2"]
    assert {"C", "D", "T0", "T1", "cost", "linearity_error", "pyramid", "weights", "lut_gaze_error_deg"} <= set(s)
    assert len(s["T0"]) == 6 and len(s["pyramid"]) == 4 and len(s["weights"]) == 4
    assert s["pyramid"] == [[5.0, -1.0, 2.0], [7.0, -1.0, 2.0], [7.0, 1.0, 2.0], [7.0, 1.0, 4.0]]
    e = d["shifts"]["elsewhere"]
    assert e["pyramid"] is None and e["weights"] is None and e["lut_gaze_error_deg"] is None and e["cost"] > 0
    assert {"cells", "max_gaze_error_deg", "lookup_s", "bvp_s", "speedup"} <= set(d["lut"])
    assert d["lut"]["cells"] == 1 and d["lut"]["lookup_s"] > 0  # the speed ratio is benchmarks/optimal_gaze.py's
    assert (out.parent / "og_shifts.png").is_file() and (out.parent / "og_error_map.png").is_file()


# --------------------------------------------------------------------------------------------
from headdesign.optimal_gaze import gimbal as GB  # noqa: E402


def _urdf(axes, inertia=0.25) -> str:
    """A gimbal written here: revolute joints about ``axes`` (each in the frame the previous
    joint turns), massless links between them, the eye (mass 1, isotropic inertia) at the centre."""
    link = '<link name="{}"><inertial><mass value="{}"/><inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    links = [link.format(f"l{k}", 0.0, i=0.0) for k in range(len(axes))] + [link.format("eye", 1.0, i=inertia)]
    names = [f"l{k}" for k in range(len(axes))] + ["eye"]
    joints = [f'<joint name="j{k}" type="revolute"><parent link="{names[k]}"/><child link="{names[k + 1]}"/><axis xyz="{a}"/>'
              f'<limit lower="-3.1" upper="3.1" effort="100" velocity="100"/></joint>' for k, a in enumerate(axes)]
    return '<?xml version="1.0"?><robot name="g">' + "".join(links + joints) + "</robot>"


TB_AXES, PAN_TILT_AXES, FICK_AXES = ("0 1 0", "1 0 0", "0 0 1"), ("0 1 0", "1 0 0"), ("1 0 0", "0 1 0")


def _pin(axes):
    import pinocchio as pin

    model = pin.buildModelFromXML(_urdf(axes))
    return model, model.createData()


def _axes_world(model, data, q):
    """Pinocchio's joint axes in the inertial frame (the angular rows of the eye's Jacobian,
    LOCAL_WORLD_ALIGNED): ω = J φ̇."""
    import pinocchio as pin

    pin.computeJointJacobians(model, data, np.asarray(q, float))
    return pin.getJointJacobian(model, data, model.njoints - 1, pin.LOCAL_WORLD_ALIGNED)[3:]


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.floats(-1.3, 1.3)] * 3))
def test_tait_bryan_quaternion_matches_its_axes(phi):
    """Eq. 43 (decided) against scipy: the rotation of ``q_y(φ1)•q_x(φ2)•q_z(φ3)`` is the
    intrinsic Y-X-Z Euler rotation; Eq. 49's columns are the joint axes in the inertial frame
    (Pinocchio's Jacobian of the same gimbal); G_TB = ¼ M_TBᵀ M_TB (Eq. 45); Eq. 50's φ3 puts it
    on Listing's law (no component of its rotation vector along the primary axis z), and
    Eq. 65 is Eq. 50's time derivative."""
    from scipy.spatial.transform import Rotation

    phi = np.asarray(phi)
    q = GB.tb_quaternion(phi)
    truth = Rotation.from_euler("YXZ", phi)
    assert (Rotation.from_quat([q[1], q[2], q[3], q[0]]).inv() * truth).magnitude() < 1e-12
    model, data = _pin(TB_AXES)
    assert np.allclose(GB.M_TB(phi), _axes_world(model, data, phi), atol=1e-12)
    assert np.allclose(GB.G_TB(phi), 0.25 * GB.M_TB(phi).T @ GB.M_TB(phi), atol=1e-14)
    p3 = GB.phi3_listing(phi[0], phi[1])
    assert abs(Rotation.from_euler("YXZ", [phi[0], phi[1], p3]).as_rotvec()[2]) < 1e-12
    h = 1e-6
    d1, d2 = 0.7, -0.4
    num = (GB.phi3_listing(phi[0] + h * d1, phi[1] + h * d2) - GB.phi3_listing(phi[0] - h * d1, phi[1] - h * d2)) / (2 * h)
    assert GB.dphi3_listing(phi[0], phi[1], d1, d2) == pytest.approx(num, abs=1e-7)


def test_gimbal_equations_agree_with_pinocchio():
    """Eq. 46-47 (Tait-Bryan) and Eq. 58 (pan-tilt, and the Fick order alike) against
    ``pin.aba`` on URDFs of the same gimbals written here, over random states and torques."""
    import pinocchio as pin

    rng = np.random.default_rng(1)
    for axes, f in ((TB_AXES, GB.tb_acceleration), (PAN_TILT_AXES, lambda q, v, t: GB.fick_acceleration(t)),
                    (FICK_AXES, lambda q, v, t: GB.fick_acceleration(t))):
        model, data = _pin(axes)
        n = len(axes)
        for _ in range(30):
            q, v, tau = rng.uniform(-1.2, 1.2, n), rng.uniform(-2, 2, n), rng.uniform(-1, 1, n)
            assert np.allclose(pin.aba(model, data, q, v, tau), f(q, v, tau), atol=1e-9), axes


def test_the_torque_transformer_makes_the_pan_tilt_follow_the_free_eye():
    """Fig. 12, both plants Pinocchio's: the free eye (the Tait-Bryan gimbal's ``pin.aba``,
    the external torque T mapped to its joints by its Jacobian) and the pan-tilt (``pin.aba`` of
    its own URDF) driven by the transformer's joint torques (Eq. 64, with the eye's φ̇3): pan and
    tilt follow the eye's φ1, φ2 from the same start."""
    import pinocchio as pin
    from scipy.integrate import solve_ivp

    eye, eye_d = _pin(TB_AXES)
    pt, pt_d = _pin(PAN_TILT_AXES)

    def T(t):
        return np.array([0.8 - 1.6 * t, -0.5 + t, 0.3 - 0.6 * t])

    def f(t, y):
        phi, dphi, psi, dpsi = y[0:3], y[3:6], y[6:8], y[8:10]
        tau = _axes_world(eye, eye_d, phi).T @ T(t)
        tau_fg = GB.transformer(phi, dphi, dphi[2], T(t))
        return np.concatenate((dphi, pin.aba(eye, eye_d, phi, dphi, tau), dpsi, pin.aba(pt, pt_d, psi, dpsi, tau_fg)))

    start = np.array([0.2, -0.1, GB.phi3_listing(0.2, -0.1)])
    y0 = np.concatenate((start, np.zeros(3), start[:2], np.zeros(2)))
    sol = solve_ivp(f, (0, 1), y0, method="DOP853", rtol=1e-11, atol=1e-12)
    assert np.max(np.abs(sol.y[6:8] - sol.y[0:2])) < 1e-8
    assert np.max(np.abs(sol.y[0:2, -1] - start[:2])) > 0.05  # it moved


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
def test_false_torsion_is_eq_50s_axial_angle(a, b):
    """A roll-free gimbal's roll against Listing (quaternion algebra) is the axial angle Eq. 50
    would have added, with the sign of the order: Fick (outer x) +2 atan(tan(a/2) tan(e/2)),
    the paper's order (outer y, Helmholtz) −2 atan(tan(φ1/2) tan(φ2/2))."""
    from headdesign.optimal_gaze.lbin import qmul

    for order, q, expected in (("fick", qmul(GB._axis_q(0, a), GB._axis_q(1, b)), 2 * math.atan(math.tan(a / 2) * math.tan(b / 2))),
                               ("helmholtz", qmul(GB._axis_q(1, a), GB._axis_q(0, b)), -GB.phi3_listing(a, b))):
        assert GB.false_torsion_rad(order, gaze(q)) == pytest.approx(expected, abs=1e-10)


def test_example_6_free_eyes_follow_only_with_the_coplanarity_reaction(shifts):
    """Each eye alone on SO(3) under its part of the optimal torque drifts off the LBIN gaze
    (the coplanarity reaction is missing): integrated here independently — an isotropic eye
    (inertia ¼) has no gyroscopic term, so ω(t) = 4∫T, and its orientation steps by scipy's
    exponential map — it ends where the package's replay says, about a degree off (README:
    1.0° for Example 2). Driven by the whole torque the constrained motion needs, it follows and
    stays on Listing's law."""
    from scipy.integrate import cumulative_trapezoid
    from scipy.spatial.transform import Rotation

    s = shifts["example_2"]
    r = GB.free_eye_replay(s, "left")
    assert r["with_reactions"]["max_gaze_deviation_deg"] < 1e-2 and r["with_reactions"]["max_torsion_deg"] < 1e-6
    t = np.linspace(0, 1, 4001)
    w = 4 * cumulative_trapezoid(s.torque(t)[:3], t, axis=1, initial=0)  # spatial ω of the left eye
    q0 = s.chart.q(s.x0)[:4]
    R = Rotation.from_quat([q0[1], q0[2], q0[3], q0[0]])
    for k in range(len(t) - 1):
        R = Rotation.from_rotvec(0.5 * (w[:, k] + w[:, k + 1]) * (t[k + 1] - t[k])) * R
    qf = s.chart.q(s.state(np.array([1.0]))[0][:, 0])[:4]
    g_lbin = Rotation.from_quat([qf[1], qf[2], qf[3], qf[0]]).apply([0, 0, 1])
    drift = math.degrees(math.acos(np.clip(R.apply([0, 0, 1]) @ g_lbin, -1, 1)))
    assert drift == pytest.approx(r["optimal_torque"]["final_gaze_deviation_deg"], abs=1e-3)
    assert 0.5 < drift < 2.0


# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def heads():
    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model

    from conftest import DESIGNS

    return {d: build_head_model(load_design(DESIGNS / f"{d}.toml")) for d in ("bbcpd", "low_cog")}


def _aim(head, q, P):
    """Both cameras' angular miss of P (rad) at joints q (model order), by Pinocchio."""
    import pinocchio as pin

    data = head.model.createData()
    pin.framesForwardKinematics(head.model, data, q)
    out = []
    for s in ("left", "right"):
        M = data.oMf[head.model.getFrameId(f"{s}_camera_optical")]
        r = np.asarray(P) - M.translation
        out.append(math.atan2(np.linalg.norm(np.cross(M.rotation[:, 2], r)), M.rotation[:, 2] @ r))
    return max(out), data


@pytest.mark.parametrize("design", ["bbcpd", "low_cog"])
def test_an_optimal_gaze_profile_aims_both_cameras_along_the_optimal_fixation_path(heads, design):
    """The design motion of a shift: both cameras on the fixation points at its ends (exactly,
    through the model's kinematics, whatever its cameras' offsets); in between, on the optimal
    fixation path at the same fraction of the time (scaled to the baseline) — that path here by
    the direct transcription, which shares nothing with the BVP the profile is built from; its
    duration the main sequence's 2.2 ms/deg + 21 ms of the larger camera rotation. (Its rest at
    both ends is the clamped spline's, by construction: not checked.)"""
    from headdesign.dynamics.gaze_shift import build_optimal_gaze, head_frame
    from headdesign.optimal_gaze.lbin import PlaneChart

    head = heads[design]
    A, B = np.array([0.8, 0.6, 0.7]), np.array([1.1, -0.4, 0.0])
    tr = build_optimal_gaze(A, B, head)
    perm = head.trajectory_columns(tr)
    T = tr.duration_s
    miss0, d0 = _aim(head, tr.q(0.0)[0][perm], A)
    z0 = [d0.oMf[head.model.getFrameId(f"{s}_camera_optical")].rotation[:, 2].copy() for s in ("left", "right")]
    miss1, d1 = _aim(head, tr.q(T)[0][perm], B)
    z1 = [d1.oMf[head.model.getFrameId(f"{s}_camera_optical")].rotation[:, 2].copy() for s in ("left", "right")]
    assert miss0 < 1e-9 and miss1 < 1e-9
    amplitude = max(math.degrees(math.acos(np.clip(a @ b, -1, 1))) for a, b in zip(z0, z1))
    assert T == pytest.approx(2.2e-3 * amplitude + 0.021, rel=1e-6)
    L, b, Rp = head_frame(head)
    chart = PlaneChart()
    from headdesign.optimal_gaze.transcription import _basis, _curve, transcribe

    Cp, Dp = Rp @ (A - L) / b, Rp @ (B - L) / b
    ind = transcribe(Cp, Dp, degree=10, quadrature=30)  # agrees with the BVP to 1e-8 rad along the path
    for u in (0.3, 0.5, 0.8):
        uu = np.array([u])
        psi = _curve(chart.from_point(Cp), chart.from_point(Dp), ind.coefficients, uu, _basis(ind.degree, uu))[0][:, 0]
        P = L + b * Rp.T @ chart.point(psi)
        assert _aim(head, tr.q(u * T)[0][perm], P)[0] < 1e-5


def test_optimal_gaze_profile_runs_in_a_torque_study(tmp_path):
    """``headdesign torque`` with an optimal_gaze profile, from another folder: its duration the
    file's, its torques Pinocchio's inverse dynamics (``pin.rnea``) along the profile."""
    from conftest import DESIGNS

    study = tmp_path / "og.toml"
    study.write_text(f'''schema_version = 1
kind = "torque"
[model]
design = "{(DESIGNS / "bbcpd.toml").as_posix()}"
[profile]
kind = "optimal_gaze"
from_m = [0.8, 0.6, 0.7]
to_m = [1.1, -0.4, 0.0]
duration_s = 0.5
''')
    r = subprocess.run([HEADDESIGN, "torque", str(study), "--json", str(tmp_path / "t.json")], cwd=tmp_path.parent,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp_path / "t.json").read_text())
    assert d["duration_s"] == pytest.approx(0.5)
    # the torques the study reports are the profile's inverse dynamics: pin.rnea at its samples
    import pinocchio as pin

    from headdesign.design import load_design
    from headdesign.dynamics import build_head_model
    from headdesign.dynamics.gaze_shift import build_optimal_gaze

    head = build_head_model(load_design(DESIGNS / "bbcpd.toml"))
    tr = build_optimal_gaze(np.array([0.8, 0.6, 0.7]), np.array([1.1, -0.4, 0.0]), head, duration_s=0.5)
    perm = head.trajectory_columns(tr)
    t = np.linspace(0, 0.5, 2001)
    q, v, a = tr.q(t)[:, perm], tr.v(t)[:, perm], tr.a(t)[:, perm]
    data = head.model.createData()
    tau = np.array([pin.rnea(head.model, data, q[k], v[k], a[k]) for k in range(len(t))])
    for name in ("tilt", "left_pan", "right_pan"):
        i = head.model.joints[head.model.getJointId(name)].idx_v
        got = d["joints"][name]
        assert got["peak_Nm"] == pytest.approx(np.abs(tau[:, i]).max(), rel=1e-3), name
        assert got["rms_Nm"] == pytest.approx(math.sqrt(np.mean(tau[:, i] ** 2)), rel=5e-3), name
    assert d["joints"]["tilt"]["peak_Nm"] > 0.1


def test_a_shift_that_does_not_converge_is_named(tmp_path, monkeypatch):
    """An injected failure of the BVP: the study refuses with the shift's field, not a traceback."""
    from headdesign.checks import load_study
    from headdesign.errors import StudyError
    from headdesign.optimal_gaze import shift as SH
    from headdesign.optimal_gaze.study import run_optimal_gaze_study

    p = tmp_path / "og.toml"
    p.write_text('schema_version = 1\nkind = "optimal_gaze"\n[shifts.far]\nC = [1.0, 2.0, 1.0]\nD = [5.7, -0.5, 2.3]\n'
                 '[lut]\nC = [1.0, 2.0, 1.0]\nlower = [5.0, -1.0, 2.0]\nupper = [7.0, 1.0, 4.0]\nedge = 2.0\n')
    study = load_study(p)

    def fail(C, D, **kw):
        raise ValueError("the gaze shift did not converge: injected")

    monkeypatch.setattr(SH, "solve_shift", fail)
    with pytest.raises(StudyError) as e:
        run_optimal_gaze_study(study, workers=1)
    assert e.value.field == "shifts.far" and "injected" in e.value.reason


def test_a_long_shift_near_the_eyes_line_agrees_at_the_studys_transcription_degree():
    """The outside tester's shift, 0.1001 separations from the eyes' axis: the BVP and the
    transcription at the study's default degree agree to 1e-6 (at 22 they differed by 1.4e-4,
    the transcription's truncation)."""
    from headdesign.optimal_gaze.study import TRANSCRIPTION_DEGREE

    C, D = (1.0, 2.0, 1.0), (0.0708, 3.0, 0.0708)
    s, tr = solve_shift(C, D), transcribe(C, D, degree=TRANSCRIPTION_DEGREE)
    assert np.max(np.abs(tr.T0 - s.T0)) < 1e-6 and abs(tr.cost - s.cost) < 1e-6
