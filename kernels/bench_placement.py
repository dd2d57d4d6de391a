"""Kernel speed test: one workpiece-placement evaluation at the thesis's size, and the batch pre-filter.

Problem: the small hood of scenes/placement_hood_small.yaml (780 x 850 x 100 mm, edge 25 mm) with its
3,714-pose raster tool path, the regular-sampling candidates of Table 5.1 (the obstacle-aware reduced
36 x 36 x 30 grid x 28 upper-hemisphere HEALPix directions).

- `placement evaluation`: the in-loop evaluation of one feasible placement (the best regular-sampling
  placement): IK at every pose, continuous tracks, the sphere clearance and the Jacobian terms
  (`placement_evaluation.PlacementWorker.evaluate`). Reference: the same result through the public API, step by step
  (solve_joint_path, objectives.best_branch with robot.jacobian, the numpy sphere clearance).
- `arm sphere collisions` (Taichi, `compute.arm_kernels.arm_sphere_collisions`): the arm's spheres
  against the workpiece distance grid at every pose of that placement's joint path. Reference: the
  numpy version (`SphereClearance.reference_collisions`: joint frames, then culled sphere lookups).
- `arm Jacobian measures` (Taichi, `arm_jacobian_measures`): |det J| and sigma_min / sigma_max at every
  pose of that path. Reference: numpy (`objectives.jacobian_measures_numpy`: frames, J, LAPACK's
  eigenvalues of J^T J).
- `placement pre-filter`: IK + joint limits at the 32 pre-check tool poses and the sphere test of every
  IK solution there, for a batch of candidates in one vectorised call (`placement_evaluation.precheck`).
  Reference: the same pre-filter called once per candidate.
The evaluator's worker processes run these kernels single-threaded (SPRAYTAICHI_CPU_THREADS=1), so
the kernel rows are timed that way too: set SPRAYTAICHI_CPU_THREADS=1 for the numbers the regular
sampling sees (run_all and `make bench` use Taichi's default, all cores).

    python kernels/bench_placement.py [--arch cpu] [--repeats N] [--json F] [--batch N]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from common import print_table, time_call, write_results

# the best regular-sampling placement of the small hood (Table 5.1 re-run): base origin (m) and tilt (rad)
BEST_REGULAR_SAMPLING = np.array([0.24091762660947258, 0.7909177026154375, -0.6742256042885901,
                                  -0.3218630457076786, -0.7770461301741887])


def hood_problem():
    """(PlacementProblem, candidates (N, 5)) of the small-hood scene at full size."""
    from spraytaichi.paths.tool_path import raster_tool_path
    from spraytaichi.robot import irb4600
    from spraytaichi.robot.designs import healpix_directions
    from spraytaichi.robot.placement_chart import tilts_from_directions
    from spraytaichi.robot.placement_evaluation import PlacementProblem
    from spraytaichi.robot.reduction import max_reach, reduce_search_space
    from spraytaichi.surface.mesh import Surface
    from spraytaichi.surface.shapes import make_shape

    shape = make_shape("hood_small", edge_mm=25)
    path = raster_tool_path(shape.vertices, n_poses=3714, standoff_mm=200, pitch_mm=50, speed_mm_s=500)
    robot = irb4600()
    workpiece = Surface(shape.vertices, shape.faces)
    reduction = reduce_search_space(path.poses[:, :3, 3], workpiece, max_reach(robot.tool),
                                    shape=(36, 36, 30), method="obstacle_aware")
    directions = healpix_directions(2)
    tilts = tilts_from_directions(directions[directions[:, 2] >= -1e-12])
    positions = reduction.positions()
    candidates = np.concatenate([np.column_stack([positions, np.repeat(t[None], len(positions), axis=0)])
                                 for t in tilts])
    problem = PlacementProblem(path.poses, path.times, workpiece, tool=robot.tool)
    return problem, candidates


def _public_api_evaluation(worker, x):
    """The fitness of placement x through the public API, step by step (the reference)."""
    from spraytaichi.robot.joint_path import solve_joint_path
    from spraytaichi.robot.objectives import best_branch
    from spraytaichi.robot.placement_chart import base_pose_in_workpiece, workpiece_pose

    problem, robot = worker.problem, worker.robot
    x = problem.project(x)
    path = solve_joint_path(robot, workpiece_pose(x) @ problem.tool_poses, collision=None)
    for sub, _, q in best_branch(robot, path.alternatives, problem.times, problem.weights):
        if problem.clearance.first_hit(robot, q, base_pose_in_workpiece(x), problem.precheck_order) < 0:
            return sub.fitness(problem.weights)
    return math.inf


def kernel_rows(worker, x, repeats: int) -> list[dict]:
    """The sphere-collision and Jacobian-measure kernels on the joint path of placement x against numpy."""
    from spraytaichi.robot.objectives import jacobian_measures, jacobian_measures_numpy
    from spraytaichi.robot.placement_chart import base_pose_in_workpiece

    problem, robot = worker.problem, worker.robot
    q = worker.evaluate(x[None], keep_path=True)[0].q
    base = base_pose_in_workpiece(problem.project(x))
    clearance = problem.clearance
    collide = time_call(lambda: clearance.collisions(robot, q, base), repeats)
    collide_numpy = time_call(lambda: clearance.reference_collisions(robot, q, base), repeats)
    measures = time_call(lambda: jacobian_measures(robot, q), repeats)
    measures_numpy = time_call(lambda: jacobian_measures_numpy(robot, q), repeats)
    w_c, w_c_numpy = jacobian_measures(robot, q)[1], jacobian_measures_numpy(robot, q)[1]
    size = f"{len(q):,} configurations"
    return [
        {"kernel": "arm sphere collisions", "size": size, "taichi": collide, "reference_name": "numpy, culled",
         "reference": collide_numpy, "ratio": collide["median_s"] / collide_numpy["median_s"],
         "same_answer": bool(np.array_equal(clearance.collisions(robot, q, base),
                                            clearance.reference_collisions(robot, q, base)))},
        {"kernel": "arm Jacobian measures", "size": size, "taichi": measures, "reference_name": "numpy + LAPACK",
         "reference": measures_numpy, "ratio": measures["median_s"] / measures_numpy["median_s"],
         "max_condition_difference": float(np.max(np.abs(w_c - w_c_numpy)))},
    ]


def run(repeats: int = 5, batch: int = 4096, seed: int = 0) -> list[dict]:
    from spraytaichi.robot.placement_evaluation import PlacementWorker, precheck

    problem, candidates = hood_problem()
    worker = PlacementWorker(problem)
    x = BEST_REGULAR_SAMPLING
    ours = time_call(lambda: worker.evaluate(x[None]), repeats)
    reference = time_call(lambda: _public_api_evaluation(worker, x), repeats)
    fitness = worker.evaluate(x[None])[0].fitness
    reference_fitness = _public_api_evaluation(worker, x)
    rng = np.random.default_rng(seed)
    X = np.stack([problem.project(c) for c in candidates[rng.choice(len(candidates), batch, replace=False)]])
    flange = worker.flange_path
    batched = time_call(lambda: precheck(worker.robot, problem, X, flange), repeats)
    one_by_one = time_call(lambda: [precheck(worker.robot, problem, c[None], flange) for c in X], max(1, repeats // 2))
    reach, blocked, _, _ = precheck(worker.robot, problem, X, flange)
    size = f"{len(problem.tool_poses):,} tool poses"
    return [
        {"kernel": "placement evaluation", "size": size, "taichi": ours,
         "reference_name": "public-API path", "reference": reference, "ratio": ours["median_s"] / reference["median_s"],
         "fitness": float(fitness), "reference_fitness": float(reference_fitness),
         "candidates_in_regular_sampling": int(len(candidates))},
        *kernel_rows(worker, x, repeats),
        {"kernel": "placement pre-filter, batch", "size": f"{batch:,} candidates", "taichi": batched,
         "reference_name": "one call per candidate", "reference": one_by_one,
         "ratio": batched["median_s"] / one_by_one["median_s"],
         "passed_reach": int(np.sum(reach == 1.0)), "rejected_by_collision": int(np.sum(blocked))},
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--arch", default=None, choices=["cpu", "cuda"], help="Taichi arch (reduction grid, arm kernels)")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs after the warm-up call")
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    parser.add_argument("--batch", type=int, default=4096, help="candidates in the pre-filter batch")
    args = parser.parse_args()
    from spraytaichi.compute import device

    device.init(args.arch)
    start = time.perf_counter()
    rows = run(args.repeats, args.batch)
    for row in rows:
        row["arch"] = device.current_arch()
    print_table(rows)
    row, prefilter = rows[0], rows[-1]
    print(f"fitness {row['fitness']:.9g} (public API {row['reference_fitness']:.9g}); collisions equal to numpy: "
          f"{rows[1]['same_answer']}; largest sigma_min/sigma_max difference {rows[2]['max_condition_difference']:.1e}; "
          f"pre-filter: {prefilter['passed_reach']} of {args.batch} reach every pre-check pose, "
          f"{prefilter['rejected_by_collision']} of those collide there  [{time.perf_counter() - start:.1f} s]")
    write_results(args.json, rows)


if __name__ == "__main__":
    main()
