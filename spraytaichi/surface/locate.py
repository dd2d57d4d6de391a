"""Locating points on the mesh: the nearest surface point of query points near the surface.

The candidates for a query are the faces around its `k` nearest vertices (a KD-tree over the vertices);
the exact closest point on each candidate triangle is computed and the nearest kept. That is exact for
points within about half an edge of the surface, which is what path points, seed polylines and
projected spiral points are; it is not meant for points far from the part.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .projection import closest_on_faces


class SurfaceLocator:
    """Nearest-point queries on one mesh. vertices (n, 3), faces (m, 3).

    tree: a cKDTree over these vertices to reuse (a Surface's `vertex_kdtree`); None builds one.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, candidates: int = 8, *, tree: cKDTree | None = None):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.tree = cKDTree(self.vertices) if tree is None else tree
        self.candidates = min(candidates, len(self.vertices))
        flat = self.faces.ravel()
        order = np.argsort(flat, kind="stable")
        self.vertex_faces = np.repeat(np.arange(len(self.faces)), 3)[order]
        self.vertex_ptr = np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=len(self.vertices)))])

    def locate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """points (k, 3) -> face (k,) int64, barycentric (k, 3), distance to the surface (k,) mm."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        _, near = self.tree.query(points, k=self.candidates)
        near = near.reshape(len(points), -1)
        starts, ends = self.vertex_ptr[near], self.vertex_ptr[near + 1]
        lengths = (ends - starts).ravel()
        owner = np.repeat(np.repeat(np.arange(len(points)), near.shape[1]), lengths)
        offsets = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        candidate_faces = self.vertex_faces[np.repeat(starts.ravel(), lengths) + offsets]
        bary, d2 = closest_on_faces(points[owner], candidate_faces, self.vertices, self.faces)
        order = np.lexsort((d2, owner))
        first = order[np.concatenate([[True], owner[order][1:] != owner[order][:-1]])]
        return candidate_faces[first], bary[first], np.sqrt(d2[first])


def surface_locator(surface, candidates: int = 8) -> SurfaceLocator:
    """A SurfaceLocator on a Surface that reuses the surface's cached vertex KD-tree."""
    return SurfaceLocator(surface.vertices, surface.faces, candidates, tree=surface.vertex_kdtree)
