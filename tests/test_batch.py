"""The regressor-batched torques (headdesign.dynamics.inertial_basis, headdesign.dynamics.regressor) against Pinocchio's own algebra and RNEA."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from headdesign.dynamics import build_inertial_basis, build_regressor, set_dynamic_parameters
from headdesign.dynamics import build_head_model


@pytest.fixture(scope="module")
def bases(bbcpd, low_cog):
    return {d.name: build_inertial_basis(d) for d in (bbcpd, low_cog)}


def test_parts_add_up_to_the_urdf_bodies(bases):
    for b in bases.values():
        np.testing.assert_allclose(b.dynamic_parameters()[0], b.nominal_parameters(), rtol=1e-12, atol=1e-14)


def test_varied_parts_match_pinocchio_inertia_algebra(bases):
    """Closed forms of (mass scale, CoM offset, assembly offset) == pin.Inertia built by hand."""
    b = bases["bbcpd"]
    rng = np.random.default_rng(3)
    P = len(b.names)
    s = rng.uniform(0.8, 1.2, (1, P))
    co = rng.uniform(-3e-3, 3e-3, (1, P, 3))
    ao = rng.uniform(-2e-3, 2e-3, (1, P, 3))
    got = b.dynamic_parameters(s, co, ao)[0]
    want = np.zeros(10 * b.n_bodies)
    for p in range(P):
        if b.body[p] == 0:
            continue
        c = b.com_m[p] + b.component_rotation[p] @ co[0, p] + b.link_rotation[p] @ ao[0, p]
        Y = pin.Inertia(s[0, p] * b.mass_kg[p], c, s[0, p] * b.inertia_c[p])
        k = b.body[p] - 1
        want[10 * k:10 * k + 10] += Y.toDynamicParameters()
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", ["bbcpd", "low_cog"])
def test_batched_torques_match_rnea(bases, name, bbcpd, low_cog):
    """N designs x K samples by one product == N*K calls of pin.rnea, to 1e-9 N·m."""
    b = bases[name]
    rng = np.random.default_rng(7)
    N, K, P = 6, 40, len(b.names)
    params = b.dynamic_parameters(rng.uniform(0.9, 1.1, (N, P)), rng.uniform(-2e-3, 2e-3, (N, P, 3)), rng.uniform(-1e-3, 1e-3, (N, P, 3)))
    q, v, a = rng.uniform(-1.5, 1.5, (K, 3)), rng.uniform(-3, 3, (K, 3)), rng.uniform(-30, 30, (K, 3))
    reg = build_regressor(b.head, q, v, a)
    tau = reg.torques(params)
    head = build_head_model({"bbcpd": bbcpd, "low_cog": low_cog}[name])
    worst = 0.0
    for n in range(N):
        set_dynamic_parameters(head, params[n])
        for k in range(K):
            worst = max(worst, float(np.abs(pin.rnea(head.model, head.data, q[k], v[k], a[k]) - tau[k, :, n]).max()))
    assert worst < 1e-9
    # Dropping the columns no sample excites is exact, and there are some here to drop.
    assert reg.columns.size < 10 * b.n_bodies


@pytest.mark.parametrize("path,value", [("catalogue.pose_module.mass_kg", 0.6), ("catalogue.camera.com_m[2]", 0.004),
                                         ("catalogue.transmission_frame.mass_kg", 0.3)])
def test_inertial_sweep_axis_equals_rebuilding_the_design(bbcpd, bases, path, value):
    """What the sweep does for an inertial axis (scale or shift the component's parts) gives
    the parameters of the design rebuilt with that value."""
    from headdesign.checks import classify_axis

    axis = classify_axis(bbcpd, path, (value,))
    assert axis.inertial
    b = bases["bbcpd"]
    P = len(b.names)
    s, co = np.ones((1, P)), np.zeros((1, P, 3))
    comp = getattr(bbcpd.catalogue, axis.component)
    idx = b.parts_of(axis.component)
    if axis.com_index is None:
        s[0, idx] = value / comp.mass_kg
    else:
        co[0, idx, axis.com_index] = value - comp.com_m[axis.com_index]
    rebuilt = build_inertial_basis(bbcpd.with_values({path: value}))
    np.testing.assert_allclose(b.dynamic_parameters(s, co)[0], rebuilt.nominal_parameters(), rtol=1e-10, atol=1e-13)


def test_geometry_axes_are_kinematic(bbcpd):
    from headdesign.checks import classify_axis

    assert not classify_axis(bbcpd, "layout.tilt_axis_height_m", (0.2,)).inertial
    assert not classify_axis(bbcpd, "layout.pan_offset_m", (0.07,)).inertial
    assert not classify_axis(bbcpd, "catalogue.servo.size_m[2]", (0.04,)).inertial


def test_round_off_columns_carry_nothing():
    """A regressor column of round-off (1e-20 beside entries of order one) is dropped like a
    column of zeros; a small but real column is kept."""
    from headdesign.dynamics.regressor import informative_columns

    rng = np.random.default_rng(1)
    Y = rng.normal(size=(50, 5))
    Y[:, 1] = 0.0
    Y[:, 2] = 1e-20 * rng.normal(size=50)
    Y[:, 3] *= 1e-6
    assert list(informative_columns(Y)) == [0, 3, 4]
    assert list(informative_columns(np.zeros((4, 3)))) == []
