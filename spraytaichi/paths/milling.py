"""Milling paths of bounded cusp height for a ball-end cutter (thesis Sec. 3.5).

- Eq. 3.3 (Lin and Koren): the path interval omega_0 = sqrt(8 h_0 / (kappa_t - kappa)) keeps the cusp
  between two neighbouring passes below h_0, for a ball of radius r_t (kappa_t = 1 / r_t). Eq. 3.3's
  kappa is positive where the surface curves like the ball (concave seen from the tool, kappa = kappa_t
  when the ball fits exactly), so kappa = -k with k the normal curvature across the path in the sign
  convention of spraytaichi.surface.curvature (convex seen from the normal side positive): here
  omega_0 = sqrt(8 h_0 / (kappa_t + k)). The cusp is a circle approximation, exact to leading order in
  omega: over a plane the exact cusp is r - sqrt(r^2 - omega^2 / 4) = omega^2 / (8 r) (1 + omega^2 /
  (16 r^2) + ...); over a cylinder of radius R it is omega^2 (1 / r +- 1 / R) / 8 to leading order.
- Eq. 3.4-3.5: the cusp-adapted metric tensor takes the principal curvature directions as principal
  metric directions with d_i^2 = (kappa_t + k_i) / (8 h_0), so a unit of metric length across the path
  is the allowed interval in every direction and the isolines at iso-value increment 1 of the
  anisotropic distance are the paths. The 3x3 tensor used for edge scaling (spraytaichi.geodesic.metric)
  is d_1^2 t_1 t_1^T + d_2^2 t_2 t_2^T + (d_1^2 + d_2^2) / 2 n n^T (the normal part only keeps it
  positive definite; edges have a normal component of order edge^2 curvature).
- A surface more concave than the tool (k_2 <= -kappa_t somewhere) cannot be milled by this ball:
  PathError naming the region (vertex count, bounding box, the smallest concave radius and where).
  Where kappa_t + k_i is positive but tiny the interval is capped at MAX_INTERVAL_FACTOR times the
  interval over a plane.
- Seams (spraytaichi.paths.milling_seams): where the distance field has a ridge (two fronts meet,
  e.g. the one over the die part's plateau and the one round its ends) the isolines have corners and
  leave holes wider than one interval between them; a pass along each such seam closes them
  (seam_passes, on by default; the thesis does not treat seams).
- Centre passes (spraytaichi.paths.milling_centres): inside the last loop round a local maximum of the
  distance (loops round a boundary: the centre of a disc, the middle segment of a rectangle, the ridge
  where two fronts meet head on) the material is up to one increment from the loop, twice the regular
  half interval; where the simulated cusp there exceeds 1.1 h_0 a pass along the island's skeleton
  removes it (centre_passes, on by default).
- The cusp statistics (cusp_report): the maxima between segments are the heights of the ridges the
  ball leaves between neighbouring passes. A ridge is a sharp V (over a plane a point s from it reads
  (1 - 2 s / w)^2 of it, to leading order), so samples a quarter interval apart read it up to 44 % low.
  The exact statistic (default) simulates the ball swept continuously along the path (capsules, no feed
  marks: compute.milling_kernels.material_left_swept) on a face grid of SAMPLES_PER_INTERVAL samples per
  interval, bisects every grid edge whose ends two different passes win for the V's apex
  (ridge_apexes), closes in on the peaks where three passes meet (junction_samples), and measures
  above the smooth surface through the vertex normals (chord_lift) rather than the flat faces. Over a
  plane and cylinders it gives the two-ball closed form within 0.5 % at 4 to 32 samples per interval.
- Closed-loop correction (spraytaichi.paths.milling_feedback, the milling task's cusp_iterations):
  the exact ridge heights of a cusp-adapted path scale its Eq. 3.5 metric per vertex
  (plan_milling_path's interval_scale) and short closing passes close the holes left.
- The isotropic alternative: constant spacing; `isotropic_spacing` is the spacing that meets h_0 at
  the most convex point (the largest k1, the smallest Eq. 3.3 interval), the reference the
  cusp-adapted path is compared with.

Planner layer: plain arrays and the Surface in, a MillingPlan out; the milling simulation itself is
spraytaichi.compute.milling_kernels (called by `cusp_heights`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import PathError
from ..geodesic.fields import face_gradients
from ..surface.curvature import CurvatureTensors, curvature_tensors
from . import milling_centres, milling_seams, patterns
from .milling_centres import face_samples

# The cusp statistics sample every face at least this many times finer than the local path interval (see
# statistic_samples), up to MAX_FACE_LEVEL subdivisions of a face's edges.
SAMPLES_PER_INTERVAL = 4
MAX_FACE_LEVEL = 64
MAX_INTERVAL_FACTOR = 10.0  # the interval where the surface nearly fits the ball, relative to a plane's


def check_positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise PathError(f"{name} must be a positive number of mm, got {value}")
    return value


def cusp_interval(cusp_height_mm: float, tool_radius_mm: float, curvature) -> np.ndarray:
    """Eq. 3.3: the path interval omega_0 (mm) for normal curvatures k across the path (array, 1/mm,
    convex seen from the tool positive): sqrt(8 h_0 / (kappa_t + k)).

    Raises PathError where kappa_t + k <= 0 (the ball does not fit the surface). Where kappa_t + k is
    tiny the interval is capped at MAX_INTERVAL_FACTOR times the plane's sqrt(8 h_0 r_t).
    """
    h0 = check_positive("cusp_height_mm", cusp_height_mm)
    kt = 1.0 / check_positive("tool_radius_mm", tool_radius_mm)
    gap = kt + np.asarray(curvature, dtype=np.float64)
    if (gap <= 0).any():
        raise PathError(f"a concave normal curvature of {float(-np.min(curvature)):.4g} 1/mm is at least the "
                        f"tool's {kt:.4g} 1/mm: Eq. 3.3 has no interval there")
    return np.sqrt(8.0 * h0 / np.maximum(gap, kt / MAX_INTERVAL_FACTOR ** 2))


def check_tool_fits(surface, curvature: CurvatureTensors, tool_radius_mm: float) -> None:
    """PathError naming the region where the surface is more concave than the ball (-k2 >= 1 / r_t).

    A ball of radius r_t on the normal side touches a concave region of radius below r_t at its rim
    only and gouges the material around; Eq. 3.3 has no solution there.
    """
    kt = 1.0 / check_positive("tool_radius_mm", tool_radius_mm)
    bad = kt + curvature.k2 <= 0.0
    if not bad.any():
        return
    points = surface.vertices[bad]
    worst = int(np.argmin(curvature.k2))
    low, high = points.min(axis=0), points.max(axis=0)
    raise PathError(
        f"the surface is more concave than the tool of radius {tool_radius_mm:g} mm at {int(bad.sum())} vertices "
        f"(x {low[0]:.1f}..{high[0]:.1f}, y {low[1]:.1f}..{high[1]:.1f}, z {low[2]:.1f}..{high[2]:.1f} mm); the "
        f"tightest concave radius is {-1.0 / curvature.k2[worst]:.3g} mm at vertex {worst} "
        f"({', '.join(f'{c:.1f}' for c in surface.vertices[worst])}); use a tool of radius below that, or a "
        "surface without that region")


def cusp_adapted_metric(surface, curvature: CurvatureTensors, tool_radius_mm: float,
                        cusp_height_mm: float) -> np.ndarray:
    """The metric tensors of Eq. 3.5 as (n, 3, 3) world-frame tensors (see module docstring)."""
    check_tool_fits(surface, curvature, tool_radius_mm)
    omega1 = cusp_interval(cusp_height_mm, tool_radius_mm, curvature.k1)
    omega2 = cusp_interval(cusp_height_mm, tool_radius_mm, curvature.k2)
    s1, s2 = 1.0 / omega1 ** 2, 1.0 / omega2 ** 2
    d1, d2, n = curvature.d1, curvature.d2, curvature.normals
    return (s1[:, None, None] * np.einsum("ni,nj->nij", d1, d1) + s2[:, None, None] * np.einsum("ni,nj->nij", d2, d2)
            + (0.5 * (s1 + s2))[:, None, None] * np.einsum("ni,nj->nij", n, n))


def isotropic_spacing(curvature: CurvatureTensors, tool_radius_mm: float, cusp_height_mm: float) -> float:
    """The constant spacing (mm) that meets h_0 by Eq. 3.3 at the most convex vertex (largest k1)."""
    return float(cusp_interval(cusp_height_mm, tool_radius_mm, np.max(curvature.k1)))


@dataclass
class MillingPlan:
    """A milling path and what it was made from.

    path: the SurfacePath (cutter contact points in tool order); distances (n,): the distance field
    whose isolines it follows (mm for isotropic, metric units for cusp_adapted); levels (k,): its
    iso-values; spacing: the iso-value increment (mm, or 1 for cusp_adapted); metric: 'isotropic' or
    'cusp_adapted'; interval (n,) mm: the local path interval at each vertex, spacing / |grad d|;
    curvature: the CurvatureTensors used; n_seam_passes, seam_length_mm: the passes along the
    distance field's seams at the end of the path and their length (0 without seam passes);
    n_centre_passes, centre_pass_length_mm: the passes along the skeletons of the islands inside the
    last loops that leave a hole (spraytaichi.paths.milling_centres), after the seam passes;
    n_closing_passes, closing_length_mm: the passes through the holes the exact ridge heights found
    after the cusp feedback (spraytaichi.paths.milling_feedback), last.
    """

    path: patterns.SurfacePath
    distances: np.ndarray
    levels: np.ndarray
    spacing: float
    metric: str
    interval: np.ndarray
    curvature: CurvatureTensors
    n_seam_passes: int = 0
    seam_length_mm: float = 0.0
    n_centre_passes: int = 0
    centre_pass_length_mm: float = 0.0
    n_closing_passes: int = 0
    closing_length_mm: float = 0.0


def plan_milling_path(surface, *, tool_radius_mm: float, cusp_height_mm: float, metric: str = "cusp_adapted",
                      pattern: str = "direction_parallel", seed="boundary_lower", spiral: bool = False,
                      spacing_mm: float | None = None, first_offset: float = 0.5,
                      curvature: CurvatureTensors | None = None, distances: np.ndarray | None = None,
                      seam_passes: bool = True, centre_passes: bool = True,
                      sample_mm: float = 0.5, interval_scale: np.ndarray | None = None) -> MillingPlan:
    """Plan a ball-end finishing path (see module docstring).

    metric 'isotropic': isolines spacing_mm apart (default: `isotropic_spacing`); 'cusp_adapted': the
    Eq. 3.5 metric, isolines at increment 1. pattern 'direction_parallel': a zigzag of the isolines of
    the distance to `seed`; 'contour_parallel': loops round `seed` (default the boundary; a
    {'point': [x, y, z]} seed with spiral=True gives the spiral from a point of Fig. 3.10). first_offset:
    the first isoline's value in increments (0.5: the seed curve lies half an interval inside the first
    pass). A spiral from a point starts at the point and reaches the first loop after one turn, so
    first_offset sets the cusps round the point: on the saddle of Fig. 3.10 the cusp maxima there are
    0.71 h_0 at least with 0.5, up to 1.15 h_0 with 1, and 0.79-1.02 h_0 with 0.75 (measured).
    distances (n,): the field whose isolines are the loops instead of the distance to the seed (an
    optimised contour-parallel depth, 0 on the boundary); metric isotropic and pattern contour_parallel
    only. Where its gradient exceeds 1 the loops lie closer than spacing_mm, so the cusp bound still holds.
    seam_passes: append a pass along every seam of the distance field where the corners of the
    isolines leave holes (spraytaichi.paths.milling_seams; the path is unchanged where there is none).
    centre_passes: append a pass along the skeleton of every island inside a last loop where the
    milling simulation (ball positions every sample_mm) leaves more than
    milling_centres.CENTRE_CUSP_LIMIT h_0 (the path is unchanged where there is none).
    interval_scale (n,): a factor on the Eq. 3.3 intervals at each vertex (the metric divided by its
    square; metric cusp_adapted only), the closed-loop correction of spraytaichi.paths.milling_feedback.
    """
    if metric not in ("isotropic", "cusp_adapted"):
        raise PathError(f"unknown milling metric {metric!r}: use 'isotropic' or 'cusp_adapted'")
    if pattern not in ("direction_parallel", "contour_parallel"):
        raise PathError(f"unknown pattern {pattern!r}: use 'direction_parallel' or 'contour_parallel'")
    curvature = curvature_tensors(surface) if curvature is None else curvature
    check_tool_fits(surface, curvature, tool_radius_mm)
    if metric == "isotropic":
        spacing = check_positive("spacing_mm", spacing_mm) if spacing_mm is not None else isotropic_spacing(
            curvature, tool_radius_mm, cusp_height_mm)
        tensors = None
    else:
        if spacing_mm is not None:
            raise PathError("spacing_mm applies to the isotropic metric only (the cusp_adapted metric sets the "
                            "interval from the curvature)")
        spacing = 1.0
        tensors = cusp_adapted_metric(surface, curvature, tool_radius_mm, cusp_height_mm)
        if interval_scale is not None:
            scale = np.asarray(interval_scale, dtype=np.float64)
            if scale.shape != (surface.n_vertices,) or not (np.isfinite(scale).all() and (scale > 0).all()):
                raise PathError(f"interval_scale must be {surface.n_vertices} positive finite factors, got shape "
                                f"{scale.shape}")
            tensors = tensors / (scale ** 2)[:, None, None]
    if interval_scale is not None and metric != "cusp_adapted":
        raise PathError("interval_scale applies to the cusp_adapted metric only")
    if pattern == "contour_parallel" and seed == "boundary_lower":
        seed = "boundary"
    if distances is not None:
        if metric != "isotropic" or pattern != "contour_parallel":
            raise PathError("a given distance field applies to metric 'isotropic' with pattern 'contour_parallel' "
                            f"only, not metric {metric!r} with pattern {pattern!r}")
        dist = np.asarray(distances, dtype=np.float64)
        if dist.shape != (surface.n_vertices,) or not np.isfinite(dist).all():
            raise PathError(f"the distance field must be {surface.n_vertices} finite values, got shape {dist.shape}")
    else:
        dist = patterns.distance_field(surface, patterns.seed_sources(surface, seed), metric=tensors)
    if pattern == "direction_parallel":
        path = patterns.direction_parallel(surface, seed, spacing, first_offset=first_offset, distances=dist,
                                           interval_rule="corrected")
    else:
        path = patterns.contour_parallel(surface, spacing, spiral=spiral, first_offset=first_offset, seed=seed,
                                         distances=dist, closing_weight_min=0.0, interval_rule="corrected")
    levels = patterns.iso_levels(dist, spacing, first_offset)
    interval = vertex_intervals(surface, dist, spacing)
    n_seams, seam_length = 0, 0.0
    if seam_passes:
        length = path.impact_length
        path, n_seams = milling_seams.add_seam_passes(surface, path, dist, spacing, interval)
        seam_length = path.impact_length - length
    n_centres, centre_length = 0, 0.0
    if centre_passes:
        length = path.impact_length
        cap = min(0.2 * tool_radius_mm, 10.0 * cusp_height_mm)
        k1_max = float(curvature.k1.max())

        def cusp_of(points, normals, milled):
            return cusp_at(points, normals, milled, tool_radius_mm, sample_mm, cap, k1_max)

        # the holes are looked for where the maxima between segments are measured (cusp_report): two
        # path intervals inside; the rim band has holes of its own (a spiral's outer turn) not treated here
        inside = interior_vertices(surface, 2.0 * rim_band(metric, spacing, curvature, tool_radius_mm, cusp_height_mm))
        # a point nearer a pass than 0.45 Eq. 3.3 intervals for the largest curvature has a cusp below
        # 0.45^2 * 4 = 0.81 h_0 (to leading order), far from the limit: it is not simulated
        near = 0.45 * cusp_interval(cusp_height_mm, tool_radius_mm, np.maximum(curvature.k1, curvature.k2))
        path, n_centres = milling_centres.add_centre_passes(surface, path, dist, interval, cusp_of, inside,
                                                            cusp_height_mm, near)
        centre_length = path.impact_length - length
    return MillingPlan(path=path, distances=dist, levels=levels, spacing=spacing, metric=metric, interval=interval,
                       curvature=curvature, n_seam_passes=n_seams, seam_length_mm=seam_length,
                       n_centre_passes=n_centres, centre_pass_length_mm=centre_length)


def vertex_intervals(surface, distances: np.ndarray, spacing: float) -> np.ndarray:
    """Local path interval (n,) mm: spacing / |grad d|, |grad d| the area-weighted mean over the faces
    at each vertex (the Euclidean gap between neighbouring isolines there)."""
    norm = np.linalg.norm(face_gradients(surface.vertices, surface.faces, distances), axis=1)
    weight = surface.face_areas
    total = np.zeros(surface.n_vertices)
    summed = np.zeros(surface.n_vertices)
    for k in range(3):
        np.add.at(total, surface.faces[:, k], weight)
        np.add.at(summed, surface.faces[:, k], weight * norm)
    return spacing / np.maximum(summed / np.maximum(total, 1e-300), 1e-12)


def path_samples(path: patterns.SurfacePath, sample_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Cutter contact points and unit normals along the impact moves of a path, at most sample_mm
    apart (each move split evenly, normals interpolated linearly and renormalised): (k, 3), (k, 3)."""
    step = check_positive("sample_mm", sample_mm)
    impact = np.flatnonzero(path.impact_move)
    if len(impact) == 0:
        return path.points.copy(), path.normals.copy()
    a, b = path.points[impact], path.points[impact + 1]
    na, nb = path.normals[impact], path.normals[impact + 1]
    pieces = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / step).astype(np.int64), 1)
    move = np.repeat(np.arange(len(impact)), pieces)
    first = np.repeat(np.cumsum(pieces) - pieces, pieces)
    fraction = ((np.arange(pieces.sum()) - first) / np.repeat(pieces, pieces))[:, None]
    points = (1 - fraction) * a[move] + fraction * b[move]
    normals = (1 - fraction) * na[move] + fraction * nb[move]
    # the last point of every impact run, which no move starts from
    ends = impact[~np.isin(impact + 1, impact)] + 1
    points = np.vstack([points, path.points[ends]])
    normals = np.vstack([normals, path.normals[ends]])
    return points, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def cusp_at(points: np.ndarray, normals: np.ndarray, path: patterns.SurfacePath, tool_radius_mm: float,
            sample_mm: float, cap_mm: float, max_convex_curvature: float) -> np.ndarray:
    """The milling simulation of Sec. 3.5.3 at query points (k, 3) with unit normals (k, 3): the
    material left (k,) mm along the normal after the ball of radius tool_radius_mm ran along the impact
    moves of the path (ball centres at contact point + r normal, every sample_mm), at most cap_mm (a
    point the tool does not reach gets cap_mm). max_convex_curvature (1/mm): the surface's largest k1,
    which sets the neighbourhood searched (spraytaichi.compute.milling_kernels.tool_reach)."""
    from ..compute.milling_kernels import material_left, tool_reach

    radius = check_positive("tool_radius_mm", tool_radius_mm)
    cap = check_positive("cap_mm", cap_mm)
    contact, contact_normals = path_samples(path, sample_mm)
    return material_left(points, normals, contact + radius * contact_normals, radius, cap,
                         tool_reach(radius, cap, max_convex_curvature))


def chord_lift(corners: np.ndarray, corner_normals: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """How far (..., ) mm the smooth surface through a face's corners (..., 3, 3) with their unit normals
    (..., 3, 3) lies above the flat face at barycentric weights (..., 3), along the normal:
    sum over corner pairs of w_i w_j (x_j - x_i) . (n_j - n_i) / 2, the quadratic (Nagata-type) patch.
    Over a circle of radius R a chord of length L gives L^2 / R for the dot product, so the face's
    midpoint of an edge lies L^2 / 8R below the arc (a 1 mm chord on a 16 mm fillet: 0.008 mm, 8 % of a
    0.1 mm cusp); positive where the part is convex seen from the normal side."""
    lift = np.zeros(weights.shape[:-1])
    for i, j in ((0, 1), (1, 2), (2, 0)):
        bend = np.einsum("...d,...d->...", corners[..., j, :] - corners[..., i, :],
                         corner_normals[..., j, :] - corner_normals[..., i, :])
        lift = lift + weights[..., i] * weights[..., j] * bend
    return 0.5 * lift


@dataclass
class SweptPath:
    """The ball centres of a path as straight pieces, for the swept-ball simulation
    (spraytaichi.compute.milling_kernels.material_left_swept).

    starts, ends (c, 3) mm: the centre segments (contact point + r normal, impact moves split at most
    sample_mm apart), in tool order; chain (c,) int: pieces joined end to end share a chain (one
    segment of the path); position (c,) int: the piece's place along its chain.
    """

    starts: np.ndarray
    ends: np.ndarray
    chain: np.ndarray
    position: np.ndarray


# Capsules at most this many places apart along one chain belong to the same pass: where the winner
# changes between them the swept material is smooth (no ridge to look for).
SAME_PASS_PLACES = 2
# The apex of two passes is first looked for among the pieces this many places either side of each
# end's winner (ridge_apexes).
PAIR_WINDOW = 3


def swept_path(path: patterns.SurfacePath, tool_radius_mm: float, sample_mm: float, surface=None) -> SweptPath:
    """The centre segments of the path's impact moves (see SweptPath): each move split into pieces at most
    sample_mm long, the normals interpolated linearly and renormalised at the split points. With the
    surface, the contact points on it are first lifted from their flat faces onto the smooth surface
    through the vertices and their normals (chord_lift), as the cusp statistics' samples are."""
    step = check_positive("sample_mm", sample_mm)
    radius = check_positive("tool_radius_mm", tool_radius_mm)
    impact = np.flatnonzero(path.impact_move)
    if len(impact) == 0:
        empty = np.zeros((0, 3))
        return SweptPath(empty, empty, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    contact = path.points
    if surface is not None:
        corners = surface.faces[path.face]
        lift = chord_lift(surface.vertices[corners], surface.vertex_normals[corners], path.bary)
        contact = contact + np.where(path.on_surface, lift, 0.0)[:, None] * path.normals
    a, b = contact[impact], contact[impact + 1]
    na, nb = path.normals[impact], path.normals[impact + 1]
    pieces = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / step).astype(np.int64), 1)
    move = np.repeat(np.arange(len(impact)), pieces)
    first = np.repeat(np.cumsum(pieces) - pieces, pieces)
    counts = np.repeat(pieces, pieces)

    def centres(fraction):
        f = fraction[:, None]
        normal = (1 - f) * na[move] + f * nb[move]
        return (1 - f) * a[move] + f * b[move] + radius * normal / np.linalg.norm(normal, axis=1, keepdims=True)

    place = np.arange(pieces.sum()) - first
    starts, ends = centres(place / counts), centres((place + 1) / counts)
    # a chain breaks where a piece does not start at the previous piece's end (a new path segment)
    joined = np.zeros(len(starts), dtype=bool)
    joined[1:] = (impact[move[1:]] == impact[move[:-1]]) | (impact[move[1:]] == impact[move[:-1]] + 1)
    chain = np.cumsum(~joined) - 1
    position = np.arange(len(starts)) - np.searchsorted(chain, chain)
    return SweptPath(starts, ends, chain, position)


def swept_cusp_at(points: np.ndarray, normals: np.ndarray, swept: SweptPath, tool_radius_mm: float, cap_mm: float,
                  max_convex_curvature: float, below: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The material left (k,) mm at query points (k, 3) along unit normals (k, 3) after the ball swept
    continuously along the centre segments (no feed marks), at most cap_mm (or below (k,)), and the
    winning segment (k,) int (-1: none leaves less); see compute.milling_kernels.material_left_swept."""
    from ..compute.milling_kernels import material_left_swept, tool_reach

    radius = check_positive("tool_radius_mm", tool_radius_mm)
    cap = check_positive("cap_mm", cap_mm)
    return material_left_swept(points, normals, swept.starts, swept.ends, radius, cap,
                               tool_reach(radius, cap, max_convex_curvature), below)


def same_pass(swept: SweptPath, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """(k,) bool: the winners first (k,) and second (k,) are pieces of one pass (the same chain, at most
    SAME_PASS_PLACES apart), or both -1 (no piece)."""
    both = (first >= 0) & (second >= 0)
    i, j = np.where(both, first, 0), np.where(both, second, 0)
    near = (swept.chain[i] == swept.chain[j]) & (np.abs(swept.position[i] - swept.position[j]) <= SAME_PASS_PLACES)
    return (both & near) | ((first < 0) & (second < 0))


def ridge_apexes(points: np.ndarray, normals: np.ndarray, material: np.ndarray, winner: np.ndarray,
                 edges: np.ndarray, evaluate, swept: SweptPath, tool_radius_mm: float, cap_mm: float,
                 tolerance_mm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The ridges of the material along sample edges, by bisection on the change of winner.

    points, normals (k, 3), material (k,) mm, winner (k,): the samples; edges (e, 2): pairs of sample
    indices (straight lines on the surface's faces); evaluate(points, normals, below=None) -> (material,
    winner): the swept simulation (swept_cusp_at). The material is the lowest of the passes' smooth, convex profiles, so along an
    edge its maximum lies at an end or where the winning pass changes (the apex of the V between two
    passes). Every edge whose ends are won by different passes (both cut) is bisected, keeping the
    winner of its first end on one side, until the bracket is shorter than tolerance_mm; the apex is
    the bracket's end with more material (and the index of its edge). To spare full simulations, every edge is first bisected on
    its two end passes alone (compute.milling_kernels.pair_ridges, PAIR_WINDOW pieces either side);
    where the full simulation at that apex agrees (no other pass cuts lower) it is the apex. Returns the
    apexes (a, 3), their normals (a, 3), material (a,) mm (a lower bound on the true apex by at most
    the profile's slope times tolerance_mm), edges (a,), and crowded (e,) bool: the edges where a third
    pass cuts lower than the two end passes' apex (a junction of ridges lies near).
    """
    from ..compute.milling_kernels import pair_ridges

    ia, ib = edges[:, 0], edges[:, 1]
    use = (winner[ia] >= 0) & (winner[ib] >= 0) & ~same_pass(swept, winner[ia], winner[ib])
    ia, ib, edge = ia[use], ib[use], np.flatnonzero(use)
    length = float(np.linalg.norm(points[ib] - points[ia], axis=1).max()) if len(ia) else 0.0
    steps = int(np.ceil(np.log2(max(length / tolerance_mm, 1.0))))
    # first the two passes alone (the pieces round each end's winner): one full simulation at their apex
    # tells whether a third pass cuts lower there; only those edges are bisected on the full simulation
    apex, apex_normal, height = pair_ridges(points[ia], normals[ia], points[ib], normals[ib], winner[ia], winner[ib],
                                            swept.starts, swept.ends, swept.chain, tool_radius_mm, cap_mm,
                                            PAIR_WINDOW, steps)
    _, other = evaluate(apex, apex_normal, below=height - 1e-9)
    clear = (other < 0) | (height <= 1e-9)  # (a zero apex: the two passes overlap below the surface there)
    ia, ib = ia[~clear], ib[~clear]
    pa, pb, na, nb = points[ia], points[ib], normals[ia], normals[ib]
    ha, hb, wa, wb = material[ia], material[ib], winner[ia], winner[ib]
    for _ in range(steps if len(ia) else 0):
        pm, nm = 0.5 * (pa + pb), na + nb
        nm = nm / np.linalg.norm(nm, axis=1, keepdims=True)
        hm, wm = evaluate(pm, nm)
        left = same_pass(swept, wa, wm)  # the apex lies between the midpoint and b
        pa, na, ha, wa = (np.where(left[:, None], pm, pa), np.where(left[:, None], nm, na), np.where(left, hm, ha),
                          np.where(left, wm, wa))
        pb, nb, hb, wb = (np.where(left[:, None], pb, pm), np.where(left[:, None], nb, nm), np.where(left, hb, hm),
                          np.where(left, wb, wm))
    higher = hb > ha
    crowded = np.zeros(len(edges), dtype=bool)
    crowded[edge[~clear]] = True
    return (np.vstack([apex[clear], np.where(higher[:, None], pb, pa)]),
            np.vstack([apex_normal[clear], np.where(higher[:, None], nb, na)]),
            np.concatenate([height[clear], np.maximum(ha, hb)]), np.concatenate([edge[clear], edge[~clear]]), crowded)


def face_grid(surface, levels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The barycentric grid (i, j, L - i - j) / L, all indices >= 0, on every face (L = levels (m,) ints),
    its points on vertices and edges shared between neighbouring faces made one: points (k, 3), their
    normals (k, 3) (interpolated from the vertex normals), the grid's triangles (t, 3) as point indices
    (L^2 per face: (i, j), (i + 1, j), (i, j + 1) and (i + 1, j), (i + 1, j + 1), (i, j + 1)) and the
    face of each (t,)."""
    points, normals, triangles, owner, offset = [], [], [], [], 0
    for level in np.unique(levels):
        level = int(level)
        faces = surface.faces[levels == level]
        grid = np.array([(i, j, level - i - j) for i in range(level + 1) for j in range(level + 1 - i)])
        index = {(int(i), int(j)): n for n, (i, j, _) in enumerate(grid)}
        local = [[index[(i, j)], index[(i + 1, j)], index[(i, j + 1)]] for i in range(level) for j in range(level - i)]
        local += [[index[(i + 1, j)], index[(i + 1, j + 1)], index[(i, j + 1)]]
                  for i in range(level - 1) for j in range(level - 1 - i)]
        local = np.array(local)
        weights = grid / level
        p = np.einsum("gc,mcd->mgd", weights, surface.vertices[faces]).reshape(-1, 3)
        n = np.einsum("gc,mcd->mgd", weights, surface.vertex_normals[faces]).reshape(-1, 3)
        owner.append(np.repeat(np.flatnonzero(levels == level), len(local)))
        triangles.append((local[None, :, :] + len(grid) * np.arange(len(faces))[:, None, None]).reshape(-1, 3) + offset)
        points.append(p)
        normals.append(n)
        offset += len(p)
    points, normals, triangles = np.vstack(points), np.vstack(normals), np.vstack(triangles)
    # points on shared edges and vertices come once per face: one copy each (1e-6 mm apart at most)
    key = np.round(points * 1e6).astype(np.int64)
    order = np.lexsort(key.T)
    fresh = np.ones(len(order), dtype=bool)
    fresh[1:] = (key[order[1:]] != key[order[:-1]]).any(axis=1)
    inverse = np.empty(len(order), dtype=np.int64)
    inverse[order] = np.cumsum(fresh) - 1
    first = order[fresh]
    n = normals[first]
    return points[first], n / np.linalg.norm(n, axis=1, keepdims=True), inverse[triangles], np.concatenate(owner)


def grid_edges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct edges (e, 2) of triangles (t, 3), smaller index first, without degenerate ones, and
    the triangle (e,) each comes from (the first)."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    source = np.tile(np.arange(len(triangles)), 3)
    good = edges[:, 0] != edges[:, 1]
    edges, source = edges[good], source[good]
    count = int(triangles.max()) + 1 if len(triangles) else 1
    first = np.unique(edges[:, 0] * count + edges[:, 1], return_index=True)[1]
    return edges[first], source[first]


def triangle_edge_index(triangles: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(t, 3) the row of `edges` (grid_edges) of each triangle's edges 01, 12, 20 (-1: degenerate)."""
    count = int(max(triangles.max(), edges.max())) + 1 if len(triangles) else 1
    keys = edges[:, 0] * count + edges[:, 1]
    out = np.full(triangles.shape, -1, dtype=np.int64)
    for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        a, b = np.minimum(triangles[:, i], triangles[:, j]), np.maximum(triangles[:, i], triangles[:, j])
        at = np.clip(np.searchsorted(keys, a * count + b), 0, max(len(keys) - 1, 0))
        out[:, k] = np.where((a != b) & (keys[at] == a * count + b), at, -1)
    return out


def lift_at(surface, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """chord_lift (k,) mm at points (k, 3) on (the planes of) the given faces (k,)."""
    corners = surface.vertices[surface.faces[faces]]
    e1, e2, d = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], points - corners[:, 0]
    a11, a12, a22 = (np.einsum("kd,kd->k", e1, e1), np.einsum("kd,kd->k", e1, e2), np.einsum("kd,kd->k", e2, e2))
    b1, b2 = np.einsum("kd,kd->k", d, e1), np.einsum("kd,kd->k", d, e2)
    det = np.maximum(a11 * a22 - a12 * a12, 1e-300)
    u, v = (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det
    bary = np.column_stack([1.0 - u - v, u, v])
    return chord_lift(corners, surface.vertex_normals[surface.faces[faces]], bary)


# Grid triangles whose corners three different passes win hold a junction of ridges (where the ridge of
# two passes meets a third: the isolines' corners at seams, the ends of passes); they are split this
# many times round it (junction_samples).
JUNCTION_ROUNDS = 8
# the children of a split triangle: corners 0, 1, 2 and the midpoints 3 (0 1), 4 (1 2), 5 (2 0)
CHILDREN = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]])
CHILD_EDGES = np.array([[0, 3], [3, 1], [1, 4], [4, 2], [2, 5], [5, 0], [3, 4], [4, 5], [5, 3]])
CHILD_EDGE_ROWS = np.array([[0, 8, 5], [1, 2, 6], [7, 3, 4], [6, 7, 8]])  # each child's edges in CHILD_EDGES


def junctions(swept: SweptPath, winners: np.ndarray) -> np.ndarray:
    """(t,) bool: triangles whose corner winners (t, 3) are three different passes (all cut)."""
    w0, w1, w2 = winners[:, 0], winners[:, 1], winners[:, 2]
    return ((winners >= 0).all(axis=1) & ~same_pass(swept, w0, w1) & ~same_pass(swept, w1, w2)
            & ~same_pass(swept, w2, w0))


def junction_samples(points: np.ndarray, normals: np.ndarray, material: np.ndarray, winner: np.ndarray,
                     triangles: np.ndarray, owner: np.ndarray, crowded: np.ndarray, evaluate, swept: SweptPath,
                     tool_radius_mm: float, cap_mm: float, tolerance_mm: float, rounds: int = JUNCTION_ROUNDS
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples round the junctions of ridges, where the material has its peaks (three passes leave the
    same): every grid triangle (triangles (t, 3) into points, normals (k, 3), material (k,), winner
    (k,)) won by three different passes is split into four, the new points simulated and the ridges on
    the children's edges bisected for (ridge_apexes); the children that still hold a junction are split
    again, `rounds` times, so the samples close in on the peak by 2^-rounds of the grid's spacing.
    owner (t,): the face of each triangle; crowded (t,) bool: triangles with an edge where a third pass
    cut lower than the apex of its end passes (ridge_apexes), split as well (a third pass's thin wedge
    may reach into a triangle between its corners). Returns the new points (j, 3), their material (j,)
    mm and their faces (j,)."""
    keep = junctions(swept, winner[triangles]) | crowded
    p, n, h, w = (points[triangles[keep]], normals[triangles[keep]], material[triangles[keep]],
                  winner[triangles[keep]])
    face = owner[keep]
    found_points, found_material, found_faces = [np.zeros((0, 3))], [np.zeros(0)], [np.zeros(0, dtype=np.int64)]
    for _ in range(rounds):
        if len(p) == 0:
            break
        mid_p = 0.5 * (p + p[:, [1, 2, 0]])  # (t, 3 midpoints, 3)
        mid_n = n + n[:, [1, 2, 0]]
        mid_n /= np.linalg.norm(mid_n, axis=2, keepdims=True)
        mid_h, mid_w = evaluate(mid_p.reshape(-1, 3), mid_n.reshape(-1, 3))
        p, n = np.concatenate([p, mid_p], axis=1), np.concatenate([n, mid_n], axis=1)  # (t, 6, 3)
        h, w = np.concatenate([h, mid_h.reshape(-1, 3)], axis=1), np.concatenate([w, mid_w.reshape(-1, 3)], axis=1)
        six = 6 * np.arange(len(p))
        edges = (CHILD_EDGES[None, :, :] + six[:, None, None]).reshape(-1, 2)
        apex, _, height, source, busy = ridge_apexes(p.reshape(-1, 3), n.reshape(-1, 3), h.reshape(-1),
                                                     w.reshape(-1), edges, evaluate, swept, tool_radius_mm, cap_mm,
                                                     tolerance_mm)
        busy = busy.reshape(-1, len(CHILD_EDGES))[:, CHILD_EDGE_ROWS].any(axis=2).reshape(-1)  # (4 t,)
        found_points += [mid_p.reshape(-1, 3), apex]
        found_material += [mid_h, height]
        found_faces += [np.repeat(face, 3), face[source // len(CHILD_EDGES)]]
        child = (CHILDREN[None, :, :] + six[:, None, None]).reshape(-1, 3)
        p, n, h, w = p.reshape(-1, 3)[child], n.reshape(-1, 3)[child], h.reshape(-1)[child], w.reshape(-1)[child]
        face = np.repeat(face, len(CHILDREN))
        keep = junctions(swept, w) | busy
        p, n, h, w, face = p[keep], n[keep], h[keep], w[keep], face[keep]
    return np.vstack(found_points), np.concatenate(found_material), np.concatenate(found_faces)


def statistic_levels(surface, interval: np.ndarray, level: int,
                     samples_per_interval: int = SAMPLES_PER_INTERVAL) -> np.ndarray:
    """(m,) ints: how many times each face's edges are subdivided for the cusp statistics: `level`, or
    more where its longest edge over samples_per_interval exceeds the path interval at its vertices
    (interval (n,) mm; the smallest of the three), at most MAX_FACE_LEVEL."""
    corners = surface.vertices[surface.faces]
    longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    local = np.maximum(interval[surface.faces].min(axis=1), 1e-9)
    return np.clip(np.ceil(samples_per_interval * longest / local), level, MAX_FACE_LEVEL).astype(np.int64)


def exact_ridge_samples(surface, plan: MillingPlan, tool_radius_mm: float, sample_mm: float, cap_mm: float,
                        interval: np.ndarray, level: int = 1, samples_per_interval: int = SAMPLES_PER_INTERVAL,
                        tolerance_mm: float = 2e-4, lift: bool = True) -> tuple[np.ndarray, np.ndarray, int]:
    """Samples of the material left by the ball swept continuously along the path, with the ridges between
    passes found exactly: the face grid (`face_grid` at `statistic_levels`), on every grid edge where
    the winning pass changes the apex of the V (`ridge_apexes`, to tolerance_mm along the edge), and the
    samples that close in on the peaks where three passes meet (`junction_samples`).

    lift: the samples and the contact points lie on the smooth surface through the vertices and their
    normals (chord_lift), so a mesh's facets do not add their sag (up to L^2 / 8R) to the cusps.
    Returns points (k, 3), material (k,) mm, of which the first g are the grid's (the rest the apexes),
    and g. The largest of them within a disc that crosses a ridge is the ridge's height there up to
    its variation along the ridge between grid edges, whatever the grid density across the passes.
    """
    swept = swept_path(plan.path, tool_radius_mm, sample_mm, surface if lift else None)
    k1_max = float(plan.curvature.k1.max())

    def evaluate(points, normals, below=None):
        return swept_cusp_at(points, normals, swept, tool_radius_mm, cap_mm, k1_max, below)

    points, normals, triangles, owner = face_grid(surface, statistic_levels(surface, interval, level,
                                                                            samples_per_interval))
    material, winner = evaluate(points, normals)
    edges, edge_triangle = grid_edges(triangles)
    apex, _, height, source, crowded = ridge_apexes(points, normals, material, winner, edges, evaluate, swept,
                                                    tool_radius_mm, cap_mm, tolerance_mm)
    rows = triangle_edge_index(triangles, edges)
    busy = (np.where(rows >= 0, crowded[np.maximum(rows, 0)], False)).any(axis=1)
    peak, peak_height, peak_face = junction_samples(points, normals, material, winner, triangles, owner, busy,
                                                    evaluate, swept, tool_radius_mm, cap_mm, tolerance_mm)
    point_face = np.empty(len(points), dtype=np.int64)
    point_face[triangles.reshape(-1)] = np.repeat(owner, 3)
    samples = np.vstack([points, apex, peak])
    left = np.concatenate([material, height, peak_height])
    if lift:
        # the material above the smooth surface: the same normal line, the surface lift higher up it
        faces = np.concatenate([point_face, owner[edge_triangle[source]], peak_face])
        left = np.maximum(left - lift_at(surface, faces, samples), 0.0)
    return samples, left, len(points)


def cusp_heights(surface, path: patterns.SurfacePath, tool_radius_mm: float, sample_mm: float,
                 cap_mm: float | None = None, curvature: CurvatureTensors | None = None) -> np.ndarray:
    """Material left (n,) mm at every vertex along its normal (see cusp_at); cap_mm defaults to r / 5."""
    curvature = curvature_tensors(surface) if curvature is None else curvature
    cap = 0.2 * tool_radius_mm if cap_mm is None else cap_mm
    return cusp_at(surface.vertices, surface.vertex_normals, path, tool_radius_mm, sample_mm, cap,
                   float(curvature.k1.max()))


def rim_band(metric: str, spacing: float, curvature: CurvatureTensors, tool_radius_mm: float,
             cusp_height_mm: float) -> float:
    """The boundary band (mm) left out of the cusp statistics and the hole search: one path interval, the
    spacing of an isotropic path, the largest Eq. 3.3 interval over the part for a cusp-adapted one."""
    if metric == "isotropic":
        return float(spacing)
    return float(cusp_interval(cusp_height_mm, tool_radius_mm, curvature.k2).max())


def interior_vertices(surface, band_mm: float) -> np.ndarray:
    """(n,) bool: vertices at least band_mm (Euclidean, to the nearest boundary vertex) from the boundary;
    all vertices of a closed surface."""
    if not surface.boundary_loops or band_mm <= 0:
        return np.ones(surface.n_vertices, dtype=bool)
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(surface.vertices[surface.boundary_vertices]).query(surface.vertices)
    return gap >= band_mm


def strip_maxima(distances: np.ndarray, levels: np.ndarray, cusp: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The largest cusp (k - 1,) between each pair of consecutive isolines levels[i], levels[i + 1]
    (vertices with levels[i] <= d < levels[i + 1] and mask), NaN for a strip without such vertices."""
    strip = np.searchsorted(levels, distances, side="right") - 1
    use = mask & (strip >= 0) & (strip < len(levels) - 1)
    out = np.full(max(len(levels) - 1, 0), -np.inf)
    np.maximum.at(out, strip[use], cusp[use])
    out[~np.isfinite(out)] = np.nan
    return out


def near_pairs(vertices: np.ndarray, radius_mm: np.ndarray, points: np.ndarray, chunk: int = 4000):
    """For blocks of at most `chunk` vertices (n, 3): yields (rows, i, j), the block's slice and the pairs
    (vertex rows.start + i, point j) of points (k, 3) within radius_mm[v] (n,) (Euclidean, <=) of vertex v;
    a point at distance 0 is left out (scipy's sparse distance matrix stores no zeros)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    for begin in range(0, len(vertices), chunk):
        rows = slice(begin, min(begin + chunk, len(vertices)))
        pairs = cKDTree(vertices[rows]).sparse_distance_matrix(tree, float(radius_mm[rows].max()),
                                                               output_type="ndarray")
        near = pairs["v"] <= radius_mm[rows][pairs["i"]]
        yield rows, pairs["i"][near], pairs["j"][near]


def local_maxima(surface, radius_mm: np.ndarray, points: np.ndarray, values: np.ndarray,
                 chunk: int = 4000) -> np.ndarray:
    """The largest of values (k,) at points (k, 3) within radius_mm[v] (Euclidean) of each vertex v,
    (n,), -inf where no point is that near. With the radius one local path interval, every disc crosses
    the ridge between two neighbouring passes, so with the cusp at dense points this is the cusp
    maximum between the segments next to v."""
    radius_mm = np.broadcast_to(np.asarray(radius_mm, dtype=np.float64), (surface.n_vertices,))
    out = np.full(surface.n_vertices, -np.inf)
    for rows, i, j in near_pairs(surface.vertices, radius_mm, points, chunk):
        part = np.full(rows.stop - rows.start, -np.inf)
        np.maximum.at(part, i, values[j])
        out[rows] = part
    return out


def statistic_samples(surface, interval: np.ndarray, level: int,
                      samples_per_interval: int = SAMPLES_PER_INTERVAL) -> tuple[np.ndarray, np.ndarray]:
    """Face samples (k, 3) and their normals (k, 3) for the cusp statistics: every face subdivided `level`
    times (`face_samples`), or more where its longest edge over SAMPLES_PER_INTERVAL exceeds the path
    interval at its vertices (interval (n,) mm; the smallest of the three), at most MAX_FACE_LEVEL times.

    A cusp ridge lies half an interval from the passes; samples farther apart than a fraction of the
    interval miss it. On a mesh with edges of about the interval or less this is `face_samples(surface,
    level)`; on a CAD mesh whose strips are 30 mm long against 3 mm passes, `level` = 4 put the samples
    7.5 mm apart and the maxima between segments read 0 where a sample fell under a pass.
    """
    levels = statistic_levels(surface, interval, level, samples_per_interval)
    points, normals = [], []
    for value in np.unique(levels):
        p, n = face_samples(surface, int(value), np.flatnonzero(levels == value))
        points.append(p)
        normals.append(n)
    return np.vstack(points), np.vstack(normals)


def ridge_samples(surface, plan: MillingPlan, cusp: np.ndarray, tool_radius_mm: float, cusp_height_mm: float,
                  sample_mm: float, cap_mm: float, level: int | None = None, exact: bool = False,
                  samples_per_interval: int = SAMPLES_PER_INTERVAL) -> tuple[np.ndarray, np.ndarray, int]:
    """The samples of the material left that the maxima between segments are taken from (see cusp_report):
    points (k, 3) and material (k,) mm at least one band (`rim_band`) from the boundary, and the number of
    ridge apexes among them (0 unless exact)."""
    band = rim_band(plan.metric, plan.spacing, plan.curvature, tool_radius_mm, cusp_height_mm)
    interval = np.minimum(plan.interval, band)
    level = (1 if exact else 4) if level is None else level
    n_apexes = 0
    if exact:
        points, dense, n_grid = exact_ridge_samples(surface, plan, tool_radius_mm, sample_mm, cap_mm, interval, level,
                                                    samples_per_interval)
        n_apexes = len(points) - n_grid
    else:
        points, normals = statistic_samples(surface, interval, level, samples_per_interval)
        dense = cusp_at(points, normals, plan.path, tool_radius_mm, sample_mm, cap_mm, float(plan.curvature.k1.max()))
        points = np.vstack([points, surface.vertices])
        dense = np.concatenate([dense, cusp])
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(surface.vertices[surface.boundary_vertices]).query(points) if surface.boundary_loops else (
        np.full(len(points), np.inf), None)
    keep = gap >= band
    return points[keep], dense[keep], n_apexes


def cusp_report(surface, plan: MillingPlan, cusp: np.ndarray, tool_radius_mm: float, cusp_height_mm: float,
                sample_mm: float, cap_mm: float, level: int | None = None, exact: bool = False,
                samples_per_interval: int = SAMPLES_PER_INTERVAL,
                samples: tuple[np.ndarray, np.ndarray, int] | None = None) -> tuple[dict, np.ndarray]:
    """Cusp statistics over the interior (away from a boundary band of one path interval: the spacing
    of an isotropic path, the largest Eq. 3.3 interval over the part for a cusp-adapted one).

    cusp (n,): the material left at the vertices. cusp_max/p95/mean_mm: over the interior vertices.
    ridge_*: the cusp maxima between neighbouring segments: `local_maxima` takes, for every vertex at
    least two intervals inside, the largest cusp of the interior samples within one local path interval
    (capped at the band); in mm and as fractions of h_0. exact: the samples of `exact_ridge_samples` (the
    ball swept continuously along the path, the face grid and the apexes of the ridges on its edges), so
    the maxima are the ridges' heights whatever the sampling (3-5x the time of the default); exact False
    (default): the ball samples' simulation at `statistic_samples` and the vertices (cusp), which reads the
    sharp ridges up to 44 % low with samples a quarter interval apart (the reproductions' bars were
    checked with it; the exact statistic shows them broken, see the README). Both sample the faces level times finer
    than the mesh (default: 1 exact, the mesh itself; 4 sampled), finer where the faces are long against
    the interval (samples_per_interval samples per interval). samples: `ridge_samples`' result when it
    was computed already (level, exact and samples_per_interval are then not used).
    strip_max_*: the range of the per-strip maxima (vertices between consecutive isolines).
    Returns (report, ridge (n,) mm, NaN outside the interior).
    """
    band = rim_band(plan.metric, plan.spacing, plan.curvature, tool_radius_mm, cusp_height_mm)
    inside = interior_vertices(surface, band)
    deep = interior_vertices(surface, 2.0 * band)
    if not deep.any():
        raise PathError(f"no vertex lies {2 * band:.3g} mm (two path intervals) inside the boundary: the part is "
                        "too small for the cusp statistics")
    if samples is None:
        samples = ridge_samples(surface, plan, cusp, tool_radius_mm, cusp_height_mm, sample_mm, cap_mm, level, exact,
                                samples_per_interval)
    points, dense, n_apexes = samples
    ridge = local_maxima(surface, np.minimum(plan.interval, band), points, dense)[deep]
    strips = strip_maxima(plan.distances, plan.levels, cusp, inside)
    strips = strips[np.isfinite(strips)]
    values = cusp[inside]
    h0 = float(cusp_height_mm)
    report = {
        "cusp_max_mm": float(values.max()), "cusp_p95_mm": float(np.percentile(values, 95)),
        "cusp_mean_mm": float(values.mean()),
        "ridge_min_mm": float(ridge.min()), "ridge_p5_mm": float(np.percentile(ridge, 5)),
        "ridge_p95_mm": float(np.percentile(ridge, 95)), "ridge_max_mm": float(ridge.max()),
        "strip_max_min_mm": float(strips.min()) if len(strips) else float("nan"),
        "strip_max_max_mm": float(strips.max()) if len(strips) else float("nan"),
        "ridge_fraction_in_0.7_1.1_h0": float(np.mean((ridge >= 0.7 * cusp_height_mm) & (ridge <= 1.1 * cusp_height_mm))),
        "band_mm": band, "n_interior_vertices": int(inside.sum()), "n_ridge_vertices": int(deep.sum()),
        "n_ridge_apexes": n_apexes,
    }
    report.update({f"{key[:-3]}_over_h0": value / h0 for key, value in list(report.items())
                   if key.startswith(("ridge_", "cusp_max")) and key.endswith("_mm")})
    ridge_map = np.full(surface.n_vertices, np.nan)
    ridge_map[deep] = ridge
    return report, ridge_map


__all__ = ["MillingPlan", "plan_milling_path", "cusp_interval", "cusp_adapted_metric", "isotropic_spacing",
           "check_tool_fits", "vertex_intervals", "MAX_INTERVAL_FACTOR", "path_samples", "cusp_heights", "cusp_at", "face_samples",
           "statistic_samples", "statistic_levels", "face_grid", "SweptPath", "swept_path", "swept_cusp_at", "same_pass",
           "ridge_apexes", "exact_ridge_samples", "SAME_PASS_PLACES", "PAIR_WINDOW", "grid_edges", "junctions",
           "junction_samples", "JUNCTION_ROUNDS", "chord_lift", "lift_at", "triangle_edge_index",
           "interior_vertices", "rim_band", "strip_maxima", "near_pairs", "local_maxima", "ridge_samples", "cusp_report"]
