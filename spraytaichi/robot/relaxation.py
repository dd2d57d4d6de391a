"""Relaxed manipulator-path optimisation (thesis Sec. 5.8, with the fixed-placement fit of Sec. 5.9.2).

The joint path is a clamped B-spline (`bspline_path`); the objective is a Riemann sum at quadrature points
of a kernel whose derivatives w.r.t. q, q', q'' are spread onto the control points by the sparse basis
matrices (Sec. 5.8.2); L-BFGS-B minimises it with the joint limits as box bounds on the control points.

Mode 'workpiece' (Sec. 5.8, Eq. 5.44): the workpiece is carried by the tool along the path,
W_T_P(t) = M_T_E(q(t)) P_T_T(t)^-1 (Eq. 5.39), and its motion is penalised by

    L = l_alpha L_alpha + l_c L_c + l_col L_col + l_l L_l + l_wr L_a,wr + l_wt L_a,wt,

L_a,wr = |log(phi_P(t)^-1 phi_bar)|^2 (Eq. 5.40, phi_bar the sign-consistent mean of Eq. 5.43) and
L_a,wt = |o_P(t) - o_bar|^2 (Eq. 5.41, o_bar the mean of Eq. 5.42), with the thesis's weights
(0.1, 1e-3, 0.1, 1, 1e6, 0.01) of Sec. 5.8.3. Translations in L_a,wt and L_a,t are in millimetres (the
thesis's unit: with metres its 0.01 would leave translation free); everything else is SI (rad, s, m).

Mode 'path_following' (Sec. 5.9.2): the workpiece stays at a given pose M_T_P and the distance of the
end-effector to the tool path becomes the penalty: L_a,r = |log(phi_E^-1 phi_T)|^2 and
L_a,t = |o_E - o_T|^2 (mm^2), weights 1000 and 0.01 (Sec. 5.9.1's), with L_alpha, L_c, L_col, L_l as above.

L_col: the clearance d (m) between the arm's proxy spheres and the workpiece (trilinear distance grid of
the sphere proxy, analytic gradient: `path_kernels.ArmClearance`) and the floor, in Eq. 5.21's barrier
-log(d + eps), continued below d0 = 10 mm by its quadratic Taylor polynomial so that a penetration has
a finite value and a slope back out (`path_kernels.collision_kernel`). It is summed at its own, sparser
quadrature points (the thesis: 371 instead of 1,238).

Initial path (Sec. 5.8.2): a constant configuration, the best of a regular grid over joints 4, 5, 6
(the others at zero), or a given configuration. Post-processing: the workpiece path's mean pose
(Eq. 5.42, 5.43) is checked against the rigid placement problem (`placement_evaluation`); if it is
not feasible, the fixed-placement fit of Sec. 5.9.2 at that pose is the fallback.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from ..errors import RobotError
from .bspline_path import JointSpline, SplineSamples, acceleration_term, clamped_knots, joint_limit_term
from .objectives import EPS_MANIPULABILITY
from .path_kernels import (
    ArmClearance,
    arm_frames,
    carried_frames,
    collision_kernel,
    condition_gradient,
    left_jacobian,
    quaternion_log_distance,
    quaternion_rates,
    quaternions,
    rotation_exp,
    rotation_spread,
    spray_direction_distance,
    translation_spread,
)

MODES = ("workpiece", "path_following", "combined")
TASK_ONLY_MODES = ("coating",)  # a path_following fit, then `time_reparametrisation` (the task runs both)
ROTATION_DISTANCES = ("full", "spray_direction")
MM = 1000.0  # translations of L_a,wt and L_a,t in mm
COLLISION_D0 = 0.01  # m: below this clearance the barrier is continued by its Taylor polynomial
BOUND_INSET = 1e-6  # rad: control-point bounds this far inside the joint limits (finite barrier)
POSE_SCALING = (80.0, 0.5)  # Sec. 5.9.1: mm per unit of the translation variables, rad per unit of rotation
PATH_TERMS = ("acceleration", "condition", "collision", "joint_limits", "path_rotation", "path_translation")
TERMS = {"workpiece": ("acceleration", "condition", "collision", "joint_limits", "workpiece_rotation",
                       "workpiece_translation"),
         "path_following": PATH_TERMS,
         "combined": PATH_TERMS}


@dataclass(frozen=True)
class RelaxationWeights:
    """lambda of Eq. 5.44 (Sec. 5.8.3: 0.1, 1e-3, 0.1, 1, 1e6, 0.01) and of the path-following terms
    (Sec. 5.9.1: lambda_a,r = 1000, lambda_a,t = 0.01); lambda_coat of Sec. 5.9.3 (1e6; used by the
    time reparametrisation only)."""

    acceleration: float = 0.1
    condition: float = 1e-3
    collision: float = 0.1
    joint_limits: float = 1.0
    workpiece_rotation: float = 1e6
    workpiece_translation: float = 0.01
    path_rotation: float = 1000.0
    path_translation: float = 0.01
    coating: float = 1e6


@dataclass
class RelaxationProblem:
    """The relaxed objective over the control points of a joint path (and, in mode 'combined', the
    workpiece pose).

    robot: RobotModel; tool_poses (N, 4, 4) m: P_T_T at times (N,) s; clearance: an ArmClearance or None
    (no collision term); mode: 'workpiece', 'path_following' (then workpiece_pose M_T_P (4, 4) m) or
    'combined' (workpiece_pose: the initial pose, the base frame's identity by default as in the thesis);
    n_control control points, n_quadrature and n_collision quadrature points (tool poses taken evenly
    along the path); q3_range: the elbow range free of self-collision (bounds of joint 3);
    rotation_distance: 'full' (|log(phi_E^-1 phi_T)|^2) or 'spray_direction' (only the TCP x axes,
    `path_kernels.spray_direction_distance`); pose_scaling: (mm, rad) per unit of the pose variables.

    Mode 'combined' (Sec. 5.9.1): the variables are the control points and v (6,), the workpiece pose
    M_T_P(v) = (Exp(s_r v[3:]) R0, o0 + s_t v[:3] / 1000) about the initial pose (R0, o0), with the
    variable scaling (s_t, s_r) = (80 mm, 0.5 rad) of the thesis."""

    robot: object
    tool_poses: np.ndarray
    times: np.ndarray
    clearance: ArmClearance | None
    mode: str = "workpiece"
    workpiece_pose: np.ndarray | None = None
    weights: RelaxationWeights = field(default_factory=RelaxationWeights)
    n_control: int = 371
    n_quadrature: int = 1238
    n_collision: int = 371
    q3_range: tuple = (-math.inf, math.inf)
    rotation_distance: str = "full"
    pose_scaling: tuple = POSE_SCALING

    def __post_init__(self):
        if self.mode in TASK_ONLY_MODES:
            raise RobotError(f"relaxation mode {self.mode!r} is not a RelaxationProblem mode: it is a "
                             "'path_following' fit followed by robot.time_reparametrisation")
        if self.mode not in MODES:
            raise RobotError(f"unknown relaxation mode {self.mode!r} (one of {', '.join(MODES)})")
        if self.mode == "path_following" and self.workpiece_pose is None:
            raise RobotError("mode 'path_following' needs a workpiece pose")
        if self.rotation_distance not in ROTATION_DISTANCES:
            raise RobotError(f"rotation_distance must be one of {', '.join(ROTATION_DISTANCES)}, "
                             f"got {self.rotation_distance!r}")
        if self.mode == "combined" and self.workpiece_pose is None:
            self.workpiece_pose = np.eye(4)  # Sec. 5.9.1: initialised as the world reference frame
        n = len(self.times)
        for name, count in (("n_quadrature", self.n_quadrature), ("n_collision", self.n_collision)):
            if not 2 <= count <= n:
                raise RobotError(f"{name} must lie in [2, {n}] (the number of tool poses), got {count}")
        self.knots = clamped_knots(self.n_control, float(self.times[-1]), t_start=float(self.times[0]))
        self.index = np.unique(np.round(np.linspace(0, n - 1, self.n_quadrature)).astype(int))
        self.collision_index = np.unique(np.round(np.linspace(0, n - 1, self.n_collision)).astype(int))
        self.main = SplineSamples.at(self.knots, self.times[self.index])
        self.coll = SplineSamples.at(self.knots, self.times[self.collision_index])
        tool_poses = np.asarray(self.tool_poses, float)
        tool = self.robot.tool
        if self.mode == "workpiece":
            # W_T_P = F(q) tool P_T_T^-1 (Eq. 5.39): constant offsets per quadrature point
            self.offsets = tool @ np.linalg.inv(tool_poses[self.index])
            self.collision_offsets = tool @ np.linalg.inv(tool_poses[self.collision_index])
        else:
            self.local_targets = tool_poses[self.index]  # P_T_T: TCP targets in the workpiece frame
        lower, upper = self.robot.lower + BOUND_INSET, self.robot.upper - BOUND_INSET
        lower[2] = max(lower[2], self.q3_range[0] + BOUND_INSET)
        upper[2] = min(upper[2], self.q3_range[1] - BOUND_INSET)
        self.lower, self.upper = lower, upper
        self.history: list[dict] = []

    @property
    def term_names(self) -> tuple:
        return TERMS[self.mode]

    @property
    def n_pose(self) -> int:
        """Number of pose variables: 6 in mode 'combined', else 0."""
        return 6 if self.mode == "combined" else 0

    def bounds(self) -> list[tuple[float, float]]:
        """Box bounds of the flattened variables (n * 6 + n_pose): the joint limits on the control points
        (convex-hull property), the pose variables free."""
        return [(lo, hi) for _ in range(self.n_control) for lo, hi in zip(self.lower, self.upper)] \
            + [(None, None)] * self.n_pose

    def pose_at(self, v: np.ndarray | None = None) -> np.ndarray:
        """The workpiece pose M_T_P (4, 4): the given one, or in mode 'combined' the pose of variables v (6,)."""
        if self.mode != "combined" or v is None:
            return self.workpiece_pose
        s_t, s_r = self.pose_scaling
        T = np.eye(4)
        T[:3, :3] = rotation_exp(s_r * np.asarray(v[3:], float)) @ self.workpiece_pose[:3, :3]
        T[:3, 3] = self.workpiece_pose[:3, 3] + s_t * np.asarray(v[:3], float) / MM
        return T

    def pose_chain(self, v: np.ndarray, g_pose: np.ndarray) -> np.ndarray:
        """dF/dv (6,) from dF/d(pose) (6,) = (dF/dt (m), dF/dw (angular velocity, base frame))."""
        s_t, s_r = self.pose_scaling
        return np.r_[s_t / MM * g_pose[:3], s_r * left_jacobian(s_r * np.asarray(v[3:], float)).T @ g_pose[3:]]

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(C (n, 6), v (n_pose,) or None) of the flattened variables x (n * 6 + n_pose)."""
        x = np.asarray(x, float).ravel()
        C = x[:6 * self.n_control].reshape(self.n_control, 6)
        return C, (x[6 * self.n_control:] if self.n_pose else None)

    def evaluate(self, C: np.ndarray, gradient: bool = True, v: np.ndarray | None = None
                 ) -> tuple[float, np.ndarray | None, dict]:
        """Combined objective F (Eq. 5.44 or its path-following variant), dF/dC (n, 6) or None, and the
        integrated sub-objectives {name: F_name} (unweighted) for control points C (n, 6) (and pose
        variables v (6,), mode 'combined'; None: zero, the initial pose)."""
        total, gC, _, terms = self.evaluate_all(C, v, gradient)
        return total, gC, terms

    def evaluate_vector(self, x: np.ndarray, gradient: bool = True) -> tuple[float, np.ndarray | None, dict]:
        """F, dF/dx (n * 6 + n_pose,) or None and the sub-objectives for the flattened variables x."""
        C, v = self.split(x)
        total, gC, gv, terms = self.evaluate_all(C, v, gradient)
        if not gradient:
            return total, None, terms
        return total, (np.r_[gC.ravel(), gv] if self.n_pose else gC.ravel()), terms

    def evaluate_all(self, C: np.ndarray, v: np.ndarray | None, gradient: bool = True) -> tuple:
        """(F, dF/dC (n, 6), dF/dv (n_pose,), terms); the gradients are None without gradient."""
        C = np.asarray(C, float).reshape(self.n_control, 6)
        if self.n_pose and v is None:
            v = np.zeros(self.n_pose)
        w = self.weights
        terms, grads, pose_grads = {}, {}, {}
        terms["acceleration"], grads["acceleration"] = acceleration_term(self.main, C)
        terms["joint_limits"], grads["joint_limits"] = joint_limit_term(self.main, C, self.robot.lower, self.robot.upper)
        q = self.main.B0 @ C
        dt = self.main.weights
        wc, dwc = condition_gradient(self.robot, q, gradient)
        inverse = 1.0 / (wc + EPS_MANIPULABILITY)
        terms["condition"] = float(dt @ inverse)
        if gradient:
            grads["condition"] = self.main.pull_back(dq=(dt * -inverse ** 2)[:, None] * dwc)
        R, o, z = arm_frames(self.robot, q)
        if self.mode == "workpiece":
            X, Jp = carried_frames(R, o, z, self.offsets)
            phi = quaternions(X[:, :3, :3])
            F_r, g_phi, _ = rotation_spread(phi, dt)
            F_t, g_o, _ = translation_spread(MM * X[:, :3, 3], dt)
            names = ("workpiece_rotation", "workpiece_translation")
            g_rot = np.einsum("mik,mk->mi", quaternion_rates(phi, z), g_phi)
        else:
            names = ("path_rotation", "path_translation")
            F_r, g_rot, F_t, g_o, Jp, pose_grads = self.path_terms(R, o, z, v, dt)
        terms[names[0]] = F_r
        grads[names[0]] = self.main.pull_back(dq=g_rot)
        terms[names[1]] = F_t
        grads[names[1]] = self.main.pull_back(dq=MM * np.einsum("mki,mk->mi", Jp, g_o))
        terms["collision"], grads["collision"], pose_grads["collision"] = self.collision_term(C, gradient, v)
        total = sum(getattr(w, name) * terms[name] for name in self.term_names)
        if not gradient:
            return float(total), None, None, terms
        grad = sum(getattr(w, name) * grads[name] for name in self.term_names)
        gv = None
        if self.n_pose:
            g_pose = sum(getattr(w, name) * pose_grads[name] for name in pose_grads)
            gv = self.pose_chain(v, g_pose)
        return float(total), grad, gv, terms

    def path_terms(self, R, o, z, v, dt) -> tuple:
        """The tool-path distance at the quadrature points (Sec. 5.9): F_a,r and its dF/dq (m, 6), F_a,t and
        dF/d(1000 o_E) (m, 3), the TCP position Jacobian (m, 3, 6), and {name: dF/d(pose) (6,)} (mode
        'combined': a translation dt of the workpiece moves the targets by dt, a turn w by w x (o_T - o_P))."""
        W = self.pose_at(v)
        targets = W @ self.local_targets
        X, Jp = carried_frames(R, o, z, self.robot.tool)
        if self.rotation_distance == "full":
            phi, phi_t = quaternions(X[:, :3, :3]), quaternions(targets[:, :3, :3])
            f, g_a, g_b = quaternion_log_distance(phi, phi_t)
            g_rot = np.einsum("mik,mk->mi", quaternion_rates(phi, z), dt[:, None] * g_a)
            axes = np.broadcast_to(np.eye(3), (len(phi), 3, 3))
            w_rot = np.einsum("mik,mk->i", quaternion_rates(phi_t, axes), dt[:, None] * g_b)
        else:  # spray directions: the TCP x axes
            f, torque = spray_direction_distance(X[:, :3, 0], targets[:, :3, 0])
            g_rot = np.einsum("mik,mk->mi", z, dt[:, None] * torque)
            w_rot = -(dt[:, None] * torque).sum(axis=0)
        dev = MM * (X[:, :3, 3] - targets[:, :3, 3])
        g_o = 2.0 * dt[:, None] * dev
        pose_grads = {}
        if self.n_pose:
            lever = targets[:, :3, 3] - W[:3, 3]
            pose_grads = {"path_rotation": np.r_[np.zeros(3), w_rot],
                          "path_translation": -MM * np.r_[g_o.sum(axis=0), np.cross(lever, g_o).sum(axis=0)]}
        return float(dt @ f), g_rot, float(dt @ np.sum(dev ** 2, axis=1)), g_o, Jp, pose_grads

    def sub_gradients(self, C: np.ndarray, v: np.ndarray | None = None) -> dict:
        """{name: dF_name/dx} of every unweighted sub-objective (for the gradient tests): (n, 6) arrays, or in
        mode 'combined' flattened (n * 6 + 6,) with the pose variables v (6,) last."""
        saved = self.weights
        out = {}
        try:
            for name in self.term_names:
                self.weights = RelaxationWeights(**{k: (1.0 if k == name else 0.0) for k in saved.__dataclass_fields__})
                if self.n_pose:
                    out[name] = self.evaluate_vector(np.r_[np.ravel(C), np.zeros(6) if v is None else v])[1]
                else:
                    out[name] = self.evaluate(C)[1]
        finally:
            self.weights = saved
        return out

    def workpiece_at(self, q: np.ndarray, offsets: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        """Workpiece poses (m, 4, 4) in the base frame for configurations q (m, 6)."""
        if self.mode != "workpiece":
            return np.broadcast_to(self.pose_at(v), (len(q), 4, 4))
        R, o, z = arm_frames(self.robot, q)
        return carried_frames(R, o, z, offsets)[0]

    def collision_term(self, C: np.ndarray, gradient: bool = True, v: np.ndarray | None = None) -> tuple:
        """F_col = sum_j L_col(d(q(t_j))) Delta t_j at the collision quadrature points, dF/dC (n, 6) and
        dF/d(pose) (6,) (mode 'combined'; else zeros)."""
        if self.clearance is None:
            return 0.0, np.zeros_like(C), np.zeros(6)
        q = self.coll.B0 @ C
        moving = self.mode == "workpiece"
        pose = self.workpiece_at(q, self.collision_offsets) if moving else self.pose_at(v)
        d, dd, d_pose = self.clearance.clearance(self.robot, q, pose, moving, gradient, pose_gradient=True) \
            if not moving else (*self.clearance.clearance(self.robot, q, pose, moving, gradient), None)
        value, slope = collision_kernel(d, COLLISION_D0)
        dt = self.coll.weights
        if not gradient:
            return float(dt @ value), np.zeros_like(C), np.zeros(6)
        grad = self.coll.pull_back(dq=(dt * slope)[:, None] * dd)
        g_pose = (dt * slope) @ d_pose if d_pose is not None else np.zeros(6)
        return float(dt @ value), grad, g_pose

    def clearances(self, C: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        """Clearance d (m) at the collision quadrature points of the path with control points C."""
        q = self.coll.B0 @ np.asarray(C).reshape(self.n_control, 6)
        moving = self.mode == "workpiece"
        pose = self.workpiece_at(q, self.collision_offsets) if moving else self.pose_at(v)
        return self.clearance.clearance(self.robot, q, pose, moving, gradient=False)[0]

    def record(self, total: float, terms: dict, stage: str) -> None:
        self.history.append({"evaluation": len(self.history) + 1, "stage": stage, "objective": total,
                             **{name: terms[name] for name in self.term_names},
                             **{f"weighted_{name}": getattr(self.weights, name) * terms[name] for name in self.term_names}})


def wrist_grid(counts: tuple = (5, 9, 5)) -> np.ndarray:
    """Regular grid of constant configurations (k, 6) over joints 4, 5, 6 (joints 1-3 at zero): joints 4 and 6
    at 45 deg steps around zero, joint 5 at 22.5 deg steps around zero (the default 5 x 9 x 5 = 225
    samples, the thesis's count, contains its initial solution (0, 0, 0, 0, -pi/4, 0))."""
    def centred(count, step_deg):
        return math.radians(step_deg) * (np.arange(count) - (count - 1) / 2)

    q4, q5, q6 = np.meshgrid(centred(counts[0], 45.0), centred(counts[1], 22.5), centred(counts[2], 45.0),
                             indexing="ij")
    grid = np.zeros((q4.size, 6))
    grid[:, 3], grid[:, 4], grid[:, 5] = q4.ravel(), q5.ravel(), q6.ravel()
    return grid


@dataclass
class Initialisation:
    """Constant-configuration sampling (Sec. 5.8.2): candidates (k, 6) rad, their objective (k,) and
    sub-objectives, the chosen index, evaluations and seconds."""

    candidates: np.ndarray
    objective: np.ndarray
    terms: list
    best: int
    seconds: float

    @property
    def configuration(self) -> np.ndarray:
        return self.candidates[self.best]


def workpiece_tilt(problem: RelaxationProblem, q: np.ndarray) -> float:
    """Angle (rad) between the workpiece's e_z and the base's e_z for the constant path at q (6,), at the
    first quadrature point (mode 'workpiece'): the hemisphere constraint of Sec. 5.5 asks for at most
    max_tilt."""
    X = problem.workpiece_at(np.atleast_2d(q), problem.offsets[:1])
    return float(np.arccos(np.clip(X[0, 2, 2], -1.0, 1.0)))


def initial_configuration(problem: RelaxationProblem, candidates: np.ndarray,
                          max_tilt: float = math.pi / 2, stage: str = "initialisation") -> Initialisation:
    """Evaluate every constant path at candidates (k, 6) (clipped into the bounds) and pick the lowest among
    those whose induced workpiece faces the upper hemisphere (tilt <= max_tilt, Sec. 5.5's placement
    constraint; mode 'workpiece' only, and all candidates when none does)."""
    start = time.perf_counter()
    candidates = np.clip(np.atleast_2d(candidates), problem.lower, problem.upper)
    values, terms = [], []
    for q in candidates:
        total, _, sub = problem.evaluate(np.tile(q, (problem.n_control, 1)), gradient=False)
        problem.record(total, sub, stage)
        values.append(total)
        terms.append(sub)
    values = np.array(values)
    allowed = np.ones(len(values), bool)
    if problem.mode == "workpiece":
        allowed = np.array([workpiece_tilt(problem, q) <= max_tilt + 1e-9 for q in candidates])
        allowed = allowed if allowed.any() else np.ones(len(values), bool)
    best = int(np.flatnonzero(allowed)[np.argmin(values[allowed])])
    return Initialisation(candidates, values, terms, best, time.perf_counter() - start)


@dataclass
class Optimisation:
    """L-BFGS-B result: control points (n, 6), final objective and sub-objectives, evaluations, iterations,
    seconds, scipy's message, and the pose variables (6,) of mode 'combined' (else None)."""

    control: np.ndarray
    objective: float
    terms: dict
    evaluations: int
    iterations: int
    seconds: float
    message: str
    pose_variables: np.ndarray | None = None


def optimise(problem: RelaxationProblem, C0: np.ndarray, max_evaluations: int = 300,
             max_iterations: int = 1000, stage: str = "optimisation", v0: np.ndarray | None = None) -> Optimisation:
    """L-BFGS-B over the control points from C0 (n, 6) (and the pose variables from v0 (6,), zero by default,
    in mode 'combined'), every evaluation (function and gradient) recorded in problem.history under
    `stage`."""
    start = time.perf_counter()
    count = [0]

    def fun(x):
        total, grad, terms = problem.evaluate_vector(x)
        count[0] += 1
        problem.record(total, terms, stage)
        return total, grad

    x0 = np.clip(np.asarray(C0, float), problem.lower, problem.upper).ravel()
    if problem.n_pose:
        x0 = np.r_[x0, np.zeros(problem.n_pose) if v0 is None else np.asarray(v0, float)]
    result = minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=problem.bounds(),
                      options={"maxfun": max_evaluations, "maxiter": max_iterations, "maxcor": 20})
    C, v = problem.split(result.x)
    total, _, terms = problem.evaluate_vector(result.x, gradient=False)
    return Optimisation(C, total, terms, count[0], int(result.nit), time.perf_counter() - start, str(result.message),
                        None if v is None else v.copy())


def mean_workpiece_pose(problem: RelaxationProblem, C: np.ndarray) -> np.ndarray:
    """The stabilised workpiece pose (4, 4) (Sec. 5.8.2 post-processing): the Delta t-weighted mean position
    (Eq. 5.42) and the sign-consistent mean rotation (Eq. 5.43) of the workpiece path at the quadrature
    points."""
    from .path_kernels import sign_consistent_mean

    q = problem.main.B0 @ np.asarray(C).reshape(problem.n_control, 6)
    X = problem.workpiece_at(q, problem.offsets)
    mean_q = sign_consistent_mean(quaternions(X[:, :3, :3]))[0]
    w, x, y, zq = mean_q
    R = np.array([[1 - 2 * (y * y + zq * zq), 2 * (x * y - w * zq), 2 * (x * zq + w * y)],
                  [2 * (x * y + w * zq), 1 - 2 * (x * x + zq * zq), 2 * (y * zq - w * x)],
                  [2 * (x * zq - w * y), 2 * (y * zq + w * x), 1 - 2 * (x * x + y * y)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = problem.main.weights @ X[:, :3, 3] / problem.main.weights.sum()
    return T


def path_deviation(robot, q: np.ndarray, workpiece_pose: np.ndarray, tool_poses: np.ndarray) -> dict:
    """Deviation of the end-effector path q (N, 6) from the tool path P_T_T (N, 4, 4) placed at M_T_P (4, 4):
    max and rms of the TCP position error (mm) and the max rotation angle (deg)."""
    tcp = robot.tcp_fk(q)
    target = workpiece_pose @ tool_poses
    error = np.linalg.norm(tcp[:, :3, 3] - target[:, :3, 3], axis=1) * MM
    f, _, _ = quaternion_log_distance(quaternions(tcp[:, :3, :3]), quaternions(target[:, :3, :3]))
    angle = np.degrees(2.0 * np.sqrt(f))
    return {"deviation_max_mm": float(error.max()), "deviation_rms_mm": float(np.sqrt(np.mean(error ** 2))),
            "deviation_max_deg": float(angle.max())}


@dataclass
class RelaxationSettings:
    """What `solve_relaxation` runs: the mode, weights, sizes (thesis: 371 control points, 1,238 and 371
    quadrature points), the wrist grid of the initial sampling or a given initial configuration (6,) rad,
    or an initial joint path (N, 6) rad at the tool path's times (fitted by the B-spline; Sec. 5.8.2's
    alternative start, e.g. the rigid IK path of a placement), the L-BFGS-B budgets, whether the
    5.9.2 fallback runs when the mean pose is not rigid-feasible, the rotational distance of the
    path-following terms ('full' or 'spray_direction') and the pose variables' scaling (mode 'combined')."""

    mode: str = "workpiece"
    weights: RelaxationWeights = field(default_factory=RelaxationWeights)
    n_control: int = 371
    n_quadrature: int = 1238
    n_collision: int = 371
    wrist_counts: tuple = (5, 9, 5)
    initial_configuration: np.ndarray | None = None
    initial_path: np.ndarray | None = None
    max_evaluations: int = 300
    fallback_max_evaluations: int = 300
    fallback: bool = True
    rotation_distance: str = "full"
    pose_scaling: tuple = POSE_SCALING


@dataclass
class RelaxationOutcome:
    """Everything a relaxation run found (plain data for the task).

    problem: the RelaxationProblem of the main run (its history holds every evaluation of the main run and
    of the fallback, stage-tagged); initialisation, optimisation (and fallback, or None); mean_pose (4, 4):
    the stabilised workpiece pose M_T_P (mode workpiece) or the given one; placement_x (5,): that pose in
    the placement chart; rigid: the rigid problem's Evaluation there (feasible?, fitness, q); final_pose
    (4, 4) and q (N, 6) rad at the tool path's times: the path handed on (the rigid IK path when the mean
    pose is feasible, else the fallback's or the relaxed path), source naming which; relaxed_deviation:
    the relaxed path's deviation from the tool path at the mean pose; deviation: the final path's;
    collision_free (sphere proxy at every tool pose, and pybullet), within_limits; fitness: the final
    path's fitness on the placement scale (Eq. 5.34 with the placement weights); timings_s."""

    problem: RelaxationProblem
    initialisation: Initialisation
    optimisation: Optimisation
    fallback: Optimisation | None
    mean_pose: np.ndarray
    placement_x: np.ndarray
    rigid: object
    final_pose: np.ndarray
    q: np.ndarray
    source: str
    relaxed_deviation: dict
    deviation: dict
    collision_free: bool
    within_limits: bool
    fitness: float
    sub_objectives: dict
    timings_s: dict

    @property
    def evaluations(self) -> int:
        return len(self.problem.history)


def pose_to_placement(pose: np.ndarray) -> np.ndarray:
    """The placement chart x (5,) of a workpiece pose M_T_P (4, 4): the base origin and z-axis in P (the base's
    turn about its own z-axis is dropped; joint 1 covers it)."""
    from .placement_chart import placement_from_axis

    base = np.linalg.inv(pose)
    return placement_from_axis(base[:3, 3], base[:3, 2])


def final_checks(robot, placement, q: np.ndarray, pose: np.ndarray) -> tuple[bool, bool, float, dict]:
    """(collision_free, within_limits, fitness, sub-objectives) of a joint path q (N, 6) with the workpiece at
    pose M_T_P: the sphere proxy at every tool pose, then pybullet's exact check; the fitness of Eq. 5.34
    with the placement problem's weights (`objectives.robot_path_sub_objectives`)."""
    from .objectives import robot_path_sub_objectives
    from .world import RobotWorld

    within = not bool(robot.limits_violated(q).any())
    free = placement.clearance.first_hit(robot, q, np.linalg.inv(pose)) < 0
    if free:
        with RobotWorld(robot, placement.workpiece, pose) as world:
            free = world.first_collision(q, placement.precheck_order)[0] < 0
    sub = robot_path_sub_objectives(robot, q, placement.times)
    return free, within, sub.fitness(placement.weights), sub.__dict__


def until_collision_free(problem: RelaxationProblem, result: Optimisation, placement, max_evaluations: int,
                         say=print, rounds: int = 3, factor: float = 10.0) -> Optimisation:
    """Penalty continuation for the soft collision constraint of a path-following fit: while the path
    collides at some tool pose (sphere proxy at every pose of `placement`, which is stricter than the
    collision quadrature points), multiply lambda_col by `factor` and continue L-BFGS-B from the last
    result, at most `rounds` times. problem.weights keeps the last weights used; the returned
    Optimisation sums evaluations and seconds."""
    from dataclasses import replace

    evaluations, seconds = result.evaluations, result.seconds
    for _ in range(rounds):
        q = JointSpline(problem.knots, result.control)(placement.times)
        base_in_workpiece = np.linalg.inv(problem.pose_at(result.pose_variables))
        if placement.clearance.first_hit(problem.robot, q, base_in_workpiece) < 0:
            break
        problem.weights = replace(problem.weights, collision=problem.weights.collision * factor)
        say(f"  the fit collides: lambda_col -> {problem.weights.collision:g}, continuing")
        result = optimise(problem, result.control, max_evaluations, stage=f"collision x{problem.weights.collision:g}",
                          v0=result.pose_variables)
        evaluations, seconds = evaluations + result.evaluations, seconds + result.seconds
    return replace(result, evaluations=evaluations, seconds=seconds)


def solve_relaxation(robot, placement, settings: RelaxationSettings, workpiece_pose: np.ndarray | None = None,
                     say=print) -> RelaxationOutcome:
    """Relax the manipulator path for the tool path of a PlacementProblem `placement` (its tool poses, times,
    workpiece, sphere proxy and placement weights), Sec. 5.8 (mode 'workpiece') or Sec. 5.9.2 (mode
    'path_following' at workpiece_pose M_T_P (4, 4)) or Sec. 5.9.1 (mode 'combined', the placement
    optimised too, from workpiece_pose or the identity), with the post-processing of Sec. 5.8.2 (mode
    'combined': the relaxed path at the optimised pose is the result; the pose is also evaluated as a
    rigid placement and reported)."""
    from .placement_chart import workpiece_pose as chart_pose
    from .placement_evaluation import PlacementWorker

    timings = {}
    clearance = ArmClearance.from_proxy(placement.clearance) if placement.clearance is not None else None
    q3_range = placement.clearance.q3_range if placement.clearance is not None else (-math.inf, math.inf)
    problem = RelaxationProblem(robot, placement.tool_poses, placement.times, clearance, mode=settings.mode,
                                workpiece_pose=workpiece_pose, weights=settings.weights, n_control=settings.n_control,
                                n_quadrature=settings.n_quadrature, n_collision=settings.n_collision, q3_range=q3_range,
                                rotation_distance=settings.rotation_distance, pose_scaling=settings.pose_scaling)
    if settings.initial_path is not None:
        start = time.perf_counter()
        C0 = JointSpline.fit(placement.times, settings.initial_path, settings.n_control).control
        C0 = np.clip(C0, problem.lower, problem.upper)
        total, _, sub = problem.evaluate(C0, gradient=False)
        problem.record(total, sub, "initialisation")
        init = Initialisation(np.zeros((0, 6)), np.array([total]), [sub], -1, time.perf_counter() - start)
        say(f"  initial path: the given joint path fitted by {settings.n_control} control points, objective {total:.6g}")
    else:
        candidates = wrist_grid(settings.wrist_counts) if settings.initial_configuration is None \
            else np.atleast_2d(settings.initial_configuration)
        init = initial_configuration(problem, candidates, placement.max_tilt)
        C0 = np.tile(init.configuration, (problem.n_control, 1))
        say(f"  initialisation: {len(candidates)} constant configurations in {init.seconds:.1f} s, best "
            f"{np.round(np.degrees(init.configuration), 1).tolist()} deg, objective {init.objective[init.best]:.6g}")
    timings["initialisation"] = init.seconds
    result = optimise(problem, C0, settings.max_evaluations)
    timings["optimisation"] = result.seconds
    say(f"  optimisation: {result.evaluations} evaluations in {result.seconds:.1f} s, objective {result.objective:.6g}")
    if settings.mode == "combined":
        result = until_collision_free(problem, result, placement, settings.max_evaluations, say)
    spline = JointSpline(problem.knots, result.control)
    relaxed_q = spline(placement.times)
    mean_pose = mean_workpiece_pose(problem, result.control) if settings.mode == "workpiece" \
        else problem.pose_at(result.pose_variables)
    relaxed_deviation = path_deviation(robot, relaxed_q, mean_pose, placement.tool_poses)
    x = pose_to_placement(mean_pose)
    start = time.perf_counter()
    worker = PlacementWorker(placement, robot)
    rigid = worker.evaluate(x[None], keep_path=True)[0]
    if rigid.feasible:  # confirm with pybullet at every tool pose
        rigid = worker.evaluate(x[None], keep_path=True, all_poses=True)[0]
    worker.close()
    timings["rigid_check"] = time.perf_counter() - start
    say(f"  mean pose {'feasible' if rigid.feasible else 'not feasible'} for the rigid path"
        + (f", fitness {rigid.fitness:.6g}" if rigid.feasible else f": {rigid.reason}"))
    fallback = None
    if settings.mode == "combined":
        final_pose, q, source = mean_pose, relaxed_q, "combined path and placement (Sec. 5.9.1)"
    elif rigid.feasible:
        final_pose, q, source = chart_pose(rigid.x_used), rigid.q, "rigid IK path at the mean pose"
    elif settings.fallback or settings.mode == "path_following":
        if settings.mode == "workpiece":
            # Sec. 5.9.2 at the mean pose projected onto the placement constraints (Sec. 5.5), as the rigid
            # check used it (the relaxation itself does not see those constraints)
            mean_pose = chart_pose(rigid.x_used)
            follow = RelaxationProblem(robot, placement.tool_poses, placement.times, clearance, mode="path_following",
                                       workpiece_pose=mean_pose, weights=settings.weights,
                                       n_control=settings.n_control, n_quadrature=settings.n_quadrature,
                                       n_collision=settings.n_collision, q3_range=q3_range,
                                       rotation_distance=settings.rotation_distance)
            follow.history = problem.history
            # the thesis's start for Sec. 5.9.2: the path reset to the best constant configuration
            reset = initial_configuration(follow, wrist_grid(settings.wrist_counts), stage="fallback initialisation")
            C0 = np.tile(reset.configuration, (follow.n_control, 1))
            fallback = optimise(follow, C0, settings.fallback_max_evaluations, stage="fallback")
            fallback = until_collision_free(follow, fallback, placement, settings.fallback_max_evaluations, say)
            timings["fallback"] = fallback.seconds
            say(f"  fallback (Sec. 5.9.2): {fallback.evaluations} evaluations in {fallback.seconds:.1f} s")
            q = JointSpline(problem.knots, fallback.control)(placement.times)
            source = "path-following fit (Sec. 5.9.2) at the projected mean pose"
        else:
            result = until_collision_free(problem, result, placement, settings.max_evaluations, say)
            q, source = JointSpline(problem.knots, result.control)(placement.times), "path-following fit (Sec. 5.9.2)"
        final_pose = mean_pose
    else:
        final_pose, q, source = mean_pose, relaxed_q, "relaxed path at the mean pose"
    start = time.perf_counter()
    free, within, fitness, sub = final_checks(robot, placement, q, final_pose)
    timings["final_checks"] = time.perf_counter() - start
    deviation = path_deviation(robot, q, final_pose, placement.tool_poses)
    return RelaxationOutcome(problem, init, result, fallback, mean_pose, x, rigid, final_pose, q, source,
                             relaxed_deviation, deviation, free, within, fitness, sub, timings)
