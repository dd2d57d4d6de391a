"""What the geodesic accuracy tests share: issue 10's bars, libigl's exact distances as the reference, the
error figures measured beyond two mean edges from the source, and pybullet's meshes loaded as a scene loads
them."""

import igl
import numpy as np
import pybullet_data

from spraytaichi.surface.mesh import load_surface

MEAN_BAR = 0.003
P99_BAR = 0.015
CHORD_ROUND_OFF = 1e-9  # relative to the chord


def loaded_mesh(relative_path: str):
    """A mesh of pybullet's data package loaded as the command line loads a `workpiece: {mesh: ...}` (mm, with
    repair)."""
    surface = load_surface(f"{pybullet_data.getDataPath()}/{relative_path}", units="m")
    return surface.vertices, surface.faces


def exact_distance(vertices, faces, source: int) -> np.ndarray:
    """libigl's exact (MMP) distances (n,) from one vertex source."""
    none = np.array([], dtype=np.int64)
    return igl.exact_geodesic(np.ascontiguousarray(vertices, dtype=np.float64),
                              np.ascontiguousarray(faces, dtype=np.int64), np.array([source]), none,
                              np.arange(len(vertices)), none)


def mean_edge(vertices, faces) -> float:
    return float(np.linalg.norm(vertices[faces] - vertices[np.roll(faces, 1, axis=1)], axis=2).mean())


def error_figures(d, exact, vertices, faces, source_point):
    """(mean, p99, max) relative error beyond 2 mean edges, and the vertices below the chord."""
    far = exact > 2.0 * mean_edge(vertices, faces)
    rel = np.abs(d[far] - exact[far]) / exact[far]
    chord = np.linalg.norm(vertices - source_point, axis=1)
    below = d < chord * (1.0 - CHORD_ROUND_OFF)
    return float(rel.mean()), float(np.percentile(rel, 99)), float(rel.max()), int(below.sum())
