"""The time law of a joint trajectory under the robot's joint speed limits.

A joint path q (n, 6) at time stamps t (n,) moves each joint linearly between consecutive targets (as a
joint move between targets does), so on the move i -> i + 1 joint j turns at |q_j,i+1 - q_j,i| / dt_i.
Where that exceeds the joint's maximum speed (DESIGN.md's table, `RobotModel.max_speed`) the move is
slowed down just enough, locally:

    dt_i' = max(dt_i, max_j |dq_j,i| / qdot_max,j),

and every later time stamp is shifted by the time added. Moves that the robot can follow keep their
planned duration, so the gun speed changes only on the stretched moves (where the coating they lay
grows by dt' / dt). `stretched_spans` groups the stretched moves into runs and says where they lie
(pose indices, planned time span, gun arc length) and how much time each adds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import RobotError


@dataclass
class TimeLaw:
    """planned (n,) s and times (n,) s (after stretching); ratio_planned (n - 1,): the largest joint
    speed over its limit on each move as planned, ratio (n - 1,) the same after stretching (<= 1);
    limiting_joint (n - 1,) int: the joint (1..6) with the largest ratio on each move."""

    planned: np.ndarray
    times: np.ndarray
    ratio_planned: np.ndarray
    ratio: np.ndarray
    limiting_joint: np.ndarray

    @property
    def stretched(self) -> np.ndarray:
        """(n - 1,) bool: the moves whose duration grew."""
        return np.diff(self.times) > np.diff(self.planned) * (1.0 + 1e-12)

    @property
    def added_s(self) -> float:
        """Time (s) the speed limits add to the whole trajectory."""
        return float((self.times[-1] - self.times[0]) - (self.planned[-1] - self.planned[0]))


def joint_speed_ratios(q: np.ndarray, times: np.ndarray, max_speed: np.ndarray) -> np.ndarray:
    """|dq| / (dt qdot_max) per move and joint (n - 1, 6) for q (n, 6) rad, times (n,) s, max_speed (6,) rad/s."""
    dq = np.abs(np.diff(q, axis=0))
    dt = np.diff(times)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = dq / (dt[:, None] * max_speed[None, :])
    return np.where(dq == 0.0, 0.0, ratio)


def stretch_time_law(q, times, max_speed) -> TimeLaw:
    """The time law of q (n, 6) rad at times (n,) s (non-decreasing) with every move slowed to the joint
    speed limits max_speed (6,) rad/s (see the module docstring)."""
    q = np.asarray(q, float)
    times = np.asarray(times, float)
    max_speed = np.asarray(max_speed, float)
    if q.ndim != 2 or q.shape[1] != 6 or len(q) < 2 or times.shape != (len(q),):
        raise RobotError(f"the time law needs q (n >= 2, 6) and times (n,), got {q.shape} and {times.shape}")
    if max_speed.shape != (6,) or not (max_speed > 0).all():
        raise RobotError(f"max_speed must be six positive joint speeds (rad/s), got {max_speed}")
    dt = np.diff(times)
    if (dt < 0).any():
        raise RobotError(f"time stamps must not decrease (move {int(np.argmax(dt < 0))})")
    ratio_planned = joint_speed_ratios(q, times, max_speed)
    needed = (np.abs(np.diff(q, axis=0)) / max_speed[None, :]).max(axis=1)
    stretched_dt = np.maximum(dt, needed)
    new_times = times[0] + np.r_[0.0, np.cumsum(stretched_dt)]
    ratio = joint_speed_ratios(q, new_times, max_speed)
    return TimeLaw(planned=times, times=new_times, ratio_planned=ratio_planned.max(axis=1),
                   ratio=ratio.max(axis=1), limiting_joint=ratio_planned.argmax(axis=1) + 1)


def stretched_spans(law: TimeLaw, arc_mm: np.ndarray | None = None) -> list[dict]:
    """The runs of consecutive stretched moves of `law`: for each, the pose indices [first, last], the
    planned and the stretched time span (s), the gun arc length span (mm, when arc_mm (n,) is given),
    the time added (s), the largest planned joint speed ratio and the joint (1..6) that needed it."""
    stretched = law.stretched
    spans = []
    if not stretched.any():
        return spans
    edges = np.diff(np.r_[0, stretched.astype(int), 0])
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):  # moves start .. stop - 1
        worst = start + int(np.argmax(law.ratio_planned[start:stop]))
        added = (law.times[stop] - law.times[start]) - (law.planned[stop] - law.planned[start])
        span = {"poses": [int(start), int(stop)],
                "planned_time_s": [float(law.planned[start]), float(law.planned[stop])],
                "stretched_time_s": [float(law.times[start]), float(law.times[stop])],
                "added_s": float(added), "ratio_planned_max": float(law.ratio_planned[worst]),
                "joint": int(law.limiting_joint[worst])}
        if arc_mm is not None:
            span["arc_mm"] = [float(arc_mm[start]), float(arc_mm[stop])]
        spans.append(span)
    return spans
