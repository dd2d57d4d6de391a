"""Target coating thickness fields at sample points (mm)."""

from __future__ import annotations

import numpy as np


def constant_target(points: np.ndarray, thickness_mm: float) -> np.ndarray:
    """(S,) the same thickness everywhere."""
    return np.full(len(points), float(thickness_mm))


def gaussian_target(points: np.ndarray, base_mm: float, peak_mm: float, sigma_mm: float,
                    center_mm: np.ndarray | None = None) -> np.ndarray:
    """(S,) base + peak * exp(-|p - c|^2 / (2 sigma^2)) (thesis Sec. 2.8: a Gaussian plus a constant).

    points (S, 3) mm. Without a centre, c is the sample nearest the bounding-box centre, so on a curved
    patch the peak sits on the surface.
    """
    points = np.asarray(points, dtype=np.float64)
    if center_mm is None:
        box_center = 0.5 * (points.min(axis=0) + points.max(axis=0))
        center_mm = points[np.argmin(np.linalg.norm(points - box_center, axis=1))]
    squared = np.sum((points - np.asarray(center_mm, dtype=np.float64)) ** 2, axis=1)
    return base_mm + peak_mm * np.exp(-squared / (2.0 * sigma_mm**2))
