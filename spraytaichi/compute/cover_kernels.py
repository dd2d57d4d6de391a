"""Taichi kernels of the gun configuration cover (thesis Sec. 2.6-2.7): fluxes and their distance derivatives.

A cover gun j has a base point m_j on the surface, a unit axis a_j pointing away from the surface and a
distance d_j; its reference point is q_j = m_j + a_j d_j and it sprays along s_j = -a_j (Eq. 2.3). For
every listed (sample, gun) pair the kernel returns f_ij = f(p_i, q_j) of the deposition model and the
exact derivative df_ij / dd_j, the entries the height error rows of the Jacobian need (Sec. 2.7). With
ray = p - q (so d ray / dd = s), r = |ray|, c_t = cos(theta) = ray.s / r and c_i = cos(theta_imp) = -ray.n / r:

    dr/dd = c_t,   dc_t/dd = (1 - c_t^2) / r,   dc_i/dd = (-(s.n) - c_i c_t) / r,
    f = c_i Theta(c_t) zeta(c_i) / r^2,
    df/dd = [dc_i Theta zeta + c_i Theta'(c_t) dc_t zeta + c_i Theta dzeta] / r^2 - 2 f c_t / r.

Theta and zeta (with their derivatives) come from deposition_kernels.profile_density and
sticking_fraction, the same functions the coating sum uses, so the derivative is exact for the
function actually evaluated.
Pairs with the sample outside the (current) cone or facing away give 0 for both.

Array conventions: as in deposition_kernels (CSR pair list by sample, float64, (k, 3) vectors).
"""

import numpy as np
import taichi as ti

from .bvh import F64_ARRAY, I32_ARRAY, VEC3_ARRAY
from .deposition_kernels import profile_density, sticking_fraction
from .device import ensure_init


@ti.kernel
def _flux_and_distance_derivative(sample_ptr: I32_ARRAY, pair_gun: I32_ARRAY, gun_base: VEC3_ARRAY,
                                  gun_axis: VEC3_ARRAY, gun_distance: F64_ARRAY, sample_pos: VEC3_ARRAY,
                                  sample_normal: VEC3_ARRAY, gun_params: F64_ARRAY, sticking_id: ti.i32,
                                  profile_table: F64_ARRAY, flux: F64_ARRAY, dflux: F64_ARRAY):
    for i in range(sample_pos.shape[0]):
        p = sample_pos[i]
        n = sample_normal[i]
        for k in range(sample_ptr[i], sample_ptr[i + 1]):
            j = pair_gun[k]
            s = -gun_axis[j]
            q = gun_base[j] + gun_axis[j] * gun_distance[j]
            ray = p - q
            inv_r = 1.0 / ti.sqrt(ray.dot(ray))
            ct = ray.dot(s) * inv_r
            ci = -ray.dot(n) * inv_r
            value = 0.0
            deriv = 0.0
            if ci > 0.0 and ct >= gun_params[0]:
                theta, dtheta_dct = profile_density(ct, gun_params, profile_table)
                zeta, dzeta_dci = sticking_fraction(ci, gun_params, sticking_id)
                dct = (1.0 - ct * ct) * inv_r
                dci = (-s.dot(n) - ci * ct) * inv_r
                inv_r2 = inv_r * inv_r
                value = ci * theta * zeta * inv_r2
                deriv = (dci * theta * zeta + ci * dtheta_dct * dct * zeta + ci * theta * dzeta_dci * dci) * inv_r2 \
                    - 2.0 * value * ct * inv_r
            flux[k] = value
            dflux[k] = deriv


def flux_and_distance_derivative(sample_ptr: np.ndarray, pair_gun: np.ndarray, gun_base: np.ndarray,
                                 gun_axis: np.ndarray, gun_distance: np.ndarray, sample_pos: np.ndarray,
                                 sample_normal: np.ndarray, gun_params: np.ndarray, sticking_id: int,
                                 profile_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """f_ij and df_ij/dd_j for every listed pair, each (P,) float64 (1/mm^2 and 1/mm^3), CSR order.

    sample_ptr (S+1,) int32, pair_gun (P,) int32: guns per sample; gun_base, gun_axis (G, 3) (axis unit,
    away from the surface); gun_distance (G,) mm; sample_pos, sample_normal (S, 3); gun parameters from
    GunModel.kernel_params().
    """
    ensure_init()
    flux = np.zeros(len(pair_gun), dtype=np.float64)
    dflux = np.zeros(len(pair_gun), dtype=np.float64)
    if len(pair_gun):
        _flux_and_distance_derivative(
            np.ascontiguousarray(sample_ptr, dtype=np.int32), np.ascontiguousarray(pair_gun, dtype=np.int32),
            np.ascontiguousarray(gun_base, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(gun_axis, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(gun_distance, dtype=np.float64),
            np.ascontiguousarray(sample_pos, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(sample_normal, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(gun_params, dtype=np.float64), int(sticking_id),
            np.ascontiguousarray(profile_table, dtype=np.float64), flux, dflux)
    return flux, dflux
