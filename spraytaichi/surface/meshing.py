"""Building blocks shared by the parametric shapes (`shapes`) and the die part (`die_part`).

`ShapeMesh` is what both return; the rest are the checks of shape parameters, the vertex budget, and
the triangulation helpers both use: jittering of lattice points, Delaunay triangles of planar points
and the stitching of two point rows into a strip of triangles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay

from spraytaichi.errors import MeshError

SQRT3_2 = math.sqrt(3.0) / 2.0  # row spacing of an equilateral lattice, in point spacings
# A guard against a typo such as edge_mm=0.001 on a hood, which would ask for billions of vertices.
MAX_VERTICES = 5_000_000


@dataclass(frozen=True)
class ShapeMesh:
    """A meshed workpiece shape.

    vertices: (n, 3) float64, mm.
    faces: (m, 3) int64, counter-clockwise seen from the coated side.
    normals: (n, 3) float64, exact unit normals of the smooth surface, pointing to the coated side.
    boundary_sides: str -> (k,) int64 vertex indices ordered along the side. Rectangular patches have
        "lower" (min v), "upper" (max v), "left" (min u), "right" (max u) of the parameter domain, each
        ordered by increasing u (lower, upper) or v (left, right); the corners belong to two sides. The
        die part has "outer", the flange edge as a closed counter-clockwise loop (last joins first).
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    boundary_sides: dict


def real_number(name: str, value) -> float:
    """`value` as a finite float, or MeshError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise MeshError(f"{name}={value!r} is not allowed: it must be a number")
    value = float(value)
    if not math.isfinite(value):
        raise MeshError(f"{name}={value!r} is not allowed: it must be finite")
    return value


def positive_number(name: str, value) -> float:
    """`value` as a finite float > 0, or MeshError naming `name`."""
    value = real_number(name, value)
    if value <= 0.0:
        raise MeshError(f"{name}={value!r} is not allowed: it must be > 0")
    return value


def check_vertex_budget(area: float, edge: float) -> None:
    """Raise MeshError if a mesh of `area` mm^2 at `edge` mm would exceed MAX_VERTICES."""
    estimate = area / (SQRT3_2 * edge * edge)
    if estimate > MAX_VERTICES:
        raise MeshError(
            f"edge_mm={edge!r} is too small for this part: about {estimate:.3g} vertices, "
            f"at most {MAX_VERTICES:,} allowed"
        )


def jitter_points(points, movable, max_shift: float, rng, lo, hi, margin: float):
    """Move the `movable` rows of points (n, 2) by a random vector of length <= max_shift.

    The moved points are clipped into the box [lo + margin, hi - margin] (lo, hi: (2,)). Random numbers
    are drawn for every point so the result depends on the seed and the point set only.
    """
    radius = max_shift * np.sqrt(rng.random(len(points)))
    angle = 2.0 * math.pi * rng.random(len(points))
    shift = radius[:, None] * np.column_stack((np.cos(angle), np.sin(angle)))
    moved = np.clip(points + shift, lo + margin, hi - margin)
    return np.where(movable[:, None], moved, points)


def delaunay_faces(points) -> np.ndarray:
    """Delaunay triangles (m, 3) int64 of points (n, 2), counter-clockwise, degenerate ones dropped."""
    faces = Delaunay(points).simplices.astype(np.int64)
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    faces[cross < 0] = faces[cross < 0][:, [0, 2, 1]]
    # qhull can return flat triangles of three collinear hull points; they cover no area.
    scale = np.ptp(points, axis=0).max() ** 2
    return faces[np.abs(cross) > 1e-12 * scale]


def stitch_strip(t_a, t_b, base_a: int, base_b: int, period: float | None = None) -> np.ndarray:
    """Triangles (k, 3) int64 joining two point rows that run side by side.

    t_a (n,), t_b (m,): increasing parameters along the rows, vertex indices base_a + i and base_b + j.
    Walking both rows together, the next triangle advances the row whose next edge has the smaller
    mid-parameter: (a_i, b_j, a_i+1) or (a_i, b_j, b_j+1). With `period` the rows are closed loops
    (k = n + m; the last edges wrap to the first points), without it open rows with common ends
    (k = n + m - 2). The triangles are counter-clockwise when row b lies to the right of row a seen
    along increasing t (an outer contour of a counter-clockwise inner one), clockwise otherwise.
    """
    if period is None:
        mid_a, mid_b = 0.5 * (t_a[:-1] + t_a[1:]), 0.5 * (t_b[:-1] + t_b[1:])
    else:
        mid_a = 0.5 * (t_a + np.append(t_a[1:], t_a[0] + period))
        mid_b = 0.5 * (t_b + np.append(t_b[1:], t_b[0] + period))
    n, m = len(t_a), len(t_b)
    from_a = np.concatenate((np.ones(len(mid_a), dtype=bool), np.zeros(len(mid_b), dtype=bool)))
    from_a = from_a[np.argsort(np.concatenate((mid_a, mid_b)), kind="stable")]
    i = np.cumsum(from_a) - from_a  # edges of row a walked before each triangle
    j = np.cumsum(~from_a) - ~from_a  # edges of row b walked before each triangle
    third = np.where(from_a, base_a + (i + 1) % n, base_b + (j + 1) % m)
    return np.column_stack((base_a + i % n, base_b + j % m, third)).astype(np.int64)
