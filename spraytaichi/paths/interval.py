"""Path interval adaptation by metric tensor fields (thesis Sec. 3.6.1 end, Eq. 3.10; Sec. 3.6.2, Eq. 3.11).

Both methods prescribe a path interval omega_v (mm) at every mesh vertex and let the isolines of an
anisotropic distance follow it: with the metric D_v = I / omega_v^2 (Eq. 3.10) a step of length l at v
has metric length l / omega_v, so isolines at iso-value increment 1 lie omega_v apart.

- From a cover (Sec. 3.6.1): a gun speed v_v per vertex and the cover's spray time density t_M,v give
  omega_v = 1 / (v_v t_M,v) (Eq. 3.9 solved for omega); the gun then runs at v along the isolines and
  lays the cover's time density. The speed field is a constant, or (`speed_field_from_limits`) the
  speeds that velocity adaptation would ask on a first isotropic path, clipped to the robot's range
  (a [min, max] and, per point, the robot's joint-speed limits along that path, `path_speed_limit`;
  the task computes them with robot.speed_limits, this module does not import robot/) and carried
  back to the vertices: where the robot can follow, the interval stays the isotropic one;
  where it cannot, the interval changes instead of the speed.
- Coating-error control (Sec. 3.6.2): omega_v <- omega_v * smooth(h_v / h_target,v) (Eq. 3.11), where
  h is a simulated or measured coating of the path built from the current omega, the update being
  extended into the boundary band (where the coating of an impact path is not meaningful) from the
  inside by a harmonic fill.

The distance is computed with D_v = (s / omega_v)^2 I for a reference interval s (mm) and the isolines
taken at increment s: these are exactly the isolines at increment 1 of Eq. 3.10 (all metric lengths
scale by s), but the existing path builders then keep working in mm - their edge passes beside the part
are copies of the first and last isolines moved by multiples of s, so s is taken as the mean interval on
the boundary (`rim_interval`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from ..errors import PathError
from ..geodesic.fields import GaussianSmoother
from .patterns import SurfacePath, contour_parallel, direction_parallel, distance_field, seed_sources
from .spray_path import SprayPath, VertexGuns, velocity_adapted_path

# Path points used for the inverse-distance weighting of a speed field onto a vertex.
SPEED_NEIGHBOURS = 8


def interval_from_speed(speed_mm_s: np.ndarray, time_density: np.ndarray) -> np.ndarray:
    """omega_v = 1 / (v_v t_M,v) (Eq. 3.9 resolved for omega): (n,) mm from speeds (n,) mm/s and spray
    time densities (n,) s/mm^2."""
    speed = np.asarray(speed_mm_s, dtype=np.float64)
    density = np.asarray(time_density, dtype=np.float64)
    if not (np.isfinite(speed).all() and (speed > 0).all()):
        raise PathError("the gun speed field must be positive and finite at every vertex")
    if not (np.isfinite(density).all() and (density > 0).all()):
        raise PathError("the cover's spray time density is not positive everywhere on the part")
    return 1.0 / (speed * density)


def default_speed(time_density: np.ndarray, spacing_mm: float, areas: np.ndarray) -> float:
    """The constant speed whose intervals 1 / (v t_M) have the area-weighted mean spacing_mm, mm/s."""
    return float(np.dot(areas, 1.0 / time_density) / areas.sum() / spacing_mm)


def speed_field_from_limits(path: SurfacePath, path_speed: np.ndarray, vertices: np.ndarray,
                            limits_mm_s: tuple[float, float], upper_mm_s: np.ndarray | None = None) -> np.ndarray:
    """Per-vertex speed (n,) mm/s from the speeds along a first path (end of Sec. 3.6.1).

    path_speed (k,) is clipped to [min, min(max, upper_mm_s)] of the range limits_mm_s = (min, max)
    (upper_mm_s (k,): per-point upper limits, e.g. the robot's joint-speed limits; where one lies below
    min, it wins: the robot cannot run faster) and carried to the vertices (n, 3) by inverse-distance
    weighting over the SPEED_NEIGHBOURS nearest points of the path that lie on the surface.
    """
    low, high = (float(value) for value in limits_mm_s)
    if not (0 < low <= high and np.isfinite(high)):
        raise PathError(f"the speed limits must be 0 < min <= max mm/s, got {list(limits_mm_s)}")
    upper = np.full(len(path), high)
    if upper_mm_s is not None:
        given = np.asarray(upper_mm_s, dtype=np.float64)
        if given.shape != (len(path),) or not (given > 0).all():
            raise PathError(f"the per-point speed limits must be (k,) = ({len(path)},) positive values, "
                            f"got shape {given.shape}")
        upper = np.minimum(upper, given)
    on = path.on_surface
    # np.minimum after np.maximum: an upper limit below min wins
    speed = np.minimum(np.maximum(np.asarray(path_speed, dtype=np.float64)[on], low), upper[on])
    points = path.points[on]
    k = min(SPEED_NEIGHBOURS, len(points))
    gap, near = cKDTree(points).query(vertices, k=k)
    gap, near = gap.reshape(len(vertices), k), near.reshape(len(vertices), k)
    weight = 1.0 / np.maximum(gap, 1e-9) ** 2
    return np.einsum("nk,nk->n", weight, speed[near]) / weight.sum(axis=1)


# Vertices per chunk of the envelope's ball queries (bounds the memory of large balls on fine meshes).
ENVELOPE_CHUNK = 2048


def ball_neighbours(tree: cKDTree, points: np.ndarray, radius_mm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The neighbours within radius_mm (Euclidean, a point itself included) of each of points (c, 3) among
    the tree's points, as CSR arrays: row starts (c + 1,), neighbour indices (m,) and distances (m,) mm."""
    lists = tree.query_ball_point(points, radius_mm)
    counts = np.fromiter((len(item) for item in lists), dtype=np.int64, count=len(points))
    starts = np.r_[0, np.cumsum(counts)]
    indices = np.concatenate([np.asarray(item, dtype=np.int64) for item in lists])
    rows = np.repeat(np.arange(len(points)), counts)
    gaps = np.linalg.norm(tree.data[indices] - points[rows], axis=1)
    return starts, indices, gaps


def speed_lower_envelope(vertices: np.ndarray, speed_mm_s: np.ndarray, radius_mm: float,
                         areas: np.ndarray | None = None) -> np.ndarray:
    """A smooth lower envelope (n,) mm/s of a speed field (n,) at the vertices (n, 3) mm: the minimum over
    each vertex's ball of radius_mm (an erosion), then the mean of those minima over the same ball,
    weighted by vertex area (areas (n,), or 1) and the kernel (1 - d / radius)^2.

    It never exceeds speed_mm_s: every ball around v holds only vertices whose own balls contain v, so
    each minimum averaged at v is at most speed(v) (a last np.minimum removes rounding). It equals
    speed_mm_s where the field is constant within 2 radius_mm, and it changes by at most about
    (max - min) / radius per mm, so the interval 1 / (v t_M) cannot jump where a limit does. Balls are
    Euclidean: across a narrow gap of a folded part they reach further than geodesic ones, which only
    lowers the envelope. The balls are queried ENVELOPE_CHUNK vertices at a time."""
    speed = np.asarray(speed_mm_s, dtype=np.float64)
    if not (np.isfinite(radius_mm) and radius_mm > 0):
        raise PathError(f"the speed envelope's radius must be a positive length in mm, got {radius_mm}")
    if speed.shape != (len(vertices),):
        raise PathError(f"the speed field must have one value per vertex ({len(vertices)}), got shape {speed.shape}")
    vertices = np.asarray(vertices, dtype=np.float64)
    weight_of = np.ones(len(vertices)) if areas is None else np.asarray(areas, dtype=np.float64)
    tree = cKDTree(vertices)
    chunks = [slice(start, start + ENVELOPE_CHUNK) for start in range(0, len(vertices), ENVELOPE_CHUNK)]
    eroded = np.empty(len(vertices))
    for chunk in chunks:
        starts, indices, _ = ball_neighbours(tree, vertices[chunk], radius_mm)
        eroded[chunk] = np.minimum.reduceat(speed[indices], starts[:-1])
    smooth = np.empty(len(vertices))
    for chunk in chunks:
        starts, indices, gaps = ball_neighbours(tree, vertices[chunk], radius_mm)
        weight = weight_of[indices] * (1.0 - gaps / radius_mm) ** 2
        smooth[chunk] = (np.add.reduceat(weight * eroded[indices], starts[:-1])
                         / np.add.reduceat(weight, starts[:-1]))
    return np.minimum(smooth, speed)


def carry_to_vertices(path: SurfacePath, values: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Values (k,) at the path points carried to the vertices (n, 3) by inverse-distance weighting over the
    SPEED_NEIGHBOURS nearest points of the path that lie on the surface, as speed_field_from_limits does."""
    on = path.on_surface
    points = path.points[on]
    k = min(SPEED_NEIGHBOURS, len(points))
    gap, near = cKDTree(points).query(vertices, k=k)
    gap, near = gap.reshape(len(vertices), k), near.reshape(len(vertices), k)
    weight = 1.0 / np.maximum(gap, 1e-9) ** 2
    return np.einsum("nk,nk->n", weight, np.asarray(values, dtype=np.float64)[on][near]) / weight.sum(axis=1)


def limit_envelope(path: SurfacePath, upper_mm_s: np.ndarray, surface, high_mm_s: float,
                   radius_mm: float) -> np.ndarray:
    """The robot's per-point limits upper_mm_s (k,) along path (capped at the range's max high_mm_s)
    carried to the vertices and replaced by their smooth lower envelope over radius_mm (n,) mm/s."""
    limit = np.minimum(np.asarray(upper_mm_s, dtype=np.float64), float(high_mm_s))
    return speed_lower_envelope(surface.vertices, carry_to_vertices(path, limit, surface.vertices), radius_mm,
                                surface.vertex_areas)


def enveloped_speed_field(path: SurfacePath, path_speed: np.ndarray, surface, limits_mm_s: tuple[float, float],
                          upper_mm_s: np.ndarray, radius_mm: float) -> np.ndarray:
    """speed_field_from_limits with a smooth robot limit: the range-clipped speeds path_speed (k,) carried
    to the vertices, then the minimum with limit_envelope of the per-point limits upper_mm_s (k,) (n,) mm/s.
    Both are smooth, so their minimum has kinks but no jumps (clipping first and carrying after keeps the
    limit's jumps in the field)."""
    wanted = speed_field_from_limits(path, path_speed, surface.vertices, limits_mm_s)
    return np.minimum(wanted, limit_envelope(path, upper_mm_s, surface, limits_mm_s[1], radius_mm))


def gun_arc_length(spray: SprayPath) -> np.ndarray:
    """The gun's arc length (k,) mm at each point of a SprayPath (as spray_tool_path measures it)."""
    step = np.linalg.norm(np.diff(spray.gun_position, axis=0), axis=1)
    return np.r_[0.0, np.cumsum(step)]


def path_speed_limit(path: SurfacePath, spray: SprayPath, pose_arc_mm: np.ndarray,
                     pose_limit_mm_s: np.ndarray) -> np.ndarray:
    """Gun speed limits known at tool-path poses (arc lengths pose_arc_mm (m,) mm along the gun path,
    limits pose_limit_mm_s (m,) mm/s) as limits (k,) on the speed field at the points of the surface
    path `path` run as `spray` (same points).

    The speed field is the speed of the surface point times the spray weight (speed_field_path divides
    by it), while the robot limits the gun's own speed: a surface point moving l while the gun moves g
    (stand-off over a curved part) lets the field go l / g times the gun's limit. The ratio is taken per
    point as the mean over its moves that move the gun; the limit is interpolated by gun arc length.
    """
    arc = gun_arc_length(spray)
    gun_limit = np.interp(arc, np.asarray(pose_arc_mm, float), np.asarray(pose_limit_mm_s, float))
    surface_step = np.linalg.norm(np.diff(spray.points, axis=0), axis=1)
    gun_step = np.diff(arc)
    moves = gun_step > 1e-9
    ratio = np.where(moves, surface_step / np.where(moves, gun_step, 1.0), 0.0)
    total = np.r_[ratio, 0.0] + np.r_[0.0, ratio]
    count = np.r_[moves, False].astype(float) + np.r_[False, moves].astype(float)
    per_point = np.where(count > 0, total / np.maximum(count, 1.0), 1.0)
    # a point whose gun moves but whose surface point stands (a turn at an overrun's end) is not limited
    per_point = np.where(per_point > 0, per_point, 1.0)
    return gun_limit * per_point * path.spray_weight


def interval_metric(interval_mm: np.ndarray, reference_mm: float) -> np.ndarray:
    """The metric (n, 3, 3) (reference / omega_v)^2 I: Eq. 3.10 scaled by reference^2 (module docstring)."""
    omega = np.asarray(interval_mm, dtype=np.float64)
    if not (np.isfinite(omega).all() and (omega > 0).all()):
        bad = int(np.flatnonzero(~(np.isfinite(omega) & (omega > 0)))[0])
        raise PathError(f"the path interval must be positive and finite at every vertex; vertex {bad} has {omega[bad]}")
    return ((reference_mm / omega) ** 2)[:, None, None] * np.eye(3)[None]


def rim_interval(surface, interval_mm: np.ndarray) -> float:
    """The mean interval (mm) over the boundary vertices (over all vertices of a closed surface): the
    reference interval whose multiples place the edge passes beside the part where they belong."""
    interval_mm = np.asarray(interval_mm, dtype=np.float64)
    rim = surface.boundary_vertices
    return float(interval_mm[rim].mean() if rim.any() else interval_mm.mean())


def interval_path(surface, interval_mm: np.ndarray, reference_mm: float, *, pattern: str = "direction_parallel",
                  seed="boundary_lower", spiral: bool = False, first_offset: float = 0.5, edge_passes: int = 0,
                  smoothing_radius_mm: float | None = None) -> SurfacePath:
    """Isolines whose interval follows interval_mm (n,) at the vertices: isolines at increment
    reference_mm of the distance under interval_metric (the path builders of `patterns`, same keys)."""
    metric = interval_metric(interval_mm, reference_mm)
    if pattern == "direction_parallel":
        return direction_parallel(surface, seed, reference_mm, first_offset=first_offset, edge_passes=edge_passes,
                                  metric=metric, smoothing_radius_mm=smoothing_radius_mm)
    if pattern == "contour_parallel":
        return contour_parallel(surface, reference_mm, spiral=spiral, first_offset=first_offset,
                                edge_passes=edge_passes, metric=metric, smoothing_radius_mm=smoothing_radius_mm)
    raise PathError(f"unknown pattern {pattern!r}: use direction_parallel or contour_parallel")


def at_path(path: SurfacePath, faces: np.ndarray, values: np.ndarray) -> np.ndarray:
    """A vertex field (n,) interpolated barycentrically onto the path points (k,) (points off the surface
    take the value at the surface point they continue)."""
    return np.einsum("kc,kc->k", path.bary, np.asarray(values)[faces[path.face]])


def speed_field_path(path: SurfacePath, surface, vertex_guns: VertexGuns, speed_mm_s: np.ndarray,
                     cover=None) -> SprayPath:
    """The gun of the cover (poses, t_M interpolated as in velocity adaptation) run at the speed field
    speed_mm_s (n,) interpolated onto the path (divided by the path's spray weight)."""
    spray = velocity_adapted_path(path, surface, vertex_guns, cover)
    speed = at_path(path, surface.faces, speed_mm_s) / path.spray_weight
    spray.speed = speed
    spray.time_density = 1.0 / (speed * path.interval)
    return spray


def distance_to_boundary(surface) -> np.ndarray:
    """Geodesic distance (n,) mm of every vertex to the boundary (inf everywhere on a closed surface)."""
    if not surface.boundary_loops:
        return np.full(surface.n_vertices, np.inf)
    return distance_field(surface, seed_sources(surface, "boundary"))


def harmonic_fill(surface, values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """values (n,) kept where known (n,) bool and extended harmonically to the other vertices (cotangent
    Laplacian, natural boundary condition at the rim: the fill runs on along the boundary's normal).
    Vertices of a mesh component without any known vertex get the mean of the known values."""
    values = np.asarray(values, dtype=np.float64).copy()
    if known.all():
        return values
    if not known.any():
        raise PathError("no vertex lies inside the boundary band: make band_mm smaller")
    faces = surface.faces
    pairs = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    adjacency = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(values), len(values)))
    _, component = csgraph.connected_components(adjacency, directed=False)
    has_known = np.zeros(component.max() + 1, dtype=bool)
    has_known[component[known]] = True
    lonely = ~has_known[component]
    values[lonely] = values[known].mean()
    free = np.flatnonzero(~known & ~lonely)
    if len(free):
        fixed = np.flatnonzero(known | lonely)
        laplacian = surface.laplacian.tocsr()
        rows = laplacian[free]
        values[free] = spla.spsolve(rows[:, free].tocsc(), -(rows[:, fixed] @ values[fixed]))
    return values


def interval_update(interval_mm: np.ndarray, heights: np.ndarray, target: np.ndarray, inside: np.ndarray, surface,
                    smoother: GaussianSmoother | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 3.11: omega_v * bar(h_v / h_target,v), the ratio taken on the vertices `inside` (n,) bool and
    filled into the band from there (harmonic_fill), then smoothed by the geodesic Gaussian convolution
    when a smoother is given. Returns the new interval (n,) mm and the factor (n,) applied."""
    heights = np.asarray(heights, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if not (target > 0).all():
        raise PathError("the coating-error update needs a positive target thickness at every vertex")
    if not (np.isfinite(heights).all() and (heights[inside] > 0).all()):
        bad = int(np.flatnonzero(~np.isfinite(heights) | (inside & ~(heights > 0)))[0])
        raise PathError(f"the coating at vertex {bad} is {heights[bad]}: the update needs a positive coating "
                        "inside the boundary band (is the whole part sprayed?)")
    ratio = np.where(inside, heights / target, 1.0)
    factor = harmonic_fill(surface, ratio, inside)
    if smoother is not None:
        factor = smoother.apply(factor)
    return np.asarray(interval_mm, dtype=np.float64) * factor, factor
