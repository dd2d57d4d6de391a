"""Spray gun paths along surface paths: gun poses, speeds and the guns that simulate them (Sec. 3.6.1).

A spray path puts the gun above each point w of a SurfacePath at distance d_w along the axis a_w (the
gun sprays along -a_w) and moves it with speed v_w. Two ways to choose them:

- `constant_speed_path` (the baseline of Fig. 3.14): a_w = surface normal, d_w = the stand-off, and one
  speed for the whole path. By conservation of volume a gun moving at v over isolines omega apart lays
  down h = V_T zeta / (v omega) on a plane, so the default speed V_T zeta / (h_target omega) aims at
  the target's mean height.
- `velocity_adapted_path` (velocity adaptation): gun axis, distance and spray time density t_M of an
  optimised cover are interpolated barycentrically from the mesh vertices onto the path points and the
  speed follows from Eq. 3.8, v_w = 1 / (omega_w t_M,w).

The cover's guns sit on re-sampled surface points (and on the virtual extension past the boundary),
not on the mesh vertices, so `cover_at_vertices` first carries them to the vertices by inverse-distance
weighting over the nearest guns; `cover_guns_for_path` (what the spray-path tasks use) then takes out of
t_M the error of the guns' areas and spreads their distances by their footprints (`footprint_spread`):
that is the "one gun per vertex" input of Sec. 3.6.1.

Open isolines end on the boundary, where a gun still has half its footprint to spray; the path is
continued past each end by `overrun_mm` along its end tangent (the gun keeps its end pose), which is what
a spray programmer does so that the edges get their full coating.

`coating_speed_factors` and `rescale_speeds` correct a planned path by its own simulated coating: each
point's speed is scaled by the coating over the target read through that point's footprint (the task's
`speed_corrections` rounds).

`path_guns` samples the moving gun densely in time into gun configurations (position, direction and the
time spent on each short piece) for the deposition kernel; non-impact moves do not spray.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..deposition.coating import GunSet
from ..errors import PathError
from .patterns import SurfacePath, distance_to_rim

# Guns of the cover used for each vertex in `cover_at_vertices`.
COVER_NEIGHBOURS = 6
# A path segment shorter than this many mean edge lengths is an edge pass copied from a few points of an
# isoline; it leaves the part in the direction of the points it was copied from (see end_direction).
SHORT_PASS_EDGES = 0.5
# Points closer than this many mean edge lengths count as one point: they give a segment no direction,
# and a point off the surface this close to its mesh location is on the surface (velocity_adapted_path).
ROUND_OFF_EDGES = 0.01
# coating_speed_factors: how far one round may change a point's speed (factor within [1 / (1 + c), 1 + c]);
# the footprint read of the coating also looks this many footprint radii around each point (the cone on a
# curved part can reach past the radius on its normal plane; the flux is zero outside the cone anyway).
SPEED_CORRECTION_CLIP = 0.25
SPEED_CORRECTION_REACH = 1.5
# Path points per batch of (point, vertex) pairs in coating_speed_factors (bounds the memory).
SPEED_CORRECTION_BATCH = 512


@dataclass
class SprayPath:
    """A gun path: one pose and speed per path point.

    points (k, 3) mm surface points, gun_position (k, 3) mm, gun_direction (k, 3) unit spray direction,
    distance (k,) mm, speed (k,) mm/s, impact_move (k - 1,) bool (False: non-impact jump, gun off),
    segment (k,) int64, interval (k,) mm path interval, time_density (k,) s/mm^2 (the spray time density
    the path applies at the point: t_M times the path's spray weight).
    """

    points: np.ndarray
    gun_position: np.ndarray
    gun_direction: np.ndarray
    distance: np.ndarray
    speed: np.ndarray
    impact_move: np.ndarray
    segment: np.ndarray
    interval: np.ndarray
    time_density: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    @property
    def move_times(self) -> np.ndarray:
        """(k - 1,) s for each move: surface length over the mean of the two end speeds' time density; a
        non-impact move (the gun off) by the longer of that length and the gun's own travel. Two segments
        can meet at one surface point with different gun poses (an edge pass's overrun runs on only up to the
        next pass of its level, `add_overruns`, and the two were copied from points a spacing apart): timed by
        its surface length, the gun would jump (2.7 mm and 1.5 degrees on the CAD panel of
        cell_cad_panel_fast) in no time, a planned joint-speed ratio of 254."""
        length = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        gun = np.linalg.norm(np.diff(self.gun_position, axis=0), axis=1)
        length = np.where(self.impact_move, length, np.maximum(length, gun))
        return length * 0.5 * (1.0 / self.speed[:-1] + 1.0 / self.speed[1:])

    @property
    def point_spray_times(self) -> np.ndarray:
        """(k,) s the gun sprays around each point: half of each adjacent impact move, at the point's speed
        (t_w = l_w / v_w of Sec. 3.6.1)."""
        length = np.linalg.norm(np.diff(self.points, axis=0), axis=1) * self.impact_move
        half = 0.5 * (np.concatenate([[0.0], length]) + np.concatenate([length, [0.0]]))
        return half / self.speed

    @property
    def time_stamps(self) -> np.ndarray:
        """(k,) s since the start; non-impact jumps are timed at the speed of their ends too."""
        return np.concatenate([[0.0], np.cumsum(self.move_times)])

    def summary(self) -> dict:
        length = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        impact = self.impact_move
        sprays = np.concatenate([impact, [False]]) | np.concatenate([[False], impact])
        speeds = self.speed[sprays] if sprays.any() else self.speed
        return {"points": len(self), "segments": int(len(np.unique(self.segment))),
                "impact_length_mm": float(length[impact].sum()), "non_impact_length_mm": float(length[~impact].sum()),
                "spray_time_s": float(self.move_times[impact].sum()),
                "speed_min_mm_s": float(speeds.min()), "speed_max_mm_s": float(speeds.max()),
                "speed_mean_mm_s": float(speeds.mean())}


def add_overruns(path: SurfacePath, overrun_mm: float, surface) -> SurfacePath:
    """Continue the open segments past their ends at the boundary by overrun_mm along the end tangents.

    Only ends that leave the part get an overrun: ends whose mesh location (their own point, or for a
    point off the surface the surface point it was copied from) lies on the boundary of `surface` (a
    Surface). An end inside the part, such as the inner end of a spiral, stops where it is: a run past
    it would spray the part a second time. So does the end of a pass beside the part that was cut where
    the pass would come back over the part (`patterns.open_side_passes`): its source point is inside,
    and a run past it would spray over the passes of the next levels along the same edge. An end with
    another segment of the same iso-value within overrun_mm (a pass beside the part that continues the
    line past an edge the isolines meet at a shallow angle) runs on only up to that segment.

    The new points are off the surface (on_surface False) and keep the face, barycentric coordinates,
    normal, interval and iso-value of the end point they continue, so they take that point's gun pose.
    Loops (segments whose first and last points coincide) are left as they are.
    """
    if overrun_mm <= 0:
        return path
    change = np.diff(path.segment, prepend=-1, append=-1) != 0  # (k + 1,): a segment starts or ends here
    ends = np.union1d(np.flatnonzero(change[:-1]), np.flatnonzero(change[1:]))  # first and last rows of segments
    leaves_part = np.zeros(len(path), dtype=bool)
    source = np.einsum("kc,kcd->kd", path.bary[ends], surface.vertices[surface.faces[path.face[ends]]])
    leaves_part[ends] = distance_to_rim(surface, source) <= 1e-3 * surface.mean_edge_length
    reach = np.full(len(path), float(overrun_mm))
    reach[ends] = np.minimum(overrun_mm, _gap_to_same_level(path, ends, overrun_mm))
    copied_from = np.einsum("kc,kcd->kd", path.bary, surface.vertices[surface.faces[path.face]])
    round_off = ROUND_OFF_EDGES * surface.mean_edge_length
    rows, points = [], []
    for segment in np.unique(path.segment):
        index = np.flatnonzero(path.segment == segment)
        line = path.points[index]
        one_point = np.linalg.norm(line - line[-1], axis=1).max() <= round_off
        if len(index) < 2 or (np.linalg.norm(line[-1] - line[0]) < 1e-9 and not one_point):
            rows.append(index)  # a single point, or a loop
            points.append(line)
            continue
        source = copied_from[index]
        backwards = end_direction(line[::-1], source[::-1], surface.mean_edge_length)
        forwards = end_direction(line, source, surface.mean_edge_length)
        first = int(leaves_part[index[0]] and reach[index[0]] > 0 and backwards is not None)
        last = int(leaves_part[index[-1]] and reach[index[-1]] > 0 and forwards is not None)
        if one_point:
            # points round-off apart (an edge pass copied from a few points of an isoline that pass near
            # a mesh vertex) spray nothing: the segment is its end point and its overruns, or nothing
            if not (first or last):
                continue
            index, line = index[-1:], line[-1:]
        before = [line[:1] + reach[index[0]] * backwards] if first else []
        after = [line[-1:] + reach[index[-1]] * forwards] if last else []
        rows.append(np.concatenate([index[:1]] * first + [index] + [index[-1:]] * last))
        points.append(np.vstack(before + [line] + after))
    rows = np.concatenate(rows)
    result = path.take(rows)
    result.points = np.vstack(points)
    moved = np.linalg.norm(result.points - path.points[rows], axis=1) > 0
    result.on_surface = result.on_surface & ~moved
    return result


def _gap_to_same_level(path: SurfacePath, ends: np.ndarray, reach_mm: float) -> np.ndarray:
    """(e,) mm for the end rows `ends` of path segments: the distance to the nearest point of another
    segment with the same iso-value, if within reach_mm, else inf."""
    result = np.full(len(ends), np.inf)
    for value in np.unique(path.iso_value[ends]):
        rows = np.flatnonzero(path.iso_value == value)
        if len(np.unique(path.segment[rows])) < 2:
            continue
        tree = cKDTree(path.points[rows])
        for number, end in enumerate(ends):
            if path.iso_value[end] != value:
                continue
            near = rows[tree.query_ball_point(path.points[end], reach_mm)]
            near = near[path.segment[near] != path.segment[end]]
            if len(near):
                result[number] = np.linalg.norm(path.points[near] - path.points[end], axis=1).min()
    return result


def end_direction(line: np.ndarray, copied_from: np.ndarray, edge_mm: float) -> np.ndarray | None:
    """The unit direction (3,) in which the polyline line (k, 3) leaves its last point, or None where it has
    none (all its points, and those it was copied from, lie within ROUND_OFF_EDGES edges of the end).

    copied_from (k, 3): the surface points the points of line were copied from (for a line on the surface,
    its own points); edge_mm: the mesh's mean edge length. The direction is that of the step from the last
    point more than ROUND_OFF_EDGES edges before the end to the end: marching triangles put two points of
    an isoline round-off apart where it passes near a mesh vertex, and their step points anywhere. A line
    shorter than SHORT_PASS_EDGES edges is an edge pass copied from a few such points
    (`patterns.open_side_passes` moves each point along its own gradient direction, so the copy of two
    points a tenth of a mm apart turns with the gradient: on a bowl seeded at a chord one such pass ran
    its overrun 33 mm back over the part, +42 % inside); it leaves along the points it was copied from,
    the isoline's own direction there, or along its own points where those give none.
    """
    length = np.linalg.norm(np.diff(line, axis=0), axis=1).sum()
    candidates = (copied_from, line) if length < SHORT_PASS_EDGES * edge_mm else (line,)
    for points in candidates:
        steps = points[-1] - points[:-1]  # from every earlier point to the end
        gaps = np.linalg.norm(steps, axis=1)
        moved = np.flatnonzero(gaps > ROUND_OFF_EDGES * edge_mm)
        if len(moved):
            return steps[moved[-1]] / gaps[moved[-1]]
    return None


def constant_speed_path(path: SurfacePath, *, standoff_mm: float, speed_mm_s: float) -> SprayPath:
    """The gun along the surface normals at a fixed stand-off, at one speed (mm/s), divided by the path's
    spray weight where it asks for less spray (the closing loop of a spiral)."""
    if not (np.isfinite(speed_mm_s) and speed_mm_s > 0):
        raise PathError(f"the path speed must be a positive number of mm/s, got {speed_mm_s}")
    if not (np.isfinite(standoff_mm) and standoff_mm > 0):
        raise PathError(f"the stand-off must be a positive number of mm, got {standoff_mm}")
    count = len(path)
    speed = float(speed_mm_s) / path.spray_weight
    return SprayPath(points=path.points, gun_position=path.points + standoff_mm * path.normals,
                     gun_direction=-path.normals, distance=np.full(count, float(standoff_mm)),
                     speed=speed, impact_move=path.impact_move, segment=path.segment,
                     interval=path.interval, time_density=1.0 / (speed * path.interval))


def speed_for_height(gun, height_mm: float, interval_mm: float) -> float:
    """The constant speed that lays height_mm on a plane with isolines interval_mm apart: V_T zeta / (h omega)."""
    if not (np.isfinite(height_mm) and height_mm > 0):
        raise PathError(f"the target height must be positive to choose a speed, got {height_mm}")
    return gun.flow * gun.sticking_fraction / (height_mm * interval_mm)


@dataclass
class VertexGuns:
    """Gun data carried to the mesh vertices: axis (n, 3) unit, distance (n,) mm, time_density (n,) s/mm^2."""

    axis: np.ndarray
    distance: np.ndarray
    time_density: np.ndarray


def cover_at_vertices(cover, vertices: np.ndarray) -> VertexGuns:
    """Inverse-distance-weighted average of the COVER_NEIGHBOURS nearest cover guns (by base point) at
    each of the points `vertices` (n, 3): the mesh vertices, or any other points.

    cover: a CoverResult (base (g, 3), axis (g, 3), distance (g,), time_density (g,)).
    """
    tree = cKDTree(cover.base)
    k = min(COVER_NEIGHBOURS, len(cover.base))
    gap, near = tree.query(vertices, k=k)
    gap, near = gap.reshape(len(vertices), k), near.reshape(len(vertices), k)
    weight = 1.0 / np.maximum(gap, 1e-9) ** 2
    weight /= weight.sum(axis=1, keepdims=True)
    axis = np.einsum("nk,nkd->nd", weight, cover.axis[near])
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return VertexGuns(axis=axis, distance=np.einsum("nk,nk->n", weight, cover.distance[near]),
                      time_density=np.einsum("nk,nk->n", weight, cover.time_density[near]))


def plane_footprint_integral(gun) -> float:
    """The integral over a plane normal to the axis of the gun's flux f (dimensionless): the share of the
    spray that sticks, zeta integrated against Theta over the cone's solid angle (zeta0 for constant
    sticking; the same at every distance)."""
    theta = np.linspace(0.0, gun.opening_angle, 4097)
    values = gun.profile_density(theta) * gun.sticking_factor(np.cos(theta)) * 2.0 * np.pi * np.sin(theta)
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(theta)))


def footprint_spread(cover, gun, points: np.ndarray, normals: np.ndarray, values: np.ndarray) -> np.ndarray:
    """sum_j values_j K_j(p') |n(p) . a_j| (k,) or (k, c) at surface points p (k, 3) with unit normals (k, 3):
    values per cover gun j, (g,) or (g, c), spread over the part by the gun's footprint on the plane normal to its axis a_j,
    K_j = f_j on that plane over its integral (one), p' the projection of p onto that plane through the
    gun's base point, |n . a_j| the area of that plane per area of the part. cover: a CoverResult (base,
    axis, distance); gun: its GunModel."""
    reach = gun.footprint_radius(float(np.max(cover.distance)))
    near = cKDTree(cover.base).query_ball_point(points, reach)
    counts = np.array([len(item) for item in near], dtype=np.int64)
    point = np.repeat(np.arange(len(points)), counts)
    index = (np.concatenate([np.asarray(item, dtype=np.int64) for item in near]) if counts.sum()
             else np.zeros(0, dtype=np.int64))
    axis = cover.axis[index]
    offset = points[point] - cover.base[index]
    on_plane = points[point] - np.einsum("kd,kd->k", offset, axis)[:, None] * axis
    flux = gun.flux(cover.base[index] + cover.distance[index, None] * axis, -axis, on_plane, axis)
    slope = np.abs(np.einsum("kd,kd->k", normals[point], axis))
    values = np.asarray(values, dtype=np.float64)
    weight = (flux * slope).reshape((-1,) + (1,) * (values.ndim - 1))
    result = np.zeros((len(points),) + values.shape[1:])
    np.add.at(result, point, values[index] * weight)
    return result / plane_footprint_integral(gun)


def cover_guns_for_path(cover, gun, surface) -> VertexGuns:
    """The gun data a path takes from a cover at the mesh vertices (the "one gun per vertex" of Sec. 3.6.1):
    the axis by `cover_at_vertices`; the spray time density t_M,v of `cover_at_vertices` times the cover's
    area measure there, rho_A = `footprint_spread` of the guns' areas A_j (1 where the areas tile the part
    exactly); the distance as the mean of the guns' distances weighted by their spray times spread by
    their footprints, sum_j t_j d_j K_j / sum_j t_j K_j.

    Why: the guns sit on irregular sites 6 mm apart against a footprint core of about 8 mm, and their
    Voronoi areas A_j are off by up to 0.2-0.5 % over a footprint. With one t_M and one distance for every
    gun the cover on the bowl seeded at a chord would lay 0.15 % rmse inside; the optimiser evens that out
    through the spray times t_j and the distances d_j. t_M,j = t_j / A_j then carries the areas' error
    back, the distances carry the sites' irregularity, and isolines, which sample the part evenly, lay
    both (velocity path 0.12 / 0.52 % inside there, the constant-speed path 0.04 / 0.28 %). t_M,v rho_A,v
    is, where t_M varies slowly, the spray time the guns lay per area over a footprint, but a t_M that
    varies for the part's shape (15 % across the saddle) keeps its shape (the footprint-spread spray times
    t_j themselves blur it: the saddle's velocity path 0.58 % rmse, from 0.08). The coating a distance
    change makes is to first order the footprint's change spread by the spray time, so the path takes the
    distances with the same spread; interpolated gun by gun they give 0.09 / 0.46 % on the chord, spread
    0.055 / 0.35 %.
    cover: a CoverResult; gun: its GunModel; surface: the Surface (vertices (n, 3), vertex_normals)."""
    guns = cover_at_vertices(cover, surface.vertices)
    spray_time = cover.time_density * cover.area
    spread = footprint_spread(cover, gun, surface.vertices, surface.vertex_normals,
                              np.column_stack([cover.area, spray_time, spray_time * cover.distance]))
    guns.time_density = guns.time_density * spread[:, 0]
    guns.distance = np.where(spread[:, 1] > 0, spread[:, 2] / np.maximum(spread[:, 1], 1e-300), guns.distance)
    return guns


def velocity_adapted_path(path: SurfacePath, surface, vertex_guns: VertexGuns, cover=None) -> SprayPath:
    """Gun poses and t_M interpolated barycentrically onto the path, speeds by Eq. 3.8 (divided by the
    path's spray weight, which is 1 except on the closing loop of a spiral).

    surface: the Surface the path lies on (its faces locate the path points). Points off the surface (overruns, edge passes) carry the
    mesh location of the surface point they continue. With `cover` given (the CoverResult behind
    vertex_guns), they instead take the cover's guns around their own position, the guns on the
    virtual extension beyond the boundary included. Without it they copy that surface point's pose and
    t_M, which at a corner is the same for a whole fan of pass points. A point flagged off the surface
    that lies within ROUND_OFF_EDGES edges of its mesh location (the rim blend's copy of an isoline's end,
    `rim_blend.separate_pieces`) takes the pose there, as the point it copies does: otherwise the gun
    would jump between the two (up to 3.3 mm on the cell's CAD panel) in a move of no length and no time.
    """
    corners = surface.faces[path.face]  # (k, 3)
    bary = path.bary
    axis = np.einsum("kc,kcd->kd", bary, vertex_guns.axis[corners])
    distance = np.einsum("kc,kc->k", bary, vertex_guns.distance[corners])
    time_density = np.einsum("kc,kc->k", bary, vertex_guns.time_density[corners])
    located = np.einsum("kc,kcd->kd", bary, surface.vertices[corners])
    away = np.linalg.norm(path.points - located, axis=1) > ROUND_OFF_EDGES * surface.mean_edge_length
    off = ~path.on_surface & away
    if cover is not None and off.any():
        beside = cover_at_vertices(cover, path.points[off])
        axis[off], distance[off], time_density[off] = beside.axis, beside.distance, beside.time_density
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    if not (time_density > 0).all():
        raise PathError("the cover's spray time density is not positive everywhere along the path")
    speed = 1.0 / (path.interval * time_density * path.spray_weight)
    return SprayPath(points=path.points, gun_position=path.points + distance[:, None] * axis, gun_direction=-axis,
                     distance=distance, speed=speed, impact_move=path.impact_move, segment=path.segment,
                     interval=path.interval, time_density=time_density * path.spray_weight)


def gun_samples(spray: SprayPath, sample_mm: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Where `path_guns` puts its guns: for each gun (g,) the row a of the path point its impact move
    starts at (the move runs from a to a + 1) and its parameter s (g,) in (0, 1) along that move."""
    if not (np.isfinite(sample_mm) and sample_mm > 0):
        raise PathError(f"the path sampling step must be a positive number of mm, got {sample_mm}")
    starts = np.flatnonzero(spray.impact_move)
    if len(starts) == 0:
        raise PathError("the path has no impact moves, so it sprays nothing")
    length = np.linalg.norm(spray.points[starts + 1] - spray.points[starts], axis=1)
    pieces = np.maximum(np.ceil(length / sample_mm).astype(np.int64), 1)
    move = np.repeat(np.arange(len(starts)), pieces)
    within = np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    return starts[move], (within + 0.5) / pieces[move]


def path_guns(spray: SprayPath, sample_mm: float = 1.0) -> GunSet:
    """Gun configurations that simulate the moving gun: impact moves cut into pieces of at most
    sample_mm, each piece a gun at the piece's midpoint (pose interpolated linearly) spraying for the
    time the gun spends on it (piece length over the speed interpolated linearly)."""
    a, s = gun_samples(spray, sample_mm)
    b = a + 1
    length = np.linalg.norm(spray.points[b] - spray.points[a], axis=1)
    pieces = np.maximum(np.ceil(length / sample_mm).astype(np.int64), 1)
    position = (1.0 - s)[:, None] * spray.gun_position[a] + s[:, None] * spray.gun_position[b]
    direction = (1.0 - s)[:, None] * spray.gun_direction[a] + s[:, None] * spray.gun_direction[b]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    speed = (1.0 - s) * spray.speed[a] + s * spray.speed[b]
    times = (length / pieces) / speed
    return GunSet(position, direction, times)


def coating_speed_factors(spray: SprayPath, gun, vertices: np.ndarray, normals: np.ndarray, weights: np.ndarray,
                          heights: np.ndarray, target: np.ndarray, clip: float = SPEED_CORRECTION_CLIP) -> np.ndarray:
    """(k,) factors for the speeds of a spray path from its simulated coating: at each point w the coating
    over the target read through the point's own footprint, sum_v f_w(v) W_v h_v / sum_v f_w(v) W_v T_v
    (f_w the gun's flux at w, without visibility), clipped to [1 / (1 + clip), 1 + clip]. A gun moving
    faster by that factor lays 1 / factor as much, so where the error is smooth over a footprint one
    round lays the target; 1 where the footprint reaches no vertex of nonzero weight (a non-impact jump
    far off the part, or a point whose footprint lies wholly on vertices left out).

    spray: the path as simulated; gun: its GunModel; vertices, normals (n, 3); weights (n,) mm^2 each
    vertex's weight in the read (its area; 0 leaves it out); heights, target (n,) mm at the vertices."""
    if not (np.isfinite(clip) and clip > 0):
        raise PathError(f"the speed correction clip must be a positive number, got {clip}")
    reach = SPEED_CORRECTION_REACH * gun.footprint_radius(float(np.max(spray.distance)))
    tree = cKDTree(vertices)
    laid = np.zeros(len(spray))
    wanted = np.zeros(len(spray))
    for start in range(0, len(spray), SPEED_CORRECTION_BATCH):
        rows = np.arange(start, min(start + SPEED_CORRECTION_BATCH, len(spray)))
        near = tree.query_ball_point(spray.points[rows], reach)
        counts = np.array([len(item) for item in near], dtype=np.int64)
        if counts.sum() == 0:
            continue
        point = np.repeat(rows, counts)
        vertex = np.concatenate([np.asarray(item, dtype=np.int64) for item in near])
        weight = gun.flux(spray.gun_position[point], spray.gun_direction[point], vertices[vertex],
                          normals[vertex]) * weights[vertex]
        np.add.at(laid, point, weight * heights[vertex])
        np.add.at(wanted, point, weight * target[vertex])
    factor = np.where(wanted > 0, laid / np.where(wanted > 0, wanted, 1.0), 1.0)
    return np.clip(factor, 1.0 / (1.0 + clip), 1.0 + clip)


def rescale_speeds(spray: SprayPath, factor: np.ndarray) -> SprayPath:
    """The spray path with its speeds times factor (k,) and its time densities over it; poses unchanged."""
    factor = np.asarray(factor, dtype=np.float64)
    if factor.shape != spray.speed.shape or not (np.isfinite(factor).all() and (factor > 0).all()):
        raise PathError(f"the speed factors must be {len(spray)} positive numbers, one per path point")
    return SprayPath(points=spray.points, gun_position=spray.gun_position, gun_direction=spray.gun_direction,
                     distance=spray.distance, speed=spray.speed * factor, impact_move=spray.impact_move,
                     segment=spray.segment, interval=spray.interval, time_density=spray.time_density / factor)
