"""What the robot executes: the joint trajectory sampled at the controller's rate, as guns in the
workpiece frame for the deposition kernels.

The program moves joint-linearly between its targets in the segment times it states (joint moves with
\\T; a fly-by zone of z1 rounds a corner by at most 1 mm, below the pose spacing, and is taken as
passing through the target), so the joint configuration at time t is the linear interpolation of
the targets at their time stamps. At the controller rate f (e.g. 250 Hz) the trajectory is cut into
slices of 1 / f; each slice becomes one gun at the TCP of the configuration at the slice's middle
(forward kinematics), transformed back into the workpiece frame (mm), spraying along the TCP x axis for
the part of the slice during which the gun signal is on (on from a switch-on target to the next
switch-off target, i.e. on every impact move).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..deposition.coating import GunSet
from ..errors import RobotError


@dataclass
class ExecutedPath:
    """times (m,) s at the slice middles, q (m, 6) rad there, positions (m, 3) mm and directions (m, 3)
    of the TCP in the workpiece frame, on_time (m,) s the gun sprays in each slice; rate_hz."""

    times: np.ndarray
    q: np.ndarray
    positions: np.ndarray
    directions: np.ndarray
    on_time: np.ndarray
    rate_hz: float

    def guns(self) -> GunSet:
        """The slices that spray, as a GunSet for the deposition kernels."""
        on = self.on_time > 0.0
        return GunSet(self.positions[on], self.directions[on], self.on_time[on])


def interpolate_joints(q: np.ndarray, times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Joint-linear interpolation of q (n, 6) at time stamps times (n,) (strictly increasing) at the
    times `at` (m,) -> (m, 6) (clamped to the ends)."""
    return np.column_stack([np.interp(at, times, q[:, j]) for j in range(q.shape[1])])


def gun_on_time(times: np.ndarray, impact_move: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The time (s) the gun has sprayed from times[0] up to each of the times `at` (m,), for a gun that is
    on during the moves where impact_move (n - 1,) is True."""
    sprayed = np.r_[0.0, np.cumsum(np.diff(times) * np.asarray(impact_move, bool))]
    return np.interp(at, times, sprayed)


def executed_path(robot, q, times, impact_move, base_in_workpiece: np.ndarray, rate_hz: float = 250.0) -> ExecutedPath:
    """The trajectory q (n, 6) rad at times (n,) s with the gun on over the impact moves impact_move
    (n - 1,), sampled at rate_hz (see the module docstring); base_in_workpiece (4, 4) m: the robot base
    frame in the workpiece frame (P_T_M of the placement)."""
    q = np.asarray(q, float)
    times = np.asarray(times, float)
    if len(q) < 2 or times.shape != (len(q),) or (np.diff(times) <= 0).any():
        raise RobotError("the executed path needs at least two targets with strictly increasing times")
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise RobotError(f"the controller rate must be a positive number of Hz, got {rate_hz}")
    period = 1.0 / rate_hz
    slices = int(np.ceil((times[-1] - times[0]) / period - 1e-9))
    edges = np.minimum(times[0] + period * np.arange(slices + 1), times[-1])
    middles = 0.5 * (edges[1:] + edges[:-1])
    on_time = np.diff(gun_on_time(times, impact_move, edges))
    q_mid = interpolate_joints(q, times, middles)
    tcp = base_in_workpiece @ robot.tcp_fk(q_mid)  # P_T_TCP (m, 4, 4) m
    return ExecutedPath(times=middles, q=q_mid, positions=tcp[:, :3, 3] * 1e3, directions=tcp[:, :3, 0],
                        on_time=on_time, rate_hz=float(rate_hz))
