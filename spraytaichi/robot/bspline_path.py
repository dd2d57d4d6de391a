"""Joint paths as clamped B-spline curves over time (thesis Sec. 5.8.2, Eq. 5.45-5.46).

A joint path q(t) = sum_i C_i M_i(t), t in [0, t_f], has control points C (n, 6) rad and clamped
B-spline basis functions M_i of degree k on uniform interior knots. Because a B-spline curve lies in
the convex hull of its control points, box bounds on C keep q(t) inside the joint limits everywhere.

Objectives are Riemann sums over quadrature points t_j with the weights Delta t_j of Eq. 5.29:
F(C) = sum_j L(q(t_j), q'(t_j), q''(t_j)) Delta t_j. With the basis matrices B0, B1, B2 (m, n) (sparse;
q = B0 C, q' = B1 C, q'' = B2 C at the m quadrature points), the chain rule of Sec. 5.8.2 separates the
kernel's derivatives from the basis:

    dF/dC = B0^T (dL/dq * Delta t) + B1^T (dL/dq' * Delta t) + B2^T (dL/dq'' * Delta t),

so the expensive kernel derivatives (m, 6) are computed once per evaluation and the sparse products
spread them onto the control points.

The derivative basis matrices are built exactly from the derivative formula of B-splines: the
derivative of a degree-k spline with coefficients c is a degree-(k-1) spline on the knots t[1:-1]
with coefficients k (c_{i+1} - c_i) / (t_{i+k+1} - t_{i+1}), so B1 = M^{k-1} D_k and
B2 = M^{k-2} D_{k-1} D_k with sparse difference matrices D.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sparse
from scipy.interpolate import BSpline
from scipy.sparse.linalg import spsolve

from ..errors import RobotError
from .objectives import time_weights

DEGREE = 3


def clamped_knots(n_control: int, t_end: float, degree: int = DEGREE, t_start: float = 0.0) -> np.ndarray:
    """Clamped knot vector (n_control + degree + 1,) with uniform interior knots over [t_start, t_end]."""
    if n_control < degree + 1:
        raise RobotError(f"a degree-{degree} B-spline needs at least {degree + 1} control points, got {n_control}")
    if not t_end > t_start:
        raise RobotError(f"the time interval must have t_end > t_start, got [{t_start}, {t_end}]")
    interior = np.linspace(t_start, t_end, n_control - degree + 1)
    return np.r_[np.full(degree, t_start), interior, np.full(degree, t_end)]


def derivative_matrix(knots: np.ndarray, degree: int) -> sparse.csr_matrix:
    """D (n - 1, n): control points of the derivative of a degree-`degree` spline on `knots` (n + degree + 1,)
    from its control points, D c = degree (c_{i+1} - c_i) / (t_{i+degree+1} - t_{i+1})."""
    n = len(knots) - degree - 1
    span = knots[degree + 1: degree + n] - knots[1:n]
    scale = np.where(span > 0, degree / np.where(span > 0, span, 1.0), 0.0)
    rows = np.arange(n - 1)
    return sparse.csr_matrix((np.r_[-scale, scale], (np.r_[rows, rows], np.r_[rows, rows + 1])), shape=(n - 1, n))


def basis_matrices(knots: np.ndarray, times: np.ndarray, degree: int = DEGREE) -> tuple:
    """(B0, B1, B2) sparse (m, n): values, first and second time derivatives of the basis at times (m,)."""
    t = np.clip(np.asarray(times, float), knots[0], knots[-1])
    B0 = BSpline.design_matrix(t, knots, degree).tocsr()
    D1 = derivative_matrix(knots, degree)
    B1 = (BSpline.design_matrix(t, knots[1:-1], degree - 1) @ D1).tocsr()
    D2 = derivative_matrix(knots[1:-1], degree - 1)
    if degree >= 2:
        B2 = (BSpline.design_matrix(t, knots[2:-2], degree - 2) @ D2 @ D1).tocsr()
    else:
        B2 = sparse.csr_matrix((len(t), B0.shape[1]))
    return B0, B1, B2


@dataclass
class SplineSamples:
    """Basis matrices at one set of quadrature times: times (m,) s, weights Delta t (m,) s (Eq. 5.29),
    B0, B1, B2 sparse (m, n)."""

    times: np.ndarray
    weights: np.ndarray
    B0: sparse.csr_matrix
    B1: sparse.csr_matrix
    B2: sparse.csr_matrix

    @classmethod
    def at(cls, knots: np.ndarray, times: np.ndarray, degree: int = DEGREE) -> SplineSamples:
        times = np.asarray(times, float)
        return cls(times, time_weights(times), *basis_matrices(knots, times, degree))

    def values(self, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q', q'') (m, 6) at the quadrature times for control points C (n, 6)."""
        return self.B0 @ C, self.B1 @ C, self.B2 @ C

    def pull_back(self, dq=None, dqd=None, dqdd=None) -> np.ndarray:
        """The chain rule of Sec. 5.8.2: dF/dC (n, 6) from the kernel derivatives (m, 6) at the quadrature
        points (each already multiplied by Delta t; None: that derivative is zero)."""
        out = np.zeros((self.B0.shape[1], 6))
        for B, d in ((self.B0, dq), (self.B1, dqd), (self.B2, dqdd)):
            if d is not None:
                out += B.T @ d
        return out


@dataclass
class JointSpline:
    """A clamped B-spline joint path: knots (n + k + 1,), control points C (n, 6) rad, degree k."""

    knots: np.ndarray
    control: np.ndarray
    degree: int = DEGREE

    @classmethod
    def constant(cls, q: np.ndarray, n_control: int, t_end: float, degree: int = DEGREE,
                 t_start: float = 0.0) -> JointSpline:
        """The constant path at configuration q (6,) (all control points equal)."""
        knots = clamped_knots(n_control, t_end, degree, t_start)
        return cls(knots, np.tile(np.asarray(q, float), (n_control, 1)), degree)

    @classmethod
    def fit(cls, times: np.ndarray, q: np.ndarray, n_control: int, degree: int = DEGREE) -> JointSpline:
        """Least-squares fit of samples q (m, 6) at times (m,) (weighted by Delta t) with n_control points."""
        times = np.asarray(times, float)
        knots = clamped_knots(n_control, times[-1], degree, times[0])
        B = BSpline.design_matrix(np.clip(times, knots[0], knots[-1]), knots, degree).tocsr()
        w = np.sqrt(time_weights(times))[:, None]
        W = sparse.diags(w[:, 0]) @ B
        control = spsolve((W.T @ W).tocsc(), W.T @ (w * np.asarray(q, float)))
        return cls(knots, control, degree)

    def __call__(self, times: np.ndarray, nu: int = 0) -> np.ndarray:
        """q^(nu)(t) (m, 6) at times (m,) (clipped into the knot range)."""
        t = np.clip(np.asarray(times, float), self.knots[0], self.knots[-1])
        return BSpline(self.knots, self.control, self.degree, extrapolate=False)(t, nu)

    def samples(self, times: np.ndarray) -> SplineSamples:
        return SplineSamples.at(self.knots, times, self.degree)


def acceleration_term(samples: SplineSamples, C: np.ndarray) -> tuple[float, np.ndarray]:
    """F_alpha = sum_j |q''(t_j)|^2 Delta t_j (Eq. 5.17 as a Riemann sum) and its gradient (n, 6)."""
    qdd = samples.B2 @ C
    w = samples.weights[:, None]
    return float(np.sum(w * qdd ** 2)), samples.pull_back(dqdd=2.0 * w * qdd)


def joint_limit_term(samples: SplineSamples, C: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                     c: np.ndarray | None = None, eps: float = 1e-10) -> tuple[float, np.ndarray]:
    """F_l = sum_j w_l(q(t_j)) Delta t_j with the barrier w_l of Eq. 5.22 (desired angle in the middle of each
    range, c = (0, 1, 1, 1, 1, 1) by default) and its gradient (n, 6). Inside the bounds only (the box
    bounds of the control points keep the path there)."""
    q = samples.B0 @ C
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    desired = 0.5 * (lower + upper)
    c = np.r_[0.0, np.ones(5)] if c is None else np.asarray(c, float)
    hi, lo = upper - desired, desired - lower
    up_ratio = np.clip((upper - q) / hi, 0.0, None) + eps
    low_ratio = np.clip((q - lower) / lo, 0.0, None) + eps
    scale = hi / lo
    value = -c * np.log(up_ratio) * scale - c * np.log(low_ratio)
    dvalue = c * scale / (hi * up_ratio) - c / (lo * low_ratio)
    w = samples.weights[:, None]
    return float(np.sum(w * value)), samples.pull_back(dq=w * dvalue)
