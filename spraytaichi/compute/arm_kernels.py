"""Taichi kernels for the placement loop (thesis Sec. 5.4-5.5): per-configuration terms of a 6R arm.

The arm is the ortho-parallel, spherical-wrist layout of `spraytaichi.robot.kinematics` (joint axes
z y y x y x, joint i at `joint_origins[i]` in the frame of joint i-1). Every kernel rebuilds the joint
frames from q itself (R_i = R_{i-1} Rot_i(q_i), o_i = o_{i-1} + R_{i-1} origin_i), one configuration
per thread, so no (n, 6, 3, 3) frame array is ever stored.

- `arm_jacobian_measures`: |det J| and sigma_min / sigma_max of the flange Jacobian. The extreme
  eigenvalues of J^T J come from a Householder reduction to a tridiagonal matrix and Newton's method on
  its characteristic polynomial (evaluated by the three-term recurrence, with its derivative), from
  outside the spectrum on each side: from ||J^T J||_F above the largest eigenvalue and from 0 below
  the smallest. The polynomial has only real roots, so those iterations move monotonically onto the
  extreme roots and stop when a step no longer moves them. The accuracy is LAPACK's (an absolute error
  of a few ulps of ||J^T J|| in each eigenvalue).
- `arm_sphere_collisions`: the arm as spheres against a distance grid of the workpiece, with the
  link-bound culling and floor test of `spraytaichi.robot.sphere_proxy.SphereClearance.sphere_collisions`
  (the numpy reference these kernels are tested and benchmarked against).
"""

import numpy as np
import taichi as ti

from .device import ensure_init

F64_1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
F64_2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
F64_3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
I32_1 = ti.types.ndarray(dtype=ti.i32, ndim=1)

# local rotation axis of each joint (0 = x, 1 = y, 2 = z) and, per axis, the two columns of R it mixes
JOINT_AXES = (2, 1, 1, 0, 1, 0)
MIXED_COLUMNS = ((1, 2), (2, 0), (0, 1))
NEWTON_ITERATIONS = 100


@ti.func
def _turn(R, axis: ti.template(), c, s):
    """R Rot_axis(angle) for c = cos, s = sin: only two columns change."""
    a = ti.static(MIXED_COLUMNS[axis])
    out = R
    for k in ti.static(range(3)):
        out[k, a[0]] = c * R[k, a[0]] + s * R[k, a[1]]
        out[k, a[1]] = c * R[k, a[1]] - s * R[k, a[0]]
    return out


@ti.func
def _frames(q: F64_2, n, origins: F64_2):
    """Joint axes Z (3, 6) and joint origins O (3, 6) in the base frame at the configuration q[n]."""
    R = ti.Matrix.identity(ti.f64, 3)
    o = ti.Vector([0.0, 0.0, 0.0])
    Z = ti.Matrix.zero(ti.f64, 3, 6)
    O = ti.Matrix.zero(ti.f64, 3, 6)
    for i in ti.static(range(6)):
        o = o + R @ ti.Vector([origins[i, 0], origins[i, 1], origins[i, 2]])
        R = _turn(R, ti.static(JOINT_AXES[i]), ti.cos(q[n, i]), ti.sin(q[n, i]))
        for k in ti.static(range(3)):
            Z[k, i] = R[k, ti.static(JOINT_AXES[i])]
            O[k, i] = o[k]
    return Z, O


@ti.func
def _char_poly(d, e2, x):
    """det(x I - T) and its derivative for the tridiagonal T with diagonal d (6,) and squared
    off-diagonal e2 (5,)."""
    f0, f1 = 1.0, x - d[0]
    g0, g1 = 0.0, 1.0
    for k in ti.static(range(1, 6)):
        f2 = (x - d[k]) * f1 - e2[k - 1] * f0
        g2 = f1 + (x - d[k]) * g1 - e2[k - 1] * g0
        f0, f1, g0, g1 = f1, f2, g1, g2
    return f1, g1


@ti.func
def _extreme_root(d, e2, start):
    """Newton's method on det(x I - T) from `start` outside the spectrum: the iterates move monotonically
    towards the nearest (extreme) eigenvalue; stop when a step no longer moves x away from the start."""
    x = start
    for _ in range(NEWTON_ITERATIONS):
        f, g = _char_poly(d, e2, x)
        if g == 0.0:
            break
        new = x - f / g
        if not ti.abs(new - start) > ti.abs(x - start):
            break
        x = new
    return x


@ti.func
def _tridiagonal(A):
    """Householder reduction of the symmetric 6x6 A: (diagonal (6,), squared off-diagonal (5,)) of a
    tridiagonal matrix with the same eigenvalues."""
    for k in ti.static(range(4)):
        norm2 = 0.0
        for i in ti.static(range(k + 1, 6)):
            norm2 += A[i, k] * A[i, k]
        tail = norm2 - A[k + 1, k] * A[k + 1, k]
        if tail > 0.0:
            alpha = -ti.sqrt(norm2) if A[k + 1, k] > 0.0 else ti.sqrt(norm2)
            v = ti.Vector.zero(ti.f64, 6)
            for i in ti.static(range(k + 1, 6)):
                v[i] = A[i, k]
            v[k + 1] -= alpha
            scale = 1.0 / ti.sqrt(v.dot(v))
            v *= scale
            # A <- H A H with H = I - 2 v v^T: A - v u^T - u v^T, u = 2 (A v) - 2 (v^T A v) v
            w = ti.Vector.zero(ti.f64, 6)
            for i in ti.static(range(k + 1, 6)):
                for j in ti.static(range(k + 1, 6)):
                    w[i] += A[i, j] * v[j]
            u = 2.0 * w - 2.0 * v.dot(w) * v
            for i in ti.static(range(k + 1, 6)):
                for j in ti.static(range(k + 1, 6)):
                    A[i, j] -= v[i] * u[j] + u[i] * v[j]
            A[k + 1, k] = alpha
    d = ti.Vector([A[i, i] for i in ti.static(range(6))])
    e2 = ti.Vector([A[i + 1, i] * A[i + 1, i] for i in ti.static(range(5))])
    return d, e2


@ti.kernel
def _jacobian_measures(q: F64_2, origins: F64_2, w_m: F64_1, w_c: F64_1):
    for n in range(q.shape[0]):
        Z, O = _frames(q, n, origins)
        J = ti.Matrix.zero(ti.f64, 6, 6)
        for i in ti.static(range(6)):
            z = ti.Vector([Z[0, i], Z[1, i], Z[2, i]])
            lever = ti.Vector([O[0, 5] - O[0, i], O[1, 5] - O[1, i], O[2, 5] - O[2, i]])
            v = z.cross(lever)
            for k in ti.static(range(3)):
                J[k, i] = v[k]
                J[k + 3, i] = z[k]
        # |det J| = |det A det C|: the wrist axes meet at the joint-5 origin (see RobotModel)
        wrist = ti.Vector([O[0, 4], O[1, 4], O[2, 4]])
        A = ti.Matrix.zero(ti.f64, 3, 3)
        C = ti.Matrix.zero(ti.f64, 3, 3)
        for i in ti.static(range(3)):
            a = ti.Vector([Z[0, i], Z[1, i], Z[2, i]]).cross(wrist - ti.Vector([O[0, i], O[1, i], O[2, i]]))
            for k in ti.static(range(3)):
                A[k, i] = a[k]
                C[k, i] = Z[k, i + 3]
        w_m[n] = ti.abs(A.determinant() * C.determinant())
        M = J.transpose() @ J
        d, e2 = _tridiagonal(M)
        frobenius = 0.0
        for i in ti.static(range(6)):
            frobenius += d[i] * d[i]
        for i in ti.static(range(5)):
            frobenius += 2.0 * e2[i]
        highest = _extreme_root(d, e2, ti.sqrt(frobenius) * (1.0 + 1e-12) + 1e-300)
        lowest = _extreme_root(d, e2, -1e-300)
        w_c[n] = ti.sqrt(ti.max(lowest, 0.0) / highest) if highest > 0.0 else 0.0


def _joints(q: np.ndarray) -> np.ndarray:
    q = np.ascontiguousarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 6:
        raise ValueError(f"q must have shape (n, 6), got {q.shape}")
    return q


def arm_jacobian_measures(q: np.ndarray, joint_origins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w_m, w_c) (n,): |det J| and sigma_min / sigma_max of the flange Jacobian at configurations q
    (n, 6) rad of the arm with joint origins (6, 3) m (axes z y y x y x)."""
    ensure_init()
    q = _joints(q)
    w_m, w_c = np.empty(len(q)), np.empty(len(q))
    if len(q):
        _jacobian_measures(q, np.ascontiguousarray(joint_origins, dtype=np.float64), w_m, w_c)
    return w_m, w_c


@ti.func
def _lookup(distance: F64_3, grid: F64_1, p):
    """Value of the padded distance grid at the node nearest to p (workpiece frame); grid = (origin x,
    y, z, spacing, nx, ny, nz): indices clip to [-1, n], where the padding holds +inf. (ti.round and
    numpy's rint differ only on exact half-cell ties, which the grid's margin covers either way.)"""
    value = 0.0
    index = ti.Vector([0, 0, 0])
    for a in ti.static(range(3)):
        i = ti.round((p[a] - grid[a]) / grid[3])
        index[a] = ti.cast(ti.min(ti.max(i, -1.0), grid[4 + a]), ti.i32) + 1
    value = distance[index[0], index[1], index[2]]
    return value


@ti.func
def _outside_gap(grid: F64_1, p):
    """Distance (m) from p to the box of grid cells (0 inside)."""
    gap2 = 0.0
    for a in ti.static(range(3)):
        lo = grid[a] - 0.5 * grid[3]
        hi = grid[a] + (grid[4 + a] - 0.5) * grid[3]
        g = ti.max(ti.max(lo - p[a], p[a] - hi), 0.0)
        gap2 += g * g
    return ti.sqrt(gap2)


@ti.func
def _to_workpiece(B: F64_3, b, p):
    """P_T_M p for the row b of B (k, 4, 4)."""
    out = ti.Vector([0.0, 0.0, 0.0])
    for a in ti.static(range(3)):
        out[a] = B[b, a, 0] * p[0] + B[b, a, 1] * p[1] + B[b, a, 2] * p[2] + B[b, a, 3]
    return out


@ti.kernel
def _sphere_collisions(q: F64_2, origins: F64_2, B: F64_3, row_placement: I32_1, distance: F64_3, grid: F64_1,
                       first: I32_1, centres: F64_2, radii: F64_1, links: F64_2, margin: ti.f64,
                       collides: I32_1):
    # links (7, 6): per group g (0 = base, 1 + l = moving link l) the bounding centre (3), bounding
    # radius, cull value and floor clearance of that group; first (8,): sphere ranges per group
    for n in range(q.shape[0]):
        b = row_placement[n]
        hit = 0
        for s in range(first[0], first[1]):  # base spheres, fixed in the base frame
            if hit == 0:
                c = ti.Vector([centres[s, 0], centres[s, 1], centres[s, 2]])
                if _lookup(distance, grid, _to_workpiece(B, b, c)) < radii[s] + margin:
                    hit = 1
        R = ti.Matrix.identity(ti.f64, 3)
        o = ti.Vector([0.0, 0.0, 0.0])
        for i in ti.static(range(6)):
            o = o + R @ ti.Vector([origins[i, 0], origins[i, 1], origins[i, 2]])
            R = _turn(R, ti.static(JOINT_AXES[i]), ti.cos(q[n, i]), ti.sin(q[n, i]))
            g = i + 1
            if hit == 0 and first[g + 1] > first[g]:
                middle = R @ ti.Vector([links[g, 0], links[g, 1], links[g, 2]]) + o
                at = _to_workpiece(B, b, middle)
                value = _lookup(distance, grid, at)
                clear = False
                if ti.math.isinf(value):
                    clear = _outside_gap(grid, at) > links[g, 3] + grid[3]
                else:
                    clear = value >= links[g, 4]
                if middle[2] < links[g, 5]:
                    clear = False
                if not clear:
                    for s in range(first[g], first[g + 1]):
                        if hit == 0:
                            p = R @ ti.Vector([centres[s, 0], centres[s, 1], centres[s, 2]]) + o
                            if ti.static(i >= 1):
                                if p[2] < radii[s]:
                                    hit = 1
                            if _lookup(distance, grid, _to_workpiece(B, b, p)) < radii[s] + margin:
                                hit = 1
        collides[n] = hit


def arm_sphere_collisions(q: np.ndarray, joint_origins: np.ndarray, base_in_workpiece: np.ndarray,
                          row_placement: np.ndarray, padded_distance: np.ndarray, grid: np.ndarray,
                          first: np.ndarray, centres: np.ndarray, radii: np.ndarray, link_bounds: np.ndarray,
                          margin: float) -> np.ndarray:
    """(m,) bool: a sphere of the arm at configuration q (m, 6) lies below the floor z = 0 of the base
    frame (links 2..6; the base and link 1 stand on it) or closer to the workpiece than its radius +
    margin (m).

    base_in_workpiece (k, 4, 4): P_T_M per placement; row_placement (m,) int: the placement of each row;
    padded_distance (nx + 2, ny + 2, nz + 2): the workpiece distance grid (m) padded with +inf;
    grid (7,): origin (3) m, spacing m, (nx, ny, nz) of the unpadded grid; spheres sorted by group
    (0 = base, 1 + l = link l): first (8,) int the start of each group and the end, centres (s, 3) m in
    the group's frame, radii (s,) m; link_bounds (7, 6): per group its bounding centre (3) m, bounding
    radius m, cull value m (no sphere can collide where the grid value at the centre is at least this)
    and floor clearance m (no sphere is below the floor where the centre is at least this high)."""
    ensure_init()
    q = _joints(q)
    collides = np.zeros(len(q), np.int32)
    if len(q):
        _sphere_collisions(q, np.ascontiguousarray(joint_origins, dtype=np.float64),
                           np.ascontiguousarray(base_in_workpiece, dtype=np.float64),
                           np.ascontiguousarray(row_placement, dtype=np.int32),
                           padded_distance, np.ascontiguousarray(grid, dtype=np.float64),
                           np.ascontiguousarray(first, dtype=np.int32), np.ascontiguousarray(centres, dtype=np.float64),
                           np.ascontiguousarray(radii, dtype=np.float64),
                           np.ascontiguousarray(link_bounds, dtype=np.float64), float(margin), collides)
    return collides.astype(bool)
