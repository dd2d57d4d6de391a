"""Free-form test panels nobody tuned for (DESIGN.md "Test parts and independent references").

- `wavy_panel`: z = a sum of a few sines over a rectangle (default 240 x 180 mm), triangulated
  irregularly: jittered points inside, evenly spaced points on the rim, a Delaunay triangulation of
  their (x, y). Deterministic by seed.
- `cad_panel`: the same kind of surface triangulated as a CAD export does it: columns whose spacing
  follows the curvature across the waves (dense on the crests, sparse on the flanks), few rows along
  the waves, so most triangles are long and thin (aspect ratios up to ~20) and the density varies by
  a factor of ~8.
- `lower_edge_polyline`: points along the panel's lower edge y = -height / 2, a seed curve.

Plain numpy and scipy; the meshes are (vertices (n, 3) mm, faces (m, 3) int64) with faces oriented
so that the normals point up (+z).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

WAVY_SIZE_MM = (240.0, 180.0)


def wavy_height(x: np.ndarray, y: np.ndarray, seed: int = 0, amplitude_scale: float = 1.0) -> np.ndarray:
    """z (mm) of the wavy panel at (x, y) (mm, centred): three sines with amplitudes 6, 4 and 2.5 mm
    (times amplitude_scale), wavelengths 80-200 mm, directions and phases drawn from the seed."""
    rng = np.random.default_rng(seed)
    z = np.zeros(np.broadcast(x, y).shape)
    for amplitude, wavelength in ((6.0, 200.0), (4.0, 130.0), (2.5, 80.0)):
        angle = rng.uniform(0.0, np.pi)
        phase = rng.uniform(0.0, 2.0 * np.pi)
        k = 2.0 * np.pi / wavelength
        z = z + amplitude_scale * amplitude * np.sin(k * (np.cos(angle) * x + np.sin(angle) * y) + phase)
    return z


def wavy_panel(n_vertices: int = 25_400, size_mm: tuple[float, float] = WAVY_SIZE_MM, seed: int = 0,
               amplitude_scale: float = 1.0):
    """The wavy panel with about n_vertices vertices on an irregular triangulation (see module docstring)."""
    width, height = size_mm
    step = np.sqrt(width * height / n_vertices)
    rng = np.random.default_rng(seed + 1)
    nx, ny = int(round(width / step)), int(round(height / step))
    # rim: evenly spaced points, corners included
    bx = np.linspace(-width / 2, width / 2, nx + 1)
    by = np.linspace(-height / 2, height / 2, ny + 1)[1:-1]
    rim = np.vstack([np.column_stack([bx, np.full_like(bx, -height / 2)]),
                     np.column_stack([bx, np.full_like(bx, height / 2)]),
                     np.column_stack([np.full_like(by, -width / 2), by]),
                     np.column_stack([np.full_like(by, width / 2), by])])
    # inside: a grid jittered by up to 0.35 steps, kept at least a third of a step from the rim
    gx, gy = np.meshgrid(bx[1:-1], by, indexing="ij")
    inner = np.column_stack([gx.ravel(), gy.ravel()]) + rng.uniform(-0.35, 0.35, (gx.size, 2)) * step
    keep = ((np.abs(inner[:, 0]) < width / 2 - step / 3) & (np.abs(inner[:, 1]) < height / 2 - step / 3))
    xy = np.vstack([rim, inner[keep]])
    faces = _upward(xy, Delaunay(xy).simplices)
    faces = _drop_slivers(xy, faces)
    vertices = np.column_stack([xy, wavy_height(xy[:, 0], xy[:, 1], seed, amplitude_scale)])
    return vertices, faces


def cad_panel(size_mm: tuple[float, float] = WAVY_SIZE_MM, seed: int = 0, chord_mm: float = 0.003,
              rows: int = 18):
    """The wavy panel of `seed` tessellated like a CAD export (see module docstring).

    Columns x_i are placed so that the chord error of the profile z(x, 0) stays about chord_mm
    (spacing ~ sqrt(8 chord / |z''|), clipped to [0.8, 10] mm); `rows` + 1 rows span the height, with
    a spacing that grows towards the upper edge (as a CAD tessellator that splits the patch unevenly).
    """
    width, height = size_mm
    x = np.linspace(-width / 2, width / 2, 4001)
    z = wavy_height(x, np.zeros_like(x), seed)
    curvature = np.abs(np.gradient(np.gradient(z, x), x))
    spacing = np.clip(np.sqrt(8.0 * chord_mm / np.maximum(curvature, 1e-9)), 0.8, 10.0)
    position = np.concatenate([[0.0], np.cumsum(np.diff(x) / spacing[:-1])])  # columns per mm, integrated
    columns = int(np.ceil(position[-1]))
    cx = np.interp(np.linspace(0.0, position[-1], columns + 1), position, x)
    t = np.linspace(0.0, 1.0, rows + 1)
    cy = -height / 2 + height * (0.4 * t + 0.6 * t ** 2)
    gx, gy = np.meshgrid(cx, cy, indexing="ij")
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    index = np.arange(len(xy)).reshape(len(cx), len(cy))
    a, b, c, d = index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]
    # alternate the diagonal per column, as tessellators of ruled strips do
    flip = (np.arange(len(cx) - 1) % 2 == 1)[:, None] & np.ones_like(a, dtype=bool)
    first = np.where(flip[..., None], np.stack([a, b, d], -1), np.stack([a, b, c], -1)).reshape(-1, 3)
    second = np.where(flip[..., None], np.stack([b, c, d], -1), np.stack([a, c, d], -1)).reshape(-1, 3)
    faces = _upward(xy, np.concatenate([first, second]))
    vertices = np.column_stack([xy, wavy_height(xy[:, 0], xy[:, 1], seed)])
    return vertices, faces


def lower_edge_polyline(size_mm: tuple[float, float] = WAVY_SIZE_MM, seed: int = 0, step_mm: float = 2.0,
                        amplitude_scale: float = 1.0) -> np.ndarray:
    """Points (k, 3) every ~step_mm along the lower edge y = -height / 2 of the wavy panel."""
    width, height = size_mm
    x = np.linspace(-width / 2, width / 2, int(np.ceil(width / step_mm)) + 1)
    y = np.full_like(x, -height / 2)
    return np.column_stack([x, y, wavy_height(x, y, seed, amplitude_scale)])


def _upward(xy: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Faces (m, 3) int64 ordered counter-clockwise in (x, y), so the normals point to +z."""
    p = xy[faces]
    cross = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
    faces = faces.astype(np.int64).copy()
    faces[cross < 0] = faces[cross < 0][:, ::-1]
    return faces


def _drop_slivers(xy: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Faces without the near-zero-area triangles Delaunay may put along the straight rim."""
    p = xy[faces]
    area = 0.5 * np.abs((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                        - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    return faces[area > 1e-9 * np.median(area)]

