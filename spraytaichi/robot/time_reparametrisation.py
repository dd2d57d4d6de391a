"""Coating-error minimisation by time reparametrisation (thesis Sec. 5.9.3, Eq. 5.47-5.51), first version:
the joint path and the workpiece pose stay fixed, only the time line s(t) changes.

The end-effector path drives the gun. Its samples j (the tool path's times t_j, weights Delta t_j of
Eq. 5.29) spray for s'(t_j) Delta t_j instead of Delta t_j, so the coating at the surface samples i is
linear in the rate s'(t) (Eq. 5.51):

    h_i = sum_j A_ij s'(t_j),   A_ij = V_T f_ij Delta t_j   (mm per unit rate; `influence_matrix`),

with f_ij the gun's flux at the visible (sample, gun) pairs. s'(t) is a clamped cubic B-spline with
control values sigma (n,); box bounds on sigma keep it positive everywhere (convex-hull property), so
s(t) is strictly monotonic. The objective is

    F = lambda_coat F_coat + lambda_alpha F~_alpha,
    F_coat = (1 / A_M) sum_i A_i (h^s_i - h_i)^2  (heights in um)                      (Eq. 5.51),
    F~_alpha = int_0^{s_f} |alpha~(s)|^2 ds = sum_j |alpha~(t_j)|^2 s'(t_j) Delta t_j,
    alpha~ = alpha / s'^2 - omega s'' / s'^3                                             (Sec. 5.9.3),

with omega, alpha the joint velocities and accelerations of the fixed path at the quadrature points.
The other sub-objectives of Sec. 5.9.1 concern the path's shape only and are constant here. The
gradient is analytic: F_coat is quadratic in sigma (dF/dsigma = -(2 / A_M) B^T A^T (A_i r_i)), and
F~_alpha's kernel derivatives w.r.t. s' and s'' are pulled back through the basis matrices (Sec. 5.8.2).

Units: F_coat takes the heights in micrometres (um^2). With millimetres the thesis's lambda_coat = 1e6
would leave a 10 % error on a 12 um coating (F_coat ~ 2e-6 mm^2) at about 2 against lambda_alpha F_alpha
of about 20 on the hood, and the optimiser would trade coating for acceleration by slowing down; in um
the coating term dominates at the start, as the thesis reports for Fig. 5.12(e-f). The thesis does not
state its unit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sparse
from scipy.optimize import minimize

from ..errors import RobotError
from .bspline_path import basis_matrices, clamped_knots
from .objectives import time_weights

UM_PER_MM = 1000.0  # F_coat in um^2


def influence_matrix(sample_ptr: np.ndarray, pair_gun: np.ndarray, fluxes: np.ndarray, flow: float,
                     spray_times: np.ndarray) -> sparse.csr_matrix:
    """A (S, G) sparse: A_ij = V_T f_ij t_j for the visible pairs in CSR order by sample (sample_ptr (S + 1,),
    pair_gun (P,), fluxes f_ij (P,) 1/mm^2), flow V_T mm^3/s and spray times t_j (G,) s; A @ 1 is the
    coating (mm) of the unchanged time line."""
    n_samples = len(sample_ptr) - 1
    values = flow * np.asarray(fluxes, float) * np.asarray(spray_times, float)[pair_gun]
    return sparse.csr_matrix((values, np.asarray(pair_gun), np.asarray(sample_ptr)),
                             shape=(n_samples, len(spray_times)))


@dataclass
class TimeReparametrisation:
    """The objective over the control values sigma (n,) of s'(t).

    A (S, G): `influence_matrix` with the spray times Delta t_j of the gun samples at times (G,) s;
    target (S,) mm (F_coat in um^2); areas (S,) mm^2 (zero for samples left out, e.g. a boundary band); omega, alpha
    (m, 6): joint velocities and accelerations of the fixed path at quadrature times (m,) s;
    lambda_coat, lambda_alpha: weights (thesis 1e6 and 0.1); rate_bounds: the bounds of sigma."""

    A: sparse.csr_matrix
    times: np.ndarray
    target: np.ndarray
    areas: np.ndarray
    quadrature_times: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    n_control: int = 371
    lambda_coat: float = 1e6
    lambda_alpha: float = 0.1
    rate_bounds: tuple = (0.1, 10.0)

    def __post_init__(self):
        if self.A.shape != (len(self.target), len(self.times)):
            raise RobotError(f"the influence matrix is {self.A.shape}, expected ({len(self.target)}, {len(self.times)})")
        if not 0.0 < self.rate_bounds[0] < self.rate_bounds[1]:
            raise RobotError(f"rate_bounds must satisfy 0 < low < high, got {self.rate_bounds}")
        self.knots = clamped_knots(self.n_control, float(self.times[-1]), t_start=float(self.times[0]))
        self.G0 = basis_matrices(self.knots, self.times)[0]  # s'(t_j) at the gun samples
        self.Q0, self.Q1 = basis_matrices(self.knots, self.quadrature_times)[:2]
        self.dt = time_weights(self.quadrature_times)
        self.area_total = float(self.areas.sum())
        self.history: list[dict] = []

    def heights(self, sigma: np.ndarray) -> np.ndarray:
        """Coating (S,) mm for control values sigma (n,)."""
        return self.A @ (self.G0 @ sigma)

    def evaluate(self, sigma: np.ndarray, gradient: bool = True) -> tuple[float, np.ndarray | None, dict]:
        """F, dF/dsigma (n,) or None, and {coating: F_coat, acceleration: F~_alpha} (unweighted)."""
        sigma = np.asarray(sigma, float)
        r = UM_PER_MM * (self.target - self.heights(sigma))
        F_coat = float(self.areas @ r ** 2) / self.area_total
        u, a = self.Q0 @ sigma, self.Q1 @ sigma
        alpha_s = self.alpha / u[:, None] ** 2 - self.omega * (a / u ** 3)[:, None]
        sq = np.sum(alpha_s ** 2, axis=1)
        F_alpha = float(self.dt @ (sq * u))
        terms = {"coating": F_coat, "acceleration": F_alpha}
        total = self.lambda_coat * F_coat + self.lambda_alpha * F_alpha
        if not gradient:
            return total, None, terms
        g_coat = -2.0 * UM_PER_MM / self.area_total * (self.G0.T @ (self.A.T @ (self.areas * r)))
        d_u = np.sum(alpha_s * (-2.0 * self.alpha / u[:, None] ** 3 + 3.0 * self.omega * (a / u ** 4)[:, None]),
                     axis=1)
        d_a = np.sum(alpha_s * -self.omega, axis=1) / u ** 3
        g_alpha = self.Q0.T @ (self.dt * (2.0 * d_u * u + sq)) + self.Q1.T @ (self.dt * 2.0 * d_a * u)
        return total, self.lambda_coat * g_coat + self.lambda_alpha * g_alpha, terms

    def sub_gradients(self, sigma: np.ndarray) -> dict:
        """{coating: dF_coat/dsigma, acceleration: dF~_alpha/dsigma} (unweighted; for the gradient tests)."""
        saved = self.lambda_coat, self.lambda_alpha
        out = {}
        try:
            for name, weights in (("coating", (1.0, 0.0)), ("acceleration", (0.0, 1.0))):
                self.lambda_coat, self.lambda_alpha = weights
                out[name] = self.evaluate(sigma)[1]
        finally:
            self.lambda_coat, self.lambda_alpha = saved
        return out

    def spray_time(self, sigma: np.ndarray) -> float:
        """s_f = int_0^{t_f} s'(t) dt (s) of the reparametrised path."""
        return float(time_weights(self.times) @ (self.G0 @ sigma))


@dataclass
class Reparametrisation:
    """L-BFGS-B result: control values sigma (n,), objective, sub-objectives, evaluations, seconds, message."""

    sigma: np.ndarray
    objective: float
    terms: dict
    evaluations: int
    seconds: float
    message: str


def optimise_time(problem: TimeReparametrisation, max_evaluations: int = 300,
                  sigma0: np.ndarray | None = None) -> Reparametrisation:
    """L-BFGS-B over sigma from sigma0 (default: all 1, the unchanged time line), every evaluation recorded
    in problem.history."""
    start = time.perf_counter()
    lo, hi = problem.rate_bounds
    x0 = np.clip(np.ones(problem.n_control) if sigma0 is None else np.asarray(sigma0, float), lo, hi)
    count = [0]

    def fun(x):
        total, grad, terms = problem.evaluate(x)
        count[0] += 1
        problem.history.append({"evaluation": len(problem.history) + 1, "stage": "coating", "objective": total,
                                **terms, "weighted_coating": problem.lambda_coat * terms["coating"],
                                "weighted_acceleration": problem.lambda_alpha * terms["acceleration"]})
        return total, grad

    result = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=[(lo, hi)] * problem.n_control,
                      options={"maxfun": max_evaluations, "maxiter": 10 * max_evaluations, "maxcor": 20})
    total, _, terms = problem.evaluate(result.x, gradient=False)
    return Reparametrisation(result.x, total, terms, count[0], time.perf_counter() - start, str(result.message))


def retimed(times: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """New time stamps s(t_j) (G,) s of the samples: s(0) = t_0, then the trapezoidal integral of the rates
    s'(t_j) (G,) over the old times (G,)."""
    times = np.asarray(times, float)
    steps = 0.5 * (rates[1:] + rates[:-1]) * np.diff(times)
    return times[0] + np.r_[0.0, np.cumsum(steps)]
