"""The inner evaluation of a workpiece placement (thesis Sec. 5.4-5.5): its problem data, the batch
pre-check and the best collision-free joint path of one placement.

Evaluating a placement: project it onto the placement constraints, then a pre-filter for a whole batch
of placements in one vectorised call (`precheck`: IK and joint limits at the first 32 tool poses of
the van der Corput order, and the sphere test of every IK solution there), which rejects only
placements the full evaluation rejects too. A survivor gets IK at every pose, its continuous in-limit
tracks (`joint_path.continuous_tracks`), and, tracks in the order of a lower bound of their fitness,
the collision test and the Jacobian terms (Taichi kernels of `compute.arm_kernels`): the fitness is
the lowest over the collision-free tracks (the thesis's inner problem). `PlacementWorker` holds the
robot and pybullet world of one process; `evaluation_pool` runs several of them in parallel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .joint_path import MAX_STEP, continuous_tracks, van_der_corput_order
from .kinematics import irb4600
from .objectives import (
    ObjectiveWeights,
    SubObjectives,
    feasible_fitness_bound,
    jacobian_measures,
    lift_above_base_plane,
    limit_and_acceleration,
    placement_constraints_violated,
    rotate_axis_into_cone,
    time_weights,
    with_jacobian_terms,
)
from .placement_chart import axis_from_tilt, base_pose_in_workpiece, placement_from_axis, workpiece_pose
from .sphere_proxy import SphereClearance

if TYPE_CHECKING:
    from ..surface.mesh import Surface

# An infeasible placement's fitness is floor * (1 + violation), floor = twice the bound of every feasible
# fitness (objectives.feasible_fitness_bound), so it ranks after every feasible placement; the violation
# grades it (see `violation`), so that the optimisers move towards feasibility.
VIOLATION_UNREACHABLE = 2.0  # + half the share of unreachable tool poses + half the graded reach excess
VIOLATION_TRACK = 1.0        # + half the share of the path after which no continuous in-limit track goes on
# lengths (m) that grade a reach excess e and a penetration depth d as e / (e + scale) in [0, 1)
REACH_SCALE = 1.0
PENETRATION_SCALE = 0.1


def violation(kind: str, amount: float, reach_excess: float = 0.0) -> float:
    """The graded infeasibility of a placement, in [0, 3]: collision [0, 1), track [1, 1.5], unreachable
    (2, 3). Kind 'unreachable' (amount: share of the tool
    poses without an in-limit IK solution, 0..1; reach_excess: their mean distance beyond the arm's reach,
    m, `RobotModel.reach_excess`) ranks after 'track' (amount: share of the path that no continuous
    in-limit joint track covers, 0..1), which ranks after 'collision' (amount: penetration depth, m).
    Within a kind, less is closer to feasible; a placement far out of reach still gets a slope back."""
    amount = max(float(amount), 0.0)
    if kind == "unreachable":
        excess = max(float(reach_excess), 0.0)
        return VIOLATION_UNREACHABLE + 0.5 * min(amount, 1.0) + 0.5 * excess / (excess + REACH_SCALE)
    if kind == "track":
        return VIOLATION_TRACK + 0.5 * min(amount, 1.0)
    if kind == "collision":
        return amount / (amount + PENETRATION_SCALE)
    raise ValueError(f"unknown infeasibility kind {kind!r}")
UP = np.array([0.0, 0.0, 1.0])


@dataclass
class PlacementProblem:
    """Everything one placement evaluation needs, as plain (picklable) data.

    tool_poses (n, 4, 4) m: the tool path P_T_T in the workpiece frame; times (n,) s its time stamps;
    workpiece: the Surface in P (mm; pickled without its cached quantities);
    tool (4, 4) m: flange -> TCP of the gun (None: the robot module's default);
    min_height m and max_tilt rad: the placement constraints; collisions: check them with pybullet;
    precheck_poses: how many tool poses (van der Corput order) the vectorised reachability pre-check tests;
    clearance_margin m: inside the optimisation loop collisions are tested at every tool pose with the
    arm as spheres against a distance grid of the workpiece (`SphereClearance`), each sphere grown by
    this margin; the final placement is confirmed with pybullet's exact queries.
    """

    tool_poses: np.ndarray
    times: np.ndarray
    workpiece: Surface
    tool: np.ndarray | None = None
    weights: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    min_height: float = 0.0
    max_tilt: float = math.pi / 2
    collisions: bool = True
    precheck_poses: int = 32
    clearance_margin: float = 0.01

    def __post_init__(self):
        poses = np.asarray(self.tool_poses, float)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) < 2:
            raise ValueError(f"tool_poses must have shape (n >= 2, 4, 4), got {poses.shape}")
        if len(self.times) != len(poses):
            raise ValueError(f"times has {len(self.times)} entries for {len(poses)} tool poses")
        self.tool_poses = poses
        self.times = np.asarray(self.times, float)
        # points that must stay above the base plane: the workpiece vertices (m)
        self.constraint_points = self.workpiece.vertices * 1e-3
        self.precheck_order = van_der_corput_order(len(poses))
        self.precheck_index = self.precheck_order[: self.precheck_poses]
        self.clearance = SphereClearance.build(self.workpiece, self.tool,
                                               self.clearance_margin) if self.collisions else None
        self.infeasible_floor = 2.0 * feasible_fitness_bound(self.weights, self.times, MAX_STEP) + 1.0

    def infeasible_fitness(self, kind: str, amount: float, reach_excess: float = 0.0) -> float:
        """The fitness of an infeasible placement: above every feasible one, graded by `violation`."""
        return self.infeasible_floor * (1.0 + violation(kind, amount, reach_excess))

    def project(self, x: np.ndarray) -> np.ndarray:
        """x (5,) projected onto the two placement constraints (Sec. 5.5): tilt first, then height."""
        x = np.asarray(x, float)
        axis = rotate_axis_into_cone(axis_from_tilt(x[3], x[4]), UP, self.max_tilt)
        origin = lift_above_base_plane(x[:3], axis, self.constraint_points, self.min_height)
        return placement_from_axis(origin, axis)

    def violated(self, x: np.ndarray) -> list[str]:
        """Placement constraints that x (5,) violates (no projection)."""
        x = np.asarray(x, float)
        return placement_constraints_violated(x[:3], axis_from_tilt(x[3], x[4]), self.constraint_points, UP,
                                              self.min_height, self.max_tilt)


@dataclass
class Evaluation:
    """Result of one placement: x as asked, x_used after projection, feasibility and fitness."""

    x: np.ndarray
    x_used: np.ndarray
    feasible: bool
    fitness: float
    sub: SubObjectives | None = None
    reason: str = ""
    reach_fraction: float = 1.0
    q: np.ndarray | None = None


def reachable_fractions(robot, problem: PlacementProblem, X: np.ndarray) -> np.ndarray:
    """For placements X (k, 5) (already projected), the share (k,) of the pre-check tool poses that at
    least one IK branch reaches within the joint limits, from one vectorised IK call."""
    return precheck(robot, problem, X)[0]


def precheck(robot, problem: PlacementProblem, X: np.ndarray, flange_path: np.ndarray | None = None) -> tuple:
    """The cheap pre-filter of a batch of placements X (k, 5) (already projected), vectorised over the batch.

    IK at the `precheck_poses` tool poses in van der Corput order: reach (k,) is the share of them that
    some branch reaches inside the limits. Where every one is reached and collisions are checked, the
    sphere model tests every IK solution at those poses; blocked (k,) is True where at some pre-check
    pose every solution collides. Both only reject what the full evaluation rejects too: a joint path
    takes one of these solutions at each pose (joints 4 and 6 shifted by whole turns, which moves no
    link), so a pose with no solution, or with only colliding ones, leaves no feasible path.
    flange_path (n, 4, 4): tool_poses @ tool^-1 (computed when not given).
    Returns (reach (k,), blocked (k,) bool, depth (k,) m, excess (k,) m): depth grades a blocked placement,
    the largest over the pre-check poses of the smallest penetration depth among that pose's solutions;
    excess grades an unreachable one, the mean reach excess over its pre-check poses without a solution."""
    X = np.atleast_2d(np.asarray(X, float))
    if flange_path is None:
        flange_path = problem.tool_poses @ robot.tool_inverse
    index = problem.precheck_index
    poses = np.stack([workpiece_pose(x) for x in X])  # (k, 4, 4) M_T_P
    flanges = poses[:, None] @ flange_path[index][None]  # (k, K, 4, 4)
    q = robot.ik(flanges)  # (k, K, 8, 6), NaN rows for missing branches
    valid = np.all(np.isfinite(q), axis=-1)  # (k, K, 8)
    reached = np.any(valid, axis=-1)  # (k, K)
    reach = reached.mean(axis=1)
    excess = np.where(reached, 0.0, robot.reach_excess(flanges)).sum(axis=1) / np.maximum((~reached).sum(axis=1), 1)
    blocked = np.zeros(len(X), bool)
    depth = np.zeros(len(X))
    if problem.clearance is not None and np.any(reach == 1.0):
        candidate, pose, branch = np.nonzero(valid & (reach == 1.0)[:, None, None])
        base_in_workpiece = np.stack([base_pose_in_workpiece(x) for x in X])[candidate]  # P_T_M
        collides = problem.clearance.collisions(robot, q[candidate, pose, branch], base_in_workpiece)
        free = np.zeros(valid.shape[:2], bool)  # (k, K): some solution at that pose is collision free
        np.logical_or.at(free, (candidate, pose), ~collides)
        blocked = (reach == 1.0) & ~np.all(free | ~np.any(valid, axis=-1), axis=1)
        for i in np.flatnonzero(blocked):
            least = np.full(valid.shape[1], np.inf)  # per pre-check pose: the least deep solution
            rows = np.flatnonzero(candidate == i)
            depths = problem.clearance.penetration_depths(robot, q[i, pose[rows], branch[rows]], base_in_workpiece[rows[0]])
            np.minimum.at(least, pose[rows], depths)
            depth[i] = least[np.isfinite(least)].max()
    return reach, blocked, depth, excess


class PlacementWorker:
    """Evaluates placements in this process: the robot and pybullet world of one process (built once,
    reused for all its evaluations). `evaluation_pool.PlacementEvaluator` holds one, and every
    `evaluation_worker` process holds one."""

    def __init__(self, problem: PlacementProblem, robot=None):
        self.problem = problem
        self.robot = robot if robot is not None else irb4600(tool=problem.tool)
        self.world = None
        self.flange_path = problem.tool_poses @ self.robot.tool_inverse  # P_T_flange (n, 4, 4)
        self.dt = time_weights(problem.times)

    def world_at(self, pose: np.ndarray):
        """The pybullet world with the workpiece at pose (4, 4) m, or None without collision checks."""
        if not self.problem.collisions:
            return None
        from .world import RobotWorld  # pybullet only on first use

        if self.world is None:
            self.world = RobotWorld(self.robot, self.problem.workpiece, pose)
        else:
            self.world.set_workpiece_pose(pose)
        return self.world

    def evaluate(self, X: np.ndarray, keep_path: bool = False, all_poses: bool = False) -> list[Evaluation]:
        """Evaluate placements X (k, 5); all_poses: check collisions with pybullet at every tool pose (the
        exact confirmation) instead of the sphere model."""
        problem = self.problem
        X = np.atleast_2d(np.asarray(X, float))
        used = np.stack([problem.project(x) for x in X])
        fractions, blocked, depths, excesses = precheck(self.robot, problem, used, self.flange_path)
        results = []
        for x, x_used, fraction, block, depth, excess in zip(X, used, fractions, blocked, depths, excesses):
            if fraction < 1.0:
                results.append(Evaluation(x, x_used, False, problem.infeasible_fitness("unreachable", 1.0 - fraction, excess),
                                          reason="unreachable: a tool pose has no IK solution inside the joint limits",
                                          reach_fraction=float(fraction)))
            elif block and not all_poses:
                results.append(Evaluation(x, x_used, False, problem.infeasible_fitness("collision", depth),
                                          reason="collision: every IK solution collides at a pre-check tool pose "
                                                 f"(penetration {1000 * depth:.0f} mm)"))
            else:
                results.append(self.evaluate_reachable(x, x_used, keep_path, all_poses))
        return results

    def evaluate_reachable(self, x: np.ndarray, x_used: np.ndarray, keep_path: bool = False,
                           all_poses: bool = False) -> Evaluation:
        """The best collision-free joint path of one placement x (5,), projected to x_used (5,), without
        the batch pre-check (the thesis's inner problem, Sec. 5.4); keep_path and all_poses as in `evaluate`.

        IK at every pose, the continuous in-limit tracks, then the tracks in the order of a lower bound
        of their fitness (L_l and L_alpha, which need no Jacobian; the other terms are >= 0): each is
        checked for collisions, and only a collision-free one gets its Jacobian terms, until no
        remaining bound can beat the best fitness found. The result is the lowest fitness over the
        collision-free tracks."""
        problem, robot = self.problem, self.robot
        pose = workpiece_pose(x_used)
        solutions = robot.ik(pose @ self.flange_path)
        missing = np.flatnonzero(~np.any(np.all(np.isfinite(solutions), axis=-1), axis=-1))
        n = len(solutions)
        if len(missing):
            excess = float(robot.reach_excess(pose @ self.flange_path[missing]).mean())
            return Evaluation(x, x_used, False, problem.infeasible_fitness("unreachable", len(missing) / n, excess),
                              reason=f"unreachable: no IK solution inside the joint limits at pose {missing[0]}",
                              reach_fraction=1.0 - len(missing) / n)
        tracks, failure = continuous_tracks(robot, solutions)
        if not tracks:
            index, reason = max(failure.values(), key=lambda item: item[0]) if failure else (0, "joint jump")
            return Evaluation(x, x_used, False, problem.infeasible_fitness("track", 1.0 - index / n),
                              reason=f"{reason}: no continuous joint path inside the limits (at pose {index})")
        weights, dt = problem.weights, self.dt
        terms = {branch: limit_and_acceleration(robot, q, problem.times, dt) for branch, q in tracks.items()}
        bounds = sorted((weights.joint_limits * limit + weights.acceleration * accel, branch)
                        for branch, (limit, accel) in terms.items())  # = cheap_fitness
        world = self.world_at(pose) if all_poses else None
        base_in_workpiece = base_pose_in_workpiece(x_used)
        best, first_hit = None, None
        for bound, branch in bounds:
            if best is not None and bound >= best[0]:
                break
            q = tracks[branch]
            hit = -1
            if world is not None:  # exact: pybullet at every pose, in van der Corput order
                hit = next((int(i) for i in problem.precheck_order if world.collides(q[i])), -1)
            elif problem.clearance is not None:
                hit = problem.clearance.first_hit(robot, q, base_in_workpiece, problem.precheck_order)
            if hit >= 0:
                first_hit = first_hit if first_hit is not None else (hit, branch)
                continue
            sub = with_jacobian_terms(*terms[branch], *jacobian_measures(robot, q), dt)
            fitness = sub.fitness(weights)
            if best is None or fitness < best[0]:
                best = (fitness, sub, q)
        if best is None:
            depth = min(problem.clearance.penetration_depths(robot, q, base_in_workpiece).max()
                        for q in tracks.values()) if problem.clearance is not None else 0.0
            return Evaluation(x, x_used, False, problem.infeasible_fitness("collision", depth),
                              reason=f"collision: every joint-path branch collides (branch {first_hit[1]} at pose "
                                     f"{first_hit[0]}, penetration {1000 * depth:.0f} mm)")
        return Evaluation(x, x_used, True, best[0], sub=best[1], q=best[2] if keep_path else None)

    def close(self) -> None:
        """Close the pybullet world, if one was built."""
        if self.world is not None:
            self.world.close()
            self.world = None
