"""Scene task `cover`: plan a gun configuration cover (thesis chapter 2) for the scene's target.

Hands on the CoverResult (for spray paths by velocity adaptation). Outputs: cover.csv (one gun per row),
coating.csv, convergence.csv, and the maps and the convergence plot named in output.images.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np

from ..cover import CoverError, CoverOptions, CoverWarning, CoverWeights, plan_cover
from ..deposition.metrics import relative_error_percent
from ..errors import SceneError
from .coating import coating_table, error_image, field_image
from .context import Image, Table, TaskContext, TaskResult

if TYPE_CHECKING:  # the spec models live in the scene schema, a layer above
    from ..scene import CoverTask

KIND = "cover"
COVER_CSV_HEADER = ("base_x_mm,base_y_mm,base_z_mm,dir_x,dir_y,dir_z,distance_mm,time_density_s_mm2,spray_time_s,"
                    "gun_x_mm,gun_y_mm,gun_z_mm,area_mm2,beyond_boundary")
CONVERGENCE_KEYS = ["iteration", "cost", "rmse_percent", "max_percent", "mean_percent", "lam", "seconds"]


def cover_options(spec: CoverTask, seed: int) -> CoverOptions:
    """CoverOptions of the planner from a scene's cover task."""
    return CoverOptions(
        spacing_mm=spec.spacing_mm, desired_mm=spec.distance_mm.desired, min_mm=spec.distance_mm.min,
        max_mm=spec.distance_mm.max,
        weights=CoverWeights(spec.weights.error, spec.weights.distance, spec.weights.time, spec.weights.regular),
        samples=spec.samples, sample_spacing_mm=spec.sample_spacing_mm,
        normal_smoothing_mm2=spec.normal_smoothing.tau_mm2, normal_smoothing_steps=spec.normal_smoothing.steps,
        boundary=spec.boundary.mode, boundary_width_mm=spec.boundary.width_mm, visibility=spec.visibility,
        visibility_every=spec.visibility_every, max_iterations=spec.max_iterations, ftol=spec.ftol,
        inner_iterations=spec.inner_iterations, seed=seed)


def volume_metrics(result, context: TaskContext) -> dict:
    """Deposited, target and sprayed volumes (mm^3) of a cover and its transfer efficiency."""
    areas = context.surface.vertex_areas
    sprayed = context.gun.flow * float(np.sum(result.spray_time))
    deposited = float(np.dot(result.vertex_heights, areas))
    return {"deposited_volume_mm3": deposited, "target_volume_mm3": float(np.dot(result.vertex_target, areas)),
            "sprayed_volume_mm3": sprayed, "transfer_efficiency": deposited / sprayed if sprayed > 0 else 0.0}


def run(spec: CoverTask, context: TaskContext) -> TaskResult:
    """Plan the cover; its report, tables and images."""
    prefix, timer = context.prefix(KIND), context.timer
    try:
        options = cover_options(spec, context.seed)
    except CoverError as error:
        raise SceneError(f"tasks.{context.index}.cover: {error}") from None
    with timer.stage("cover", f"guns every {spec.spacing_mm} mm, d in [{spec.distance_mm.min}, {spec.distance_mm.max}] mm"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CoverWarning)
            result = plan_cover(context.surface, context.gun, context.target, options, bvh=context.bvh, log=timer.say)
    for text in result.warnings:
        timer.say(f"  warning: {text}")
    metrics = dict(result.metrics)
    timings = metrics.pop("timings_s")
    metrics.update(volume_metrics(result, context))
    timer.say(f"  rmse {metrics['rmse_percent']:.4f} % (from {metrics['initial_rmse_percent']:.3f} %), "
              f"max {metrics['max_percent']:.4f} % (from {metrics['initial_max_percent']:.3f} %), "
              f"{metrics['iterations']} iterations, {metrics['n_guns']:,} guns, {metrics['n_samples']:,} samples")
    outputs = []
    if context.scene.output.csv:
        outputs += cover_tables(prefix, context, result)
    if context.scene.output.images:
        outputs += cover_images(prefix, context, result)
    report = {"kind": KIND, "options": spec.model_dump(mode="json"), "metrics": metrics, "warnings": result.warnings,
              "timings_s": timings, "history": result.history}
    return TaskResult(report, handed_on=result, outputs=outputs)


def cover_tables(prefix: str, context: TaskContext, result) -> list[Table]:
    """cover.csv (one gun per row), coating.csv and convergence.csv of a cover."""
    guns = np.column_stack([result.base, -result.axis, result.distance, result.time_density, result.spray_time,
                            result.position, result.area, result.beyond_boundary.astype(float)])
    history = np.array([[entry[key] for key in CONVERGENCE_KEYS] for entry in result.history])
    return [Table(f"{prefix}/cover.csv", COVER_CSV_HEADER, guns),
            coating_table(f"{prefix}/coating.csv", context, result.vertex_target, result.vertex_heights),
            Table(f"{prefix}/convergence.csv", ",".join(CONVERGENCE_KEYS), history)]


def cover_images(prefix: str, context: TaskContext, result) -> list[Image]:
    """Error, height, distance and spray-time maps and the convergence plot named in output.images."""
    scene, surface = context.scene, context.surface
    metrics, images = result.metrics, scene.output.images
    wanted = []
    if "convergence" in images:
        def draw_convergence(path):
            from ..render.plots import plot_convergence

            return plot_convergence(result.history, path, title=f"{scene.name}: cover optimisation")

        wanted.append(Image(f"{prefix}/convergence.png", draw_convergence))
    if "coating_error" in images:
        wanted.append(error_image(f"{prefix}/coating_error.png", context,
                                  relative_error_percent(result.vertex_heights, result.vertex_target),
                                  title=f"{scene.name}: cover coating error  rmse {metrics['rmse_percent']:.4f} %  "
                                        f"max {metrics['max_percent']:.4f} %"))
    if "coating_height" in images:
        wanted.append(field_image(f"{prefix}/coating_height.png", context, result.vertex_heights,
                                  title=f"{scene.name}: cover coating height", colorbar_label="coating height [mm]",
                                  cmap="viridis", symmetric=False))
    gun_maps = (  # image name, per-gun values, title, unit label, colour map
        ("cover_distance", result.distance, "gun distance", "gun distance [mm]", "viridis"),
        ("cover_time_density", result.time_density, "spray time density", "spray time density [s/mm²]", "magma"),
    )
    if any(key in images for key, *_ in gun_maps):
        from scipy.spatial import cKDTree

        nearest = cKDTree(result.base).query(surface.vertices)[1]
        on_part = ~result.beyond_boundary
        for key, values, label, unit, cmap in gun_maps:
            if key in images:
                wanted.append(field_image(f"{prefix}/{key}.png", context, values[nearest],
                                          title=f"{scene.name}: {label} (surface: nearest gun; spheres: guns)",
                                          colorbar_label=unit, cmap=cmap, symmetric=False,
                                          points=result.position[on_part], point_values=values[on_part],
                                          point_name="gun", shared_colorbar=True))
    return wanted
