"""The joint-torque regressor stacked over the samples of a motion, factored to its base parameters.

``tau(q, v, a) = Y(q, v, a) · pi`` (``pin.computeJointTorqueRegressor``, nv x 10 per body) with
``pi`` the bodies' stacked dynamic parameters (:mod:`headdesign.dynamics.inertial_basis`): N designs
along K samples are one (K·nv x r) by (r x N) product instead of N·K calls of ``pin.rnea``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._frozen import freeze_fields
from .model import RobotModel


@dataclass(frozen=True)
class Regressor:
    """The joint-torque regressor stacked over K samples: ``tau = Y @ pi``, factored.

    A motion does not see every inertial parameter: columns of ``Y`` that are zero (a body's
    inertia about an axis it never turns about) or combinations of others (only the *base
    parameters* reach the torques) carry no information. ``Y`` is factored once as
    ``U @ Vt`` (its SVD, singular values below ``1e-13`` of the largest dropped), so each design
    costs ``rank`` multiply-adds per torque instead of ``10·n_bodies`` (Fig. 12 run: 9 of 30).

    Attributes:
        U: (K·nv, r) the regressor in base-parameter coordinates.
        Vt: (r, p) the base parameters as combinations of the kept columns.
        columns: (p,) indices of the non-zero columns in the full 10·n_bodies vector.
        nv: Joints.
        Y: (K·nv, p) the regressor itself (its non-zero columns), for checks.
    """

    U: np.ndarray
    Vt: np.ndarray
    columns: np.ndarray
    nv: int
    Y: np.ndarray

    def __post_init__(self):
        freeze_fields(self)

    @property
    def n_samples(self) -> int:
        return self.U.shape[0] // self.nv

    @property
    def rank(self) -> int:
        return self.U.shape[1]

    def base_parameters(self, params: np.ndarray) -> np.ndarray:
        """(r, N) the designs' base parameters."""
        return self.Vt @ np.asarray(params, float)[:, self.columns].T

    def torques(self, params: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """(K, nv, N) joint torques of N designs from their parameters (N, 10·n_bodies).
        ``out``: an optional (K·nv, N) buffer to write into (reused across chunks)."""
        beta = self.base_parameters(params)
        tau = np.matmul(self.U, beta, out=out)
        return tau.reshape(self.n_samples, self.nv, -1)


def build_regressor(head: RobotModel, q, v, a) -> Regressor:
    """Stack ``pin.computeJointTorqueRegressor`` at each row of (q, v, a) (model order)."""
    model, data = head.model, head.data
    q, v, a = (np.atleast_2d(np.asarray(x, float)) for x in (q, v, a))
    K = q.shape[0]
    Y = np.empty((K, model.nv, 10 * (model.njoints - 1)))
    for k in range(K):
        Y[k] = pin.computeJointTorqueRegressor(model, data, q[k], v[k], a[k])
    Y = Y.reshape(K * model.nv, -1)
    keep = informative_columns(Y)
    Yk = np.ascontiguousarray(Y[:, keep])
    u, sv, vt = np.linalg.svd(Yk, full_matrices=False)
    r = int(np.count_nonzero(sv > 1e-13 * sv[0])) if sv.size and sv[0] > 0 else 0
    return Regressor(np.ascontiguousarray(u[:, :r] * sv[:r]), np.ascontiguousarray(vt[:r]), keep, model.nv, Yk)


def informative_columns(Y: np.ndarray, rtol: float = 1e-12) -> np.ndarray:
    """Indices of the regressor's columns that reach the torques: those whose largest entry is
    above ``rtol`` of the largest entry of all (a column of round-off is as empty as a column
    of zeros)."""
    peak = np.max(np.abs(Y), axis=0) if Y.size else np.zeros(Y.shape[1])
    top = float(peak.max()) if peak.size else 0.0
    return np.flatnonzero(peak > rtol * top) if top > 0 else np.zeros(0, dtype=int)
