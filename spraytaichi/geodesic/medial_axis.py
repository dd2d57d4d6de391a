"""Medial axes of source sets on triangle meshes, weighted and pruned (thesis Sec. 4.3, 4.4.1-4.4.2).

`medial_axis(surface, sources="boundary", *, weights=None, pruning=None)` -> `MedialAxis`, a graph of
points on the surface (face + barycentric coordinates) where shortest paths of equal length reach two
different parts of the source set (Sec. 4.3.2). `medial_axis_distance(surface, axis, weights=None)` is
the weighted distance function of the axis points (Eq. 4.1 / 4.4).

Method (Sec. 4.3.3: the medial axis of a contour approximated by the Voronoi diagram of a sampling of it,
without the Voronoi edges between neighbouring samples):
1. The sources are cut into pieces: each boundary loop (or user polyline) into pieces of about
   `piece_length` (default: the mean edge length) of arc length; a source point is a piece of its own.
2. One geodesic solve with every piece a source gives each vertex its (weighted) distance d and its
   nearest piece (the geodesic Voronoi partition of the pieces).
3. Each piece's own distance near a vertex w it owns is modelled by a virtual point source: the unit
   gradient g_w of d (averaged over the faces around w whose vertices are all owned by w's piece or its
   contour neighbours, where d is smooth) points away from the source, which sits at w - D g_w with D
   the unweighted distance at w. Its distance at a point x near w is
   sqrt(|x - w|^2 + 2 D g_w . (x - w) + D^2): exact for a point source in the plane, off by about
   |x - w|^2 / (2 D) for a straight source, i.e. O(h^2 / D) on an edge of length h. Close to the source
   (D below 3 edge lengths, blending up to 10) the model is D + |x - s| - |w - s| with straight-line
   distances to the piece and its neighbours, exact on a plane (see piece_distance).
4. On every mesh edge whose two vertices have nearest pieces a, b that are not contour neighbours, the
   axis point is where the two modelled weighted distances are equal (bisection along the edge). Pieces
   are neighbours when their gap along the contour is at most `neighbour_gap` (default 1.5 piece
   lengths), or when they belong to one loop and their sources are seen from the edge under less than
   `min_source_angle_deg` (default 60; the angle between the source directions at the edge's two ends):
   where Voronoi cells get thinner than an edge (towards a focal point, a disc's centre) a vertex can be
   owned by a piece two or three cells beyond its neighbour's. Pieces of different loops, polylines or
   points are never neighbours. In a face two such edge points are joined by a straight segment; a face
   with three crossing edges (three pieces, no two of them neighbours) gets a branching point where the
   three interpolated distances are equal, joined to its edge points. An edge point with no segment is
   dropped.
Voronoi edges between neighbouring pieces are dropped, and so are those that reach the contour, since
they are edges between neighbours (Fig. 4.3 (b)-(c)). An axis of a boundary therefore ends a little
before a convex corner (about neighbour_gap / sin(half the corner angle) away from it), and branches
whose sources are seen under less than min_source_angle_deg are left out: on a plane their slope (see
pruning) is above cos(30 deg) = 0.87, so slope pruning with any threshold below that removes them anyway.

Weights (Sec. 4.3.1): one additive weight per boundary loop, per polyline or per source point; the
distance is min_s (d(p, s) - w_s), so a larger weight moves the axis away from its source.

Pruning (Sec. 4.4.2): `MedialAxisPruning(rule="slope", threshold=t)` removes leaf branches (the chain of
axis segments from a degree-1 point to the next point of another degree than 2) whose quotient
(max distance - min distance) / branch length is above t (the thesis's criterion), repeated until no
leaf branch qualifies; a branch that is a whole component goes too, except in the component holding the
point farthest from the sources. On a plane a branch whose two nearest source points are seen from it
under the angle phi has the slope cos(phi / 2): the main axis of a strip has slope 0, the 45-degree
branch into a right-angled corner 0.71, the branches of a small notch (45 degrees from its mouth's
corners, then the parabola between its inner corner and the side) 0.71 rising towards 1, the axis of an
ellipse b / (a + b) on average. The default t = 0.5 keeps branches whose sources are seen under more
than 120 degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import GeodesicError

PRUNING_RULES = ("slope",)
BISECTION_STEPS = 40
# below BLEND_START mean edge lengths of distance a piece's field near a vertex is modelled by straight
# distances to the piece, above BLEND_END by the virtual point source (see piece_distance)
BLEND_START, BLEND_END = 3.0, 10.0
NEIGHBOUR_REACH = 2  # pieces each side whose union is modelled together (the field is smooth across them)
MIN_SOURCE_ANGLE_DEG = 60.0  # one loop's pieces seen under a smaller angle count as neighbours


@dataclass(frozen=True)
class MedialAxisPruning:
    """Pruning rule and threshold (Sec. 4.4.2); see the module docstring. rule: "slope"; threshold >= 0."""

    rule: str = "slope"
    threshold: float = 0.5

    def __post_init__(self):
        if self.rule not in PRUNING_RULES:
            raise GeodesicError(f"unknown medial axis pruning rule {self.rule!r}; allowed: {', '.join(PRUNING_RULES)}")
        if not (isinstance(self.threshold, (int, float)) and math.isfinite(self.threshold) and self.threshold >= 0):
            raise GeodesicError(f"pruning threshold must be a finite number >= 0, got {self.threshold!r}")


@dataclass(eq=False)
class SourcePieces:
    """The source cut into pieces. sources: what the geodesic solver gets (a list of (k, 3) polylines, or
    a (face (p,), barycentric (p, 3)) tuple of points); loop (p,) the loop, polyline or point each piece
    belongs to; start, end (p,) mm its arc-length range along its loop; loop_length (L,) mm and
    closed (L,) bool per loop; weight (p,) the additive weight of each piece; shapes: each piece's
    points, a (k, 3) polyline or a (1, 3) point."""

    sources: object
    loop: np.ndarray
    start: np.ndarray
    end: np.ndarray
    loop_length: np.ndarray
    closed: np.ndarray
    weight: np.ndarray
    shapes: list

    @property
    def count(self) -> int:
        return len(self.loop)

    def chord_distance(self, piece: np.ndarray, points: np.ndarray, reach: int = 0, rival=None,
                       gap: float = 0.0) -> np.ndarray:
        """Straight-line distance (k,) from points (k, 3) to pieces (k,) together with the `reach` pieces
        before and after them along their loop, leaving out those within `gap` mm along the contour of
        the pieces rival (k,) (whose own field is compared with this one)."""
        start, step = self.segments
        best = np.full(len(piece), np.inf)
        for offset in range(-reach, reach + 1):
            other = self.along(piece, offset)
            if offset and rival is not None:
                other = np.where(self.contour_gap(other, rival) > gap, other, piece)
            a, d = start[other], step[other]  # (k, S, 3)
            rel = points[:, None, :] - a
            t = np.clip((rel * d).sum(axis=2) / np.maximum((d * d).sum(axis=2), 1e-300), 0.0, 1.0)
            best = np.minimum(best, np.linalg.norm(rel - t[..., None] * d, axis=2).min(axis=1))
        return best

    def along(self, piece: np.ndarray, offset: int) -> np.ndarray:
        """The piece `offset` places after each piece (k,) on its loop (wrapping round a closed loop,
        stopping at the ends of an open one)."""
        first, count = self.loop_first[self.loop[piece]], self.loop_count[self.loop[piece]]
        index = piece - first + offset
        index = np.where(self.closed[self.loop[piece]], np.mod(index, count), np.clip(index, 0, count - 1))
        return first + index

    @cached_property
    def loop_first(self) -> np.ndarray:
        """(L,) the first piece of each loop (the pieces of a loop are consecutive)."""
        return np.searchsorted(self.loop, np.arange(len(self.loop_length)))

    @cached_property
    def loop_count(self) -> np.ndarray:
        """(L,) the number of pieces of each loop."""
        return np.bincount(self.loop, minlength=len(self.loop_length))

    @cached_property
    def segments(self) -> tuple[np.ndarray, np.ndarray]:
        """Every piece as segments start (p, S, 3) and step (p, S, 3), padded with its last segment (a
        point is one segment of zero length)."""
        count = max(max(len(shape) - 1, 1) for shape in self.shapes)
        start = np.empty((self.count, count, 3))
        step = np.zeros((self.count, count, 3))
        for p, shape in enumerate(self.shapes):
            n = max(len(shape) - 1, 1)
            start[p, :n] = shape[:-1] if len(shape) > 1 else shape
            step[p, :n] = shape[1:] - shape[:-1] if len(shape) > 1 else 0.0
            start[p, n:] = start[p, n - 1]
            step[p, n:] = step[p, n - 1]
        return start, step

    def nearest_points(self, piece: np.ndarray, points: np.ndarray) -> np.ndarray:
        """The point (k, 3) of each piece (k,) nearest in a straight line to points (k, 3)."""
        out = np.empty_like(points)
        for p in np.unique(piece).tolist():
            rows = np.flatnonzero(piece == p)
            shape = self.shapes[p]
            if len(shape) == 1:
                out[rows] = shape[0]
                continue
            start, step = shape[:-1], shape[1:] - shape[:-1]
            rel = points[rows, None, :] - start[None]
            t = np.clip((rel * step[None]).sum(axis=2) / np.maximum((step * step).sum(axis=1), 1e-300), 0.0, 1.0)
            foot = start[None] + t[..., None] * step[None]
            best = np.argmin(np.linalg.norm(points[rows, None, :] - foot, axis=2), axis=1)
            out[rows] = foot[np.arange(len(rows)), best]
        return out

    def contour_gap(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Arc length (mm) between pieces a and b (same shape) along their loop; inf on different loops."""
        a, b = np.asarray(a), np.asarray(b)
        same = self.loop[a] == self.loop[b]
        loop = self.loop[a]
        length = self.loop_length[loop]
        forward = self.start[b] - self.end[a]
        backward = self.start[a] - self.end[b]
        cyclic = np.minimum(np.mod(forward, length), np.mod(backward, length))
        gap = np.where(self.closed[loop], cyclic, np.maximum(np.maximum(forward, backward), 0.0))
        return np.where(same, np.maximum(gap, 0.0), np.inf)


@dataclass(eq=False)
class MedialAxis:
    """A medial axis graph on a surface.

    points (k, 3) mm; face (k,) int64 and barycentric (k, 3) the same points on the surface; edges (e, 2)
    int64 into points; distance (k,) the (weighted) distance to the sources there, the weight d(m, s(m))
    of Eq. 4.1; pieces (k, 2) the two source pieces the point separates (at a branching point the
    pair furthest apart along the contour); separation (k,) mm their gap along the contour (inf for
    different loops or point sources); edge_face (e,) the face each edge runs in; source: the
    SourcePieces; pruning: the MedialAxisPruning applied (or None); removed: a MedialAxis of what pruning
    removed (None without pruning); face_vertices (m, 3, 3): the corners of the surface's faces.
    """

    points: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    edges: np.ndarray
    distance: np.ndarray
    pieces: np.ndarray
    separation: np.ndarray
    edge_face: np.ndarray
    source: SourcePieces | None = None
    pruning: MedialAxisPruning | None = None
    removed: MedialAxis | None = field(default=None, repr=False)
    face_vertices: np.ndarray | None = field(default=None, repr=False)

    @property
    def count(self) -> int:
        return len(self.points)

    @property
    def degree(self) -> np.ndarray:
        """(k,) number of axis edges at each point (1: leaf, >= 3: branching point)."""
        return np.bincount(self.edges.ravel(), minlength=self.count) if len(self.edges) else np.zeros(self.count, int)

    @property
    def length(self) -> float:
        """Total length (mm) of the axis edges."""
        if not len(self.edges):
            return 0.0
        return float(np.linalg.norm(self.points[self.edges[:, 1]] - self.points[self.edges[:, 0]], axis=1).sum())

    def subset(self, keep: np.ndarray, keep_edges: np.ndarray | None = None) -> MedialAxis:
        """The axis restricted to points keep (k,) bool and the edges between them (only those of
        keep_edges (e,) bool where given)."""
        index = np.full(self.count, -1, dtype=np.int64)
        index[keep] = np.arange(int(keep.sum()))
        edges = index[self.edges].reshape(-1, 2)
        use = (edges >= 0).all(axis=1) if keep_edges is None else keep_edges & (edges >= 0).all(axis=1)
        return MedialAxis(self.points[keep], self.face[keep], self.barycentric[keep], edges[use], self.distance[keep],
                          self.pieces[keep], self.separation[keep], self.edge_face[use], self.source, self.pruning,
                          face_vertices=self.face_vertices)

    def samples(self, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Points along the axis edges no further apart than spacing mm (the edge ends included once):
        face (s,), barycentric (s, 3), and for each sample the axis points (s, 2) and weights (s, 2) that
        interpolate a value given per axis point linearly along its edge."""
        faces, barys = [self.face], [self.barycentric]
        ends = [np.column_stack([np.arange(self.count)] * 2)]
        mix = [np.column_stack([np.ones(self.count), np.zeros(self.count)])]
        if len(self.edges):
            p, q = self.points[self.edges[:, 0]], self.points[self.edges[:, 1]]
            count = np.maximum(np.ceil(np.linalg.norm(q - p, axis=1) / spacing).astype(int), 1)
            edge = np.repeat(np.arange(len(self.edges)), count - 1)
            t = (np.arange(len(edge)) - np.repeat(np.cumsum(count - 1) - (count - 1), count - 1) + 1) / \
                np.repeat(count, count - 1)
            where = p[edge] + t[:, None] * (q[edge] - p[edge])
            face = self.edge_face[edge]
            faces.append(face)
            barys.append(barycentric_in_faces(where, self.face_vertices[face]))
            ends.append(self.edges[edge])
            mix.append(np.column_stack([1.0 - t, t]))
        return np.concatenate(faces), np.concatenate(barys), np.concatenate(ends), np.concatenate(mix)


# --------------------------------------------------------------------------------------------------
# public functions


def medial_axis(surface, sources="boundary", *, weights=None, pruning: MedialAxisPruning | None = None,
                piece_length: float | None = None, neighbour_gap: float | None = None,
                min_source_angle_deg: float = MIN_SOURCE_ANGLE_DEG) -> MedialAxis:
    """Medial axis of `sources` on `surface` (a spraytaichi Surface); method: see the module docstring.

    sources: "boundary" (every boundary loop), a list of (k, 3) polylines on the surface (closed when the
    last point repeats the first), vertex indices (k,), or points (face (k,), barycentric (k, 3)).
    weights: additive weights, one per boundary loop (in surface.boundary_loops order), per polyline or
    per point; None for zero. pruning: None, or a MedialAxisPruning. piece_length: mm (default the mean
    edge length); neighbour_gap: mm (default 1.5 piece lengths). GeodesicError for bad input.
    """
    spacing = surface.mean_edge_length if piece_length is None else _positive("piece_length", piece_length)
    gap = 1.5 * spacing if neighbour_gap is None else _non_negative("neighbour_gap", neighbour_gap)
    angle = _non_negative("min_source_angle_deg", min_source_angle_deg)
    if angle >= 180.0:
        raise GeodesicError(f"min_source_angle_deg must be below 180, got {min_source_angle_deg!r}")
    pieces = source_pieces(surface, sources, weights, spacing)
    dist, owner = surface.geodesic_solver.solve(pieces.sources, weights=pieces.weight)
    blend = (BLEND_START * surface.mean_edge_length, BLEND_END * surface.mean_edge_length)
    axis = voronoi_axis(surface.vertices, surface.faces, dist, owner, pieces, gap, angle, blend)
    if pruning is None:
        return axis
    if not isinstance(pruning, MedialAxisPruning):
        raise GeodesicError(f"pruning must be None or a MedialAxisPruning, got {type(pruning).__name__}")
    return prune(axis, pruning)


def medial_axis_distance(surface, axis: MedialAxis, weights=None, *, spacing: float | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted distance function of the axis (Eq. 4.1, or 4.4 with weights): (values (n,), nearest axis
    point (n,)) with values(p) = min_m (d(p, m) - w(m)).

    weights (k,): w(m) per axis point, interpolated linearly along the axis edges; None takes
    w(m) = axis.distance = d(m, s(m)), for which values = -d_S (Eq. 4.2) wherever a shortest path from
    an axis point to the source runs through p. The axis is sampled along its edges every `spacing` mm
    (default a quarter of the mean edge length: a point next to the axis would see a sparse sampling
    as too far away). nearest: the axis point nearer to the sample that gives the minimum.
    """
    if axis.count == 0:
        raise GeodesicError("the medial axis has no points")
    w = axis.distance if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (axis.count,) or not np.isfinite(w).all():
        raise GeodesicError(f"weights must hold one finite number per axis point ({axis.count}), got shape {w.shape}")
    step = 0.25 * surface.mean_edge_length if spacing is None else _positive("spacing", spacing)
    face, bary, ends, mix = axis.samples(step)
    values, sample = surface.geodesic_solver.solve((face, bary), weights=(w[ends] * mix).sum(axis=1))
    row = np.maximum(sample, 0)
    nearest = np.where(sample >= 0, ends[row, np.argmax(mix[row], axis=1)], -1)
    return values, nearest


def source_pieces(surface, sources, weights, spacing: float) -> SourcePieces:
    """Cut `sources` (see medial_axis) into pieces of about `spacing` mm; GeodesicError for bad input."""
    if isinstance(sources, str):
        if sources != "boundary":
            raise GeodesicError(f"sources must be 'boundary', polylines or points, got the string {sources!r}")
        loops = surface.boundary_loops
        if not loops:
            raise GeodesicError(f"{surface.name}: the surface has no boundary, so it has no boundary medial axis")
        polylines = [surface.vertices[np.append(loop, loop[0])] for loop in loops]
        return _polyline_pieces(polylines, _weights(weights, len(polylines), "boundary loop"), spacing)
    if isinstance(sources, list) and sources and all(np.ndim(s) == 2 for s in sources):
        polylines = []
        for j, line in enumerate(sources):
            line = np.asarray(line, dtype=np.float64)
            if line.ndim != 2 or line.shape[1] != 3 or len(line) < 2 or not np.isfinite(line).all():
                raise GeodesicError(f"polyline {j} must be a finite (k, 3) array with k >= 2, got shape {line.shape}")
            polylines.append(line)
        return _polyline_pieces(polylines, _weights(weights, len(polylines), "polyline"), spacing)
    if isinstance(sources, tuple):
        if len(sources) != 2:
            raise GeodesicError("points must be a tuple (face (k,), barycentric (k, 3))")
        face = np.atleast_1d(np.asarray(sources[0]))
        bary = np.asarray(sources[1], dtype=np.float64).reshape(-1, 3)
    else:
        index = np.asarray(sources)
        if index.ndim != 1 or not len(index) or not np.issubdtype(index.dtype, np.integer):
            raise GeodesicError("sources must be 'boundary', a list of (k, 3) polylines, vertex indices (k,) or "
                                f"points (face, barycentric); got {type(sources).__name__}")
        if (index < 0).any() or (index >= surface.n_vertices).any():
            raise GeodesicError(f"source vertices must be in 0..{surface.n_vertices - 1}")
        face = surface.vertex_face[index]
        bary = (surface.faces[face] == index[:, None]).astype(np.float64)
    if len(face) < 2:
        raise GeodesicError(f"a medial axis needs at least two source points, got {len(face)}")
    count = len(face)
    zero = np.zeros(count)
    points = np.einsum("ki,kij->kj", bary, surface.vertices[surface.faces[face]])
    return SourcePieces((face.astype(np.int64), bary), np.arange(count), zero, zero, np.ones(count),
                        np.zeros(count, dtype=bool), _weights(weights, count, "source point"),
                        [point[None] for point in points])


def voronoi_axis(vertices, faces, dist, owner, pieces: SourcePieces, neighbour_gap: float,
                 min_source_angle_deg: float, blend: tuple[float, float]) -> MedialAxis:
    """Medial axis (unpruned) from the Voronoi partition of the pieces: steps 3-4 of the module docstring.

    vertices (n, 3), faces (m, 3), dist (n,) weighted distance, owner (n,) nearest piece (-1: none),
    blend: the distances (mm) between which the piece models pass from straight to virtual point source.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    unweighted = dist + np.where(owner >= 0, pieces.weight[np.maximum(owner, 0)], 0.0)
    direction = source_directions(vertices, faces, unweighted, owner, pieces, neighbour_gap)
    edges, face_edges = edge_table(faces, len(vertices))
    u, v = edges[:, 0], edges[:, 1]
    a, b = owner[u], owner[v]
    valid = (a >= 0) & (b >= 0) & (a != b)
    gap = np.full(len(edges), np.inf)
    gap[valid] = pieces.contour_gap(a[valid], b[valid])
    # pieces of one loop whose sources are seen from the edge under less than min_source_angle_deg (the
    # angle between the source directions at its two ends) count as neighbours too: where Voronoi cells
    # get thinner than the edges (towards a focal point, a disc's centre) a vertex can be owned by a
    # piece two or three cells beyond its neighbour's. Such a branch has the slope cos(angle / 2) > 0.87.
    same_loop = np.zeros(len(edges), dtype=bool)
    same_loop[valid] = pieces.loop[a[valid]] == pieces.loop[b[valid]]
    narrow = same_loop & ((direction[u] * direction[v]).sum(axis=1) > math.cos(math.radians(min_source_angle_deg)))
    valid &= (gap > neighbour_gap) & ~narrow
    crossing = np.flatnonzero(valid)
    t, value = _edge_crossings(vertices, u[crossing], v[crossing], unweighted, direction, pieces, owner, blend,
                               neighbour_gap)
    point_of_edge = np.full(len(edges), -1, dtype=np.int64)
    point_of_edge[crossing] = np.arange(len(crossing))
    # a face holding each crossing edge, and the barycentric coordinates of the crossing in it
    edge_face = np.empty(len(edges), dtype=np.int64)
    edge_corner = np.empty(len(edges), dtype=np.int64)
    for corner in range(3):
        edge_face[face_edges[:, corner]] = np.arange(len(faces))
        edge_corner[face_edges[:, corner]] = corner
    f_cross = edge_face[crossing]
    c_cross = edge_corner[crossing]
    bary_cross = np.zeros((len(crossing), 3))
    starts_at_u = faces[f_cross, c_cross] == u[crossing]
    t_first = np.where(starts_at_u, t, 1.0 - t)  # parameter from the face's corner c towards corner c + 1
    bary_cross[np.arange(len(crossing)), c_cross] = 1.0 - t_first
    bary_cross[np.arange(len(crossing)), (c_cross + 1) % 3] = t_first
    pair_cross = np.sort(np.column_stack([a[crossing], b[crossing]]), axis=1)
    # faces: two crossing edges -> a segment; three crossing edges (three pieces, no two of them
    # neighbours) -> a branching point joined to the three. A face whose third piece is a contour
    # neighbour of one of the other two has two crossings and gets a segment: the two neighbours' fields
    # are nearly equal there, so a point where all three are equal would be ill-determined.
    face_owner = owner[faces]
    has = point_of_edge[face_edges] >= 0  # (m, 3)
    n_cross = has.sum(axis=1)
    two = np.flatnonzero(n_cross == 2)
    seg_pairs = point_of_edge[face_edges[two]][has[two]].reshape(-1, 2)
    triple = np.flatnonzero(n_cross == 3)
    seg_faces = [two] + [triple[has[triple, c]] for c in range(3)]
    t_bary, t_value = _triple_points(vertices, faces[triple], unweighted, direction, pieces, owner, blend,
                                     neighbour_gap)
    t_points = np.einsum("ki,kij->kj", t_bary, vertices[faces[triple]])
    t_pieces, t_sep = _triple_pairs(face_owner[triple], pieces)
    base = len(crossing)
    tri_edges = [np.column_stack([point_of_edge[face_edges[triple, c]], base + np.arange(len(triple))])
                 [has[triple, c]] for c in range(3)]
    all_edges = np.concatenate([seg_pairs] + tri_edges).astype(np.int64).reshape(-1, 2)
    points = np.concatenate([np.einsum("ki,kij->kj", bary_cross, vertices[faces[f_cross]]), t_points])
    pair = np.concatenate([pair_cross, t_pieces]).astype(np.int64).reshape(-1, 2)
    separation = np.concatenate([pieces.contour_gap(pair_cross[:, 0], pair_cross[:, 1]), t_sep])
    axis = MedialAxis(points=points, face=np.concatenate([f_cross, triple]).astype(np.int64),
                      barycentric=np.concatenate([bary_cross, t_bary]), edges=all_edges,
                      distance=np.concatenate([value, t_value]), pieces=pair, separation=separation,
                      edge_face=np.concatenate(seg_faces).astype(np.int64), source=pieces,
                      face_vertices=vertices[faces])
    # a crossing whose two faces have no other crossing is no curve (noise where a branch ends); it is
    # dropped unless nothing else is left (the centre of a disc on a coarse mesh)
    connected = axis.degree > 0
    return axis.subset(connected) if connected.any() else axis


def source_directions(vertices, faces, dist, owner, pieces: SourcePieces, neighbour_gap: float) -> np.ndarray:
    """Unit gradient (n, 3) of the distance at every vertex, pointing away from its nearest piece.

    Averaged (area-weighted) over the faces around the vertex whose three nearest pieces are equal or
    contour neighbours (there the distance is smooth); a vertex without such a face takes the mean of
    the straight direction from the nearest point of its piece (projected into its tangent plane).
    """
    from .fields import face_gradients

    face_owner = owner[faces]
    clean = (face_owner >= 0).all(axis=1)
    for i, j in ((0, 1), (1, 2), (0, 2)):
        pa, pb = face_owner[clean, i], face_owner[clean, j]
        close = (pa == pb) | (pieces.contour_gap(pa, pb) <= neighbour_gap)
        clean[np.flatnonzero(clean)[~close]] = False
    finite = np.where(np.isfinite(dist), dist, 0.0)
    grad = face_gradients(vertices, faces, finite)
    area = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                                         vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1)
    weighted = grad * (area * clean)[:, None]
    total = np.zeros((len(vertices), 3))
    for corner in range(3):
        np.add.at(total, faces[:, corner], weighted)
    direction = _unit_or_zero(total)
    # where thin Voronoi cells meet (near focal points) no face is clean: there the direction is the
    # straight one from the nearest point of the piece, in the vertex's tangent plane (exact on a plane)
    missing = np.flatnonzero(~direction.any(axis=1) & (owner >= 0))
    if len(missing):
        normal = np.zeros((len(vertices), 3))
        face_normal = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
        for corner in range(3):
            np.add.at(normal, faces[:, corner], face_normal)
        normal = _unit_or_zero(normal[missing])
        away = vertices[missing] - pieces.nearest_points(owner[missing], vertices[missing])
        away -= (away * normal).sum(axis=1, keepdims=True) * normal
        direction[missing] = _unit_or_zero(away)
    return direction


def prune(axis: MedialAxis, pruning: MedialAxisPruning) -> MedialAxis:
    """The axis after removing leaf branches by the slope rule (module docstring); `removed` holds the rest."""
    keep_point = np.ones(axis.count, dtype=bool)
    keep_edge = np.ones(len(axis.edges), dtype=bool)
    deepest = int(np.argmax(axis.distance)) if axis.count else -1
    while True:
        branches = leaf_branches(axis.count, axis.edges, keep_edge)
        removed_any = False
        for branch_points, branch_edges, whole_component in branches:
            if whole_component and deepest in branch_points:
                continue
            d = axis.distance[branch_points]
            segment = axis.points[axis.edges[branch_edges, 1]] - axis.points[axis.edges[branch_edges, 0]]
            length = float(np.linalg.norm(segment, axis=1).sum())
            slope = (d.max() - d.min()) / length if length > 0 else math.inf
            if slope > pruning.threshold:
                keep_edge[branch_edges] = False
                # the last point is where the branch joins the rest (unless the branch is all there is)
                keep_point[branch_points if whole_component else branch_points[:-1]] = False
                removed_any = True
        if not removed_any:
            break
    kept = axis.subset(keep_point, keep_edge)
    kept.pruning = pruning
    removed_points = ~keep_point
    removed_points[axis.edges[~keep_edge].ravel()] = True
    removed = axis.subset(removed_points, ~keep_edge)
    kept.removed = removed
    return kept


def leaf_branches(count: int, edges: np.ndarray, live: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """Leaf branches of the graph (edges (e, 2) where live (e,)): for each degree-1 point the chain of
    points (leaf first, the first point of degree != 2 last) and of edges walked, and whether the walk
    ended in another leaf (the branch is a whole component)."""
    live_edges = np.flatnonzero(live)
    degree = np.bincount(edges[live_edges].ravel(), minlength=count)
    neighbours: list[list[tuple[int, int]]] = [[] for _ in range(count)]
    for e in live_edges.tolist():
        p, q = int(edges[e, 0]), int(edges[e, 1])
        neighbours[p].append((q, e))
        neighbours[q].append((p, e))
    out, seen_leaf = [], set()
    for leaf in np.flatnonzero(degree == 1).tolist():
        if leaf in seen_leaf:
            continue
        chain, chain_edges, previous, current = [leaf], [], -1, leaf
        while True:
            step = [(q, e) for q, e in neighbours[current] if e != previous]
            if not step:
                break
            q, e = step[0]
            chain.append(q)
            chain_edges.append(e)
            previous, current = e, q
            if degree[q] != 2:
                break
        whole = degree[current] == 1
        if whole:
            seen_leaf.add(current)
        out.append((np.asarray(chain, dtype=np.int64), np.asarray(chain_edges, dtype=np.int64), bool(whole)))
    return out


# --------------------------------------------------------------------------------------------------
# helpers


def piece_distance(pieces: SourcePieces, piece, owner_vertex, points, vertices, unweighted, direction,
                   blend: tuple[float, float], rival, gap: float) -> np.ndarray:
    """Unweighted distance (k,) of pieces (k,) at points (k, 3) near vertices owner_vertex (k,) that they
    own, modelled from the vertex's exact distance D and source direction g (step 3 of the module
    docstring): the virtual point source, sqrt(|x - w|^2 + 2 D g . (x - w) + D^2), blended for small D
    with D + |x - s| - |w - s| (s: the piece and its NEIGHBOUR_REACH neighbours each side that are not
    within `gap` of the rival piece (k,) it is compared with; straight-line distances), which is exact on
    a plane and close on a gently curved part where D is small. The weight of the first is 0 below
    blend[0] mm, 1 above blend[1] mm and linear between."""
    w = vertices[owner_vertex]
    d = unweighted[owner_vertex]
    e = points - w
    point_model = np.sqrt(np.maximum((e * e).sum(axis=1) + 2.0 * d * (direction[owner_vertex] * e).sum(axis=1) + d * d,
                                     0.0))
    alpha = np.clip((d - blend[0]) / max(blend[1] - blend[0], 1e-300), 0.0, 1.0)
    near = alpha < 1.0
    if not near.any():
        return point_model
    straight = d[near] + pieces.chord_distance(piece[near], points[near], NEIGHBOUR_REACH, rival[near], gap) - \
        pieces.chord_distance(piece[near], w[near], NEIGHBOUR_REACH, rival[near], gap)
    out = point_model.copy()
    out[near] = alpha[near] * point_model[near] + (1.0 - alpha[near]) * straight
    return out


def _edge_crossings(vertices, u, v, unweighted, direction, pieces: SourcePieces, owner, blend, gap):
    """Parameter t (k,) along edges u -> v where the modelled weighted distances of the pieces owning
    u and v are equal, and the distance there (k,)."""
    a, b = owner[u], owner[v]
    e = vertices[v] - vertices[u]

    def difference(t):
        x = vertices[u] + t[:, None] * e
        field_a = piece_distance(pieces, a, u, x, vertices, unweighted, direction, blend, b, gap) - pieces.weight[a]
        field_b = piece_distance(pieces, b, v, x, vertices, unweighted, direction, blend, a, gap) - pieces.weight[b]
        return field_a - field_b, 0.5 * (field_a + field_b)

    lo, hi = np.zeros(len(u)), np.ones(len(u))
    below_at_start = difference(lo)[0] <= 0.0
    above_at_end = difference(hi)[0] >= 0.0
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        a_first = difference(mid)[0] <= 0.0
        lo = np.where(a_first, mid, lo)
        hi = np.where(a_first, hi, mid)
    t = 0.5 * (lo + hi)
    # where the models contradict the solve at an end (round-off, coarse gradients), the crossing is that end
    t = np.where(~below_at_start, 0.0, np.where(~above_at_end, 1.0, t))
    return t, difference(t)[1]


def _triple_points(vertices, tri, unweighted, direction, pieces: SourcePieces, owner, blend, gap):
    """Barycentric coordinates (k, 3) of the point of faces tri (k, 3) whose three vertices have three
    different pieces where the three pieces' interpolated weighted distances are equal (clamped into the
    face), and the distance there (k,)."""
    k = len(tri)
    values = np.empty((k, 3, 3))  # values[f, piece of corner p, at corner q]
    for p in range(3):
        piece = owner[tri[:, p]]
        for q in range(3):
            if q == p:
                values[:, p, q] = unweighted[tri[:, p]] - pieces.weight[piece]
            else:
                rival = owner[tri[:, q]]
                values[:, p, q] = piece_distance(pieces, piece, tri[:, p], vertices[tri[:, q]], vertices, unweighted,
                                                 direction, blend, rival, gap) - pieces.weight[piece]
    # linear in barycentric (l0, l1, l2 = 1 - l0 - l1): f_p = values[p, 2] + l0 (values[p, 0] - values[p, 2])
    # + l1 (values[p, 1] - values[p, 2]); solve f_0 = f_1 = f_2
    diff1 = values[:, 0] - values[:, 1]
    diff2 = values[:, 0] - values[:, 2]
    matrix = np.stack([np.stack([diff1[:, 0] - diff1[:, 2], diff1[:, 1] - diff1[:, 2]], axis=1),
                       np.stack([diff2[:, 0] - diff2[:, 2], diff2[:, 1] - diff2[:, 2]], axis=1)], axis=1)
    rhs = -np.stack([diff1[:, 2], diff2[:, 2]], axis=1)
    det = np.linalg.det(matrix) if k else np.zeros(0)
    ok = np.abs(det) > 1e-12
    solution = np.full((k, 2), 1.0 / 3.0)
    if ok.any():
        solution[ok] = np.linalg.solve(matrix[ok], rhs[ok][:, :, None])[:, :, 0]
    bary = np.column_stack([solution, 1.0 - solution.sum(axis=1)])
    bary = np.clip(bary, 0.0, None)
    bary /= np.where(bary.sum(axis=1, keepdims=True) > 0, bary.sum(axis=1, keepdims=True), 1.0)
    bary[bary.sum(axis=1) == 0] = 1.0 / 3.0
    value = np.einsum("kq,kpq->kp", bary, values).mean(axis=1)
    return bary, value


def _triple_pairs(face_owner, pieces: SourcePieces):
    """For faces with three different pieces (k, 3): the pair furthest apart along the contour (k, 2),
    sorted, and its gap (k,)."""
    options = [(0, 1), (1, 2), (0, 2)]
    gaps = np.stack([pieces.contour_gap(face_owner[:, i], face_owner[:, j]) for i, j in options], axis=1)
    best = np.argmax(np.where(np.isinf(gaps), np.finfo(float).max, gaps), axis=1) if len(face_owner) else \
        np.zeros(0, dtype=np.int64)
    first = np.array([i for i, _ in options])[best]
    second = np.array([j for _, j in options])[best]
    rows = np.arange(len(face_owner))
    pair = np.sort(np.column_stack([face_owner[rows, first], face_owner[rows, second]]), axis=1)
    return pair, gaps[rows, best]


def _polyline_pieces(polylines, weights, spacing: float) -> SourcePieces:
    """Cut each polyline (closed when its last point repeats the first) into pieces of about `spacing`."""
    lines, loop, start, end, lengths, closed, weight = [], [], [], [], [], [], []
    for j, points in enumerate(polylines):
        step = np.linalg.norm(np.diff(points, axis=0), axis=1)
        total = float(step.sum())
        if total <= 0:
            raise GeodesicError(f"polyline {j} has zero length")
        is_closed = bool(np.linalg.norm(points[-1] - points[0]) <= 1e-9 * total)
        count = max(3 if is_closed else 1, int(round(total / spacing)))
        arc = np.concatenate([[0.0], np.cumsum(step)])
        if is_closed:
            # cut half a piece after the first point, so pieces centre on the loop's vertices where the
            # boundary spacing matches (no vertex column ties between two pieces)
            points = np.concatenate([points, points[1:]])
            arc = np.concatenate([arc, total + arc[1:]])
            cuts = 0.5 * total / count + total / count * np.arange(count + 1)
        else:
            cuts = total / count * np.arange(count + 1)
        for k in range(count):
            lo, hi = cuts[k], cuts[k + 1]
            inner = np.flatnonzero((arc > lo) & (arc < hi))
            ends = [_point_at(points, arc, lo), _point_at(points, arc, hi)]
            lines.append(np.concatenate([ends[0][None], points[inner], ends[1][None]]))
            loop.append(j)
            start.append(lo)
            end.append(hi)
            weight.append(weights[j])
        lengths.append(total)
        closed.append(is_closed)
    return SourcePieces(lines, np.asarray(loop, dtype=np.int64), np.asarray(start), np.asarray(end),
                        np.asarray(lengths), np.asarray(closed, dtype=bool), np.asarray(weight, dtype=np.float64),
                        lines)


def _point_at(points, arc, s: float) -> np.ndarray:
    """The point at arc length s along the polyline points (k, 3) with cumulative lengths arc (k,)."""
    i = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(arc) - 2))
    span = arc[i + 1] - arc[i]
    t = 0.0 if span <= 0 else (s - arc[i]) / span
    return points[i] + t * (points[i + 1] - points[i])


def _weights(weights, count: int, what: str) -> np.ndarray:
    """(count,) float64 weights (zeros for None), or GeodesicError."""
    if weights is None:
        return np.zeros(count)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(w) != count or not np.isfinite(w).all():
        raise GeodesicError(f"weights must be {count} finite numbers (one per {what}), got {np.shape(weights)}")
    return w


def _unit_or_zero(vectors: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(vectors, axis=1, keepdims=True)
    return np.divide(vectors, norm, out=np.zeros_like(vectors), where=norm > 1e-12)


def edge_table(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges (E, 2), sorted per row, and the edge of each face corner i, (v_i, v_i+1): (m, 3)
    (what metric.unique_edges gives, through one integer key per edge, several times faster)."""
    first = faces.ravel()
    second = np.roll(faces, -1, axis=1).ravel()
    key = np.minimum(first, second) * np.int64(n_vertices) + np.maximum(first, second)
    unique, inverse = np.unique(key, return_inverse=True)
    return np.column_stack([unique // n_vertices, unique % n_vertices]), inverse.reshape(faces.shape)


def barycentric_in_faces(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (k, 3) of points (k, 3) in the planes of triangles (k, 3, 3), clipped to
    the triangles."""
    e1, e2 = triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    q = points - triangles[:, 0]
    g11, g12, g22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    r1, r2 = (q * e1).sum(1), (q * e2).sum(1)
    det = g11 * g22 - g12 * g12
    bary = np.column_stack([np.zeros(len(points)), (g22 * r1 - g12 * r2) / det, (g11 * r2 - g12 * r1) / det])
    bary[:, 0] = 1.0 - bary[:, 1] - bary[:, 2]
    bary = np.clip(bary, 0.0, None)
    return bary / bary.sum(axis=1, keepdims=True)


def _positive(name: str, value) -> float:
    value = _non_negative(name, value)
    if value == 0:
        raise GeodesicError(f"{name} must be > 0, got {value!r}")
    return value


def _non_negative(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or \
            not math.isfinite(value) or value < 0:
        raise GeodesicError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)
