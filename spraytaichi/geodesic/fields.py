"""Derived vertex fields: discrete gradients (thesis App. A) and geodesic Gaussian convolution (Sec. 3.4.4).

Gradients are plain numpy (one small linear solve per face or vertex, batched). The convolution splits
into a set-up that depends only on the mesh and the radius (neighbourhoods and weights, built here with
scipy) and the weighted sums themselves, a Taichi kernel (spraytaichi.compute.smoothing) that is applied
to as many fields as needed: scalars, vectors, or 3x3 tensors flattened to 9 channels.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
from scipy.spatial import cKDTree

from ..errors import GeodesicError
from ..surface import operators

# Graph distances over mesh edges overestimate geodesic ones by at most ~15 % on reasonable meshes; a
# vertex inside the Euclidean ball whose graph distance exceeds this factor times the radius is on
# another sheet of the surface (the far wall of a thin part), not in the geodesic ball.
GRAPH_DISTANCE_FACTOR = 1.5
# Rows of the Dijkstra distance matrix computed at once (memory: rows x n x 8 bytes).
DIJKSTRA_ROWS = 256


def face_gradients(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Gradient of the piecewise-linear interpolant of `values` on each face (Eq. A.1).

    vertices (n, 3), faces (m, 3), values (n,) -> (m, 3), in the plane of each face:
    grad = (phi1 - phi0) n x (v0 - v2) / (2A) + (phi2 - phi0) n x (v1 - v0) / (2A).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    doubled = np.cross(v1 - v0, v2 - v0)  # 2A n
    twice_area = np.linalg.norm(doubled, axis=1)
    unit = doubled / twice_area[:, None]
    d1 = (values[faces[:, 1]] - values[faces[:, 0]])[:, None]
    d2 = (values[faces[:, 2]] - values[faces[:, 0]])[:, None]
    return (d1 * np.cross(unit, v0 - v2) + d2 * np.cross(unit, v1 - v0)) / twice_area[:, None]


def tangent_edge_system(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray):
    """The pieces of the App. A least-squares vertex gradient: every edge both ways once, i (E,) -> j (E,),
    rotated into the tangent plane of i keeping its length, tangent (E, 3), and the normal matrices
    system (n, 3, 3) = sum_j t_ij t_ij^T + n_i n_i^T. vertices (n, 3) float64, faces (m, 3) int64,
    normals (n, 3)."""
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    directed = operators.unique_index_pairs(np.concatenate([half, half[:, ::-1]]))  # every edge both ways, once
    i, j = directed[:, 0], directed[:, 1]
    edge = vertices[j] - vertices[i]
    n = normals[i]
    tangent = edge - np.einsum("ij,ij->i", edge, n)[:, None] * n
    tangent_length = np.linalg.norm(tangent, axis=1)
    scale = np.divide(np.linalg.norm(edge, axis=1), tangent_length, out=np.zeros_like(tangent_length),
                      where=tangent_length > 0)
    tangent *= scale[:, None]
    system = np.einsum("pi,pj->pij", normals, normals)
    np.add.at(system, i, np.einsum("pi,pj->pij", tangent, tangent))
    return i, j, tangent, system


def vertex_gradients(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray,
                     vertex_normals: np.ndarray | None = None) -> np.ndarray:
    """Gradient of `values` at each vertex by least squares over its 1-ring (App. A).

    Each edge from vertex i to a neighbour j is rotated into the tangent plane of i (keeping its
    length, so a geodesic-like step stays as long as the edge) giving t_ij; the gradient g solves
    min sum_j (t_ij . g - (phi_j - phi_i))^2 + (n_i . g)^2, i.e. (sum t t^T + n n^T) g = sum t dphi.
    vertices (n, 3), faces (m, 3), values (n,), vertex_normals (n, 3) (default: angle-weighted) -> (n, 3).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    normals = operators.vertex_normals(vertices, faces) if vertex_normals is None else np.asarray(vertex_normals, float)
    i, j, tangent, system = tangent_edge_system(vertices, faces, normals)
    count = len(vertices)
    rhs = np.zeros((count, 3))
    np.add.at(rhs, i, tangent * (values[j] - values[i])[:, None])
    return np.linalg.solve(system, rhs[:, :, None])[:, :, 0]


class GaussianSmoother:
    """Geodesic Gaussian convolution of vertex fields on one mesh with one radius (Sec. 3.4.4).

    f_bar(v_i) = sum_{j in R(i)} f(v_j) g(|v_j - v_i|) A_j / sum_{j in R(i)} g(|v_j - v_i|) A_j with
    g(d) = exp(-d^2 / (2 sigma^2)), sigma = r / 2 (the thesis's constant factor cancels), A_j the mixed
    Voronoi areas, and R(i) the vertices within geodesic distance r of v_i. R(i) is taken as the
    vertices within Euclidean distance r (a lower bound of the geodesic distance, so no vertex of the
    geodesic ball is missed) that are also within GRAPH_DISTANCE_FACTOR * r along mesh edges (which
    drops vertices that are close in space but far over the surface, e.g. the opposite wall of a thin
    part). The weights are built once; `apply` runs the Taichi kernel.
    vertices (n, 3) mm, faces (m, 3), radius_mm > 0, areas (n,) (default: mixed Voronoi areas).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, radius_mm: float, areas: np.ndarray | None = None):
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        radius_mm = float(radius_mm)
        if not np.isfinite(radius_mm) or radius_mm <= 0:
            raise GeodesicError(f"the convolution radius must be a positive number of mm, got {radius_mm}")
        areas = operators.mixed_voronoi_areas(vertices, faces) if areas is None else np.asarray(areas, dtype=np.float64)
        self.n_vertices = len(vertices)
        self.radius_mm = radius_mm
        rows, cols, dist = _neighbour_pairs(vertices, faces, radius_mm)
        sigma = radius_mm / 2.0
        weights = np.exp(-dist * dist / (2.0 * sigma * sigma)) * areas[cols]
        matrix = sp.csr_matrix((weights, (rows, cols)), shape=(self.n_vertices, self.n_vertices))
        matrix.sort_indices()
        self.indptr = matrix.indptr.astype(np.int64)
        self.indices = matrix.indices.astype(np.int64)
        self.weights = matrix.data.astype(np.float64)

    @property
    def mean_neighbourhood(self) -> float:
        """Average number of vertices in R(i)."""
        return len(self.indices) / self.n_vertices

    def apply(self, values: np.ndarray) -> np.ndarray:
        """Smoothed copy of values (n,) or (n, ...) (e.g. (n, 3, 3) tensors); same shape."""
        from ..compute.smoothing import weighted_average

        values = np.asarray(values, dtype=np.float64)
        if values.shape[:1] != (self.n_vertices,):
            raise GeodesicError(f"the field to smooth needs one entry per vertex ({self.n_vertices}), got shape {values.shape}")
        if not np.isfinite(values).all():
            raise GeodesicError("the field to smooth has NaN or infinite entries")
        flat = values.reshape(self.n_vertices, -1)
        return weighted_average(self.indptr, self.indices, self.weights, flat).reshape(values.shape)

    def apply_numpy(self, values: np.ndarray) -> np.ndarray:
        """The same average with scipy.sparse (reference for tests and the kernel speed test)."""
        values = np.asarray(values, dtype=np.float64)
        matrix = sp.csr_matrix((self.weights, self.indices, self.indptr), shape=(self.n_vertices, self.n_vertices))
        flat = values.reshape(self.n_vertices, -1)
        return (matrix @ flat / np.asarray(matrix.sum(axis=1))).reshape(values.shape)


def gaussian_convolution(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray, radius_mm: float, *,
                         areas: np.ndarray | None = None) -> np.ndarray:
    """Smooth a vertex field by geodesic Gaussian convolution of radius r (see GaussianSmoother).

    values (n,) or (n, ...) -> same shape. Build a GaussianSmoother to smooth several fields.
    """
    return GaussianSmoother(vertices, faces, radius_mm, areas).apply(values)


def _neighbour_pairs(vertices: np.ndarray, faces: np.ndarray, radius: float):
    """(rows, cols, euclidean distance) of all vertex pairs of the neighbourhoods R(i), self pairs included."""
    tree = cKDTree(vertices)
    close = tree.sparse_distance_matrix(tree, radius, output_type="coo_matrix")
    rows, cols, dist = close.row.astype(np.int64), close.col.astype(np.int64), close.data
    keep = rows != cols
    rows, cols, dist = rows[keep], cols[keep], dist[keep]
    graph = _edge_graph(vertices, faces)
    limit = GRAPH_DISTANCE_FACTOR * radius
    accepted = np.zeros(len(rows), dtype=bool)
    order = np.argsort(rows, kind="stable")
    rows, cols, dist = rows[order], cols[order], dist[order]
    bounds = np.searchsorted(rows, np.arange(0, len(vertices) + DIJKSTRA_ROWS, DIJKSTRA_ROWS))
    for chunk, start in enumerate(range(0, len(vertices), DIJKSTRA_ROWS)):
        lo, hi = bounds[chunk], bounds[chunk + 1]
        if lo == hi:
            continue
        sources = np.arange(start, min(start + DIJKSTRA_ROWS, len(vertices)))
        graph_dist = csgraph.dijkstra(graph, directed=False, indices=sources, limit=limit)
        accepted[lo:hi] = graph_dist[rows[lo:hi] - start, cols[lo:hi]] <= limit
    everyone = np.arange(len(vertices))
    return (np.concatenate([rows[accepted], everyone]), np.concatenate([cols[accepted], everyone]),
            np.concatenate([dist[accepted], np.zeros(len(vertices))]))


def _edge_graph(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = operators.unique_index_pairs(np.sort(half, axis=1))
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    return sp.csr_matrix((length, (edges[:, 0], edges[:, 1])), shape=(len(vertices), len(vertices)))
