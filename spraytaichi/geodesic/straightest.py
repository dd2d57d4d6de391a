"""Straightest geodesics on triangle meshes (Polthier and Schmies; thesis Sec. 4.5.3, Fig. 4.9(b)).

`straightest_geodesic(surface, face, bary, direction, length)` walks from a surface point in a tangent
direction for a given length. Inside a face the path is straight. Where it crosses an edge, the next
face is unfolded into the plane of the current one about the shared edge, so the path keeps its angle
to the edge (equal angles on both sides: straightest and, across an edge, also locally shortest). The
walk rotates the direction with the face instead of unfolding coordinates: the rotation about the
edge that maps one face normal onto the other. A path that meets a mesh vertex exactly passes into
a face at that vertex and keeps being carried round the vertex's fan (zero-length steps, each an
unfolding about an edge) until it points into a face; on a vertex of total angle 2 pi this is the
straight continuation, elsewhere it is the continuation unfolded along one side of the vertex, not the
Polthier-Schmies split of the angle into equal halves (a vertex is met exactly only by construction).
A path that reaches the boundary stops there.

Plain numpy, one face per step (a walk of L mm crosses about L / edge faces).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GeodesicError

# Barycentric tolerance below which the walk treats a point as lying on an edge.
EDGE_EPS = 1e-12


@dataclass
class GeodesicWalk:
    """The result of a straightest-geodesic walk.

    points (k, 3) mm: the start, every edge crossing, the end; face (int) and bary (3,) locate the end
    point; direction (3,) unit tangent at the end (in the end face's plane); length mm walked (less than
    asked for when the walk reached the boundary, then reached_boundary is True); faces (k - 1,) the face
    of each piece.
    """

    points: np.ndarray
    face: int
    bary: np.ndarray
    direction: np.ndarray
    length: float
    reached_boundary: bool
    faces: np.ndarray


def face_neighbours(faces: np.ndarray) -> np.ndarray:
    """(m, 3) int64: the face across edge k (corner k -> corner k + 1) of each face, -1 on the boundary."""
    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    start = faces.ravel()
    end = np.roll(faces, -1, axis=1).ravel()
    n = int(faces.max()) + 1
    key = start * n + end
    reverse = end * n + start
    order = np.argsort(key)
    position = np.searchsorted(key[order], reverse)
    position = np.minimum(position, len(key) - 1)
    found = key[order][position] == reverse
    neighbour = np.where(found, order[position] // 3, -1)
    return neighbour.reshape(m, 3)


def _rotate_about(vector: np.ndarray, axis: np.ndarray, cos_a: float, sin_a: float) -> np.ndarray:
    """Rodrigues rotation of vector (3,) about the unit axis (3,)."""
    return vector * cos_a + np.cross(axis, vector) * sin_a + axis * float(axis @ vector) * (1.0 - cos_a)


def straightest_geodesic(surface, face: int, bary, direction, length: float, *,
                         neighbours: np.ndarray | None = None, max_steps: int | None = None) -> GeodesicWalk:
    """Walk `length` mm from the point (face, bary) in the tangent `direction` (3,) (projected onto the face).

    surface: a Surface (vertices, faces, face_normals); neighbours: face_neighbours(surface.faces), pass it
    for many walks on one mesh. Raises GeodesicError for a bad face, barycentric coordinates or direction.
    """
    vertices, faces = surface.vertices, surface.faces
    normals = surface.face_normals
    face = int(face)
    if not 0 <= face < len(faces):
        raise GeodesicError(f"face {face} does not exist (the mesh has {len(faces)} faces)")
    bary = np.asarray(bary, dtype=np.float64)
    if bary.shape != (3,) or (bary < -1e-9).any() or abs(bary.sum() - 1.0) > 1e-6:
        raise GeodesicError(f"barycentric coordinates must be 3 numbers >= 0 summing to 1, got {bary.tolist()}")
    if not np.isfinite(length) or length < 0:
        raise GeodesicError(f"the walk length must be a number >= 0, got {length}")
    if neighbours is None:
        neighbours = face_neighbours(faces)
    if max_steps is None:
        max_steps = 100 + 20 * int(np.ceil(length / max(surface.mean_edge_length, 1e-12)))
    d = np.asarray(direction, dtype=np.float64)
    d = d - (d @ normals[face]) * normals[face]
    if not np.isfinite(d).all() or np.linalg.norm(d) < 1e-12:
        raise GeodesicError("the walk direction must have a non-zero component in the face's plane")
    d /= np.linalg.norm(d)
    corners = vertices[faces[face]]
    point = bary @ corners
    points, walk_faces = [point], []
    left = float(length)
    came_from = -1  # the edge of the current face the walk entered through
    for _ in range(max_steps):
        corners = vertices[faces[face]]
        hit_t, hit_edge = _exit_edge(corners, point, d, came_from)
        if hit_t is None or hit_t >= left:
            point = point + left * d
            points.append(point)
            walk_faces.append(face)
            return GeodesicWalk(np.array(points), face, _barycentric(corners, point), d, float(length), False,
                                np.array(walk_faces, dtype=np.int64))
        point = point + hit_t * d
        left -= hit_t
        points.append(point)
        walk_faces.append(face)
        nxt = int(neighbours[face, hit_edge])
        if nxt < 0:
            return GeodesicWalk(np.array(points), face, _barycentric(corners, point), d, float(length - left), True,
                                np.array(walk_faces, dtype=np.int64))
        # rotate the direction about the shared edge so that the old face normal becomes the new one
        a, b = corners[hit_edge], corners[(hit_edge + 1) % 3]
        axis = (b - a) / np.linalg.norm(b - a)
        n0, n1 = normals[face], normals[nxt]
        cos_a = float(np.clip(n0 @ n1, -1.0, 1.0))
        sin_a = float(np.cross(n0, n1) @ axis)
        d = _rotate_about(d, axis, cos_a, sin_a)
        d = d - (d @ n1) * n1
        d /= np.linalg.norm(d)
        # the shared edge runs b -> a in the next face
        came_from = int(np.flatnonzero((faces[nxt] == faces[face][(hit_edge + 1) % 3])
                                       & (np.roll(faces[nxt], -1) == faces[face][hit_edge]))[0])
        face = nxt
    raise GeodesicError(f"the straightest geodesic did not end within {max_steps} faces")


def _exit_edge(corners: np.ndarray, point: np.ndarray, d: np.ndarray, came_from: int):
    """Distance along d (3,) from point to the edge of the face (corners (3, 3)) where the ray leaves it, and
    that edge's index (k: corner k -> k + 1); (None, -1) if the ray leaves nowhere (degenerate)."""
    normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
    normal /= np.linalg.norm(normal)
    best_t, best_edge = None, -1
    for k in range(3):
        if k == came_from:
            continue
        a, b = corners[k], corners[(k + 1) % 3]
        inward = np.cross(normal, b - a)  # points into the face (counter-clockwise corners)
        speed = float(d @ inward)
        if speed >= 0.0:
            continue  # moving into the face through this edge's line, or parallel to it
        t = float((a - point) @ inward) / speed
        t = max(t, 0.0)
        if best_t is None or t < best_t:
            best_t, best_edge = t, k
    return best_t, best_edge


def _barycentric(corners: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (3,) of a point in the plane of the face, clipped to the face."""
    e1, e2 = corners[1] - corners[0], corners[2] - corners[0]
    r = point - corners[0]
    gram = np.array([[e1 @ e1, e1 @ e2], [e1 @ e2, e2 @ e2]])
    u, v = np.linalg.solve(gram, np.array([r @ e1, r @ e2]))
    bary = np.clip(np.array([1.0 - u - v, u, v]), 0.0, None)
    return bary / bary.sum()


@dataclass
class WalkEnds:
    """The ends of k straightest-geodesic walks: points (k, 3) mm, face (k,) and bary (k, 3) locating them,
    length (k,) mm walked and reached_boundary (k,) bool (as GeodesicWalk, without the paths)."""

    points: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    length: np.ndarray
    reached_boundary: np.ndarray


def straightest_geodesics(surface, face, bary, directions, length: float, *,
                          neighbours: np.ndarray | None = None) -> WalkEnds:
    """straightest_geodesic for k walks at once, all of the same length: from the points (face (k,),
    bary (k, 3)) in the tangent directions (k, 3), stepping every walk one face at a time together (the
    same rules, so the same ends up to round-off). Raises GeodesicError as straightest_geodesic."""
    vertices, faces, normals = surface.vertices, surface.faces, surface.face_normals
    face = np.atleast_1d(np.asarray(face, dtype=np.int64)).copy()
    bary = np.atleast_2d(np.asarray(bary, dtype=np.float64))
    d = np.atleast_2d(np.asarray(directions, dtype=np.float64)).copy()
    k = len(face)
    if bary.shape != (k, 3) or d.shape != (k, 3):
        raise GeodesicError(f"the walks need bary (k, 3) and directions (k, 3) for k = {k} faces, got "
                            f"{bary.shape} and {d.shape}")
    if ((face < 0) | (face >= len(faces))).any():
        raise GeodesicError(f"a start face does not exist (the mesh has {len(faces)} faces)")
    if (bary < -1e-9).any() or (np.abs(bary.sum(axis=1) - 1.0) > 1e-6).any():
        raise GeodesicError("barycentric coordinates must be 3 numbers >= 0 summing to 1")
    if not np.isfinite(length) or length < 0:
        raise GeodesicError(f"the walk length must be a number >= 0, got {length}")
    if neighbours is None:
        neighbours = face_neighbours(faces)
    max_steps = 100 + 20 * int(np.ceil(length / max(surface.mean_edge_length, 1e-12)))
    d -= np.einsum("ij,ij->i", d, normals[face])[:, None] * normals[face]
    size = np.linalg.norm(d, axis=1)
    if not np.isfinite(d).all() or (size < 1e-12).any():
        raise GeodesicError("the walk direction must have a non-zero component in the face's plane")
    d /= size[:, None]
    point = np.einsum("ki,kij->kj", bary, vertices[faces[face]])
    left = np.full(k, float(length))
    came_from = np.full(k, -1)
    out = WalkEnds(np.zeros((k, 3)), face.copy(), np.zeros((k, 3)), np.zeros(k), np.zeros(k, dtype=bool))
    walking = np.arange(k)
    for _ in range(max_steps):
        if len(walking) == 0:
            return out
        f = face[walking]
        corners = vertices[faces[f]]                                        # (a, 3, 3)
        hit_t, hit_edge = _exit_edges(corners, point[walking], d[walking], came_from[walking])
        ends = ~np.isfinite(hit_t) | (hit_t >= left[walking])
        if ends.any():  # (most steps end no walk: their bookkeeping is skipped)
            done = walking[ends]                                            # the walk ends inside this face
            point[done] += left[done, None] * d[done]
            _finish(out, done, point, face, _barycentrics(corners[ends], point[done]), float(length), False)
            walking, f, corners, hit_t, hit_edge = (walking[~ends], f[~ends], corners[~ends], hit_t[~ends],
                                                    hit_edge[~ends])
        point[walking] += hit_t[:, None] * d[walking]
        left[walking] -= hit_t
        nxt = neighbours[f, hit_edge]
        rim = nxt < 0                                                       # the walk leaves the mesh here
        if rim.any():
            _finish(out, walking[rim], point, face, _barycentrics(corners[rim], point[walking[rim]]),
                    float(length) - left[walking[rim]], True)
            walking, f, corners, hit_edge, nxt = walking[~rim], f[~rim], corners[~rim], hit_edge[~rim], nxt[~rim]
        # rotate the direction about the shared edge so that the old face normal becomes the new one
        rows = np.arange(len(walking))
        a, b = corners[rows, hit_edge], corners[rows, (hit_edge + 1) % 3]
        axis = (b - a) / _lengths(b - a)[:, None]
        n0, n1 = normals[f], normals[nxt]
        cos_a = np.clip(np.einsum("ij,ij->i", n0, n1), -1.0, 1.0)[:, None]
        sin_a = np.einsum("ij,ij->i", _cross_rows(n0, n1), axis)[:, None]
        v = d[walking]
        v = v * cos_a + _cross_rows(axis, v) * sin_a + axis * np.einsum("ij,ij->i", axis, v)[:, None] * (1.0 - cos_a)
        v -= np.einsum("ij,ij->i", v, n1)[:, None] * n1
        d[walking] = v / _lengths(v)[:, None]
        # the shared edge runs b -> a in the next face
        old, new = faces[f], faces[nxt]
        start, end = old[rows, (hit_edge + 1) % 3], old[rows, hit_edge]
        came_from[walking] = np.argmax((new == start[:, None]) & (new[:, [1, 2, 0]] == end[:, None]), axis=1)
        face[walking] = nxt
    raise GeodesicError(f"a straightest geodesic did not end within {max_steps} faces")


def _finish(out: WalkEnds, rows: np.ndarray, point: np.ndarray, face: np.ndarray, bary: np.ndarray,
            length, boundary: bool) -> None:
    out.points[rows] = point[rows]
    out.face[rows] = face[rows]
    out.bary[rows] = bary
    out.length[rows] = length
    out.reached_boundary[rows] = boundary


def _exit_edges(corners: np.ndarray, point: np.ndarray, d: np.ndarray, came_from: np.ndarray):
    """_exit_edge for a walks at once: distances (a,) (inf where a ray leaves nowhere) and edges (a,)."""
    normal = _cross_rows(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= _lengths(normal)[:, None]
    best_t = np.full(len(point), np.inf)
    best_edge = np.full(len(point), -1)
    for k in range(3):
        a, b = corners[:, k], corners[:, (k + 1) % 3]
        inward = _cross_rows(normal, b - a)  # points into the face (counter-clockwise corners)
        speed = np.einsum("ij,ij->i", d, inward)
        leaving = (speed < 0.0) & (came_from != k)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.maximum(np.einsum("ij,ij->i", a - point, inward) / speed, 0.0)
        better = leaving & (t < best_t)  # the first edge wins a tie, as in _exit_edge
        best_t = np.where(better, t, best_t)
        best_edge = np.where(better, k, best_edge)
    return best_t, best_edge


def _barycentrics(corners: np.ndarray, point: np.ndarray) -> np.ndarray:
    """_barycentric for a points (a, 3) in the planes of faces corners (a, 3, 3)."""
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    r = point - corners[:, 0]
    g11, g12, g22 = (np.einsum("ij,ij->i", x, y) for x, y in ((e1, e1), (e1, e2), (e2, e2)))
    r1, r2 = np.einsum("ij,ij->i", r, e1), np.einsum("ij,ij->i", r, e2)
    det = g11 * g22 - g12 * g12
    u = (g22 * r1 - g12 * r2) / det
    v = (g11 * r2 - g12 * r1) / det
    bary = np.clip(np.column_stack([1.0 - u - v, u, v]), 0.0, None)
    return bary / bary.sum(axis=1, keepdims=True)


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of rows (k, 3), component by component (the same products and differences, without its
    general-purpose overhead, which dominates for the few rows of a walk's step)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _lengths(vectors: np.ndarray) -> np.ndarray:
    """np.linalg.norm(vectors, axis=1) of rows (k, 3), summed in the same order."""
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    return np.sqrt(x * x + y * y + z * z)
