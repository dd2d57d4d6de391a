"""Coating simulation: guns and sample points in, heights per sample out (thesis Eq. 2.11).

Plain data (`GunSet`, `SamplePoints`, `PairList`) and functions that call the compute layer:
`influence_pairs` culls (gun, sample) pairs by the spray cone and tests their visibility through the
mesh BVH once; `coating_heights` then sums the deposition over the pairs, cheaply enough to be
called in an optimiser's inner loop. `coating_heights_numpy` is the vectorised numpy reference used
by tests and the kernel speed test.
"""

from __future__ import annotations

import math
from dataclasses import InitVar, dataclass

import numpy as np

from ..compute import deposition_kernels as kernels
from ..compute.bvh import TriangleBVH
from ..errors import GunTableError
from .gun import GunModel


@dataclass(frozen=True)
class GunSet:
    """Gun configurations: positions (G, 3) mm, unit spray directions (G, 3) pointing from the gun
    towards the surface, spray times (G,) s.

    The directions are scaled to unit length unless normalise_directions is False, for directions that
    are unit already (mesh normals): dividing them by their length once more would move them by an ulp.
    """

    positions: np.ndarray
    directions: np.ndarray
    times: np.ndarray
    normalise_directions: InitVar[bool] = True

    def __post_init__(self, normalise_directions: bool):
        positions = np.asarray(self.positions, dtype=np.float64).reshape(-1, 3)
        directions = np.asarray(self.directions, dtype=np.float64).reshape(-1, 3)
        times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        if not (len(positions) == len(directions) == len(times)):
            raise GunTableError(f"guns: {len(positions)} positions, {len(directions)} directions and {len(times)} times differ in number")
        for label, values in (("positions", positions), ("directions", directions), ("times", times)):
            bad = np.flatnonzero(~np.isfinite(values.reshape(len(values), -1)).all(axis=1))
            if len(bad):
                raise GunTableError(f"guns: {len(bad)} non-finite {label}, first at gun {bad[0]}")
        length = np.linalg.norm(directions, axis=1)
        zero = np.flatnonzero(length < 1e-12)
        if len(zero):
            raise GunTableError(f"guns: {len(zero)} spray directions have zero length, first at gun {zero[0]}")
        negative = np.flatnonzero(times < 0.0)
        if len(negative):
            raise GunTableError(f"guns: {len(negative)} negative spray times, first at gun {negative[0]} ({times[negative[0]]} s)")
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "directions", directions / length[:, None] if normalise_directions else directions)
        object.__setattr__(self, "times", times)

    def __len__(self) -> int:
        return len(self.times)

    @property
    def total_time(self) -> float:
        return float(self.times.sum())


@dataclass(frozen=True)
class SamplePoints:
    """Height sample points on the surface: positions (S, 3) mm, unit normals (S, 3), the face each
    lies on (S,) int, and the area each represents (S,) mm^2."""

    positions: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    areas: np.ndarray

    def __len__(self) -> int:
        return len(self.areas)


@dataclass(frozen=True)
class PairList:
    """Visible (sample, gun) pairs in CSR order by sample: the guns reaching sample i are
    gun[sample_ptr[i]:sample_ptr[i+1]]. Also kept: how many cone pairs visibility removed."""

    sample_ptr: np.ndarray
    gun: np.ndarray
    n_cone_pairs: int

    def __len__(self) -> int:
        return len(self.gun)

    @property
    def sample(self) -> np.ndarray:
        """(P,) sample index of every pair."""
        return np.repeat(np.arange(len(self.sample_ptr) - 1), np.diff(self.sample_ptr))

    @property
    def n_blocked(self) -> int:
        return self.n_cone_pairs - len(self.gun)


def sample_points_at_vertices(surface, normals: np.ndarray | None = None) -> SamplePoints:
    """One sample per mesh vertex, with the mixed Voronoi areas (the thesis's choice, Sec. 2.5.3)."""
    return SamplePoints(surface.vertices, surface.vertex_normals if normals is None else normals,
                        surface.vertex_face, surface.vertex_areas)


def cone_pairs(gun: GunModel, guns: GunSet, samples: SamplePoints) -> PairList:
    """The (sample, gun) pairs whose sample lies in the gun's spray cone and faces it, before visibility."""
    sample_ptr, pair_gun = kernels.cone_pairs(guns.positions, guns.directions, samples.positions, samples.normals,
                                              math.cos(gun.opening_angle))
    return PairList(sample_ptr.astype(np.int32), pair_gun.astype(np.int32), len(pair_gun))


def visible_pairs(bvh: TriangleBVH, pairs: PairList, guns: GunSet, samples: SamplePoints) -> PairList:
    """The pairs of `pairs` whose segment gun -> sample no triangle blocks (ray cast through the BVH).

    guns may stand elsewhere than where `pairs` were culled (a cone at the largest distance contains the
    cones of nearer guns on the same axis, so one cone list serves every distance up to it). The result's
    n_cone_pairs is the number of pairs tested, len(pairs).
    """
    if len(pairs) == 0:
        return PairList(pairs.sample_ptr, pairs.gun, 0)
    blocked = kernels.pairs_blocked(bvh, pairs.sample_ptr, pairs.gun, guns.positions, samples.positions, samples.faces)
    keep = ~blocked
    counts = np.bincount(pairs.sample[keep], minlength=len(pairs.sample_ptr) - 1)
    sample_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return PairList(sample_ptr, pairs.gun[keep], len(pairs))


def influence_pairs(bvh: TriangleBVH, gun: GunModel, guns: GunSet, samples: SamplePoints,
                    visibility: bool = True) -> PairList:
    """Cone-culled, visibility-tested pairs (the delta_ij of Eq. 2.11 as a sparsity pattern)."""
    pairs = cone_pairs(gun, guns, samples)
    return visible_pairs(bvh, pairs, guns, samples) if visibility else pairs


def coating_heights(gun: GunModel, guns: GunSet, samples: SamplePoints, pairs: PairList) -> np.ndarray:
    """Coating height at every sample, (S,) mm, h_i = sum_j f_ij delta_ij V_T t_j (Taichi kernel)."""
    params, sticking_id, table = gun.kernel_params()
    return kernels.deposit_pairs(pairs.sample_ptr, pairs.gun, guns.positions, guns.directions, guns.times,
                                 samples.positions, samples.normals, params, sticking_id, table, gun.flow)


def pair_fluxes(gun: GunModel, guns: GunSet, samples: SamplePoints, pairs: PairList) -> np.ndarray:
    """f_ij for every pair, (P,) 1/mm^2 (the influence matrix's data in CSR order)."""
    params, sticking_id, table = gun.kernel_params()
    return kernels.pair_flux(pairs.sample_ptr, pairs.gun, guns.positions, guns.directions, samples.positions,
                             samples.normals, params, sticking_id, table)


def coating_heights_numpy(gun: GunModel, guns: GunSet, samples: SamplePoints, pairs: PairList) -> np.ndarray:
    """Vectorised numpy reference of `coating_heights` on the same pairs, (S,) mm."""
    pair_sample = pairs.sample
    f = gun.flux(guns.positions[pairs.gun], guns.directions[pairs.gun], samples.positions[pair_sample],
                 samples.normals[pair_sample])
    return gun.flow * np.bincount(pair_sample, weights=f * guns.times[pairs.gun], minlength=len(samples))


def deposited_volume(heights: np.ndarray, samples: SamplePoints) -> float:
    """Coating volume, mm^3: the area-weighted sum of the sample heights."""
    return float(np.dot(heights, samples.areas))
