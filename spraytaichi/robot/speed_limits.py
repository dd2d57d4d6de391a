"""The gun speeds a robot can hold along a tool path under its joint speed limits (thesis end of Sec. 3.6.1).

Path interval adaptation lets the gun speed v be chosen per vertex "within the range feasible for the
gun manipulator": on a first isotropic path the robot follows the TCP poses with a joint path q(s)
(s the gun's arc length), and at gun speed v joint j turns at |dq_j/ds| v. Its limit qdot_max,j
(DESIGN.md's joint table, `RobotModel.max_speed`) therefore allows

    v <= min_j qdot_max,j / |dq_j/ds|

on every move of the path (dq/ds by differences between consecutive poses, the joints moving linearly
between them as a joint move does). A pose takes the smaller limit of its two moves. The limit is a
property of the path's geometry and the placement only; the time law does not enter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import RobotError
from .joint_path import solve_joint_path
from .kinematics import RobotModel


@dataclass
class PathSpeedLimits:
    """speed_mm_s (n,): the largest gun speed at each pose; limiting_joint (n,) int: the joint (1..6) that
    sets it (0 where no joint moves); q (n, 6) rad: the joint path it was found on."""

    speed_mm_s: np.ndarray
    limiting_joint: np.ndarray
    q: np.ndarray


def path_speed_limits(robot: RobotModel, tcp_poses: np.ndarray, arc_mm: np.ndarray, *, q_start=None,
                      collision=None) -> PathSpeedLimits:
    """Joint-speed-limited gun speeds along tcp_poses (n, 4, 4) m in the robot base frame, at the gun arc
    lengths arc_mm (n,) (strictly increasing). q_start, collision: as for `solve_joint_path`. A path the
    robot cannot follow (unreachable, joint limits, a jump between branches, a collision) is a RobotError
    naming the pose."""
    arc = np.asarray(arc_mm, dtype=np.float64)
    if arc.ndim != 1 or len(arc) != len(tcp_poses) or len(arc) < 2:
        raise RobotError(f"arc_mm must have one value per TCP pose (at least 2), got {arc.shape} for "
                         f"{len(tcp_poses)} poses")
    step = np.diff(arc)
    if not (np.isfinite(arc).all() and (step > 0).all()):
        raise RobotError("arc_mm must be finite and strictly increasing")
    path = solve_joint_path(robot, tcp_poses, q_start=q_start, collision=collision, order="sequential")
    if not path.feasible:
        raise RobotError(f"the robot cannot follow the path to measure its speed limits: {path.reason}")
    turn = np.abs(np.diff(path.q, axis=0))  # (n - 1, 6) rad per move
    # a joint that turns dq over ds mm limits the gun speed to qdot_max ds / dq
    with np.errstate(divide="ignore"):
        per_joint = np.where(turn > 0.0, robot.max_speed[None, :] * step[:, None] / turn, np.inf)
    move_joint = np.argmin(per_joint, axis=1)
    move_limit = per_joint[np.arange(len(step)), move_joint]
    move_joint = np.where(np.isfinite(move_limit), move_joint + 1, 0)
    # each pose: the smaller limit of the moves before and after it
    before = np.r_[move_limit[:1], move_limit]
    after = np.r_[move_limit, move_limit[-1:]]
    speed = np.minimum(before, after)
    joint = np.where(before <= after, np.r_[move_joint[:1], move_joint], np.r_[move_joint, move_joint[-1:]])
    return PathSpeedLimits(speed, joint.astype(np.int64), path.q)
