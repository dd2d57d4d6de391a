"""Scene task `relaxation`: relaxed manipulator-path optimisation (thesis Sec. 5.8, 5.9.1, 5.9.2).

Builds the placement task's raster tool path, the rigid placement problem (sphere proxy, placement
weights and constraints) and runs `robot.relaxation.solve_relaxation`:
  mode 'workpiece'       the workpiece may move along the path (Sec. 5.8); its mean pose is checked
                         against the rigid problem, with the Sec. 5.9.2 fit at that pose as fallback;
  mode 'path_following'  the workpiece stays at workpiece_pose and the end-effector may leave the tool
                         path (Sec. 5.9.2);
  mode 'combined'        the workpiece pose is optimised with the path (Sec. 5.9.1), from workpiece_pose
                         or the identity; the optimised pose is also evaluated as a rigid placement.
workpiece_pose: {xyz_m, rpy_deg} or 'placement' (the placement task's best pose earlier in the scene).
Outputs:
  objective_history.csv     every evaluation: stage, combined objective, each sub-objective (unweighted
                            and weighted)
  initialisation.csv        the constant configurations sampled and their objective (Fig. 5.10)
  trajectory.csv            the final joint path at the tool path's times, TCP pose in the base frame
  SprayPath.mod             ABB RAPID module replaying it
  *.png                     objective against evaluations, combined and per sub-objective (Fig. 5.11),
                            the initial sampling (Fig. 5.10), the robot cell at three poses
Metrics: rigid_feasible, collision_free, within_limits, deviation_max_mm, deviation_rms_mm,
deviation_max_deg, fitness (the final path's, Eq. 5.34 with the placement weights), evaluations.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..paths.tool_path import raster_tool_path
from .context import Image, Records, TaskContext, TaskResult, Text
from .placement import trajectory_records

if TYPE_CHECKING:  # the spec models live in the scene schema, a layer above
    from ..scene import RelaxationTask

KIND = "relaxation"
THESIS = {"initialisation": {"evaluations": 225, "seconds": 145},
          "optimisation": {"evaluations": 138, "seconds": 845},
          "placement_cma_es_fitness_here": 4.281312}


def pose_matrix(xyz_m, rpy_deg) -> np.ndarray:
    """M_T_P (4, 4) from a translation (m) and roll, pitch, yaw (deg) about the fixed x, y, z axes."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_matrix()
    T[:3, 3] = xyz_m
    return T


def pose_facts(T: np.ndarray) -> dict:
    """{xyz_m, rpy_deg} of a pose (4, 4) (the inverse of pose_matrix)."""
    from scipy.spatial.transform import Rotation

    return {"xyz_m": T[:3, 3].tolist(), "rpy_deg": Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True).tolist()}


def given_pose(spec: RelaxationTask, context: TaskContext) -> np.ndarray | None:
    """The workpiece pose the spec names: explicit, the earlier placement task's best, or None."""
    from ..errors import SceneError
    from ..robot.placement_chart import workpiece_pose

    if spec.workpiece_pose is None:
        return None
    if spec.workpiece_pose == "placement":
        earlier = context.results.get("placement")
        if earlier is None or earlier.handed_on is None:
            raise SceneError("relaxation: workpiece_pose 'placement' needs an earlier placement task in the scene "
                             "that found a feasible placement")
        return workpiece_pose(earlier.handed_on.x_used)
    return pose_matrix(spec.workpiece_pose.xyz_m, spec.workpiece_pose.rpy_deg)


def history_records(name: str, history: list[dict]) -> Records:
    """objective_history.csv: one row per evaluation, the union of the stages' columns (blank where a
    stage has no such term)."""
    fields = []
    for row in history:
        fields += [key for key in row if key not in fields]
    rows = [{key: row.get(key, "") for key in fields} for row in history]
    return Records(name, fields, rows)


def run(spec: RelaxationTask, context: TaskContext) -> TaskResult:
    """Run a relaxation task on the scene's workpiece."""
    from ..robot import irb4600, rapid_module_text
    from ..robot.objectives import ObjectiveWeights
    from ..robot.placement_evaluation import PlacementProblem, PlacementWorker
    from ..robot.relaxation import RelaxationSettings, RelaxationWeights, pose_to_placement, solve_relaxation

    prefix, timer, say = context.prefix(KIND), context.timer, context.say
    robot = irb4600(tool=None if spec.tool is None else context.resolve(spec.tool))
    surface = context.surface
    with timer.stage("relaxation tool path"):
        tp = raster_tool_path(surface.vertices, n_poses=spec.tool_path.n_poses, standoff_mm=spec.tool_path.standoff_mm,
                              pitch_mm=spec.tool_path.pitch_mm, speed_mm_s=spec.tool_path.speed_mm_s)
    placement_weights = ObjectiveWeights(joint_limits=spec.placement_weights.joint_limits,
                                         acceleration=spec.placement_weights.acceleration,
                                         condition=spec.placement_weights.condition)
    with timer.stage("relaxation problem", "sphere proxy and distance grid"):
        placement = PlacementProblem(tp.poses, tp.times, surface, tool=robot.tool, weights=placement_weights,
                                     min_height=spec.min_height_mm * 1e-3, max_tilt=math.radians(spec.max_tilt_deg),
                                     collisions=True, clearance_margin=spec.clearance_margin_mm * 1e-3)
    pose = given_pose(spec, context)
    initial_path = None
    if spec.mode == "workpiece" and pose is not None:  # start from the rigid IK path at that pose
        worker = PlacementWorker(placement, robot)
        start = worker.evaluate(pose_to_placement(pose)[None], keep_path=True)[0]
        worker.close()
        if start.feasible:
            initial_path = start.q
        else:
            say(f"  the given workpiece pose is not rigid-feasible ({start.reason}); sampling constant configurations")
    settings = RelaxationSettings(
        mode="path_following" if spec.mode == "coating" else spec.mode, weights=RelaxationWeights(**spec.weights.model_dump()), n_control=spec.control_points,
        n_quadrature=spec.quadrature_points, n_collision=spec.collision_points, wrist_counts=tuple(spec.wrist_grid),
        initial_configuration=None if spec.initial_configuration_deg is None else np.radians(spec.initial_configuration_deg),
        initial_path=initial_path, max_evaluations=spec.max_evaluations, fallback=spec.fallback,
        fallback_max_evaluations=spec.fallback_max_evaluations, rotation_distance=spec.rotation_distance,
        pose_scaling=tuple(spec.pose_scaling))
    with timer.stage(f"relaxation ({spec.mode})", f"{spec.control_points} control points"):
        outcome = solve_relaxation(robot, placement, settings, workpiece_pose=pose, say=say)
    fit_q = fitted_path(outcome, tp.times)
    if spec.mode == "coating" and fit_q is not None and not np.array_equal(fit_q, outcome.q):
        # Sec. 5.9.3 starts from the 5.9.2 fit (not the rigid IK path handed on when the pose is feasible)
        from ..robot.relaxation import final_checks, path_deviation

        # at the pose the fit was made for (the rigid check's chart pose may differ by a turn about the base axis)
        outcome.q, outcome.final_pose = fit_q, outcome.mean_pose
        outcome.source = "path-following fit (Sec. 5.9.2), time line reparametrised (Sec. 5.9.3)"
        outcome.collision_free, outcome.within_limits, outcome.fitness, outcome.sub_objectives = \
            final_checks(robot, placement, fit_q, outcome.final_pose)
        outcome.deviation = path_deviation(robot, fit_q, outcome.final_pose, tp.poses)
    rigid = outcome.rigid
    metrics = {"rigid_feasible": bool(rigid.feasible), "collision_free": bool(outcome.collision_free),
               "within_limits": bool(outcome.within_limits), **outcome.deviation, "fitness": float(outcome.fitness),
               "evaluations": int(outcome.evaluations)}
    init, opt = outcome.initialisation, outcome.optimisation
    report = {"kind": KIND, "mode": spec.mode, "tool_path": tp.facts, "robot": robot.name, "metrics": metrics,
              "source": outcome.source, "thesis": THESIS,
              "sizes": {"tool_poses": len(tp.times), "control_points": spec.control_points,
                        "quadrature_points": int(len(outcome.problem.index)),
                        "collision_points": int(len(outcome.problem.collision_index))},
              "initialisation": {"evaluations": len(init.objective), "seconds": init.seconds,
                                 "configuration_deg": (np.degrees(init.configuration).tolist() if init.best >= 0
                                                       else "given joint path"),
                                 "objective": float(init.objective[max(init.best, 0)])},
              "optimisation": {"evaluations": opt.evaluations, "iterations": opt.iterations, "seconds": opt.seconds,
                               "message": opt.message, "objective": opt.objective, "sub_objectives": opt.terms},
              "mean_pose": pose_facts(outcome.mean_pose), "placement_x": outcome.placement_x.tolist(),
              "rigid": {"feasible": bool(rigid.feasible), "fitness": float(rigid.fitness), "reason": rigid.reason,
                        "sub_objectives": rigid.sub.__dict__ if rigid.sub is not None else None},
              "relaxed_deviation_at_mean_pose": outcome.relaxed_deviation,
              "final_pose": pose_facts(outcome.final_pose), "final_sub_objectives": outcome.sub_objectives,
              "timings_s": outcome.timings_s}
    report["spray_direction_deviation_max_deg"] = spray_direction_deviation(robot, outcome, tp.poses)
    if spec.mode == "combined":
        report["combined"] = {"initial_pose": pose_facts(outcome.problem.workpiece_pose),
                              "optimised_pose": pose_facts(outcome.final_pose),
                              "pose_variables": outcome.optimisation.pose_variables.tolist(),
                              "pose_scaling_mm_rad": list(spec.pose_scaling),
                              "rotation_distance": spec.rotation_distance}
    if outcome.fallback is not None:
        fb = outcome.fallback
        report["fallback"] = {"evaluations": fb.evaluations, "seconds": fb.seconds, "message": fb.message,
                              "objective": fb.objective, "sub_objectives": fb.terms}
    say(f"  {outcome.source}: deviation max {metrics['deviation_max_mm']:.2f} mm, fitness {metrics['fitness']:.6g}")
    tcp = robot.tcp_fk(outcome.q)
    times, coating_images = tp.times, []
    if spec.mode == "coating":
        with timer.stage("relaxation coating (Sec. 5.9.3)", "time reparametrisation"):
            facts, times, history_c, coating_images = coating_mode(spec, context, robot, tp, outcome, prefix,
                                                                    placement)
        report["coating"] = facts
        metrics["coating_before"], metrics["coating_after"] = facts["before"], facts["after"]
        if facts.get("path_and_rate", {}).get("handed_on"):  # the path handed on is the coating stage's
            metrics.update({"collision_free": bool(outcome.collision_free),
                            "within_limits": bool(outcome.within_limits), **outcome.deviation,
                            "fitness": float(outcome.fitness)})
            report.update({"source": outcome.source, "final_pose": pose_facts(outcome.final_pose),
                           "final_sub_objectives": outcome.sub_objectives,
                           "spray_direction_deviation_max_deg": spray_direction_deviation(robot, outcome, tp.poses)})
            tcp = robot.tcp_fk(outcome.q)
            say(f"  {outcome.source}: deviation max {metrics['deviation_max_mm']:.2f} mm, rms "
                f"{metrics['deviation_rms_mm']:.2f} mm, fitness {metrics['fitness']:.6g}")
        start = len(outcome.problem.history)
        outcome.problem.history.extend({**row, "evaluation": start + row["evaluation"]} for row in history_c)
    outputs = [history_records(f"{prefix}/objective_history.csv", outcome.problem.history),
               trajectory_records(f"{prefix}/trajectory.csv", times, outcome.q, tcp)] + coating_images
    if len(init.candidates):
        rows = [[*(f"{v:.3f}" for v in np.degrees(c)), f"{f:.9g}"] for c, f in zip(init.candidates, init.objective)]
        outputs.append(Records(f"{prefix}/initialisation.csv", [f"q{i}_deg" for i in range(1, 7)] + ["objective"], rows))
    if outcome.within_limits:
        outputs.append(Text(f"{prefix}/SprayPath.mod", rapid_module_text(outcome.q, times, robot=robot)))
    if spec.coating_check:
        with timer.stage("relaxation coating check", "given tool path and final path"):
            paths = {"final": outcome.q}
            if fit_q is not None and not np.array_equal(fit_q, outcome.q):
                paths["fit"] = fit_q  # the relaxed fit itself, where the rigid IK path was handed on
            coating, maps, reference = coating_comparison(context, robot, tp, paths, outcome.final_pose,
                                                          spec.tool_path.standoff_mm, fit_pose=outcome.mean_pose)
        report["coating_check"] = coating
        say("  coating (interior, relative to the given path's mean): " + "; ".join(
            f"{name} path rmse {coating[name]['rmse_percent']:.2f} % max {coating[name]['max_percent']:.2f} %"
            for name in maps))
        if spec.images:
            from ..deposition.metrics import relative_error_percent
            from .coating import error_image

            for label, heights in maps.items():
                outputs.append(error_image(f"{prefix}/coating_error_{label}.png", context,
                                           relative_error_percent(heights, reference),
                                           title=f"{context.scene.name}: coating error of the {label} path"))
    if spec.plots:
        outputs += history_images(outcome, prefix, context.scene.name)
    if spec.images:
        outputs += cell_images(robot, outcome.q, outcome.final_pose, surface.vertices, surface.faces, prefix,
                               context.scene.name)
    return TaskResult(report, handed_on=outcome, outputs=outputs)


def spray_direction_deviation(robot, outcome, tool_poses: np.ndarray) -> float:
    """The largest angle (deg) between the final path's gun axes and the tool path's spray axes."""
    tcp_axes = robot.tcp_fk(outcome.q)[:, :3, 0]
    target_axes = (outcome.final_pose @ tool_poses)[:, :3, 0]
    cosines = np.sum(tcp_axes * target_axes, axis=1)
    return float(np.degrees(np.arccos(np.clip(cosines.min(), -1.0, 1.0))))


def gun_set_from_tcp(local_tcp: np.ndarray, times: np.ndarray):
    """GunSet of TCP poses (N, 4, 4) m in the workpiece frame (the TCP x axis is the spray direction) at
    times (N,) s, each sample spraying for its Delta t (Eq. 5.29)."""
    from ..deposition.coating import GunSet
    from ..robot.objectives import time_weights

    return GunSet(1000.0 * local_tcp[:, :3, 3], local_tcp[:, :3, 0], time_weights(times))


def fitted_path(outcome, times: np.ndarray) -> np.ndarray | None:
    """The relaxed path-following fit (N, 6) at times (N,) (the 5.9.2 fallback's, or the main run's in modes
    path_following and combined); None for a workpiece relaxation without fallback."""
    from ..robot.bspline_path import JointSpline

    if outcome.fallback is not None:
        return JointSpline(outcome.problem.knots, outcome.fallback.control)(times)
    if outcome.problem.mode == "workpiece":
        return None
    return JointSpline(outcome.problem.knots, outcome.optimisation.control)(times)


def coating_comparison(context: TaskContext, robot, tp, paths: dict, pose: np.ndarray, standoff_mm: float,
                       fit_pose: np.ndarray | None = None):
    """The coating of the given tool path and of the end-effector paths {name: q (N, 6)} with the workpiece
    at pose (the end-effector path drives the gun), on the interior (a band of one footprint radius at the
    stand-off left out, as in the thesis's Fig. 5.13); errors relative to the given path's area-weighted
    mean interior coating (the raster's speed is not tuned to the scene's target thickness). The path
    named 'fit' is placed at fit_pose (the pose its fit was made for) where given.
    Returns ({given, name..., reference_mm, band_mm}, {given, name...: heights (n,)}, reference (n,))."""
    from ..deposition.coating import coating_heights, influence_pairs, sample_points_at_vertices
    from .spray_path import interior_metrics

    surface, gun = context.surface, context.gun
    samples = sample_points_at_vertices(surface)

    def heights(local_tcp):
        guns = gun_set_from_tcp(local_tcp, tp.times)
        pairs = influence_pairs(context.bvh, gun, guns, samples, visibility=True)
        return coating_heights(gun, guns, samples, pairs)

    maps = {"given": heights(tp.poses)}
    for name, q in paths.items():
        at = fit_pose if name == "fit" and fit_pose is not None else pose
        maps[name] = heights(np.linalg.inv(at) @ robot.tcp_fk(q))
    given = maps["given"]
    band = gun.footprint_radius(standoff_mm)
    unit = interior_metrics(surface, given, np.ones(len(given)), band)
    mean = unit["deposited_volume_mm3"] / unit["target_volume_mm3"]
    reference = np.full(len(given), mean)
    keep = ("rmse_percent", "max_percent", "mean_percent", "bias_percent", "n_vertices")
    result = {name: {k: v for k, v in interior_metrics(surface, h, reference, band).items() if k in keep}
              for name, h in maps.items()}
    result.update({"reference_mm": float(mean), "band_mm": float(band)})
    return result, maps, reference


def interior_mask(surface, band_mm: float) -> np.ndarray:
    """(n_vertices,) bool: the vertices at least band_mm (geodesic) from the boundary (all without one)."""
    loops = surface.boundary_loops
    if not loops or band_mm <= 0:
        return np.ones(len(surface.vertices), bool)
    boundary = [surface.vertices[np.append(loop, loop[0])] for loop in loops]
    return surface.geodesic_solver.solve(boundary)[0] >= band_mm


def coating_mode(spec: RelaxationTask, context: TaskContext, robot, tp, outcome, prefix: str, placement):
    """Sec. 5.9.3, first version: the end-effector path of the path-following fit drives the gun at its tool
    path's times; the rate ds/dt is optimised (poses fixed) against the scene's target on the interior.
    Returns (facts, new time stamps (N,), history rows, coating error images)."""
    from ..deposition.coating import influence_pairs, pair_fluxes, sample_points_at_vertices
    from ..deposition.metrics import coating_metrics, relative_error_percent
    from ..robot.bspline_path import JointSpline
    from ..robot.objectives import time_weights
    from ..robot.relaxation import final_checks
    from ..robot.time_reparametrisation import TimeReparametrisation, influence_matrix, optimise_time, retimed
    from .coating import error_image

    surface, gun = context.surface, context.gun
    samples = sample_points_at_vertices(surface)
    guns = gun_set_from_tcp(np.linalg.inv(outcome.final_pose) @ robot.tcp_fk(outcome.q), tp.times)
    pairs = influence_pairs(context.bvh, gun, guns, samples, visibility=True)
    A = influence_matrix(pairs.sample_ptr, pairs.gun, pair_fluxes(gun, guns, samples, pairs), gun.flow, guns.times)
    band = spec.coating_band_mm if spec.coating_band_mm is not None else gun.footprint_radius(spec.tool_path.standoff_mm)
    inside = interior_mask(surface, band)
    problem = outcome.problem
    spline = JointSpline(problem.knots, outcome.fallback.control if outcome.fallback is not None
                         else outcome.optimisation.control)
    qt = problem.main.times
    target = np.asarray(context.target, float)
    retime = TimeReparametrisation(A, tp.times, target, np.where(inside, samples.areas, 0.0), qt, spline(qt, 1),
                                   spline(qt, 2), n_control=spec.control_points, lambda_coat=spec.weights.coating,
                                   lambda_alpha=spec.weights.acceleration, rate_bounds=tuple(spec.rate_bounds))
    ones = np.ones(spec.control_points)
    before_value, _, before_terms = retime.evaluate(ones, gradient=False)
    result = optimise_time(retime, spec.coating_max_evaluations)
    h_before, h_after = retime.heights(ones), retime.heights(result.sigma)
    keep = ("rmse_percent", "max_percent", "mean_percent", "bias_percent")

    def summary(h):
        m = coating_metrics(h[inside], target[inside], samples.areas[inside])
        return {k: m[k] for k in keep}

    rates = retime.G0 @ result.sigma
    history = list(retime.history)
    facts_path = None
    if spec.coating_variables == "path_and_rate":
        facts_path, q_new, pose_new, sigma, h_path, rows = coating_path_stage(
            spec, context, robot, placement, tp, outcome, samples, np.where(inside, samples.areas, 0.0), target, result.sigma)
        history += [{**row, "evaluation": len(retime.history) + row["evaluation"]} for row in rows]
        facts_path["after_rate_only"] = summary(h_after)
        facts_path["after"] = summary(h_path)
        checks = final_checks(robot, placement, q_new, pose_new)
        facts_path["collision_free"], facts_path["within_limits"] = bool(checks[0]), bool(checks[1])
        # a colliding coating path is never handed on in place of a collision-free fit
        facts_path["handed_on"] = bool(checks[0] or not outcome.collision_free)
        if facts_path["handed_on"]:
            h_after, rates = h_path, retime.G0 @ sigma
            update_outcome(outcome, q_new, pose_new, checks, robot, tp.poses)
        else:
            context.say("  the coating path collides: the collision-free fit with the rate alone is handed on")
    facts = {"before": summary(h_before), "after": summary(h_after), "band_mm": float(band),
             "interior_vertices": int(inside.sum()), "gun_samples": len(guns), "pairs": len(pairs),
             "objective_before": before_value, "sub_objectives_before": before_terms,
             "objective_after": result.objective, "sub_objectives_after": result.terms,
             "evaluations": result.evaluations, "seconds": result.seconds, "message": result.message,
             "spray_time_before_s": retime.spray_time(ones), "spray_time_after_s": retime.spray_time(result.sigma),
             "rate_min": float(rates.min()), "rate_max": float(rates.max())}
    if facts_path is not None:
        facts["rate_only"] = {"after": facts_path.pop("after_rate_only"), "objective": result.objective,
                              "evaluations": result.evaluations, "seconds": result.seconds}
        facts["path_and_rate"] = facts_path
        facts["spray_time_after_s"] = float(time_weights(tp.times) @ rates)
    context.say(f"  coating (interior, vs the target): rmse {facts['before']['rmse_percent']:.2f} % -> "
                f"{facts['after']['rmse_percent']:.2f} %, max {facts['before']['max_percent']:.2f} % -> "
                f"{facts['after']['max_percent']:.2f} % ({result.evaluations} evaluations, {result.seconds:.1f} s)")
    images = []
    if spec.images:
        stage = "Sec. 5.9.3 (path and rate)" if facts_path and facts_path["handed_on"] else "the time reparametrisation"
        for label, h in (("before", h_before), ("after", h_after)):
            images.append(error_image(f"{prefix}/coating_error_{label}.png", context,
                                      relative_error_percent(h, target),
                                      title=f"{context.scene.name}: coating error {label} {stage}"))
    return facts, retimed(tp.times, rates), history, images


def coating_path_stage(spec: RelaxationTask, context: TaskContext, robot, placement, tp, outcome, samples,
                       areas: np.ndarray, target: np.ndarray, sigma0: np.ndarray):
    """Sec. 5.9.3 in full: the joint path (and with coating_pose the workpiece pose) and the rate together,
    from the 5.9.2 fit and the rate-only result sigma0, with F_coat's pose derivative
    (robot.coating_path). While the result collides (sphere proxy at every tool pose), lambda_col is raised
    10x and L-BFGS-B continues (at most three times). The coating after is simulated afresh (pairs of the
    final path).
    Returns (facts, q (N, 6), pose (4, 4), sigma, heights after (S,) mm, history rows)."""
    from dataclasses import replace

    from ..deposition.coating import GunSet, coating_heights, influence_pairs
    from ..robot.bspline_path import JointSpline
    from ..robot.coating_path import CoatingPathProblem, optimise_coating_path

    gun = context.gun
    base = outcome.problem
    C0 = outcome.fallback.control if outcome.fallback is not None else outcome.optimisation.control
    weights = replace(base.weights, path_translation=spec.coating_path_translation)
    path = replace(base, mode="combined" if spec.coating_pose else "path_following",
                   workpiece_pose=outcome.final_pose, weights=weights)

    def rebuild(positions, directions):
        pairs = influence_pairs(context.bvh, gun, GunSet(positions, directions, np.ones(len(positions))), samples,
                                visibility=True)
        return pairs.sample_ptr, pairs.gun

    problem = CoatingPathProblem(path, gun, samples.positions, samples.normals, areas, target, tp.times,
                                 np.zeros(len(samples.positions) + 1, np.int32), np.zeros(0, np.int32),
                                 n_rate=spec.control_points, lambda_coat=spec.weights.coating,
                                 rate_bounds=tuple(spec.rate_bounds))
    x0 = np.r_[C0.ravel(), np.zeros(path.n_pose), sigma0]
    C, v, _ = problem.split(x0)
    problem.set_pairs(*rebuild(*problem.guns(C, v)[:2]))
    start_value, _, start_terms = problem.evaluate(x0, gradient=False)
    result = optimise_coating_path(problem, x0, spec.coating_path_evaluations, spec.coating_rounds, rebuild)
    evaluations, seconds, raised = result.evaluations, result.seconds, 0
    for _ in range(3):  # penalty continuation of the soft collision term, as for the 5.9.2 fit
        C, v, _ = problem.split(result.x)
        q = JointSpline(path.knots, C)(tp.times)
        if placement.clearance.first_hit(robot, q, np.linalg.inv(path.pose_at(v))) < 0:
            break
        path.weights = replace(path.weights, collision=path.weights.collision * 10.0)
        raised += 1
        context.say(f"  the coating path collides: lambda_col -> {path.weights.collision:g}, continuing")
        result = optimise_coating_path(problem, result.x, max(1, spec.coating_path_evaluations // spec.coating_rounds),
                                       1, rebuild)
        evaluations, seconds = evaluations + result.evaluations, seconds + result.seconds
    C, v, sigma = problem.split(result.x)
    pose = path.pose_at(v)
    positions, directions = problem.guns(C, v)[:2]
    guns = GunSet(positions, directions, (problem.G0 @ sigma) * problem.spray_dt)
    heights = coating_heights(gun, guns, samples, influence_pairs(context.bvh, gun, guns, samples, visibility=True))
    q = JointSpline(path.knots, C)(tp.times)
    facts = {"objective_start": start_value, "sub_objectives_start": start_terms, "objective": result.objective,
             "sub_objectives": result.terms, "evaluations": evaluations, "seconds": seconds,
             "rounds": spec.coating_rounds, "collision_weight_raised": raised,
             "collision_weight": path.weights.collision, "messages": result.messages, "pose_free": bool(spec.coating_pose),
             "path_translation_weight": spec.coating_path_translation, "pose": pose_facts(pose)}
    context.say(f"  coating path and rate (Sec. 5.9.3): objective {start_value:.6g} -> {result.objective:.6g} "
                f"({evaluations} evaluations, {seconds:.1f} s)")
    return facts, q, pose, sigma, heights, problem.history


def update_outcome(outcome, q: np.ndarray, pose: np.ndarray, checks: tuple, robot, tool_poses: np.ndarray) -> None:
    """Hand on the coating stage's joint path q (N, 6) at pose (4, 4), with its final checks (the tuple of
    `relaxation.final_checks`) and its deviation from the tool poses (N, 4, 4)."""
    from ..robot.relaxation import path_deviation

    outcome.q, outcome.final_pose = q, pose
    outcome.source = "coating relaxation (Sec. 5.9.3): joint path and rate" + (", pose" if not np.array_equal(
        pose, outcome.mean_pose) else "")
    outcome.collision_free, outcome.within_limits, outcome.fitness, outcome.sub_objectives = checks
    outcome.deviation = path_deviation(robot, q, pose, tool_poses)


def history_images(outcome, prefix: str, scene_name: str) -> list[Image]:
    """Fig. 5.10 (objective of the sampled constant configurations) and Fig. 5.11 (combined objective and
    weighted sub-objectives against evaluations, log scale)."""
    from ..render.plots import plot_xy

    history = outcome.problem.history
    names = [key for key in history[-1] if key.startswith("weighted_")]
    for row in history:
        names += [key for key in row if key.startswith("weighted_") and key not in names]
    evaluations = np.array([row["evaluation"] for row in history], float)

    def column(key):
        return np.array([row.get(key, np.nan) for row in history], float)

    def keep(x, y):
        # a log axis cannot show zeros: values at round-off level (a constant path's acceleration, a
        # constant orientation's spread) are left out, as in the thesis's Fig. 5.11
        ok = np.isfinite(y) & (y > 1e-12 * max(np.nanmax(np.abs(y)), 1e-300))
        return x[ok], y[ok]

    series = {"combined objective": keep(evaluations, column("objective"))}
    subs = {name.replace("weighted_", "lambda * F_"): keep(evaluations, column(name)) for name in names}
    images = [Image(f"{prefix}/objective_history.png",
                    lambda path: plot_xy(path, series, title=f"{scene_name}: objective against evaluations",
                                         xlabel="evaluation", ylabel="objective", logy=True)),
              Image(f"{prefix}/sub_objectives_history.png",
                    lambda path: plot_xy(path, subs, title=f"{scene_name}: weighted sub-objectives against evaluations",
                                         xlabel="evaluation", ylabel="lambda * F", logy=True))]
    init = outcome.initialisation
    if len(init.candidates) > 1:
        samples = {"constant configurations": (np.arange(1, len(init.objective) + 1, dtype=float), init.objective),
                   "chosen": (np.array([init.best + 1.0]), np.array([init.objective[init.best]]))}
        images.append(Image(f"{prefix}/initialisation.png",
                            lambda path: plot_xy(path, samples, title=f"{scene_name}: initial configuration sampling",
                                                 xlabel="sample (joints 4, 5, 6 on a grid)", ylabel="objective",
                                                 logy=True)))
    return images


def cell_images(robot, q: np.ndarray, pose: np.ndarray, vertices, faces, prefix: str, scene_name: str) -> list[Image]:
    """The robot at three poses of the final path with the workpiece at pose (skipped if no renderer)."""
    from ..render.robot_images import render_robot_cell
    from ..robot.arm_meshes import arm_meshes

    picks = np.unique(np.round(np.linspace(0, len(q) - 1, 3)).astype(int))
    meshes = arm_meshes(robot, q[picks])

    def draw(path):
        return render_robot_cell(meshes, pose, vertices, faces, path,
                                 title=f"{scene_name}: relaxed path, robot at poses {picks.tolist()}",
                                 pose_labels=[f"arm at pose {pick}" for pick in picks])

    return [Image(f"{prefix}/robot_cell.png", draw, optional=True)]
