"""Closest points on a triangle mesh: per-triangle closest points in barycentric coordinates, and the
local projection walk of the Turk re-sampling (spraytaichi.surface.resample).

The walk starts at a point's current face and moves over faces that share a vertex with it, always to
the face whose closest point is nearer, until no neighbour is nearer. It so finds the nearest point of
the sheet the point came from and cannot jump through a thin wall to a part of the surface that is
close in space but far along it.
"""

from __future__ import annotations

import numpy as np

# Safety cap on the passes of the local projection walk (each pass moves at most one face ring).
MAX_PROJECTION_PASSES = 100


def face_rings(faces, n_vertices):
    """Faces sharing at least one vertex with each face (the face itself included), as CSR arrays.

    faces: (m, 3) int64 -> ring_ptr (m + 1,) int64, ring_faces (ring_ptr[-1],) int64; the ring of face f is
    ring_faces[ring_ptr[f]:ring_ptr[f + 1]].
    """
    m = len(faces)
    flat_vertex = faces.ravel()
    flat_face = np.repeat(np.arange(m, dtype=np.int64), 3)
    # Vertex -> incident faces, CSR.
    order = np.argsort(flat_vertex, kind="stable")
    vf_faces = flat_face[order]
    degree = np.bincount(flat_vertex, minlength=n_vertices)
    vf_ptr = np.concatenate([[0], np.cumsum(degree)])
    # For every corner of every face, list the faces incident to that corner's vertex.
    corner_len = degree[flat_vertex]
    owner = np.repeat(flat_face, corner_len)
    neighbour = vf_faces[_concatenated_ranges(vf_ptr[flat_vertex], corner_len)]
    # Remove duplicates (faces sharing an edge appear twice, the face itself three times).
    keys = np.unique(owner * m + neighbour)
    owner, neighbour = keys // m, keys % m
    ring_ptr = np.concatenate([[0], np.cumsum(np.bincount(owner, minlength=m))]).astype(np.int64)
    return ring_ptr, neighbour.astype(np.int64)


def _concatenated_ranges(starts, lengths):
    """Indices of the ranges [starts[i], starts[i] + lengths[i]) laid end to end: (sum(lengths),) int64."""
    total = int(lengths.sum())
    offsets = np.cumsum(lengths) - lengths
    return np.arange(total, dtype=np.int64) - np.repeat(offsets - starts, lengths)


def _closest_point_barycentric(p, a, b, c):
    """Barycentric coordinates of the point of triangle (a, b, c) closest to p.

    p, a, b, c: (q, 3) -> (q, 3) barycentric, >= 0, sum 1.
    Voronoi-region test of the triangle's vertices, edges and interior (Ericson, Real-Time Collision
    Detection, Sec. 5.1.5), evaluated for all regions and then selected, so it vectorises.
    """
    ab, ac, ap = b - a, c - a, p - a
    bp, cp = p - b, p - c
    d1 = np.einsum("qd,qd->q", ab, ap)
    d2 = np.einsum("qd,qd->q", ac, ap)
    d3 = np.einsum("qd,qd->q", ab, bp)
    d4 = np.einsum("qd,qd->q", ac, bp)
    d5 = np.einsum("qd,qd->q", ab, cp)
    d6 = np.einsum("qd,qd->q", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2

    def ratio(num, den):
        return np.divide(num, den, out=np.zeros_like(num), where=den != 0)

    # Interior (lowest priority); degenerate triangles fall back to vertex a.
    denom = va + vb + vc
    v = ratio(vb, denom)
    w = ratio(vc, denom)
    bary = np.stack([1.0 - v - w, v, w], axis=1)
    bary[denom == 0] = (1.0, 0.0, 0.0)

    # Edges and vertices, from lowest to highest priority, each overwriting the previous.
    on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    t = ratio(d4 - d3, (d4 - d3) + (d5 - d6))
    bary[on_bc] = np.stack([np.zeros_like(t), 1.0 - t, t], axis=1)[on_bc]
    on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    t = ratio(d2, d2 - d6)
    bary[on_ac] = np.stack([1.0 - t, np.zeros_like(t), t], axis=1)[on_ac]
    bary[(d6 >= 0) & (d5 <= d6)] = (0.0, 0.0, 1.0)
    on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    t = ratio(d1, d1 - d3)
    bary[on_ab] = np.stack([1.0 - t, t, np.zeros_like(t)], axis=1)[on_ab]
    bary[(d3 >= 0) & (d4 <= d3)] = (0.0, 1.0, 0.0)
    bary[(d1 <= 0) & (d2 <= 0)] = (1.0, 0.0, 0.0)

    # Rounding can leave -1e-17 or a sum of 1 +- 1e-16; clean so that the output contract holds exactly.
    bary = np.clip(bary, 0.0, 1.0)
    return bary / bary.sum(axis=1, keepdims=True)


def closest_on_faces(targets, face_ids, vertices, faces):
    """Closest point of each given face to each target.

    targets (q, 3) mm, face_ids (q,) int: one face per target, vertices (n, 3) mm, faces (m, 3) int.
    Returns the barycentric coordinates (q, 3) of the closest point of face face_ids[i] to targets[i],
    and the squared distance (q,) mm^2 to it.
    """
    tri = vertices[faces[face_ids]]  # (q, 3, 3)
    bary = _closest_point_barycentric(targets, tri[:, 0], tri[:, 1], tri[:, 2])
    closest = np.einsum("qc,qcd->qd", bary, tri)
    return bary, np.einsum("qd,qd->q", targets - closest, targets - closest)


def project_locally(targets, face_index, vertices, faces, ring_ptr, ring_faces):
    """Nearest point of the mesh to each target, searched by walking from the point's current face.

    targets: (k, 3) moved points; face_index: (k,) their faces before the move.
    A point whose closest point on its current face lies inside that face is done (the surface would
    have to fold back closer than the point's distance to the face plane to beat it). Otherwise it lies
    on an edge or corner, and the pass looks at the ring of faces around the current face and moves to
    the one whose closest point is nearest; points whose face did not change are done.
    Returns face_index (k,), bary (k, 3).
    """
    face_index = face_index.copy()
    bary, best_d2 = closest_on_faces(targets, face_index, vertices, faces)
    active = np.arange(len(targets))
    for _ in range(MAX_PROJECTION_PASSES):
        active = active[np.any(bary[active] <= 0.0, axis=1)]
        if len(active) == 0:
            break
        current = face_index[active]
        lengths = ring_ptr[current + 1] - ring_ptr[current]
        candidates = ring_faces[_concatenated_ranges(ring_ptr[current], lengths)]
        owner = np.repeat(np.arange(len(active)), lengths)
        cand_bary, cand_d2 = closest_on_faces(targets[active][owner], candidates, vertices, faces)
        # Per point, the candidate with the smallest distance (segmented min, then its first position).
        starts = np.cumsum(lengths) - lengths
        seg_min = np.minimum.reduceat(cand_d2, starts)
        at_min = np.flatnonzero(cand_d2 == seg_min[owner])
        first = at_min[np.concatenate([[True], owner[at_min[1:]] != owner[at_min[:-1]]])]
        # Move only on a strict improvement, so that ties between faces sharing an edge cannot cycle.
        better = cand_d2[first] < best_d2[active] * (1.0 - 1e-12)
        moved = active[better]
        face_index[moved] = candidates[first[better]]
        bary[moved] = cand_bary[first[better]]
        best_d2[moved] = cand_d2[first[better]]
        active = moved
    return face_index, bary
