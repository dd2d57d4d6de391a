"""Distance fields on triangle meshes and what is built from them (thesis Sec. 3.3-3.4, 4.3, App. A).

- `distance(vertices, faces, sources, *, metric=None, weights=None)` -> (dist (n,), source_id (n,)):
  geodesic distance from vertex, surface-point or polyline sources, isotropic or anisotropic (a metric
  tensor per vertex), with additive source weights; `GeodesicSolver` keeps its set-up between calls.
- `isolines(vertices, faces, values, iso_values)`: marching-triangles isolines as ordered polylines.
- `face_gradients`, `vertex_gradients`: discrete gradients of a vertex function (App. A).
- `gaussian_convolution`: smoothing of a vertex function by geodesic Gaussian convolution (Sec. 3.4.4).
- `medial_axis(surface, sources="boundary", *, weights=None, pruning=None)` -> `MedialAxis`: weighted,
  pruned medial axes of boundaries, polylines or points (Sec. 4.3); `medial_axis_distance` the weighted
  distance function of an axis (Eq. 4.1).
- `straightest_geodesic(surface, face, bary, direction, length)`: a straightest geodesic walk (Sec. 4.5.3).
"""

from __future__ import annotations

# Imported eagerly (it does not load Taichi): the function `distance` shares its name with its module,
# and a lazy lookup would hand out the module once anything imported spraytaichi.geodesic.distance
# (medial_axis likewise).
from .distance import GeodesicSolver, distance
from .medial_axis import MedialAxis, MedialAxisPruning, medial_axis, medial_axis_distance

_EXPORTS = {
    "isolines": "level_sets",
    "Isoline": "level_sets",
    "face_gradients": "fields",
    "vertex_gradients": "fields",
    "gaussian_convolution": "fields",
    "straightest_geodesic": "straightest",
}

__all__ = sorted(_EXPORTS) + ["GeodesicSolver", "MedialAxis", "MedialAxisPruning", "distance", "medial_axis",
                              "medial_axis_distance"]


def __getattr__(name: str):
    # Lazy imports keep `import spraytaichi.geodesic` cheap and free of Taichi until a distance is needed.
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
