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


def edge_table(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges and each face's edges.

    faces (m, 3) -> edges (e, 2) int64 with edges[:, 0] < edges[:, 1], face_edges (m, 3) int64 where
    face_edges[f, k] is the edge from corner k to corner (k + 1) % 3 of face f.
    """
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges, inverse = operators.unique_index_pairs(np.sort(half, axis=1), return_inverse=True)
    face_edges = inverse.ravel().reshape(3, len(faces)).T
    return edges.astype(np.int64), face_edges.astype(np.int64)


def isolines(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray, iso_values, *,
             vertex_normals: np.ndarray | None = None, edges: tuple | None = None) -> list[Isoline]:
    """All isolines of `values` at each iso-value, in the order of `iso_values`.

    vertices (n, 3) mm; faces (m, 3) counter-clockwise seen from the side the normals point to;
    values (n,) finite; iso_values: a number or a sequence of numbers, each inside the range of values;
    vertex_normals (n, 3) (default: angle-weighted normals of the mesh); edges: edge_table(faces), to reuse
    it over many calls on one mesh (default: computed).
    Returns a flat list of Isoline (several per iso-value where the level set has several pieces).
    Raises GeodesicError for non-finite values or an iso-value outside [min(values), max(values)].
    """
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
    edges, face_edges = edge_table(faces) if edges is None else edges
    return _all_levels_isolines(vertices, faces, values, levels, edges, face_edges, vertex_normals)


def _all_levels_isolines(vertices, faces, values, levels, edges, face_edges, vertex_normals) -> list[Isoline]:
    """The isolines of every level in one vectorised pass; the lines of level i come before those of i + 1.

    A crossing is a pair (level, edge); each crossed (level, face) pair is a piece from its entry crossing to
    its exit crossing. On a manifold mesh every crossing is entered and left by at most one piece, so the
    pieces form disjoint chains and loops, ranked here by pointer jumping instead of walked one by one.
    A level where some crossing is entered or left twice (a non-manifold edge) is walked by
    `walked_level_isolines` instead, which is what the vectorised pass reproduces exactly.
    """
    pieces = _level_pieces(values, faces, levels, face_edges)  # (level, face, entry edge, exit edge)
    by_level = [[] for _ in levels]
    bad_levels = _non_manifold_levels(pieces, len(edges))
    for level_index in bad_levels:
        by_level[level_index] = walked_level_isolines(vertices, faces, values, float(levels[level_index]), edges,
                                                face_edges, vertex_normals)
    if len(bad_levels):
        pieces = pieces[:, ~np.isin(pieces[0], bad_levels)]
    if pieces.shape[1]:
        for level_index, line in _chained_isolines(vertices, faces, values, levels, edges, vertex_normals, pieces):
            by_level[level_index].append(line)
    return [line for lines in by_level for line in lines]


def _level_pieces(values, faces, levels, face_edges) -> np.ndarray:
    """(4, c) int64 rows level index, face, entry edge, exit edge of every crossed (level, face) pair.

    A face is crossed at level t when min <= t < max over its corners (corners equal to t count as below).
    Entry and exit are chosen so that the function grows to the left, as in `walked_level_isolines`.
    """
    order = np.argsort(levels, kind="stable")
    sorted_levels = levels[order]
    corner_values = values[faces]  # (m, 3)
    # column-wise minimum and maximum: much faster than a reduction along an axis of length 3
    lowest = np.minimum(np.minimum(corner_values[:, 0], corner_values[:, 1]), corner_values[:, 2])
    highest = np.maximum(np.maximum(corner_values[:, 0], corner_values[:, 1]), corner_values[:, 2])
    first = np.searchsorted(sorted_levels, lowest, side="left")
    stop = np.searchsorted(sorted_levels, highest, side="left")
    count = np.maximum(stop - first, 0)
    face = np.repeat(np.arange(len(faces), dtype=np.int64), count)
    offset = np.arange(len(face)) - np.repeat(np.cumsum(count) - count, count)
    level_index = order[np.repeat(first, count) + offset].astype(np.int64)
    flags = corner_values[face] > levels[level_index][:, None]  # (c, 3)
    entry, exit_ = piece_edges(flags, face, face_edges)
    return np.stack([level_index, face, entry, exit_])


def _non_manifold_levels(pieces, n_edges) -> np.ndarray:
    """Sorted level indices where a crossing is entered or left by two pieces, or a piece enters and leaves
    through one edge (a degenerate face)."""
    level_index, _, entry, exit_ = pieces
    bad = level_index[entry == exit_]
    for edge in (entry, exit_):
        key = level_index * n_edges + edge
        unique, counts = np.unique(key, return_counts=True)
        bad = np.concatenate([bad, unique[counts > 1] // n_edges])
    return np.unique(bad).astype(np.int64)


def _chained_isolines(vertices, faces, values, levels, edges, vertex_normals, pieces):
    """Yield (level index, Isoline) for manifold pieces (4, c), ordered like `walked_level_isolines`: per
    level the open lines by the face of their first piece, then the loops by the lowest face on them, each
    loop starting at the entry of that face."""
    level_index, piece_face, entry, exit_ = pieces
    n_edges = len(edges)
    # Nodes are the crossings (level, edge), numbered in the order of their keys.
    keys, inverse = np.unique(np.concatenate([level_index * n_edges + entry, level_index * n_edges + exit_]),
                              return_inverse=True)
    inverse = inverse.ravel()
    n_nodes = len(keys)
    entry_node, exit_node = inverse[:len(entry)], inverse[len(entry):]
    node_level = keys // n_edges
    node_edge = keys % n_edges
    successor = np.full(n_nodes, -1, dtype=np.int64)
    successor[entry_node] = exit_node
    leaving_face = np.full(n_nodes, -1, dtype=np.int64)
    leaving_face[entry_node] = piece_face
    entering_face = np.full(n_nodes, -1, dtype=np.int64)
    entering_face[exit_node] = piece_face
    # The face of each point: of the piece that leaves it, or for the end of an open line the one entering.
    point_face = np.where(leaving_face >= 0, leaving_face, entering_face)

    # Nodes on loops never reach a node without successor. The lowest leaving face over the next 2^k
    # nodes doubles its reach each round, so after the rounds it is the lowest face on the loop.
    steps = max(1, int(np.ceil(np.log2(n_nodes + 1))))
    jump = np.where(successor >= 0, successor, np.arange(n_nodes))
    lowest = np.where(leaving_face >= 0, leaving_face, np.iinfo(np.int64).max)
    for _ in range(steps):
        lowest = np.minimum(lowest, lowest[jump])
        jump = jump[jump]
    on_loop = successor[jump] >= 0
    # Cut each loop just before its start (the entry of its lowest face), which leaves only open chains.
    loop_start = on_loop & (leaving_face == lowest)
    cut = successor.copy()
    cut[on_loop & loop_start[np.maximum(successor, 0)]] = -1

    # Distance of every node to the end of its chain, and that end, by pointer jumping.
    distance = (cut >= 0).astype(np.int64)
    end = np.where(cut >= 0, cut, np.arange(n_nodes))
    for _ in range(steps):
        distance = distance + distance[end]
        end = end[end]
    has_predecessor = np.zeros(n_nodes, dtype=bool)
    has_predecessor[cut[cut >= 0]] = True
    heads = np.flatnonzero(~has_predecessor)
    chain_key = np.empty(n_nodes, dtype=np.int64)
    chain_key[end[heads]] = leaving_face[heads]
    order = np.lexsort((-distance, chain_key[end], on_loop, node_level))

    node_level, node_edge, point_face = node_level[order], node_edge[order], point_face[order]
    closed_node, end = on_loop[order], end[order]
    a, b = edges[node_edge, 0], edges[node_edge, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (levels[node_level] - values[a]) / (values[b] - values[a])
    t = np.clip(lam, 0.0, 1.0)
    points = vertices[a] * (1.0 - t[:, None]) + vertices[b] * t[:, None]
    normals = vertex_normals[a] * (1.0 - t[:, None]) + vertex_normals[b] * t[:, None]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    corners = faces[point_face]  # (k, 3)
    bary = (corners == a[:, None]) * (1.0 - t[:, None]) + (corners == b[:, None]) * t[:, None]

    starts = np.flatnonzero(np.concatenate([[True], end[1:] != end[:-1]]))
    stops = np.append(starts[1:], len(order))
    # A level through a vertex cuts several edges at that vertex: merge the repeated points.
    size = np.abs(points)
    size = np.maximum(np.maximum(size[:, 0], size[:, 1]), size[:, 2])
    scale = np.maximum(1.0, np.maximum.reduceat(size, starts))
    step = np.linalg.norm(np.diff(points, axis=0), axis=1)
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = step > 1e-12 * np.repeat(scale, stops - starts)[1:]
    keep[starts] = True
    for start, stop, line_scale in zip(starts.tolist(), stops.tolist(), scale.tolist()):
        kept = start + np.flatnonzero(keep[start:stop])
        closed = bool(closed_node[start])
        if closed and len(kept) > 1 and np.linalg.norm(points[kept[-1]] - points[start]) <= 1e-12 * line_scale:
            kept = kept[:-1]
        yield int(node_level[start]), Isoline(value=float(levels[node_level[start]]), points=points[kept],
                                              face=point_face[kept], bary=bary[kept], normals=normals[kept],
                                              closed=closed)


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
