"""Kernel speed test: visibility of all (gun, sample) pairs inside the spray cones on the die part.

Taichi BVH any-hit traversal (spraytaichi.compute) against Embree through trimesh (embreex, float32,
the best reference we have) on the same segments. Also times the cone culling that builds the pairs.
Bar (issue 2): all in-cone pairs tested in under 1.0 s on 2 cores and within 4x of Embree.
"""

from __future__ import annotations

import math

import numpy as np
from common import bench_main, time_call


def run(problem, repeats: int = 5) -> list[dict]:
    from trimesh import Trimesh
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    from spraytaichi.compute import deposition_kernels as kernels
    from spraytaichi.compute.bvh import TriangleBVH

    surface, samples, guns, gun = problem.surface, problem.samples, problem.guns, problem.gun_model
    bvh = TriangleBVH(surface.vertices, surface.faces)
    cos_gamma = math.cos(gun.opening_angle)
    cone = time_call(lambda: kernels.cone_pairs(guns.positions, guns.directions, samples.positions, samples.normals, cos_gamma), repeats)
    sample_ptr, pair_gun = kernels.cone_pairs(guns.positions, guns.directions, samples.positions, samples.normals, cos_gamma)
    taichi = time_call(lambda: kernels.pairs_blocked(bvh, sample_ptr, pair_gun, guns.positions, samples.positions, samples.faces), repeats)
    blocked = kernels.pairs_blocked(bvh, sample_ptr, pair_gun, guns.positions, samples.positions, samples.faces)

    pair_sample = np.repeat(np.arange(len(samples)), np.diff(sample_ptr))
    origins = guns.positions[pair_gun]
    segment = samples.positions[pair_sample] - origins
    length = np.linalg.norm(segment, axis=1)
    directions = segment / length[:, None]
    scene = RayMeshIntersector(Trimesh(surface.vertices, surface.faces, process=False))._scene
    # float32 Embree: stop 0.01 mm short of the sample so its own triangles do not count as blockers
    far = (length - 0.01) * scene.scale

    def embree():
        return scene.run(origins, directions, dists=far.astype(np.float32), query="OCCLUDED")

    reference = time_call(embree, repeats)
    embree_blocked = np.asarray(embree()) != -1
    agree = float(np.mean(embree_blocked == blocked))
    size = f"{len(pair_gun):,} pairs"
    return [
        {"kernel": "cone culling (guns x samples)", "size": f"{len(guns)}x{len(samples)}", "taichi": cone,
         "reference_name": "-", "reference": None, "ratio": None,
         "pairs": int(len(pair_gun))},
        {"kernel": "occlusion of cone pairs (BVH)", "size": size, "taichi": taichi, "reference_name": "embree (trimesh)",
         "reference": reference, "ratio": taichi["median_s"] / reference["median_s"], "pairs": int(len(pair_gun)),
         "blocked_fraction": float(blocked.mean()), "agreement_with_embree": agree,
         "triangles": int(surface.n_faces), "bvh_depth": bvh.depth},
    ]


if __name__ == "__main__":
    bench_main(run, __doc__)
