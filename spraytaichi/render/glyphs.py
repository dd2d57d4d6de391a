"""Extra geometry drawn with a field: spheres at points (spray guns) and the mesh's boundary outline."""

from __future__ import annotations

import numpy as np

from .colours import sphere_shade


def icosphere():
    """Unit sphere from a once-subdivided icosahedron: vertices (42, 3), faces (80, 3)."""
    t = (1.0 + np.sqrt(5.0)) / 2.0
    vertices = [
        [-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
        [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
        [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1],
    ]  # fmt: skip
    faces = [
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
        [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
        [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
        [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ]  # fmt: skip
    vertices = [np.array(v, dtype=np.float64) for v in vertices]
    midpoint_index = {}
    new_faces = []
    for a, b, c in faces:
        ab = _midpoint(vertices, midpoint_index, a, b)
        bc = _midpoint(vertices, midpoint_index, b, c)
        ca = _midpoint(vertices, midpoint_index, c, a)
        new_faces += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
    vertices = np.array(vertices)
    vertices /= np.linalg.norm(vertices, axis=1, keepdims=True)
    return vertices, np.array(new_faces, dtype=np.int64)


def _midpoint(vertices, midpoint_index, a, b):
    """Index of the midpoint of edge (a, b), appended to the list vertices on first use."""
    key = (min(a, b), max(a, b))
    if key not in midpoint_index:
        vertices.append(0.5 * (vertices[a] + vertices[b]))
        midpoint_index[key] = len(vertices) - 1
    return midpoint_index[key]


def merged_spheres(centers, radius, colors, light):
    """One mesh of low-resolution shaded spheres: (vertices (42k, 3), faces (80k, 3), colors (42k, 3)).

    centers (k, 3), radius float, colors (k, 3) RGB in [0, 1], light (3,) unit direction for shading.
    """
    unit_vertices, unit_faces = icosphere()
    k, n_unit = len(centers), len(unit_vertices)
    vertices = (centers[:, None, :] + radius * unit_vertices[None, :, :]).reshape(-1, 3)
    faces = (unit_faces[None, :, :] + n_unit * np.arange(k)[:, None, None]).reshape(-1, 3)
    unit_shade = sphere_shade(unit_vertices, light)
    vertex_colors = (colors[:, None, :] * unit_shade[None, :, None]).reshape(-1, 3)
    return vertices, faces, vertex_colors


def boundary_edge_polylines(vertices, faces):
    """Boundary edges (edges of exactly one face) of vertices (n, 3), faces (m, 3): list of (2, 3) segments."""
    edges = np.sort(np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    boundary = unique[counts == 1]
    return [vertices[edge] for edge in boundary]
