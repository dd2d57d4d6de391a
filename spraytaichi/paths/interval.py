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
  where it cannot, the interval changes instead of the speed. With `density_radius_mm` the intervals are
  then corrected where the piecewise linear isolines lay less or more path per area than asked (the V
  corners on a ridge of the distance; `laid_density_ratio`, `interval_distance`).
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
from ..geodesic.fields import GaussianSmoother, face_gradients
from .patterns import SurfacePath, contour_parallel, direction_parallel, distance_field, iso_levels, seed_sources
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


# Rounds of the coarea correction of interval_path (see laid_density_ratio, interval_distance): on the bowl
# seeded at its lower arc one round takes the inside rmse from 0.63 to 0.25 %, two to 0.15 %, three to 0.12 %.
DENSITY_ROUNDS = 2


def laid_density_ratio(surface, dist: np.ndarray, interval_mm: np.ndarray, reference_mm: float,
                       radius_mm: float, levels: np.ndarray | None = None) -> np.ndarray:
    """(n,) the path length per area that isolines of dist (n,) at increment reference_mm lay, over the
    length per area the intervals interval_mm (n,) ask (1 / omega), smoothed by the geodesic Gaussian of
    radius_mm (`GaussianSmoother`, sigma = radius / 2).

    By the coarea formula the isolines of a piecewise linear field at increment s have, averaged over
    where the levels fall, the length |grad d_f| / s per area of face f. Where the field has a ridge (the
    fronts from two parts of the seed meet and the isolines have V corners) the face across it averages
    the two sides' gradients, |grad d_f| is short, and its isolines, straight through the face, cut the
    corners: that face gets less path than its interval asks. On the bowl seeded at its lower arc the
    smoothed ratio of the plain isolines correlates 0.91 with the constant path's coating error inside
    (slope 0.93), -2 % along the ridge. Per face the ratio is |grad d_f| omega_f / s (omega_f the mean of
    its corners'), carried to the vertices as the area-weighted mean over their faces.

    levels (q,): the iso-values of the path. A face wholly below the first or above the last gets ratio 1:
    no level falls there (the seed's own faces, where a seed inside the part folds the distance into a
    valley and |grad d_f| reads near 0, lie between the first lines on its two sides, which cover them)."""
    vertices, faces = surface.vertices, surface.faces
    norm = np.linalg.norm(face_gradients(vertices, faces, dist), axis=1)
    omega = np.asarray(interval_mm, dtype=np.float64)[faces].mean(axis=1)
    ratio = norm * omega / float(reference_mm)
    if levels is not None and len(levels):
        values = dist[faces]
        ratio = np.where((values.max(axis=1) < levels[0]) | (values.min(axis=1) > levels[-1]), 1.0, ratio)
    area = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                                         vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1)
    total = np.zeros(len(vertices))
    weight = np.zeros(len(vertices))
    for corner in range(3):
        np.add.at(total, faces[:, corner], area * ratio)
        np.add.at(weight, faces[:, corner], area)
    per_vertex = total / np.maximum(weight, 1e-300)
    return GaussianSmoother(vertices, faces, radius_mm, surface.vertex_areas).apply(per_vertex)


def interval_distance(surface, interval_mm: np.ndarray, reference_mm: float, *, pattern: str, seed,
                      first_offset: float = 0.5, smoothing_radius_mm: float | None = None,
                      density_radius_mm: float | None = None):
    """The distance (n,) whose isolines at increment reference_mm follow interval_mm (n,) and the intervals
    (n,) it was solved with: interval_mm itself, or with density_radius_mm given, interval_mm times the
    laid density ratio of the isolines (`laid_density_ratio`, smoothed over density_radius_mm) for
    DENSITY_ROUNDS rounds: where the isolines lay less path than asked (a ridge of the distance), the
    interval shrinks by that share and the lines come closer; where they lay more, it grows."""
    sources = seed_sources(surface, "boundary" if pattern == "contour_parallel" else seed)
    interval = np.asarray(interval_mm, dtype=np.float64)
    dist = distance_field(surface, sources, metric=interval_metric(interval, reference_mm),
                          smoothing_radius_mm=smoothing_radius_mm)
    if density_radius_mm is None:
        return dist, interval
    asked = interval
    for _ in range(DENSITY_ROUNDS):
        # the lines laid by the last field against those first asked for: a ratio of one is a fixed point
        levels = iso_levels(dist, reference_mm, first_offset)
        interval = interval * laid_density_ratio(surface, dist, asked, reference_mm, density_radius_mm, levels)
        dist = distance_field(surface, sources, metric=interval_metric(interval, reference_mm),
                              smoothing_radius_mm=smoothing_radius_mm)
    return dist, interval


def interval_path(surface, interval_mm: np.ndarray, reference_mm: float, *, pattern: str = "direction_parallel",
                  seed="boundary_lower", spiral: bool = False, first_offset: float = 0.5, edge_passes: int = 0,
                  smoothing_radius_mm: float | None = None, density_radius_mm: float | None = None) -> SurfacePath:
    """Isolines whose interval follows interval_mm (n,) at the vertices: isolines at increment
    reference_mm of the distance under interval_metric (the path builders of `patterns`, same keys);
    density_radius_mm: correct the intervals by the path the isolines lay (`interval_distance`)."""
    if pattern not in ("direction_parallel", "contour_parallel"):
        raise PathError(f"unknown pattern {pattern!r}: use direction_parallel or contour_parallel")
    dist, _ = interval_distance(surface, interval_mm, reference_mm, pattern=pattern, seed=seed,
                                first_offset=first_offset, smoothing_radius_mm=smoothing_radius_mm,
                                density_radius_mm=density_radius_mm)
    if pattern == "direction_parallel":
        return direction_parallel(surface, seed, reference_mm, first_offset=first_offset, edge_passes=edge_passes,
                                  distances=dist)
    return contour_parallel(surface, reference_mm, spiral=spiral, first_offset=first_offset,
                            edge_passes=edge_passes, distances=dist)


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


def impact_runs(impact_move: np.ndarray) -> list[np.ndarray]:
    """The point indices of each maximal run of consecutive impact moves (impact_move (k - 1,) bool): a
    run of m moves holds m + 1 consecutive points."""
    moves = np.flatnonzero(impact_move)
    if len(moves) == 0:
        return []
    breaks = np.flatnonzero(np.diff(moves) > 1) + 1
    return [np.arange(run[0], run[-1] + 2) for run in np.split(moves, breaks)]


def hold_windows(arc_mm: np.ndarray, over: np.ndarray, free: np.ndarray, reach_mm: float):
    """The small problems of held_speeds on one run (arc lengths arc_mm (m,) mm of its points): the points
    free (m,) bool within reach_mm of a point over the limit (over (m,) bool) may change, grouped where
    groups lie more than 2 reach_mm apart (their footprints do not meet); yields (rows, variables) as index
    arrays into the run: the points whose smoothed dwell a group changes, and the group."""
    hot = arc_mm[over]
    near = np.abs(arc_mm[:, None] - hot[None, :]).min(axis=1) <= reach_mm
    candidates = np.flatnonzero(near & free)
    if len(candidates) == 0:
        return
    splits = np.flatnonzero(np.diff(arc_mm[candidates]) > 2.0 * reach_mm) + 1
    for group in np.split(candidates, splits):
        low, high = arc_mm[group[0]] - reach_mm, arc_mm[group[-1]] + reach_mm
        yield np.flatnonzero((arc_mm >= low) & (arc_mm <= high)), group


def footprint_slice(gun, standoff_mm: float, offset_mm: np.ndarray) -> np.ndarray:
    """The gun's footprint on a plane standoff_mm away, normal to its axis, along a line through its centre
    (offset_mm (...) mm): Theta(theta) cos^3(theta) / d^2 per mm^2 up to a constant, 0 beyond the cone."""
    theta = np.arctan(np.abs(np.asarray(offset_mm, dtype=np.float64)) / standoff_mm)
    return gun.profile_shape(theta) * np.cos(theta) ** 3


# Weights of the two regularising terms of held_speeds, relative to a row of the footprint-smoothed dwell
# (whose kernel peaks at 1): the change of slowness itself (keeps it near the plan where the footprint
# cannot tell changes apart) and its differences between neighbouring points (keeps the speed smooth).
# On the CAD panel (docs/robot_chain.md) a smoothing weight of 0.5 spread the speed-up too far (held inside
# max 2.6 % against 1.7 % at 0.1); without it neighbouring speeds differ by up to 3.2x.
HOLD_REGULARISATION = 0.05
HOLD_SMOOTHING = 0.1
# Gauss-Newton steps of held_speeds (the time of a piece is homogeneous of degree 1 in its ends'
# slownesses, so each linearisation is exact at the point it is taken and a few steps converge).
HOLD_STEPS = 4


def piece_time_weights(q_a: np.ndarray, q_b: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weights (w_a, w_b) (g,) with w_a q_a + w_b q_b the time per mm of a gun piece at parameter s (g,)
    along a move whose ends have slownesses q_a, q_b (g,) s/mm, the speed interpolated linearly between
    them as path_guns does: 1 / ((1 - s) / q_a + s / q_b) = q_a q_b / ((1 - s) q_b + s q_a). The weights
    are its partial derivatives, so the sum is exact at (q_a, q_b) (Euler's theorem). A piece between two
    points that do not spray (q = 0: a rim-blend weight of 0 makes their speed infinite) takes no time."""
    denominator = ((1.0 - s) * q_b + s * q_a) ** 2
    safe = np.where(denominator > 0, denominator, 1.0)
    return (np.where(denominator > 0, (1.0 - s) * q_b**2 / safe, 0.0),
            np.where(denominator > 0, s * q_a**2 / safe, 0.0))


def held_speeds(spray: SprayPath, spray_weight: np.ndarray, upper_mm_s: np.ndarray, gun, standoff_mm: float,
                high_mm_s: float, sample_mm: float = 1.0) -> np.ndarray:
    """Speeds (k,) mm/s of spray (k points) that the robot can hold and that lay the planned coating.

    Where the planned speed (field units: speed times spray_weight (k,)) exceeds the robot's limit upper_mm_s
    (k,) measured along this very path, the robot must slow down and the gun dwells longer than planned
    (the coating there grows by the time lost). The limit is a property of the path's geometry, not of
    its time law, so the speeds can change without moving the limits. Near each point over its limit
    (within a footprint radius along the run of impact moves, `hold_windows`) the slownesses q = 1 / v
    (s per mm of surface) are chosen by bounded least squares so that the gun's time along the run, in the
    pieces of sample_mm path_guns simulates (piece_time_weights), smoothed by the gun's footprint
    (footprint_slice at the stand-off), stays the planned one, with v at most the limit (and at most
    high_mm_s, unless the plan was faster already): the robot takes back the time it loses at a limit by
    moving a little faster beside it. Elsewhere the speeds stay the planned ones."""
    planned = np.asarray(spray.speed, dtype=np.float64)
    weight = np.asarray(spray_weight, dtype=np.float64)
    upper = np.asarray(upper_mm_s, dtype=np.float64)
    if upper.shape != planned.shape or not (upper > 0).all():
        raise PathError(f"the held speeds need one positive limit per path point ({len(planned)}), "
                        f"got shape {upper.shape}")
    sprays = weight > 0
    field_max = np.minimum(upper, np.maximum(float(high_mm_s), np.where(sprays, planned, 0.0) * weight))
    fastest = np.where(sprays, field_max / np.where(sprays, weight, 1.0), np.inf)
    over = sprays & (planned > fastest * (1.0 + 1e-12))
    held = planned.copy()
    reach = standoff_mm * np.tan(gun.opening_angle)
    step = np.linalg.norm(np.diff(spray.points, axis=0), axis=1)
    for run in impact_runs(spray.impact_move):
        if not over[run].any():
            continue
        arc = np.r_[0.0, np.cumsum(step[run[:-1]])]
        for rows, variables in hold_windows(arc, over[run], sprays[run], reach):
            held[run] = hold_window(arc, rows, variables, held[run], fastest[run], gun, standoff_mm, reach,
                                    sample_mm)
    return held


def bounded_least_squares(matrix: np.ndarray, rhs: np.ndarray, lower: np.ndarray, max_steps: int = 100) -> np.ndarray:
    """argmin ||matrix x - rhs|| over x >= lower (matrix (r, n) of full column rank, rhs (r,), lower (n,)) by
    an active set on the normal equations (the problems of held_speeds are small; one solve per step is
    cheaper here than the SVDs of scipy's bvls)."""
    hessian, gradient = matrix.T @ matrix, matrix.T @ rhs
    tolerance = 1e-12 * max(float(np.abs(gradient).max()), 1e-300)
    active = lower > 0  # where the bound forces a change: the robot must slow down there
    x = np.maximum(np.zeros(len(lower)), lower)
    for _ in range(max_steps):
        free = ~active
        x[active] = lower[active]
        if free.any():
            x[free] = np.linalg.solve(hessian[np.ix_(free, free)],
                                      gradient[free] - hessian[np.ix_(free, active)] @ x[active])
        below = free & (x < lower)
        if below.any():
            active |= below
            continue
        multiplier = hessian @ x - gradient
        release = active & (multiplier < -tolerance)
        if not release.any():
            break
        active[np.flatnonzero(release)[np.argmin(multiplier[release])]] = False
    return np.maximum(x, lower)


def hold_window(arc_mm: np.ndarray, rows: np.ndarray, variables: np.ndarray, speed: np.ndarray, fastest: np.ndarray,
                gun, standoff_mm: float, reach_mm: float, sample_mm: float) -> np.ndarray:
    """One problem of held_speeds on a run (arc lengths arc_mm (m,), speeds (m,) and their upper bounds
    fastest (m,) mm/s): the run's speeds with those at `variables` re-chosen so that the footprint-smoothed
    gun time at the points `rows` stays that of `speed`."""
    low, high = arc_mm[rows[0]] - reach_mm, arc_mm[rows[-1]] + reach_mm
    moves = np.flatnonzero((arc_mm[1:] >= low) & (arc_mm[:-1] <= high))
    length = arc_mm[moves + 1] - arc_mm[moves]
    pieces = np.maximum(np.ceil(length / sample_mm).astype(np.int64), 1)
    move = np.repeat(np.arange(len(moves)), pieces)
    s = (np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces) + 0.5) / pieces[move]
    a, b = moves[move], moves[move] + 1
    piece_mm = (length / pieces)[move]
    position = arc_mm[a] + s * length[move]
    kernel = footprint_slice(gun, standoff_mm, arc_mm[rows][:, None] - position[None, :])
    kernel /= footprint_slice(gun, standoff_mm, 0.0)
    window = np.unique(np.r_[a, b])
    column = np.searchsorted(window, np.arange(len(arc_mm)))
    free = np.isin(window, variables)
    q = 1.0 / speed
    planned_q = q.copy()
    w_a, w_b = piece_time_weights(q[a], q[b], s)
    goal = kernel @ (piece_mm * (w_a * q[a] + w_b * q[b]))
    typical = float(np.median(piece_mm * pieces[move]))
    n_free = int(free.sum())
    difference = (np.eye(n_free, k=1) - np.eye(n_free))[:-1]
    regular = np.vstack([HOLD_REGULARISATION * np.eye(n_free), HOLD_SMOOTHING * difference]) * typical
    lowest = 1.0 / fastest[window[free]]
    for _ in range(HOLD_STEPS):
        w_a, w_b = piece_time_weights(q[a], q[b], s)
        piece = np.arange(len(position))
        times = sp.csr_matrix((np.r_[piece_mm * w_a, piece_mm * w_b], (np.r_[piece, piece], np.r_[column[a], column[b]])),
                              shape=(len(position), len(window)))
        system = np.asarray((times.T @ kernel.T).T)
        base = planned_q[window]
        residual = goal - system[:, ~free] @ base[~free] - system[:, free] @ base[free]
        matrix = np.vstack([system[:, free], regular])
        change = bounded_least_squares(matrix, np.r_[residual, np.zeros(len(regular))], lowest - base[free])
        q[window[free]] = np.maximum(base[free] + change, lowest)
    return np.where(q > 0, 1.0 / np.where(q > 0, q, 1.0), np.inf)


def capped_speeds(spray: SprayPath, spray_weight: np.ndarray, upper_mm_s: np.ndarray) -> np.ndarray:
    """The speeds (k,) mm/s a robot holds on spray if it slows down exactly where the plan exceeds its limits
    upper_mm_s (k,) (field units, as path_speed_limit gives them) and nowhere else: min(planned, limit)."""
    weight = np.asarray(spray_weight, dtype=np.float64)
    sprays = weight > 0
    limit = np.where(sprays, np.asarray(upper_mm_s, dtype=np.float64) / np.where(sprays, weight, 1.0), np.inf)
    return np.minimum(np.asarray(spray.speed, dtype=np.float64), limit)


def with_speeds(spray: SprayPath, speed_mm_s: np.ndarray) -> SprayPath:
    """A copy of spray (k points) run at speed_mm_s (k,), its time density 1 / (v omega) following."""
    speed = np.asarray(speed_mm_s, dtype=np.float64)
    return SprayPath(**{**spray.__dict__, "speed": speed, "time_density": 1.0 / (speed * spray.interval)})


def line_ripple(gun, standoff_mm: float, interval_mm: float, samples: int = 401) -> float:
    """(max - min) / mean of the coating that parallel straight passes interval_mm apart lay on a plane at
    standoff_mm (the footprint_slice footprint summed across the passes): how unevenly a path of that
    interval coats even where its speed is right."""
    reach = standoff_mm * np.tan(gun.opening_angle)
    along = np.linspace(-reach, reach, samples)
    across = np.linspace(0.0, interval_mm, 64, endpoint=False)
    passes = np.arange(-np.ceil(reach / interval_mm) - 1, np.ceil(reach / interval_mm) + 2) * interval_mm
    offset = np.hypot(along[None, None, :], across[:, None, None] - passes[None, :, None])
    coating = footprint_slice(gun, standoff_mm, offset).sum(axis=(1, 2))
    return float((coating.max() - coating.min()) / coating.mean())


def widest_even_interval(gun, standoff_mm: float, ripple: float = 0.01) -> float:
    """The largest path interval (mm) whose line_ripple stays within ripple (bisection; the ripple grows
    with the interval)."""
    low, high = 0.0, 2.0 * standoff_mm * np.tan(gun.opening_angle)
    for _ in range(20):  # 2 reach / 2^20: below 1e-4 mm
        middle = 0.5 * (low + high)
        low, high = (middle, high) if line_ripple(gun, standoff_mm, middle) <= ripple else (low, middle)
    return low
