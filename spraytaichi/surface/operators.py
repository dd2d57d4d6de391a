"""Discrete differential operators on triangle meshes, as plain functions of (vertices, faces).

Conventions: `vertices` is (n, 3) float64 in mm, `faces` is (m, 3) int64 with counter-clockwise winding
seen from the side the normals point to. All matrices are scipy.sparse CSR.

- `face_areas`, `face_normals`, `vertex_normals` (angle-weighted),
- `corner_cotangents`: the cotangent of the angle at each face corner,
- `mixed_voronoi_areas`: Meyer et al.'s mixed areas (thesis Eq. 2.12 for non-obtuse triangles, the
  obtuse-triangle rule otherwise); they sum to the mesh area,
- `cotangent_laplacian`: the symmetric cotangent matrix L with L_ij = (cot a_ij + cot b_ij) / 2 and
  zero row sums, so the Laplace-Beltrami operator of the thesis (Sec. 2.5.4) is M^-1 L with
  M = diag(mixed areas),
- `diffuse`: implicit diffusion smoothing (M - tau L) f_new = M f (Sec. 2.5.4), factored once.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def unique_index_pairs(pairs: np.ndarray, return_inverse: bool = False):
    """The distinct rows of pairs (k, 2) of non-negative ints, sorted as np.unique(pairs, axis=0) sorts them
    (and, with return_inverse, the row of the result for each input row, (k,)). One integer key per row
    instead of np.unique's row comparison, which is several times slower on edge lists."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    base = int(pairs.max()) + 1 if len(pairs) else 1
    keys, inverse = np.unique(pairs[:, 0] * base + pairs[:, 1], return_inverse=True)
    unique = np.column_stack([keys // base, keys % base])
    return (unique, inverse.ravel()) if return_inverse else unique


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle areas, (m,) mm^2."""
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    return 0.5 * np.linalg.norm(np.cross(v1 - v0, v2 - v0), axis=1)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit face normals from the winding, (m, 3). Zero-area faces give a zero vector."""
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    cross = np.cross(v1 - v0, v2 - v0)
    length = np.linalg.norm(cross, axis=1, keepdims=True)
    return np.divide(cross, length, out=np.zeros_like(cross), where=length > 0)


def corner_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angle at each face corner, (m, 3) radians; column k is the angle at faces[:, k]."""
    angles = np.empty(faces.shape, dtype=np.float64)
    for k in range(3):
        a = vertices[faces[:, k]]
        b = vertices[faces[:, (k + 1) % 3]]
        c = vertices[faces[:, (k + 2) % 3]]
        u, w = b - a, c - a
        angles[:, k] = np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w))
    return angles


def corner_cotangents(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """cot of the angle at each face corner, (m, 3); column k belongs to the corner at faces[:, k]."""
    return 1.0 / np.tan(corner_angles(vertices, faces))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Angle-weighted unit vertex normals, (n, 3)."""
    weights = corner_angles(vertices, faces)
    normals = face_normals(vertices, faces)
    accumulated = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(accumulated, faces[:, k], normals * weights[:, k : k + 1])
    length = np.linalg.norm(accumulated, axis=1, keepdims=True)
    return np.divide(accumulated, length, out=np.zeros_like(accumulated), where=length > 0)


def mixed_voronoi_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mixed Voronoi area of every vertex, (n,) mm^2 (Meyer, Desbrun, Schroeder, Barr 2003).

    A non-obtuse triangle gives vertex i the Voronoi part (|e_ij|^2 cot(angle at k) + |e_ik|^2 cot(angle
    at j)) / 8, which summed over the 1-ring is Eq. 2.12 of the thesis. An obtuse triangle gives half its
    area to the obtuse corner and a quarter to each other corner, so the areas stay positive and sum to
    the total area.
    """
    area = face_areas(vertices, faces)
    cot = corner_cotangents(vertices, faces)
    obtuse = cot < 0.0
    any_obtuse = obtuse.any(axis=1)
    result = np.zeros(len(vertices), dtype=np.float64)
    for k in range(3):
        j, l = (k + 1) % 3, (k + 2) % 3
        edge_j = vertices[faces[:, j]] - vertices[faces[:, k]]
        edge_l = vertices[faces[:, l]] - vertices[faces[:, k]]
        # the edge k-j is opposite corner l, the edge k-l opposite corner j
        voronoi = (np.einsum("ij,ij->i", edge_j, edge_j) * cot[:, l] + np.einsum("ij,ij->i", edge_l, edge_l) * cot[:, j]) / 8.0
        share = np.where(any_obtuse, np.where(obtuse[:, k], area / 2.0, area / 4.0), voronoi)
        np.add.at(result, faces[:, k], share)
    return result


def cotangent_laplacian(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Symmetric cotangent matrix L, (n, n): L_ij = (cot a_ij + cot b_ij) / 2, L_ii = -sum_j L_ij.

    For a function f at the vertices, (M^-1 L f)_i is the discrete Laplace-Beltrami operator of the
    thesis (Sec. 2.5.4) with M = diag(mixed Voronoi areas). L f = 0 for f linear on a flat mesh, at
    every interior vertex.
    """
    n = len(vertices)
    cot = corner_cotangents(vertices, faces)
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j = faces[:, (k + 1) % 3], faces[:, (k + 2) % 3]  # the edge opposite corner k
        w = 0.5 * cot[:, k]
        rows += [i, j]
        cols += [j, i]
        vals += [w, w]
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    off_diagonal = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    diagonal = -np.asarray(off_diagonal.sum(axis=1)).ravel()
    return (off_diagonal + sp.diags(diagonal)).tocsr()


def cotangent_interpolation_matrix(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Row-normalised 1-ring cotangent weights W, (n, n), W_jk = w_jk / sum_k w_jk (thesis Sec. 2.6).

    (W f)_j is the cotangent-weighted interpolation of the neighbours' values at vertex j. Rows whose
    weights sum to a non-positive value (possible on very obtuse 1-rings) fall back to uniform weights.
    """
    laplacian = cotangent_laplacian(vertices, faces)
    off_diagonal = (laplacian - sp.diags(laplacian.diagonal())).tocsr()
    row_sum = np.asarray(off_diagonal.sum(axis=1)).ravel()
    uniform = off_diagonal.copy()
    uniform.data = np.ones_like(uniform.data)
    bad = row_sum <= 0.0
    if bad.any():
        off_diagonal = sp.diags(~bad * 1.0) @ off_diagonal + sp.diags(bad * 1.0) @ uniform
        row_sum = np.asarray(off_diagonal.sum(axis=1)).ravel()
    return (sp.diags(1.0 / row_sum) @ off_diagonal).tocsr()


class DiffusionSmoother:
    """Implicit diffusion smoothing on a mesh, factored once (thesis Sec. 2.5.4).

    One step solves (M - tau L) f_new = M f_old, the implicit Euler step of df/dt = c Delta f with
    tau = c * dt in mm^2 (the square of a smoothing length). Constant functions are unchanged and, on a
    closed or open mesh with natural boundary conditions, the area integral sum_i A_i f_i is conserved.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, tau_mm2: float):
        if not np.isfinite(tau_mm2) or tau_mm2 < 0.0:
            raise ValueError(f"diffusion strength tau_mm2 must be finite and >= 0, got {tau_mm2!r}")
        self.tau_mm2 = float(tau_mm2)
        self.mass = mixed_voronoi_areas(vertices, faces)
        system = sp.diags(self.mass) - self.tau_mm2 * cotangent_laplacian(vertices, faces)
        self._solve = spla.factorized(system.tocsc())

    def step(self, values: np.ndarray) -> np.ndarray:
        """One implicit step; values (n,) or (n, d) -> same shape."""
        rhs = self.mass[:, None] * values.reshape(len(self.mass), -1)
        out = np.column_stack([self._solve(rhs[:, c]) for c in range(rhs.shape[1])])
        return out.reshape(values.shape)


def diffuse(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray, tau_mm2: float, steps: int = 1,
            renormalize: bool = False) -> np.ndarray:
    """Smooth vertex scalars (n,) or vectors (n, d) by `steps` implicit diffusion steps of strength tau_mm2.

    With renormalize=True every row is scaled back to unit length afterwards (for normals).
    """
    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    smoother = DiffusionSmoother(vertices, faces, tau_mm2)
    out = np.asarray(values, dtype=np.float64).copy()
    for _ in range(steps):
        out = smoother.step(out)
    if renormalize:
        length = np.linalg.norm(out, axis=1, keepdims=True)
        out = np.divide(out, length, out=np.zeros_like(out), where=length > 0)
    return out
