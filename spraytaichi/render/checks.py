"""Input checks of the off-screen renderer: mesh and field, points, polylines, image size, view direction.

Every check returns the input as float64 / int64 arrays of the documented shape or raises RenderError
naming the first problem, so the drawing code never sees bad arrays.
"""

from __future__ import annotations

import numpy as np

from spraytaichi.errors import RenderError
from spraytaichi.surface.mesh import mesh_arrays

MIN_IMAGE_PX = 200
MAX_IMAGE_PX = 8000


def check_field_mesh(vertices, faces, vertex_values):
    """Return vertices (n, 3) float64, faces (m, 3) int64, vertex_values (n,) float64 or raise RenderError.

    The values must be finite; NaN and infinite values are counted separately in the message.
    """
    vertices, faces = mesh_arrays(vertices, faces, error=RenderError)
    vertex_values = np.asarray(vertex_values, dtype=np.float64)
    if vertex_values.shape != (len(vertices),):
        raise RenderError(f"vertex_values must have shape ({len(vertices)},), got {vertex_values.shape}")
    n_nan = int(np.sum(np.isnan(vertex_values)))
    if n_nan:
        raise RenderError(f"vertex_values contain {n_nan} NaN values (of {len(vertex_values)})")
    n_inf = int(np.sum(np.isinf(vertex_values)))
    if n_inf:
        raise RenderError(f"vertex_values contain {n_inf} infinite values (of {len(vertex_values)})")
    return vertices, faces, vertex_values


def check_points(points, point_values):
    """Return points (k, 3) float64 or None and point_values (k,) float64 or None.

    No points (None or k = 0) gives (None, None); point_values without points raise RenderError.
    """
    if points is None:
        if point_values is not None:
            raise RenderError("point_values given without points")
        return None, None
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise RenderError(f"points must have shape (k, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise RenderError(f"points contain {int(np.sum(~np.isfinite(points)))} non-finite coordinates")
    if len(points) == 0:
        return None, None
    if point_values is None:
        return points, None
    point_values = np.asarray(point_values, dtype=np.float64)
    if point_values.shape != (len(points),):
        raise RenderError(f"point_values must have shape ({len(points)},), got {point_values.shape}")
    n_bad = int(np.sum(~np.isfinite(point_values)))
    if n_bad:
        raise RenderError(f"point_values contain {n_bad} NaN or infinite values (of {len(point_values)})")
    return points, point_values


def check_polylines(polylines):
    """Return a list of (k_i, 3) float64 arrays with k_i >= 2 (shorter ones dropped; empty list for None)."""
    if polylines is None:
        return []
    checked = []
    for index, line in enumerate(polylines):
        line = np.asarray(line, dtype=np.float64)
        if line.ndim != 2 or line.shape[1] != 3:
            raise RenderError(f"polyline {index} must have shape (k, 3), got {line.shape}")
        if not np.all(np.isfinite(line)):
            raise RenderError(f"polyline {index} contains non-finite coordinates")
        if len(line) >= 2:
            checked.append(line)
    return checked


def check_image_size(width_px, height_px):
    """Return (width_px, height_px) as ints, both in MIN_IMAGE_PX..MAX_IMAGE_PX, or raise RenderError."""
    width_px, height_px = int(width_px), int(height_px)
    if not (MIN_IMAGE_PX <= width_px <= MAX_IMAGE_PX and MIN_IMAGE_PX <= height_px <= MAX_IMAGE_PX):
        raise RenderError(
            f"image size must be {MIN_IMAGE_PX}..{MAX_IMAGE_PX} px per side, got {width_px} x {height_px}"
        )
    return width_px, height_px


def check_view_direction(direction):
    """Return direction as a unit (3,) float64 vector or raise RenderError (non-finite, zero, wrong size)."""
    direction = np.asarray(direction, dtype=np.float64).reshape(-1)
    if direction.shape != (3,) or not np.all(np.isfinite(direction)) or np.linalg.norm(direction) < 1e-12:
        raise RenderError(f"view_direction must be a finite non-zero 3-vector, got {direction}")
    return direction / np.linalg.norm(direction)
