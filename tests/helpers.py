"""Small analytic meshes built with numpy (no shapes module needed), shared by several test files.

Import them as `from helpers import grid_plane` (pytest puts tests/ on sys.path); conftest.py turns the
common ones into fixtures.
"""

import numpy as np


def grid_plane(size_mm: float = 200.0, edge_mm: float = 2.0, jitter: float = 0.0, seed: int = 0):
    """A square plate z = 0 centred at the origin, triangulated on a grid (optionally jittered)."""
    count = int(round(size_mm / edge_mm)) + 1
    xs = np.linspace(-size_mm / 2, size_mm / 2, count)
    x, y = np.meshgrid(xs, xs)
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    if jitter:
        rng = np.random.default_rng(seed)
        interior = (np.abs(vertices[:, 0]) < size_mm / 2 - 1e-9) & (np.abs(vertices[:, 1]) < size_mm / 2 - 1e-9)
        vertices[interior, :2] += rng.uniform(-jitter, jitter, (interior.sum(), 2)) * edge_mm
    index = np.arange(count * count).reshape(count, count)
    a, b = index[:-1, :-1].ravel(), index[:-1, 1:].ravel()
    c, d = index[1:, 1:].ravel(), index[1:, :-1].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return vertices, faces


def cylinder_patch(radius: float = 100.0, angle: float = 2.0, length: float = 200.0, n_around: int = 100, n_along: int = 100):
    """A convex cylinder patch, axis along y, top at z = 0; returns (vertices, faces, exact normals)."""
    phi = np.linspace(-angle / 2, angle / 2, n_around + 1)
    y = np.linspace(-length / 2, length / 2, n_along + 1)
    p, yy = np.meshgrid(phi, y)
    vertices = np.column_stack([radius * np.sin(p.ravel()), yy.ravel(), radius * np.cos(p.ravel()) - radius])
    normals = np.column_stack([np.sin(p.ravel()), np.zeros(p.size), np.cos(p.ravel())])
    index = np.arange(p.size).reshape(p.shape)
    a, b = index[:-1, :-1].ravel(), index[:-1, 1:].ravel()
    c, d = index[1:, 1:].ravel(), index[1:, :-1].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return vertices, faces, normals
