"""Kernel speed test: coating heights from a known (gun, sample) pair list on the die part.

Taichi's pair-list deposition sum (one evaluation of h_i = sum_j f_ij V_T t_j over the visible pairs)
against the vectorised numpy reference on the same pairs. Bar (issue 2): under 20 ms per evaluation.
"""

from __future__ import annotations

import numpy as np
from common import bench_main, time_call


def run(problem, repeats: int = 7) -> list[dict]:
    from spraytaichi.compute.bvh import TriangleBVH
    from spraytaichi.deposition.coating import coating_heights, coating_heights_numpy, influence_pairs

    surface, samples, guns, gun = problem.surface, problem.samples, problem.guns, problem.gun_model
    bvh = TriangleBVH(surface.vertices, surface.faces)
    pairs = influence_pairs(bvh, gun, guns, samples)
    taichi = time_call(lambda: coating_heights(gun, guns, samples, pairs), repeats)
    reference = time_call(lambda: coating_heights_numpy(gun, guns, samples, pairs), repeats)
    difference = np.abs(coating_heights(gun, guns, samples, pairs) - coating_heights_numpy(gun, guns, samples, pairs)).max()
    return [{"kernel": "deposition from pair list", "size": f"{len(pairs):,} pairs", "taichi": taichi,
             "reference_name": "numpy (vectorised)", "reference": reference,
             "ratio": taichi["median_s"] / reference["median_s"], "pairs": len(pairs),
             "max_abs_difference_mm": float(difference)}]


if __name__ == "__main__":
    bench_main(run, __doc__)
