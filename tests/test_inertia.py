"""Mass properties: tensor checks, composition by pin.Inertia algebra, cutting solids."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from headdesign.errors import InertiaError
from headdesign.design import Solid, check_inertia_tensor, compose, split_by_plane


def test_valid_tensor_passes():
    check_inertia_tensor(np.diag([1.0, 2.0, 2.5]))


@pytest.mark.parametrize(
    "I, reason",
    [
        (np.diag([1.0, 1.0, -0.1]), "positive definite"),
        (np.diag([1.0, 1.0, 0.0]), "positive definite"),
        (np.diag([1.0, 1.0, 2.5]), "triangle inequality"),
        (np.array([[1.0, 0.1, 0], [0.0, 1.0, 0], [0, 0, 1.0]]), "symmetric"),
        (np.full((3, 3), np.nan), "finite"),
    ],
)
def test_invalid_tensors_are_refused(I, reason):
    with pytest.raises(InertiaError, match=reason):
        check_inertia_tensor(I)


def test_frame_ring_equals_outer_box_minus_opening(bbcpd):
    """The transmission frame's four bars compose to a full box minus its opening."""
    f = bbcpd.catalogue.transmission_frame
    Y = compose(f.solids())
    x, y, z = f.size_m
    rho = f.mass_kg / f.solid_volume_m3()
    outer = pin.Inertia.FromBox(rho * x * y * z, x, y, z)
    hole = pin.Inertia.FromBox(rho * x * f.inner_width_m * f.inner_height_m, x, f.inner_width_m, f.inner_height_m)
    np.testing.assert_allclose(Y.mass, outer.mass - hole.mass, rtol=1e-12)
    np.testing.assert_allclose(Y.inertia, outer.inertia - hole.inertia, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(Y.lever, 0.0, atol=1e-15)


def test_explicit_tensor_is_one_lump(bbcpd):
    cam = bbcpd.catalogue.camera
    from dataclasses import replace

    c2 = replace(cam, density_kg_m3=None, inertia_kgm2=(1e-4, 1.2e-4, 1.5e-4, 0.0, 0.0, 0.0), com_m=(0.001, 0.0, 0.0))
    (s,) = c2.solids()
    assert s.lump_inertia is not None
    Y = compose([s])
    np.testing.assert_allclose(Y.lever, [0.001, 0, 0], atol=1e-15)
    np.testing.assert_allclose(np.diag(Y.inertia), [1e-4, 1.2e-4, 1.5e-4], rtol=1e-12)


boxes = st.tuples(
    st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(-0.2, 0.2),
    st.floats(0.005, 0.3), st.floats(0.005, 0.3), st.floats(0.005, 0.3),
    st.floats(0.01, 3.0), st.sampled_from([0.0, np.pi / 2, np.pi]),
)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(boxes, min_size=1, max_size=5), st.floats(-0.1, 0.1))
def test_cutting_conserves_mass_and_first_moment(specs, offset):
    solids = [Solid(np.array([cx, cy, cz]), np.array([sx, sy, sz]), m, pin.utils.rotate("x", a)) for cx, cy, cz, sx, sy, sz, m, a in specs]
    up = np.array([0.0, 0.0, 1.0])
    above, below = split_by_plane(solids, up, offset)
    total = compose(solids)
    pieces = compose(above + below)
    np.testing.assert_allclose(pieces.mass, total.mass, rtol=1e-12)
    np.testing.assert_allclose(pieces.lever, total.lever, rtol=1e-9, atol=1e-12)
    assert all(s.center_m[2] >= offset - 1e-12 for s in above)
    assert all(s.center_m[2] <= offset + 1e-12 for s in below)
    # Every axis-aligned piece lies wholly on its side.
    for s in above:
        assert s.corners()[:, 2].min() >= offset - 1e-9
    for s in below:
        assert s.corners()[:, 2].max() <= offset + 1e-9


def test_every_mass_distribution_passes_and_only_those():
    """Inertias of random point clouds (real bodies) all pass; moments that break the triangle
    inequality (no body has them) are refused, whatever the axes."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        pts = rng.normal(size=(int(rng.integers(3, 30)), 3)) * rng.uniform(0.01, 1.0, 3)
        m = rng.uniform(0.1, 2.0, len(pts))
        c = pts - (m @ pts) / m.sum()
        I = sum(mi * (ci @ ci * np.eye(3) - np.outer(ci, ci)) for mi, ci in zip(m, c))
        check_inertia_tensor(I)
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        a, b = rng.uniform(0.1, 1.0, 2)
        bad = R @ np.diag([a, b, (a + b) * rng.uniform(1.01, 3.0)]) @ R.T
        with pytest.raises(InertiaError, match="triangle inequality"):
            check_inertia_tensor(bad)
