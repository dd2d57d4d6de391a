"""Slow: the thesis-sized visibility problem on the die part, checked against Embree (independent reference)."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "kernels"))


@pytest.mark.slow
def test_die_part_occlusion_agrees_with_embree(taichi_cpu):
    pytest.importorskip("embreex")
    from common import die_problem
    from trimesh import Trimesh
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    from spraytaichi.compute import deposition_kernels as kernels
    from spraytaichi.compute.bvh import TriangleBVH

    problem = die_problem()
    surface, samples, guns = problem.surface, problem.samples, problem.guns
    assert 24000 < surface.n_faces < 25500 and len(samples) == 7500 and abs(len(guns) - 3000) <= 1
    sample_ptr, pair_gun = kernels.cone_pairs(guns.positions, guns.directions, samples.positions, samples.normals,
                                              math.cos(problem.gun_model.opening_angle))
    blocked = kernels.pairs_blocked(TriangleBVH(surface.vertices, surface.faces), sample_ptr, pair_gun,
                                    guns.positions, samples.positions, samples.faces)
    pair_sample = np.repeat(np.arange(len(samples)), np.diff(sample_ptr))
    origins = guns.positions[pair_gun]
    segment = samples.positions[pair_sample] - origins
    length = np.linalg.norm(segment, axis=1)
    scene = RayMeshIntersector(Trimesh(surface.vertices, surface.faces, process=False))._scene
    reference = np.asarray(scene.run(origins, segment / length[:, None], dists=((length - 0.01) * scene.scale).astype(np.float32),
                                     query="OCCLUDED")) != -1
    # a real mix of visible and hidden pairs (the walls hide each other), and the same answer as Embree
    # except for float32 grazing cases
    assert 0.1 < blocked.mean() < 0.5
    assert np.mean(blocked != reference) < 1e-4
