"""Scene task `spray_path`: an isoline path on the part, gun poses and speeds, and its simulated coating.

Wiring only: the planners are spraytaichi.paths.patterns (the surface path) and spraytaichi.paths.spray_path
(gun poses, speeds, dense gun sampling); the coating comes from the same deposition kernels as the
`simulate` task. Method `velocity` takes its gun poses and spray time densities from the latest `cover`
task, and with `speed_corrections` rescales its speeds by its own simulated coating and simulates again;
methods `interval` and `error_controlled` (path interval adaptation, Sec. 3.6.1-3.6.2) are wired in
spraytaichi.tasks.spray_interval. Hands on the SprayPath. Outputs: path.csv, coating.csv and the
images named in output.images.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

from ..deposition.coating import GunSet
from ..deposition.metrics import coating_metrics, relative_error_percent
from ..errors import GeodesicError, PathError, SceneError, ThicknessTableError
from ..paths import patterns, rim_blend
from ..paths.spray_path import (
    add_overruns,
    coating_speed_factors,
    constant_speed_path,
    cover_guns_for_path,
    gun_samples,
    path_guns,
    rescale_speeds,
    speed_for_height,
    velocity_adapted_path,
)
from .coating import coating_map_images, coating_table, deposited_heights, error_image, pair_heights, simulate_coating
from .context import Table, TaskContext, TaskResult

if TYPE_CHECKING:  # the spec models live in the scene schema, a layer above
    from ..scene import SprayPathTask

KIND = "spray_path"
PATH_CSV_HEADER = ("gun_x_mm,gun_y_mm,gun_z_mm,dir_x,dir_y,dir_z,speed_mm_s,time_s,spray_time_s,impact_to_next,segment,"
                   "surface_x_mm,surface_y_mm,surface_z_mm,on_surface,distance_mm,interval_mm,time_density_s_mm2")


def build_surface_path(spec: SprayPathTask, surface, gun, standoff_mm: float, distances=None):
    """The ordered surface path of a spray_path task (isolines, edge passes, overruns), the number of
    edge passes and the overrun length (mm). distances (n,): the field a contour_parallel path follows
    instead of the boundary distance (an optimised depth, `seed_curve: from_optimisation`)."""
    passes = spec.edge_passes
    if passes == "auto":
        passes = int(math.ceil(gun.footprint_radius(standoff_mm) / spec.spacing_mm))
    seed = spec.seed_curve if isinstance(spec.seed_curve, str) else spec.seed_curve.model_dump()
    if spec.pattern == "direction_parallel":
        path = patterns.direction_parallel(surface, seed, spec.spacing_mm, first_offset=spec.first_offset,
                                           edge_passes=passes, smoothing_radius_mm=spec.smoothing_radius_mm)
    else:
        path = patterns.contour_parallel(surface, spec.spacing_mm, spiral=spec.spiral, first_offset=spec.first_offset,
                                         edge_passes=passes, smoothing_radius_mm=spec.smoothing_radius_mm,
                                         distances=distances)
    overrun = spec.overrun_mm if spec.overrun_mm is not None else gun.footprint_radius(standoff_mm)
    return add_overruns(path, overrun, surface), passes, overrun


def plan_spray(spec: SprayPathTask, context: TaskContext, cover, distances=None):
    """The surface path and the spray path (gun poses, speeds) of the task, and facts for the report
    (distances: see build_surface_path)."""
    if spec.method == "interval":
        from .spray_interval import interval_plan

        return interval_plan(spec, context, cover)
    timer, surface, gun = context.timer, context.surface, context.gun
    standoff = spec.standoff_mm if spec.method == "constant" else float(np.mean(cover.distance))
    with timer.stage("path", f"{spec.pattern}, spacing {spec.spacing_mm:g} mm"):
        path, passes, overrun = build_surface_path(spec, surface, gun, standoff, distances)
    timer.say(f"  {path.n_segments} segments, {len(path):,} points, impact {path.impact_length:,.0f} mm, "
              f"non-impact {path.travel_length:,.0f} mm")
    if spec.method == "constant":
        speed = spec.speed_mm_s or speed_for_height(gun, float(np.mean(context.target)), spec.spacing_mm)

        def make_spray(path):
            return constant_speed_path(path, standoff_mm=spec.standoff_mm, speed_mm_s=speed)
    else:
        vertex_guns = cover_guns_for_path(cover, gun, surface)

        def make_spray(path):
            return velocity_adapted_path(path, surface, vertex_guns, cover)
    path, spray, blended = blend_rim(spec, context, path, make_spray)
    facts = {"pattern": spec.pattern, "method": spec.method, "edge_passes": passes, "overrun_mm": overrun, **blended}
    return path, spray, standoff, facts


def rim_blend_choice(spec: SprayPathTask) -> tuple[bool, str]:
    """Whether the rim blend runs for the task, and how that was chosen: "on" / "off" where spec.rim_blend
    is true / false; for "auto", "auto: on" for every method without a speed_field (velocity,
    error_controlled, interval with or without speed limits, constant: the blend sets the speeds of the
    overruns and edge passes beside the part only, so a constant or one-speed interval path keeps its one
    speed over the part), "auto: off" with a speed_field (the blend beside the robot's limits makes the held
    coating worse)."""
    if spec.rim_blend != "auto":
        return bool(spec.rim_blend), "on" if spec.rim_blend else "off"
    on = spec.speed_field is None
    return on, "auto: on" if on else "auto: off"


def blend_rim(spec: SprayPathTask, context: TaskContext, path, make_spray, speed_range=None, point_limit=None):
    """Where rim_blend_choice(spec) runs the blend: the path with the spray weights of its overruns and edge
    passes chosen by the coverage the part gets (paths.rim_blend), its spray path (make_spray(path) ->
    SprayPath) and facts; otherwise the path, make_spray(path) and {"rim_blend": "off" or "auto: off"}.
    Each weight keeps the gun speed beside the part in speed_range (low, high) mm/s: the path's speed
    limits; None: the range (v_min, v_max) of its own speeds on the part widened to (v_min / f, f v_max),
    f = spec.rim_blend_speed_factor (the speeds at full spray: times the spray weight, which is
    below 1 on a spiral's closing loop only); point_limit (path, spray) -> (k,) mm/s: a further upper bound at
    each point (the robot's limit along the path). The facts give the gun speeds beside the part and over
    it (rim_blend_speed_on_part_mm_s: [min, max], what the path runs on the part, untouched by the blend)."""
    on, choice = rim_blend_choice(spec)
    if not on:
        context.say(f"  rim blend: {choice}")
        return path, make_spray(path), {"rim_blend": choice}
    path, piece = rim_blend.separate_pieces(path, rim_blend.off_part_pieces(path, spec.spacing_mm))
    spray = make_spray(path)
    if not (piece >= 0).any():  # nothing beside the part (a closed part, a path without passes or overruns)
        context.say(f"  rim blend: {choice}, nothing beside the part")
        return path, spray, {"rim_blend": choice, "rim_blend_pieces": 0, "rim_blend_off": 0}
    if speed_range is None:
        # at full spray: the closing loop of a spiral speeds up by 1 / spray weight (to 2x, CLOSING_WEIGHT_MIN)
        # to lay less, and widening that speed again would run the gun beside the part at 4x the path's speed
        slowest, fastest = rim_blend.on_part_speed_range(path, spray.speed * path.spray_weight)
        speed_range = (slowest / spec.rim_blend_speed_factor, fastest * spec.rim_blend_speed_factor)
    low, high = speed_range
    if point_limit is not None:
        high = np.maximum(np.minimum(high, point_limit(path, spray)), low)  # below low: the range's low wins
    lower, upper = rim_blend.speed_weight_bounds(piece, spray.speed, low, high)
    guns = path_guns(spray, spec.sample_mm)
    gun_row, _ = gun_samples(spray, spec.sample_mm)
    gun_piece = rim_blend.gun_pieces(piece, gun_row)
    # the guns on the part deposit once; only those beside it need their pairs one by one
    on, beside = (GunSet(guns.positions[rows], guns.directions[rows], guns.times[rows], normalise_directions=False)
                  for rows in (gun_piece < 0, gun_piece >= 0))
    fixed = deposited_heights(on, context, spec.visibility) if len(on) else np.zeros(context.surface.n_vertices)
    pair_vertex, pair_gun, heights = pair_heights(beside, context, spec.visibility)
    blend = rim_blend.blend_weights(piece, pair_vertex, gun_piece[gun_piece >= 0][pair_gun], heights, fixed,
                                    context.target, context.surface.vertex_areas, lower, upper)
    blended = rim_blend.apply_blend(path, blend)
    used = blend.weight[blend.weight > 0]
    blended_spray = make_spray(blended)
    beside = ~blended.on_surface & (np.r_[blended.impact_move, False] | np.r_[False, blended.impact_move])
    speeds = blended_spray.speed[beside]
    on_part = rim_blend.on_part_speed_range(blended, blended_spray.speed)  # as before the blend
    facts = {"rim_blend": choice, "rim_blend_pieces": blend.n_pieces, "rim_blend_off": blend.n_off,
             "rim_blend_weight_min": float(used.min()) if len(used) else 0.0,
             "rim_blend_weight_max": float(used.max()) if len(used) else 0.0,
             "rim_blend_speed_range_mm_s": [float(speed_range[0]), float(speed_range[1])],
             "rim_blend_speed_beside_min_mm_s": float(speeds.min()) if len(speeds) else 0.0,
             "rim_blend_speed_beside_max_mm_s": float(speeds.max()) if len(speeds) else 0.0,
             "rim_blend_speed_on_part_mm_s": [on_part[0], on_part[1]]}
    context.say(f"  rim blend ({choice}): {blend.n_pieces} pieces beside the part, {blend.n_off} switched off, weights "
                f"{facts['rim_blend_weight_min']:.2f}..{facts['rim_blend_weight_max']:.2f}, speeds beside the part "
                f"{facts['rim_blend_speed_beside_min_mm_s']:.0f}..{facts['rim_blend_speed_beside_max_mm_s']:.0f} mm/s "
                f"(range {speed_range[0]:.0f}..{speed_range[1]:.0f}), over the part {on_part[0]:.0f}..{on_part[1]:.0f} mm/s")
    return blended, blended_spray, facts


def run(spec: SprayPathTask, context: TaskContext) -> TaskResult:
    """Plan the path, simulate its coating; the report, tables and images."""
    from .isoline_optimisation import optimised_distances, resolve_optimised_seed

    distances = optimised_distances(spec, context)  # a contour-mode optimisation's depth, or None
    spec = resolve_optimised_seed(spec, context, KIND)  # seed_curve: from_optimisation
    prefix = context.prefix(KIND)
    cover_result = context.results.get("cover")
    cover = cover_result.handed_on if cover_result is not None else None
    if spec.method in ("velocity", "interval") and cover is None:
        raise SceneError(f"tasks.{context.index}.spray_path: method '{spec.method}' takes gun poses and spray time "
                         "densities from a cover; put a 'cover' task before this one (or use method 'constant')")
    if spec.method == "error_controlled":
        return run_error_controlled(spec, context, prefix)
    try:
        path, spray, standoff, facts = plan_spray(spec, context, cover, distances)
        if distances is not None:
            facts["distance_field"] = "the contour-parallel depth of the isoline_optimisation task"
        guns = path_guns(spray, spec.sample_mm)
    except (PathError, GeodesicError) as error:
        raise SceneError(f"tasks.{context.index}.spray_path: {error}") from None
    heights, metrics = simulate_coating(guns, context, spec.visibility)
    band = spec.error_band_mm if spec.error_band_mm is not None else context.gun.footprint_radius(standoff)
    metrics["interior"] = interior_metrics(context.surface, heights, context.target, band)
    if metrics["interior"]:
        context.say(f"  at least {band:.3g} mm from the boundary: rmse {metrics['interior']['rmse_percent']:.3f} %, "
                    f"max {metrics['interior']['max_percent']:.3f} %")
    if spec.method == "velocity" and spec.speed_corrections:
        spray, guns, heights, metrics = correct_speeds(spec, context, spray, heights, metrics, band)
    held = facts.pop("held_spray", None)  # the interval method's path as the robot holds it
    if held is not None:
        from .speed_field import held_metrics

        metrics["held"] = held_metrics(spec, context, spray, held, heights, band)
    extra = facts.pop("outputs", [])  # the interval method's speed_limits.csv
    facts.update({"simulated_gun_samples": len(guns), **spray.summary()})
    outputs = extra + path_outputs(spec, context, prefix, path, spray, heights, metrics)
    return TaskResult({"kind": KIND, "path": facts, "metrics": metrics}, handed_on=spray, outputs=outputs)


def correct_speeds(spec: SprayPathTask, context: TaskContext, spray, heights: np.ndarray, metrics: dict,
                   band_mm: float):
    """spec.speed_corrections rounds of: the speeds times paths.spray_path.coating_speed_factors of the
    simulated coating read over the vertices at least band_mm from the boundary (all of them on a closed
    part), then the coating simulated again. Returns the last round's spray path, its guns,
    heights (n,) and metrics; metrics["speed_corrections"] lists every round's (round 0: as planned)."""
    surface = context.surface
    rounds = [correction_round(0, metrics, spray, None)]
    # the coating is read over the vertices at least band_mm inside only: near the boundary a footprint also
    # reads the rim's own deficit (guns there spray half beside the part, the rim blend's business), and
    # correcting it moves coating a footprint radius inward (bowl chord, read over the whole part: inside
    # 0.055 / 0.349 % -> 0.098 / 0.662 % in one round; read inside: -> 0.038 / 0.217 %)
    read = interior_mask(surface, band_mm)
    weight = surface.vertex_areas * read if read is not None else surface.vertex_areas
    for number in range(1, spec.speed_corrections + 1):
        start = time.process_time()
        with context.timer.stage("speed correction", f"round {number} of {spec.speed_corrections}"):
            factor = coating_speed_factors(spray, context.gun, surface.vertices, surface.vertex_normals,
                                           weight, heights, context.target)
        spray = rescale_speeds(spray, factor)
        guns = path_guns(spray, spec.sample_mm)
        heights, metrics = simulate_coating(guns, context, spec.visibility)
        metrics["interior"] = interior_metrics(surface, heights, context.target, band_mm)
        rounds.append({**correction_round(number, metrics, spray, factor), "cpu_s": time.process_time() - start})
        inside = metrics["interior"]
        context.say(f"  speed correction {number}/{spec.speed_corrections}: speed factors "
                    f"{factor.min():.4f}..{factor.max():.4f}; whole rmse {metrics['rmse_percent']:.3f} %, max "
                    f"{metrics['max_percent']:.3f} %" + (f"; inside rmse {inside['rmse_percent']:.3f} %, max "
                                                         f"{inside['max_percent']:.3f} %" if inside else ""))
    metrics["speed_corrections"] = rounds
    return spray, guns, heights, metrics


def correction_round(number: int, metrics: dict, spray, factor) -> dict:
    """One row of the report's speed_corrections: the round, its whole and inside rmse / max (%), the
    path's speed range (mm/s) and the factors applied in that round (None for round 0); correct_speeds adds
    each round's CPU time (cpu_s: factors, simulation and metrics, this process)."""
    inside = metrics.get("interior") or {}
    row = {"round": number, "rmse_percent": metrics["rmse_percent"], "max_percent": metrics["max_percent"],
           "interior_rmse_percent": inside.get("rmse_percent"), "interior_max_percent": inside.get("max_percent"),
           "speed_min_mm_s": float(spray.speed.min()), "speed_max_mm_s": float(spray.speed.max())}
    if factor is not None:
        row.update({"factor_min": float(factor.min()), "factor_max": float(factor.max())})
    return row


def run_error_controlled(spec: SprayPathTask, context: TaskContext, prefix: str) -> TaskResult:
    """Method error_controlled (Sec. 3.6.2): the iterations, then the last one's outputs as for one path."""
    from .spray_interval import error_controlled_run

    try:
        path, spray, heights, metrics, facts, outputs = error_controlled_run(spec, context, prefix)
    except (PathError, GeodesicError, ThicknessTableError) as error:
        raise SceneError(f"tasks.{context.index}.spray_path: {error}") from None
    facts.update(spray.summary())
    outputs += path_outputs(spec, context, prefix, path, spray, heights, metrics)
    return TaskResult({"kind": KIND, "path": facts, "metrics": metrics}, handed_on=spray, outputs=outputs)


def path_outputs(spec: SprayPathTask, context: TaskContext, prefix: str, path, spray, heights, metrics) -> list:
    """path.csv, coating.csv and the images named in output.images of a simulated path."""
    outputs = []
    if context.scene.output.csv:
        outputs += [path_table(f"{prefix}/path.csv", spray, path),
                    coating_table(f"{prefix}/coating.csv", context, context.target, heights)]
    if context.scene.output.images:
        label = f"{spec.pattern.replace('_', '-')}{' spiral' if spec.spiral else ''}, {spec.method} path"
        outputs += coating_map_images(context, prefix, heights, context.target, metrics, label)
        if "path" in context.scene.output.images:
            segments = f"{path.n_segments} segment{'s' if path.n_segments != 1 else ''}"
            outputs.append(error_image(f"{prefix}/path.png", context, relative_error_percent(heights, context.target),
                                       title=f"{context.scene.name}: {label} ({segments}) over the coating error",
                                       polylines=impact_polylines(path), polyline_label="path (spraying segments)"))
    return outputs


def interior_metrics(surface, heights: np.ndarray, target: np.ndarray, band_mm: float) -> dict:
    """Coating metrics over the vertices at least band_mm (geodesic) from the boundary, as in the thesis's
    evaluation of spray paths (Fig. 3.14-3.16, a boundary band of about the footprint radius left out);
    {} when the surface has no boundary or no vertex is that far inside."""
    inside = interior_mask(surface, band_mm)
    if inside is None or not inside.any():
        return {}
    result = coating_metrics(heights[inside], target[inside], surface.vertex_areas[inside])
    result.update({"band_mm": float(band_mm), "n_vertices": int(inside.sum())})
    return result


def interior_mask(surface, band_mm: float) -> np.ndarray | None:
    """(n,) bool: the vertices at least band_mm (geodesic) from the boundary; None when the surface has no
    boundary or band_mm <= 0."""
    loops = surface.boundary_loops
    if not loops or band_mm <= 0:
        return None
    boundary = [surface.vertices[np.append(loop, loop[0])] for loop in loops]
    to_boundary, _ = surface.geodesic_solver.solve(boundary)
    return to_boundary >= band_mm


def path_table(name: str, spray, path) -> Table:
    """path.csv: one row per path point (gun pose, speed, time, spray time, surface point, interval)."""
    impact_next = np.concatenate([spray.impact_move, [False]]).astype(float)
    rows = np.column_stack([spray.gun_position, spray.gun_direction, spray.speed, spray.time_stamps,
                            spray.point_spray_times, impact_next, spray.segment, spray.points,
                            path.on_surface.astype(float), spray.distance, spray.interval, spray.time_density])
    return Table(name, PATH_CSV_HEADER, rows)


def impact_polylines(path) -> list[np.ndarray]:
    """The impact segments of a path as polylines (k_i, 3), lifted 0.3 mm along the normals so that they
    are drawn over the surface."""
    lifted = path.points + 0.3 * path.normals
    cuts = np.flatnonzero(~path.impact_move) + 1
    return [piece for piece in np.split(lifted, cuts) if len(piece) >= 2]
