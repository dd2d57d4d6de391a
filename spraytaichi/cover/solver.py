"""Bound-constrained Levenberg-Marquardt on a sparse Jacobian (thesis Sec. 2.7), written on scipy.sparse.

Why not scipy.optimize.least_squares: its 'lm' method (MINPACK) is dense and has no bounds; 'trf' is
a reflective trust-region method rather than LM, offers no hook to recompute visibility between
iterations and reports no per-iteration history. The loop here is short and does exactly what the
thesis describes:

- Marquardt scaling: the damping matrix is diag(J^T J). With D = sqrt(diag(J^T J)) (floored at 1e-12 of
  its largest entry) and Jhat = J D^-1 (unit columns) the step y = D delta solves
  min ||Jhat y + r||^2 + lambda ||y||^2, i.e. (J^T J + lambda diag(J^T J)) delta = -J^T r. It is
  solved matrix-free by scipy.sparse.linalg.lsmr with damp = sqrt(lambda) (an inexact LM step: lsmr
  stops at atol/btol or `inner_iterations`); J^T J is never formed (it couples all guns within two
  footprint radii and would be far denser than J).
- Bounds lower <= x <= upper (d_min <= d <= d_max; t_M >= a small positive floor, so t_M > 0) hold at
  every iterate: variables at a bound whose gradient pushes outwards are frozen for the step (their
  columns removed), and the trial point is projected onto the box. The gain ratio uses the reduction
  the linear model predicts for the projected step.
- Damping update of Nielsen (1999): on success lambda *= max(1/3, 1 - (2 rho - 1)^3), otherwise
  lambda *= nu, nu *= 2.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse.linalg import lsmr


@dataclass
class LMResult:
    x: np.ndarray
    cost: float
    iterations: int
    evaluations: int
    history: list = field(default_factory=list)
    message: str = ""
    residual: np.ndarray | None = None
    extra: object = None


def levenberg_marquardt(evaluate: Callable, x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, *,
                        max_iterations: int = 30, ftol: float = 1e-6, xtol: float = 1e-10,
                        inner_iterations: int = 200, lambda0: float = 1e-3,
                        on_iteration: Callable | None = None, record: Callable | None = None) -> LMResult:
    """Minimise ||r(x)||^2 over the box [lower, upper].

    evaluate(x) -> (r (R,), J (R, N) sparse, extra); x0, lower, upper (N,).
    Stops after max_iterations accepted steps, when an accepted step reduces the cost by less than
    ftol * cost, when the step is below xtol * (|x| + xtol), or when lambda exceeds 1e16.
    on_iteration(iteration, x) -> True when the problem changed (then r and J are re-evaluated);
    record(iteration, x, cost, extra) -> dict, stored in the history with the cost and timing.
    """
    x = np.clip(np.asarray(x0, dtype=np.float64), lower, upper)
    r, jac, extra = evaluate(x)
    evaluations = 1
    cost = float(r @ r)
    history = [dict(iteration=0, cost=cost, lam=lambda0, seconds=0.0, **(record(0, x, cost, extra) if record else {}))]
    lam, nu = lambda0, 2.0
    start = time.perf_counter()
    message = "maximum number of iterations reached"
    iteration = 0
    while iteration < max_iterations:
        grad = jac.T @ r
        col_sq = np.bincount(jac.indices, weights=jac.data**2, minlength=len(x))
        scale = np.sqrt(np.maximum(col_sq, 1e-24 * max(col_sq.max(), 1e-300)))
        frozen = ((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0))
        column_factor = np.where(frozen, 0.0, 1.0 / scale)
        jhat = jac.copy()
        jhat.data = jhat.data * column_factor[jhat.indices]
        while True:
            y = lsmr(jhat, -r, damp=np.sqrt(lam), atol=1e-10, btol=1e-10, maxiter=inner_iterations)[0]
            step = y * column_factor
            x_new = np.clip(x + step, lower, upper)
            step = x_new - x
            if np.linalg.norm(step) <= xtol * (np.linalg.norm(x) + xtol):
                message = "step below xtol"
                break
            predicted_r = r + jac @ step
            predicted = cost - float(predicted_r @ predicted_r)
            r_new, jac_new, extra_new = evaluate(x_new)
            evaluations += 1
            cost_new = float(r_new @ r_new)
            actual = cost - cost_new
            rho = actual / predicted if predicted > 0 else -1.0
            if actual > 0 and rho > 0:
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                break
            lam *= nu
            nu *= 2.0
            if lam > 1e16:
                message = "damping exceeded 1e16 (no further decrease)"
                break
        if message in ("step below xtol", "damping exceeded 1e16 (no further decrease)"):
            break
        iteration += 1
        reduction = actual / cost if cost > 0 else 0.0
        x, r, jac, extra, cost = x_new, r_new, jac_new, extra_new, cost_new
        if on_iteration is not None and on_iteration(iteration, x):
            r, jac, extra = evaluate(x)
            evaluations += 1
            cost = float(r @ r)
        history.append(dict(iteration=iteration, cost=cost, lam=lam, seconds=time.perf_counter() - start,
                            **(record(iteration, x, cost, extra) if record else {})))
        if reduction < ftol:
            message = f"relative cost reduction {reduction:.3g} below ftol {ftol:g}"
            break
    return LMResult(x=x, cost=cost, iterations=iteration, evaluations=evaluations, history=history, message=message,
                    residual=r, extra=extra)
