"""Source seeding of the geodesic window solver: sources in, seed values and seed windows out.

Every accepted source form (see spraytaichi.geodesic.distance) becomes
- vertex seeds: (vertex (a,) int64, value (a,) float64, source id (a,) int64), a vertex's exact distance
  from a source in one of its faces, minus the source weight;
- window seeds: (half-edge (b,) int64, window (b, 7) float64, source id (b,) int64), a source point or
  segment unfolded into the face beyond each edge of the face it lies in, seen through the whole edge
  (the window layout of spraytaichi.compute.geodesic_windows: sigma, the two source ends, the interval);
- on_source: the vertices lying on a polyline source (or None).
Polyline pieces are laid into each face they may run through and clipped to it (`_segment_seeds`).
All of it is numpy on the arrays of a `SeedMesh`, the working mesh of one solver.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import GeodesicError

BARYCENTRIC_TOLERANCE = 1e-6
POLYLINE_SPACING = 0.5  # polyline sample spacing in mean edge lengths
CORNER_TOLERANCE = 1e-6  # a segment end this many mean edges from a corner of its face lies at that corner


@dataclass(eq=False)
class SeedMesh:
    """What seeding needs of a solver's working mesh (the input mesh, or its refinement under a metric).

    vertices (N, 3) mm and faces (M, 3) of the working mesh; layout (M, 3, 2) the planar corner
    positions of every face in its metric; len_next (M, 3) the metric length of edge v_i -> v_i+1;
    twin (3M,) the opposite half-edge of every half-edge 3 f + i (-1 on the boundary) and unfold
    (3M, 4) the rotation (cos, sin) and shift (x, y) that take face f's layout into its twin's;
    mean_edge_3d mm the mean 3-D edge length (the scale of tolerances and polyline spacing);
    input_vertices (n, 3), input_faces (m, 3) the mesh sources refer to, and parent_face (M,) the
    input face each working face lies in.
    """

    vertices: np.ndarray
    faces: np.ndarray
    layout: np.ndarray
    len_next: np.ndarray
    twin: np.ndarray
    unfold: np.ndarray
    mean_edge_3d: float
    input_vertices: np.ndarray
    input_faces: np.ndarray
    parent_face: np.ndarray

    @property
    def n_vertices(self) -> int:
        """Vertices of the input mesh (source vertex indices refer to them)."""
        return len(self.input_vertices)

    @property
    def n_faces(self) -> int:
        """Faces of the input mesh (source face indices refer to them)."""
        return len(self.input_faces)

    @cached_property
    def locator(self):
        """SurfaceLocator on the working mesh (polyline points to faces)."""
        from ..surface.locate import SurfaceLocator

        return SurfaceLocator(self.vertices, self.faces)

    @cached_property
    def children(self) -> tuple[np.ndarray, np.ndarray]:
        """(order (M,), start (m + 1,)): the working faces of input face f are order[start[f]:start[f + 1]]."""
        order = np.argsort(self.parent_face, kind="stable")
        start = np.searchsorted(self.parent_face[order], np.arange(self.n_faces + 1))
        return order, start

    @cached_property
    def vertex_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """(face (3M,), start (N + 1,)): the working faces around vertex v are face[start[v]:start[v + 1]]."""
        corners = self.faces.ravel()
        order = np.argsort(corners, kind="stable")
        start = np.concatenate([[0], np.cumsum(np.bincount(corners, minlength=len(self.vertices)))])
        return order // 3, start

    @cached_property
    def face_rings(self) -> tuple[np.ndarray, np.ndarray]:
        """(face (r,), start (M + 1,)): the working faces that share a vertex with face f (f among them), in
        increasing order, are face[start[f]:start[f + 1]] (what `_faces_near_pieces` finds for a piece in f)."""
        owner, face = _faces_around(self, self.faces)
        start = np.searchsorted(owner, np.arange(len(self.faces) + 1))
        return face, start

    @cached_property
    def face_frames(self) -> np.ndarray:
        """(M, 13) per working face: corner v0 (3), e1 = v1 - v0 (3), e2 = v2 - v0 (3) and the Gram matrix entries
        e1.e1, e1.e2, e2.e2 and its determinant (what `_barycentric_pair` works out for every row)."""
        triangles = self.vertices[self.faces]
        e1 = triangles[:, 1] - triangles[:, 0]
        e2 = triangles[:, 2] - triangles[:, 0]
        g11, g12, g22 = _dot3(e1, e1), _dot3(e1, e2), _dot3(e2, e2)
        det = g11 * g22 - g12 * g12
        return np.column_stack([triangles[:, 0], e1, e2, g11, g12, g22, det])

    @cached_property
    def layout_edges(self) -> np.ndarray:
        """(M, 9) per working face: the layout's edge vectors p_(i+1) - p_i (3 x 2) and their lengths (3), for
        clipping (`_clip_to_layout`)."""
        edge = np.roll(self.layout, -1, axis=1) - self.layout  # (M, 3, 2)
        return np.column_stack([edge.reshape(-1, 6), _length2d(edge.reshape(-1, 2)).reshape(-1, 3)])


def seeds(mesh: SeedMesh, sources, weights, surface_tolerance_mm: float | None):
    """Vertex seeds (vertex (a,), value (a,), id (a,)), window seeds (half-edge (b,), window (b, 7),
    id (b,)) and the vertices lying on a polyline source (or None) from any accepted source form.

    sources, weights, surface_tolerance_mm: see spraytaichi.geodesic.distance; GeodesicError for a
    source or weight that is not one of the accepted forms.
    """
    if isinstance(sources, tuple):
        if len(sources) != 2:
            raise GeodesicError("a tuple of sources must be (face_index (k,), barycentric (k, 3)); "
                                f"got a tuple of length {len(sources)}")
        faces, bary = _check_points(mesh, *sources)
        w = _check_weights(weights, len(faces), "source point")
        faces, bary = _to_working_faces(mesh, faces, bary)
        return _point_seeds(mesh, faces, bary, w, np.arange(len(faces))) + (None,)
    if isinstance(sources, list) and len(sources) and all(
            isinstance(s, np.ndarray) and s.ndim == 2 or (isinstance(s, (list, tuple)) and len(s) and
                                                           np.ndim(s) == 2) for s in sources):
        polylines = [_check_polyline(s, j) for j, s in enumerate(sources)]
        w = _check_weights(weights, len(polylines), "polyline")
        vertex_seeds, window_seeds = _polyline_seeds(mesh, polylines, w, surface_tolerance_mm)
        vertex, value, owner = vertex_seeds
        on_source = vertex[value + w[owner] <= 1e-9 * mesh.mean_edge_3d]
        return vertex_seeds, window_seeds, on_source
    index = np.asarray(sources)
    if index.ndim != 1 or len(index) == 0 or not (np.issubdtype(index.dtype, np.integer)):
        raise GeodesicError(
            "sources must be vertex indices (1-D integer array or list), a tuple (face_index (k,), "
            "barycentric (k, 3)), or a list of polylines ((k, 3) point arrays); got "
            f"{type(sources).__name__} with shape {index.shape} and dtype {index.dtype}")
    bad = (index < 0) | (index >= mesh.n_vertices)
    if bad.any():
        raise GeodesicError(f"source vertex {int(index[bad][0])} is outside 0..{mesh.n_vertices - 1}")
    w = _check_weights(weights, len(index), "source vertex")
    no_windows = (np.zeros(0, dtype=np.int64), np.zeros((0, 7)), np.zeros(0, dtype=np.int64))
    return (index.astype(np.int64), -w, np.arange(len(index))), no_windows, None


def _check_weights(weights, count: int, what: str) -> np.ndarray:
    """weights (count,) float64 (zeros for None), or GeodesicError naming `what`."""
    if weights is None:
        return np.zeros(count)
    w = np.asarray(weights, dtype=np.float64).reshape(-1) if np.ndim(weights) <= 1 else None
    if w is None or len(w) != count:
        raise GeodesicError(f"weights must hold one number per {what} ({count}), got shape {np.shape(weights)}")
    if not np.isfinite(w).all():
        raise GeodesicError(f"weight {int(np.flatnonzero(~np.isfinite(w))[0])} is not finite")
    return w


def _check_points(mesh: SeedMesh, faces, bary) -> tuple[np.ndarray, np.ndarray]:
    """Source points as face (k,) int64 and barycentric (k, 3) clipped to >= 0 and summing to 1, or GeodesicError."""
    faces = np.atleast_1d(np.asarray(faces))
    bary = np.asarray(bary, dtype=np.float64)
    if bary.ndim == 1:
        bary = bary[None, :]
    if faces.ndim != 1 or not np.issubdtype(faces.dtype, np.integer) or len(faces) == 0:
        raise GeodesicError("face_index must be a non-empty 1-D integer array, "
                            f"got shape {faces.shape} dtype {faces.dtype}")
    if bary.shape != (len(faces), 3):
        raise GeodesicError(f"barycentric must have shape ({len(faces)}, 3), got {bary.shape}")
    bad = (faces < 0) | (faces >= mesh.n_faces)
    if bad.any():
        raise GeodesicError(f"source face {int(faces[bad][0])} is outside 0..{mesh.n_faces - 1}")
    if not np.isfinite(bary).all():
        bad = int(np.flatnonzero(~np.isfinite(bary).all(axis=1))[0])
        raise GeodesicError(f"barycentric coordinates of source point {bad} are not finite")
    invalid = (bary < -BARYCENTRIC_TOLERANCE).any(axis=1) | (np.abs(bary.sum(axis=1) - 1.0) > BARYCENTRIC_TOLERANCE)
    if invalid.any():
        k = int(np.flatnonzero(invalid)[0])
        raise GeodesicError(f"barycentric coordinates {bary[k].tolist()} of source point {k} are not a point of "
                            "the face (each must be >= 0 and they must sum to 1)")
    bary = np.clip(bary, 0.0, None)
    return faces.astype(np.int64), bary / bary.sum(axis=1, keepdims=True)


def _check_polyline(points, j: int) -> np.ndarray:
    """Polyline j as a (k, 3) float64 array of finite points, or GeodesicError."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise GeodesicError(f"polyline {j} must be a (k, 3) array of points, got shape {points.shape}")
    if not np.isfinite(points).all():
        raise GeodesicError(f"polyline {j} has a non-finite point")
    return points


def _to_working_faces(mesh: SeedMesh, faces: np.ndarray, bary: np.ndarray):
    """Map points of input faces to the refined mesh (identity without a metric)."""
    if len(mesh.faces) == mesh.n_faces:
        return faces, bary
    order, start = mesh.children
    points = np.einsum("ki,kij->kj", bary, mesh.input_vertices[mesh.input_faces[faces]])
    out_face = np.empty(len(faces), dtype=np.int64)
    out_bary = np.empty_like(bary)
    for k, f in enumerate(faces.tolist()):
        children = order[start[f]:start[f + 1]]
        b = _barycentric(points[k][None, :].repeat(len(children), 0), mesh.vertices[mesh.faces[children]])
        best = int(np.argmax(b.min(axis=1)))
        out_face[k] = children[best]
        out_bary[k] = np.clip(b[best], 0.0, None) / np.clip(b[best], 0.0, None).sum()
    return out_face, out_bary


def _point_seeds(mesh: SeedMesh, faces, bary, w, ids):
    """Seeds of points inside faces (k,): exact in-face values for the face's three vertices, and a
    window of the point on each edge of the face, seen from the face beyond."""
    layout = mesh.layout[faces]                                  # (k, 3, 2)
    point = np.einsum("ki,kij->kj", bary, layout)                # (k, 2)
    rho = np.linalg.norm(point[:, None, :] - layout, axis=2)     # (k, 3)
    vertex_seeds = (mesh.faces[faces].ravel(), (rho - w[:, None]).ravel(), np.repeat(ids, 3))
    half_edge = (3 * faces[:, None] + np.arange(3)[None, :]).ravel()
    twin = mesh.twin[half_edge]
    unfold = mesh.unfold[half_edge]
    window = _edge_windows(np.repeat(point, 3, axis=0), np.repeat(point, 3, axis=0), np.repeat(-w, 3), unfold,
                           mesh.len_next.ravel()[np.maximum(twin, 0)])
    keep = twin >= 0
    return vertex_seeds, (twin[keep], window[keep], np.repeat(ids, 3)[keep])


def _polyline_seeds(mesh: SeedMesh, polylines, w, surface_tolerance_mm):
    """Seeds from polylines: each piece between consecutive samples, laid into the faces of its two
    ends, gives those faces' vertices their exact in-face distance and starts a segment window on
    each of their edges; a polyline of one point is a point source."""
    tolerance = 0.1 * mesh.mean_edge_3d if surface_tolerance_mm is None else float(surface_tolerance_mm)
    spacing = POLYLINE_SPACING * mesh.mean_edge_3d
    # one locate call for the given points of all polylines: every one must lie on the surface
    counts = np.array([len(points) for points in polylines])
    _, _, gap = mesh.locator.locate(np.concatenate(polylines))
    if (gap > tolerance).any():
        first = int(np.flatnonzero(gap > tolerance)[0])
        j = int(np.searchsorted(np.cumsum(counts), first, side="right"))
        k = first - int(counts[:j].sum())
        raise GeodesicError(f"point {k} of polyline {j} is {gap[first]:.4g} mm from the surface "
                            f"(tolerance {tolerance:.4g} mm)")
    samples, owner = resample_polylines(polylines, spacing)
    face, bary, _ = mesh.locator.locate(samples)
    on_surface = np.einsum("ki,kij->kj", bary, mesh.vertices[mesh.faces[face]])
    pair = np.flatnonzero(owner[1:] == owner[:-1])  # piece p runs from sample pair[p] to pair[p] + 1
    single = np.flatnonzero(~np.isin(owner, owner[pair]))  # polylines of one point only
    vertex_rows, window_rows = [], []
    if len(single):
        (vi, vv, vid), wins = _point_seeds(mesh, face[single], bary[single], w[owner[single]], owner[single])
        vertex_rows.append((vi, vv, vid))
        window_rows.append(wins)
    # every face a piece may run through: the faces around the vertices of its end faces (clipping
    # to each face keeps only what lies in it)
    piece, candidate = _faces_near_pieces(mesh, face[pair], face[pair + 1])
    vertex, window = _segment_seeds(mesh, candidate, on_surface[pair][piece], on_surface[pair + 1][piece],
                                    w[owner[pair]][piece], owner[pair][piece])
    vertex_rows.append(vertex)
    window_rows.append(window)
    return (tuple(np.concatenate([r[q] for r in vertex_rows]) for q in range(3)),
            tuple(np.concatenate([r[q] for r in window_rows]) for q in range(3)))


def _faces_near_pieces(mesh: SeedMesh, start_face, end_face):
    """(piece (r,), face (r,)): each piece with every face that shares a vertex with its start or end
    face, without repeats."""
    if start_face is end_face:  # pieces in one face each: the faces round its 3 vertices, looked up
        ring, start = mesh.face_rings
        counts = start[start_face + 1] - start[start_face]
        piece = np.repeat(np.arange(len(start_face)), counts)
        offset = np.arange(len(piece)) - np.repeat(np.cumsum(counts) - counts, counts)
        return piece, ring[np.repeat(start[start_face], counts) + offset]
    return _faces_around(mesh, np.concatenate([mesh.faces[start_face], mesh.faces[end_face]], axis=1))


def _faces_around(mesh: SeedMesh, corners):
    """(row (r,), face (r,)): for each row of vertices corners (P, k), every face round them, without repeats,
    in increasing order of row, then face."""
    face_of_corner, start = mesh.vertex_faces
    counts = start[corners + 1] - start[corners]
    piece = np.repeat(np.repeat(np.arange(len(corners)), corners.shape[1]), counts.ravel())
    first = np.repeat(start[corners].ravel(), counts.ravel())
    offset = np.arange(len(first)) - np.repeat(np.cumsum(counts.ravel()) - counts.ravel(), counts.ravel())
    face = face_of_corner[first + offset]
    unique = np.unique(piece * len(mesh.faces) + face)
    return unique // len(mesh.faces), unique % len(mesh.faces)


def _segment_seeds(mesh: SeedMesh, faces, start, end, w, ids):
    """Seeds of segments start -> end (k, 3) laid into the planes of faces (k,), clipped to the faces
    (the part outside a face's plane is not on the surface there): the in-face distance of the faces'
    vertices to the clipped part, and a segment window of it on each edge of the faces, seen from
    beyond."""
    layout = np.take(mesh.layout, faces, axis=0)
    bary_start, bary_end = _barycentric_pair(start, end, np.take(mesh.face_frames, faces, axis=0))
    a = np.einsum("ki,kij->kj", bary_start, layout)  # (k, 2) segment ends in the layout
    b = np.einsum("ki,kij->kj", bary_end, layout)
    lo, hi = _clip_to_layout(a, b - a, layout, np.take(mesh.layout_edges, faces, axis=0))
    # only the faces the segment runs through seed anything: the rest is worked out for those rows alone
    # (every step below is row by row, so the seeds are the same as computed for all rows and then kept)
    inside = np.flatnonzero(hi >= lo)
    faces, layout, a, b, lo, hi, w, ids = (np.take(x, inside, axis=0) for x in (faces, layout, a, b, lo, hi, w, ids))
    a_in = a + lo[:, None] * (b - a)
    b_in = a + hi[:, None] * (b - a)
    seg = b_in - a_in
    length2 = np.maximum((seg * seg).sum(axis=1), 1e-300)
    t = np.clip(np.einsum("kij,kj->ki", layout - a_in[:, None, :], seg) / length2[:, None], 0.0, 1.0)
    foot = a_in[:, None, :] + t[..., None] * seg[:, None, :]
    rho = np.linalg.norm(foot - layout, axis=2)
    vertex_seeds = (np.take(mesh.faces, faces, axis=0).ravel(), (rho - w[:, None]).ravel(), np.repeat(ids, 3))
    half_edge = (3 * faces[:, None] + np.arange(3)[None, :]).ravel()
    twin = mesh.twin[half_edge]
    keep = twin >= 0
    window = _edge_windows(np.compress(keep, np.repeat(a_in, 3, axis=0), axis=0),
                           np.compress(keep, np.repeat(b_in, 3, axis=0), axis=0), np.repeat(-w, 3)[keep],
                           np.take(mesh.unfold, half_edge[keep], axis=0), mesh.len_next.ravel()[twin[keep]])
    return vertex_seeds, (twin[keep], window, np.repeat(ids, 3)[keep])


def _clip_to_layout(start: np.ndarray, direction: np.ndarray, layout: np.ndarray,
                    layout_edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parameters [lo, hi] (k,) of the part of segments start + t direction, t in [0, 1], inside the
    triangles layout (k, 3, 2) (counter-clockwise), whose edges and their lengths are layout_edges (k, 9)
    (SeedMesh.layout_edges); lo > hi where a segment misses its triangle."""
    lo = np.zeros(len(start))
    hi = np.ones(len(start))
    reach = _length2d(direction)
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(3):
            p = layout[:, i]
            edge = layout_edges[:, 2 * i:2 * i + 2]
            # inside: cross(edge, x - p) >= -slack, linear in t: c0 + t c1 (slack: round-off of a segment
            # lying on the edge itself, as a piece of a boundary polyline does)
            size = layout_edges[:, 6 + i]
            slack = 1e-9 * size * (size + reach)
            c0 = edge[:, 0] * (start[:, 1] - p[:, 1]) - edge[:, 1] * (start[:, 0] - p[:, 0]) + slack
            c1 = edge[:, 0] * direction[:, 1] - edge[:, 1] * direction[:, 0]
            t = -c0 / c1
            # not flat (|c1| > slack >= 0) and entering (c1 > 0): the part starts at t at the earliest;
            # not flat and leaving (c1 < 0): it ends at t at the latest; flat and outside: it misses
            np.maximum(lo, t, out=lo, where=c1 > slack)
            np.minimum(hi, t, out=hi, where=c1 < -slack)
            np.copyto(hi, -1.0, where=(np.abs(c1) <= slack) & (c0 < 0))
    return lo, hi


def _edge_windows(start: np.ndarray, end: np.ndarray, sigma: np.ndarray, unfold: np.ndarray,
                  length: np.ndarray) -> np.ndarray:
    """Windows (k, 7) of source segments start -> end (k, 2) in a face's layout, moved by the unfolding
    (k, 4) into the face beyond an edge of length (k,), seen through the whole edge."""
    window = np.empty((len(start), 7))
    window[:, 0] = sigma
    for q, point in enumerate((start, end)):
        window[:, 1 + 2 * q] = unfold[:, 0] * point[:, 0] - unfold[:, 1] * point[:, 1] + unfold[:, 2]
        window[:, 2 + 2 * q] = unfold[:, 1] * point[:, 0] + unfold[:, 0] * point[:, 1] + unfold[:, 3]
    window[:, 5] = 0.0
    window[:, 6] = length
    return window


def _length2d(vectors: np.ndarray) -> np.ndarray:
    """np.linalg.norm(vectors, axis=1) of rows (k, 2), without its general-purpose overhead (the same sum)."""
    x, y = vectors[:, 0], vectors[:, 1]
    return np.sqrt(x * x + y * y)


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(a * b).sum(1) of rows (k, 3), summed in the same order."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _barycentric_pair(first: np.ndarray, second: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """_barycentric of two point sets (k, 3) in the same triangles, given by their frames (k, 13)
    (SeedMesh.face_frames): the same values as two _barycentric calls."""
    origin, e1, e2 = frames[:, 0:3], frames[:, 3:6], frames[:, 6:9]
    g11, g12, g22, det = frames[:, 9], frames[:, 10], frames[:, 11], frames[:, 12]
    out = []
    for points in (first, second):
        q = points - origin
        r1, r2 = _dot3(q, e1), _dot3(q, e2)
        l1 = (g22 * r1 - g12 * r2) / det
        l2 = (g11 * r2 - g12 * r1) / det
        out.append(np.column_stack([1.0 - l1 - l2, l1, l2]))
    return out[0], out[1]


def _barycentric(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (k, 3) of points (k, 3) projected onto the planes of triangles (k, 3, 3)."""
    e1 = triangles[:, 1] - triangles[:, 0]
    e2 = triangles[:, 2] - triangles[:, 0]
    q = points - triangles[:, 0]
    g11, g12, g22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    r1, r2 = (q * e1).sum(1), (q * e2).sum(1)
    det = g11 * g22 - g12 * g12
    l1 = (g22 * r1 - g12 * r2) / det
    l2 = (g11 * r2 - g12 * r1) / det
    return np.column_stack([1.0 - l1 - l2, l1, l2])


def resample_polylines(polylines, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples (s, 3) and their polyline (s,) int64: every polyline (k_j, 3) with each piece cut into
    equal parts no longer than spacing (ends kept), all polylines at once.

    A piece p -> q of length L gets count = ceil(L / spacing) (at least 1) parts and the samples
    p + (i / count) (q - p), i = 1..count, after the polyline's first point.
    """
    counts = np.array([len(points) for points in polylines])
    points = np.concatenate(polylines)
    line = np.repeat(np.arange(len(polylines)), counts)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])  # index of each polyline's first point
    piece = np.flatnonzero(line[1:] == line[:-1])            # piece from point piece[i] to piece[i] + 1
    p, q = points[piece], points[piece + 1]
    d = q - p
    ratio = np.sqrt((d * d).sum(axis=1)) / spacing
    parts = np.maximum(1, np.ceil(ratio)).astype(np.int64)
    # the length may round differently from the 1-D np.linalg.norm in the last bit; where that could
    # move the ceiling (a ratio next to a whole number), take the count from np.linalg.norm per piece
    close = np.flatnonzero(np.abs(ratio - np.round(ratio)) <= 1e-9 * np.maximum(ratio, 1.0))
    for i in close.tolist():
        parts[i] = max(1, int(math.ceil(np.linalg.norm(d[i]) / spacing)))
    # output rows: each polyline's first point, then the parts of its pieces in order
    rows = np.zeros(len(points), dtype=np.int64)  # rows after each given point: 1 for a first point,
    rows[first] = 1                               # else the parts of the piece ending there
    rows[piece + 1] = parts
    start = np.cumsum(rows) - rows                # output row of each given point's first sample
    samples = np.empty((int(rows.sum()), 3))
    samples[start[first]] = points[first]
    piece_of = np.repeat(np.arange(len(piece)), parts)
    offset = np.arange(len(piece_of)) - np.repeat(np.cumsum(parts) - parts, parts)  # 0..parts - 1
    t = (offset + 1)[:, None] / parts[piece_of][:, None]
    samples[np.repeat(start[piece + 1], parts) + offset] = p[piece_of] + t * d[piece_of]
    return samples, np.repeat(line, rows)


def face_segment_seeds(mesh: SeedMesh, faces, start, end):
    """Seeds (as `seeds` returns them: vertex seeds, window seeds, on_source) of one source made of segments
    start -> end (k, 3) mm that each lie in a known input face faces (k,), as the pieces of an isoline do
    (the piece from point j to j + 1 lies in the face of point j): the polyline form without locating
    its points. Each segment is laid into the working faces of its input face and clipped to them (where it
    ends at a corner of its face, into the faces round that face as well: segment_faces).
    GeodesicError for a face outside the mesh or mismatched shapes."""
    faces = np.atleast_1d(np.asarray(faces))
    start = np.asarray(start, dtype=np.float64)
    end = np.asarray(end, dtype=np.float64)
    if faces.ndim != 1 or not np.issubdtype(faces.dtype, np.integer) or len(faces) == 0:
        raise GeodesicError(f"segment faces must be a non-empty 1-D integer array, got shape {faces.shape} "
                            f"dtype {faces.dtype}")
    if start.shape != (len(faces), 3) or end.shape != (len(faces), 3):
        raise GeodesicError(f"segment ends must have shape ({len(faces)}, 3), got {start.shape} and {end.shape}")
    if not (np.isfinite(start).all() and np.isfinite(end).all()):
        raise GeodesicError("a segment end is not finite")
    bad = (faces < 0) | (faces >= mesh.n_faces)
    if bad.any():
        raise GeodesicError(f"segment face {int(faces[bad][0])} is outside 0..{mesh.n_faces - 1}")
    # as a polyline source: every segment cut into parts no longer than POLYLINE_SPACING mean edges
    direction = end - start
    parts = np.maximum(1, np.ceil(np.linalg.norm(direction, axis=1) / (POLYLINE_SPACING * mesh.mean_edge_3d)))
    parts = parts.astype(np.int64)
    segment = np.repeat(np.arange(len(faces)), parts)
    offset = np.arange(len(segment)) - np.repeat(np.cumsum(parts) - parts, parts)
    t0 = (offset / parts[segment])[:, None]
    t1 = ((offset + 1) / parts[segment])[:, None]
    start_of, direction_of = np.take(start, segment, axis=0), np.take(direction, segment, axis=0)
    part_start = start_of + t0 * direction_of
    part_end = start_of + t1 * direction_of
    # each part in the working faces of its input face; a segment with an end at a corner of its face also in
    # the faces round them (segment_faces)
    order, first = mesh.children
    counts = first[faces[segment] + 1] - first[faces[segment]]
    piece = np.repeat(np.arange(len(segment)), counts)
    inner = np.arange(len(piece)) - np.repeat(np.cumsum(counts) - counts, counts)
    own = order[np.repeat(first[faces[segment]], counts) + inner]
    near, candidate = segment_faces(mesh, own, corner_ends(mesh, faces, start, end)[segment][piece])
    piece = piece[near]
    zero = np.zeros(len(piece))
    vertex_seeds, window_seeds = _segment_seeds(mesh, candidate, np.take(part_start, piece, axis=0),
                                                np.take(part_end, piece, axis=0), zero,
                                                np.zeros(len(piece), dtype=np.int64))
    on_source = vertex_seeds[0][vertex_seeds[1] <= 1e-9 * mesh.mean_edge_3d]
    return vertex_seeds, window_seeds, on_source


def corner_ends(mesh: SeedMesh, faces: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(k,) bool: segments start -> end (k, 3) whose start or end lies at a corner of its input face faces (k,)
    (within CORNER_TOLERANCE mean edges): an isoline through a mesh vertex."""
    corners = mesh.input_vertices[mesh.input_faces[faces]]  # (k, 3, 3)
    limit = (CORNER_TOLERANCE * mesh.mean_edge_3d) ** 2
    near = np.zeros(len(faces), dtype=bool)
    for point in (start, end):
        gap = corners - point[:, None, :]
        near |= ((gap * gap).sum(axis=2) <= limit).any(axis=1)
    return near


def segment_faces(mesh: SeedMesh, own: np.ndarray, at_corner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row (r,), face (r,)): the working faces to lay each part into, for parts in the working faces own (P,):
    its own face, and where at_corner (P,) also every face that shares a vertex with it.

    A part of an isoline's segment lies in its own face. The part ending on an edge touches the face beyond in
    one point only, and that face holds the isoline's next segment: a point source there (all that clipping
    leaves of the part) only competes with that segment's windows (on a plane it made a straight isoline's
    solve process about 2.5 times the windows of the same straight line as one polyline piece, whose collinear parts
    merge). At a mesh vertex the vertex lies on the source and starts no windows of its own, so there the faces
    round it get the point windows of the part's end, as the polyline form seeds them.
    """
    rows = np.flatnonzero(~at_corner)
    if len(rows) == len(own):
        return rows, own
    corner_rows = np.flatnonzero(at_corner)
    piece, face = _faces_near_pieces(mesh, own[corner_rows], own[corner_rows])
    row = np.concatenate([rows, corner_rows[piece]])
    face = np.concatenate([own[rows], face])
    order = np.argsort(row, kind="stable")  # rows in part order (each part's faces in increasing order)
    return row[order], face[order]
