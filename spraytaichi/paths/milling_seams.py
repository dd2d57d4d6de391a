"""Seam passes: a pass along each seam of a milling path's distance field, where the isolines have corners.

Isolines at a constant increment of a distance are one interval apart only where the distance's
gradient is regular. On a ridge of the distance (its cut locus: the medial axis of the seed with
respect to the metric, where the front that came one way meets the front that came another way, e.g.
round a strongly curved region of the part) every isoline has a corner, and the corners of consecutive
isolines lie one after the other along the ridge. With the two fronts' gradients at an angle 2 phi, a
point on the ridge between two corners is up to w / (1 + cos phi) from the nearest pass instead of w /
2 (w the interval), so the cusp there grows by (2 / (1 + cos phi))^2: 1.37 for isolines meeting at a
right angle. The thesis (Sec. 3.3.3-3.5) does not treat this; the rule here is general and only uses
the path and its distance field:

1. Corners (`corner_tips`): along every segment the turning angle in the tangent plane between the
   chords CORNER_WINDOW local intervals back and forward; the largest turning above CORNER_TURN_DEG
   within TIP_SEPARATION intervals along the line is a corner tip.
2. Chains (`chain_tips`): each tip is linked to the nearest tip one increment farther from the seed
   (its distance value 0.5-1.5 increments higher) within LINK_FACTOR local intervals.
3. Holes (`link_gaps`): for each link the largest distance from a point of the chord between its
   tips or beside it (up to a quarter interval), put on the surface, to every pass, in half local
   intervals.
4. Passes (`seam_passes`): a chain of linked tips is a seam where the median of its links' ratios
   exceeds SEAM_GAP_RATIO (a cusp more than SEAM_GAP_RATIO^2 times the regular one); it becomes one
   pass through its tips, put on the surface and visited after the path (`add_seam_passes`). Corners
   of a smooth bend (concentric arcs round a point) leave no hole and get no pass.

5. Sharp corners (`sharpen_corners`): marching triangles interpolate the distance linearly inside the
   faces that straddle the seam and so cut every corner on it off; each corner on a seam is rebuilt
   where its arms' tangent lines meet (`centred_tip`, `corner_point`), and the seam pass runs through
   those corners, on the seam itself.

Points on the seam then lie on a pass, and the region between the seam and the arms of the corners is
split by the midlines of the arms as elsewhere, so the maxima between segments keep the regular cusp.
(With the chamfers left, the point where a seam pass and two arms meet lay 1.6 mm from all three at w
= 3 mm: 1.10 h_0 on square loops, 1.13 h_0 on the die part, with the exact statistic.)

Planner layer: the SurfacePath and plain arrays in, a SurfacePath out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from . import patterns
from .tour import order_segments

CORNER_WINDOW = 0.5  # the turning angle is measured between chords of this many local intervals
CORNER_TURN_DEG = 30.0  # a corner turns at least this much (a 30 deg corner raises the cusp by 3.5 %)
# Turning maxima of one line closer than this many local intervals are one corner (marching triangles
# cut a corner across one or two faces, which can give two maxima); the corners of the smallest loop
# round a point (a square one interval wide) stay apart.
TIP_SEPARATION = 0.75
LINK_FACTOR = 2.5  # consecutive corners lie w / cos(phi) apart: up to 2.5 w for fronts meeting at 132 deg
SEAM_GAP_RATIO = 1.05  # a hole this many half intervals from every pass raises the cusp by 10 %
LINK_SAMPLES = 9  # points tested on each link's chord
LINK_OFFSETS = (-0.5, -0.25, 0.0, 0.25, 0.5)  # ... and beside it, in half intervals
STEP_FRACTION = 0.25  # seam passes are sampled at this fraction of the local interval
# marching triangles cut a seam corner off inside the faces that straddle the seam: along each arm up to
# about this many edge lengths (a band of faces one to two edges wide, crossed at 45 deg)
CHAMFER_EDGES = 1.5


@dataclass
class CornerTips:
    """Corner tips of a path's segments: points (k, 3), normals (k, 3), interval (k,) mm (the path's
    local interval there), value (k,) the distance field there, turn (k,) deg the turning angle."""

    points: np.ndarray
    normals: np.ndarray
    interval: np.ndarray
    value: np.ndarray
    turn: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def point_values(surface, face: np.ndarray, bary: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The vertex field values (n,) interpolated at mesh locations face (k,), bary (k, 3): (k,)."""
    return np.einsum("kc,kc->k", bary, values[surface.faces[face]])


def arc_lengths(points: np.ndarray) -> np.ndarray:
    """Arc length (k,) mm at each point of a polyline (k, 3), 0 at the first."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def turning_angles(points: np.ndarray, normals: np.ndarray, window: np.ndarray, closed: bool = False) -> np.ndarray:
    """Turning angle (k,) deg of a polyline (k, 3) at each point in the tangent plane of its normal (k, 3):
    the angle between the chord from the point window (k,) mm back along the line and the chord to the
    point window mm forward. Open lines: NaN where the line ends within the window; closed (the last
    point joins the first): measured round the loop."""
    s = arc_lengths(np.vstack([points, points[:1]]) if closed else points)
    total = s[-1]
    if closed:
        s = s[:-1]
    keep = np.concatenate([[True], np.diff(s) > 1e-9])  # np.interp needs increasing abscissae
    period = total if closed else None
    back = np.column_stack([np.interp(s - window, s[keep], points[keep, c], period=period) for c in range(3)])
    ahead = np.column_stack([np.interp(s + window, s[keep], points[keep, c], period=period) for c in range(3)])
    incoming, outgoing = points - back, ahead - points
    incoming -= np.einsum("kd,kd->k", incoming, normals)[:, None] * normals
    outgoing -= np.einsum("kd,kd->k", outgoing, normals)[:, None] * normals
    norms = np.linalg.norm(incoming, axis=1) * np.linalg.norm(outgoing, axis=1)
    cosine = np.einsum("kd,kd->k", incoming, outgoing) / np.maximum(norms, 1e-300)
    angle = np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))
    inside = norms > 0
    if not closed:
        inside &= (s - window >= 0) & (s + window <= total)
    return np.where(inside, angle, np.nan)


def corner_rows(path: patterns.SurfacePath) -> tuple[np.ndarray, np.ndarray]:
    """The path rows (k,) int64 of the corner tips of every segment (see module docstring, step 1) and
    their turning angles (k,) deg. A segment whose last point is its first (a loop run once round) is
    measured round the loop."""
    found, turns = [], []
    for number in np.unique(path.segment):
        rows = np.flatnonzero(path.segment == number)
        closed = is_closed(path.points[rows])
        rows = rows[:-1] if closed else rows
        if len(rows) < 3:
            continue
        points = path.points[rows]
        window = CORNER_WINDOW * path.interval[rows]
        turn = turning_angles(points, path.normals[rows], window, closed)
        s = arc_lengths(points)
        total = s[-1] + np.linalg.norm(points[-1] - points[0]) if closed else np.inf
        taken = []
        for i in np.argsort(-np.nan_to_num(turn, nan=-1.0)):
            if not turn[i] >= CORNER_TURN_DEG:
                break
            # one tip per corner: the largest turning within TIP_SEPARATION intervals on either side
            apart = np.abs(s[i] - s[taken])
            if np.all(np.minimum(apart, total - apart) > TIP_SEPARATION * path.interval[rows[i]]):
                taken.append(i)
        found.extend(rows[taken])
        turns.extend(turn[taken])
    return np.asarray(found, dtype=np.int64), np.asarray(turns, dtype=np.float64)


def is_closed(points: np.ndarray) -> bool:
    """Whether a segment's points (k, 3) form a loop run once round (its last point is its first)."""
    return len(points) > 3 and np.linalg.norm(points[-1] - points[0]) < 1e-9


def corner_tips(surface, path: patterns.SurfacePath, distances: np.ndarray,
                rows: np.ndarray | None = None, turns: np.ndarray | None = None) -> CornerTips:
    """The corner tips of every segment of the path (see module docstring, step 1), or those at the given
    path rows (k,) with their turning angles (k,)."""
    if rows is None:
        rows, turns = corner_rows(path)
    return CornerTips(points=path.points[rows], normals=path.normals[rows], interval=path.interval[rows],
                      value=point_values(surface, path.face[rows], path.bary[rows], distances), turn=turns)


def chain_tips(tips: CornerTips, spacing: float) -> np.ndarray:
    """The link from each tip to the nearest tip one increment farther from the seed (see module
    docstring, step 2): next (k,) int64, -1 for none. A tip is the successor of one tip at most (the
    nearest of those that chose it)."""
    following = np.full(len(tips), -1, dtype=np.int64)
    if len(tips) < 2:
        return following
    tree = cKDTree(tips.points)
    gap = np.full(len(tips), np.inf)
    for a in range(len(tips)):
        near = np.asarray(tree.query_ball_point(tips.points[a], LINK_FACTOR * tips.interval[a]), dtype=np.int64)
        rise = tips.value[near] - tips.value[a]
        near = near[(rise >= 0.5 * spacing) & (rise <= 1.5 * spacing)]
        if len(near):
            length = np.linalg.norm(tips.points[near] - tips.points[a], axis=1)
            following[a] = near[np.argmin(length)]
            gap[a] = length.min()
    # where two tips chose the same successor, the nearer one keeps it
    for b in np.unique(following[following >= 0]):
        chose = np.flatnonzero(following == b)
        following[chose[chose != chose[np.argmin(gap[chose])]]] = -1
    return following


def link_gaps(surface, path: patterns.SurfacePath, tips: CornerTips, following: np.ndarray) -> np.ndarray:
    """For each link a -> following[a], the largest distance (mm) from a point of its chord or of the
    chord shifted sideways (in the tangent plane) by LINK_OFFSETS half intervals, put on the surface,
    to the path's passes, in half local intervals (the mean of the two tips'); NaN for no link. The
    tips sit at one end of a chamfered corner, off the seam, so the hole's deepest point (on the seam
    between the corners) may lie beside the chord."""
    ratio = np.full(len(tips), np.nan)
    linked = np.flatnonzero(following >= 0)
    if not len(linked):
        return ratio
    fraction = np.linspace(0.0, 1.0, LINK_SAMPLES + 2)[1:-1]
    a, b = tips.points[linked], tips.points[following[linked]]
    half = 0.5 * 0.5 * (tips.interval[linked] + tips.interval[following[linked]])
    normal = tips.normals[linked] + tips.normals[following[linked]]
    side = np.cross(normal, b - a)
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-300)
    chord = a[:, None] + fraction[None, :, None] * (b - a)[:, None]  # (l, s, 3)
    offsets = np.asarray(LINK_OFFSETS)[None, :, None] * half[:, None, None] * side[:, None, :]  # (l, o, 3)
    shifted = (chord[:, :, None, :] + offsets[:, None, :, :]).reshape(-1, 3)
    face, bary, _ = patterns.locate_points(surface, shifted)
    on_surface = np.einsum("kc,kcd->kd", bary, surface.vertices[surface.faces[face]])
    gap = pass_distances(path, on_surface).reshape(len(linked), -1).max(axis=1)
    ratio[linked] = gap / half
    return ratio


def pass_distances(path: patterns.SurfacePath, points: np.ndarray) -> np.ndarray:
    """Distance (k,) mm from points (k, 3) to the nearest impact move of the path."""
    polylines = [path.points[path.segment == number] for number in np.unique(path.segment)]
    step = 0.25 * float(np.median(path.interval))
    return patterns.PolylineDistance(polylines, [False] * len(polylines), step).distance(points)


def seam_chains(surface, path: patterns.SurfacePath, tips: CornerTips, distances: np.ndarray,
                spacing: float) -> list[np.ndarray]:
    """The seams among the corner tips: a list of tip index arrays (k_i,) int64, each a chain of linked
    tips whose links' median gap ratio exceeds SEAM_GAP_RATIO (one link alone is noisy: the tips sit
    one sample off the corner and the hole's deepest point may lie between the chord's samples)."""
    following = chain_tips(tips, spacing)
    ratio = link_gaps(surface, path, tips, following)
    has_previous = np.zeros(len(tips), dtype=bool)
    has_previous[following[following >= 0]] = True
    chains = []
    for start in np.flatnonzero((following >= 0) & ~has_previous):
        chain = [int(start)]
        while following[chain[-1]] >= 0:
            chain.append(int(following[chain[-1]]))
        if np.median(ratio[chain[:-1]]) > SEAM_GAP_RATIO:
            chains.append(np.asarray(chain, dtype=np.int64))
    return chains


def seam_passes(surface, path: patterns.SurfacePath, distances: np.ndarray, spacing: float) -> list[np.ndarray]:
    """The seam passes of a path (see module docstring) through its corner tips as they are: a list of
    (k_i, 3) polylines, not yet on the surface."""
    tips = corner_tips(surface, path, distances)
    return [tips.points[chain] for chain in seam_chains(surface, path, tips, distances, spacing)]


def line_meeting(a: np.ndarray, da: np.ndarray, b: np.ndarray, db: np.ndarray, normal: np.ndarray):
    """Where the line a + t da meets the line b + u db (all (3,)) in the tangent plane of normal (3,):
    (t, u), or None for parallel lines. The midpoint of the two lines' points there is the meeting point."""
    project = np.eye(3) - np.outer(normal, normal)
    matrix = project @ np.column_stack([da, -db])
    gram = matrix.T @ matrix
    if abs(np.linalg.det(gram)) < 1e-12 * np.trace(gram) ** 2:
        return None
    return np.linalg.solve(gram, matrix.T @ (project @ (b - a)))


def corner_point(points: np.ndarray, s: np.ndarray, total: float, closed: bool, at: float, back: tuple,
                 ahead: tuple, normal: np.ndarray):
    """The sharp corner of a polyline (k, 3) with arc lengths s (k,) (total: its length, round the loop
    when closed) at arc length `at`: the meeting of its arms' tangent lines, the incoming one through the
    points back = (near, far) mm before the tip, the outgoing one through those ahead = (near, far) mm
    after it. Returns (corner (3,), the near points (3,) before and after) or None where the arms do not
    meet ahead of the near points or meet more than twice the near distance beyond them."""
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    period = total if closed else None

    def position(t):
        return np.array([np.interp(t, s[keep], points[keep, c], period=period) for c in range(3)])

    a, b = position(at - back[0]), position(at + ahead[0])
    da, db = a - position(at - back[1]), b - position(at + ahead[1])
    meeting = line_meeting(a, da, b, db, normal)
    if meeting is None:
        return None
    t, u = meeting
    if t <= 0 or u <= 0 or t * np.linalg.norm(da) > 2 * back[0] or u * np.linalg.norm(db) > 2 * ahead[0]:
        return None
    return 0.5 * (a + t * da + b + u * db), a, b


def centred_tip(points: np.ndarray, s: np.ndarray, total: float, closed: bool, at: float, reach: float,
                window: float, normal: np.ndarray) -> float:
    """The arc length of a corner's middle near the tip at arc length `at` of a polyline (k, 3) with arc
    lengths s (k,): the centre of the stretch within reach mm of the tip where the turning between chords
    window mm long (measured every 0.05 reach) is within 1 deg of its largest. A chamfer has no sample
    in its middle (marching triangles put one at each edge crossing) and its largest turning at either
    end; over the middle of the chamfer both its kinks lie within the window, so the turning is flat."""
    t = at + np.linspace(-reach, reach, 41)
    if not closed:
        t = t[(t - window >= 0) & (t + window <= total)]
        if not len(t):
            return at
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    period = total if closed else None

    def position(u):
        return np.column_stack([np.interp(u, s[keep], points[keep, c], period=period) for c in range(3)])

    turn = turning_angles_at(position(t - window), position(t), position(t + window), normal)
    best = t[turn >= turn.max() - 1.0]
    middle = 0.5 * (best.min() + best.max())
    return float(middle % total) if closed else float(middle)


def turning_angles_at(back: np.ndarray, here: np.ndarray, ahead: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Turning angle (k,) deg at points here (k, 3) between the chords from back (k, 3) and to ahead (k, 3),
    in the tangent plane of normal (3,)."""
    incoming, outgoing = here - back, ahead - here
    incoming -= np.outer(incoming @ normal, normal)
    outgoing -= np.outer(outgoing @ normal, normal)
    norms = np.maximum(np.linalg.norm(incoming, axis=1) * np.linalg.norm(outgoing, axis=1), 1e-300)
    return np.degrees(np.arccos(np.clip(np.einsum("kd,kd->k", incoming, outgoing) / norms, -1.0, 1.0)))


def arm_points(gap: float, reach: float) -> tuple[float, float] | None:
    """The (near, far) distances along an arm gap mm long (to the next corner or the line's end) where
    its tangent line is taken: reach and 2 reach, on a short arm 0.35 and 0.65 of it (the windows of two
    corners do not overlap; the far point of an arm that ends is its end); None for an arm too short
    (its straight part under a quarter reach)."""
    near, far = min(reach, 0.35 * gap), min(2.0 * reach, 0.65 * gap)
    return (near, far) if far - near >= 0.25 * reach else None


def sharpen_corners(surface, path: patterns.SurfacePath, rows: np.ndarray,
                    intervals: np.ndarray) -> tuple[patterns.SurfacePath, np.ndarray]:
    """The path with the corners at rows (k,) made sharp, and the corner points (k, 3) (the tip itself
    where a corner is left as it is).

    On a seam the distance is the lower of two fronts' distances, so its isolines have true corners;
    marching triangles interpolate it linearly inside the faces that straddle the seam and cut each
    corner off (a chamfer up to about CHAMFER_EDGES edge lengths along each arm), which leaves the
    region between the chamfer, the seam and the next isoline farther than half an interval from every
    pass. Each corner is rebuilt as the meeting of its arms' tangent lines (`corner_point`, `arm_points`;
    reach: the larger of CORNER_WINDOW local intervals and CHAMFER_EDGES edge lengths of the tip's
    face); the line within the near distance of the tip is replaced by the two straight pieces to it,
    put on the surface. intervals (n,) mm: the vertex intervals (for the new points' interval column).
    """
    corners = path.points[rows].copy()
    if not len(rows):
        return path, corners
    edges = surface.vertices[surface.faces[path.face[rows]]]
    edge_mm = np.linalg.norm(edges - np.roll(edges, 1, axis=1), axis=2).mean(axis=1)
    reach = np.maximum(CORNER_WINDOW * path.interval[rows], CHAMFER_EDGES * edge_mm)
    step_mm = STEP_FRACTION * float(np.median(path.interval))
    pieces = []
    bounds = np.flatnonzero(np.diff(path.segment)) + 1
    for first, stop in zip(np.r_[0, bounds], np.r_[bounds, len(path.points)]):
        segment_rows = np.arange(first, stop)
        mine = np.flatnonzero((rows >= first) & (rows < stop))
        piece = sharpen_segment(surface, path, segment_rows, rows[mine], reach[mine], step_mm, intervals)
        if piece is None:
            pieces.append(path.take(segment_rows))
            continue
        pieces.append(piece[0])
        for k, point in zip(mine, piece[1]):
            if point is not None:
                corners[k] = point
    names = ("points", "face", "bary", "normals", "segment", "interval", "iso_value", "on_surface", "spray_weight")
    joined = {name: np.concatenate([getattr(part, name) for part in pieces]) for name in names}
    return patterns.SurfacePath(**joined), corners


def sharpen_segment(surface, path: patterns.SurfacePath, segment_rows: np.ndarray, tip_rows: np.ndarray,
                    reach: np.ndarray, step_mm: float, intervals: np.ndarray):
    """One segment (its path rows (m,)) with the corners at tip_rows (j,) sharpened (see
    `sharpen_corners`): (the segment as a SurfacePath, the corner point (3,) or None per tip), or None
    where no corner changes."""
    if not len(tip_rows):
        return None
    closed = is_closed(path.points[segment_rows])
    rows = segment_rows[:-1] if closed else segment_rows
    points = path.points[rows]
    s = arc_lengths(points)
    total = s[-1] + np.linalg.norm(points[-1] - points[0]) if closed else s[-1]
    order = np.argsort(tip_rows)
    at = np.array([centred_tip(points, s, total, closed, s[tip_rows[j] - rows[0]], reach[j],
                               CORNER_WINDOW * path.interval[tip_rows[j]], path.normals[tip_rows[j]]) for j in order])
    if closed:
        order, at = order[np.argsort(at)], np.sort(at)
    if closed:
        gaps = np.diff(np.r_[at, at[0] + total])
        back_gap, ahead_gap = np.roll(gaps, 1), gaps
        if len(at) == 1:
            back_gap = ahead_gap = np.array([total])
    else:
        # an arm that ends: twice its length, so its far point is its end
        back_gap = np.r_[2.0 * at[0], np.diff(at)]
        ahead_gap = np.r_[np.diff(at), 2.0 * (total - at[-1])]
    found, windows = [None] * len(tip_rows), []
    for k, j in enumerate(order):
        back, ahead = arm_points(back_gap[k], reach[j]), arm_points(ahead_gap[k], reach[j])
        if back is None or ahead is None:
            continue
        corner = corner_point(points, s, total, closed, at[k], back, ahead, path.normals[tip_rows[j]])
        if corner is not None:
            found[j] = corner[0]
            windows.append((at[k], back[0], ahead[0], corner))
    if not windows:
        return None
    # walk the line from a point outside every window (round a loop), replacing each window's points
    inside = np.zeros(len(rows), dtype=bool)
    for centre, before, after, _ in windows:
        offset = s - centre
        if closed:
            offset = (offset + 0.5 * total) % total - 0.5 * total
        inside |= (offset > -before) & (offset < after)
    start = int(np.argmin(inside)) if closed else 0
    walk_order = np.roll(np.arange(len(rows)), -start)
    shifted = (s - s[start]) % total if closed else s
    runs = []
    for centre, before, after, (tip, a, b) in windows:
        begin = (centre - before - s[start]) % total if closed else centre - before
        runs.append((begin, np.vstack([densify(np.vstack([a, tip]), step_mm),
                                       densify(np.vstack([tip, b]), step_mm)[1:]])))
    runs.sort(key=lambda run: run[0])
    # the kept rows in walking order, each window's new run inserted where the window begins
    sequence, r = [], 0
    for i in walk_order:
        if inside[i]:
            continue
        while r < len(runs) and runs[r][0] < shifted[i]:
            sequence.append(("new", runs[r][1]))
            r += 1
        sequence.append(("old", i))
    sequence.extend(("new", run) for _, run in runs[r:])
    template = int(tip_rows[0])
    parts = [path.take(rows[[item]]) if kind == "old" else on_surface_points(surface, item, path, template, intervals)
             for kind, item in sequence]
    if closed:
        parts.append(parts[0])
    names = ("points", "face", "bary", "normals", "segment", "interval", "iso_value", "on_surface", "spray_weight")
    joined = {name: np.concatenate([getattr(part, name) for part in parts]) for name in names}
    if closed:  # a loop still ends where it starts
        for name in names:
            joined[name][-1] = joined[name][0]
    return patterns.SurfacePath(**joined), found


def densify(polyline: np.ndarray, step_mm: float) -> np.ndarray:
    """The polyline (k, 3) with points inserted so consecutive points are at most step_mm apart."""
    pieces = np.maximum(np.ceil(np.linalg.norm(np.diff(polyline, axis=0), axis=1) / step_mm).astype(np.int64), 1)
    dense = [polyline[:1]]
    for k, count in enumerate(pieces):
        fraction = (np.arange(1, count + 1) / count)[:, None]
        dense.append(polyline[k] + fraction * (polyline[k + 1] - polyline[k]))
    return np.vstack(dense)


def on_surface_points(surface, points: np.ndarray, path: patterns.SurfacePath, template: int,
                      intervals: np.ndarray) -> patterns.SurfacePath:
    """Points (k, 3) put on the surface (nearest point, normal interpolated) as path rows like row
    template of path (its segment, iso_value and spray_weight), interval from the vertex intervals (n,)."""
    face, bary, _ = patterns.locate_points(surface, points)
    on = np.einsum("kc,kcd->kd", bary, surface.vertices[surface.faces[face]])
    normals = np.einsum("kc,kcd->kd", bary, surface.vertex_normals[surface.faces[face]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    count = len(points)
    return patterns.SurfacePath(points=on, face=face, bary=bary, normals=normals,
                                segment=np.full(count, path.segment[template], dtype=np.int64),
                                interval=point_values(surface, face, bary, intervals),
                                iso_value=np.full(count, path.iso_value[template]),
                                on_surface=np.ones(count, dtype=bool),
                                spray_weight=np.full(count, path.spray_weight[template]))


def surface_pass(surface, polyline: np.ndarray, step_mm: float, distances: np.ndarray, intervals: np.ndarray,
                 segment: int) -> patterns.SurfacePath:
    """One pass through the points of polyline (k, 3), resampled at most step_mm apart and put on the
    surface (nearest point, normal interpolated), as a single-segment SurfacePath; its interval and
    iso_value are the vertex intervals (n,) and the distance (n,) interpolated there."""
    pieces = np.maximum(np.ceil(np.linalg.norm(np.diff(polyline, axis=0), axis=1) / step_mm).astype(np.int64), 1)
    dense = [polyline[:1]]
    for k, count in enumerate(pieces):
        fraction = (np.arange(1, count + 1) / count)[:, None]
        dense.append(polyline[k] + fraction * (polyline[k + 1] - polyline[k]))
    face, bary, _ = patterns.locate_points(surface, np.vstack(dense))
    points = np.einsum("kc,kcd->kd", bary, surface.vertices[surface.faces[face]])
    normals = np.einsum("kc,kcd->kd", bary, surface.vertex_normals[surface.faces[face]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return patterns.SurfacePath(points=points, face=face, bary=bary, normals=normals,
                                segment=np.full(len(points), segment, dtype=np.int64),
                                interval=point_values(surface, face, bary, intervals),
                                iso_value=point_values(surface, face, bary, distances))


def add_seam_passes(surface, path: patterns.SurfacePath, distances: np.ndarray, spacing: float,
                    intervals: np.ndarray) -> tuple[patterns.SurfacePath, int, float, np.ndarray]:
    """The path with the corners on its seams made sharp (`sharpen_corners`) and its seam passes
    appended through those corners (visited in a short tour from the path's end), their number, the
    length (mm) the sharp corners added to the path's segments and the seams' inner ends (k, 3) (their
    corners farthest from the seed, on the last isoline the seam crosses). distances (n,): the field whose
    isolines the path follows, spacing its increment; intervals (n,) mm: the local path interval per
    vertex (for the passes' interval column)."""
    rows, turns = corner_rows(path)
    tips = corner_tips(surface, path, distances, rows, turns)
    chains = seam_chains(surface, path, tips, distances, spacing)
    if not chains:
        return path, 0, 0.0, np.empty((0, 3))
    on_seams = np.concatenate(chains)
    length = path.impact_length
    path, corners = sharpen_corners(surface, path, rows[on_seams], intervals)
    corner_length = path.impact_length - length
    points = tips.points.copy()
    points[on_seams] = corners
    step_mm = STEP_FRACTION * float(np.median(path.interval))
    passes = [points[chain] for chain in chains]
    path = join_passes(surface, path, passes, step_mm, distances, intervals)
    return path, len(chains), corner_length, np.array([line[-1] for line in passes])


def join_passes(surface, path: patterns.SurfacePath, polylines: list[np.ndarray], step_mm: float,
                distances: np.ndarray, intervals: np.ndarray) -> patterns.SurfacePath:
    """The path with passes through the polylines (k_i, 3) appended, each put on the surface by
    `surface_pass` (resampled at most step_mm apart) and visited in a short tour from the path's end."""
    steps = order_segments(polylines, [False] * len(polylines), start_point=path.points[-1])
    parts = [path]
    first = int(path.segment.max()) + 1
    for number, step in enumerate(steps):
        line = polylines[step.segment]
        parts.append(surface_pass(surface, line[::-1] if step.reverse else line, step_mm, distances, intervals,
                                  first + number))
    names = ("points", "face", "bary", "normals", "segment", "interval", "iso_value", "on_surface", "spray_weight")
    joined = {name: np.concatenate([getattr(part, name) for part in parts]) for name in names}
    return patterns.SurfacePath(**joined)


__all__ = ["CornerTips", "corner_tips", "chain_tips", "link_gaps", "pass_distances", "seam_passes", "surface_pass",
           "add_seam_passes", "join_passes", "seam_chains", "sharpen_corners", "corner_rows", "turning_angles", "arc_lengths", "point_values", "CORNER_WINDOW", "CORNER_TURN_DEG", "LINK_FACTOR",
           "SEAM_GAP_RATIO"]
