"""Uniform re-sampling of a triangle mesh surface with a given point spacing.

Method: point repulsion in the manner of Turk (1992, "Re-tiling polygonal surfaces") constrained to the
surface, as adapted in the thesis (Sec. 2.5.3) to place gun locations and height-sampling points. It is
used because it needs nothing but the mesh (no parametrisation), handles boundaries and folds, and its
cost per iteration is one neighbour search plus one local projection.

1. Scatter ``k = round(area / spacing^2)`` random points on the mesh (face chosen with probability
   proportional to its area, then a uniform point in that face; ``numpy.random.default_rng(seed)``).
2. Repeat for a fixed number of iterations: find the neighbours of every point within the repulsion
   radius ``r = 2.5 * spacing`` (``scipy.spatial.cKDTree``), sum a repelling force ``((r - d) / r)^2``
   along each unit difference vector, project it onto the tangent plane at the point (interpolated
   vertex normal), scale and limit the step with an annealed size, move, and bring the point back onto
   the mesh.
3. Give each point the area of its restricted Voronoi cell: every face is split into equal sub-triangles
   much smaller than the spacing and each sub-triangle's area goes to the sample nearest its centroid.
   The areas therefore sum to the mesh area up to float rounding.

Force and radius.  The linear force ``(r - d) / r`` with ``r = 2 * spacing`` works too, but after the
default 30 iterations its points are more disordered (mean nearest-neighbour distance 0.85 of the
hexagonal value against 0.91 here, on a 200 x 200 mm plane at 4 mm). The squared force weights the
nearest neighbours more and the slightly larger radius smooths the density faster. The step starts large
to break up the clusters of the random start and shrinks geometrically so that the points settle.

Back onto the mesh.  The thesis moves each point along a straightest geodesic. Here the moved point is
projected to the nearest point of the mesh instead (Turk's original scheme), but only *locally*: starting
from the point's current face, the projection walks over faces that share a vertex with the current one,
always to the face whose closest point is nearer to the moved point, until no neighbour is nearer.  This
finds the nearest point of the sheet the point came from, so a point cannot jump through a thin wall or
across a narrow gap to a part of the surface that is close in space but far along the surface, which a
global nearest-point query (e.g. ``trimesh.proximity.closest_point``) can do.  Points pushed over the
mesh boundary end on the nearest boundary edge, so they slip along the boundary as in the thesis.

Opposite sides.  Two points whose normals point in nearly opposite directions (more than 120 degrees
apart, e.g. the two sides of a thin fin) are on different sheets of the surface: they neither repel each
other nor share Voronoi area.

Everything is vectorised over points and faces; only the iterations are a Python loop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from spraytaichi.errors import MeshError

from .projection import face_rings, project_locally

# Repulsion radius as a multiple of the spacing (see the module docstring for the choice of 2.5).
REPULSION_RADIUS_FACTOR = 2.5
# Step = gain * spacing * force, limited to max_step * spacing; both decay over the iterations.
STEP_GAIN_START = 2.0
STEP_GAIN_END = 0.5
MAX_STEP_START = 0.5
MAX_STEP_END = 0.05
# Sub-triangles for the Voronoi areas are about as large as equilateral ones of edge spacing / AREA_SUBDIVISION.
AREA_SUBDIVISION = 6.0
# Normals further apart than this (cos 120 deg) mark points on opposite sheets of the surface.
OPPOSITE_SIDE_COS = -0.5


@dataclass(frozen=True)
class SurfaceSamples:
    """Points on a triangle mesh with the data the deposition and cover code needs.

    points:      (k, 3) float64, mm, on the mesh
    face_index:  (k,) int64, the face each point lies on
    barycentric: (k, 3) float64, barycentric coordinates in that face (>= 0, sum 1)
    normals:     (k, 3) float64 unit normals (barycentric interpolation of the vertex normals, renormalised)
    areas:       (k,) float64 mm^2, surface area each point represents; sums to the mesh area
    """

    points: np.ndarray
    face_index: np.ndarray
    barycentric: np.ndarray
    normals: np.ndarray
    areas: np.ndarray


# ---------------------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------------------


def resample_uniform(
    vertices,
    faces,
    vertex_normals,
    spacing_mm: float,
    *,
    seed: int = 0,
    iterations: int = 30,
    progress: Callable[[int, int], None] | None = None,
) -> SurfaceSamples:
    """Place about one point per ``spacing_mm^2`` of surface, evenly spread by surface-bound repulsion.

    vertices:       (n, 3) float, mm
    faces:          (m, 3) int, vertex indices
    vertex_normals: (n, 3) float, need not be unit length
    spacing_mm:     target distance between neighbouring points; the point count is
                    ``round(area / spacing_mm^2)`` (the thesis uses one point per 16 mm^2 for 4 mm)
    seed:           seed of ``numpy.random.default_rng`` for the random start; same seed, same output
    iterations:     number of repulsion iterations (0 keeps the random start)
    progress:       optional ``progress(done, iterations)``, called after each iteration (done from 1)

    Raises MeshError for a bad mesh, a spacing that is not a positive finite number, or a spacing so
    large that not even one point fits.
    """
    vertices, faces, vertex_normals = _validate_mesh(vertices, faces, vertex_normals)
    iterations = int(iterations)
    if iterations < 0:
        raise MeshError(f"iterations must be >= 0, got {iterations}")
    face_areas = _face_areas(vertices, faces)
    total_area = float(face_areas.sum())
    count = _sample_count(total_area, spacing_mm)
    spacing = float(spacing_mm)

    rng = np.random.default_rng(seed)
    face_index, bary = _random_surface_points(face_areas, count, rng)
    ring_ptr, ring_faces = face_rings(faces, len(vertices))
    face_normals = _face_unit_normals(vertices, faces)

    radius = REPULSION_RADIUS_FACTOR * spacing
    for it in range(iterations):
        points = _interpolate(vertices, faces, face_index, bary)
        normals = _interpolate_normals(vertex_normals, face_normals, faces, face_index, bary)
        force = _repulsion_forces(points, normals, radius)
        gain, max_step = _step_schedule(it, iterations)
        step = _clamp_length(_tangential(force, normals) * (gain * spacing), max_step * spacing)
        face_index, bary = project_locally(points + step, face_index, vertices, faces, ring_ptr, ring_faces)
        if progress is not None:
            progress(it + 1, iterations)

    points = _interpolate(vertices, faces, face_index, bary)
    normals = _interpolate_normals(vertex_normals, face_normals, faces, face_index, bary)
    areas = _voronoi_areas(vertices, faces, vertex_normals, face_normals, face_areas, points, normals, spacing)
    return SurfaceSamples(points=points, face_index=face_index, barycentric=bary, normals=normals, areas=areas)


def samples_at_vertices(vertices, faces, vertex_normals, vertex_areas) -> SurfaceSamples:
    """One sample per mesh vertex (the thesis' default choice of gun and sampling points).

    vertices:       (n, 3) float, mm
    faces:          (m, 3) int
    vertex_normals: (n, 3) float, renormalised here
    vertex_areas:   (n,) float mm^2, e.g. the mixed Voronoi areas of Eq. 2.12
    Each sample's face is one face incident to the vertex, its barycentric coordinates one-hot on the
    vertex's corner. Raises MeshError if a vertex belongs to no face or the areas have the wrong shape.
    """
    vertices, faces, vertex_normals = _validate_mesh(vertices, faces, vertex_normals)
    n = len(vertices)
    vertex_areas = np.asarray(vertex_areas, dtype=np.float64)
    if vertex_areas.shape != (n,) or not np.all(np.isfinite(vertex_areas)):
        raise MeshError(f"vertex_areas must be {n} finite numbers, got shape {vertex_areas.shape}")

    flat = faces.ravel()
    # np.unique returns the first occurrence of every vertex in the flattened face array.
    used, first = np.unique(flat, return_index=True)
    if len(used) != n:
        raise MeshError(f"{n - len(used)} vertices belong to no face; remove unreferenced vertices first")
    face_index = (first // 3).astype(np.int64)
    corner = first % 3
    bary = np.zeros((n, 3), dtype=np.float64)
    bary[np.arange(n), corner] = 1.0

    face_normals = _face_unit_normals(vertices, faces)
    normals = _interpolate_normals(vertex_normals, face_normals, faces, face_index, bary)
    return SurfaceSamples(
        points=vertices.copy(), face_index=face_index, barycentric=bary, normals=normals, areas=vertex_areas.copy()
    )


# ---------------------------------------------------------------------------------------------------
# Input checks and basic mesh quantities
# ---------------------------------------------------------------------------------------------------


def _validate_mesh(vertices, faces, vertex_normals):
    """Check shapes and values; return (n, 3) float64 vertices, (m, 3) int64 faces, (n, 3) float64 normals."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    vertex_normals = np.asarray(vertex_normals, dtype=np.float64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 3:
        raise MeshError(f"vertices must have shape (n>=3, 3), got {vertices.shape}")
    if not np.all(np.isfinite(vertices)):
        raise MeshError("vertices contain NaN or infinite coordinates")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) < 1:
        raise MeshError(f"faces must have shape (m>=1, 3), got {faces.shape}")
    if not np.issubdtype(faces.dtype, np.integer):
        raise MeshError(f"faces must hold integer vertex indices, got dtype {faces.dtype}")
    faces = faces.astype(np.int64)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"face indices must lie in [0, {len(vertices) - 1}]")
    if vertex_normals.shape != vertices.shape or not np.all(np.isfinite(vertex_normals)):
        raise MeshError(f"vertex_normals must be finite with shape {vertices.shape}, got {vertex_normals.shape}")
    return vertices, faces, vertex_normals


def _face_areas(vertices, faces):
    """(m,) float64 triangle areas in mm^2."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def _face_unit_normals(vertices, faces):
    """(m, 3) float64 unit face normals from the winding (zero rows for degenerate faces)."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def _sample_count(total_area, spacing_mm):
    """Number of points round(area / spacing^2); MeshError if spacing is bad or no point fits."""
    try:
        spacing = float(spacing_mm)
    except (TypeError, ValueError):
        raise MeshError(f"spacing_mm must be a number, got {spacing_mm!r}") from None
    if not np.isfinite(spacing) or spacing <= 0.0:
        raise MeshError(f"spacing_mm must be a positive finite number, got {spacing_mm!r} (mesh area {total_area:.6g} mm^2)")
    if not total_area > 0.0:
        raise MeshError(f"mesh area is {total_area:.6g} mm^2; cannot place samples")
    count = int(round(total_area / spacing**2))
    if count < 1:
        raise MeshError(
            f"spacing_mm={spacing:.6g} is too large for a mesh area of {total_area:.6g} mm^2: "
            f"round(area / spacing^2) = 0 points (largest usable spacing about {np.sqrt(total_area / 0.5):.6g} mm)"
        )
    return count


# ---------------------------------------------------------------------------------------------------
# Random start
# ---------------------------------------------------------------------------------------------------


def _random_surface_points(face_areas, count, rng):
    """Uniform random points on the surface.

    face_areas: (m,) float64; count: k
    Returns face_index (k,) int64 (chosen with probability proportional to area) and barycentric (k, 3).
    """
    face_index = rng.choice(len(face_areas), size=count, p=face_areas / face_areas.sum()).astype(np.int64)
    r1 = rng.random(count)
    r2 = rng.random(count)
    # The square root makes the point uniform in the triangle (not crowded at the first vertex).
    s = np.sqrt(r1)
    bary = np.stack([1.0 - s, s * (1.0 - r2), s * r2], axis=1)
    return face_index, bary


# ---------------------------------------------------------------------------------------------------
# Interpolation on faces
# ---------------------------------------------------------------------------------------------------


def _interpolate(values, faces, face_index, bary):
    """Barycentric interpolation of per-vertex values.

    values: (n, d); faces: (m, 3); face_index: (k,); bary: (k, 3) -> (k, d)
    """
    corners = values[faces[face_index]]  # (k, 3, d)
    return np.einsum("kc,kcd->kd", bary, corners)


def _interpolate_normals(vertex_normals, face_normals, faces, face_index, bary):
    """(k, 3) unit normals interpolated from the vertex normals; the face normal where they cancel out."""
    n = _interpolate(vertex_normals, faces, face_index, bary)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    ok = length[:, 0] > 1e-12
    out = face_normals[face_index].copy()
    out[ok] = n[ok] / length[ok]
    return out


# ---------------------------------------------------------------------------------------------------
# Repulsion step
# ---------------------------------------------------------------------------------------------------


def _repulsion_forces(points, normals, radius):
    """Sum of the repelling forces ((r - d) / r)^2 from all neighbours closer than radius.

    points: (k, 3); normals: (k, 3) unit -> (k, 3) force, unitless (each neighbour adds at most 1).
    Pairs with opposite normals (other side of a thin part) are skipped.
    """
    tree = cKDTree(points)
    pairs = tree.query_pairs(radius, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros_like(points)
    i, j = pairs[:, 0], pairs[:, 1]
    same_side = np.einsum("kd,kd->k", normals[i], normals[j]) > OPPOSITE_SIDE_COS
    i, j = i[same_side], j[same_side]
    diff = points[i] - points[j]
    dist = np.linalg.norm(diff, axis=1)
    # ((r - d) / r)^2 along the unit difference; coincident points (d = 0) have diff = 0 and get no push.
    weight = ((radius - dist) / radius) ** 2 / np.maximum(dist, 1e-300)
    pair_force = diff * weight[:, None]
    k = len(points)
    force = np.empty_like(points)
    for axis in range(3):
        force[:, axis] = np.bincount(i, pair_force[:, axis], minlength=k) - np.bincount(
            j, pair_force[:, axis], minlength=k
        )
    return force


def _tangential(vectors, normals):
    """(k, 3) vectors with their component along the unit normals (k, 3) removed."""
    return vectors - np.einsum("kd,kd->k", vectors, normals)[:, None] * normals


def _clamp_length(vectors, max_length):
    """(k, 3) vectors shortened to at most max_length (direction kept)."""
    length = np.linalg.norm(vectors, axis=1, keepdims=True)
    scale = np.minimum(1.0, max_length / np.maximum(length, 1e-300))
    return vectors * scale


def _step_schedule(iteration, iterations):
    """(gain, max_step) for an iteration, both in units of the spacing, decaying geometrically.

    Large early steps untangle the random start quickly; small late steps let the points settle instead
    of jittering around their equilibrium.
    """
    t = iteration / max(iterations - 1, 1)
    gain = STEP_GAIN_START * (STEP_GAIN_END / STEP_GAIN_START) ** t
    max_step = MAX_STEP_START * (MAX_STEP_END / MAX_STEP_START) ** t
    return gain, max_step


# ---------------------------------------------------------------------------------------------------
# Local projection back onto the mesh
# ---------------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------------
# Voronoi areas
# ---------------------------------------------------------------------------------------------------


def _subdivision_barycentrics(level):
    """Barycentric centroids of the level^2 congruent sub-triangles of a triangle split level times per edge.

    Returns (level^2, 3) float64.
    """
    i, j = np.meshgrid(np.arange(level), np.arange(level), indexing="ij")
    i, j = i.ravel(), j.ravel()
    up = i + j <= level - 1  # upward sub-triangles (i, j), (i+1, j), (i, j+1)
    down = i + j <= level - 2  # downward sub-triangles (i+1, j), (i, j+1), (i+1, j+1)
    u = np.concatenate([i[up] + 1.0 / 3.0, i[down] + 2.0 / 3.0]) / level
    v = np.concatenate([j[up] + 1.0 / 3.0, j[down] + 2.0 / 3.0]) / level
    return np.stack([1.0 - u - v, u, v], axis=1)


def _subdivision_levels(vertices, faces, face_areas, spacing):
    """(m,) int64 number of splits per edge of each face for the Voronoi area sampling.

    Sub-triangles get about the area of an equilateral triangle with edge spacing / AREA_SUBDIVISION;
    slivers are split further so that no sub-triangle edge exceeds twice that edge.
    """
    edge = spacing / AREA_SUBDIVISION
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    longest = np.max(
        np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1)]),
        axis=0,
    )
    by_area = np.sqrt(face_areas / (np.sqrt(3.0) / 4.0 * edge**2))
    by_edge = longest / (2.0 * edge)
    return np.maximum(1, np.ceil(np.maximum(by_area, by_edge))).astype(np.int64)


def _voronoi_areas(vertices, faces, vertex_normals, face_normals, face_areas, points, normals, spacing):
    """Area of the surface nearest to each sample (its Voronoi cell restricted to the mesh).

    points, normals: (k, 3) -> (k,) float64 mm^2, summing to face_areas.sum() up to rounding.
    A sub-triangle goes to the nearest sample on the same side of the surface (normals less than 120 deg
    apart); if none of its nearest few samples qualifies, to the nearest sample.
    """
    tree = cKDTree(points)
    k = len(points)
    areas = np.zeros(k, dtype=np.float64)
    levels = _subdivision_levels(vertices, faces, face_areas, spacing)
    # One pass per distinct subdivision level (a handful), not per face.
    for level in np.unique(levels):
        face_ids = np.flatnonzero(levels == level)
        sub = _subdivision_barycentrics(int(level))  # (q, 3)
        q = len(sub)
        centres = np.einsum("qc,fcd->fqd", sub, vertices[faces[face_ids]]).reshape(-1, 3)
        centre_normals = np.einsum("qc,fcd->fqd", sub, vertex_normals[faces[face_ids]]).reshape(-1, 3)
        length = np.linalg.norm(centre_normals, axis=1, keepdims=True)
        centre_normals = np.where(
            length > 1e-12, centre_normals / np.maximum(length, 1e-300), np.repeat(face_normals[face_ids], q, axis=0)
        )
        owner = _nearest_same_side(tree, points, normals, centres, centre_normals)
        areas += np.bincount(owner, weights=np.repeat(face_areas[face_ids] / q, q), minlength=k)
    return areas


def _nearest_same_side(tree, points, normals, queries, query_normals, candidates=8):
    """Index of the nearest sample whose normal is not opposite to the query's.

    tree: cKDTree over points (k, 3); normals (k, 3); queries, query_normals (q, 3) -> (q,) int64.
    """
    _, nearest = tree.query(queries, k=1, workers=-1)
    nearest = np.asarray(nearest, dtype=np.int64)
    wrong = np.einsum("qd,qd->q", normals[nearest], query_normals) <= OPPOSITE_SIDE_COS
    if not np.any(wrong) or len(points) == 1:
        return nearest
    k = min(candidates, len(points))
    _, near = tree.query(queries[wrong], k=k, workers=-1)
    ok = np.einsum("qkd,qd->qk", normals[near], query_normals[wrong]) > OPPOSITE_SIDE_COS
    has_ok = ok.any(axis=1)
    pick = near[np.arange(len(near)), np.argmax(ok, axis=1)]  # first qualifying, in distance order
    nearest[np.flatnonzero(wrong)[has_ok]] = pick[has_ok]
    return nearest
