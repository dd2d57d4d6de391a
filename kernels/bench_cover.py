"""Kernel speed test: one residual-plus-Jacobian evaluation of the cover objective on the die part.

The Taichi kernel of f_ij and df_ij/dd_j over the visible pairs (compute.cover_kernels) plus the numpy
assembly of Zhat and the sparse J (cover.objective), against the same residual with the fluxes from the
vectorised numpy reference GunModel.flux (no derivative) as the reference.
"""

from __future__ import annotations

import numpy as np
from common import bench_main, time_call


def run(problem, repeats: int = 7) -> list[dict]:
    from spraytaichi.compute.bvh import TriangleBVH
    from spraytaichi.cover import CoverProblem, CoverWeights
    from spraytaichi.cover.layout import gun_interpolation_matrix
    from spraytaichi.deposition.coating import influence_pairs

    surface, samples, guns, gun = problem.surface, problem.samples, problem.guns, problem.gun_model
    bvh = TriangleBVH(surface.vertices, surface.faces)
    pairs = influence_pairs(bvh, gun, guns, samples)
    axis = -guns.directions
    base = guns.positions - 100.0 * axis
    area = guns.times / 1.0e-3
    cover = CoverProblem(gun=gun, gun_base=base, gun_axis=axis, gun_area=area, sample_pos=samples.positions,
                         sample_normal=samples.normals, target=np.full(len(samples), 0.2),
                         sample_weight=np.ones(len(samples)), sample_ptr=pairs.sample_ptr, pair_gun=pairs.gun,
                         interpolation=gun_interpolation_matrix(base, axis), weights=CoverWeights(), d_s=100.0,
                         v_s=1000.0)
    x = np.concatenate([np.full(cover.n, 100.0), np.full(cover.n, 1e-3)])
    taichi = time_call(lambda: cover.residual(x), repeats)

    def numpy_residual():
        f = gun.flux(guns.positions[cover.pair_gun], guns.directions[cover.pair_gun],
                     samples.positions[cover.pair_sample], samples.normals[cover.pair_sample])
        return cover.heights(x, f)

    reference = time_call(numpy_residual, repeats)
    return [{"kernel": "cover residual + Jacobian", "size": f"{len(pairs):,} pairs", "taichi": taichi,
             "reference_name": "numpy heights only", "reference": reference,
             "ratio": taichi["median_s"] / reference["median_s"], "pairs": len(pairs)}]


if __name__ == "__main__":
    bench_main(run, __doc__)
