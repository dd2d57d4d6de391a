"""Tool path -> joint path (thesis Sec. 5.4, with the van der Corput check order of Sec. 5.5).

A non-redundant arm reaches each tool pose in at most 8 ways; a joint path is one continuous choice of
these along the tool path. `solve_joint_path`:
  1. runs the closed-form IK on a first handful of poses taken in van der Corput order (so a path that
     leaves the workspace fails after a few dozen poses instead of thousands), then on all poses;
  2. tracks every initial branch along the path. Fast path: a branch label of `RobotModel.ik` that stays
     valid and continuous (joints 4 and 6 unwrapped past +-180 deg) is a track. Only when no label is
     continuous (e.g. the wrist passes q5 = 0, where labels swap) the poses are walked one by one and
     each track takes the IK solution nearest to its previous configuration (max joint step, with the
     2 pi equivalents of joints 4 and 6);
  3. drops tracks that break a joint limit or jump by more than `max_step` rad in one step;
  4. ranks the tracks by `score` (default: sum of squared joint steps) and checks the best one for
     collisions at every pose in van der Corput order, failing fast; the first collision-free track wins.

Plain numpy; written by hand because branch tracking is specific to this problem.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from spraytaichi.errors import RobotError
from spraytaichi.robot.kinematics import LIMIT_TOLERANCE, RobotModel, check_joints, check_poses

# poses checked by IK before the whole path is solved (cheap early rejection)
FIRST_CHECK = 32
ORDERS = ("van_der_corput", "sequential")
MAX_STEP = np.pi / 2  # rad: a larger joint step between two samples is a jump, not a continuous track


def van_der_corput_order(n: int) -> np.ndarray:
    """A permutation of range(n) in van der Corput (base 2 radical inverse) order: 0, n/2, n/4, 3n/4, ...

    Index k of the order is floor(vdc(k) * n) over k = 0 .. 2^m - 1 (2^m >= n), duplicates dropped;
    every index appears because the values vdc(k) are all multiples of 1 / 2^m."""
    if n <= 0:
        return np.zeros(0, dtype=np.int64)
    bits = max(1, int(np.ceil(np.log2(n))))
    k = np.arange(2 ** bits, dtype=np.int64)
    reversed_k = np.zeros_like(k)
    for b in range(bits):
        reversed_k |= ((k >> b) & 1) << (bits - 1 - b)
    index = (reversed_k * n) >> bits
    _, first = np.unique(index, return_index=True)
    return index[np.sort(first)]


@dataclass
class JointPath:
    """Result of `solve_joint_path`.

    q (n, 6) rad or None (infeasible); feasible; branch: IK row (0..7) the chosen track starts on at pose 0
    (-1 if none); reason: '' when feasible, else what failed ('unreachable', 'joint limit', 'joint jump',
    'collision') with the pose index; failed_index: that pose (-1 when feasible);
    n_solutions (n,): valid IK solutions per pose (zeros for poses never solved after an early failure);
    step (n,): largest joint change from the previous pose, rad (0 at pose 0; NaN when infeasible);
    collision_checks: number of collision queries made; alternatives: {branch: (n, 6) q} of every
    continuous, in-limit track found (before collision checks), for objectives that rank them otherwise."""

    q: np.ndarray | None
    feasible: bool
    branch: int
    reason: str
    failed_index: int
    n_solutions: np.ndarray
    step: np.ndarray
    collision_checks: int = 0
    alternatives: dict = field(default_factory=dict)


def _steps(q: np.ndarray) -> np.ndarray:
    """Largest joint change from the previous configuration: (n, 6) -> (n,), 0 at the first."""
    step = np.zeros(len(q))
    if len(q) > 1:
        step[1:] = np.abs(np.diff(q, axis=0)).max(axis=1)
    return step


def fit_wrist_turns(robot: RobotModel, q: np.ndarray, q_start) -> np.ndarray | None:
    """A track q (n, 6) rad with joints 4 and 6 shifted by whole turns to fit the limits, the shift
    nearest to q_start (6,) if given (else nearest zero); a new (n, 6) array, or None when no shift fits."""
    q = q.copy()
    turn = 2.0 * np.pi
    for j in (3, 5):
        low, high = robot.lower[j] - LIMIT_TOLERANCE, robot.upper[j] + LIMIT_TOLERANCE
        shifts = turn * np.arange(-3, 4)
        fits = [s for s in shifts if q[:, j].min() + s >= low and q[:, j].max() + s <= high]
        if not fits:
            return None
        target = 0.0 if q_start is None else q_start[j] - q[0, j]
        q[:, j] += min(fits, key=lambda s: abs(s - target))
    return q


def _label_tracks(robot, solutions, max_step, q_start):
    """Tracks that keep one IK branch label along the path: {branch: (n, 6)} (vectorised over the branches)."""
    tracks = {}
    complete = np.flatnonzero(~np.isnan(solutions).any(axis=(0, 2)))  # labels valid at every pose
    if len(complete) == 0:
        return tracks
    q = solutions[:, complete, :]  # (n, b, 6), a copy
    q[:, :, 3] = np.unwrap(q[:, :, 3], axis=0)
    q[:, :, 5] = np.unwrap(q[:, :, 5], axis=0)
    steps = np.abs(np.diff(q, axis=0)).max(axis=(0, 2)) if len(q) > 1 else np.zeros(len(complete))
    for k, b in enumerate(complete):
        if steps[k] > max_step:
            continue
        fitted = fit_wrist_turns(robot, q[:, k, :], q_start)
        if fitted is not None:
            tracks[int(b)] = fitted
    return tracks


def _limit_failure(robot, q: np.ndarray) -> int:
    """First pose at which joints 4 or 6 of a track have swept more than their range (n, 6) -> index."""
    worst = len(q) - 1
    for j in (3, 5):
        sweep = np.maximum.accumulate(q[:, j]) - np.minimum.accumulate(q[:, j])
        over = np.flatnonzero(sweep > robot.upper[j] - robot.lower[j] + 2 * LIMIT_TOLERANCE)
        if len(over):
            worst = min(worst, int(over[0]))
    return worst


def nearest_tracks(robot: RobotModel, solutions: np.ndarray, max_step: float, q_start) -> tuple[dict, dict]:
    """Tracks through IK solutions (n, 8, 6) (NaN rows: no solution), started at every row of the first
    pose and walked pose by pose, each taking the IK solution nearest to its previous configuration
    (max joint difference; joints 4 and 6 take the 2 pi equivalent nearest to the previous angle and are
    fitted into their limits by whole turns at the end, nearest q_start (6,) if given). A step larger
    than max_step rad is a jump. Returns ({branch: (n, 6)}, {branch: (failed_index, reason)}).

    Vectorised: a wrist angle of a track differs from an IK row's principal value by whole turns, so
    the nearest row at pose i depends only on which row the track took at pose i - 1. The successor
    row of every row, succ (n - 1, 8), is found for all poses at once; the rows a track visits are the
    prefix compositions succ[i] o ... o succ[0] of its start row (a doubling scan, log2 n steps)."""
    n = len(solutions)
    turn = 2.0 * np.pi
    start = np.flatnonzero(~np.isnan(solutions[0]).any(axis=1))
    # step[i, b, c]: largest joint change from row b at pose i to row c at pose i + 1 (the wrist joints
    # 4 and 6 by their nearest 2 pi equivalent); NaN rows (no solution) give inf
    arm = solutions[:, :, [0, 1, 2, 4]]
    step = np.abs(arm[1:, None, :, :] - arm[:-1, :, None, :]).max(axis=3)  # (n - 1, 8 from, 8 to)
    for j in (3, 5):
        change = solutions[1:, None, :, j] - solutions[:-1, :, None, j]
        np.maximum(step, np.abs(change - turn * np.round(change / turn)), out=step)
    step[np.isnan(step)] = np.inf
    succ = np.argmin(step, axis=2)  # (n - 1, 8): the nearest row at the next pose
    succ_step = np.take_along_axis(step, succ[:, :, None], axis=2)[:, :, 0]
    chain = succ.copy()  # after the scan: chain[i] = succ[i] o ... o succ[0]
    offset = 1
    while offset < n - 1:
        chain[offset:] = np.take_along_axis(chain[offset:], chain[:-offset], axis=1)
        offset *= 2
    rows = np.concatenate([start[None], chain[:, start]]) if n > 1 else start[None]  # (n, t)
    jumps = succ_step[np.arange(n - 1)[:, None], rows[:-1]] > max_step  # (n - 1, t)
    tracks, failure = {}, {}
    for t, branch in enumerate(start):
        if jumps[:, t].any():
            failure[int(branch)] = (int(np.argmax(jumps[:, t])) + 1, "joint jump")
            continue
        q = solutions[np.arange(n), rows[:, t]]
        for j in (3, 5):  # the 2 pi equivalent nearest the previous angle, pose after pose
            q[1:, j] += turn * np.cumsum(np.round((q[:-1, j] - q[1:, j]) / turn))
        fitted = fit_wrist_turns(robot, q, q_start)
        if fitted is None:
            failure[int(branch)] = (_limit_failure(robot, q), "joint limit")
        else:
            tracks[int(branch)] = fitted
    return tracks, failure


def continuous_tracks(robot: RobotModel, solutions: np.ndarray, max_step: float = MAX_STEP, q_start=None):
    """Steps 2./3. of `solve_joint_path` on IK solutions (n, 8, 6) (every pose reachable): the continuous,
    in-limit tracks {branch: (n, 6)} and, when there are none, {branch: (failed_index, reason)}."""
    if q_start is not None:
        valid = np.flatnonzero(~np.isnan(solutions[0]).any(axis=1))
        start = solutions[0, valid].copy()
        for j in (3, 5):
            start[:, j] = robot.nearest_equivalent(start[:, j], q_start[j], j)
        keep = valid[np.argmin(np.abs(start - q_start).max(axis=1))]
        solutions = solutions.copy()
        solutions[0, np.arange(8) != keep] = np.nan
    tracks = _label_tracks(robot, solutions, max_step, q_start)
    failure = {}
    if not tracks:
        tracks, failure = nearest_tracks(robot, solutions, max_step, q_start)
    return tracks, failure


def _smoothness(q: np.ndarray) -> float:
    """Default track score: sum of squared joint steps (lower is smoother)."""
    return float(np.sum(np.diff(q, axis=0) ** 2))


def solve_joint_path(robot: RobotModel, tcp_poses, *, q_start=None, order: str = "van_der_corput",
                     collision=None, max_step: float = MAX_STEP, score=None) -> JointPath:
    """Joint path for a TCP path: tcp_poses (n, 4, 4) m in the robot base frame.

    q_start (6,) rad: only the initial branch nearest to it is tracked and wrist turns are chosen near it;
    order: 'van_der_corput' (checks in that order, fails fast) or 'sequential';
    collision: callable q (6,) -> bool (True = collides), a RobotWorld (its batched `first_collision`
    is used), or None (no collision check);
    max_step: the largest joint change allowed between consecutive poses, rad (a larger one means the
    branch is not continuous there, e.g. a wrist flip);
    score: callable q (n, 6) -> float ranking continuous tracks, lower first (default: sum of squared
    joint steps). An infeasible path is a result (feasible False, reason, failed_index), not an exception;
    bad input (non-rigid poses, bad shapes, unknown order) raises RobotError."""
    T = check_poses(tcp_poses, "TCP pose")
    if T.ndim != 3 or len(T) == 0:
        raise RobotError(f"tcp_poses must have shape (n, 4, 4) with n >= 1, got {T.shape}")
    if order not in ORDERS:
        raise RobotError(f"order must be one of {ORDERS}, got {order!r}")
    if q_start is not None:
        q_start = check_joints(q_start, "q_start").reshape(6)
    first_collision = getattr(collision, "first_collision", None)  # a RobotWorld: culled batch check
    if collision is not None and hasattr(collision, "collides"):
        collision = collision.collides
    if collision is not None and not callable(collision):
        raise RobotError("collision must be a callable q -> bool, an object with .collides(q) (RobotWorld) or None")
    score = _smoothness if score is None else score
    n = len(T)
    visit = van_der_corput_order(n) if order == "van_der_corput" else np.arange(n)
    flange = T @ robot.tool_inverse
    n_solutions = np.zeros(n, dtype=np.int64)
    no_step = np.full(n, np.nan)

    def fail(index, reason, branch=-1, checks=0, alternatives=None):
        return JointPath(None, False, branch, reason, int(index), n_solutions, no_step, checks, alternatives or {})

    # 1. reachability: a few poses first, then all
    first = visit[:FIRST_CHECK]
    counts = (~np.isnan(robot.ik(flange[first])).any(axis=2)).sum(axis=1)
    n_solutions[first] = counts
    if (counts == 0).any():
        index = first[np.argmax(counts == 0)]
        return fail(index, f"unreachable: no IK solution inside the joint limits at pose {index}")
    solutions = robot.ik(flange)
    n_solutions[:] = (~np.isnan(solutions).any(axis=2)).sum(axis=1)
    if (n_solutions == 0).any():
        index = visit[np.argmax(n_solutions[visit] == 0)]
        return fail(index, f"unreachable: no IK solution inside the joint limits at pose {index}")

    # 2./3. continuous tracks
    tracks, failure = continuous_tracks(robot, solutions, max_step, q_start)
    if not tracks:
        index, reason = max(failure.values(), key=lambda item: item[0]) if failure else (0, "joint jump")
        return fail(index, f"{reason}: no continuous joint path inside the limits (every branch breaks, "
                           f"the one that got farthest at pose {index})")

    # 4. collisions, best-scored track first
    ranked = sorted(tracks, key=lambda b: score(tracks[b]))
    checks = 0
    first_failure = None
    for branch in ranked:
        q = tracks[branch]
        hit = -1
        if first_collision is not None:
            hit, visited = first_collision(q, visit)
            checks += visited
        elif collision is not None:
            for index in visit:
                checks += 1
                if collision(q[index]):
                    hit = int(index)
                    break
        if hit < 0:
            return JointPath(q, True, int(branch), "", -1, n_solutions, _steps(q), checks, tracks)
        if first_failure is None:
            first_failure = (hit, int(branch))
    index, branch = first_failure
    return fail(index, f"collision: every continuous branch collides (best branch {branch} at pose {index})",
                branch, checks, tracks)
