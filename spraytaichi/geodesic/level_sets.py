"""Isolines of a vertex function by marching triangles (thesis Sec. 3.3.3).

The function is linear on each triangle, so its level set phi = t crosses an edge (a, b) at most once,
at the fraction lambda = (t - phi_a) / (phi_b - phi_a) from a, and a triangle whose vertices are not all
on one side holds one straight piece joining two crossed edges. The pieces of all triangles link up
through their shared edges into polylines: open ones end on boundary edges, closed ones are loops.

Every polyline is oriented so that the function grows to its left (seen from the side the normals point
to), which gives a zigzag or a spiral a consistent sense of travel. Each point carries the face it lies
in and its barycentric coordinates there (a point on an edge belongs to two faces; it is given in the face
of the piece that leaves it, the last point of an open line in the face of the piece that enters it), and
the surface normal interpolated from the vertex normals.

Vertices whose value equals t exactly count as below the level, so the level set never runs along an
edge; points that coincide (a level through a vertex) are merged.

All levels are marched in one vectorised pass: the crossed (level, face) pairs come from each face's value
range against the sorted levels, and the pieces are linked into lines by pointer jumping over the
crossings (level, edge), with no Python loop over levels or points. The result is the same, bit for bit,
as walking each level from edge to edge (`walked_level_isolines`, still used for a level that crosses a
non-manifold edge).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GeodesicError
from ..surface import operators


@dataclass
class Isoline:
    """One connected piece of a level set.

    value: the iso-value; points (k, 3) mm in travel order (a closed line does not repeat its first point);
    face (k,) int64 and bary (k, 3) locate each point on the mesh; normals (k, 3) unit surface normals;
    closed: True for a loop.
    """

    value: float
    points: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    normals: np.ndarray
    closed: bool
    on_surface: np.ndarray | None = None  # (k,) bool; False for points moved off the mesh by a path planner
    source: Isoline | None = None  # the isoline this one was copied from, for copies made by path planners

    def __post_init__(self):
        if self.on_surface is None:
            self.on_surface = np.ones(len(self.points), dtype=bool)

    def __len__(self) -> int:
        return len(self.points)

    @property
    def length(self) -> float:
        """Length in mm, including the closing segment of a loop."""
        points = np.vstack([self.points, self.points[:1]]) if self.closed else self.points
        return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def edge_table(faces: np.ndarray, *, across: bool = False) -> tuple:
    """Undirected edges and each face's edges.

    faces (m, 3) -> edges (e, 2) int64 with edges[:, 0] < edges[:, 1], face_edges (m, 3) int64 where
    face_edges[f, k] is the edge from corner k to corner (k + 1) % 3 of face f; with across=True also
    face_across(face_edges, e) (m, 3), which `isolines` uses to link its pieces (compute it once per mesh).
    """
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges, inverse = operators.unique_index_pairs(np.sort(half, axis=1), return_inverse=True)
    face_edges = np.ascontiguousarray(inverse.ravel().reshape(3, len(faces)).T, dtype=np.int64)
    if across:
        return edges.astype(np.int64), face_edges, face_across(face_edges, len(edges))
    return edges.astype(np.int64), face_edges


def face_across(face_edges: np.ndarray, n_edges: int) -> np.ndarray:
    """(m, 3) int64: the face beyond edge face_edges[f, k] of each face f, -1 where that edge has no other
    face (the boundary), -2 where it has three or more (a non-manifold edge)."""
    flat = np.asarray(face_edges, dtype=np.int64).ravel()
    owner = np.repeat(np.arange(len(face_edges), dtype=np.int64), 3)
    count = np.bincount(flat, minlength=n_edges)[flat]
    # the two faces of an edge sum to `total`: the other one is total minus this one (float sums of integers
    # below 2^53 are exact)
    total = np.bincount(flat, weights=owner, minlength=n_edges)[flat].astype(np.int64)
    return np.where(count == 2, total - owner, np.where(count == 1, -1, -2)).reshape(-1, 3)


def isolines(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray, iso_values, *,
             vertex_normals: np.ndarray | None = None, edges: tuple | None = None) -> list[Isoline]:
    """All isolines of `values` at each iso-value, in the order of `iso_values`.

    vertices (n, 3) mm; faces (m, 3) counter-clockwise seen from the side the normals point to;
    values (n,) finite; iso_values: a number or a sequence of numbers, each inside the range of values;
    vertex_normals (n, 3) (default: angle-weighted normals of the mesh); edges: edge_table(faces) or
    edge_table(faces, across=True), to reuse it over many calls on one mesh (default: computed; the
    second form also saves computing face_across on every call).
    Returns a flat list of Isoline (several per iso-value where the level set has several pieces).
    Raises GeodesicError for non-finite values or an iso-value outside [min(values), max(values)].
    """
    return _all_levels_isolines(*_checked_input(vertices, faces, values, iso_values, vertex_normals, edges))


def packed_isolines(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray, iso_values, *,
                    vertex_normals: np.ndarray | None = None, edges: tuple | None = None) -> PackedIsolines | None:
    """isolines(...) as one PackedIsolines (the same lines, points and values, without an Isoline object per
    line), or None where some level crosses a non-manifold edge (then use `isolines`). Arguments and errors as
    in `isolines`."""
    vertices, faces, values, levels, edges, face_edges, across, vertex_normals = _checked_input(
        vertices, faces, values, iso_values, vertex_normals, edges)
    pieces = _level_pieces(values, faces, levels, face_edges)
    successor, bad = _link_pieces(pieces, face_edges, across)
    if bad.any():
        return None
    return _packed_chains(vertices, faces, values, levels, edges, vertex_normals, pieces, successor)


def _checked_input(vertices, faces, values, iso_values, vertex_normals, edges):
    """The arguments of `isolines` as arrays, checked: vertices, faces, values, levels, edges, face_edges,
    across, vertex_normals."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (len(vertices),):
        raise GeodesicError(f"isolines need one value per vertex: got shape {values.shape} for {len(vertices)} vertices")
    if not np.isfinite(values).all():
        bad = int(np.flatnonzero(~np.isfinite(values))[0])
        raise GeodesicError(f"isolines need finite values; vertex {bad} has {values[bad]} "
                            "(an unreachable vertex of a distance field?)")
    levels = np.atleast_1d(np.asarray(iso_values, dtype=np.float64))
    low, high = float(values.min()), float(values.max())
    outside = levels[(levels < low) | (levels > high) | ~np.isfinite(levels)]
    if len(outside):
        raise GeodesicError(f"iso-value {outside[0]:.6g} is outside the function's range [{low:.6g}, {high:.6g}]")
    if vertex_normals is None:
        vertex_normals = operators.vertex_normals(vertices, faces)
    vertex_normals = np.asarray(vertex_normals, dtype=np.float64)
    if edges is None:
        edges = edge_table(faces, across=True)
    edge_list, face_edges = edges[0], edges[1]
    across = edges[2] if len(edges) > 2 else face_across(face_edges, len(edge_list))
    return vertices, faces, values, levels, edge_list, face_edges, across, vertex_normals


@dataclass
class PackedIsolines:
    """The isolines of one `isolines` call (in the same order) as one block of points: points (P, 3), face (P,),
    bary (P, 3) and normals (P, 3) as in Isoline, line after line; half_edge (P,) the half-edge 3 f + k the
    point lies on (the edge from corner k to k + 1 of its face f); start (L + 1,): line i is rows
    start[i]:start[i + 1]; level (L,) the index of its iso-value, value (L,) the iso-value, closed (L,) bool."""

    points: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    normals: np.ndarray
    half_edge: np.ndarray
    start: np.ndarray
    level: np.ndarray
    value: np.ndarray
    closed: np.ndarray

    def __len__(self) -> int:
        return len(self.level)

    def lines(self) -> list[Isoline]:
        """The Isolines, each a slice of the block's arrays (its own rows)."""
        on_surface = np.ones(len(self.points), dtype=bool)
        bounds = self.start.tolist()
        return [Isoline(value=value, points=self.points[lo:hi], face=self.face[lo:hi], bary=self.bary[lo:hi],
                        normals=self.normals[lo:hi], closed=closed, on_surface=on_surface[lo:hi])
                for value, closed, lo, hi in zip(self.value.tolist(), self.closed.tolist(), bounds[:-1], bounds[1:])]


def _all_levels_isolines(vertices, faces, values, levels, edges, face_edges, across, vertex_normals) -> list[Isoline]:
    """The isolines of every level in one vectorised pass; the lines of level i come before those of i + 1.

    Each crossed (level, face) pair is a piece from its entry edge to its exit edge; the piece after it is
    the one of the same level in the face beyond its exit edge (`face_across`), found by index arithmetic.
    On a manifold mesh the pieces form disjoint chains and loops, ranked here by pointer jumping instead of
    walked one by one. A level where some crossing is entered or left twice (a non-manifold edge, or two
    faces whose orientations disagree) is walked by `walked_level_isolines` instead, which is what the
    vectorised pass reproduces exactly.
    """
    pieces = _level_pieces(values, faces, levels, face_edges)
    successor, bad = _link_pieces(pieces, face_edges, across)
    by_level = [[] for _ in levels]
    bad_levels = np.unique(pieces.level[bad])
    for level_index in bad_levels:
        by_level[level_index] = walked_level_isolines(vertices, faces, values, float(levels[level_index]), edges,
                                                face_edges, vertex_normals)
    if len(bad_levels):
        good = ~np.isin(pieces.level, bad_levels)
        renumber = np.cumsum(good) - 1
        successor = np.where(successor >= 0, renumber[np.maximum(successor, 0)], -1)[good]
        pieces = pieces.subset(good)
    if len(successor):
        packed = _packed_chains(vertices, faces, values, levels, edges, vertex_normals, pieces, successor)
        for level_index, line in zip(packed.level.tolist(), packed.lines()):
            by_level[level_index].append(line)
    return [line for lines in by_level for line in lines]


@dataclass
class _Pieces:
    """The crossed (level, face) pairs, in the order of their face, then of their level's rank among the sorted
    levels: level index (c,), rank (c,), face (c,), entry and exit edges (c,) and half-edges 3 face + corner
    (c,); per face (m,) the first piece (start) and the rank of its lowest level (first)."""

    level: np.ndarray
    rank: np.ndarray
    face: np.ndarray
    entry: np.ndarray
    exit: np.ndarray
    entry_half: np.ndarray
    exit_half: np.ndarray
    start: np.ndarray | None = None
    first: np.ndarray | None = None

    def subset(self, keep: np.ndarray) -> _Pieces:
        """The pieces where keep (c,) is True (without the per-face lookup, which no longer applies)."""
        return _Pieces(*(getattr(self, name)[keep] for name in
                         ("level", "rank", "face", "entry", "exit", "entry_half", "exit_half")))


def _level_pieces(values, faces, levels, face_edges) -> _Pieces:
    """Every crossed (level, face) pair as a piece, its entry and exit edges chosen so that the function grows
    to the left, as in `walked_level_isolines`.

    A face is crossed at level t when min <= t < max over its corners (corners equal to t count as below).
    Both tests are made on ranks: with the levels sorted, a value v is above the level of rank s exactly when
    more than s levels lie below v, and a face's lowest and highest corner have the lowest and highest rank.
    """
    order = np.argsort(levels, kind="stable")
    # (n,) how many levels lie below each value, in a small integer type: the gathers and comparisons over
    # all faces move less memory (for one level: 1 where the value is above it)
    if len(levels) == 1:
        rank_of_vertex = (values > levels[0]).astype(np.int8)
    else:
        rank_of_vertex = np.searchsorted(levels[order], values, side="left")
        rank_of_vertex = rank_of_vertex.astype(np.int8 if len(levels) < 127 else np.int64)
    corner_rank = np.take(rank_of_vertex, faces)  # (m, 3)
    by_corner = corner_rank.T.copy()  # (3, m): contiguous columns compare several times faster
    first = np.minimum(np.minimum(by_corner[0], by_corner[1]), by_corner[2])
    stop = np.maximum(np.maximum(by_corner[0], by_corner[1]), by_corner[2])
    count = stop - first
    if count.max(initial=0) <= 1:  # at most one level per face (levels further apart than faces are wide)
        face = np.flatnonzero(count.astype(bool))
        start = np.zeros(len(faces), dtype=np.int64)
        start[face] = np.arange(len(face))
        rank = first[face].astype(np.int64)
    else:
        count = count.astype(np.int64)
        start = np.cumsum(count) - count
        face = np.repeat(np.arange(len(faces), dtype=np.int64), count)
        rank = np.arange(len(face)) - np.repeat(start - first, count)
    flags = np.take(corner_rank, face, axis=0) > rank[:, None]  # (c, 3) corners above the level
    lone = _lone_corner(flags)
    lone_above = flags.ravel()[3 * np.arange(len(face)) + lone]
    # around a lone corner above, the piece runs from the corner's outgoing edge to its incoming edge
    before = (lone + 2) % 3
    entry_half = 3 * face + np.where(lone_above, lone, before)
    exit_half = 3 * face + np.where(lone_above, before, lone)
    flat = face_edges.ravel()
    return _Pieces(order[rank].astype(np.int64), rank, face, flat[entry_half], flat[exit_half], entry_half,
                   exit_half, start, first)


def _link_pieces(pieces: _Pieces, face_edges, across) -> tuple[np.ndarray, np.ndarray]:
    """successor (c,): the piece entered through each piece's exit edge (-1 at the boundary), and bad (c,) bool:
    pieces whose level cannot be linked this way (they enter and leave through one edge, touch an edge of
    three or more faces, or share an edge with a piece that enters, or leaves, through it too)."""
    beyond = across.ravel()
    beyond_exit, beyond_entry = beyond[pieces.exit_half], beyond[pieces.entry_half]
    bad = (pieces.entry == pieces.exit) | (beyond_exit == -2) | (beyond_entry == -2)
    successor = np.full(len(pieces.face), -1, dtype=np.int64)
    # the piece of the same level in face g: pieces of g are stored by rank from rank first[g] on
    out = np.flatnonzero(beyond_exit >= 0)
    g = beyond_exit[out]
    following = pieces.start[g] + pieces.rank[out] - pieces.first[g]
    successor[out] = following
    bad[out] |= pieces.entry[following] != pieces.exit[out]
    into = np.flatnonzero(beyond_entry >= 0)
    g = beyond_entry[into]
    preceding = pieces.start[g] + pieces.rank[into] - pieces.first[g]
    bad[into] |= pieces.exit[preceding] != pieces.entry[into]
    return successor, bad


def _distance_to_end(successor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pointer jumping on successor (k,) (-1: none): steps to the end of each node's chain (k,) and that end
    (k,). It stops once a round brings no further node to its end; for nodes on loops both are meaningless
    (their `end` is a node that has a successor)."""
    has_next = successor >= 0
    end = np.where(has_next, successor, np.arange(len(successor)))
    distance = has_next.astype(np.int64)
    is_end = ~has_next
    finished = np.count_nonzero(is_end[end])
    while True:
        distance = distance + distance[end]
        end = end[end]
        now = np.count_nonzero(is_end[end])
        if now == finished:
            return distance, end
        finished = now


def _chain_order(successor: np.ndarray, pieces: _Pieces):
    """The chains of pieces: heads (h,) (the first piece of each chain: a loop starts at its lowest face),
    closed (h,) bool, and for every piece its steps to the end of its chain (c,) and that end piece (c,)."""
    distance, end = _distance_to_end(successor)
    on_loop = successor[end] >= 0
    has_predecessor = np.zeros(len(successor), dtype=bool)
    has_predecessor[successor[successor >= 0]] = True
    heads = np.flatnonzero(~has_predecessor)
    loop = np.flatnonzero(on_loop)
    if len(loop):
        local = np.full(len(successor), -1, dtype=np.int64)
        local[loop] = np.arange(len(loop))
        next_local = local[successor[loop]]
        # pieces of one level are in the order of their faces: the lowest piece on a loop has its lowest face.
        # The lowest piece over the next 2^k doubles its reach each round; once a round changes nothing it
        # holds for every reach, so it is the loop's lowest.
        lowest, jump = loop, next_local
        while True:
            lower = np.minimum(lowest, lowest[jump])
            jump = jump[jump]
            if np.array_equal(lower, lowest):
                break
            lowest = lower
        starts = lowest == loop
        # cut each loop just before its start: open chains only
        cut = np.where(starts[next_local], -1, next_local)
        loop_distance, loop_end = _distance_to_end(cut)
        distance[loop] = loop_distance
        end[loop] = loop[loop_end]
        heads = np.concatenate([heads, loop[starts]])
    return heads, on_loop[heads], distance, end


def _packed_chains(vertices, faces, values, levels, edges, vertex_normals, pieces: _Pieces,
                   successor) -> PackedIsolines:
    """The lines of manifold pieces linked by successor (c,), ordered like `walked_level_isolines`: per level
    the open lines by the face of their first piece, then the loops by the lowest face on them, each loop
    starting at the entry of that face."""
    heads, closed, distance, end = _chain_order(successor, pieces)
    level = pieces.level[heads]
    chain_sort = np.lexsort((pieces.face[heads], closed, level))
    heads, closed, level = heads[chain_sort], closed[chain_sort], level[chain_sort]
    n_pieces = distance[heads] + 1
    sizes = n_pieces + ~closed  # an open line also has the exit point of its last piece
    offset = np.cumsum(sizes) - sizes
    chain_of_end = np.empty(len(successor), dtype=np.int64)
    chain_of_end[end[heads]] = np.arange(len(heads))
    chain = chain_of_end[end]  # (c,) chain of every piece
    # each piece gives the point of its entry edge, in the face of the piece; an open line's last point is the
    # exit edge of its last piece, in that piece's face
    row = offset[chain] + n_pieces[chain] - 1 - distance
    n_rows = int(sizes.sum())
    node_edge = np.empty(n_rows, dtype=np.int64)
    node_half = np.empty(n_rows, dtype=np.int64)
    node_edge[row] = pieces.entry
    node_half[row] = pieces.entry_half
    open_end = end[heads[~closed]]
    last_row = (offset + n_pieces)[~closed]
    node_edge[last_row] = pieces.exit[open_end]
    node_half[last_row] = pieces.exit_half[open_end]
    point_face = node_half // 3
    node_level = np.repeat(level, sizes)

    ends = np.take(edges, node_edge, axis=0)
    a, b = ends[:, 0], ends[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (levels[node_level] - values[a]) / (values[b] - values[a])
    t = np.clip(lam, 0.0, 1.0)
    s = 1.0 - t
    points = _blend(vertices, a, b, s, t)
    normals = _blend(vertex_normals, a, b, s, t)
    normals /= _row_norms(normals)[:, None]
    # bary: s at the corner of a, t at the corner of b (the two ends of half-edge k -> k + 1), 0 at the third;
    # the same values as (corners == a) * s + (corners == b) * t (0 + t turns a t of -0 into +0)
    k = node_half % 3
    k_next = np.where(k == 2, 0, k + 1)
    a_first = faces.ravel()[node_half] == a
    bary = np.zeros((n_rows, 3))
    flat, base = bary.ravel(), 3 * np.arange(n_rows)
    flat[base + np.where(a_first, k, k_next)] = s
    flat[base + np.where(a_first, k_next, k)] = 0.0 + t

    starts = offset
    # A level through a vertex cuts several edges at that vertex: merge the repeated points.
    size = np.abs(points)
    size = np.maximum(np.maximum(size[:, 0], size[:, 1]), size[:, 2])
    scale = np.maximum(1.0, np.maximum.reduceat(size, starts))
    step = _row_norms(np.diff(points, axis=0))
    keep = np.ones(n_rows, dtype=bool)
    keep[1:] = step > 1e-12 * np.repeat(scale, sizes)[1:]
    keep[starts] = True
    kept_rows = np.flatnonzero(keep)
    kept_count = np.add.reduceat(keep.astype(np.int64), starts)
    kept_stop = np.cumsum(kept_count)
    # a loop whose last kept point is its first one again drops it
    for j in np.flatnonzero(closed & (kept_count > 1)).tolist():
        last = kept_rows[kept_stop[j] - 1]
        if np.linalg.norm(points[last] - points[starts[j]]) <= 1e-12 * float(scale[j]):
            keep[last] = False
            kept_count[j] -= 1
    if not keep.all():
        kept_rows = np.flatnonzero(keep)
        points, bary, normals = (np.take(x, kept_rows, axis=0) for x in (points, bary, normals))
        point_face, node_half = point_face[kept_rows], node_half[kept_rows]
    return PackedIsolines(points, point_face, bary, normals, node_half, np.concatenate([[0], np.cumsum(kept_count)]),
                          level, levels[level], closed)


def _blend(table: np.ndarray, a: np.ndarray, b: np.ndarray, s: np.ndarray, t: np.ndarray) -> np.ndarray:
    """table[a] * s + table[b] * t (k, 3) for rows a, b (k,) and weights s, t (k,), with fewer temporaries."""
    out = np.take(table, a, axis=0)
    out *= s[:, None]
    other = np.take(table, b, axis=0)
    other *= t[:, None]
    out += other
    return out


def _row_norms(vectors: np.ndarray) -> np.ndarray:
    """np.linalg.norm(vectors, axis=1) of rows (k, 3), summed in the same order, without its overhead."""
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    return np.sqrt(x * x + y * y + z * z)


def walked_level_isolines(vertices, faces, values, level, edges, face_edges, vertex_normals) -> list[Isoline]:
    """The isolines of one level, by walking the pieces from edge to edge (the original per-level method).

    vertices (n, 3), faces (m, 3), values (n,) float64 as checked by `isolines`; level: a float;
    (edges, face_edges) = edge_table(faces); vertex_normals (n, 3). Returns the open lines in the order of
    the face of their first piece, then the loops in the order of their lowest face. `isolines` uses it for
    levels on non-manifold edges, and it is the reference the vectorised pass is tested against.
    """
    above = values > level
    crossed_edge = above[edges[:, 0]] != above[edges[:, 1]]
    crossed_faces = np.flatnonzero(crossed_edge[face_edges].any(axis=1))
    if len(crossed_faces) == 0:
        return []
    # Where each crossed edge is cut: from its lower-index end a, fraction lam towards b.
    a, b = edges[:, 0], edges[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(crossed_edge, (level - values[a]) / (values[b] - values[a]), 0.0)
    lam = np.clip(lam, 0.0, 1.0)
    cut_point = vertices[a] * (1.0 - lam[:, None]) + vertices[b] * lam[:, None]

    # The two crossed edges of each crossed face, as (entry, exit) so the function grows to the left.
    # One corner k is alone on its side. Seen from the normal side with counter-clockwise corners, the
    # piece around a lone corner above the level runs from its outgoing edge (k, k+1) to its incoming
    # edge (k-1, k); around a lone corner below, the other way. This is decided from the signs alone, so
    # pieces of zero length (a level through a vertex) are oriented like their neighbours.
    flags = above[faces[crossed_faces]]  # (c, 3)
    entry, exit_ = piece_edges(flags, crossed_faces, face_edges)

    successor = {int(e): (int(x), int(f)) for e, x, f in zip(entry, exit_, crossed_faces)}
    predecessor = {int(x): (int(e), int(f)) for e, x, f in zip(entry, exit_, crossed_faces)}
    lines = []
    visited = set()
    # Open lines start at an edge that no piece enters (a boundary edge); what is left are loops.
    starts = [e for e in successor if e not in predecessor] + [e for e in successor]
    for start in starts:
        if start in visited:
            continue
        chain, chain_faces = [start], []
        visited.add(start)
        closed = False
        current = start
        while current in successor:
            nxt, face = successor[current]
            chain_faces.append(face)
            if nxt == start:
                closed = True
                break
            if nxt in visited:  # cannot happen on an oriented manifold mesh; stop rather than loop
                break
            chain.append(nxt)
            visited.add(nxt)
            current = nxt
        if not closed:
            chain_faces.append(chain_faces[-1])  # the last point lies in the face of the piece entering it
        lines.append(_make_isoline(level, np.array(chain), np.array(chain_faces[:len(chain)]), closed, faces, edges,
                                   lam, cut_point, vertex_normals))
    return lines


def piece_edges(flags: np.ndarray, crossed: np.ndarray, face_edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit edges (c,) of the isoline piece in each crossed face (c,), from flags (c, 3): which
    corners lie above the level. Around a lone corner above, the piece runs from the corner's outgoing
    edge to its incoming edge; around a lone corner below, the other way."""
    lone = _lone_corner(flags)
    outgoing = face_edges[crossed, lone]
    incoming = face_edges[crossed, (lone + 2) % 3]
    lone_above = flags[np.arange(len(crossed)), lone]
    return np.where(lone_above, outgoing, incoming), np.where(lone_above, incoming, outgoing)


def _lone_corner(flags: np.ndarray) -> np.ndarray:
    """(c,) index of the corner whose flag differs from the other two, for rows (c, 3) with mixed flags."""
    same_01 = flags[:, 0] == flags[:, 1]
    same_02 = flags[:, 0] == flags[:, 2]
    return np.where(same_01, 2, np.where(same_02, 1, 0))


def _make_isoline(level, chain, chain_faces, closed, faces, edges, lam, cut_point, vertex_normals) -> Isoline:
    points = cut_point[chain]
    a, b = edges[chain, 0], edges[chain, 1]
    t = lam[chain]
    normals = vertex_normals[a] * (1.0 - t[:, None]) + vertex_normals[b] * t[:, None]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    corners = faces[chain_faces]  # (k, 3)
    bary = (corners == a[:, None]) * (1.0 - t[:, None]) + (corners == b[:, None]) * t[:, None]
    # A level through a vertex cuts several edges at that vertex: merge the repeated points.
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.concatenate([[True], step > 1e-12 * max(1.0, float(np.abs(points).max()))])
    if closed and keep.sum() > 1 and np.linalg.norm(points[keep][-1] - points[0]) <= 1e-12 * max(1.0, float(np.abs(points).max())):
        keep[np.flatnonzero(keep)[-1]] = False
    return Isoline(value=level, points=points[keep], face=chain_faces[keep].astype(np.int64), bary=bary[keep],
                   normals=normals[keep], closed=closed)
