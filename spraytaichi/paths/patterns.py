"""Tool paths on the surface as isolines of distance functions (thesis Sec. 3.3-3.4, Fig. 3.10).

- Direction-parallel: isolines of the distance to a seed curve (a named boundary side, a polyline on
  the surface, or a point), at iso-values spacing * (first_offset + k); the lines are joined into a
  zigzag by the segment tour of `spraytaichi.paths.tour`.
- Contour-parallel: isolines of the distance to the whole boundary, as concentric loops joined by short
  jumps, or as spirals: each stack of nested loops becomes one spiral that moves from a loop to the next
  over one turn by interpolating consecutive loops (Fig. 3.10).

The result is a `SurfacePath`: points on the surface (with face, barycentric coordinates and normal, so
that data on the mesh can be interpolated onto them) in the order the tool visits them. The move from
point i to point i + 1 is an impact move when both belong to the same segment, otherwise a non-impact
jump. The path interval omega (used for spray speeds by Eq. 3.8) is the width of the strip a point
stands for: the mean of its distances to the nearest lines one iso-level below and one above
(`neighbour_intervals`). Where a neighbour level is missing or far off (a line's end, the last line)
the one side found is used, and with neither the iso-value spacing divided by the distance function's
gradient norm on the point's face (which also decides whether a neighbour is far off; on the loops round
a top of the field it is ridge-corrected, see `path_intervals`). That gradient estimate alone is too noisy for speeds: a piecewise
linear distance on an irregular mesh has |grad d| off by 2-4 % on many faces (up to 15 %) even where the
exact distance has |grad d| = 1, and the gun speed would follow that noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..errors import PathError
from ..geodesic.fields import GaussianSmoother, face_gradients
from ..geodesic.level_sets import Isoline, isolines
from .tour import TourStep, order_segments, travel_length

# The closing loop of a spiral stops where its spray weight falls below this, so the gun never runs at
# more than 1 / CLOSING_WEIGHT_MIN times the path's speed (see _spiral).
CLOSING_WEIGHT_MIN = 0.5
# A face whose |grad d| is below this fraction of its neighbours' largest lies on a ridge of the
# distance field (see _ridge_corrected_norm).
RIDGE_RATIO = 0.97
# A neighbour line gives the path interval only where its distance is within this fraction of the
# gradient interval (see neighbour_intervals): farther off, the neighbour level ends or turns a corner.
NEIGHBOUR_TOLERANCE = 0.05
# A copied pass point lies beside the part when it is this fraction of the spacing past the rim (see off_part).
OFF_PART_FRACTION = 0.05
# An edge pass keeps only its points at least this many spacings from every isoline and from every
# pass placed before it: where the isolines meet an edge in a V, the passes of the two arms would cross.
PASS_CLEARANCE = 0.75
CROSSING_COS = 0.866  # passes whose offset directions differ by more than 30 degrees cross
# A pass point is kept only where its step from the pass's previous point runs forwards (the way its source
# line runs) and is at least this fraction of the step between their source points (see advancing_points):
# copies moved along their own gradient directions converge where the line bends towards them and fold past
# its centre of curvature, and there the gun, which takes its pose from the source points, would turn through
# their whole spread in a fraction of their distance.
PASS_CONTRACTION_MIN = 0.25


@dataclass
class SurfacePath:
    """An ordered tool path on the surface.

    points (k, 3) mm; face (k,) int64 and bary (k, 3): the mesh location whose data the point uses (its
    own location, or for a point off the surface - an overrun past the boundary, an edge pass beside the
    part - the location of the surface point it was continued from); on_surface (k,) bool; normals (k, 3)
    unit; segment (k,) int64 (consecutive points with the same segment id are joined by impact moves);
    interval (k,) mm path interval omega at each point; iso_value (k,) the value of the isoline the point
    came from; spray_weight (k,) the fraction of the full spray per unit length the point asks for (1
    except on the closing loop of a spiral, see `_spiral`): spray paths divide their speed by it.
    """

    points: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    normals: np.ndarray
    segment: np.ndarray
    interval: np.ndarray
    iso_value: np.ndarray
    on_surface: np.ndarray | None = None
    spray_weight: np.ndarray | None = None

    def __post_init__(self):
        if self.on_surface is None:
            self.on_surface = np.ones(len(self.points), dtype=bool)
        if self.spray_weight is None:
            self.spray_weight = np.ones(len(self.points))

    def take(self, rows: np.ndarray) -> SurfacePath:
        """A new path made of the given rows (k',) of this one, in that order."""
        return SurfacePath(**{name: getattr(self, name)[rows] for name in
                              ("points", "face", "bary", "normals", "segment", "interval", "iso_value", "on_surface",
                               "spray_weight")})

    def __len__(self) -> int:
        return len(self.points)

    @property
    def impact_move(self) -> np.ndarray:
        """(k - 1,) bool: True where the move from point i to i + 1 sprays."""
        return self.segment[1:] == self.segment[:-1]

    @property
    def move_lengths(self) -> np.ndarray:
        return np.linalg.norm(np.diff(self.points, axis=0), axis=1)

    @property
    def impact_length(self) -> float:
        return float(self.move_lengths[self.impact_move].sum())

    @property
    def travel_length(self) -> float:
        return float(self.move_lengths[~self.impact_move].sum())

    @property
    def n_segments(self) -> int:
        return int(len(np.unique(self.segment)))

    def summary(self) -> dict:
        return {"points": len(self), "segments": self.n_segments, "impact_length_mm": self.impact_length,
                "non_impact_length_mm": self.travel_length}


def seed_sources(surface, seed):
    """Distance sources for a seed given by name or geometry.

    seed: 'boundary' (every boundary loop); a side name such as 'lower' or 'boundary_lower' (the
    shape's named boundary sides); {'polyline': (k, 3) points on the surface}; {'point': (3,) a point on
    or near the surface}. Returns a sources argument of spraytaichi.geodesic.distance.
    """
    if isinstance(seed, str):
        # Boundary seeds are passed as polylines along their vertex chains, so that the distance is the
        # distance to the boundary curve itself, not to its vertices.
        if seed == "boundary":
            loops = surface.boundary_loops
            if not loops:
                raise PathError("the seed 'boundary' needs a mesh with a boundary; this surface is closed")
            return [surface.vertices[np.append(loop, loop[0])] for loop in loops]
        side = seed[len("boundary_"):] if seed.startswith("boundary_") else seed
        sides = surface.boundary_sides or {}
        if side not in sides:
            known = ", ".join(sorted(f"boundary_{name}" for name in sides)) or "none (a mesh file has no named sides)"
            raise PathError(f"seed {seed!r}: this surface has no boundary side {side!r}; named sides: {known}; "
                            "or use 'boundary', a polyline or a point")
        return [surface.vertices[np.asarray(sides[side], dtype=np.int64)]]
    if isinstance(seed, dict) and set(seed) == {"polyline"}:
        line = np.asarray(seed["polyline"], dtype=np.float64)
        if line.ndim != 2 or line.shape[1] != 3 or len(line) < 2 or not np.isfinite(line).all():
            raise PathError("a polyline seed needs at least two finite [x, y, z] points")
        return [line]
    if isinstance(seed, dict) and set(seed) == {"point"}:
        point = np.asarray(seed["point"], dtype=np.float64)
        if point.shape != (3,) or not np.isfinite(point).all():
            raise PathError("a point seed needs one finite [x, y, z] point")
        face, bary, gap = locate_points(surface, point[None])
        return (face, bary)
    raise PathError(f"unknown seed {seed!r}: use 'boundary', a boundary side name, {{'polyline': [...]}} or {{'point': [x, y, z]}}")


def locate_points(surface, points: np.ndarray):
    """Nearest surface point of each point: face (k,) int64, barycentric (k, 3), distance (k,) mm."""
    from ..surface.locate import surface_locator

    return surface_locator(surface).locate(points)


def distance_field(surface, sources, *, metric=None, smoothing_radius_mm: float | None = None) -> np.ndarray:
    """Geodesic distance (n,) from the sources, optionally smoothed by Gaussian convolution.

    Without a metric the surface's cached isotropic solver is used; a metric needs a solver of its own
    (in the exact mode where the surface asks for exact geodesics).
    """
    if metric is None:
        dist, _ = surface.geodesic_solver.solve(sources)
    else:
        from ..geodesic import distance

        dist, _ = distance(surface.vertices, surface.faces, sources, metric=metric,
                           exact=getattr(surface, "exact_geodesics", False))
    if not np.isfinite(dist).all():
        raise PathError(f"{int((~np.isfinite(dist)).sum())} vertices are not reachable from the seed "
                        "(a mesh with several components?)")
    if smoothing_radius_mm:
        dist = GaussianSmoother(surface.vertices, surface.faces, smoothing_radius_mm, surface.vertex_areas).apply(dist)
    return dist


def iso_levels(values: np.ndarray, spacing_mm: float, first_offset: float) -> np.ndarray:
    """spacing * (first_offset + k) for k = 0, 1, ... inside the range of values."""
    if not np.isfinite(spacing_mm) or spacing_mm <= 0:
        raise PathError(f"the path spacing must be a positive number of mm, got {spacing_mm}")
    low, high = float(values.min()), float(values.max())
    start = low + spacing_mm * first_offset
    if start >= high:
        raise PathError(f"the path spacing {spacing_mm:g} mm is larger than the part: the distance field only "
                        f"reaches {high - low:.4g} mm, so there is no isoline")
    return np.arange(start, high, spacing_mm)


def direction_parallel(surface, seed, spacing_mm: float, *, first_offset: float = 0.5, edge_passes: int = 0,
                       metric=None, smoothing_radius_mm: float | None = None,
                       distances: np.ndarray | None = None, interval_rule: str = "both") -> SurfacePath:
    """A zigzag of isolines of the distance to the seed (see module docstring).

    edge_passes: extra lines beside the part wherever a line has no neighbour on one side (before the
    first and after the last isoline, and along an edge the isolines meet at an angle), copies of those
    lines moved by multiples of the spacing along the distance gradient and kept where they leave the
    part (off the surface; they take the poses of the points they were moved from), so the rim gets the
    overlap of neighbouring passes like the inside (`open_side_passes`). distances: the distance field (n,) already computed from this
    seed (then seed, metric and smoothing_radius_mm are not used). interval_rule: how the path's point
    intervals are found (`path_intervals`).
    """
    dist = distances if distances is not None else distance_field(
        surface, seed_sources(surface, seed), metric=metric, smoothing_radius_mm=smoothing_radius_mm)
    lines = isolines(surface.vertices, surface.faces, dist, iso_levels(dist, spacing_mm, first_offset),
                     vertex_normals=surface.vertex_normals)
    lines += open_side_passes(surface, dist, lines, spacing_mm, edge_passes)
    return _join_segments(surface, dist, lines, spacing_mm, interval_rule=interval_rule)


def level_searches(lines: list[Isoline], spacing_mm: float) -> tuple[list[int], dict]:
    """Each line's level index (the number of spacings above the lowest line) and, per level, a
    PolylineDistance over that level's lines (their nearest points, for the neighbour searches)."""
    lowest = min(line.value for line in lines)
    level = [int(round((line.value - lowest) / spacing_mm)) for line in lines]
    by_level = {}
    for line, key in zip(lines, level):
        by_level.setdefault(key, []).append(line)
    searches = {key: PolylineDistance([line.points for line in group], [line.closed for line in group],
                                      spacing_mm / 4.0) for key, group in by_level.items()}
    return level, searches


def open_side_passes(surface, dist: np.ndarray, lines: list[Isoline], spacing_mm: float, count: int) -> list[Isoline]:
    """Passes beside the part wherever a line has no neighbour line on one side (k = 1..count).

    A point whose nearest line one level below (above) is more than (1 + NEIGHBOUR_TOLERANCE) gradient
    intervals (plain, as the check in `path_intervals`) away is the last line on that side: the part ends there, or the line runs into an edge
    that the isolines meet at an angle (the far edge of a part whose distance varies along that edge).
    Such points are copied k * spacing against (along) the distance gradient, and of the copies only the
    points that leave the part are kept (a copy over the part would spray it twice; a point whose k-th
    copy is over the part has no further copies, as where the lines merely spread), each kept run of
    points a line of its own at iso-value value -+ k * spacing. For isolines parallel to the part's
    edges this gives the copies of the first and the last line of `outer_passes`. A copy keeps only its
    points at least PASS_CLEARANCE spacings from every isoline and every pass placed before it, so that
    the passes of two lines that meet an edge in a V do not cross beside it, and of each run only the
    points that advance along it (`advancing_points`): where the copies converge or fold, the gun, which
    keeps the poses of the source points, would turn through their spread in a fraction of their distance.
    """
    if count <= 0 or not lines:
        return []
    level, searches = level_searches(lines, spacing_mm)
    estimates = gradient_intervals(surface, dist, lines, spacing_mm, ridge_corrected=False)
    # the sides of the lines that have no neighbour there: (line, sign, points alone on that side, g)
    sides = []
    for line, key, estimate in zip(lines, level, estimates):
        if len(line) < 2:
            continue
        reference = running_median(line.points, estimate, line.closed, spacing_mm)
        # n x tangent points up the gradient (the function grows to the line's left); the line's own
        # smoothed tangents keep it smooth up to the line's ends
        g = np.cross(line.normals, _smoothed_tangents(line.points, line.closed, spacing_mm))
        g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
        for sign in (-1, 1):
            other = key + sign
            gap = searches[other].distance(line.points) if other in searches else np.full(len(line), np.inf)
            alone = gap > (1.0 + NEIGHBOUR_TOLERANCE) * reference
            if alone.any():
                sides.append([line, sign, alone, g])
    # the k-th copies of every side before the (k + 1)-th ones: a pass nearer the part has precedence
    placed = []
    passes = []
    for k in range(1, count + 1):
        moved_all = [side[0].points + side[1] * k * spacing_mm * side[3] for side in sides]
        beside = off_part_where(surface, moved_all, [side[2] for side in sides], spacing_mm)
        for side, moved, off in zip(sides, moved_all, beside):
            line, sign, keep, g = side
            keep = keep & off  # a point whose copy is over the part stops ...
            # ... and so does one whose copy comes too close to a pass placed before it that runs off in
            # another direction (the two arms of a V; passes that continue neighbouring lines are parallel)
            for tree, directions in placed:
                candidates = np.flatnonzero(keep)
                if not len(candidates):
                    break
                gap, nearest = tree.query(moved[candidates], distance_upper_bound=PASS_CLEARANCE * spacing_mm)
                near = gap < PASS_CLEARANCE * spacing_mm  # beyond the bound the query gives inf (and no index)
                crossing = np.einsum("kd,kd->k", sign * g[candidates[near]], directions[nearest[near]]) < CROSSING_COS
                keep[candidates[near][crossing]] = False
            side[2] = keep
            whole = line.closed and keep.all()
            runs = [run[advancing_points(moved[run], line.points[run])] for run in _runs(keep, whole)]
            runs = [run for run in runs if len(run) >= 2]
            if runs:
                kept = np.concatenate(runs)
                placed.append((cKDTree(moved[kept]), sign * g[kept]))
            for run in runs:
                copy = Isoline(value=line.value + sign * k * spacing_mm, points=moved[run], face=line.face[run],
                               bary=line.bary[run], normals=line.normals[run],
                               closed=whole and len(run) == len(line), on_surface=np.zeros(len(run), dtype=bool))
                copy.source = line
                passes.append(copy)
    return passes


def advancing_points(moved: np.ndarray, source: np.ndarray) -> np.ndarray:
    """(k,) bool: which of the copied points moved (k, 3), in the order of their source points source (k, 3),
    a pass keeps. The first is kept; a later one where its step from the last kept point d_m and the step
    between their sources d_s satisfy d_m . d_s >= PASS_CONTRACTION_MIN |d_s|^2 and |d_m| > 0: it runs forwards and
    the copy has not shrunk the source's step by more than that. A copy of a line offset towards its
    centre of curvature (radius r) by D shrinks steps by (r - D) / r, meets in a point at D = r and runs
    backwards past it; so the pass ends where the copies converge (the kept points are those before, and
    any that come forward again), and a jittered offset (copies of a line whose gradient directions vary
    from point to point, amplified by the offset) loses the points that step back.
    """
    keep = np.zeros(len(moved), dtype=bool)
    if not len(moved):
        return keep
    keep[0] = True
    last = 0
    for index in range(1, len(moved)):
        step, source_step = moved[index] - moved[last], source[index] - source[last]
        forward = float(step @ source_step)
        if forward >= PASS_CONTRACTION_MIN * float(source_step @ source_step) and float(step @ step) > 0.0:
            keep[index] = True
            last = index
    return keep


def off_part_where(surface, points: list[np.ndarray], masks: list[np.ndarray], spacing_mm: float) -> list[np.ndarray]:
    """`off_part` of the points (k_i, 3) of every list entry where its mask (k_i,) is True (False elsewhere),
    found in one search over all of them."""
    chosen = np.concatenate([p[m] for p, m in zip(points, masks)]) if points else np.zeros((0, 3))
    off = off_part(surface, chosen, spacing_mm) if len(chosen) else np.zeros(0, dtype=bool)
    result, start = [], 0
    for mask in masks:
        part = np.zeros(len(mask), dtype=bool)
        part[mask] = off[start:start + int(mask.sum())]
        start += int(mask.sum())
        result.append(part)
    return result


def off_part(surface, points: np.ndarray, spacing_mm: float) -> np.ndarray:
    """(k,) bool: the points (k, 3) lie beside the part, not over it: the offset from their nearest surface
    point has a tangential part of more than OFF_PART_FRACTION * spacing_mm (a point over the part is
    offset along the normal; a point past the rim is offset along the surface), or that nearest point
    lies within OFF_PART_FRACTION * spacing_mm of the rim: a copy that lands on the rim itself is the
    pass along it (the last line was just under a spacing from the rim), not a second spray of the part."""
    face, bary, _ = locate_points(surface, points)
    nearest = np.einsum("kc,kcd->kd", bary, surface.vertices[surface.faces[face]])
    at_rim = distance_to_rim(surface, nearest) <= OFF_PART_FRACTION * spacing_mm
    corners = surface.vertices[surface.faces[face]]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    offset = points - nearest
    tangential = offset - np.einsum("kd,kd->k", offset, normal)[:, None] * normal
    return (np.linalg.norm(tangential, axis=1) > OFF_PART_FRACTION * spacing_mm) | at_rim


def distance_to_rim(surface, points: np.ndarray) -> np.ndarray:
    """Distance (k,) mm from points (k, 3) to the nearest boundary edge of the surface (inf if it has none)."""
    segments = [np.stack([loop, np.roll(loop, -1)], axis=1) for loop in surface.boundary_loops]
    if not segments:
        return np.full(len(points), np.inf)
    edges = np.concatenate(segments)
    a, b = surface.vertices[edges[:, 0]], surface.vertices[edges[:, 1]]  # (e, 3)
    ab = b - a
    ab_squared = np.maximum(np.einsum("ed,ed->e", ab, ab), 1e-300)
    result = np.empty(len(points))
    chunk = max(1, 2_000_000 // len(edges))  # bounds the (chunk, e, 3) temporaries
    for start in range(0, len(points), chunk):
        p = points[start:start + chunk, None, :]
        t = np.clip(np.einsum("ked,ed->ke", p - a[None], ab) / ab_squared, 0.0, 1.0)
        result[start:start + chunk] = np.linalg.norm(p - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)
    return result


def _runs(mask: np.ndarray, whole_loop: bool) -> list[np.ndarray]:
    """Index arrays of the runs of consecutive True entries of mask (k,) (the whole range for a loop
    that is all True)."""
    if whole_loop:
        return [np.arange(len(mask))]
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return [np.arange(start, end) for start, end in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]


def outer_passes(surface, dist: np.ndarray, lines: list[Isoline], spacing_mm: float, count: int,
                 inner_side: bool = True) -> list[Isoline]:
    """Copies of the first-level lines moved k * spacing against the gradient and (inner_side) of the
    last-level lines moved along it (k = 1..count), as off-surface isolines."""
    if count <= 0 or not lines:
        return []
    levels = [line.value for line in lines]
    first, last = min(levels), max(levels)
    passes = []
    for line in lines:
        if line.value not in (first, last) or len(line) < 2:
            continue
        # The line runs with the function growing to its left, so n x tangent points up the gradient;
        # taken from the line's own tangents it stays smooth up to the line's ends.
        g = np.cross(line.normals, _smoothed_tangents(line.points, line.closed, spacing_mm))
        g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
        for sign in ([-1.0] if line.value == first else []) + ([1.0] if line.value == last and inner_side else []):
            for k in range(1, count + 1):
                moved = Isoline(value=line.value + sign * k * spacing_mm, points=line.points + sign * k * spacing_mm * g,
                                face=line.face, bary=line.bary, normals=line.normals, closed=line.closed,
                                on_surface=np.zeros(len(line), dtype=bool))
                moved.source = line
                passes.append(moved)
    return passes


def contour_parallel(surface, spacing_mm: float, *, spiral: bool = False, first_offset: float = 0.5,
                     edge_passes: int = 0, metric=None, smoothing_radius_mm: float | None = None,
                     seed="boundary", distances: np.ndarray | None = None,
                     closing_weight_min: float = CLOSING_WEIGHT_MIN, interval_rule: str = "both") -> SurfacePath:
    """Loops parallel to the boundary, concentric or as spirals (see module docstring).

    edge_passes: extra loops outside the part, copies of the outermost loops moved outwards by multiples
    of the spacing (off the surface), visited as loops of their own. seed: the loops' seed (default the
    whole boundary; a {'point': ...} seed gives loops round that point, a spiral from it outwards, as in
    Fig. 3.10; the spiral then starts at the point itself, with a first turn from the point out to the
    innermost loop). distances: the distance field (n,) already computed from this seed (then seed,
    metric and smoothing_radius_mm are not used). closing_weight_min: where the spiral's closing loop
    stops (see _spiral; 0 runs it in full, as a milling tool must). interval_rule: how the path's point
    intervals are found (`path_intervals`).
    """
    dist = distances if distances is not None else distance_field(
        surface, seed_sources(surface, seed), metric=metric, smoothing_radius_mm=smoothing_radius_mm)
    lines = isolines(surface.vertices, surface.faces, dist, iso_levels(dist, spacing_mm, first_offset),
                     vertex_normals=surface.vertex_normals)
    lines = [line for line in lines if len(line) >= 3]
    outside = outer_passes(surface, dist, lines, spacing_mm, edge_passes, inner_side=False)
    if not spiral:
        return _join_segments(surface, dist, outside + lines, spacing_mm, interval_rule=interval_rule)
    # The passes outside the part lead into the spiral of the loops they copy (outermost first), so the
    # spiral's outermost turn, which is wider than the spacing, lies beside the part.
    passes_of = {}
    for line in outside:
        passes_of.setdefault(id(line.source), []).append(line)
    loops = outside + lines
    interval_of = dict(zip(map(id, loops), path_intervals(surface, dist, loops, spacing_mm, interval_rule)))
    spirals, weights, intervals = [], [], []
    centre = _seed_point(surface, seed)
    lowest = min((line.value for line in lines), default=None)
    for stack in loop_stacks(lines):
        lead = sorted(passes_of.get(id(stack[0]), []), key=lambda line: -abs(line.value - stack[0].value))
        lead_intervals = [interval_of[id(loop)] for loop in lead]
        if centre is not None and stack[0].closed and stack[0].value == lowest:
            # A loop round the seed point shrunk almost onto it: the first turn runs from the point out.
            lead = [Isoline(value=0.0, points=centre + 0.01 * (stack[0].points - centre), face=stack[0].face,
                            bary=stack[0].bary, normals=stack[0].normals, closed=True)]
            lead_intervals = [interval_of[id(stack[0])]]
        line, weight, interval = _spiral(surface, lead + stack, lead_intervals + [interval_of[id(loop)] for loop in stack],
                                         closing_weight_min)
        spirals.append(line)
        weights.append(weight)
        intervals.append(interval)
    return _join_segments(surface, dist, spirals, spacing_mm, weights, intervals)


def _smoothed_tangents(points: np.ndarray, closed: bool, window_mm: float) -> np.ndarray:
    """Unit tangents (k, 3) of a polyline averaged over about window_mm of its length.

    The offsets of the passes beside the part multiply direction errors by up to the part's overspray
    width, so a small kink of an isoline (a vertex where the distance field bends) must not turn into a
    loop of the copied line.
    """
    step = np.median(np.linalg.norm(np.diff(points, axis=0), axis=1)) if len(points) > 1 else 1.0
    half = max(1, int(round(0.5 * window_mm / max(step, 1e-12))))
    padded = np.vstack([points[-half - 1:], points, points[:half + 1]]) if closed else np.vstack(
        [np.repeat(points[:1], half + 1, axis=0), points, np.repeat(points[-1:], half + 1, axis=0)])
    # A centred difference over the window is the sum of its step vectors; an open line's ends repeat
    # the end point, so the window shrinks there but still points along the line.
    tangent = padded[2 * half + 2:] - padded[:-2 * half - 2]
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    return tangent


def loop_stacks(lines: list[Isoline]) -> list[list[Isoline]]:
    """Group closed isolines into stacks of nested loops, outermost first.

    A loop at one level belongs to the loop of the previous level nearest to it; a stack goes on while
    each loop has exactly one inner loop. Open lines form stacks of their own.
    """
    levels = sorted({line.value for line in lines})
    by_level = {value: [line for line in lines if line.value == value and line.closed] for value in levels}
    parent = {}
    for outer, inner in zip(levels[:-1], levels[1:]):
        for child in by_level[inner]:
            gaps = [np.min(np.linalg.norm(candidate.points - child.points[0], axis=1)) for candidate in by_level[outer]]
            if gaps:
                parent[id(child)] = by_level[outer][int(np.argmin(gaps))]
    children = {}
    for child_id, mother in parent.items():
        children.setdefault(id(mother), []).append(child_id)
    lookup = {id(line): line for line in lines}
    stacks, used = [], set()
    for value in levels:
        for line in by_level[value]:
            if id(line) in used:
                continue
            stack = [line]
            used.add(id(line))
            while len(children.get(id(stack[-1]), [])) == 1:
                child = lookup[children[id(stack[-1])][0]]
                stack.append(child)
                used.add(id(child))
            stacks.append(stack)
    stacks += [[line] for line in lines if not line.closed]
    return stacks


def _seed_point(surface, seed) -> np.ndarray | None:
    """The surface point (3,) of a {'point': ...} seed, None for other seeds."""
    if not (isinstance(seed, dict) and set(seed) == {"point"}):
        return None
    face, bary = seed_sources(surface, seed)
    return np.einsum("c,cd->d", bary[0], surface.vertices[surface.faces[face[0]]])


def _spiral(surface, stack: list[Isoline], intervals: list[np.ndarray], closing_weight_min: float = CLOSING_WEIGHT_MIN):
    """One open line that turns once per loop of the stack, from the outer loop inwards (Fig. 3.10).

    Loops are aligned (each starts at its point nearest to the start of the loop before) and parametrised
    by normalised arc length s; the k-th turn runs from loop k to loop k + 1 through
    (1 - s) loop_k(s) + s loop_(k+1)(s), projected back onto the surface. The innermost loop closes it.

    intervals: the path interval per point (k_i,) of each loop of the stack; a turn's points take the
    same blend of the two loops' intervals.

    Returns the line, its spray weight per point (k,) and its path interval per point (k,). The last turn covers the innermost loop's band
    only in part: at arc length s it lies s spacings inwards from the loop before, so a fraction 1 - s
    of that band is still bare. The closing loop therefore sprays with weight 1 - s (the gun speeds up
    as 1 / (1 - s)) and stops where the weight falls below CLOSING_WEIGHT_MIN. Spraying it in full, as
    a concentric loop would, doubles the coating at the centre.
    """
    if len(stack) == 1:
        return stack[0], np.ones(len(stack[0])), intervals[0]
    aligned, widths = [stack[0].points], [intervals[0]]
    for loop, interval in zip(stack[1:], intervals[1:]):
        start = int(np.argmin(np.linalg.norm(loop.points - aligned[-1][0], axis=1)))
        aligned.append(np.roll(loop.points, -start, axis=0))
        widths.append(np.roll(interval, -start))
    turns, turn_widths = [], []
    for outer, inner, outer_width, inner_width in zip(aligned[:-1], aligned[1:], widths[:-1], widths[1:]):
        s = _arc_parameter(outer)
        turns.append((1.0 - s)[:, None] * outer + s[:, None] * _at_parameter(inner, s))
        turn_widths.append((1.0 - s) * outer_width + s * _values_at_parameter(inner, inner_width, s))
    closing_s = _arc_parameter(aligned[-1])
    closing = closing_s <= 1.0 - closing_weight_min
    turns.append(aligned[-1][closing])
    turn_widths.append(widths[-1][closing])
    weight = np.concatenate([np.ones(sum(len(turn) for turn in turns[:-1])), 1.0 - closing_s[closing]])
    points = np.vstack(turns)
    # Points over the part go back onto the surface; points beside it (from passes outside the part) stay
    # where they are and take the pose data of the nearest surface point.
    face, bary, gap = locate_points(surface, points)
    on_surface = gap <= 0.25 * surface.mean_edge_length
    projected = np.einsum("kc,kcd->kd", bary, surface.vertices[surface.faces[face]])
    points = np.where(on_surface[:, None], projected, points)
    normals = np.einsum("kc,kcd->kd", bary, surface.vertex_normals[surface.faces[face]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return Isoline(value=stack[0].value, points=points, face=face, bary=bary, normals=normals, closed=False,
                   on_surface=on_surface), weight, np.concatenate(turn_widths)


def _arc_parameter(loop: np.ndarray) -> np.ndarray:
    """Normalised arc length in [0, 1) of each point of a closed loop (k, 3)."""
    steps = np.linalg.norm(np.diff(np.vstack([loop, loop[:1]]), axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)[:-1]]) / steps.sum()


def _at_parameter(loop: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of a closed loop (k, 3) at normalised arc lengths s (q,)."""
    closed = np.vstack([loop, loop[:1]])
    knots = np.concatenate([_arc_parameter(loop), [1.0]])
    return np.column_stack([np.interp(s, knots, closed[:, axis]) for axis in range(3)])


def _values_at_parameter(loop: np.ndarray, values: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Values (k,) given at the points of a closed loop (k, 3), interpolated at normalised arc lengths s (q,)."""
    knots = np.concatenate([_arc_parameter(loop), [1.0]])
    return np.interp(s, knots, np.append(values, values[0]))


INTERVAL_RULES = ("both", "corrected")


def path_intervals(surface, dist: np.ndarray, lines: list[Isoline], spacing_mm: float,
                   rule: str = "both") -> list[np.ndarray]:
    """The path interval (k_i,) mm of each point of each line: `neighbour_intervals` with the plain and
    the ridge-corrected gradient intervals as its two estimates (rule "both", for spray speeds); rule
    "corrected": with the ridge-corrected estimate alone, the rule the milling planner's seam and
    centre-pass tests were built on (they measure gaps in local intervals, and the spray rule's wider
    intervals beside ridges let the die part's seams go unfound: 1.28 h_0 between segments).

    Why both: the ridge correction (`_ridge_corrected_norm`, a maximum over neighbouring faces) lifts the
    faces that under-read |grad d|: across a ridge of the field (the medial axis, where isolines have
    corners) and along the seed and the rim of meshes with slivers. It is right where the estimate
    becomes the interval of a whole line, a loop round a top of the distance (the centre of a
    contour-parallel path), all of whose faces straddle the medial axis. But a maximum also turns noise
    into a bias: beside a ridge of a distance from a curved seed (where the isolines of a zigzag meet in
    V corners) the fast geodesic mode's distance overshoots unevenly and |grad d| reads up to 1.25 there,
    the corrected reference came out 8-17 % short, the true gap to the neighbour line (one spacing) was
    rejected, and the gun ran 8-17 % too fast along the ridge. So a gap counts wherever it is near
    either estimate, and a point without one keeps the plain estimate, which is unbiased there (and on
    the faces across the ridge, where the piecewise linear isolines cut the V corners, reads their
    real, wider spacing).
    """
    if rule not in INTERVAL_RULES:
        raise PathError(f"the interval rule must be one of {INTERVAL_RULES}, got {rule!r}")
    corrected = gradient_intervals(surface, dist, lines, spacing_mm)
    if rule == "corrected":
        return neighbour_intervals(lines, spacing_mm, corrected)
    plain = gradient_intervals(surface, dist, lines, spacing_mm, ridge_corrected=False)
    return neighbour_intervals(lines, spacing_mm, plain, corrected=corrected)


def gradient_intervals(surface, dist: np.ndarray, lines: list[Isoline], spacing_mm: float,
                       ridge_corrected: bool = True) -> list[np.ndarray]:
    """spacing / |grad dist| on each point's face, (k_i,) mm per line: an estimate of the path interval
    (ridge_corrected: with the faces across a ridge of the field given their neighbours' norm, see
    `_ridge_corrected_norm`; never longer than the plain one)."""
    norm = np.linalg.norm(face_gradients(surface.vertices, surface.faces, dist), axis=1)
    if ridge_corrected:
        norm = _ridge_corrected_norm(surface.faces, norm)
    return [spacing_mm / np.maximum(norm[line.face], 1e-12) for line in lines]


def neighbour_intervals(lines: list[Isoline], spacing_mm: float, fallback: list[np.ndarray],
                        corrected: list[np.ndarray] | None = None) -> list[np.ndarray]:
    """The path interval (k_i,) mm at each point of each line: the mean of its distances to the nearest
    line one iso-level below (value - spacing_mm) and one above (value + spacing_mm), i.e. the width of
    the strip between the midlines to its neighbours.

    fallback (k_i,) per line: an estimate of the interval (spacing / |grad d|), median-filtered along the
    line over one spacing into a reference. A side whose distance is off the reference by more than
    NEIGHBOUR_TOLERANCE is left out: there the neighbour level ends, or the lines turn a corner (at the
    corner of a square loop the nearest point of the next loop is its corner, sqrt(2) spacings away,
    while the loops are one spacing apart); with both sides left out the point keeps the reference.
    Parallel lines w apart give w, concentric circles w apart give w, a fan of lines through a point
    gives r sin(angle step) to first order.

    corrected (k_i,) per line: a second estimate (the ridge-corrected one, see path_intervals). A side
    then counts when it lies within the tolerance of the range between the two references, and a point
    with neither side keeps the fallback's; except on a loop round a top of the field (a closed line
    none of whose points has a neighbour one level up), which is checked against, and keeps, the
    corrected reference alone.
    """
    if not np.isfinite(spacing_mm) or spacing_mm <= 0:
        raise PathError(f"the path spacing must be a positive number of mm, got {spacing_mm}")
    if not lines:
        return []
    level, searches = level_searches(lines, spacing_mm)
    result = []
    for number, (line, key) in enumerate(zip(lines, level)):
        gaps = [searches[other].distance(line.points) if other in searches else np.full(len(line), np.inf)
                for other in (key - 1, key + 1)]
        reference = running_median(line.points, fallback[number], line.closed, spacing_mm)
        second = reference if corrected is None else running_median(line.points, corrected[number], line.closed,
                                                                      spacing_mm)
        interval, above = _gap_interval(gaps, np.minimum(reference, second), np.maximum(reference, second), reference)
        if line.closed and corrected is not None and not above.any():
            interval, _ = _gap_interval(gaps, second, second, second)
        result.append(interval)
    return result


def _gap_interval(gaps: list[np.ndarray], low: np.ndarray, high: np.ndarray, reference: np.ndarray):
    """The interval (k,) of one line from its gaps (below, above) (k,) each: the mean of those within
    NEIGHBOUR_TOLERANCE of the range low..high (k,), else the reference (k,); and whether each point
    kept its gap above."""
    sides = np.column_stack([np.where((gap >= (1.0 - NEIGHBOUR_TOLERANCE) * low) & (gap <= (1.0 + NEIGHBOUR_TOLERANCE) * high),
                                      gap, np.nan) for gap in gaps])
    found = np.isfinite(sides).sum(axis=1)
    total = np.nansum(sides, axis=1)
    return np.where(found > 0, total / np.maximum(found, 1), reference), np.isfinite(sides[:, 1])


def running_median(points: np.ndarray, values: np.ndarray, closed: bool, window_mm: float) -> np.ndarray:
    """The median (k,) of values (k,) given along a polyline (k, 3) over about window_mm of its length
    around each point (the window shrinks at the ends of an open line)."""
    if len(values) < 3:
        return values.copy()
    step = np.median(np.linalg.norm(np.diff(points, axis=0), axis=1))
    half = int(min(max(1, round(0.5 * window_mm / max(step, 1e-12))), (len(values) - 1) // 2))
    if closed:
        padded = np.concatenate([values[-half:], values, values[:half]])
    else:
        padded = np.concatenate([np.full(half, np.nan), values, np.full(half, np.nan)])
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
    return np.nanmedian(windows, axis=1)


class PolylineDistance:
    """Distance from points to the nearest of some polylines (exact point-to-segment distances).

    The polylines' segments are cut into pieces of at most step_mm; a KD-tree of the piece midpoints
    gives the NEAREST_PIECES candidates per query, whose exact distances are compared.
    """

    NEAREST_PIECES = 6

    def __init__(self, polylines: list[np.ndarray], closed: list[bool], step_mm: float):
        starts, ends = [], []
        for points, is_closed in zip(polylines, closed):
            if len(points) < 2:
                starts.append(points)
                ends.append(points)
                continue
            chain = np.vstack([points, points[:1]]) if is_closed else points
            a, b = chain[:-1], chain[1:]
            pieces = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / step_mm).astype(np.int64), 1)
            edge = np.repeat(np.arange(len(a)), pieces)
            within = np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)
            t0, t1 = (within / pieces[edge])[:, None], ((within + 1) / pieces[edge])[:, None]
            direction = b[edge] - a[edge]
            starts.append(a[edge] + t0 * direction)
            ends.append(a[edge] + t1 * direction)
        self.start, self.end = np.vstack(starts), np.vstack(ends)
        self.tree = cKDTree(0.5 * (self.start + self.end))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(k,) mm from each of points (k, 3) to the nearest polyline."""
        k = min(self.NEAREST_PIECES, len(self.start))
        _, near = self.tree.query(points, k=k)
        near = near.reshape(len(points), k)
        a, b = self.start[near], self.end[near]  # (k_points, k, 3)
        ab = b - a
        t = np.einsum("pkd,pkd->pk", points[:, None] - a, ab) / np.maximum(np.einsum("pkd,pkd->pk", ab, ab), 1e-300)
        foot = a + np.clip(t, 0.0, 1.0)[..., None] * ab
        return np.linalg.norm(points[:, None] - foot, axis=2).min(axis=1)


def _join_segments(surface, dist: np.ndarray, lines: list[Isoline], spacing_mm: float,
                   weights: list[np.ndarray] | None = None,
                   intervals: list[np.ndarray] | None = None, interval_rule: str = "both") -> SurfacePath:
    """The lines in tour order as one SurfacePath; weights: the spray weight per point of each line (or
    1); intervals: the path interval per point of each line (default: `path_intervals` by interval_rule)."""
    if not lines:
        raise PathError("the distance field has no isolines at the requested spacing")
    segments = [line.points for line in lines]
    closed = [line.closed for line in lines]
    steps = order_segments(segments, closed)
    if intervals is None:
        intervals = path_intervals(surface, dist, lines, spacing_mm, interval_rule)
    parts = {key: [] for key in ("points", "face", "bary", "normals", "segment", "iso_value", "on_surface",
                                 "spray_weight", "interval")}
    for number, step in enumerate(steps):
        line = lines[step.segment]
        order = _visit_order(len(line), line.closed, step)
        parts["points"].append(line.points[order])
        parts["face"].append(line.face[order])
        parts["bary"].append(line.bary[order])
        parts["normals"].append(line.normals[order])
        parts["on_surface"].append(line.on_surface[order])
        parts["spray_weight"].append(weights[step.segment][order] if weights else np.ones(len(order)))
        parts["interval"].append(intervals[step.segment][order])
        parts["segment"].append(np.full(len(order), number, dtype=np.int64))
        parts["iso_value"].append(np.full(len(order), line.value))
    joined = {key: np.concatenate(value) for key, value in parts.items()}
    return SurfacePath(**joined)


def _ridge_corrected_norm(faces: np.ndarray, values: np.ndarray) -> np.ndarray:
    """|grad d| per face (m,) from `values` (m,), with ridge faces given their neighbours' norm.

    On a face that straddles a ridge of the distance field (the medial axis, where isolines have
    corners) the linear gradient averages the two sides and is too short, which would stretch the path
    interval and slow the gun there. A face whose norm is below RIDGE_RATIO times the largest over its
    edge neighbours takes that largest value; other faces keep their own (taking the largest everywhere
    would bias smooth fields upwards by their discretisation noise; on a noisy field, such as the fast
    geodesic mode's beside a ridge, it still does, which is why `path_intervals` uses it only where it
    becomes the interval of a whole loop).
    """
    half_edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(len(faces)), 3)
    order = np.lexsort((half_edges[:, 1], half_edges[:, 0]))
    same = np.all(half_edges[order[1:]] == half_edges[order[:-1]], axis=1)  # consecutive equal edges
    a, b = owner[order[:-1][same]], owner[order[1:][same]]
    largest = values.copy()
    np.maximum.at(largest, a, values[b])
    np.maximum.at(largest, b, values[a])
    return np.where(values < RIDGE_RATIO * largest, largest, values)


def _visit_order(count: int, is_closed: bool, step: TourStep) -> np.ndarray:
    """Point indices in travel order; a loop is run once round, back to its entry point."""
    if is_closed:
        return np.concatenate([np.arange(step.entry, count), np.arange(0, step.entry + 1)])
    order = np.arange(count)
    return order[::-1] if step.reverse else order


__all__ = ["SurfacePath", "direction_parallel", "contour_parallel", "seed_sources", "locate_points", "loop_stacks",
           "distance_to_rim",
           "travel_length"]
