"""Objectives of a sampled manipulator path and the placement constraints (thesis Sec. 5.3.4, 5.4, 5.5).

A joint path is sampled at the tool path's time stamps t_0..t_m (s); every sub-objective is a kernel
L(t_j) per sample, integrated as the Riemann sum of Eq. 5.28 with the weights Delta t_j of Eq. 5.29:

- L_l     joint-limit barrier w_l of Eq. 5.22 (log barriers, desired angle, weights c_i);
- L_alpha |alpha|^2, joint accelerations from second differences over the path's own time stamps (5.17);
- L_m     1 / (w_m + eps), w_m = |det J| (Yoshikawa) (5.20);
- L_c     1 / (w_c + eps), w_c = sigma_min / sigma_max (5.20);
- L_col   -log(d + eps), d the clearance (m) between arm/gun and workpiece (5.21);
- the number of colliding samples (d <= 0), the hard collision constraint turned into a count (Sec. 5.5).

The combined fitness is the weighted sum of Eq. 5.34, lambda_l = 0.0005, lambda_alpha = 0.002,
lambda_c = 5e-8 by default (the thesis's weights; its c_0 = 0, c_i = 1 for the other joints). Units
here are SI (m, s, rad), so the absolute fitness values differ from the thesis's tables; only the
comparison between methods carries over.

Placement constraints (Sec. 5.5), for a robot base placed in the workpiece frame P by its origin o and
its z-axis u: (1) every workpiece point lies at least `min_height` above the base plane,
u . (p - o) >= min_height; (2) the workpiece surface faces the upper hemisphere of the base frame,
angle(u, e_z of P) <= max_tilt. Violations are projected back: u is rotated the shortest way onto the
cone of allowed axes, then o is moved along -u until the lowest point is high enough.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

EPS_MANIPULABILITY = 1e-6
EPS_BARRIER = 1e-10


@dataclass(frozen=True)
class ObjectiveWeights:
    """Weights lambda of Eq. 5.16; defaults are the three non-zero weights of Eq. 5.34."""

    joint_limits: float = 0.0005
    acceleration: float = 0.002
    condition: float = 5e-8
    manipulability: float = 0.0
    collision: float = 0.0
    colliding_samples: float = 0.0


@dataclass(frozen=True)
class SubObjectives:
    """Integrated sub-objectives of one joint path (each the Riemann sum of its kernel, Eq. 5.28)."""

    joint_limits: float
    acceleration: float
    manipulability: float
    condition: float
    collision: float
    colliding_samples: int

    def fitness(self, weights: ObjectiveWeights = ObjectiveWeights()) -> float:
        """Weighted sum (Eq. 5.16 / 5.34)."""
        return float(sum(getattr(weights, name) * value for name, value in asdict(self).items()))

    def as_array(self) -> np.ndarray:
        """(6,) in the order joint_limits, acceleration, manipulability, condition, collision, colliding_samples."""
        return np.array(list(asdict(self).values()), dtype=float)


SUB_OBJECTIVE_NAMES = ("joint_limits", "acceleration", "manipulability", "condition", "collision", "colliding_samples")


def time_weights(times: np.ndarray) -> np.ndarray:
    """Delta t_j of Eq. 5.29 for time stamps (m+1,) s: half the distance to the neighbours."""
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("time stamps must be a strictly increasing 1-D array of at least 2 values")
    dt = np.empty_like(t)
    dt[0] = 0.5 * (t[1] - t[0])
    dt[-1] = 0.5 * (t[-1] - t[-2])
    dt[1:-1] = 0.5 * (t[2:] - t[:-2])
    return dt


def joint_accelerations(q: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Joint accelerations (n, 6) rad/s^2 of samples q (n, 6) at times (n,) by the three-point second
    difference on a non-uniform grid; the end samples copy their neighbour's value."""
    q = np.asarray(q, dtype=float)
    t = np.asarray(times, dtype=float)
    alpha = np.zeros_like(q)
    if len(q) < 3:
        return alpha
    h0 = (t[1:-1] - t[:-2])[:, None]
    h1 = (t[2:] - t[1:-1])[:, None]
    alpha[1:-1] = 2.0 * ((q[2:] - q[1:-1]) / h1 - (q[1:-1] - q[:-2]) / h0) / (h0 + h1)
    alpha[0], alpha[-1] = alpha[1], alpha[-2]
    return alpha


def joint_limit_barrier(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, desired: np.ndarray | None = None,
                        c: np.ndarray | None = None, eps: float = EPS_BARRIER) -> np.ndarray:
    """w_l of Eq. 5.22 per sample: q (n, 6) rad -> (n,).

    desired defaults to the middle of each range, c to (0, 1, 1, 1, 1, 1) (the thesis's choice: joint 1
    is free). Angles on or beyond a limit give the barrier value of the limit, -log(eps) terms.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    desired = 0.5 * (lower + upper) if desired is None else np.asarray(desired, float)
    c = np.r_[0.0, np.ones(q.shape[1] - 1)] if c is None else np.asarray(c, float)
    upper_ratio = np.clip((upper - q) / (upper - desired), 0.0, None)
    lower_ratio = np.clip((q - lower) / (desired - lower), 0.0, None)
    scale = (upper - desired) / (desired - lower)
    terms = -c * np.log(upper_ratio + eps) * scale - c * np.log(lower_ratio + eps)
    return terms.sum(axis=1)


def inverse_measure(w: np.ndarray, eps: float = EPS_MANIPULABILITY) -> np.ndarray:
    """L_m or L_c of Eq. 5.20: 1 / (w + eps) for a manipulability or condition measure w >= 0."""
    return 1.0 / (np.asarray(w, dtype=float) + eps)


def collision_barrier(distance: np.ndarray, eps: float = EPS_BARRIER) -> np.ndarray:
    """L_col of Eq. 5.21: -log(d + eps) for clearances d (m); d <= 0 counts as d = 0."""
    return -np.log(np.clip(np.asarray(distance, dtype=float), 0.0, None) + eps)


def path_sub_objectives(q: np.ndarray, times: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                        manipulability: np.ndarray, condition: np.ndarray,
                        distance: np.ndarray | None = None) -> SubObjectives:
    """All sub-objectives of a joint path q (n, 6) rad at times (n,) s.

    manipulability, condition (n,) are w_m and w_c at every sample (from the robot's Jacobian);
    distance (n,) m is the clearance at every sample, or None when no clearance was computed
    (then L_col = 0 and no sample counts as colliding).
    """
    dt = time_weights(times)
    limit = joint_limit_barrier(q, lower, upper)
    accel = np.sum(joint_accelerations(q, times) ** 2, axis=1)
    if distance is None:
        collision, colliding = 0.0, 0
    else:
        collision = float(collision_barrier(distance) @ dt)
        colliding = int(np.count_nonzero(np.asarray(distance) <= 0.0))
    return SubObjectives(joint_limits=float(limit @ dt), acceleration=float(accel @ dt),
                         manipulability=float(inverse_measure(manipulability) @ dt),
                         condition=float(inverse_measure(condition) @ dt),
                         collision=collision, colliding_samples=colliding)


def jacobian_measures(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w_m, w_c) (n,) at the configurations q (n, 6): |det J| and sigma_min / sigma_max of the flange
    Jacobian, from the Taichi kernel `compute.arm_kernels.arm_jacobian_measures` (the reference is
    `jacobian_measures_numpy`)."""
    from ..compute.arm_kernels import arm_jacobian_measures

    return arm_jacobian_measures(q, robot.joint_origins)


def jacobian_measures_numpy(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`jacobian_measures` in numpy: |det J| by the wrist's block structure
    (RobotModel.manipulability_from_frames) and the singular values from LAPACK's eigenvalues of J^T J
    (about 3x faster than an SVD for 6 x 6 batches; the lost precision below w_c ~ 1e-8 is far under
    the eps = 1e-6 of L_c)."""
    frames = robot.frame_rotations_origins(q)
    J = robot.jacobian_from_frames(*frames)
    eig = np.clip(np.linalg.eigvalsh(np.swapaxes(J, -1, -2) @ J), 0.0, None)
    return robot.manipulability_from_frames(*frames), np.sqrt(eig[..., 0] / eig[..., -1])


def robot_path_sub_objectives(robot, q: np.ndarray, times: np.ndarray,
                              distance: np.ndarray | None = None) -> SubObjectives:
    """path_sub_objectives with the robot's limits and Jacobian measures."""
    w_m, w_c = jacobian_measures(robot, q)
    return path_sub_objectives(q, times, robot.lower, robot.upper, w_m, w_c, distance)


def limit_and_acceleration(robot, q: np.ndarray, times: np.ndarray, dt: np.ndarray | None = None) -> tuple[float, float]:
    """(F_l, F_alpha): the integrated sub-objectives of a joint path q (n, 6) that need no Jacobian, exactly as
    path_sub_objectives computes them; dt = time_weights(times) when the caller has it."""
    dt = time_weights(times) if dt is None else dt
    limit = float(joint_limit_barrier(q, robot.lower, robot.upper) @ dt)
    accel = float(np.sum(joint_accelerations(q, times) ** 2, axis=1) @ dt)
    return limit, accel


def with_jacobian_terms(limit: float, accel: float, manipulability: np.ndarray, condition: np.ndarray,
                        dt: np.ndarray) -> SubObjectives:
    """The SubObjectives of path_sub_objectives (no clearance) from limit_and_acceleration's (F_l, F_alpha)
    and the per-sample w_m, w_c (n,): the same sums in the same order, so the same numbers."""
    return SubObjectives(joint_limits=limit, acceleration=accel,
                         manipulability=float(inverse_measure(manipulability) @ dt),
                         condition=float(inverse_measure(condition) @ dt), collision=0.0, colliding_samples=0)


def cheap_fitness(robot, q: np.ndarray, times: np.ndarray, weights: ObjectiveWeights) -> float:
    """lambda_l F_l + lambda_alpha F_alpha: the part of the fitness that needs no Jacobian. The other
    terms are >= 0, so it is a lower bound of the fitness, used to skip branches that cannot win."""
    dt = time_weights(times)
    limit = float(joint_limit_barrier(q, robot.lower, robot.upper) @ dt)
    accel = float(np.sum(joint_accelerations(q, times) ** 2, axis=1) @ dt)
    return weights.joint_limits * limit + weights.acceleration * accel


def feasible_fitness_bound(weights: ObjectiveWeights, times: np.ndarray, max_step: float) -> float:
    """An upper bound of the fitness of every feasible joint path at the time stamps times (n,) s whose
    joints step by at most max_step rad between samples (the tracks of `joint_path.continuous_tracks`).

    Per sample: the barrier w_l is at most -log(eps) for each side of each joint with c_i = 1 (desired
    angle in the middle, so both sides have scale 1); the second difference of Eq. 5.17 with steps of at
    most max_step is at most 2 max_step / (h0 h1) per joint; L_m, L_c are at most 1 / eps_m; L_col at
    most -log(eps); at most n samples collide. Each kernel bound is integrated with the weights of
    Eq. 5.29. Infeasible placements are ranked above this value (placement_evaluation)."""
    t = np.asarray(times, float)
    dt = time_weights(t)
    total = float(dt.sum())
    barrier = 5 * 2 * -math.log(EPS_BARRIER)  # joints 2..6 (c_1 = 0), both limits
    accel = np.zeros(len(t))
    if len(t) >= 3:
        h0, h1 = np.diff(t)[:-1], np.diff(t)[1:]
        accel[1:-1] = 6 * (2.0 * max_step / (h0 * h1)) ** 2
        accel[0], accel[-1] = accel[1], accel[-2]
    return float(weights.joint_limits * barrier * total + weights.acceleration * (accel @ dt)
                 + (weights.manipulability + weights.condition) * total / EPS_MANIPULABILITY
                 + abs(weights.collision) * -math.log(EPS_BARRIER) * total + weights.colliding_samples * len(t))


def best_branch(robot, tracks: dict, times: np.ndarray, weights: ObjectiveWeights) -> list:
    """Branches of a placement ranked by fitness: [(SubObjectives, branch, q)], best first.

    Every track's Jacobian-free part is computed; the Jacobian terms only for tracks whose lower bound
    can still beat the best full fitness found so far, so usually for one or two tracks. Tracks that
    cannot win are left out of the list. (The barrier L_l can be negative when joints sit near their
    desired angle, but it is the same sum in the bound and in the fitness, so the bound stays valid as
    long as the Jacobian terms are >= 0, which holds for L_m, L_c >= 0 and L_col >= -log(1 + eps)
    clearances under 1 m; L_col is not computed here.)"""
    bounds = sorted((cheap_fitness(robot, q, times, weights), branch) for branch, q in tracks.items())
    ranked, best = [], np.inf
    for bound, branch in bounds:
        if bound >= best:
            break
        sub = robot_path_sub_objectives(robot, tracks[branch], times)
        ranked.append((sub, branch, tracks[branch]))
        best = min(best, sub.fitness(weights))
    ranked.sort(key=lambda item: item[0].fitness(weights))
    return ranked


def rotate_axis_into_cone(axis: np.ndarray, up: np.ndarray, max_tilt: float) -> np.ndarray:
    """Unit axis (3,) rotated the shortest way (in the plane of axis and up) so that its angle to the unit
    vector up is at most max_tilt (rad); an axis already inside the cone is returned unchanged."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    up = np.asarray(up, float) / np.linalg.norm(up)
    angle = np.arccos(np.clip(axis @ up, -1.0, 1.0))
    if angle <= max_tilt:
        return axis
    side = axis - (axis @ up) * up
    if np.linalg.norm(side) < 1e-12:  # exactly opposite: every direction is shortest; pick one fixed
        side = np.cross(up, [1.0, 0.0, 0.0])
        if np.linalg.norm(side) < 1e-12:
            side = np.cross(up, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    return np.cos(max_tilt) * up + np.sin(max_tilt) * side


def lift_above_base_plane(origin: np.ndarray, axis: np.ndarray, points: np.ndarray, min_height: float) -> np.ndarray:
    """Base origin (3,) moved along -axis so that all points (k, 3) are at least min_height above the base
    plane (height = axis . (p - origin)); an origin that already satisfies it is returned unchanged."""
    lowest = float(np.min((np.asarray(points) - origin) @ axis))
    if lowest >= min_height:
        return np.asarray(origin, float)
    return np.asarray(origin, float) - (min_height - lowest) * axis


def placement_constraints_violated(origin: np.ndarray, axis: np.ndarray, points: np.ndarray, up: np.ndarray,
                                   min_height: float, max_tilt: float) -> list[str]:
    """Names of the violated placement constraints (empty list when both hold)."""
    violated = []
    if float(np.min((np.asarray(points) - origin) @ axis)) < min_height - 1e-12:
        violated.append("workpiece below the robot base plane")
    if np.arccos(np.clip(axis @ up / np.linalg.norm(up), -1.0, 1.0)) > max_tilt + 1e-12:
        violated.append("workpiece surface not facing the upper hemisphere")
    return violated
