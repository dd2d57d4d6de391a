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
    last loops that leave a hole (spraytaichi.paths.milling_centres), after the seam passes.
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


def plan_milling_path(surface, *, tool_radius_mm: float, cusp_height_mm: float, metric: str = "cusp_adapted",
                      pattern: str = "direction_parallel", seed="boundary_lower", spiral: bool = False,
                      spacing_mm: float | None = None, first_offset: float = 0.5,
                      curvature: CurvatureTensors | None = None, distances: np.ndarray | None = None,
                      seam_passes: bool = True, centre_passes: bool = True,
                      sample_mm: float = 0.5) -> MillingPlan:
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


def local_maxima(surface, radius_mm: np.ndarray, points: np.ndarray, values: np.ndarray,
                 chunk: int = 4000) -> np.ndarray:
    """The largest of values (k,) at points (k, 3) within radius_mm[v] (Euclidean) of each vertex v,
    (n,), -inf where no point is that near. With the radius one local path interval, every disc crosses
    the ridge between two neighbouring passes, so with the cusp at dense points this is the cusp
    maximum between the segments next to v."""
    from scipy.spatial import cKDTree

    radius_mm = np.broadcast_to(np.asarray(radius_mm, dtype=np.float64), (surface.n_vertices,))
    tree = cKDTree(points)
    out = np.full(surface.n_vertices, -np.inf)
    for begin in range(0, surface.n_vertices, chunk):
        rows = slice(begin, min(begin + chunk, surface.n_vertices))
        pairs = cKDTree(surface.vertices[rows]).sparse_distance_matrix(tree, float(radius_mm[rows].max()),
                                                                       output_type="ndarray")
        i, j = pairs["i"], pairs["j"]
        near = pairs["v"] <= radius_mm[rows][i]
        part = np.full(rows.stop - rows.start, -np.inf)
        np.maximum.at(part, i[near], values[j[near]])
        out[rows] = part
    return out


def statistic_samples(surface, interval: np.ndarray, level: int) -> tuple[np.ndarray, np.ndarray]:
    """Face samples (k, 3) and their normals (k, 3) for the cusp statistics: every face subdivided `level`
    times (`face_samples`), or more where its longest edge over SAMPLES_PER_INTERVAL exceeds the path
    interval at its vertices (interval (n,) mm; the smallest of the three), at most MAX_FACE_LEVEL times.

    A cusp ridge lies half an interval from the passes; samples farther apart than a fraction of the
    interval miss it. On a mesh with edges of about the interval or less this is `face_samples(surface,
    level)`; on a CAD mesh whose strips are 30 mm long against 3 mm passes, `level` = 4 put the samples
    7.5 mm apart and the maxima between segments read 0 where a sample fell under a pass.
    """
    corners = surface.vertices[surface.faces]
    longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    local = np.maximum(interval[surface.faces].min(axis=1), 1e-9)
    levels = np.clip(np.ceil(SAMPLES_PER_INTERVAL * longest / local), level, MAX_FACE_LEVEL).astype(np.int64)
    points, normals = [], []
    for value in np.unique(levels):
        p, n = face_samples(surface, int(value), np.flatnonzero(levels == value))
        points.append(p)
        normals.append(n)
    return np.vstack(points), np.vstack(normals)


def cusp_report(surface, plan: MillingPlan, cusp: np.ndarray, tool_radius_mm: float, cusp_height_mm: float,
                sample_mm: float, cap_mm: float, level: int = 4) -> tuple[dict, np.ndarray]:
    """Cusp statistics over the interior (away from a boundary band of one path interval: the spacing
    of an isotropic path, the largest Eq. 3.3 interval over the part for a cusp-adapted one).

    cusp (n,): the material left at the vertices. cusp_max/p95/mean_mm: over the interior vertices.
    ridge_*: the cusp maxima between neighbouring segments: the milling simulation is rerun at
    `statistic_samples` (level times finer than the mesh, finer where the faces are long) and `local_maxima` takes, for every vertex at
    least two intervals inside, the largest cusp of the interior samples and vertices within one local
    path interval (capped at the band); in mm and as fractions of h_0. strip_max_*: the range of the per-strip maxima
    (vertices between consecutive isolines). Returns (report, ridge (n,) mm, NaN outside the interior).
    """
    band = rim_band(plan.metric, plan.spacing, plan.curvature, tool_radius_mm, cusp_height_mm)
    inside = interior_vertices(surface, band)
    deep = interior_vertices(surface, 2.0 * band)
    if not deep.any():
        raise PathError(f"no vertex lies {2 * band:.3g} mm (two path intervals) inside the boundary: the part is "
                        "too small for the cusp statistics")
    points, normals = statistic_samples(surface, np.minimum(plan.interval, band), level)
    dense = cusp_at(points, normals, plan.path, tool_radius_mm, sample_mm, cap_mm, float(plan.curvature.k1.max()))
    points = np.vstack([points, surface.vertices])
    dense = np.concatenate([dense, cusp])
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(surface.vertices[surface.boundary_vertices]).query(points) if surface.boundary_loops else (
        np.full(len(points), np.inf), None)
    keep = gap >= band
    ridge = local_maxima(surface, np.minimum(plan.interval, band), points[keep], dense[keep])[deep]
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
    }
    report.update({f"{key[:-3]}_over_h0": value / h0 for key, value in list(report.items())
                   if key.startswith(("ridge_", "cusp_max")) and key.endswith("_mm")})
    ridge_map = np.full(surface.n_vertices, np.nan)
    ridge_map[deep] = ridge
    return report, ridge_map


__all__ = ["MillingPlan", "plan_milling_path", "cusp_interval", "cusp_adapted_metric", "isotropic_spacing",
           "check_tool_fits", "vertex_intervals", "MAX_INTERVAL_FACTOR", "path_samples", "cusp_heights", "cusp_at", "face_samples",
           "statistic_samples",
           "interior_vertices", "rim_band", "strip_maxima", "local_maxima", "cusp_report"]
