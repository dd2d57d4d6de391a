"""Straight-line raster paths over a workpiece, sampled into gun configurations.

The simplest spray path: parallel lines in a plane above the part, the gun pointing straight down
(-z), travelled back and forth (zigzag) at constant speed. Sampling the path every `sample_mm` gives
gun configurations whose spray time is sample_mm / speed, the time the moving gun spends there.
"""

from __future__ import annotations

import math

import numpy as np

from ..deposition.coating import GunSet


def raster_guns(bounds: np.ndarray, standoff_mm: float, pitch_mm: float, speed_mm_s: float, *,
                direction: str = "x", sample_mm: float = 2.0, margin_mm: float = 0.0) -> tuple[GunSet, list[np.ndarray]]:
    """Gun configurations of a zigzag raster above the box `bounds` (2, 3) mm.

    Lines run along `direction` ('x' or 'y') at height max z + standoff, spaced `pitch_mm` across and
    centred on the box, overrunning it by `margin_mm` at both ends and sides. Returns (guns in path
    order, the lines as a list of (k, 3) polylines for pictures).
    """
    if direction not in ("x", "y"):
        raise ValueError(f"raster direction must be 'x' or 'y', got {direction!r}")
    along, across = (0, 1) if direction == "x" else (1, 0)
    lo, hi = bounds[0] - margin_mm, bounds[1] + margin_mm
    height = bounds[1][2] + standoff_mm
    width = hi[across] - lo[across]
    n_lines = int(math.floor(width / pitch_mm)) + 1
    offsets = lo[across] + 0.5 * (width - (n_lines - 1) * pitch_mm) + pitch_mm * np.arange(n_lines)
    length = hi[along] - lo[along]
    n_steps = max(int(math.ceil(length / sample_mm)), 1)
    # midpoints of equal steps along the line; each sample stands for one step of the travel
    step = length / n_steps
    stations = lo[along] + step * (np.arange(n_steps) + 0.5)
    positions, lines = [], []
    for index, offset in enumerate(offsets):
        line = np.empty((n_steps, 3))
        line[:, along] = stations if index % 2 == 0 else stations[::-1]
        line[:, across] = offset
        line[:, 2] = height
        positions.append(line)
        lines.append(line)
    positions = np.concatenate(positions)
    directions = np.tile([0.0, 0.0, -1.0], (len(positions), 1))
    times = np.full(len(positions), step / speed_mm_s)
    return GunSet(positions, directions, times), lines
