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
