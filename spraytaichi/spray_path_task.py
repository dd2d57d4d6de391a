"""The scene task `spray_path`: an isoline path on the part, gun poses and speeds, and its simulated coating.

Wiring only (the scene runner's part): the planners are spraytaichi.paths.patterns (the surface path)
and spraytaichi.paths.spray_path (gun poses, speeds, dense gun sampling); the coating comes from the
same deposition kernels as the `simulate` task. Writes path.csv, coating.csv and the images.
"""

from __future__ import annotations

import math

import numpy as np

from .deposition.metrics import relative_error_percent
from .errors import GeodesicError, PathError, SceneError
from .paths import patterns
from .paths.spray_path import (
    add_overruns,
    constant_speed_path,
    cover_at_vertices,
    path_guns,
    speed_for_height,
    velocity_adapted_path,
)

PATH_CSV_HEADER = ("gun_x_mm,gun_y_mm,gun_z_mm,dir_x,dir_y,dir_z,speed_mm_s,time_s,spray_time_s,impact_to_next,segment,"
                   "surface_x_mm,surface_y_mm,surface_z_mm,on_surface,distance_mm,interval_mm,time_density_s_mm2")


def build_surface_path(task, surface, gun, standoff_mm: float):
    """The ordered surface path of a spray_path task (isolines, edge passes, overruns)."""
    passes = task.edge_passes
    if passes == "auto":
        passes = int(math.ceil(gun.footprint_radius(standoff_mm) / task.spacing_mm))
    seed = task.seed if isinstance(task.seed, str) else task.seed.model_dump()
    if task.pattern == "direction_parallel":
        path = patterns.direction_parallel(surface, seed, task.spacing_mm, first_offset=task.first_offset,
                                           edge_passes=passes, smoothing_radius_mm=task.smoothing_radius_mm)
    else:
        path = patterns.contour_parallel(surface, task.spacing_mm, spiral=task.spiral, first_offset=task.first_offset,
                                         edge_passes=passes, smoothing_radius_mm=task.smoothing_radius_mm)
    overrun = task.overrun_mm if task.overrun_mm is not None else gun.footprint_radius(standoff_mm)
    return add_overruns(path, overrun, surface), passes, overrun


def run_spray_path(task, index: int, scene, surface, bvh, gun, target: np.ndarray, folder, timer, cover=None) -> dict:
    """Plan, simulate and write one spray_path task; `cover` is the CoverResult of the last cover task."""
    from .runner import simulate_coating

    prefix = f"{index + 1:02d}_spray_path"
    stage_start = timer.snapshot()
    if task.method == "velocity" and cover is None:
        raise SceneError(f"tasks.{index}.spray_path: method 'velocity' takes gun poses and spray time densities from "
                         "a cover; put a 'cover' task before this one (or use method 'constant')")
    standoff = task.standoff_mm if task.method == "constant" else float(np.mean(cover.distance))
    try:
        with timer.stage("path", f"{task.pattern}, spacing {task.spacing_mm:g} mm"):
            path, passes, overrun = build_surface_path(task, surface, gun, standoff)
        timer.say(f"  {path.n_segments} segments, {len(path):,} points, impact {path.impact_length:,.0f} mm, "
                  f"non-impact {path.travel_length:,.0f} mm")
        if task.method == "constant":
            speed = task.speed_mm_s or speed_for_height(gun, float(np.mean(target)), task.spacing_mm)
            spray = constant_speed_path(path, standoff_mm=task.standoff_mm, speed_mm_s=speed)
        else:
            spray = velocity_adapted_path(path, surface.faces, cover_at_vertices(cover, surface.vertices), cover)
        guns = path_guns(spray, task.sample_mm)
    except (PathError, GeodesicError) as error:
        raise SceneError(f"tasks.{index}.spray_path: {error}") from None
    heights, metrics = simulate_coating(guns, surface, bvh, gun, target, timer, task.visibility)
    band = task.error_band_mm if task.error_band_mm is not None else gun.footprint_radius(standoff)
    metrics["interior"] = interior_metrics(surface, heights, target, band)
    if metrics["interior"]:
        timer.say(f"  at least {band:.3g} mm from the boundary: rmse {metrics['interior']['rmse_percent']:.3f} %, "
                  f"max {metrics['interior']['max_percent']:.3f} %")
    facts = {"pattern": task.pattern, "method": task.method, "edge_passes": passes, "overrun_mm": overrun,
             "simulated_gun_samples": len(guns), **spray.summary()}
    files = []
    if scene.output.csv:
        files += write_path_tables(folder, prefix, surface, spray, path, heights, target)
    if scene.output.images:
        with timer.stage("images", ", ".join(scene.output.images)):
            files += render_path_images(scene, surface, path, heights, target, metrics, folder, prefix, task)
    timings = timer.since(stage_start)
    return {"kind": "spray_path", "path": facts, "metrics": metrics, "timings_s": timings, "files": files}


def interior_metrics(surface, heights: np.ndarray, target: np.ndarray, band_mm: float) -> dict:
    """Coating metrics over the vertices at least band_mm (geodesic) from the boundary, as in the thesis's
    evaluation of spray paths (Fig. 3.14-3.16, a boundary band of about the footprint radius left out);
    {} when the surface has no boundary or no vertex is that far inside."""
    from .deposition.metrics import coating_metrics

    loops = surface.boundary_loops
    if not loops or band_mm <= 0:
        return {}
    to_boundary, _ = surface.geodesic_solver.solve([surface.vertices[np.append(loop, loop[0])] for loop in loops])
    inside = to_boundary >= band_mm
    if not inside.any():
        return {}
    result = coating_metrics(heights[inside], target[inside], surface.vertex_areas[inside])
    result.update({"band_mm": float(band_mm), "n_vertices": int(inside.sum())})
    return result


def write_path_tables(folder, prefix: str, surface, spray, path, heights: np.ndarray, target: np.ndarray) -> list[str]:
    name = f"{prefix}/path.csv"
    impact_next = np.concatenate([spray.impact_move, [False]]).astype(float)
    table = np.column_stack([spray.gun_position, spray.gun_direction, spray.speed, spray.time_stamps,
                             spray.point_spray_times, impact_next,
                             spray.segment, spray.points, path.on_surface.astype(float), spray.distance, spray.interval,
                             spray.time_density])
    np.savetxt(folder.file(name), table, delimiter=",", fmt="%.9g", comments="", header=PATH_CSV_HEADER)
    coating = f"{prefix}/coating.csv"
    np.savetxt(folder.file(coating), np.column_stack([surface.vertices, target, heights,
                                                      relative_error_percent(heights, target), surface.vertex_areas]),
               delimiter=",", fmt="%.9g", comments="", header="x_mm,y_mm,z_mm,target_mm,coating_mm,error_percent,area_mm2")
    return [name, coating]


def impact_polylines(path) -> list[np.ndarray]:
    """The impact segments of a path as polylines (k_i, 3), lifted 0.3 mm along the normals so that they
    are drawn over the surface."""
    lifted = path.points + 0.3 * path.normals
    cuts = np.flatnonzero(~path.impact_move) + 1
    return [piece for piece in np.split(lifted, cuts) if len(piece) >= 2]


def render_path_images(scene, surface, path, heights, target, metrics, folder, prefix: str, task) -> list[str]:
    """Error and height maps (as for `simulate`) and the path drawn over the error map."""
    from .render.images import render_vertex_field
    from .runner import render_coating_maps

    label = f"{task.pattern.replace('_', '-')}{' spiral' if task.spiral else ''}, {task.method} path"
    written = render_coating_maps(scene, surface, heights, target, metrics, folder, prefix, label)
    if "path" in scene.output.images:
        name = f"{prefix}/path.png"
        render_vertex_field(surface.vertices, surface.faces, relative_error_percent(heights, target), folder.file(name),
                            title=f"{scene.name}: {label} ({path.n_segments} segment{'s' if path.n_segments != 1 else ''}) over the coating error",
                            colorbar_label="coating error [%]", cmap="RdBu_r", symmetric=True,
                            polylines=impact_polylines(path), width_px=scene.output.width_px,
                            height_px=scene.output.height_px)
        written.append(name)
    return written
