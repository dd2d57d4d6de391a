"""The 5-D workpiece placement chart: placement x -> tilt rotation, base pose, workpiece pose, TCP poses.

A placement is x = (o_x, o_y, o_z, a, b): the robot base origin o (m) in the workpiece frame P, and the
base z-axis u = R(a, b) e_z with R(a, b) = exp([a, b, 0]^) the rotation about the horizontal axis
(a, b, 0)/|(a, b)| by the angle |(a, b)| (rad). The rotation of the base about its own z-axis is left
out because joint 1 covers it (thesis Sec. 5.5). This chart is smooth at the upright base (a = b = 0),
where a latitude-longitude chart would have its pole, and |(a, b)| is exactly the tilt of u from the
workpiece's e_z, which makes the hemisphere constraint a clip of |(a, b)|.

The workpiece pose in the robot base frame M is  M_T_P = (P_T_M)^-1,  P_T_M = [R(a, b), o; 0, 1], and a
tool pose P_T_T becomes the TCP pose M_T_T = M_T_P P_T_T.
"""

from __future__ import annotations

import math

import numpy as np


def rotation_from_tilt(a: float, b: float) -> np.ndarray:
    """R(a, b) = exp([a, b, 0]^) (3, 3) by Rodrigues' formula."""
    angle = math.hypot(a, b)
    if angle < 1e-15:
        return np.eye(3)
    k = np.array([a, b, 0.0]) / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def axis_from_tilt(a: float, b: float) -> np.ndarray:
    """Base z-axis u = R(a, b) e_z (3,)."""
    return rotation_from_tilt(a, b)[:, 2]


def tilt_from_axis(axis: np.ndarray) -> np.ndarray:
    """(a, b) of the unit axis u (inverse of axis_from_tilt for tilts below pi)."""
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    angle = math.acos(max(-1.0, min(1.0, u[2])))
    s = math.hypot(u[0], u[1])
    if s < 1e-15:
        return np.zeros(2) if u[2] > 0 else np.array([math.pi, 0.0])
    # u = (sin(angle) k_y, -sin(angle) k_x, cos(angle)) for k = (k_x, k_y, 0)
    return angle * np.array([-u[1], u[0]]) / s


def base_pose_in_workpiece(x: np.ndarray) -> np.ndarray:
    """P_T_M (4, 4): the robot base frame in the workpiece frame for the placement x (5,)."""
    x = np.asarray(x, float)
    T = np.eye(4)
    T[:3, :3] = rotation_from_tilt(x[3], x[4])
    T[:3, 3] = x[:3]
    return T


def workpiece_pose(x: np.ndarray) -> np.ndarray:
    """M_T_P (4, 4): the workpiece frame in the robot base frame (m) for the placement x (5,)."""
    T = base_pose_in_workpiece(x)
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inv


def placement_from_axis(origin: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Placement x (5,) from a base origin (3,) m and base z-axis (3,) in the workpiece frame."""
    return np.r_[np.asarray(origin, float), tilt_from_axis(axis)]


def tcp_poses_in_base(x: np.ndarray, tool_poses: np.ndarray) -> np.ndarray:
    """TCP poses M_T_T (n, 4, 4) m for tool poses P_T_T (n, 4, 4) m and the placement x (5,)."""
    return workpiece_pose(x) @ tool_poses


def tilts_from_directions(directions: np.ndarray) -> np.ndarray:
    """(a, b) placement coordinates (d, 2) of unit base axes (d, 3) (see tilt_from_axis)."""
    return np.stack([tilt_from_axis(u) for u in np.asarray(directions, float)])
