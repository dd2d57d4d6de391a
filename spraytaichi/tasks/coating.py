"""What the coating tasks share (simulate, cover, spray_path): the simulated coating of a gun set at the
mesh vertices with its metrics, the coating table, and the coating error and height maps."""

from __future__ import annotations

import numpy as np

from ..deposition.coating import GunSet, coating_heights, influence_pairs, pair_fluxes, sample_points_at_vertices
from ..deposition.metrics import coating_metrics, relative_error_percent
from ..errors import MeshError
from ..render.legend import error_summary
from .context import Image, Table, TaskContext

COATING_CSV_HEADER = "x_mm,y_mm,z_mm,target_mm,coating_mm,error_percent,area_mm2"


def simulate_coating(guns: GunSet, context: TaskContext, visibility: bool = True) -> tuple[np.ndarray, dict]:
    """Coating heights (n_vertices,) mm at the mesh vertices from the guns, and the metrics of a
    simulate report (errors relative to the mean target, volumes, transfer efficiency, pair counts)."""
    surface, gun, timer = context.surface, context.gun, context.timer
    samples = sample_points_at_vertices(surface)
    with timer.stage("visibility", f"{len(guns):,} guns x {len(samples):,} samples"):
        pairs = influence_pairs(context.bvh, gun, guns, samples, visibility=visibility)
    timer.say(f"  {pairs.n_cone_pairs:,} pairs in the cones, {pairs.n_blocked:,} blocked")
    with timer.stage("deposition", f"{len(pairs):,} pairs"):
        heights = coating_heights(gun, guns, samples, pairs)
    if not np.isfinite(heights).all():
        raise MeshError("the simulated coating has non-finite values "
                        "(check for duplicate sample points or guns on the surface)")
    metrics = coating_metrics(heights, context.target, samples.areas)
    sprayed = gun.flow * guns.total_time
    metrics.update({
        "sprayed_volume_mm3": sprayed,
        "transfer_efficiency": metrics["deposited_volume_mm3"] / sprayed if sprayed > 0 else 0.0,
        "n_guns": len(guns), "n_samples": len(samples), "n_cone_pairs": pairs.n_cone_pairs,
        "n_visible_pairs": len(pairs), "spray_time_s": guns.total_time,
    })
    timer.say(f"  rmse {metrics['rmse_percent']:.3f} %, max {metrics['max_percent']:.3f} %, "
              f"mean |error| {metrics['mean_percent']:.3f} % of the mean target {metrics['target_mean_mm']:.4g} mm")
    return heights, metrics


def deposited_heights(guns: GunSet, context: TaskContext, visibility: bool = True) -> np.ndarray:
    """The coating (n_vertices,) mm of the guns, as simulate_coating computes it, without its metrics."""
    samples = sample_points_at_vertices(context.surface)
    pairs = influence_pairs(context.bvh, context.gun, guns, samples, visibility=visibility)
    return coating_heights(context.gun, guns, samples, pairs)


def pair_heights(guns: GunSet, context: TaskContext, visibility: bool = True):
    """The (vertex, gun) pairs of the guns that deposit and what each deposits, as simulate_coating
    sums them: pair vertex (P,), pair gun (P,), height (P,) mm."""
    samples = sample_points_at_vertices(context.surface)
    pairs = influence_pairs(context.bvh, context.gun, guns, samples, visibility=visibility)
    heights = context.gun.flow * pair_fluxes(context.gun, guns, samples, pairs) * guns.times[pairs.gun]
    return pairs.sample, pairs.gun, heights


def coating_table(name: str, context: TaskContext, target: np.ndarray, heights: np.ndarray) -> Table:
    """The per-vertex coating table: position, target, coating, error relative to the mean target, area."""
    surface = context.surface
    rows = np.column_stack([surface.vertices, target, heights, relative_error_percent(heights, target),
                            surface.vertex_areas])
    return Table(name, COATING_CSV_HEADER, rows)


def field_image(name: str, context: TaskContext, values: np.ndarray, **style) -> Image:
    """A vertex field drawn on the workpiece at the scene's image size (style: render_vertex_field's
    keywords: title, colorbar_label, subtitle, cmap, symmetric, points, polylines, ...)."""
    surface, output = context.surface, context.scene.output

    def draw(path):
        from ..render.images import render_vertex_field

        return render_vertex_field(surface.vertices, surface.faces, values, path, width_px=output.width_px,
                                   height_px=output.height_px, **style)

    return Image(name, draw)


def error_image(name: str, context: TaskContext, errors: np.ndarray, **style) -> Image:
    """A coating-error field errors (n_vertices,) % drawn on the workpiece: diverging colours centred at 0,
    the colour bar in % of the mean target, and a subtitle whose "mean |error|" is the terminal's "mean"
    (style: title, points, polylines, ... as in field_image)."""
    return field_image(name, context, errors, colorbar_label="coating error, relative to mean target [%]",
                       subtitle=error_summary(errors), cmap="RdBu_r", symmetric=True, **style)


def coating_map_images(context: TaskContext, prefix: str, heights: np.ndarray, target: np.ndarray, metrics: dict,
                       label: str = "") -> list[Image]:
    """The error map and the height map of a simulated coating, where the scene's output asks for them."""
    images = context.scene.output.images
    lead = f"{context.scene.name}: {label + ' ' if label else ''}"
    wanted = []
    if "coating_error" in images:
        wanted.append(error_image(f"{prefix}/coating_error.png", context, relative_error_percent(heights, target),
                                  title=f"{lead}coating error  rmse {metrics['rmse_percent']:.3f} %  "
                                        f"max {metrics['max_percent']:.3f} %"))
    if "coating_height" in images:
        wanted.append(field_image(f"{prefix}/coating_height.png", context, heights,
                                  title=f"{lead}coating height (target mean {metrics['target_mean_mm']:.4g} mm)",
                                  colorbar_label="coating height [mm]", cmap="viridis", symmetric=False))
    return wanted
