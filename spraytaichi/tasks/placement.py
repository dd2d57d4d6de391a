"""Scene task `placement`: place the workpiece in the robot cell (thesis Sec. 5.5-5.7).

Builds the tool path (a raster over the workpiece re-sampled to the thesis's 3,714 poses,
spraytaichi.paths.tool_path), reduces the search space (Sec. 5.5.1), runs the chosen methods in the
thesis's order and confirms the best placement with pybullet collision checks at every tool pose
(spraytaichi.robot.placement_search). Outputs:
  methods.csv         method, time, fitness, evaluations, feasible samples (with the thesis's figures)
  trajectory.csv      time, q1..q6 (rad), TCP pose (x, y, z m, quaternion w, x, y, z) in the base frame
  SprayPath.mod       ABB RAPID module replaying the joint path
  *.png               sub-objective projections with Pareto fronts, fitness vs evaluations, feasible grid
                      cells, robot + workpiece at a few poses
A tool path no placement reaches ends with a "no feasible placement" report naming the closest candidate
and what it violates (not an exception).

With `tool_path: from_spray_path` the tool path is the gun path of the earlier spray_path task, the
search runs once per gun roll angle of tool_path.roll_deg (the best confirmed placement wins), and the
chain of spraytaichi.tasks.cell_chain follows: the joint speed limits stretch the time law where the
planned speeds need more, SprayPath.mod is the spray program with tool, work object and gun switching,
and the executed-coating check compares what that program sprays with what the path plans (metrics
planned, executed, joint_speed_ratio_max, time_stretch_s, program_file; executed_coating_error.png,
executed_minus_planned.png).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

from ..paths.tool_path import raster_tool_path, roll_about_spray_axis
from ..robot.rotations import quaternion_wxyz
from .context import Image, Records, TaskContext, TaskResult, Text

if TYPE_CHECKING:  # the spec models live in the scene schema, a layer above
    from ..scene import PlacementTask

KIND = "placement"
THESIS_TABLES = {  # Tables 5.1 / 5.2: method -> (time s, fitness), Intel i7-2600, 4 cores
    "hood_small": {"regular_sampling": (613, 1.23064), "lhs": (10, 1.47104), "mo_cma_es_rs": (550, 1.17242),
                   "mo_cma_es_lhs": (635, 1.13019), "cma_es": (581, 1.11498), "mu_plus_lambda": (348, 1.11082),
                   "nelder_mead": (564, 1.10864), "gradient_fd": (264, 1.27707), "gradient_rs": (249, 1.19563)},
    "hood_large": {"regular_sampling": (18, 2.14932), "lhs": (3, 2.31818), "mo_cma_es_rs": (420, 2.06201),
                   "mo_cma_es_lhs": (320, 2.03039), "cma_es": (458, 2.01603), "mu_plus_lambda": (118, 2.01894),
                   "nelder_mead": (503, 2.01449), "gradient_fd": (641, 2.04475), "gradient_rs": (470, 2.04384)},
}
TRAJECTORY_FIELDS = (["time_s"] + [f"q{i}_rad" for i in range(1, 7)]
                     + ["tcp_x_m", "tcp_y_m", "tcp_z_m", "tcp_qw", "tcp_qx", "tcp_qy", "tcp_qz"])


def trajectory_records(name: str, times: np.ndarray, q: np.ndarray, tcp: np.ndarray) -> Records:
    """trajectory.csv: time_s (n,), q (n, 6) rad, TCP position (m) and quaternion w, x, y, z of the TCP
    frames tcp (n, 4, 4) in the robot base frame, as fixed-point text."""
    rows = [[f"{t:.6f}"] + [f"{v:.9f}" for v in qi] + [f"{v:.9f}" for v in T[:3, 3]]
            + [f"{v:.9f}" for v in quaternion_wxyz(T[:3, :3])] for t, qi, T in zip(times, q, tcp)]
    return Records(name, TRAJECTORY_FIELDS, rows)


def methods_rows(results: dict, shape_name: str | None) -> list[dict]:
    """The methods table, with the thesis's time and fitness beside ours where the shape is a hood."""
    thesis = THESIS_TABLES.get(shape_name or "", {})
    rows = []
    for key, result in results.items():
        row = result.table_row()
        row["key"] = key
        row["thesis_time_s"], row["thesis_fitness"] = thesis.get(key, (None, None))
        rows.append(row)
    return rows


def methods_records(name: str, rows: list[dict]) -> Records:
    return Records(name, list(rows[0]) if rows else ["method"], rows)


def run(spec: PlacementTask, context: TaskContext) -> TaskResult:
    """Run a placement task on the scene's workpiece; a relative tool file is looked up beside the scene."""
    from ..robot import irb4600, rapid_module_text
    from ..robot.designs import healpix_directions
    from ..robot.evaluation_pool import PlacementEvaluator, evaluation_cluster
    from ..robot.objectives import ObjectiveWeights
    from ..robot.placement_chart import workpiece_pose
    from ..robot.placement_evaluation import PlacementProblem
    from ..robot.placement_search import closest_infeasible, confirm_best, run_methods
    from ..robot.reduction import max_reach, reduce_search_space

    prefix, timer, say = context.prefix(KIND), context.timer, context.say
    timings = {}
    robot = irb4600(tool=None if spec.tool is None else context.resolve(spec.tool))
    vertices, faces = context.surface.vertices, context.surface.faces
    chain = spec.tool_path.source == "from_spray_path"
    with timer.stage("placement tool path", spec.tool_path.source):
        if chain:
            from .cell_chain import chain_tool_path

            tp = chain_tool_path(spec, context)
        else:
            tp = raster_tool_path(vertices, n_poses=spec.tool_path.n_poses, standoff_mm=spec.tool_path.standoff_mm,
                                  pitch_mm=spec.tool_path.pitch_mm, speed_mm_s=spec.tool_path.speed_mm_s)
    weights = ObjectiveWeights(joint_limits=spec.weights.joint_limits, acceleration=spec.weights.acceleration,
                               condition=spec.weights.condition)
    start = time.perf_counter()
    with timer.stage("placement search-space reduction", f"grid {spec.grid}, {spec.reduction}"):
        reduction = reduce_search_space(tp.poses[:, :3, 3], context.surface, max_reach(robot.tool),
                                        shape=tuple(spec.grid), method=spec.reduction)
    timings["reduction"] = time.perf_counter() - start
    say(f"  feasible grid nodes: {reduction.counts()} of {int(np.prod(spec.grid))}")
    directions = healpix_directions(spec.healpix_nside)
    directions = directions[directions[:, 2] >= math.cos(math.radians(spec.max_tilt_deg)) - 1e-12]
    if not reduction.mask.any():
        node, distance = reduction.closest_node()
        say("  no grid node passes the reachability heuristic: no feasible placement")
        report = {"kind": KIND, "tool_path": tp.facts, "robot": robot.name, "result": "no feasible placement",
                  "closest_candidate": {"x": np.r_[node, 0.0, 0.0].tolist(), "base_origin_m": node.tolist(),
                                        "violated": f"unreachable: the farthest tool point is {distance:.3f} m "
                                                    f"({spec.reduction.replace('_', ' ')} distance) from the best "
                                                    f"base position, beyond the robot's reach of {reduction.radius:.3f} m"},
                  "reduction": {"method": spec.reduction, "grid": list(spec.grid), "feasible_nodes": reduction.counts()},
                  "methods": [], "timings_s": timings, "metrics": {}}
        return TaskResult(report, outputs=[methods_records(f"{prefix}/methods.csv", [])])
    searches = []  # one placement search per gun roll angle (Sec. 5.3.4: free for a symmetric cone)
    workers = context.workers if context.workers is not None else spec.workers  # --workers before the scene's key
    timings["methods"] = timings["confirmation"] = 0.0
    # one cluster for every roll angle's search (started once), or None: in this process
    with evaluation_cluster(workers, context.scheduler, progress=say) as cluster:
        for roll in spec.tool_path.roll_deg:
            if len(spec.tool_path.roll_deg) > 1:
                say(f"  gun roll {roll:g} deg about the spray axis")
            poses = roll_about_spray_axis(tp.poses, math.radians(roll))
            problem = PlacementProblem(poses, tp.times, context.surface, tool=robot.tool, weights=weights,
                                       min_height=spec.min_height_mm * 1e-3, max_tilt=math.radians(spec.max_tilt_deg),
                                       collisions=spec.collisions, clearance_margin=spec.clearance_margin_mm * 1e-3)
            with PlacementEvaluator(problem, workers=workers, robot=robot, scheduler=context.scheduler,
                                    progress=say, cluster=cluster) as evaluator:
                start = time.perf_counter()
                results = run_methods(spec, evaluator, reduction, directions, context.seed, say)
                timings["methods"] += time.perf_counter() - start
                start = time.perf_counter()
                with timer.stage("placement confirmation", "pybullet collisions at every tool pose"):
                    best, best_key, tries = confirm_best(evaluator, results)
                timings["confirmation"] += time.perf_counter() - start
                closest = closest_infeasible(results, evaluator) if best is None else None
                evaluation = evaluator.describe()
            searches.append({"roll_deg": roll, "poses": poses, "results": results, "best": best, "key": best_key,
                             "tries": tries, "closest": closest})
    found = [search for search in searches if search["best"] is not None]
    chosen = min(found, key=lambda search: search["best"].fitness) if found else searches[0]
    results, best, best_key, tries, closest = (chosen[k] for k in ("results", "best", "key", "tries", "closest"))
    rows = []
    for search in searches:
        search_rows = methods_rows(search["results"], context.scene.workpiece.shape)
        if chain or len(searches) > 1:
            for row in search_rows:
                row["roll_deg"] = search["roll_deg"]
        rows += search_rows
    outputs = [methods_records(f"{prefix}/methods.csv", rows)]
    report = {"kind": KIND, "tool_path": tp.facts, "robot": robot.name,
              "reduction": {"method": spec.reduction, "grid": list(spec.grid), "spacing_m": reduction.grid.spacing,
                            "radius_m": reduction.radius, "feasible_nodes": reduction.counts(),
                            "timings_s": reduction.timings_s},
              "directions": len(directions), "methods": rows, "evaluation": evaluation, "timings_s": timings,
              "metrics": {}}
    if best is None:
        report["result"] = "no feasible placement"
        report["closest_candidate"] = closest
        say(f"  no feasible placement; closest candidate: {closest.get('violated')}")
    else:
        pose = workpiece_pose(best.x_used)
        report["result"] = "feasible"
        report["metrics"] = {"fitness": best.fitness, "method": best_key}
        report["best"] = {"method": best_key, "x": best.x_used.tolist(), "fitness": best.fitness,
                          "sub_objectives": best.sub.__dict__, "workpiece_pose": pose.tolist(),
                          "confirmation_tries": tries, "roll_deg": chosen["roll_deg"]}
        if chain:
            from .cell_chain import execute

            chain_metrics, chain_facts, chain_outputs, times = execute(spec, context, robot, tp, best, prefix)
            report["metrics"].update({"roll_deg": chosen["roll_deg"], **chain_metrics})
            report.update(chain_facts)
            outputs.append(trajectory_records(f"{prefix}/trajectory.csv", times, best.q, pose @ chosen["poses"]))
            outputs += chain_outputs
        else:
            outputs.append(trajectory_records(f"{prefix}/trajectory.csv", tp.times, best.q, pose @ chosen["poses"]))
            outputs.append(Text(f"{prefix}/SprayPath.mod", rapid_module_text(best.q, tp.times, robot=robot)))
    if spec.plots:
        outputs += plot_images(results, reduction, prefix, context.scene.name)
    if spec.images and best is not None:
        outputs += robot_cell_images(robot, best, vertices, faces, prefix, context.scene.name)
    return TaskResult(report, handed_on=best, outputs=outputs)


def plot_images(results: dict, reduction, prefix: str, scene_name: str) -> list[Image]:
    """Fitness against evaluations, sub-objective projections with Pareto fronts, feasible grid nodes."""
    from ..render.robot_plots import plot_fitness_history, plot_objective_projections, plot_reduction
    from ..robot.pareto import pareto_mask

    images = [Image(f"{prefix}/fitness_vs_evaluations.png",
                    lambda path: plot_fitness_history(results, path,
                                                      title=f"{scene_name}: best fitness against evaluations"))]
    for key in ("regular_sampling", "lhs"):
        if key in results and results[key].n_feasible:
            mo = results.get(f"mo_cma_es_{'rs' if key == 'regular_sampling' else 'lhs'}")
            sampling = results[key]
            front = pareto_mask(sampling.objectives[sampling.feasible])
            images.append(Image(f"{prefix}/projections_{key}.png",
                                lambda path, sampling=sampling, front=front, mo=mo: plot_objective_projections(
                                    sampling, path, sampling_front=front, mo=mo,
                                    title=f"{scene_name}: sub-objectives of {sampling.method}")))
    single = [r for k, r in results.items() if k not in ("regular_sampling", "lhs") and not k.startswith("mo_")]
    if single:
        images.append(Image(f"{prefix}/projections_single_objective.png",
                            lambda path: plot_objective_projections(
                                None, path, others=single,
                                title=f"{scene_name}: sub-objectives of the single-objective methods")))
    images.append(Image(f"{prefix}/feasible_grid_nodes.png",
                        lambda path: plot_reduction(reduction, path,
                                                    title=f"{scene_name}: feasible base positions by heuristic")))
    return images


def robot_cell_images(robot, best, vertices, faces, prefix: str, scene_name: str) -> list[Image]:
    """The robot at three poses of the best placement with the workpiece (skipped if no renderer)."""
    from ..render.robot_images import render_robot_cell
    from ..robot.arm_meshes import arm_meshes
    from ..robot.placement_chart import workpiece_pose

    picks = np.unique(np.round(np.linspace(0, len(best.q) - 1, 3)).astype(int))
    meshes = arm_meshes(robot, best.q[picks])

    def draw(path):
        return render_robot_cell(meshes, workpiece_pose(best.x_used), vertices, faces, path,
                                 title=f"{scene_name}: best placement, robot at poses {picks.tolist()}",
                                 pose_labels=[f"arm at pose {pick}" for pick in picks])

    return [Image(f"{prefix}/robot_cell.png", draw, optional=True)]
