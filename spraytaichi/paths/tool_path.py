"""Tool paths for the robot cell: TCP poses along a path over the workpiece, with time stamps.

`raster_tool_path` is the placement task's synthetic path (thesis Sec. 5.7): lines along x over the
workpiece's bounding box at `standoff_mm` above its top, `pitch_mm` apart, joined into one zigzag
polyline and re-sampled at `n_poses` points evenly spaced by arc length (so there are exactly 3,714
poses whatever the pitch), the gun pointing down (-z). Time stamps are arc length / speed. TCP poses
follow the robot module's convention (kinematics.spray_tcp_poses: TCP x axis = spray direction, the
gun's rotation about it fixed by the world z axis, so it does not turn between lines).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .raster import raster_guns


@dataclass
class ToolPath:
    """positions (n, 3) mm and directions (n, 3) in the workpiece frame, times (n,) s, poses (n, 4, 4)
    m (TCP frames in the workpiece frame), facts for the report."""

    positions: np.ndarray
    directions: np.ndarray
    times: np.ndarray
    poses: np.ndarray
    facts: dict


def resample_polyline(points: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n points (n, 3) evenly spaced by arc length along the polyline points (k, 3), both ends included,
    and their arc lengths (n,)."""
    points = np.asarray(points, float)
    if n < 2 or len(points) < 2:
        raise ValueError("resampling needs a polyline of at least 2 points and n >= 2")
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    target = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(target, s, points[:, a]) for a in range(3)]), target


def raster_tool_path(vertices_mm: np.ndarray, *, n_poses: int = 3714, standoff_mm: float = 200.0,
                     pitch_mm: float = 50.0, speed_mm_s: float = 500.0, margin_mm: float = 0.0) -> ToolPath:
    """A zigzag raster over the bounding box of the workpiece vertices (V, 3) mm, re-sampled to n_poses."""
    from ..robot.kinematics import spray_tcp_poses

    vertices_mm = np.asarray(vertices_mm, float)
    bounds = np.array([vertices_mm.min(axis=0), vertices_mm.max(axis=0)])
    _, lines = raster_guns(bounds, standoff_mm, pitch_mm, speed_mm_s, direction="x", sample_mm=5.0,
                           margin_mm=margin_mm)
    corners = np.concatenate([np.stack([line[0], line[-1]]) for line in lines])
    positions, arc = resample_polyline(corners, n_poses)
    directions = np.tile([0.0, 0.0, -1.0], (n_poses, 1))
    times = arc / speed_mm_s
    poses = spray_tcp_poses(positions * 1e-3, directions)
    facts = {"kind": "raster", "n_poses": n_poses, "standoff_mm": standoff_mm, "pitch_mm": pitch_mm,
             "speed_mm_s": speed_mm_s, "lines": len(lines), "length_mm": float(arc[-1]),
             "pose_spacing_mm": float(arc[1] - arc[0]), "duration_s": float(times[-1])}
    return ToolPath(positions, directions, times, poses, facts)
