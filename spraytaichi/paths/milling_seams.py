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
   tips, put on the surface, to every pass, in half local intervals.
4. Passes (`seam_passes`): a chain of linked tips is a seam where the median of its links' ratios
   exceeds SEAM_GAP_RATIO (a cusp more than SEAM_GAP_RATIO^2 times the regular one); it becomes one
   pass through its tips, put on the surface and visited after the path (`add_seam_passes`). Corners
   of a smooth bend (concentric arcs round a point) leave no hole and get no pass.

Points on the seam then lie on a pass, and the region between the seam and the arms of the corners is
split by the midlines of the arms as elsewhere, so the maxima between segments keep the regular cusp.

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
STEP_FRACTION = 0.25  # seam passes are sampled at this fraction of the local interval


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


def corner_tips(surface, path: patterns.SurfacePath, distances: np.ndarray) -> CornerTips:
    """The corner tips of every segment of the path (see module docstring, step 1). A segment whose
    last point is its first (a loop run once round) is measured round the loop."""
    found, turns = [], []
    for number in np.unique(path.segment):
        rows = np.flatnonzero(path.segment == number)
        closed = len(rows) > 3 and np.linalg.norm(path.points[rows[-1]] - path.points[rows[0]]) < 1e-9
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
    rows = np.asarray(found, dtype=np.int64)
    return CornerTips(points=path.points[rows], normals=path.normals[rows], interval=path.interval[rows],
                      value=point_values(surface, path.face[rows], path.bary[rows], distances),
                      turn=np.asarray(turns, dtype=np.float64))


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
    """For each link a -> following[a], the largest distance (mm) from a point of its chord (put on the
    surface) to the path's passes, in half local intervals (the mean of the two tips'); NaN for no link."""
    ratio = np.full(len(tips), np.nan)
    linked = np.flatnonzero(following >= 0)
    if not len(linked):
        return ratio
    fraction = np.linspace(0.0, 1.0, LINK_SAMPLES + 2)[1:-1]
    a, b = tips.points[linked], tips.points[following[linked]]
    chord = (a[:, None] + fraction[None, :, None] * (b - a)[:, None]).reshape(-1, 3)
    face, bary, _ = patterns.locate_points(surface, chord)
    on_surface = np.einsum("kc,kcd->kd", bary, surface.vertices[surface.faces[face]])
    gap = pass_distances(path, on_surface).reshape(len(linked), LINK_SAMPLES).max(axis=1)
    half = 0.5 * 0.5 * (tips.interval[linked] + tips.interval[following[linked]])
    ratio[linked] = gap / half
    return ratio


def pass_distances(path: patterns.SurfacePath, points: np.ndarray) -> np.ndarray:
    """Distance (k,) mm from points (k, 3) to the nearest impact move of the path."""
    polylines = [path.points[path.segment == number] for number in np.unique(path.segment)]
    step = 0.25 * float(np.median(path.interval))
    return patterns.PolylineDistance(polylines, [False] * len(polylines), step).distance(points)


def seam_passes(surface, path: patterns.SurfacePath, distances: np.ndarray, spacing: float) -> list[np.ndarray]:
    """The seam passes of a path (see module docstring): a list of (k_i, 3) polylines through the
    corner tips of the seams, not yet on the surface. A chain of linked tips is a seam where the median
    of its links' gap ratios exceeds SEAM_GAP_RATIO (one link alone is noisy: the tips sit one sample
    off the corner and the hole's deepest point may lie between the chord's samples)."""
    tips = corner_tips(surface, path, distances)
    following = chain_tips(tips, spacing)
    ratio = link_gaps(surface, path, tips, following)
    has_previous = np.zeros(len(tips), dtype=bool)
    has_previous[following[following >= 0]] = True
    passes = []
    for start in np.flatnonzero((following >= 0) & ~has_previous):
        chain = [int(start)]
        while following[chain[-1]] >= 0:
            chain.append(int(following[chain[-1]]))
        if np.median(ratio[chain[:-1]]) > SEAM_GAP_RATIO:
            passes.append(tips.points[chain])
    return passes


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
                    intervals: np.ndarray) -> tuple[patterns.SurfacePath, int]:
    """The path with its seam passes appended (visited in a short tour from the path's end), and their
    number. distances (n,): the field whose isolines the path follows, spacing its increment; intervals
    (n,) mm: the local path interval per vertex (for the passes' interval column)."""
    polylines = seam_passes(surface, path, distances, spacing)
    if not polylines:
        return path, 0
    step_mm = STEP_FRACTION * float(np.median(path.interval))
    return join_passes(surface, path, polylines, step_mm, distances, intervals), len(polylines)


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
           "add_seam_passes", "join_passes", "turning_angles", "arc_lengths", "point_values", "CORNER_WINDOW", "CORNER_TURN_DEG", "LINK_FACTOR",
           "SEAM_GAP_RATIO"]
