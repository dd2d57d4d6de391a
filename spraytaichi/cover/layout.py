"""Where the cover's guns sit and how they are linked (thesis Sec. 2.5.1, 2.5.3, 2.6).

- `extend_boundary`: the virtual extension of Sec. 2.5.1, a ribbon of triangles glued to every boundary
  loop, continuing the surface linearly in the tangent plane of each boundary vertex (outward, mitred at
  corners, carrying the boundary vertex's normal). Gun base points may then lie beyond the boundary, so
  boundary samples get guns on both sides as interior ones do. The ribbon is virtual: it is never used
  for visibility, and no height samples lie on it.
- `gun_interpolation_matrix`: the guns are re-sampled points, not mesh vertices, so the 1-ring of
  Eq. 2.18-2.21 comes from a local Delaunay triangulation of each gun's neighbourhood: its 12 nearest
  guns on the same side of the surface are projected onto its tangent plane, triangulated
  (scipy.spatial.Delaunay) and the triangles around the gun form its 1-ring; the cotangents of the
  angles opposite each 1-ring edge in those (projected) triangles give the weights, row-normalised as
  in the thesis. Edges on the hull of the local triangulation (boundary guns) have one triangle; a
  negative edge weight (an obtuse hull angle) is clipped to zero, and a row without positive weight
  falls back to uniform weights over its Delaunay neighbours. The loop over guns runs once in the set-up,
  never in the optimisation.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import Delaunay, QhullError, cKDTree

NEIGHBOURS = 12
SAME_SIDE_COS = 0.5


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def extend_boundary(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, loops: list[np.ndarray],
                    width_mm: float, edge_mm: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh with a ribbon of width `width_mm` glued to every boundary loop.

    vertices (n, 3), faces (m, 3), normals (n, 3) unit, loops: closed vertex loops; edge_mm: the row
    spacing of the ribbon. Returns (vertices (n', 3), faces (m', 3), normals (n', 3)); the first n
    vertices and m faces are the input ones.
    """
    if width_mm <= 0 or not loops:
        return vertices, faces, normals
    rows = max(1, int(np.ceil(width_mm / edge_mm)))
    step = width_mm / rows
    # one face per vertex, to tell the inside of the surface from the outside
    incident = np.full(len(vertices), -1, dtype=np.int64)
    for k in range(3):
        incident[faces[:, k]] = np.arange(len(faces))
    new_vertices, new_normals, new_faces = [vertices], [normals], [faces]
    count = len(vertices)
    for loop in loops:
        loop = np.asarray(loop, dtype=np.int64)
        if len(loop) < 3:
            continue
        p = vertices[loop]
        n = normals[loop]
        prev_edge = _unit(p - np.roll(p, 1, axis=0))
        next_edge = _unit(np.roll(p, -1, axis=0) - p)
        tangent = _unit(prev_edge + next_edge)
        outward = _unit(np.cross(tangent, n))
        inside = vertices[faces[incident[loop]]].mean(axis=1) - p
        outward *= np.where(np.einsum("kd,kd->k", outward, inside) > 0, -1.0, 1.0)[:, None]
        cos_half = np.sqrt(np.clip((1.0 + np.einsum("kd,kd->k", prev_edge, next_edge)) / 2.0, 0.0, 1.0))
        miter = 1.0 / np.maximum(cos_half, 0.5)
        k = len(loop)
        ring_index = [loop]
        for r in range(1, rows + 1):
            new_vertices.append(p + outward * (miter * r * step)[:, None])
            new_normals.append(n)
            ring_index.append(np.arange(count, count + k))
            count += k
        for r in range(rows):
            a, b = ring_index[r], np.roll(ring_index[r], -1)
            c, d = np.roll(ring_index[r + 1], -1), ring_index[r + 1]
            new_faces += [np.column_stack([a, b, c]), np.column_stack([a, c, d])]
    all_vertices = np.concatenate(new_vertices)
    all_normals = np.concatenate(new_normals)
    ribbon = np.concatenate(new_faces[1:]) if len(new_faces) > 1 else np.zeros((0, 3), dtype=np.int64)
    if len(ribbon):
        # orient every ribbon triangle like the normals at its corners
        tri = all_vertices[ribbon]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        flip = np.einsum("kd,kd->k", cross, all_normals[ribbon].sum(axis=1)) < 0
        ribbon[flip] = ribbon[flip][:, ::-1]
    return all_vertices, np.concatenate([faces, ribbon]).astype(np.int64), all_normals


def gun_interpolation_matrix(points: np.ndarray, normals: np.ndarray) -> sp.csr_matrix:
    """Row-normalised cotangent 1-ring weights over the gun points, (G, G) CSR (see the module docstring).

    points (G, 3) mm, normals (G, 3) unit. Row j holds w_jk / sum_k w_jk over the local Delaunay
    1-ring of gun j; its diagonal is zero.
    """
    count = len(points)
    if count < 3:
        raise ValueError(f"need at least 3 guns for the smoothness terms, got {count}")
    k = min(NEIGHBOURS + 1, count)
    _, near = cKDTree(points).query(points, k=k)
    rows, cols, vals = [], [], []
    for j in range(count):
        nbr = near[j, 1:]
        nbr = nbr[np.einsum("kd,d->k", normals[nbr], normals[j]) > SAME_SIDE_COS]
        if len(nbr) < 2:
            continue
        n = normals[j]
        helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = _unit(np.cross(n, helper))
        e2 = np.cross(n, e1)
        rel = points[nbr] - points[j]
        uv = np.vstack([[0.0, 0.0], np.column_stack([rel @ e1, rel @ e2])])
        weights = np.zeros(len(nbr) + 1)
        try:
            simplices = Delaunay(uv).simplices
        except QhullError:
            simplices = np.zeros((0, 3), dtype=np.int64)
        around = simplices[(simplices == 0).any(axis=1)]
        for tri in around:
            others = tri[tri != 0]
            a, b = others[0], others[1]
            # angle at b is opposite the edge (0, a); the angle at a opposite the edge (0, b)
            for opp, end in ((b, a), (a, b)):
                u, w = uv[0] - uv[opp], uv[end] - uv[opp]
                cross = abs(u[0] * w[1] - u[1] * w[0])
                weights[end] += np.dot(u, w) / max(cross, 1e-300)
        ring = np.unique(around[around != 0]) if len(around) else np.zeros(0, dtype=np.int64)
        weights = np.clip(weights, 0.0, None)
        if weights.sum() <= 0.0:
            if len(ring) == 0:
                continue
            weights = np.zeros(len(nbr) + 1)
            weights[ring] = 1.0
        keep = np.flatnonzero(weights > 0)
        rows.append(np.full(len(keep), j))
        cols.append(nbr[keep - 1])
        vals.append(weights[keep] / weights[keep].sum())
    if not rows:
        return sp.csr_matrix((count, count))
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(count, count))
