"""Taichi kernels of the deposition model: cone culling, visibility of (gun, sample) pairs, coating sums.

The coating at sample p_i is h_i = sum_j f_ij delta_ij V_T t_j (thesis Eq. 2.11). Only pairs inside
the spray cone, on the front side of the surface, and with a free line of sight contribute, so the sum
runs over a sparse pair list kept in CSR form by sample: the guns of sample i are
pair_gun[sample_ptr[i]:sample_ptr[i + 1]], in increasing gun order. That is the sparsity pattern of the
(samples x guns) influence matrix, so optimisers reuse it for heights and Jacobians.

Every kernel loops over samples (or pairs) in parallel with a serial inner loop, so sums are
accumulated in a fixed order and results are bit-for-bit repeatable. The flux formula (see
spraytaichi.deposition.gun for the model and its numpy reference) is written once, in `flux`.

Array conventions: positions and directions (k, 3) float64 mm; gun_params float64 (8,), the sticking
id and the profile table (T,) as produced by GunModel.kernel_params().
"""

import numpy as np
import taichi as ti

from .bvh import F64_ARRAY, I32_ARRAY, VEC3_ARRAY, BVHPack, TriangleBVH, closest_hit
from .device import ensure_init

I8_ARRAY = ti.types.ndarray(dtype=ti.i8, ndim=1)


@ti.func
def profile_density(cos_theta, gun_params: ti.template(), profile_table: ti.template()):
    """Theta and dTheta/dcos(theta) from `profile_table`, the normalised profile sampled at equal steps
    of cos(theta) over [cos(gamma), 1] and interpolated linearly: every profile is smooth in
    cos(theta), and the table avoids an acos and an exp per pair. The derivative is the slope of the
    table segment, so it is exact for the function actually evaluated."""
    last = profile_table.shape[0] - 1
    scale = last / (1.0 - gun_params[0])
    u = (cos_theta - gun_params[0]) * scale
    k = ti.min(ti.cast(u, ti.i32), last - 1)
    frac = ti.min(u - k, 1.0)
    slope = profile_table[k + 1] - profile_table[k]
    return profile_table[k] + frac * slope, slope * scale


@ti.func
def sticking_fraction(cos_impact, gun_params: ti.template(), sticking_id):
    """zeta and dzeta/dcos(theta_imp): constant zeta0 (id 0) or zeta0 cos^k (id 1)."""
    zeta = gun_params[6]
    dzeta = 0.0
    if sticking_id == 1:
        zeta = gun_params[6] * cos_impact ** gun_params[7]
        if gun_params[7] != 0.0:
            dzeta = gun_params[6] * gun_params[7] * cos_impact ** (gun_params[7] - 1.0)
    return zeta, dzeta


@ti.func
def flux(gun_pos, spray_dir, point, normal, gun_params: ti.template(), sticking_id, profile_table: ti.template()):
    """f(p, q) of Eq. 2.1 in 1/mm^2; zero outside the cone or on the back side."""
    ray = point - gun_pos
    inv_r = 1.0 / ti.sqrt(ray.dot(ray))
    cos_theta = ray.dot(spray_dir) * inv_r
    cos_impact = -ray.dot(normal) * inv_r
    value = 0.0
    if cos_impact > 0.0 and cos_theta >= gun_params[0]:
        theta_density, _ = profile_density(cos_theta, gun_params, profile_table)
        zeta, _ = sticking_fraction(cos_impact, gun_params, sticking_id)
        value = cos_impact * theta_density * zeta * inv_r * inv_r
    return value


@ti.func
def in_cone(gun_pos, spray_dir, point, normal, cos_gamma):
    """True when the point lies inside the spray cone and its surface faces the gun."""
    ray = point - gun_pos
    r = ray.norm()
    return ray.dot(spray_dir) >= cos_gamma * r and ray.dot(normal) < 0.0


@ti.kernel
def _cone_pair_counts(gun_pos: VEC3_ARRAY, spray_dir: VEC3_ARRAY, sample_pos: VEC3_ARRAY, sample_normal: VEC3_ARRAY,
                      cos_gamma: ti.f64, counts: I32_ARRAY):
    for i in range(sample_pos.shape[0]):
        count = 0
        for j in range(gun_pos.shape[0]):
            if in_cone(gun_pos[j], spray_dir[j], sample_pos[i], sample_normal[i], cos_gamma):
                count += 1
        counts[i] = count


@ti.kernel
def _cone_pair_fill(gun_pos: VEC3_ARRAY, spray_dir: VEC3_ARRAY, sample_pos: VEC3_ARRAY, sample_normal: VEC3_ARRAY,
                    cos_gamma: ti.f64, sample_ptr: I32_ARRAY, pair_gun: I32_ARRAY):
    for i in range(sample_pos.shape[0]):
        k = sample_ptr[i]
        for j in range(gun_pos.shape[0]):
            if in_cone(gun_pos[j], spray_dir[j], sample_pos[i], sample_normal[i], cos_gamma):
                pair_gun[k] = j
                k += 1


@ti.kernel
def _pairs_blocked(pair_sample: I32_ARRAY, pair_gun: I32_ARRAY, gun_pos: VEC3_ARRAY, sample_pos: VEC3_ARRAY,
                   sample_face: I32_ARRAY, end_margin: ti.f64, tree: BVHPack, blocked: I8_ARRAY):
    for k in range(pair_sample.shape[0]):
        i = pair_sample[k]
        origin = gun_pos[pair_gun[k]]
        direction = sample_pos[i] - origin
        margin = end_margin / ti.max(direction.norm(), 1e-300)
        _, face = closest_hit(origin, direction, margin, 1.0 - margin, sample_face[i], 1, tree)
        blocked[k] = ti.cast(1 if face >= 0 else 0, ti.i8)


@ti.kernel
def _deposit_pairs(sample_ptr: I32_ARRAY, pair_gun: I32_ARRAY, gun_pos: VEC3_ARRAY, spray_dir: VEC3_ARRAY,
                   gun_time: F64_ARRAY, sample_pos: VEC3_ARRAY, sample_normal: VEC3_ARRAY, gun_params: F64_ARRAY,
                   sticking_id: ti.i32, profile_table: F64_ARRAY, flow: ti.f64, height: F64_ARRAY):
    for i in range(sample_pos.shape[0]):
        total = 0.0
        for k in range(sample_ptr[i], sample_ptr[i + 1]):
            j = pair_gun[k]
            total += flux(gun_pos[j], spray_dir[j], sample_pos[i], sample_normal[i], gun_params, sticking_id, profile_table) * gun_time[j]
        height[i] = flow * total


@ti.kernel
def _pair_flux(sample_ptr: I32_ARRAY, pair_gun: I32_ARRAY, gun_pos: VEC3_ARRAY, spray_dir: VEC3_ARRAY,
               sample_pos: VEC3_ARRAY, sample_normal: VEC3_ARRAY, gun_params: F64_ARRAY, sticking_id: ti.i32,
               profile_table: F64_ARRAY, values: F64_ARRAY):
    for i in range(sample_pos.shape[0]):
        for k in range(sample_ptr[i], sample_ptr[i + 1]):
            j = pair_gun[k]
            values[k] = flux(gun_pos[j], spray_dir[j], sample_pos[i], sample_normal[i], gun_params, sticking_id,
                             profile_table)


def _vec3(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64).reshape(-1, 3)


def _i32(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.int32)


def cone_pairs(gun_pos: np.ndarray, spray_dir: np.ndarray, sample_pos: np.ndarray, sample_normal: np.ndarray,
               cos_gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """All (sample, gun) pairs with the sample inside the gun's cone and facing it (no visibility yet).

    gun_pos, spray_dir (G, 3); sample_pos, sample_normal (S, 3); cos_gamma = cos(opening half-angle).
    Returns (sample_ptr (S+1,) int32, pair_gun (P,) int32), the CSR lists of guns per sample.
    Cost O(G * S) cheap tests, e.g. 23 million for 3,000 guns and 7,500 samples.
    """
    ensure_init()
    gun_pos, spray_dir, sample_pos, sample_normal = map(_vec3, (gun_pos, spray_dir, sample_pos, sample_normal))
    counts = np.zeros(len(sample_pos), dtype=np.int32)
    if len(sample_pos) == 0 or len(gun_pos) == 0:
        return np.zeros(len(sample_pos) + 1, dtype=np.int32), np.zeros(0, dtype=np.int32)
    _cone_pair_counts(gun_pos, spray_dir, sample_pos, sample_normal, float(cos_gamma), counts)
    sample_ptr = np.zeros(len(sample_pos) + 1, dtype=np.int64)
    np.cumsum(counts, out=sample_ptr[1:])
    if sample_ptr[-1] >= 2**31:
        raise MemoryError(f"{sample_ptr[-1]} gun-sample pairs exceed the int32 pair index; use fewer guns or samples")
    sample_ptr = sample_ptr.astype(np.int32)
    pair_gun = np.empty(int(sample_ptr[-1]), dtype=np.int32)
    _cone_pair_fill(gun_pos, spray_dir, sample_pos, sample_normal, float(cos_gamma), sample_ptr, pair_gun)
    return sample_ptr, pair_gun


def pairs_blocked(bvh: TriangleBVH, sample_ptr: np.ndarray, pair_gun: np.ndarray, gun_pos: np.ndarray,
                  sample_pos: np.ndarray, sample_face: np.ndarray) -> np.ndarray:
    """Visibility of every pair: True where the segment gun -> sample is blocked by the mesh, (P,) bool.

    sample_face (S,) int: the face each sample lies on (ignored as a blocker; -1 for none).
    """
    sample_ptr, pair_gun, sample_face = _i32(sample_ptr), _i32(pair_gun), _i32(sample_face)
    pair_sample = np.repeat(np.arange(len(sample_ptr) - 1, dtype=np.int32), np.diff(sample_ptr))
    blocked = np.zeros(len(pair_gun), dtype=np.int8)
    if len(pair_gun):
        _pairs_blocked(pair_sample, pair_gun, _vec3(gun_pos), _vec3(sample_pos), sample_face, bvh.end_margin_mm,
                       bvh.pack, blocked)
    return blocked.astype(bool)


def deposit_pairs(sample_ptr: np.ndarray, pair_gun: np.ndarray, gun_pos: np.ndarray, spray_dir: np.ndarray,
                  gun_time: np.ndarray, sample_pos: np.ndarray, sample_normal: np.ndarray,
                  gun_params: np.ndarray, sticking_id: int, profile_table: np.ndarray, flow: float) -> np.ndarray:
    """Coating height of every sample from the listed pairs, h_i = V_T sum_k f_ik t_gun(k), (S,) mm.

    gun_time (G,) s. The pair list must already exclude invisible pairs.
    """
    ensure_init()
    height = np.zeros(len(sample_pos), dtype=np.float64)
    if len(sample_pos):
        _deposit_pairs(_i32(sample_ptr), _i32(pair_gun), _vec3(gun_pos), _vec3(spray_dir),
                       np.ascontiguousarray(gun_time, dtype=np.float64), _vec3(sample_pos), _vec3(sample_normal),
                       np.ascontiguousarray(gun_params, dtype=np.float64), int(sticking_id),
                       np.ascontiguousarray(profile_table, dtype=np.float64), float(flow), height)
    return height


def pair_flux(sample_ptr: np.ndarray, pair_gun: np.ndarray, gun_pos: np.ndarray, spray_dir: np.ndarray,
              sample_pos: np.ndarray, sample_normal: np.ndarray, gun_params: np.ndarray,
              sticking_id: int, profile_table: np.ndarray) -> np.ndarray:
    """f_ij of every listed pair, (P,) 1/mm^2, in CSR order (the data array of the influence matrix)."""
    ensure_init()
    values = np.zeros(len(pair_gun), dtype=np.float64)
    if len(pair_gun):
        _pair_flux(_i32(sample_ptr), _i32(pair_gun), _vec3(gun_pos), _vec3(spray_dir), _vec3(sample_pos),
                   _vec3(sample_normal), np.ascontiguousarray(gun_params, dtype=np.float64), int(sticking_id),
                   np.ascontiguousarray(profile_table, dtype=np.float64), values)
    return values
