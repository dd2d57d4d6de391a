"""Normals the renderer shades with and frames the camera by.

These are area weighted (each face counts with its area), unlike the angle-weighted
`surface.operators.vertex_normals` of the planners; the pictures keep this weighting.
"""

from __future__ import annotations

import numpy as np


def scaled_face_normals(vertices, faces):
    """Face normals (m, 3) of length twice the face area, for vertices (n, 3) and faces (m, 3)."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return np.cross(b - a, c - a)


def area_weighted_vertex_normals(vertices, faces):
    """Unit area-weighted vertex normals (n, 3); zero rows for vertices in no (or only degenerate) face.

    vertices (n, 3) float, faces (m, 3) int.
    """
    scaled = scaled_face_normals(vertices, faces)
    normals = np.zeros_like(vertices)
    for corner in range(3):
        np.add.at(normals, faces[:, corner], scaled)
    length = np.linalg.norm(normals, axis=1)
    normals[length > 0] /= length[length > 0, None]
    return normals
