"""Taichi kernel of the ball-end milling simulation (thesis Sec. 3.5.3).

The path is sampled; a ball of radius r sits at every sample with its centre c = p + r n (p the cutter
contact point, n the surface normal there). For a query point x with unit normal m (a mesh vertex), the
line x + t m meets the ball |y - c| = r at t = -b -+ sqrt(b^2 - (|d|^2 - r^2)), d = x - c, b = d . m.
The ball removes the material of the line inside it; the material left at x is the lowest ball
entry t_- over all balls the line meets, clamped at 0 (a ball reaching below the surface has cut
it away: zero cusp, gouging is not reported as negative material). Lines that meet no ball with t_- <=
cap get `cap` (the point is not cut, or more than cap is left).

Only centres near q = x + r m (the centre of a ball touching the surface at x) can give t_- <= cap:
over a plane, a ball whose centre lies rho sideways from q leaves more than cap at x once rho^2 >
2 r cap + cap^2, and over a cylinder of curvature k (convex positive) the bound on |c - q| grows by
the factor sqrt(1 + r k). The caller passes this `reach`; the centres are binned in a uniform grid of that cell
size and every query scans the 27 cells round q (CSR by cell: the centres of cell k are
sorted[cell_start[k]:cell_start[k + 1]]). The line-ball test itself is exact, so the reach only
decides which balls are tested. One thread per query point, serial over candidates: the result does
not depend on the thread count.

`material_left_reference` is the same computation in plain numpy over a scipy cKDTree, for tests and
the speed comparison in kernels/bench_milling.py.
"""

import numpy as np
import taichi as ti

from .bvh import F64_ARRAY, I32_ARRAY, VEC3_ARRAY
from .device import ensure_init


@ti.kernel
def _material_left(points: VEC3_ARRAY, normals: VEC3_ARRAY, centres: VEC3_ARRAY, cell_start: I32_ARRAY,
                   origin_x: ti.f64, origin_y: ti.f64, origin_z: ti.f64, cell: ti.f64, nx: ti.i32, ny: ti.i32,
                   nz: ti.i32, radius: ti.f64, cap: ti.f64, out: F64_ARRAY):
    for i in range(points.shape[0]):
        x = points[i]
        m = normals[i]
        q = x + radius * m
        best = cap
        cx = ti.cast(ti.floor((q[0] - origin_x) / cell), ti.i32)
        cy = ti.cast(ti.floor((q[1] - origin_y) / cell), ti.i32)
        cz = ti.cast(ti.floor((q[2] - origin_z) / cell), ti.i32)
        for dz in range(-1, 2):
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    gx, gy, gz = cx + dx, cy + dy, cz + dz
                    if 0 <= gx < nx and 0 <= gy < ny and 0 <= gz < nz:
                        k = gx + nx * (gy + ny * gz)
                        for j in range(cell_start[k], cell_start[k + 1]):
                            d = x - centres[j]
                            b = d.dot(m)
                            disc = b * b - (d.dot(d) - radius * radius)
                            if disc >= 0.0:
                                entry = -b - ti.sqrt(disc)
                                exit_ = -b + ti.sqrt(disc)
                                if exit_ >= 0.0 and entry < best and (centres[j] - q).norm() <= cell:
                                    best = entry
        out[i] = ti.max(best, 0.0)


def centre_grid(centres: np.ndarray, cell_mm: float):
    """Bin centres (k, 3) into a uniform grid of cell size cell_mm.

    Returns (sorted centres (k, 3), cell_start (cells + 1,) int32, origin (3,), shape (3,) ints).
    """
    origin = centres.min(axis=0) - 1e-9
    shape = np.maximum(np.floor((centres.max(axis=0) - origin) / cell_mm).astype(np.int64) + 1, 1)
    if int(np.prod(shape)) > 50_000_000:
        raise MemoryError(f"the milling grid would have {int(np.prod(shape)):,} cells; the tool is tiny against the part")
    index = np.floor((centres - origin) / cell_mm).astype(np.int64)
    linear = index[:, 0] + shape[0] * (index[:, 1] + shape[1] * index[:, 2])
    order = np.argsort(linear, kind="stable")
    start = np.searchsorted(linear[order], np.arange(int(np.prod(shape)) + 1)).astype(np.int32)
    return np.ascontiguousarray(centres[order]), start, origin, shape


def tool_reach(radius_mm: float, cap_mm: float, max_convex_curvature: float = 0.0) -> float:
    """The largest |c - q| of a ball centre that can leave at most cap_mm at a point (see module
    docstring): sqrt((1 + r k) (2 r cap + cap^2)), k the largest convex curvature of the surface."""
    return float(np.sqrt((1.0 + radius_mm * max(max_convex_curvature, 0.0)) * (2.0 * radius_mm * cap_mm + cap_mm ** 2)))


def material_left(points: np.ndarray, normals: np.ndarray, centres: np.ndarray, radius_mm: float,
                  cap_mm: float, reach_mm: float) -> np.ndarray:
    """Material left (k,) mm at each query point (k, 3) along its unit normal (k, 3) after balls of
    radius radius_mm at centres (c, 3); at most cap_mm; balls tested: centres within reach_mm of
    point + r normal (see module docstring and tool_reach)."""
    ensure_init()
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 3)
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 3)
    out = np.full(len(points), float(cap_mm))
    if len(points) == 0 or len(centres) == 0:
        return out
    cell = float(reach_mm)
    ordered, start, origin, shape = centre_grid(centres, cell)
    _material_left(points, normals, ordered, start, float(origin[0]), float(origin[1]), float(origin[2]), cell,
                   int(shape[0]), int(shape[1]), int(shape[2]), float(radius_mm), float(cap_mm), out)
    return out


def material_left_reference(points: np.ndarray, normals: np.ndarray, centres: np.ndarray, radius_mm: float,
                            cap_mm: float, chunk: int = 2000) -> np.ndarray:
    """The same material as material_left in plain numpy, testing every ball within r + cap of each
    point (cKDTree neighbour lists; no reach bound), for tests and benchmarks."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    out = np.full(len(points), float(cap_mm))
    if len(points) == 0 or len(centres) == 0:
        return out
    tree = cKDTree(centres)
    for begin in range(0, len(points), chunk):
        x, m = points[begin:begin + chunk], normals[begin:begin + chunk]
        pairs = tree.sparse_distance_matrix(cKDTree(x), radius_mm + cap_mm, output_type="ndarray")
        j, i = pairs["i"], pairs["j"]  # centre index, query index (within the chunk)
        d = x[i] - centres[j]
        b = np.einsum("ki,ki->k", d, m[i])
        disc = b * b - (np.einsum("ki,ki->k", d, d) - radius_mm ** 2)
        hit = disc >= 0
        root = np.sqrt(np.where(hit, disc, 0.0))
        entry, leave = -b - root, -b + root
        use = hit & (leave >= 0)
        best = np.full(len(x), float(cap_mm))
        np.minimum.at(best, i[use], entry[use])
        out[begin:begin + chunk] = np.maximum(best, 0.0)
    return out


__all__ = ["material_left", "material_left_reference", "centre_grid", "tool_reach"]
