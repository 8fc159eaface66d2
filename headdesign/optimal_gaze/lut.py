"""The pyramid lookup table of optimal torques (seed 002, Sec. 6, Eq. 31-42).

A cube of edge h with corner (a, b, c) is the union of six pyramids (tetrahedra), the rows of
the paper's Array II; a point's offsets ``u = (D − (a, b, c))/h`` lie in pyramid i when they
satisfy its ordering (Eq. 31-36, e.g. PY1: u_x ≥ u_y ≥ u_z). On a face shared by several
pyramids (Theorem 1 needs distinct offsets) the first in Array II's order is taken — the rule
that gives the paper's pyramid for Example 3, whose final point is on a surface. The weights
μ are D's barycentric coordinates in its pyramid (D = Σ μ_i D_i, Σ μ_i = 1).

The table holds, for one initial fixation point C, the optimal initial torque T_CD(0) (Eq. 41)
at every corner of a grid of cubes over a working volume; a lookup interpolates it (Eq. 37 at
t = 0) and Eq. 38 replays ``T(t) = T_int(0)(1 − 2t)`` through the initial value problem
(Eq. 30). The error of a lookup is the gaze error at the end of that replay.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ARRAY_II = np.array([
    [(0, 0, 0), (1, 0, 0), (1, 1, 0), (1, 1, 1)],
    [(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 1, 1)],
    [(0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1)],
    [(0, 0, 0), (1, 0, 0), (1, 0, 1), (1, 1, 1)],
    [(0, 0, 0), (0, 1, 0), (0, 1, 1), (1, 1, 1)],
    [(0, 0, 0), (0, 0, 1), (0, 1, 1), (1, 1, 1)],
], dtype=float)
"""The six pyramids of a unit cube, corner offsets from (a, b, c), in the paper's order."""

ORDER = ((0, 1, 2), (1, 0, 2), (2, 0, 1), (0, 2, 1), (1, 2, 0), (2, 1, 0))
"""Eq. 31-36: pyramid i holds the offsets with u[ORDER[i][0]] ≥ u[ORDER[i][1]] ≥ u[ORDER[i][2]]."""


def pyramid_index(u, tol: float = 1e-12) -> int:
    """The pyramid (0-5, Array II's row) of unit-cube offsets ``u`` in [0, 1]³: the first whose
    ordering (Eq. 31-36) holds."""
    u = np.asarray(u, float)
    for i, (a, b, c) in enumerate(ORDER):
        if u[a] >= u[b] - tol and u[b] >= u[c] - tol:
            return i
    raise AssertionError("every point of R³ satisfies one of the six orderings")


def weights(D, corners) -> np.ndarray:
    """μ with ``D = Σ μ_i corners_i`` and ``Σ μ_i = 1`` (4 corners, (4, 3))."""
    A = np.vstack((np.asarray(corners, float).T, np.ones(4)))
    return np.linalg.solve(A, np.append(np.asarray(D, float), 1.0))


def pyramid_of(D, corner, edge: float):
    """(index 0-5, corners (4, 3), weights (4,)) of the pyramid of the cube at ``corner`` of
    ``edge`` that holds D."""
    corner = np.asarray(corner, float)
    i = pyramid_index((np.asarray(D, float) - corner) / edge)
    corners = corner + ARRAY_II[i] * edge
    return i, corners, weights(D, corners)


@dataclass
class LookupTable:
    """Optimal initial torques at the corners of a grid of cubes (see the module docstring).

    Attributes:
        C: The initial fixation point.
        lower, upper: The working volume's corners (eye separations).
        edge: The tile (cube) size.
        T0: (nx+1, ny+1, nz+1, 6) the optimal T_CD(0) at every corner.
    """

    C: np.ndarray
    lower: np.ndarray
    edge: float
    shape: tuple
    T0: np.ndarray = field(repr=False)
    bvp_s: list = field(default_factory=list, repr=False)
    """Seconds per corner's BVP solve."""

    @property
    def upper(self) -> np.ndarray:
        return self.lower + np.asarray(self.shape) * self.edge

    @property
    def cells(self) -> int:
        return int(np.prod(self.shape))

    def contains(self, D) -> bool:
        D = np.asarray(D, float)
        return bool(np.all(D >= self.lower - 1e-12) and np.all(D <= self.upper + 1e-12))

    def lookup(self, D):
        """(pyramid corners (4, 3), weights (4,), interpolated T(0) (6,)) for D in the table;
        ValueError outside it."""
        if not self.contains(D):
            raise ValueError(f"{np.asarray(D).tolist()} is outside the table ({self.lower.tolist()} .. {self.upper.tolist()})")
        rel = (np.asarray(D, float) - self.lower) / self.edge
        cube = np.clip(np.floor(rel).astype(int), 0, np.asarray(self.shape) - 1)  # the far faces belong to the last cube
        i, corners, mu = pyramid_of(D, self.lower + cube * self.edge, self.edge)
        idx = cube + ARRAY_II[i].astype(int)
        T = np.einsum("i,ia->a", mu, self.T0[idx[:, 0], idx[:, 1], idx[:, 2]])
        return corners, mu, T


CORNER_TOL = 1e-6
"""solve_bvp's tolerance for the table's corners: T(0) to about 1e-7, far below what the
interpolation and the linear history (Eq. 38) cost."""


def solve_T0(C, chunk) -> list:
    """``[(T(0), seconds)]`` of the optimal shifts from C to each point of ``chunk``, solved at
    :data:`CORNER_TOL` (a task of :func:`headdesign.parallel.map_chunks`)."""
    import time

    from .shift import solve_shift

    out = []
    for D in chunk:
        t0 = time.perf_counter()
        out.append((solve_shift(C, D, tol=CORNER_TOL).T0, time.perf_counter() - t0))
    return out


def build_table(C, lower, upper, edge: float, workers: int | None = None, progress: bool = False) -> LookupTable:
    """Solve the BVP from C to every corner of the cubes of ``edge`` covering [lower, upper]
    (rounded up to whole cubes), on ``workers`` processes (:func:`headdesign.parallel.map_chunks`)."""
    from ..parallel import map_chunks

    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    shape = tuple(int(n) for n in np.maximum(1, np.ceil((upper - lower) / edge - 1e-9)))
    idx = list(np.ndindex(*(n + 1 for n in shape)))
    corners = [lower + np.array(i) * edge for i in idx]
    chunks = [corners[k:k + 2] for k in range(0, len(corners), 2)]
    done = [r for part in map_chunks(solve_T0, np.asarray(C, float), chunks, workers=workers, label="BVP corners",
                                     progress=progress) for r in part]  # a corner that does not converge raises ValueError
    T0 = np.empty((*(n + 1 for n in shape), 6))
    for i, (T, _) in zip(idx, done):
        T0[i] = T
    return LookupTable(np.asarray(C, float), lower, float(edge), shape, T0, [s for _, s in done])


def linear_replay(C, T0):
    """Eq. 38's linear history ``T0 (1 − 2t)`` replayed from rest at C (Eq. 30): solve_ivp's
    solution and the pair's final quaternions."""
    from .shift import replay

    return replay(C, lambda t: T0 * (1 - 2 * t))


def linear_replay_error_rad(C, T0, D) -> float:
    """The gaze error at D at the end of :func:`linear_replay`, rad."""
    from .lbin import gaze_error_rad

    return gaze_error_rad(linear_replay(C, T0)[1], D)


def lut_gaze_error_rad(table: LookupTable, D) -> float:
    """The gaze error at the end of the lookup's replayed shift (Eq. 38 through Eq. 30)."""
    return linear_replay_error_rad(table.C, table.lookup(D)[2], D)


def _errors(table, chunk):
    return [lut_gaze_error_rad(table, p) for p in chunk]


def error_map(table: LookupTable, points, workers: int | None = None) -> np.ndarray:
    """:func:`lut_gaze_error_rad` at every point (rad), on ``workers`` processes."""
    from ..parallel import map_chunks

    points = [np.asarray(p, float) for p in points]
    chunks = [points[k:k + 8] for k in range(0, len(points), 8)]
    return np.array([e for part in map_chunks(_errors, table, chunks, workers=workers, label="replays", progress=False) for e in part])
