"""Anisotropic metrics on meshes by edge scaling (thesis Sec. 3.4.2-3.4.3).

A metric is one symmetric positive-definite 3x3 tensor D_v per vertex; the squared length of a vector
t at v is t^T D_v t.
- Edge scaling: the length of edge (a, b) with e = x_b - x_a is the mean of its lengths under the two
  endpoint tensors, l_ab = (sqrt(e^T D_a e) + sqrt(e^T D_b e)) / 2 (the thesis's rule). The edge vector
  itself is measured, not its projections onto the vertex tangent planes, so D = identity gives the
  Euclidean edge lengths exactly; for tensors acting on the tangent plane only the tangential part of
  e matters up to O(h^2 curvature).
- Adaptive edge splitting: an edge whose two scaling factors s = sqrt(u^T D u) (u the unit edge
  direction) differ by more than `threshold` relative to the smaller one is split at its midpoint, the
  new vertex getting the mean tensor (component-wise linear interpolation; in world coordinates no
  rotation into a common frame is needed). Rounds repeat on the new edges until no edge exceeds the
  threshold, `max_rounds` is reached or the mesh would grow beyond `max_vertices`. In one round, the
  edges split share no face (largest differences first), so every split is a plain 1-to-2 split of
  the two faces at the edge.
- Triangle inequality: after scaling, an edge longer than (1 - 1e-6) times the sum of the two other
  edges of a face is shortened to that bound (repeated, since an edge belongs to two faces); if a
  triangle still fails, GeodesicError.

- Splitting long edges (the isotropic case, `split_long_edges`): longest-edge bisection at the 3-D midpoint of
  every edge above a length, so the refined mesh is the same polyhedral surface.

Plain numpy; written here because no library does edge scaling of per-vertex tensors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GeodesicError
from ..surface.operators import unique_index_pairs

SYMMETRY_TOLERANCE = 1e-9  # relative to the largest entry of the tensor


def check_metric(metric, n_vertices: int) -> np.ndarray:
    """Validate per-vertex tensors: (n, 3, 3) float64, finite, symmetric, positive definite.

    Raises GeodesicError naming the first bad vertex. Returns the tensors symmetrised exactly.
    """
    tensors = np.asarray(metric, dtype=np.float64)
    if tensors.shape != (n_vertices, 3, 3):
        raise GeodesicError(f"metric must have shape ({n_vertices}, 3, 3) (one 3x3 tensor per vertex), "
                            f"got {tensors.shape}")
    finite = np.isfinite(tensors).all(axis=(1, 2))
    if not finite.all():
        raise GeodesicError(f"metric tensor of vertex {int(np.flatnonzero(~finite)[0])} is not finite")
    scale = np.abs(tensors).max(axis=(1, 2))
    asym = np.abs(tensors - tensors.transpose(0, 2, 1)).max(axis=(1, 2))
    bad = asym > SYMMETRY_TOLERANCE * np.maximum(scale, 1e-300)
    if bad.any():
        v = int(np.flatnonzero(bad)[0])
        raise GeodesicError(f"metric tensor of vertex {v} is not symmetric: {tensors[v].tolist()}")
    tensors = 0.5 * (tensors + tensors.transpose(0, 2, 1))
    smallest = np.linalg.eigvalsh(tensors)[:, 0]
    bad = ~(smallest > 1e-12 * np.maximum(scale, 1e-300))
    if bad.any():
        v = int(np.flatnonzero(bad)[0])
        raise GeodesicError(f"metric tensor of vertex {v} is not positive definite "
                            f"(smallest eigenvalue {smallest[v]:.3g}): {tensors[v].tolist()}")
    return tensors


def unique_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges (E, 2) sorted per row, and for each face corner i the edge (v_i, v_i+1): (m, 3)."""
    faces = np.asarray(faces, dtype=np.int64)
    pairs = np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2)
    edges, inverse = unique_index_pairs(np.sort(pairs, axis=1), return_inverse=True)
    return edges, inverse.reshape(len(faces), 3)


def scaling_factors(vertices: np.ndarray, edges: np.ndarray, tensors: np.ndarray) -> np.ndarray:
    """sqrt(e^T D e) for each edge under both endpoint tensors: (E, 2) (metric length of the edge vector)."""
    e = vertices[edges[:, 1]] - vertices[edges[:, 0]]
    out = np.empty((len(edges), 2))
    for side in range(2):
        out[:, side] = np.sqrt(np.einsum("ei,eij,ej->e", e, tensors[edges[:, side]], e))
    return out


def scaled_edge_lengths(vertices: np.ndarray, edges: np.ndarray, tensors: np.ndarray) -> np.ndarray:
    """Edge scaling of Sec. 3.4.2: the mean of the lengths under the two endpoint tensors, (E,)."""
    return scaling_factors(vertices, edges, tensors).mean(axis=1)


def enforce_triangle_inequality(lengths: np.ndarray, face_edges: np.ndarray, rounds: int = 20,
                                relative_margin: float = 1e-6) -> np.ndarray:
    """Shorten edges so that every face's edges satisfy the strict triangle inequality: each edge at most
    (1 - relative_margin) times the sum of the other two.

    lengths (E,), face_edges (m, 3) edge index per face corner. Returns new lengths; raises
    GeodesicError naming a face that cannot be fixed.
    """
    lengths = lengths.copy()
    margin = 1.0 - relative_margin
    for _ in range(rounds):
        l = lengths[face_edges]
        bound = margin * (l.sum(axis=1, keepdims=True) - l)
        over = l > bound
        if not over.any():
            return lengths
        np.minimum.at(lengths, face_edges[over], bound[over])
    l = lengths[face_edges]
    bad = (l > margin * (l.sum(axis=1, keepdims=True) - l)).any(axis=1)
    raise GeodesicError(f"edge-scaled face {int(np.flatnonzero(bad)[0])} violates the triangle inequality "
                        "(the metric changes too fast across it)")


@dataclass
class RefinedMesh:
    """A mesh after adaptive edge splitting. The first n_original vertices are the input vertices.

    vertices (N, 3), faces (M, 3), tensors (N, 3, 3), parent_face (M,) the input face each face lies in.
    """

    vertices: np.ndarray
    faces: np.ndarray
    tensors: np.ndarray
    parent_face: np.ndarray
    n_original: int
    rounds: int


def split_edges(vertices: np.ndarray, faces: np.ndarray, tensors: np.ndarray, threshold: float = 0.25,
                max_rounds: int = 6, max_vertices: int | None = None) -> RefinedMesh:
    """Adaptive edge splitting where the endpoint scaling factors differ by more than `threshold`.

    vertices (n, 3), faces (m, 3) consistently oriented, tensors (n, 3, 3) SPD. The criterion for edge
    (a, b): max(s_a, s_b) / min(s_a, s_b) - 1 > threshold with s = sqrt(u^T D u), u the unit edge
    direction. max_vertices defaults to 4 n.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n_original = len(vertices)
    max_vertices = 4 * n_original if max_vertices is None else max_vertices
    parent = np.arange(len(faces))
    rounds = 0
    for _ in range(max_rounds):
        edges, face_edges = unique_edges(faces)
        s = scaling_factors(vertices, edges, tensors)
        ratio = s.max(axis=1) / s.min(axis=1) - 1.0
        candidates = np.flatnonzero(ratio > threshold)
        if len(candidates) == 0 or len(vertices) >= max_vertices:
            break
        candidates = candidates[np.argsort(-ratio[candidates], kind="stable")]
        candidates = candidates[: max_vertices - len(vertices)]
        chosen = _independent_edges(candidates, face_edges, len(edges))
        vertices, faces, tensors, parent = _split_chosen(vertices, faces, tensors, parent, edges, face_edges, chosen)
        rounds += 1
    return RefinedMesh(vertices, faces, tensors, parent, n_original, rounds)


def _independent_edges(candidates: np.ndarray, face_edges: np.ndarray, n_edges: int) -> np.ndarray:
    """Greedy subset of the candidate edges (in the given order) of which no two share a face."""
    corner_face = np.repeat(np.arange(len(face_edges)), 3)
    flat = face_edges.ravel()
    order = np.argsort(flat, kind="stable")
    start = np.searchsorted(flat[order], np.arange(n_edges + 1))
    edge_faces = corner_face[order]
    taken = np.zeros(len(face_edges), dtype=bool)
    chosen = []
    for e in candidates.tolist():
        fs = edge_faces[start[e]:start[e + 1]]
        if not taken[fs].any():
            taken[fs] = True
            chosen.append(e)
    return np.asarray(chosen, dtype=np.int64)


def split_long_edges(vertices: np.ndarray, faces: np.ndarray, max_length: float, max_vertices: int
                     ) -> RefinedMesh:
    """Longest-edge bisection of every edge longer than max_length mm (the isotropic case's refinement).

    vertices (n, 3), faces (m, 3) consistently oriented. An edge is split at its 3-D midpoint (a point of
    the input surface, so the polyhedral surface and its exact distances are unchanged) when it is longer
    than max_length and the longest edge of each of its faces (ties broken by edge index), so no two edges
    split in one round share a face and no face is cut across a shorter edge. Rounds repeat until no edge is
    longer than max_length or the next round would take the mesh beyond max_vertices (then the longest are
    split first and the rest stay). Returns a RefinedMesh whose tensors are an (N, 0) placeholder.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n_original = len(vertices)
    parent = np.arange(len(faces))
    rounds = 0
    while len(vertices) < max_vertices:
        corner = vertices[faces]
        face_long = (np.linalg.norm(np.roll(corner, -1, axis=1) - corner, axis=2) > max_length).any(axis=1)
        if not face_long.any():
            break
        # only the faces with a long edge take part: every face of a long edge is one of them
        sub = faces[face_long]
        edges, face_edges = unique_edges(sub)
        length = np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1)
        # rank of every edge by (length, index): an edge is split where it holds the top rank of all its faces
        rank = np.empty(len(edges), dtype=np.int64)
        rank[np.argsort(length, kind="stable")] = np.arange(len(edges))
        top = face_edges[np.arange(len(sub)), np.argmax(rank[face_edges], axis=1)]
        is_top_everywhere = (np.bincount(top, minlength=len(edges))
                             == np.bincount(face_edges.ravel(), minlength=len(edges)))
        chosen = np.flatnonzero(is_top_everywhere & (length > max_length))
        if not len(chosen):  # cannot happen (the longest edge tops its faces); a guard against looping forever
            break
        chosen = chosen[np.argsort(-length[chosen], kind="stable")][: max_vertices - len(vertices)]
        vertices, split_faces, _, split_parent = _split_chosen(vertices, sub, None, parent[face_long], edges,
                                                               face_edges, chosen)
        faces = np.concatenate([faces[~face_long], split_faces])
        parent = np.concatenate([parent[~face_long], split_parent])
        rounds += 1
    return RefinedMesh(vertices, faces, np.zeros((len(vertices), 0)), parent, n_original, rounds)


def _split_chosen(vertices, faces, tensors, parent, edges, face_edges, chosen):
    """Split the chosen edges at their midpoints; each face holds at most one chosen edge. tensors: (n, 3, 3)
    interpolated to the new vertices, or None (returned as None)."""
    new_index = np.full(len(edges), -1, dtype=np.int64)
    new_index[chosen] = len(vertices) + np.arange(len(chosen))
    mid = 0.5 * (vertices[edges[chosen, 0]] + vertices[edges[chosen, 1]])
    mid_tensor = None if tensors is None else 0.5 * (tensors[edges[chosen, 0]] + tensors[edges[chosen, 1]])
    split_at = new_index[face_edges]  # (m, 3): new vertex on edge (v_i, v_i+1) or -1
    has = (split_at >= 0).any(axis=1)
    corner = np.argmax(split_at >= 0, axis=1)
    rows = np.flatnonzero(has)
    i = corner[rows]
    a = faces[rows, i]
    b = faces[rows, (i + 1) % 3]
    c = faces[rows, (i + 2) % 3]
    x = split_at[rows, i]
    kept = faces[~has]
    new_faces = np.concatenate([kept, np.column_stack([a, x, c]), np.column_stack([x, b, c])])
    new_parent = np.concatenate([parent[~has], parent[rows], parent[rows]])
    new_tensors = None if tensors is None else np.concatenate([tensors, mid_tensor])
    return np.concatenate([vertices, mid]), new_faces, new_tensors, new_parent
