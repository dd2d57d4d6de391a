"""The objective Z of the gun configuration cover (thesis Eq. 2.13-2.22) as the residual vector of Sec. 2.7.

Variables x = (d_0..d_{n-1}, t_M,0..t_M,n-1): gun distances (mm) and spray time densities (s/mm^2).
Z(x) = ||Zhat(x)||^2 with Zhat stacked as

    Zhat_e,i  = sqrt(C_e / m) (h_s,i - sum_j f_ij(d_j) V_T t_M,j / rho_j) / h_mean      i over the m samples
    Zhat_d,j  = sqrt(C_d rho_j / n) (d_j - d_j,int) / d_s                              d_int = W d
    Zhat_t,j  = sqrt(C_t rho_j / n) (1 / t_M,j - v_j,int) / v_s                        v_int = W (1 / t_M)
    Zhat_sd,j = sqrt(C_sd / n) (d_j - d_s) / d_s

with rho_j = 1 / A_j, W the row-normalised cotangent 1-ring interpolation over the guns, and m the
number of samples whose error counts (samples of an excluded boundary band have weight 0 and do not
count in m). The Jacobian is exact: df_ij/dd_j comes from the Taichi kernel in
compute.cover_kernels (analytic, not the difference quotient of Sec. 2.7), and the t-smoothness rows
use d/dt_M,k (1/t_M,j - sum_l W_jl / t_M,l) = (-delta_jk + W_jk) / t_M,k^2, which is the thesis's
-1/t_M,k^2 - dv_j,int/dt_M,k with dv_j,int/dt_M,k = -W_jk / t_M,k^2 (the thesis omits the delta_jk). Everything per pair is one kernel
launch plus numpy vector operations; nothing loops over guns or samples in Python.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..compute import cover_kernels
from ..deposition.gun import GunModel


@dataclass(frozen=True)
class CoverWeights:
    """C_e, C_d, C_t, C_sd of Eq. 2.13 (thesis Sec. 2.8 defaults)."""

    error: float = 1.0
    distance: float = 20.0
    time: float = 20.0
    regular: float = 0.008


@dataclass
class CoverProblem:
    """Everything Zhat needs; arrays are read-only after construction.

    gun_base, gun_axis (n, 3): base points on the (extended) surface and unit axes away from it;
    gun_area (n,) mm^2 (A_j = 1 / rho_j); sample_pos, sample_normal (m_all, 3); target (m_all,) mm;
    sample_weight (m_all,) 1 where the error counts, 0 in an excluded band; sample_ptr (m_all+1,),
    pair_gun (P,) int32: the (sample, gun) pairs (CSR by sample) that may deposit; interpolation (n, n)
    CSR; d_s, v_s: the normalising desired distance (mm) and spray velocity density (mm^2/s).
    """

    gun: GunModel
    gun_base: np.ndarray
    gun_axis: np.ndarray
    gun_area: np.ndarray
    sample_pos: np.ndarray
    sample_normal: np.ndarray
    target: np.ndarray
    sample_weight: np.ndarray
    sample_ptr: np.ndarray
    pair_gun: np.ndarray
    interpolation: sp.csr_matrix
    weights: CoverWeights
    d_s: float
    v_s: float = 1.0
    _cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self.n = len(self.gun_area)
        self.m = float(self.sample_weight.sum())
        self.h_mean = float(np.sum(self.sample_weight * self.target) / self.m)
        self.rho = 1.0 / self.gun_area
        self.set_pairs(self.sample_ptr, self.pair_gun)
        eye = sp.identity(self.n, format="csr")
        high_pass = (eye - self.interpolation).tocsr()
        c_d = np.sqrt(self.weights.distance * self.rho / self.n) / self.d_s
        self._d_rows = (sp.diags(c_d) @ high_pass).tocsr()
        self._t_high_pass = (sp.diags(np.sqrt(self.weights.time * self.rho / self.n)) @ high_pass).tocsr()
        self._sd_rows = sp.diags(np.full(self.n, np.sqrt(self.weights.regular / self.n) / self.d_s)).tocsr()

    def set_pairs(self, sample_ptr: np.ndarray, pair_gun: np.ndarray) -> None:
        """Use another pair list (e.g. after visibility was recomputed)."""
        self.sample_ptr = np.ascontiguousarray(sample_ptr, dtype=np.int32)
        self.pair_gun = np.ascontiguousarray(pair_gun, dtype=np.int32)
        counts = np.diff(self.sample_ptr)
        self.pair_sample = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
        # error rows of J hold the d-entries then the t-entries of every sample
        self._err_indptr = 2 * self.sample_ptr.astype(np.int64)
        start = np.repeat(self._err_indptr[:-1], counts)
        offset = np.arange(len(self.pair_gun)) - np.repeat(self.sample_ptr[:-1].astype(np.int64), counts)
        count_rep = np.repeat(counts, counts)
        self._pos_d = start + offset
        self._pos_t = start + count_rep + offset
        indices = np.empty(2 * len(self.pair_gun), dtype=np.int32)
        indices[self._pos_d] = self.pair_gun
        indices[self._pos_t] = self.pair_gun + self.n
        self._err_indices = indices
        self._row_scale = np.sqrt(self.weights.error / self.m) / self.h_mean * self.sample_weight

    @property
    def n_residuals(self) -> int:
        return len(self.target) + 3 * self.n

    def fluxes(self, distance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f, df/dd) per pair at the given distances, each (P,)."""
        params, sticking_id, table = self.gun.kernel_params()
        return cover_kernels.flux_and_distance_derivative(self.sample_ptr, self.pair_gun, self.gun_base, self.gun_axis,
                                                          distance, self.sample_pos, self.sample_normal, params,
                                                          sticking_id, table)

    def heights(self, x: np.ndarray, flux: np.ndarray | None = None) -> np.ndarray:
        """Coating height at every sample, (m_all,) mm (Eq. 2.10)."""
        d, t = x[: self.n], x[self.n:]
        if flux is None:
            flux, _ = self.fluxes(d)
        per_gun = self.gun.flow * t * self.gun_area
        return np.bincount(self.pair_sample, weights=flux * per_gun[self.pair_gun], minlength=len(self.target))

    def residual(self, x: np.ndarray, jacobian: bool = True):
        """Zhat(x), (m_all + 3n,), and with jacobian=True also J (m_all + 3n, 2n) CSR and the heights."""
        n = self.n
        d, t = x[:n], x[n:]
        flux, dflux = self.fluxes(d)
        h = self.heights(x, flux)
        inv_t = 1.0 / t
        r_e = self._row_scale * (self.target - h)
        r_d = self._d_rows @ d
        r_t = (self._t_high_pass @ inv_t) / self.v_s
        r_sd = self._sd_rows @ (d - self.d_s)
        r = np.concatenate([r_e, r_d, r_t, r_sd])
        if not jacobian:
            return r, None, h
        scale = -self._row_scale[self.pair_sample] * self.gun.flow * self.gun_area[self.pair_gun]
        data = np.empty(2 * len(self.pair_gun))
        data[self._pos_d] = scale * dflux * t[self.pair_gun]
        data[self._pos_t] = scale * flux
        j_e = sp.csr_matrix((data, self._err_indices, self._err_indptr), shape=(len(self.target), 2 * n))
        zero = sp.csr_matrix((n, n))
        j_t = (self._t_high_pass @ sp.diags(-inv_t**2 / self.v_s)).tocsr()
        lower = sp.bmat([[self._d_rows, None], [None, j_t], [self._sd_rows, zero]], format="csr")
        return r, sp.vstack([j_e, lower], format="csr"), h

    def objective(self, x: np.ndarray) -> float:
        r, _, _ = self.residual(x, jacobian=False)
        return float(r @ r)

    def error_percent(self, h: np.ndarray) -> np.ndarray:
        """Relative coating error (h - h_s) / h_mean * 100 at every sample."""
        return (h - self.target) / self.h_mean * 100.0

    def error_stats(self, h: np.ndarray) -> dict:
        """rmse / max / mean |error| in percent over the samples whose error counts."""
        e = self.error_percent(h)[self.sample_weight > 0]
        return {"rmse_percent": float(np.sqrt(np.mean(e**2))), "max_percent": float(np.max(np.abs(e))),
                "mean_percent": float(np.mean(np.abs(e)))}

    def uniform_time_density(self) -> float:
        """The 1-D initialisation of Sec. 2.7: with d_j = d_s and one t_M for all guns, Z = Z_e(t_M) is a
        quadratic in t_M (the smoothness and regularisation terms vanish); its minimiser
        t_M = sum w h_s g / sum w g^2 with g_i = sum_j f_ij(d_s) V_T A_j is solved for directly."""
        x = np.concatenate([np.full(self.n, self.d_s), np.ones(self.n)])
        g = self.heights(x)
        w = self.sample_weight
        denominator = float(np.sum(w * g * g))
        if not denominator > 0.0:
            return 0.0
        return float(np.sum(w * self.target * g) / denominator)
