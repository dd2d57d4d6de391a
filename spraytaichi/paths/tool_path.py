"""Tool paths for the robot cell: TCP poses along a path over the workpiece, with time stamps.

`raster_tool_path` is the placement task's synthetic path (thesis Sec. 5.7): lines along x over the
workpiece's bounding box at `standoff_mm` above its top, `pitch_mm` apart, joined into one zigzag
polyline and re-sampled at `n_poses` points evenly spaced by arc length (so there are exactly 3,714
poses whatever the pitch), the gun pointing down (-z). Time stamps are arc length / speed. TCP poses
follow the robot module's convention (kinematics.spray_tcp_poses: TCP x axis = spray direction, the
gun's rotation about it fixed by the world z axis, so it does not turn between lines).

`spray_tool_path` is the same for the path of a `spray_path` task (a SprayPath): its gun positions
(surface point + spray distance along the gun axis) and spray directions, re-sampled evenly by the
gun's arc length to about n_poses poses, the switch points between impact and non-impact moves
included as poses so that the gun can be switched exactly there; time stamps interpolated from the
spray path's own (planned speeds), `impact_move` says which moves spray. The TCP frames follow the same
convention. `roll_about_spray_axis` turns every frame about its own spray (TCP x) axis, which a
symmetric cone allows (thesis Sec. 5.3.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .raster import raster_guns


@dataclass
class ToolPath:
    """positions (n, 3) mm and directions (n, 3) in the workpiece frame, times (n,) s, poses (n, 4, 4)
    m (TCP frames in the workpiece frame), facts for the report; impact_move (n - 1,) bool, True where
    the gun sprays on the move i -> i + 1 (None: the gun is never switched, as on the raster); arc_mm
    (n,) gun arc length from the start (None where not kept)."""

    positions: np.ndarray
    directions: np.ndarray
    times: np.ndarray
    poses: np.ndarray
    facts: dict
    impact_move: np.ndarray | None = None
    arc_mm: np.ndarray | None = None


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


def roll_about_spray_axis(poses: np.ndarray, roll_rad: float) -> np.ndarray:
    """TCP frames (n, 4, 4) turned by roll_rad about their own x axis (the spray direction): P_T_T Rx(roll)."""
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    turn = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, c, -s, 0.0], [0.0, s, c, 0.0], [0.0, 0.0, 0.0, 1.0]])
    return np.asarray(poses, float) @ turn


def switch_indices(impact_move: np.ndarray) -> np.ndarray:
    """Indices of the points where the gun switches (impact_move (k - 1,) changes), with both ends (m,)."""
    impact_move = np.asarray(impact_move, bool)
    changes = np.flatnonzero(impact_move[1:] != impact_move[:-1]) + 1
    return np.unique(np.r_[0, changes, len(impact_move)])


def spray_tool_path(spray, *, n_poses: int = 3714, min_gap: float = 0.1) -> ToolPath:
    """The tool path of a SprayPath `spray` (gun_position (k, 3) mm, gun_direction (k, 3), time_stamps
    (k,) s, impact_move (k - 1,)), re-sampled to n_poses points evenly spaced by gun arc length plus its
    switch points (even samples closer than min_gap spacings to a switch point are dropped, so no
    move is much shorter than the others); see the module docstring. Raises ValueError for a path
    whose gun does not move."""
    from ..robot.kinematics import spray_tcp_poses

    gun = np.asarray(spray.gun_position, float)
    times = np.asarray(spray.time_stamps, float)
    impact = np.asarray(spray.impact_move, bool)
    step = np.linalg.norm(np.diff(gun, axis=0), axis=1)
    # drop points where the gun stands still (no arc length to place them by); a dropped move's flag
    # goes with the next move that does move the gun
    keep = np.r_[True, step > 1e-9]
    if keep.sum() < 2:
        raise ValueError("the spray path's gun does not move: no tool path to follow")
    index = np.flatnonzero(keep)
    impact = impact[index[1:] - 1]
    gun, times = gun[index], times[index]
    directions = np.asarray(spray.gun_direction, float)[index]
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(gun, axis=0), axis=1))]
    switches = arc[switch_indices(impact)]
    even = np.linspace(0.0, arc[-1], max(n_poses - len(switches), 2))
    spacing = even[1] - even[0]
    gap = np.abs(even[:, None] - switches[None, :]).min(axis=1)
    samples = np.union1d(even[gap >= min_gap * spacing], switches)
    positions = np.column_stack([np.interp(samples, arc, gun[:, a]) for a in range(3)])
    sampled_directions = np.column_stack([np.interp(samples, arc, directions[:, a]) for a in range(3)])
    sampled_directions /= np.linalg.norm(sampled_directions, axis=1, keepdims=True)
    sampled_times = np.interp(samples, arc, times)
    move = np.clip(np.searchsorted(arc, 0.5 * (samples[1:] + samples[:-1])) - 1, 0, len(impact) - 1)
    sampled_impact = impact[move]
    poses = spray_tcp_poses(positions * 1e-3, sampled_directions)
    facts = {"kind": "from_spray_path", "n_poses": len(samples), "n_poses_asked": n_poses,
             "switch_points": len(switches), "length_mm": float(arc[-1]),
             "pose_spacing_mm": float(spacing), "duration_s": float(sampled_times[-1] - sampled_times[0]),
             "impact_length_mm": float(np.diff(samples)[sampled_impact].sum())}
    return ToolPath(positions, sampled_directions, sampled_times, poses, facts, impact_move=sampled_impact,
                    arc_mm=samples)
