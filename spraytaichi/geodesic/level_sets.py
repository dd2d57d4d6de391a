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
    lines = []
    for level in levels:
        lines += _level_isolines(vertices, faces, values, float(level), edges, face_edges, vertex_normals)
    return lines


def _level_isolines(vertices, faces, values, level, edges, face_edges, vertex_normals) -> list[Isoline]:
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
    lone = _lone_corner(flags)
    rows = np.arange(len(crossed_faces))
    outgoing = face_edges[crossed_faces, lone]
    incoming = face_edges[crossed_faces, (lone + 2) % 3]
    lone_above = flags[rows, lone]
    entry = np.where(lone_above, outgoing, incoming)
    exit_ = np.where(lone_above, incoming, outgoing)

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
