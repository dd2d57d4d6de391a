"""The spray_path methods that adapt the path interval (thesis Sec. 3.6.1 end and 3.6.2): wiring only.

- `interval_plan`: method interval, a cover's poses and spray time densities with a gun speed field,
  omega = 1 / (v t_M) and the isolines of Eq. 3.10 (planner: spraytaichi.paths.interval); the speed
  field from the robot (`speed_field`) is wired in spraytaichi.tasks.speed_field.
- `error_controlled_run`: method error_controlled, the constant path, then error_control.iterations
  updates by Eq. 3.11 from the simulated (or, for the first update, measured) coating. Each iteration
  is simulated; its metrics, error map and path go to `<task>/iteration_<k>/`, and the rmse / max per
  iteration to iterations.csv and the convergence plot.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from ..deposition.metrics import coating_metrics, relative_error_percent
from ..geodesic.fields import GaussianSmoother
from ..io.thickness_csv import read_thickness_csv
from ..paths import interval as planner
from ..paths.spray_path import (
    add_overruns,
    constant_speed_path,
    cover_guns_for_path,
    path_guns,
    speed_for_height,
    velocity_adapted_path,
)
from .coating import coating_table, error_image, simulate_coating
from .context import Image, Table, TaskContext

if TYPE_CHECKING:
    from ..scene import SprayPathTask

ITERATIONS_CSV_HEADER = ("iteration,rmse_percent,max_percent,mean_percent,interior_rmse_percent,interior_max_percent,"
                         "interior_mean_percent,interval_min_mm,interval_max_mm,path_s,simulation_s,measured")


def edge_passes_and_overrun(spec: SprayPathTask, gun, standoff_mm: float, spacing_mm: float) -> tuple[int, float]:
    """The task's edge passes at spacing_mm apart (resolving 'auto': enough to cover the footprint radius)
    and overrun (mm), as build_surface_path chooses them."""
    passes = spec.edge_passes
    if passes == "auto":
        passes = int(np.ceil(gun.footprint_radius(standoff_mm) / spacing_mm))
    overrun = spec.overrun_mm if spec.overrun_mm is not None else gun.footprint_radius(standoff_mm)
    return passes, overrun


def adapted_surface_path(spec: SprayPathTask, surface, interval_mm: np.ndarray, gun, standoff_mm: float):
    """Isolines following interval_mm (n,) at the vertices, with edge passes and overruns (reference
    interval: the mean on the boundary, so that the passes beside the part follow the rim's interval).
    Method interval corrects the intervals by the path length the isolines lay per area, smoothed over the
    footprint's core (half its radius; `paths.interval.interval_distance`); error_controlled corrects them
    by the simulated coating instead."""
    reference = planner.rim_interval(surface, interval_mm)
    passes, overrun = edge_passes_and_overrun(spec, gun, standoff_mm, reference)
    seed = spec.seed_curve if isinstance(spec.seed_curve, str) else spec.seed_curve.model_dump()
    density_radius = 0.5 * gun.footprint_radius(standoff_mm) if spec.method == "interval" else None
    path = planner.interval_path(surface, interval_mm, reference, pattern=spec.pattern, seed=seed,
                                 spiral=spec.spiral, first_offset=spec.first_offset, edge_passes=passes,
                                 smoothing_radius_mm=spec.smoothing_radius_mm, density_radius_mm=density_radius)
    return add_overruns(path, overrun, surface), passes, overrun


def interval_plan(spec: SprayPathTask, context: TaskContext, cover):
    """Method interval: (surface path, spray path, stand-off, facts)."""
    from .spray_path import build_surface_path  # the task module imports this one

    timer, surface, gun = context.timer, context.surface, context.gun
    standoff = float(np.mean(cover.distance))
    vertex_guns = cover_guns_for_path(cover, gun, surface)
    robot_facts, outputs = None, []
    if spec.speed_limits_mm_s is not None or spec.speed_field is not None:
        with timer.stage("first path", f"isotropic, spacing {spec.spacing_mm:g} mm"):
            first, _, _ = build_surface_path(spec, surface, gun, standoff)
            first_spray = velocity_adapted_path(first, surface, vertex_guns, cover)
            wanted = first_spray.speed * first.spray_weight
    if spec.speed_limits_mm_s is not None:
        speed = planner.speed_field_from_limits(first, wanted, surface.vertices, spec.speed_limits_mm_s)
        source = f"Eq. 3.8 speeds of the isotropic path clipped to {list(spec.speed_limits_mm_s)} mm/s"
    elif spec.speed_field is not None:
        from .speed_field import interval_planner, robot_speed_field

        field = spec.speed_field
        with timer.stage("robot speed limits", f"{field.robot} along the first path, {field.n_poses} poses"):
            speed, robot_facts, outputs = robot_speed_field(field, context, first, first_spray, wanted,
                                                            context.prefix("spray_path"),
                                                            f"tasks.{context.index}.spray_path.speed_field",
                                                            interval_planner(spec, context, vertex_guns, cover,
                                                                             standoff))
        source = (f"Eq. 3.8 speeds of the isotropic path clipped to {list(field.speed_range_mm_s)} mm/s and to "
                  f"the {field.robot}'s joint-speed limits along it")
        timer.say(f"  robot limits the speed on {100 * robot_facts['robot_limited_fraction']:.1f} % of the impact "
                  f"path; lowest limit {robot_facts['lowest_limit_mm_s']:.0f} mm/s (joint "
                  f"{robot_facts['lowest_limit_joint']})")
    else:
        value = spec.speed_mm_s or planner.default_speed(vertex_guns.time_density, spec.spacing_mm,
                                                         surface.vertex_areas)
        speed = np.full(surface.n_vertices, float(value))
        source = f"constant {value:.6g} mm/s"
    interval = planner.interval_from_speed(speed, vertex_guns.time_density)
    timer.say(f"  speed field: {source}; interval {interval.min():.3g}..{interval.max():.3g} mm")
    with timer.stage("path", f"{spec.pattern}, interval from 1 / (v t_M)"):
        path, passes, overrun = adapted_surface_path(spec, surface, interval, gun, standoff)
    timer.say(f"  {path.n_segments} segments, {len(path):,} points, impact {path.impact_length:,.0f} mm, "
              f"non-impact {path.travel_length:,.0f} mm")
    from .spray_path import blend_rim

    # the blend keeps the speeds beside the part in the limits and, with a speed field, below the robot's
    # limits measured along the path before the blend; without limits, near those on the part
    limits = spec.speed_limits_mm_s or (spec.speed_field.speed_range_mm_s if spec.speed_field is not None else None)
    robot_limit = None
    if spec.speed_field is not None:
        from .speed_field import path_limit

        def robot_limit(path, spray):  # the gun's own speed limit: field units over the spray weight
            where = f"tasks.{context.index}.spray_path.speed_field (the path before the rim blend)"
            return path_limit(spec.speed_field, context, path, spray, where) / path.spray_weight

    path, spray, blended = blend_rim(spec, context, path,
                                     lambda path: planner.speed_field_path(path, surface, vertex_guns, speed, cover),
                                     limits, robot_limit)
    facts = {"pattern": spec.pattern, "method": spec.method, "edge_passes": passes, "overrun_mm": overrun, **blended,
             "speed_field": source, "vertex_interval_min_mm": float(interval.min()),
             "vertex_interval_max_mm": float(interval.max())}
    if robot_facts is not None:
        from .speed_field import hold_final_path, placement_warning

        spray, held, robot_facts["final_path"] = hold_final_path(spec, context, path, spray, standoff, "the final path")
        warning = placement_warning(robot_facts, context, path, standoff, speed)
        robot_facts["warnings"] = [warning] if warning else []
        if warning:
            timer.say(f"  warning: {warning}")
        facts["robot_speed_limits"] = robot_facts
        if held is not None:
            facts["held_spray"] = held  # simulated by spray_path.run
    if outputs:
        facts["outputs"] = outputs  # taken out by spray_path.run
    return path, spray, standoff, facts


def error_controlled_run(spec: SprayPathTask, context: TaskContext, prefix: str):
    """Method error_controlled: the constant path and its updates. Returns (path, spray, heights,
    metrics, facts, outputs) of the last iteration, facts holding the per-iteration records."""
    from .spray_path import blend_rim, build_surface_path, rim_blend_choice  # the task module imports this one

    surface, gun, target, timer = context.surface, context.gun, context.target, context.timer
    control = spec.error_control
    standoff = spec.standoff_mm
    band = control.band_mm if control.band_mm is not None else gun.footprint_radius(standoff)
    error_band = spec.error_band_mm if spec.error_band_mm is not None else gun.footprint_radius(standoff)
    speed = spec.speed_mm_s or speed_for_height(gun, float(np.mean(target)), spec.spacing_mm)
    passes, overrun = edge_passes_and_overrun(spec, gun, standoff, spec.spacing_mm)
    to_boundary = planner.distance_to_boundary(surface)  # once: it serves the update and the metrics
    inside = to_boundary >= band
    evaluated = to_boundary >= error_band
    smoother = None
    if control.smoothing_radius_mm:
        with timer.stage("smoothing set-up", f"radius {control.smoothing_radius_mm:g} mm"):
            smoother = GaussianSmoother(surface.vertices, surface.faces, control.smoothing_radius_mm,
                                        surface.vertex_areas)
    measured = None
    if control.measured:
        measured = read_thickness_csv(context.resolve(control.measured), surface.vertices)
    interval = np.full(surface.n_vertices, float(spec.spacing_mm))
    records, outputs = [], []
    path = spray = heights = metrics = None
    for iteration in range(control.iterations + 1):
        started = time.perf_counter()
        with timer.stage(f"iteration {iteration}: path", "isotropic" if iteration == 0 else "Eq. 3.11 interval"):
            if iteration == 0:
                path, _, _ = build_surface_path(spec, surface, gun, standoff)
            else:
                interval, factor = planner.interval_update(interval, heights, target, inside, surface, smoother)
                path, passes, overrun = adapted_surface_path(spec, surface, interval, gun, standoff)
            path, spray, blended = blend_rim(spec, context, path, lambda path: constant_speed_path(
                path, standoff_mm=standoff, speed_mm_s=speed))
        path_seconds = time.perf_counter() - started
        started = time.perf_counter()
        heights, metrics = simulate_coating(path_guns(spray, spec.sample_mm), context, spec.visibility)
        metrics["interior"] = band_metrics(surface, heights, target, evaluated, error_band)
        simulation_seconds = time.perf_counter() - started
        interior = metrics["interior"] or {}
        timer.say(f"  iteration {iteration}: interior rmse {interior.get('rmse_percent', float('nan')):.3f} %, "
                  f"max {interior.get('max_percent', float('nan')):.3f} %; path {path_seconds:.2f} s, "
                  f"simulation {simulation_seconds:.2f} s")
        records.append({"iteration": iteration, "rmse_percent": metrics["rmse_percent"],
                        "max_percent": metrics["max_percent"], "mean_percent": metrics["mean_percent"],
                        "interior": interior, "interval_min_mm": float(interval.min()),
                        "interval_max_mm": float(interval.max()), "path_s": path_seconds,
                        "simulation_s": simulation_seconds, "segments": path.n_segments,
                        "impact_length_mm": path.impact_length, **blended})
        folder = f"{prefix}/iteration_{iteration}"
        outputs += iteration_outputs(folder, context, path, spray, heights, metrics, iteration)
        if iteration == 0 and measured is not None:
            # the booth sprayed this path: the measurement, not the simulation, drives the first update
            heights = measured
            measured_metrics = coating_metrics(measured, target, surface.vertex_areas)
            measured_metrics["interior"] = band_metrics(surface, measured, target, evaluated, error_band)
            records[-1]["measured"] = measured_metrics
            timer.say(f"  iteration 0 measured ({control.measured}): rmse {measured_metrics['rmse_percent']:.3f} %, "
                      f"max {measured_metrics['max_percent']:.3f} %")
    if context.scene.output.csv:
        rows = [[r["iteration"], r["rmse_percent"], r["max_percent"], r["mean_percent"],
                 r["interior"].get("rmse_percent", np.nan), r["interior"].get("max_percent", np.nan),
                 r["interior"].get("mean_percent", np.nan), r["interval_min_mm"], r["interval_max_mm"], r["path_s"],
                 r["simulation_s"], 1.0 if (r["iteration"] == 0 and measured is not None) else 0.0]
                for r in records]
        outputs.append(Table(f"{prefix}/iterations.csv", ITERATIONS_CSV_HEADER,
                             np.asarray(rows, dtype=np.float64)))
    if "convergence" in context.scene.output.images:
        outputs.append(convergence_image(f"{prefix}/convergence.png", context, records))
    facts = {"pattern": spec.pattern, "method": spec.method, "edge_passes": passes, "overrun_mm": overrun,
             "speed_mm_s": speed, "update_band_mm": band, "smoothing_radius_mm": control.smoothing_radius_mm,
             "measured": control.measured, "rim_blend": rim_blend_choice(spec)[1], "iterations": records}
    return path, spray, heights, metrics, facts, outputs


def band_metrics(surface, heights: np.ndarray, target: np.ndarray, inside: np.ndarray, band_mm: float) -> dict:
    """The coating metrics over the vertices inside (n,) bool, as spray_path's interior_metrics reports them
    ({} when none)."""
    if band_mm <= 0 or not inside.any() or inside.all():
        return {}
    result = coating_metrics(heights[inside], target[inside], surface.vertex_areas[inside])
    result.update({"band_mm": float(band_mm), "n_vertices": int(inside.sum())})
    return result


def iteration_outputs(folder: str, context: TaskContext, path, spray, heights, metrics, iteration: int) -> list:
    """path.csv and coating.csv of one iteration, its error map and path picture where asked for."""
    from .spray_path import impact_polylines, path_table  # the task module imports this one

    outputs = []
    if context.scene.output.csv:
        outputs += [path_table(f"{folder}/path.csv", spray, path),
                    coating_table(f"{folder}/coating.csv", context, context.target, heights)]
    images = context.scene.output.images
    errors = relative_error_percent(heights, context.target)
    interior = metrics.get("interior") or {}
    inner = (f"; inside: rmse {interior['rmse_percent']:.3f} %  max {interior['max_percent']:.3f} %"
             if interior else "")
    if "coating_error" in images:
        outputs.append(error_image(f"{folder}/coating_error.png", context, errors,
                                   title=f"{context.scene.name}: iteration {iteration}  rmse "
                                         f"{metrics['rmse_percent']:.3f} %  max {metrics['max_percent']:.3f} %{inner}"))
    if "path" in images:
        outputs.append(error_image(f"{folder}/path.png", context, errors,
                                   title=f"{context.scene.name}: iteration {iteration} path over the coating error",
                                   polylines=impact_polylines(path), polyline_label="path (spraying segments)"))
    return outputs


def convergence_image(name: str, context: TaskContext, records: list[dict]) -> Image:
    """rmse and max per iteration, whole part and inside the band (log scale)."""
    def draw(out):
        from ..render.plots import plot_xy

        steps = np.array([r["iteration"] for r in records], dtype=np.float64)
        series = {"rmse, whole part": (steps, [r["rmse_percent"] for r in records]),
                  "max, whole part": (steps, [r["max_percent"] for r in records])}
        if all(r["interior"] for r in records):
            series["rmse, inside the band"] = (steps, [r["interior"]["rmse_percent"] for r in records])
            series["max, inside the band"] = (steps, [r["interior"]["max_percent"] for r in records])
        return plot_xy(out, series, title=f"{context.scene.name}: Eq. 3.11 iterations",
                       xlabel="iteration (0: constant path)", ylabel="coating error [% of mean target]", logy=True)

    return Image(name, draw)
