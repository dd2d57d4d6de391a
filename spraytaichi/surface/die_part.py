"""The deep-drawing die part of the thesis (Sec. 2.8, 3.6, 4.5), 340 x 140 x 60 mm by default.

A height field made of a flat rounded-rectangle plateau and a swept profile (convex fillet, drafted
wall, concave fillet, flange). The plateau is a lattice + Delaunay; the swept part is a stack of offset
contours at profile stations spaced by arc length, stitched strip by strip. (A Delaunay of the whole xy
projection, the obvious alternative, squeezes the rows of an 80 deg wall about 6:1, and a 2-D Delaunay
of such rows no longer picks good 3-D triangles.) Build it with `shapes.make_shape("die_part", ...)`,
which checks the common arguments and calls `die_part_mesh`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from spraytaichi.errors import MeshError

from .meshing import SQRT3_2, ShapeMesh, check_vertex_budget, delaunay_faces, jitter_points, positive_number, stitch_strip

# Plateau lattice points closer than this fraction of the spacing to the plateau edge are dropped
# (the edge contour has its own points).
_PLATEAU_CLEARANCE = 0.6


@dataclass(frozen=True)
class _DieProfile:
    """The die part's cross-section from the plateau edge (s = 0) to the flange edge (s = total).

    Arc-length breakpoints: convex fillet [0, s1], wall [s1, s2], concave fillet [s2, s3], flange
    [s3, total]. turn = pi/2 - draft is the angle each fillet turns through.
    """

    height: float
    fillet: float
    turn: float
    s1: float
    s2: float
    s3: float
    total: float

    def evaluate(self, s):
        """Horizontal outward offset o, height z, and the unit normal (n_o, n_z) at arc lengths s (n,).

        The tangent angle theta(s) runs 0 -> -turn -> 0; the normal (-sin theta, cos theta) points
        outwards and up, i.e. to the coated side.
        """
        r, turn = self.fillet, self.turn
        s = np.asarray(s, dtype=float)
        sin_t, cos_t = math.sin(turn), math.cos(turn)
        o1, z1 = r * sin_t, self.height - r * (1.0 - cos_t)  # end of the convex fillet
        wall = self.s2 - self.s1
        o2, z2 = o1 + wall * cos_t, z1 - wall * sin_t  # end of the wall
        o3 = o2 + r * sin_t  # end of the concave fillet (z = 0)
        a = np.clip(s, 0.0, self.s1) / r  # angle turned on the convex fillet
        b = np.clip(s - self.s2, 0.0, self.s3 - self.s2) / r  # angle turned back on the concave one
        theta = np.select(
            [s <= self.s1, s <= self.s2, s <= self.s3], [-a, np.full_like(s, -turn), b - turn], 0.0
        )
        o = np.select(
            [s <= self.s1, s <= self.s2, s <= self.s3],
            [r * np.sin(a), o1 + (s - self.s1) * cos_t, o2 + r * (np.sin(b - turn) + sin_t)],
            o3 + (s - self.s3),
        )
        z = np.select(
            [s <= self.s1, s <= self.s2, s <= self.s3],
            [
                self.height - r * (1.0 - np.cos(a)),
                z1 - (s - self.s1) * sin_t,
                z2 - r * (np.cos(b - turn) - cos_t),
            ],
            0.0,
        )
        return o, z, -np.sin(theta), np.cos(theta)


def _die_profile(height: float, draft_deg: float, fillet: float, flange: float) -> _DieProfile:
    """Check the profile parameters and lay out the profile's arc-length breakpoints."""
    height = positive_number("height_mm", height)
    if not 0.0 <= draft_deg < 90.0:
        raise MeshError(f"draft_deg={draft_deg!r} is not allowed: it must be in [0, 90)")
    fillet = positive_number("fillet_mm", fillet)
    if flange < 0.0:
        raise MeshError(f"flange_mm={flange!r} is not allowed: it must be >= 0")
    turn = 0.5 * math.pi - math.radians(draft_deg)
    drop = 2.0 * fillet * (1.0 - math.cos(turn))  # height used up by the two fillets
    if drop > height:
        raise MeshError(
            f"fillet_mm={fillet!r} is too large for height_mm={height!r}: the two fillets drop "
            f"{drop:.6g} mm; fillet_mm must be <= {height / (2.0 * (1.0 - math.cos(turn))):.6g}"
        )
    wall = (height - drop) / math.sin(turn)
    s1 = fillet * turn
    s2 = s1 + wall
    s3 = s2 + fillet * turn
    return _DieProfile(height, fillet, turn, s1, s2, s3, s3 + flange)


def _profile_stations(profile: _DieProfile, spacing: float) -> np.ndarray:
    """Arc lengths (k,) of the contour rings: about `spacing` apart, on every segment end.

    Stations on the fillet/wall/flange junctions keep the flat wall and flange exactly flat, and each
    fillet gets at least two strips so no triangle spans more than half a fillet's turn (the face
    normals then stay within about 20 deg of the vertex normals even on coarse meshes).
    """
    ends = [0.0, profile.s1, profile.s2, profile.s3, profile.total]
    pieces = []
    for k, (a, b) in enumerate(zip(ends[:-1], ends[1:])):
        if b - a <= 1e-9 * spacing:  # a wall of zero height or no flange
            continue
        least = 2 if k in (0, 2) else 1  # the two fillets
        n = max(least, int(round((b - a) / spacing)))
        pieces.append(np.linspace(a, b, n + 1)[:-1])
    return np.append(np.concatenate(pieces), profile.total)


def die_part_mesh(size, edge: float, jitter: float, rng, *, height_mm, draft_deg, fillet_mm, flange_mm,
                  corner_radius_mm) -> ShapeMesh:
    """Mesh the die part: a plateau lattice plus offset contours at profile stations, stitched.

    size (2,) mm: the part's width along x and length along y; edge mm: the mean edge length; jitter in
    [0, 0.4] and rng (numpy Generator): the irregularity (see shapes.make_shape); the keyword arguments
    are the die part's shape parameters, checked here (MeshError for a value out of range).
    Returns the ShapeMesh, with the flange edge as boundary side "outer".
    """
    profile = _die_profile(height_mm, draft_deg, fillet_mm, flange_mm)
    run = float(profile.evaluate(profile.total)[0])  # horizontal distance plateau edge -> outer edge
    half_x, half_y = 0.5 * size[0] - run, 0.5 * size[1] - run
    if min(half_x, half_y) <= 0.0:
        raise MeshError(
            f"size_mm={size!r} is too small for the walls: profile and flange take {run:.6g} mm on each "
            f"side, so both sizes must be > {2.0 * run:.6g} mm"
        )
    corner = positive_number("corner_radius_mm", corner_radius_mm)
    if corner > min(half_x, half_y):
        raise MeshError(
            f"corner_radius_mm={corner!r} is too large: it must be <= half the plateau's smaller side, "
            f"{min(half_x, half_y):.6g} mm"
        )
    largest = min(2.0 * half_x, 2.0 * half_y, profile.total)
    if edge > largest:
        raise MeshError(
            f"edge_mm={edge!r} is larger than the part: it must be <= {largest:.6g} mm (the plateau's "
            f"width and the profile's length)"
        )
    # Coarser edges than this cannot follow the fillets and the wall's corners: faces would span a
    # whole 80 deg turn and stop matching the normals, or fold where the corners' chords cut deep.
    fillet_arc = profile.fillet * profile.turn
    if edge > min(fillet_arc, corner + profile.fillet):
        raise MeshError(
            f"edge_mm={edge!r} is too coarse for the fillets and corners: it must be <= "
            f"{min(fillet_arc, corner + profile.fillet):.6g} mm, the smaller of the fillet arc "
            f"fillet_mm * (90 - draft_deg) in rad ({fillet_arc:.6g} mm) and corner_radius_mm + "
            f"fillet_mm ({corner + profile.fillet:.6g} mm)"
        )
    perimeter = 4.0 * (half_x + half_y - 2.0 * corner) + 2.0 * math.pi * corner
    rough_area = 4.0 * half_x * half_y + profile.total * (perimeter + 2.0 * math.pi * run)
    check_vertex_budget(rough_area, edge)

    stations = _profile_stations(profile, edge * SQRT3_2)
    n_strips = len(stations) - 1
    offsets, heights, normal_o, normal_z = profile.evaluate(stations)

    plateau = _plateau_lattice(half_x, half_y, corner, edge)
    if jitter > 0.0:
        # The margin exceeds the gap between the plateau edge and its inscribed contour polygon (a
        # chord of one step cuts at most about a quarter step into a corner), so jittered points
        # stay inside that polygon, which is the convex hull the plateau Delaunay must fill.
        plateau = _jitter_plateau(plateau, half_x, half_y, corner, jitter * edge, 0.35 * edge, rng)

    rings_tau = []
    for k, offset in enumerate(offsets):
        # The plateau edge (k = 0) stays regular so the plateau lattice stays inside its polygon; the
        # outer ring is the mesh boundary and stays put too.
        ring_jitter = jitter if 0 < k < n_strips else 0.0
        tau = _ring_tau(half_x, half_y, corner, offset, edge, 0.5 * (k % 2), ring_jitter, rng)
        rings_tau.append(tau)

    xy_parts, z_parts, normal_parts = [plateau], [np.full(len(plateau), profile.height)], []
    normal_parts.append(np.tile([0.0, 0.0, 1.0], (len(plateau), 1)))
    for k, tau in enumerate(rings_tau):
        foot, direction = _outline_points(half_x, half_y, corner, tau)
        xy_parts.append(foot + offsets[k] * direction)
        z_parts.append(np.full(len(tau), heights[k]))
        normal_parts.append(np.column_stack((normal_o[k] * direction, np.full(len(tau), normal_z[k]))))
    vertices = np.column_stack((np.concatenate(xy_parts), np.concatenate(z_parts)))
    vertices[:, 2][np.abs(vertices[:, 2]) < 1e-12 * profile.height] = 0.0  # flange exactly at z = 0
    normals = np.concatenate(normal_parts)

    ring_start = np.cumsum([len(plateau)] + [len(t) for t in rings_tau])
    # Plateau: Delaunay of the interior lattice and the plateau edge (ring 0), which directly follows it.
    plateau_faces = delaunay_faces(vertices[: ring_start[1], :2])
    strips = [
        stitch_strip(rings_tau[k], rings_tau[k + 1], ring_start[k], ring_start[k + 1], period=8.0)
        for k in range(n_strips)
    ]
    faces = np.concatenate([plateau_faces] + strips)
    outer = np.arange(ring_start[-2], ring_start[-1], dtype=np.int64)
    return ShapeMesh(vertices=vertices, faces=faces, normals=normals, boundary_sides={"outer": outer})


def _outline_pieces(half_x: float, half_y: float, corner: float, offset: float):
    """Lengths (8,) of the pieces of the plateau outline offset outwards by `offset`.

    The outline of the rounded rectangle runs counter-clockwise from the lower end of the right side:
    right side, upper-right corner arc, upper side, upper-left arc, left side, lower-left arc, lower
    side, lower-right arc. Offsetting keeps the straight sides and grows the arcs' radius.
    """
    side_x, side_y = 2.0 * (half_x - corner), 2.0 * (half_y - corner)
    arc = 0.5 * math.pi * (corner + offset)
    return np.array([side_y, arc, side_x, arc, side_y, arc, side_x, arc])


def _ring_tau(half_x, half_y, corner, offset, spacing, phase, jitter=0.0, rng=None):
    """Outline parameters tau (n,) of one contour, points about `spacing` apart.

    tau = piece index + fraction along the piece (see _outline_pieces), increasing along the loop; it
    names the same radial line on every ring, which is what the strip stitching matches. Each piece
    gets round(length / spacing) steps with points at fractions (i + phase) / steps; the straight
    sides have the same length and steps on every ring, so phase 0.5 on every other ring gives the
    half-step offset of an equilateral lattice there. A piece shorter than half a spacing gets no
    point of its own. With jitter, each point slides along the contour by up to jitter times the
    smaller gap to its neighbours (and at most jitter * spacing), which keeps the order; a point slid
    back past the start gets tau < 0.
    """
    lengths = _outline_pieces(half_x, half_y, corner, offset)
    bounds = np.concatenate(([0.0], np.cumsum(lengths)))
    total = float(bounds[-1])
    steps = np.rint(lengths / spacing).astype(np.int64)
    arc = np.concatenate(
        [bounds[k] + (np.arange(n) + phase) * lengths[k] / n for k, n in enumerate(steps) if n > 0]
        or [np.zeros(0)]
    )
    if len(arc) < 4:  # a tiny plateau: fall back to four points spread evenly
        arc = (np.arange(4) + phase) * total / 4
    if jitter > 0.0:
        gaps = np.diff(arc, append=arc[0] + total)
        room = np.minimum(np.minimum(gaps, np.roll(gaps, 1)), spacing)
        arc = arc + jitter * room * (2.0 * rng.random(len(arc)) - 1.0)
    wrapped = arc < 0.0
    arc = np.where(wrapped, arc + total, arc)
    # side="right" skips pieces of zero length (a corner radius equal to half the plateau width)
    piece = np.clip(np.searchsorted(bounds, arc, side="right") - 1, 0, len(lengths) - 1)
    tau = piece + (arc - bounds[piece]) / lengths[piece]
    return np.where(wrapped, tau - len(lengths), tau)


def _outline_points(half_x, half_y, corner, tau):
    """Foot points (n, 2) on the plateau outline and outward unit directions (n, 2) at tau (n,).

    Straight pieces (even index) have the constant direction at angle index * pi/4; arc pieces (odd
    index) turn from (index - 1) * pi/4 through pi/2 around their corner centre.
    """
    piece = np.floor(tau).astype(np.int64) % 8
    frac = tau - np.floor(tau)
    cx, cy = half_x - corner, half_y - corner
    # start and end foot points of the straight pieces 0, 2, 4, 6 and centres of the arcs 1, 3, 5, 7
    start = np.array([[half_x, -cy], [cx, cy], [cx, half_y], [-cx, cy],
                      [-half_x, cy], [-cx, -cy], [-cx, -half_y], [cx, -cy]])
    end = np.array([[half_x, cy], [cx, cy], [-cx, half_y], [-cx, cy],
                    [-half_x, -cy], [-cx, -cy], [cx, -half_y], [cx, -cy]])
    is_arc = piece % 2 == 1
    angle = 0.25 * math.pi * (piece - is_arc) + np.where(is_arc, 0.5 * math.pi * frac, 0.0)
    direction = np.column_stack((np.cos(angle), np.sin(angle)))
    line_foot = start[piece] + frac[:, None] * (end[piece] - start[piece])
    arc_foot = start[piece] + corner * direction
    return np.where(is_arc[:, None], arc_foot, line_foot), direction


def _rounded_rect_sdf(xy, half_x, half_y, corner):
    """Signed distance (n,) of points xy (n, 2) to the rounded rectangle (negative inside)."""
    q = np.abs(xy) - [half_x - corner, half_y - corner]
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return outside + inside - corner


def _plateau_lattice(half_x, half_y, corner, spacing):
    """Equilateral lattice points (k, 2) strictly inside the plateau, rows along x.

    Rows are spaced so the plateau's long sides would be rows themselves; points within
    _PLATEAU_CLEARANCE * spacing of the edge are left out because the edge contour has its own.
    """
    n_rows = max(2, int(round(2.0 * half_y / (spacing * SQRT3_2))))
    rows_y = np.linspace(-half_y, half_y, n_rows + 1)[1:-1]
    n_half = int(math.ceil(half_x / spacing)) + 1
    base = spacing * np.arange(-n_half, n_half + 1, dtype=float)
    points = [
        np.column_stack((base + (0.5 * spacing if j % 2 else 0.0), np.full(len(base), y)))
        for j, y in enumerate(rows_y)
    ]
    points = np.concatenate(points) if points else np.zeros((0, 2))
    keep = _rounded_rect_sdf(points, half_x, half_y, corner) <= -_PLATEAU_CLEARANCE * spacing
    return points[keep]


def _jitter_plateau(points, half_x, half_y, corner, max_shift, margin, rng):
    """Jitter plateau lattice points (k, 2) by up to max_shift.

    A point that would come within `margin` of the plateau edge keeps its lattice position.
    """
    lo = np.array([-half_x, -half_y])
    moved = jitter_points(points, np.ones(len(points), dtype=bool), max_shift, rng, lo, -lo, 0.0)
    inside = _rounded_rect_sdf(moved, half_x, half_y, corner) <= -margin
    return np.where(inside[:, None], moved, points)
