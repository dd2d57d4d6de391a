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

Swept balls (`material_left_swept`): a ball moving along a straight piece of its centre path sweeps a
capsule (all points within r of the segment a b). Consecutive samples joined by capsules give the
material of a continuously moving tool, without the feed marks of balls sample_mm apart (over a plane
those add (sample_mm / 2)^2 / (2 r) along the ridge, 3 % of a 0.1 mm cusp for r = 10 mm and 0.5 mm
samples). The line x + t m meets the capsule in one interval of t (the capsule is convex); its ends are
the smallest and largest t where the line crosses the capsule's boundary: the two end spheres and the
cylinder |(d + t m) x u| = r (d = x - a, u the unit axis) where the foot (d + t m) . u lies on the
segment. The kernel also returns which capsule leaves the least material (the winner); where the winner
changes from one pass to the next the material has its ridge (the V between two passes), which the cusp
statistics bisect for (spraytaichi.paths.milling.ridge_apexes).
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


def grid_order(centres: np.ndarray, cell_mm: float):
    """Bin points (k, 3) into a uniform grid of cell size cell_mm.

    Returns (order (k,): the points sorted by cell, cell_start (cells + 1,) int32, origin (3,), shape (3,) ints).
    """
    origin = centres.min(axis=0) - 1e-9
    shape = np.maximum(np.floor((centres.max(axis=0) - origin) / cell_mm).astype(np.int64) + 1, 1)
    if int(np.prod(shape)) > 50_000_000:
        raise MemoryError(f"the milling grid would have {int(np.prod(shape)):,} cells; the tool is tiny against the part")
    index = np.floor((centres - origin) / cell_mm).astype(np.int64)
    linear = index[:, 0] + shape[0] * (index[:, 1] + shape[1] * index[:, 2])
    order = np.argsort(linear, kind="stable")
    start = np.searchsorted(linear[order], np.arange(int(np.prod(shape)) + 1)).astype(np.int32)
    return order, start, origin, shape


def centre_grid(centres: np.ndarray, cell_mm: float):
    """Bin centres (k, 3) into a uniform grid of cell size cell_mm.

    Returns (sorted centres (k, 3), cell_start (cells + 1,) int32, origin (3,), shape (3,) ints).
    """
    order, start, origin, shape = grid_order(centres, cell_mm)
    return np.ascontiguousarray(centres[order]), start, origin, shape


@ti.func
def _sphere_span(x, m, c, radius):
    """(entry, exit) of the line x + t m through the ball of radius `radius` at c; (1e30, -1e30) if missed."""
    d = x - c
    b = d.dot(m)
    disc = b * b - (d.dot(d) - radius * radius)
    entry, leave = 1e30, -1e30
    if disc >= 0.0:
        root = ti.sqrt(disc)
        entry, leave = -b - root, -b + root
    return entry, leave


@ti.func
def _on_segment(d, m, u, length, t, entry, leave):
    """Widen (entry, leave) by t where the line's point d + t m (relative to the segment start) lies
    alongside the segment (its foot on the axis u between 0 and length)."""
    along = (d + t * m).dot(u)
    new_entry, new_leave = entry, leave
    if 0.0 <= along <= length:
        new_entry, new_leave = ti.min(entry, t), ti.max(leave, t)
    return new_entry, new_leave


@ti.func
def _capsule_span(x, m, a, b, radius):
    """(entry, exit) of the line x + t m through the capsule of radius `radius` round the segment a b
    (see module docstring); (1e30, -1e30) if missed."""
    e = b - a
    length2 = e.dot(e)
    entry, leave = _sphere_span(x, m, a, radius)
    entry_b, leave_b = _sphere_span(x, m, b, radius)
    entry, leave = ti.min(entry, entry_b), ti.max(leave, leave_b)
    if length2 > 1e-24:
        length = ti.sqrt(length2)
        u = e / length
        d = x - a
        mp = m - m.dot(u) * u
        dp = d - d.dot(u) * u
        qa = mp.dot(mp)
        if qa > 1e-18:
            qb = dp.dot(mp)
            disc = qb * qb - qa * (dp.dot(dp) - radius * radius)
            if disc >= 0.0:
                root = ti.sqrt(disc)
                entry, leave = _on_segment(d, m, u, length, (-qb - root) / qa, entry, leave)
                entry, leave = _on_segment(d, m, u, length, (-qb + root) / qa, entry, leave)
    return entry, leave


@ti.func
def _pass_material(x, m, starts: ti.template(), ends: ti.template(), chain: ti.template(), piece, window, radius,
                   cap):
    """The material left at x along m by the pieces of one pass: those of piece's chain at most
    `window` places from it (starts, ends the centre segments in tool order; at most cap)."""
    best = cap
    for j in range(ti.max(piece - window, 0), ti.min(piece + window + 1, starts.shape[0])):
        if chain[j] == chain[piece]:
            entry, leave = _capsule_span(x, m, starts[j], ends[j], radius)
            if leave >= 0.0 and entry < best:
                best = entry
    return ti.max(best, 0.0)


@ti.kernel
def _pair_ridges(first: VEC3_ARRAY, first_normal: VEC3_ARRAY, second: VEC3_ARRAY, second_normal: VEC3_ARRAY,
                 first_piece: I32_ARRAY, second_piece: I32_ARRAY, starts: VEC3_ARRAY, ends: VEC3_ARRAY,
                 chain: I32_ARRAY, window: ti.i32, radius: ti.f64, cap: ti.f64, steps: ti.i32,
                 apex: VEC3_ARRAY, apex_normal: VEC3_ARRAY, height: F64_ARRAY):
    for i in range(first.shape[0]):
        low, high = 0.0, 1.0  # the first pass leaves less material at low, the second at high
        for _ in range(steps):
            t = 0.5 * (low + high)
            x = (1.0 - t) * first[i] + t * second[i]
            m = ((1.0 - t) * first_normal[i] + t * second_normal[i]).normalized()
            ha = _pass_material(x, m, starts, ends, chain, first_piece[i], window, radius, cap)
            hb = _pass_material(x, m, starts, ends, chain, second_piece[i], window, radius, cap)
            if ha <= hb:
                low = t
            else:
                high = t
        t = 0.5 * (low + high)
        x = (1.0 - t) * first[i] + t * second[i]
        m = ((1.0 - t) * first_normal[i] + t * second_normal[i]).normalized()
        apex[i] = x
        apex_normal[i] = m
        height[i] = ti.min(_pass_material(x, m, starts, ends, chain, first_piece[i], window, radius, cap),
                           _pass_material(x, m, starts, ends, chain, second_piece[i], window, radius, cap))


@ti.kernel
def _material_left_swept(points: VEC3_ARRAY, normals: VEC3_ARRAY, starts: VEC3_ARRAY, ends: VEC3_ARRAY,
                         cell_start: I32_ARRAY, origin_x: ti.f64, origin_y: ti.f64, origin_z: ti.f64, cell: ti.f64,
                         nx: ti.i32, ny: ti.i32, nz: ti.i32, radius: ti.f64, half_length: ti.f64, reach: ti.f64,
                         out: F64_ARRAY, winner: I32_ARRAY):
    for i in range(points.shape[0]):
        x = points[i]
        m = normals[i]
        q = x + radius * m
        best = out[i]  # the cap, or a value known to be reached (the winner stays -1 unless a capsule cuts lower)
        who = -1
        cx = ti.cast(ti.floor((q[0] - origin_x) / cell), ti.i32)
        cy = ti.cast(ti.floor((q[1] - origin_y) / cell), ti.i32)
        cz = ti.cast(ti.floor((q[2] - origin_z) / cell), ti.i32)
        for o in range(27):
            o_c = (o + 13) % 27  # the cell of q first: a low `best` early lets the bound below skip most capsules
            gx, gy, gz = cx + o_c % 3 - 1, cy + (o_c // 3) % 3 - 1, cz + o_c // 9 - 1
            if 0 <= gx < nx and 0 <= gy < ny and 0 <= gz < nz:
                k = gx + nx * (gy + ny * gz)
                for j in range(cell_start[k], cell_start[k + 1]):
                    a = starts[j]
                    e = ends[j] - a
                    length2 = e.dot(e)
                    foot = 0.0
                    if length2 > 0.0:
                        foot = ti.min(ti.max((q - a).dot(e) / length2, 0.0), 1.0)
                    if (a + foot * e - q).norm() <= reach:
                        # the capsule lies inside the ball round its midpoint of radius r + half_length:
                        # where that ball enters no lower than `best`, neither does the capsule
                        bound, _ = _sphere_span(x, m, a + 0.5 * e, radius + half_length)
                        if bound < best:
                            entry, leave = _capsule_span(x, m, a, ends[j], radius)
                            if leave >= 0.0 and entry < best:
                                best = entry
                                who = j
        out[i] = ti.max(best, 0.0)
        winner[i] = who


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


def material_left_swept(points: np.ndarray, normals: np.ndarray, starts: np.ndarray, ends: np.ndarray,
                        radius_mm: float, cap_mm: float, reach_mm: float, below: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Material left (k,) mm at each query point (k, 3) along its unit normal (k, 3) after a ball of
    radius radius_mm swept along the centre segments starts (c, 3) -> ends (c, 3) (capsules; see module
    docstring), at most cap_mm, and the winner (k,) int: the index of the capsule that leaves the least
    material, -1 where none leaves less than cap_mm. Capsules tested: those whose segment comes within
    reach_mm of point + r normal (tool_reach). below (k,) mm, optional: only capsules that leave less
    than this are looked for (the material is then the lower of below and theirs, the winner -1 where
    none does): the check that no other pass cuts lower than a known one, much faster."""
    ensure_init()
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.ascontiguousarray(normals, dtype=np.float64).reshape(-1, 3)
    starts = np.ascontiguousarray(starts, dtype=np.float64).reshape(-1, 3)
    ends = np.ascontiguousarray(ends, dtype=np.float64).reshape(-1, 3)
    out = np.full(len(points), float(cap_mm))
    if below is not None:
        out = np.ascontiguousarray(np.minimum(np.asarray(below, dtype=np.float64), cap_mm))
    winner = np.full(len(points), -1, dtype=np.int32)
    if len(points) == 0 or len(starts) == 0:
        return out, winner
    half = 0.5 * float(np.linalg.norm(ends - starts, axis=1).max())
    # a capsule within reach of q has its midpoint within reach + half its length: the 27 cells hold it
    cell = float(reach_mm) + half
    order, start, origin, shape = grid_order(0.5 * (starts + ends), cell)
    _material_left_swept(points, normals, np.ascontiguousarray(starts[order]), np.ascontiguousarray(ends[order]),
                         start, float(origin[0]), float(origin[1]), float(origin[2]), cell, int(shape[0]),
                         int(shape[1]), int(shape[2]), float(radius_mm), half * (1 + 1e-9) + 1e-12,
                         float(reach_mm), out, winner)
    found = winner >= 0
    winner[found] = order[winner[found]].astype(np.int32)
    return out, winner


def pair_ridges(first: np.ndarray, first_normal: np.ndarray, second: np.ndarray, second_normal: np.ndarray,
                first_piece: np.ndarray, second_piece: np.ndarray, starts: np.ndarray, ends: np.ndarray,
                chain: np.ndarray, radius_mm: float, cap_mm: float, window: int, steps: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where two passes leave equal material on the lines first (k, 3) -> second (k, 3) (normals
    interpolated linearly from first_normal to second_normal and renormalised): the apex of the V
    between them. Pass A is the piece first_piece (k,) of the centre segments starts, ends (c, 3) in
    tool order and the pieces of its chain (c,) at most `window` places from it; pass B likewise from
    second_piece. Bisection (`steps` halvings of the line) on which pass leaves less, A at first and B
    at second. Returns the apexes (k, 3), their normals (k, 3) and the material there (k,) mm, the lower
    of the two passes' (at most cap_mm); other passes are not looked at (the caller checks)."""
    ensure_init()
    k = len(first)
    apex, normal, height = np.zeros((k, 3)), np.zeros((k, 3)), np.zeros(k)
    if k == 0:
        return apex, normal, height

    def f64(a):
        return np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 3)

    _pair_ridges(f64(first), f64(first_normal), f64(second), f64(second_normal),
                 np.ascontiguousarray(first_piece, dtype=np.int32), np.ascontiguousarray(second_piece, dtype=np.int32),
                 f64(starts), f64(ends), np.ascontiguousarray(chain, dtype=np.int32), int(window), float(radius_mm),
                 float(cap_mm), int(steps), apex, normal, height)
    return apex, normal, height


def material_left_swept_reference(points: np.ndarray, normals: np.ndarray, starts: np.ndarray, ends: np.ndarray,
                                  radius_mm: float, cap_mm: float, steps: int = 64) -> np.ndarray:
    """The swept material of material_left_swept approximated in plain numpy by `steps` + 1 balls along
    every segment (material_left_reference), for tests: it converges to the capsules' from above."""
    fraction = np.linspace(0.0, 1.0, steps + 1)[None, :, None]
    centres = (starts[:, None, :] * (1 - fraction) + ends[:, None, :] * fraction).reshape(-1, 3)
    return material_left_reference(points, normals, centres, radius_mm, cap_mm)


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


__all__ = ["material_left", "material_left_reference", "material_left_swept", "material_left_swept_reference",
           "pair_ridges", "centre_grid", "grid_order", "tool_reach"]
