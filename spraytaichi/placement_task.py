"""Scene task `placement`: place the workpiece in the robot cell (thesis Sec. 5.5-5.7, issue 5 part 5).

`run_placement` builds the tool path (a raster over the workpiece re-sampled to the thesis's 3,714
poses), reduces the search space (Sec. 5.5.1), runs the chosen methods in the thesis's order (the
sampling methods first, as they give the others their start points), confirms the best placement with
pybullet collision checks at every tool pose, and writes through the ResultFolder it is given:
  placement/methods.csv         method, time, fitness, evaluations, feasible samples
  placement/trajectory.csv      time, q1..q6 (rad), TCP pose (x, y, z m, quaternion w, x, y, z) in the base frame
  placement/SprayPath.mod       ABB RAPID module replaying the joint path
  placement/*.png               sub-objective projections with Pareto fronts, fitness vs evaluations,
                                feasible grid cells, robot + workpiece at a few poses
A tool path no placement reaches ends with a "no feasible placement" report naming the closest
candidate and what it violates (not an exception).

Tool path: lines along x over the workpiece's bounding box at `standoff_mm` above its top, `pitch_mm`
apart, joined into one zigzag polyline and re-sampled at `n_poses` points evenly spaced by arc length
(so there are exactly 3,714 poses whatever the pitch), the gun pointing down (-z). Time stamps are arc
length / speed. TCP poses follow the robot module's convention (kinematics.spray_tcp_poses: TCP x axis
= spray direction, the gun's rotation about it fixed by the world z axis, so it does not turn between
lines).
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .paths.raster import raster_guns

# ------------------------------------------------------------------------------------------ tool path


@dataclass
class ToolPath:
    """positions (n, 3) mm and directions (n, 3) in the workpiece frame, times (n,) s, poses (n, 4, 4)
    m (TCP frames in the workpiece frame), facts for the report."""

    positions: np.ndarray
    directions: np.ndarray
    times: np.ndarray
    poses: np.ndarray
    facts: dict


def resample_polyline(points: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n points (n, 3) evenly spaced by arc length along the polyline points (k, 3), both ends included,
    and their arc lengths (n,)."""
    points = np.asarray(points, float)
    if n < 2 or len(points) < 2:
        raise ValueError("resampling needs a polyline of at least 2 points and n >= 2")
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    target = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(target, s, points[:, a]) for a in range(3)]), target


def raster_tool_path(vertices_mm: np.ndarray, *, n_poses: int = 3714, standoff_mm: float = 200.0,
                     pitch_mm: float = 50.0, speed_mm_s: float = 500.0, margin_mm: float = 0.0) -> ToolPath:
    """A zigzag raster over the bounding box of the workpiece vertices (V, 3) mm, re-sampled to n_poses."""
    from .robot.kinematics import spray_tcp_poses

    vertices_mm = np.asarray(vertices_mm, float)
    bounds = np.array([vertices_mm.min(axis=0), vertices_mm.max(axis=0)])
    _, lines = raster_guns(bounds, standoff_mm, pitch_mm, speed_mm_s, direction="x", sample_mm=5.0,
                           margin_mm=margin_mm)
    corners = np.concatenate([np.stack([line[0], line[-1]]) for line in lines])
    positions, arc = resample_polyline(corners, n_poses)
    directions = np.tile([0.0, 0.0, -1.0], (n_poses, 1))
    times = arc / speed_mm_s
    poses = spray_tcp_poses(positions * 1e-3, directions)
    facts = {"kind": "raster", "n_poses": n_poses, "standoff_mm": standoff_mm, "pitch_mm": pitch_mm,
             "speed_mm_s": speed_mm_s, "lines": len(lines), "length_mm": float(arc[-1]),
             "pose_spacing_mm": float(arc[1] - arc[0]), "duration_s": float(times[-1])}
    return ToolPath(positions, directions, times, poses, facts)


# ------------------------------------------------------------------------------------------ methods

THESIS_TABLES = {  # Tables 5.1 / 5.2: method -> (time s, fitness), Intel i7-2600, 4 cores
    "hood_small": {"regular_sampling": (613, 1.23064), "lhs": (10, 1.47104), "mo_cma_es_rs": (550, 1.17242),
                   "mo_cma_es_lhs": (635, 1.13019), "cma_es": (581, 1.11498), "mu_plus_lambda": (348, 1.11082),
                   "nelder_mead": (564, 1.10864), "gradient_fd": (264, 1.27707), "gradient_rs": (249, 1.19563)},
    "hood_large": {"regular_sampling": (18, 2.14932), "lhs": (3, 2.31818), "mo_cma_es_rs": (420, 2.06201),
                   "mo_cma_es_lhs": (320, 2.03039), "cma_es": (458, 2.01603), "mu_plus_lambda": (118, 2.01894),
                   "nelder_mead": (503, 2.01449), "gradient_fd": (641, 2.04475), "gradient_rs": (470, 2.04384)},
}


def _feasible_starts(results: dict, keys: tuple, k: int) -> np.ndarray | None:
    """The k best feasible placements (k, 5) of the first of `keys` that found any."""
    for key in keys:
        result = results.get(key)
        if result is not None and result.n_feasible:
            order = np.argsort(np.where(result.feasible, result.fitness, np.inf))[: min(k, result.n_feasible)]
            return result.X[order]
    return None


def run_methods(spec, evaluator, reduction, directions: np.ndarray, seed: int, say) -> dict:
    """Run spec.methods in the thesis's order; returns {method key: MethodResult}."""
    from .robot.designs import latin_hypercube, regular_sampling
    from .robot.evolution_strategies import cma_es, cma_es_restarts, mo_cma_es, mu_plus_lambda_es
    from .robot.local_descent import gradient_descent_fd, gradient_descent_response_surface, nelder_mead

    budgets = spec.budgets
    steps = np.r_[np.full(3, spec.start_step_mm * 1e-3), np.full(2, math.radians(spec.start_step_deg))]
    positions = reduction.positions()
    grid_lo, grid_hi = positions.min(axis=0), positions.max(axis=0)
    max_tilt = math.radians(spec.max_tilt_deg)
    results = {}
    wanted = list(spec.methods)
    # starts for the other methods come from the sampling methods; sample with LHS if neither is asked for
    own_design = budgets.cma_design_samples > 0  # CMA-ES then picks its starts from its own design
    needs_start = any(name not in ("regular_sampling", "lhs") and not (name == "cma_es" and own_design)
                      for name in wanted)
    order = ["regular_sampling", "lhs"] + [name for name in wanted if name not in ("regular_sampling", "lhs")]
    for name in order:
        if name not in wanted and not (name == "lhs" and needs_start and "regular_sampling" not in wanted):
            continue
        say(f"  method {name} ...")
        if name == "regular_sampling":
            result = regular_sampling(evaluator, positions, directions, progress=say)
        elif name == "lhs":
            result = latin_hypercube(evaluator, grid_lo, grid_hi, budgets.lhs_samples, max_tilt=max_tilt, seed=seed)
        elif name == "cma_es" and own_design:
            result = cma_es_restarts(evaluator, grid_lo, grid_hi, steps, design_samples=budgets.cma_design_samples,
                                     starts=budgets.cma_starts, first_round=budgets.cma_first_round,
                                     max_evaluations=budgets.cma_max_evaluations, max_tilt=max_tilt, seed=seed,
                                     project=evaluator.problem.project)
        else:
            starts = _feasible_starts(results, ("lhs", "regular_sampling") if name == "cma_es" else
                                      ("regular_sampling", "lhs"), budgets.es_mu)
            if name == "mo_cma_es_lhs":
                starts = _feasible_starts(results, ("lhs",), budgets.mo_kernels)
            elif name == "mo_cma_es_rs":
                starts = _feasible_starts(results, ("regular_sampling",), budgets.mo_kernels)
            if starts is None:
                say(f"  method {name}: skipped, no feasible start point")
                continue
            x0 = starts[0]
            if name == "cma_es":
                result = cma_es(evaluator, x0, steps, max_evaluations=budgets.cma_max_evaluations, seed=seed)
            elif name == "mu_plus_lambda":
                result = mu_plus_lambda_es(evaluator, starts, steps, mu=budgets.es_mu, lam=budgets.es_lambda,
                                           generations=budgets.es_generations, seed=seed)
            elif name == "nelder_mead":
                result = nelder_mead(evaluator, x0, steps, max_evaluations=budgets.nelder_mead_max_evaluations)
            elif name == "gradient_fd":
                result = gradient_descent_fd(evaluator, x0, steps, max_iterations=budgets.gradient_max_iterations)
            elif name == "gradient_rs":
                width = np.r_[np.full(3, 0.020), np.full(2, math.radians(spec.start_step_deg) * 0.4)]
                result = gradient_descent_response_surface(evaluator, x0, width,
                                                           max_iterations=budgets.gradient_max_iterations)
            else:  # mo_cma_es_rs / mo_cma_es_lhs
                result = mo_cma_es(evaluator, starts, steps, iterations=budgets.mo_iterations, seed=seed,
                                   label="MO-CMA-ES " + ("rs" if name.endswith("rs") else "lhs"))
        results[name] = result
        say(f"  method {name}: fitness {result.best_fitness:.6g}, {result.n_evaluations} evaluations, "
            f"{result.n_feasible} feasible, {result.time_s:.1f} s")
    return results


def confirm_best(evaluator, results: dict, max_tries: int = 100):
    """The best placement over all methods that passes the collision check at every tool pose.

    Candidates are every method's feasible evaluations, best fitness first (distinct placements);
    returns (Evaluation with q, method key, tries) or (None, None, tries) when none passes."""
    candidates = []
    for key, result in results.items():
        if result.n_feasible:
            ok = np.flatnonzero(result.feasible)
            best = ok[np.argsort(result.fitness[ok])[:max_tries]]  # per method
            candidates += [(float(result.fitness[i]), key, result.X[i]) for i in best]
    candidates.sort(key=lambda item: item[0])
    seen, tries = [], 0
    for _, key, x in candidates:
        if any(np.allclose(x, other) for other in seen):
            continue
        seen.append(x)
        tries += 1
        evaluation = evaluator.evaluate_with_path(x, all_poses=True)
        if evaluation.feasible:
            return evaluation, key, tries
        if tries >= max_tries:
            break
    return None, None, tries


def closest_infeasible(results: dict, evaluator) -> dict:
    """The infeasible candidate with the lowest penalty over all methods, with what it violates."""
    best = None
    for key, result in results.items():
        if len(result.fitness) and (best is None or result.fitness.min() < best[0]):
            i = int(np.argmin(result.fitness))
            best = (float(result.fitness[i]), key, result.X[i])
    if best is None:
        return {"x": None, "reason": "no placement was evaluated"}
    evaluation = evaluator.evaluate_with_path(best[2], all_poses=True)
    from .robot.placement_chart import workpiece_pose

    violated = evaluator.problem.violated(best[2])
    return {"method": best[1], "x": evaluation.x_used.tolist(), "workpiece_pose": workpiece_pose(evaluation.x_used).tolist(),
            "reachable_share_of_checked_poses": evaluation.reach_fraction, "violated": evaluation.reason,
            "placement_constraints_projected": violated}


# ------------------------------------------------------------------------------------------ outputs


def _quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (3, 3)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def write_trajectory_csv(path, times: np.ndarray, q: np.ndarray, tcp: np.ndarray) -> None:
    """CSV: time_s, q1..q6 (rad), TCP x, y, z (m) and quaternion w, x, y, z in the robot base frame."""
    from .robot.rotations import quaternion_wxyz

    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time_s"] + [f"q{i}_rad" for i in range(1, 7)] +
                        ["tcp_x_m", "tcp_y_m", "tcp_z_m", "tcp_qw", "tcp_qx", "tcp_qy", "tcp_qz"])
        for t, qi, T in zip(times, q, tcp):
            writer.writerow([f"{t:.6f}"] + [f"{v:.9f}" for v in qi] + [f"{v:.9f}" for v in T[:3, 3]] +
                            [f"{v:.9f}" for v in quaternion_wxyz(T[:3, :3])])


def write_methods_csv(path, rows: list[dict]) -> None:
    keys = list(rows[0]) if rows else ["method"]
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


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


# ------------------------------------------------------------------------------------------ the task


def run_placement(spec, index: int, scene, surface, folder, timer, seed: int, base=None) -> dict:
    """Run a placement task (spec: scene.PlacementTask) on the scene's workpiece; returns the task report.
    base: the scene file's folder (a relative tool file is looked up there)."""
    from .io.rapid import write_rapid_module
    from .robot import irb4600, rapid_module_text
    from .robot.designs import healpix_directions
    from .robot.evaluation_pool import PlacementEvaluator
    from .robot.objectives import ObjectiveWeights
    from .robot.placement_chart import workpiece_pose
    from .robot.placement_evaluation import PlacementProblem
    from .robot.reduction import max_reach, reduce_search_space

    prefix = f"{index + 1:02d}_placement"
    say = timer.say
    timings = {}
    tool = spec.tool
    if tool is not None and base is not None and not Path(tool).is_absolute():
        tool = Path(base) / tool
    robot = irb4600(tool=tool)
    vertices, faces = surface.vertices, surface.faces
    with timer.stage("placement tool path"):
        tp = raster_tool_path(vertices, n_poses=spec.tool_path.n_poses, standoff_mm=spec.tool_path.standoff_mm,
                              pitch_mm=spec.tool_path.pitch_mm, speed_mm_s=spec.tool_path.speed_mm_s)
    weights = ObjectiveWeights(joint_limits=spec.weights.joint_limits, acceleration=spec.weights.acceleration,
                               condition=spec.weights.condition)
    start = time.perf_counter()
    with timer.stage("placement search-space reduction", f"grid {spec.grid}, {spec.reduction}"):
        reduction = reduce_search_space(tp.poses[:, :3, 3], vertices, faces, max_reach(robot.tool),
                                        shape=tuple(spec.grid), method=spec.reduction)
    timings["reduction"] = time.perf_counter() - start
    say(f"  feasible grid nodes: {reduction.counts()} of {int(np.prod(spec.grid))}")
    directions = healpix_directions(spec.healpix_nside)
    directions = directions[directions[:, 2] >= math.cos(math.radians(spec.max_tilt_deg)) - 1e-12]
    if not reduction.mask.any():
        node, distance = reduction.closest_node()
        say("  no grid node passes the reachability heuristic: no feasible placement")
        write_methods_csv(folder.file(f"{prefix}/methods.csv"), [])
        return {"kind": "placement", "tool_path": tp.facts, "robot": robot.name, "result": "no feasible placement",
                "closest_candidate": {"x": np.r_[node, 0.0, 0.0].tolist(), "base_origin_m": node.tolist(),
                                      "violated": f"unreachable: the farthest tool point is {distance:.3f} m "
                                                  f"({spec.reduction.replace('_', ' ')} distance) from the best base "
                                                  f"position, beyond the robot's reach of {reduction.radius:.3f} m"},
                "reduction": {"method": spec.reduction, "grid": list(spec.grid), "feasible_nodes": reduction.counts()},
                "methods": [], "timings_s": timings, "files": [f"{prefix}/methods.csv"], "metrics": {}}
    problem = PlacementProblem(tp.poses, tp.times, vertices, faces, tool=robot.tool, weights=weights,
                               min_height=spec.min_height_mm * 1e-3, max_tilt=math.radians(spec.max_tilt_deg),
                               collisions=spec.collisions, clearance_margin=spec.clearance_margin_mm * 1e-3)
    with PlacementEvaluator(problem, workers=spec.workers, robot=robot) as evaluator:
        start = time.perf_counter()
        results = run_methods(spec, evaluator, reduction, directions, seed, say)
        timings["methods"] = time.perf_counter() - start
        start = time.perf_counter()
        with timer.stage("placement confirmation", "pybullet collisions at every tool pose"):
            best, best_key, tries = confirm_best(evaluator, results)
        timings["confirmation"] = time.perf_counter() - start
        closest = closest_infeasible(results, evaluator) if best is None else None
    shape_name = scene.workpiece.shape
    rows = methods_rows(results, shape_name)
    files = []
    name = f"{prefix}/methods.csv"
    write_methods_csv(folder.file(name), rows)
    files.append(name)
    report = {"kind": "placement", "tool_path": tp.facts, "robot": robot.name,
              "reduction": {"method": spec.reduction, "grid": list(spec.grid), "spacing_m": reduction.grid.spacing,
                            "radius_m": reduction.radius, "feasible_nodes": reduction.counts(),
                            "timings_s": reduction.timings_s},
              "directions": len(directions), "methods": rows, "timings_s": timings, "files": files,
              "metrics": {}}
    if best is None:
        report["result"] = "no feasible placement"
        report["closest_candidate"] = closest
        say(f"  no feasible placement; closest candidate: {closest.get('violated')}")
    else:
        pose = workpiece_pose(best.x_used)
        tcp = pose @ tp.poses
        report["result"] = "feasible"
        report["metrics"] = {"fitness": best.fitness, "method": best_key}
        report["best"] = {"method": best_key, "x": best.x_used.tolist(), "fitness": best.fitness,
                          "sub_objectives": best.sub.__dict__, "workpiece_pose": pose.tolist(),
                          "confirmation_tries": tries}
        name = f"{prefix}/trajectory.csv"
        write_trajectory_csv(folder.file(name), tp.times, best.q, tcp)
        files.append(name)
        name = f"{prefix}/SprayPath.mod"
        write_rapid_module(folder.file(name), rapid_module_text(best.q, tp.times, robot=robot))
        files.append(name)
    if spec.plots:
        files += _plots(results, reduction, best, prefix, folder, scene.name, say)
    if spec.images and best is not None:
        files += _images(robot, best, vertices, faces, prefix, folder, scene.name, say)
    return report


def _plots(results, reduction, best, prefix, folder, scene_name, say) -> list[str]:
    from .render.robot_plots import plot_fitness_history, plot_objective_projections, plot_reduction

    files = []
    name = f"{prefix}/fitness_vs_evaluations.png"
    plot_fitness_history(results, folder.file(name), title=f"{scene_name}: best fitness against evaluations")
    files.append(name)
    for key in ("regular_sampling", "lhs"):
        if key in results and results[key].n_feasible:
            mo = results.get(f"mo_cma_es_{'rs' if key == 'regular_sampling' else 'lhs'}")
            name = f"{prefix}/projections_{key}.png"
            plot_objective_projections(results[key], folder.file(name), mo=mo,
                                       title=f"{scene_name}: sub-objectives of {results[key].method}")
            files.append(name)
    single = [r for k, r in results.items() if k not in ("regular_sampling", "lhs") and not k.startswith("mo_")]
    if single:
        name = f"{prefix}/projections_single_objective.png"
        plot_objective_projections(None, folder.file(name), others=single,
                                   title=f"{scene_name}: sub-objectives of the single-objective methods")
        files.append(name)
    name = f"{prefix}/feasible_grid_nodes.png"
    plot_reduction(reduction, folder.file(name), title=f"{scene_name}: feasible base positions by heuristic")
    files.append(name)
    return files


def _images(robot, best, vertices, faces, prefix, folder, scene_name, say) -> list[str]:
    from .errors import RenderError
    from .render.robot_images import render_robot_cell
    from .robot.placement_chart import workpiece_pose

    files = []
    picks = np.unique(np.round(np.linspace(0, len(best.q) - 1, 3)).astype(int))
    name = f"{prefix}/robot_cell.png"
    try:
        render_robot_cell(robot, best.q[picks], workpiece_pose(best.x_used), vertices, faces, folder.file(name),
                          title=f"{scene_name}: best placement, robot at poses {picks.tolist()}")
        files.append(name)
    except RenderError as error:
        say(f"  robot image skipped: {error}")
    return files
