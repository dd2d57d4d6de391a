"""Local descent from one start placement (thesis Sec. 5.7): Nelder-Mead (scipy), gradient descent with
a central finite-difference gradient and a backtracking line search, and gradient descent on a
Box-Behnken quadratic response surface (design scaled to +-20 mm first, then to half the previous
step), the last two written here. All take a batch objective (see `method_result`) and return a
MethodResult.
"""

from __future__ import annotations

import numpy as np

from .designs import box_behnken_design
from .method_result import BatchObjective, EvaluationTracker, MethodResult


def nelder_mead(f: BatchObjective, x0: np.ndarray, steps: np.ndarray, *, max_evaluations: int = 1000,
                xatol: float = 1e-4, fatol: float = 1e-7) -> MethodResult:
    """Nelder-Mead (scipy) from the simplex x0, x0 + steps_i e_i (Sec. 5.7: 50 mm steps); one point at a time."""
    from scipy.optimize import minimize

    x0 = np.asarray(x0, float)
    track = EvaluationTracker(f, max_evaluations)
    simplex = np.vstack([x0, x0 + np.diag(np.asarray(steps, float))])
    minimize(lambda x: float(track(x[None])[0]), x0, method="Nelder-Mead",
             options={"initial_simplex": simplex, "maxfev": max_evaluations, "xatol": xatol, "fatol": fatol})
    return track.result("Nelder-Mead", "initial simplex steps " + ", ".join(f"{s:g}" for s in steps))


def _line_search(track: EvaluationTracker, x: np.ndarray, value: float, direction: np.ndarray, step: float, tries: int):
    """Best of x + step 2^-k direction, k = 0..tries-1 (one batch); (x, value, step) or None."""
    scales = step * 0.5 ** np.arange(tries)
    candidates = x + scales[:, None] * direction
    values = track(candidates)
    i = int(np.argmin(values))
    if values[i] < value:
        return candidates[i], float(values[i]), float(scales[i])
    return None


def gradient_descent_fd(f: BatchObjective, x0: np.ndarray, scale: np.ndarray, *, h: float = 0.1, step: float = 1.0,
                        max_iterations: int = 50, min_step: float = 1e-3, tries: int = 6) -> MethodResult:
    """Steepest descent in coordinates scaled by `scale` (5,), the gradient by central differences of
    width h (one batch of 2 n points), a backtracking line search of `tries` step lengths (one batch)
    starting at twice the last accepted step. Stops when no step of at least min_step improves."""
    scale = np.asarray(scale, float)
    n = len(scale)
    track = EvaluationTracker(f)
    x = np.asarray(x0, float)
    value = float(track(x[None])[0])
    for _ in range(max_iterations):
        offsets = np.vstack([np.diag(h * scale), -np.diag(h * scale)])
        values = track(x + offsets)
        gradient = (values[:n] - values[n:]) / (2.0 * h)  # in scaled coordinates
        norm = np.linalg.norm(gradient)
        if not np.isfinite(norm) or norm == 0.0:
            break
        found = _line_search(track, x, value, -scale * gradient / norm, step, tries)
        if found is None:
            step *= 0.5 ** tries
            if step < min_step:
                break
            continue
        x, value, accepted = found
        step = max(2.0 * accepted, min_step)
    return track.result("gradient descent (finite differences)", f"central differences, h = {h:g} x scale")


def quadratic_features(Z: np.ndarray) -> np.ndarray:
    """Features (k, 1 + n + n(n+1)/2) of a full quadratic model: 1, z_i, z_i z_j (i <= j)."""
    Z = np.atleast_2d(Z)
    n = Z.shape[1]
    pairs = [Z[:, i] * Z[:, j] for i in range(n) for j in range(i, n)]
    return np.column_stack([np.ones(len(Z)), Z] + pairs)


def quadratic_gradient_hessian(coefficients: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gradient (n,) and Hessian (n, n) at z = 0 of the quadratic model with these coefficients."""
    g = coefficients[1:n + 1].copy()
    H = np.zeros((n, n))
    k = n + 1
    for i in range(n):
        for j in range(i, n):
            if i == j:
                H[i, i] = 2.0 * coefficients[k]
            else:
                H[i, j] = H[j, i] = coefficients[k]
            k += 1
    return g, H


def gradient_descent_response_surface(f: BatchObjective, x0: np.ndarray, width: np.ndarray, *,
                                      max_iterations: int = 40, min_width: float = 1e-3) -> MethodResult:
    """Descent on a Box-Behnken quadratic response surface (Sec. 5.7).

    At x the design (one batch) is placed with half-widths r * width (5,) (r = 1 first: 20 mm in the
    thesis); a full quadratic is fitted by least squares to its feasible points; the step goes along
    the model's negative gradient to the model's minimum on that line (at most 2 r), and the candidates
    step, step/2, step/4 are tried in one batch. Then r becomes half the accepted step length (Sec. 5.7),
    or is halved when nothing improved; stops below min_width.
    """
    width = np.asarray(width, float)
    n = len(width)
    design = box_behnken_design(n)
    track = EvaluationTracker(f)
    x = np.asarray(x0, float)
    value = float(track(x[None])[0])
    r = 1.0
    for _ in range(max_iterations):
        points = x + r * design * width
        fitness = track(points)
        ok = track.feasible[-1]
        if ok.sum() < design.shape[0] // 2 + 1:
            r *= 0.5
            if r < min_width:
                break
            continue
        coefficients, *_ = np.linalg.lstsq(quadratic_features(design[ok]), fitness[ok], rcond=None)
        g, H = quadratic_gradient_hessian(coefficients, n)
        norm = np.linalg.norm(g)
        if norm == 0.0:
            break
        d = -g / norm
        curvature = d @ H @ d
        t = min(2.0, -(g @ d) / curvature) if curvature > 0 else 2.0
        t = max(t * r, 1e-12)
        found = _line_search(track, x, value, d * width, t, 3)
        if found is None:
            r *= 0.5
        else:
            x, value, accepted = found
            r = 0.5 * accepted
        if r < min_width:
            break
    return track.result("gradient descent (response surface)", "Box-Behnken design, +-1 x width first")
