"""Joint-speed-limited gun speeds along a tool path (robot.speed_limits) against the Jacobian's closed form."""

import numpy as np
import pytest

from spraytaichi.errors import RobotError
from spraytaichi.robot.kinematics import irb4600, spray_tcp_poses
from spraytaichi.robot.speed_limits import path_speed_limits


def straight_pass(start_m, end_m, n):
    """TCP poses (n, 4, 4) along a straight line, gun pointing down, fixed orientation; arc (n,) mm."""
    positions = np.linspace(start_m, end_m, n)
    poses = spray_tcp_poses(positions, np.tile([0.0, 0.0, -1.0], (n, 1)))
    arc = 1e3 * np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(positions, axis=0), axis=1))]
    return poses, arc


@pytest.mark.parametrize("start, end", [((1.4, -0.3, 0.6), (1.4, 0.3, 0.6)), ((0.9, 0.2, 0.4), (1.6, 0.5, 0.9))])
def test_speed_limits_match_the_inverse_jacobian(start, end):
    # at constant orientation the joint rates of a gun speed v along the unit direction t are
    # J^-1 [v t; 0], so the largest speed is min_j qdot_max_j / |(J^-1 [t; 0])_j|
    robot = irb4600()
    poses, arc = straight_pass(np.array(start), np.array(end), 401)
    limits = path_speed_limits(robot, poses, arc)
    t = (np.array(end) - np.array(start)) / np.linalg.norm(np.subtract(end, start))
    for k in (50, 200, 350):
        rates = np.linalg.solve(robot.jacobian(limits.q[k], tcp=True), np.r_[t, 0.0, 0.0, 0.0])  # rad per m
        per_joint = robot.max_speed / np.maximum(np.abs(rates) * 1e-3, 1e-300)  # mm/s
        assert limits.speed_mm_s[k] == pytest.approx(per_joint.min(), rel=0.01)
        assert limits.limiting_joint[k] == int(np.argmin(per_joint)) + 1


def test_a_path_out_of_reach_is_an_error_naming_the_pose():
    poses, arc = straight_pass(np.array([3.5, 0.0, 0.6]), np.array([3.5, 0.5, 0.6]), 20)
    with pytest.raises(RobotError, match="unreachable"):
        path_speed_limits(irb4600(), poses, arc)


def test_arc_lengths_must_increase():
    poses, arc = straight_pass(np.array([1.4, -0.3, 0.6]), np.array([1.4, 0.3, 0.6]), 10)
    with pytest.raises(RobotError, match="strictly increasing"):
        path_speed_limits(irb4600(), poses, arc[::-1])
