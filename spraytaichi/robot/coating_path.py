"""Coating-error minimisation over the joint path and the rate together (thesis Sec. 5.9.3, Eq. 5.47-5.51).

The variables are x = (C (n, 6) joint control points, v (6,) pose variables in mode 'combined', sigma
(n_s,) control values of the rate s'(t)). The objective is the one of Sec. 5.9.1 / 5.9.2 (the path's
shape terms of `relaxation.RelaxationProblem`) with its acceleration term F_alpha replaced by the
reparametrised F~_alpha of `time_reparametrisation`, plus lambda_coat F_coat:

    F_coat = (1 / A_M) sum_i A_i (h^s_i - h_i)^2 (heights in um),
    h_i = V_T sum_j f(p_i, q_j, s_j) s'(t_j) Delta t_j                                   (Eq. 5.51),

where gun j is the TCP of the end-effector path at the tool path's time t_j: q_j = 1000 R_W^T (X_o(q(t_j))
- W_o) (mm) and s_j = R_W^T X_x(q(t_j)) in the workpiece frame W, X = F(q) tool (`path_kernels.carried_frames`).

Gradient (chain rule of Sec. 5.8.2): the pose derivatives of every pair's flux df_ij/dq_j, df_ij/ds_j
(`compute.deposition_kernels.pair_flux_pose_gradient`) are weighted with dF/df_ij and summed per gun; in the
base frame (g_q = R_W dF/dq_j, g_s = R_W dF/ds_j) a joint i moves the gun by z_i x (X_o - o_i) and turns
its axis by z_i x X_x, so dF/dq_i = 1000 g_q . (z_i x (X_o - o_i)) + z_i . (X_x x g_s); these per-sample
derivatives are pulled back through the joint path's basis matrix at the gun times. A translation dt of the
workpiece gives -1000 sum_j g_q, a turn w about its origin sum_j (1000 g_q x (X_o - W_o) + g_s x X_x).
The rate enters linearly (dh_i/ds'(t_j) = V_T f_ij Delta t_j).

The pair list (cone and visibility, `deposition.coating.influence_pairs`) is that of the path the problem is
built at; a gun that leaves a sample's cone gives that pair zero flux, a sample entering a cone is not seen
until the pairs are rebuilt (`optimise_coating_path` rebuilds them between rounds).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import minimize

from ..compute.deposition_kernels import pair_flux_pose_gradient
from ..errors import RobotError
from .bspline_path import SplineSamples, basis_matrices, clamped_knots
from .objectives import time_weights
from .path_kernels import arm_frames, carried_frames
from .time_reparametrisation import UM_PER_MM

MM = 1000.0


@dataclass
class CoatingPathProblem:
    """F = path terms + lambda_alpha F~_alpha + lambda_coat F_coat over (C, v, sigma).

    path: a RelaxationProblem in mode 'path_following' or 'combined' (its weights: lambda_alpha is its
    acceleration weight); gun: GunModel; sample_pos, sample_normal (S, 3) mm in the workpiece frame;
    areas (S,) mm^2 (zero for samples left out); target (S,) mm; times (G,) s: the gun samples' times;
    sample_ptr (S + 1,), pair_gun (P,): the CSR pair list; n_rate control values of s'(t) in rate_bounds."""

    path: object
    gun: object
    sample_pos: np.ndarray
    sample_normal: np.ndarray
    areas: np.ndarray
    target: np.ndarray
    times: np.ndarray
    sample_ptr: np.ndarray
    pair_gun: np.ndarray
    n_rate: int = 371
    lambda_coat: float = 1e6
    rate_bounds: tuple = (0.1, 10.0)

    def __post_init__(self):
        if self.path.mode not in ("path_following", "combined"):
            raise RobotError(f"the coating path problem needs a 'path_following' or 'combined' path problem, "
                             f"got {self.path.mode!r}")
        if not 0.0 < self.rate_bounds[0] < self.rate_bounds[1]:
            raise RobotError(f"rate_bounds must satisfy 0 < low < high, got {self.rate_bounds}")
        self.times = np.asarray(self.times, float)
        self.rate_knots = clamped_knots(self.n_rate, float(self.times[-1]), t_start=float(self.times[0]))
        self.G0 = basis_matrices(self.rate_knots, self.times)[0]  # s'(t_j) at the gun samples
        self.Q0, self.Q1 = basis_matrices(self.rate_knots, self.path.main.times)[:2]
        self.gun_samples = SplineSamples.at(self.path.knots, self.times)  # the joint path at the gun times
        self.spray_dt = time_weights(self.times)
        self.area_total = float(np.sum(self.areas))
        self.kernel = self.gun.kernel_params()
        self.history: list[dict] = []
        self.set_pairs(self.sample_ptr, self.pair_gun)

    def set_pairs(self, sample_ptr: np.ndarray, pair_gun: np.ndarray) -> None:
        """Use the CSR pair list (S + 1,), (P,)."""
        self.sample_ptr = np.asarray(sample_ptr, np.int32)
        self.pair_gun = np.asarray(pair_gun, np.int32)
        self.pair_sample = np.repeat(np.arange(len(self.sample_ptr) - 1), np.diff(self.sample_ptr))

    @property
    def n_path(self) -> int:
        return 6 * self.path.n_control + self.path.n_pose

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """(C (n, 6), v (6,) or None, sigma (n_rate,)) of the flattened variables."""
        x = np.asarray(x, float).ravel()
        C, v = self.path.split(x[:self.n_path])
        return C, v, x[self.n_path:]

    def bounds(self) -> list[tuple]:
        return self.path.bounds() + [tuple(self.rate_bounds)] * self.n_rate

    def guns(self, C: np.ndarray, v: np.ndarray | None) -> tuple:
        """Gun positions (G, 3) mm and spray directions (G, 3) in the workpiece frame, with the base-frame
        frames X (G, 4, 4), position Jacobians (G, 3, 6), joint axes z (G, 6, 3) and the pose W (4, 4)."""
        q = self.gun_samples.B0 @ C
        R, o, z = arm_frames(self.path.robot, q)
        X, Jp = carried_frames(R, o, z, self.path.robot.tool)
        W = self.path.pose_at(v)
        Rw = W[:3, :3]
        positions = MM * (X[:, :3, 3] - W[:3, 3]) @ Rw
        directions = X[:, :3, 0] @ Rw
        return positions, directions, X, Jp, z, W

    def coating(self, C: np.ndarray, v: np.ndarray | None, sigma: np.ndarray, gradient: bool = True) -> tuple:
        """(F_coat um^2, heights (S,) mm, dF_coat/dC (n, 6), dF_coat/d(pose) (6,), dF_coat/dsigma) (the
        gradients None without gradient)."""
        positions, directions, X, Jp, z, W = self.guns(C, v)
        params, sticking_id, table = self.kernel
        f, df_pos, df_dir = pair_flux_pose_gradient(self.sample_ptr, self.pair_gun, positions, directions,
                                                    self.sample_pos, self.sample_normal, params, sticking_id, table)
        n_s, n_g = len(self.sample_pos), len(self.times)
        spray = (self.G0 @ sigma) * self.spray_dt  # s'(t_j) Delta t_j
        flow = self.gun.flow
        h = flow * np.bincount(self.pair_sample, weights=f * spray[self.pair_gun], minlength=n_s)
        r = UM_PER_MM * (self.target - h)
        F = float(self.areas @ r ** 2) / self.area_total
        if not gradient:
            return F, h, None, None, None
        dF_dh = -2.0 * UM_PER_MM / self.area_total * self.areas * r  # per mm of height
        dF_df = dF_dh[self.pair_sample] * flow * spray[self.pair_gun]
        g_pos = np.stack([np.bincount(self.pair_gun, weights=dF_df * df_pos[:, k], minlength=n_g) for k in range(3)], 1)
        g_dir = np.stack([np.bincount(self.pair_gun, weights=dF_df * df_dir[:, k], minlength=n_g) for k in range(3)], 1)
        g_q, g_s = g_pos @ W[:3, :3].T, g_dir @ W[:3, :3].T  # to the base frame
        x_axis = X[:, :3, 0]
        dq = MM * np.einsum("gki,gk->gi", Jp, g_q) + np.einsum("gik,gk->gi", z, np.cross(x_axis, g_s))
        gC = self.gun_samples.B0.T @ dq
        lever = MM * (X[:, :3, 3] - W[:3, 3])
        g_pose = np.r_[-MM * g_q.sum(axis=0), (np.cross(g_q, lever) + np.cross(g_s, x_axis)).sum(axis=0)]
        dF_dspray = np.bincount(self.pair_gun, weights=dF_dh[self.pair_sample] * flow * f, minlength=n_g)
        g_sigma = self.G0.T @ (dF_dspray * self.spray_dt)
        return F, h, gC, g_pose, g_sigma

    def acceleration(self, C: np.ndarray, sigma: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """F~_alpha = sum_k |alpha~_k|^2 s'_k Delta t_k (alpha~ = alpha / s'^2 - omega s'' / s'^3) at the
        quadrature points, dF/dC (n, 6) and dF/dsigma (n_rate,)."""
        main = self.path.main
        omega, alpha = main.B1 @ C, main.B2 @ C
        u, a = self.Q0 @ sigma, self.Q1 @ sigma
        dt = main.weights
        alpha_s = alpha / u[:, None] ** 2 - omega * (a / u ** 3)[:, None]
        sq = np.sum(alpha_s ** 2, axis=1)
        F = float(dt @ (sq * u))
        d_u = np.sum(alpha_s * (-2.0 * alpha / u[:, None] ** 3 + 3.0 * omega * (a / u ** 4)[:, None]), axis=1)
        d_a = -np.sum(alpha_s * omega, axis=1) / u ** 3
        g_sigma = self.Q0.T @ (dt * (2.0 * d_u * u + sq)) + self.Q1.T @ (dt * 2.0 * d_a * u)
        scale = (2.0 * dt * u)[:, None] * alpha_s
        gC = main.pull_back(dqd=scale * -(a / u ** 3)[:, None], dqdd=scale / u[:, None] ** 2)
        return F, gC, g_sigma

    def evaluate(self, x: np.ndarray, gradient: bool = True) -> tuple[float, np.ndarray | None, dict]:
        """F, dF/dx (len(x),) or None, and the unweighted sub-objectives (the path's, with 'acceleration'
        the reparametrised F~_alpha, and 'coating' F_coat)."""
        C, v, sigma = self.split(x)
        path = self.path
        lambda_alpha = path.weights.acceleration
        saved = path.weights
        path.weights = replace(saved, acceleration=0.0)  # F_alpha is replaced by F~_alpha
        try:
            total, gC, gv, terms = path.evaluate_all(C, None if v is None else v, gradient)
        finally:
            path.weights = saved
        F_a, gC_a, gs_a = self.acceleration(C, sigma)
        F_c, _, gC_c, gp_c, gs_c = self.coating(C, v, sigma, gradient)
        terms = {**terms, "acceleration": F_a, "coating": F_c}
        total = total + lambda_alpha * F_a + self.lambda_coat * F_c
        if not gradient:
            return float(total), None, terms
        gC = gC + lambda_alpha * gC_a + self.lambda_coat * gC_c
        parts = [gC.ravel()]
        if path.n_pose:
            parts.append(gv + self.lambda_coat * path.pose_chain(v, gp_c))
        parts.append(lambda_alpha * gs_a + self.lambda_coat * gs_c)
        return float(total), np.concatenate(parts), terms

    def heights(self, x: np.ndarray) -> np.ndarray:
        """Coating (S,) mm on the current pair list."""
        C, v, sigma = self.split(x)
        return self.coating(C, v, sigma, gradient=False)[1]

    def record(self, total: float, terms: dict, stage: str) -> None:
        weights = {**self.path.weights.__dict__, "coating": self.lambda_coat}
        self.history.append({"evaluation": len(self.history) + 1, "stage": stage, "objective": total, **terms,
                             **{f"weighted_{k}": weights.get(k, 1.0) * val for k, val in terms.items()}})


@dataclass
class CoatingPathResult:
    """x: the optimised variables; objective, sub-objectives, evaluations, seconds, L-BFGS-B messages."""

    x: np.ndarray
    objective: float
    terms: dict
    evaluations: int
    seconds: float
    messages: list


def optimise_coating_path(problem: CoatingPathProblem, x0: np.ndarray, max_evaluations: int = 300, rounds: int = 1,
                          rebuild_pairs=None) -> CoatingPathResult:
    """L-BFGS-B over x from x0 in `rounds` runs sharing max_evaluations; rebuild_pairs(positions, directions)
    -> (sample_ptr, pair_gun), where given, renews the pair list for the guns of the current path between
    rounds. Every evaluation is recorded in problem.history (stage 'coating path')."""
    start = time.perf_counter()
    bounds = problem.bounds()
    lo = np.array([-np.inf if b[0] is None else b[0] for b in bounds])
    hi = np.array([np.inf if b[1] is None else b[1] for b in bounds])
    x = np.clip(np.asarray(x0, float), lo, hi)
    count, messages = [0], []

    def fun(y):
        total, grad, terms = problem.evaluate(y)
        count[0] += 1
        problem.record(total, terms, "coating path")
        return total, grad

    per_round = max(1, max_evaluations // rounds)
    for k in range(rounds):
        if k and rebuild_pairs is not None:
            C, v, _ = problem.split(x)
            positions, directions = problem.guns(C, v)[:2]
            problem.set_pairs(*rebuild_pairs(positions, directions))
        result = minimize(fun, x, jac=True, method="L-BFGS-B", bounds=bounds,
                          options={"maxfun": per_round, "maxiter": 10 * per_round, "maxcor": 20})
        x = result.x
        messages.append(str(result.message))
    total, _, terms = problem.evaluate(x, gradient=False)
    return CoatingPathResult(x, total, terms, count[0], time.perf_counter() - start, messages)


def rate_spline_values(problem: CoatingPathProblem, sigma: np.ndarray) -> np.ndarray:
    """s'(t_j) (G,) at the gun samples."""
    return problem.G0 @ np.asarray(sigma, float)

