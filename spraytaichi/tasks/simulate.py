"""Scene task `simulate`: the coating of given guns (a raster, or a guns CSV) at the mesh vertices.

Outputs: coating.csv, guns.csv, and the error map, height map and guns picture named in output.images.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..deposition.coating import GunSet
from ..deposition.metrics import relative_error_percent
from ..io.guns_csv import gun_table, read_guns_csv
from ..paths.raster import raster_guns
from .coating import coating_map_images, coating_table, error_image, simulate_coating
from .context import Table, TaskContext, TaskResult

if TYPE_CHECKING:  # the spec models live in the scene schema, a layer above
    from ..scene import SimulateTask

KIND = "simulate"


def simulate_guns(spec: SimulateTask, context: TaskContext) -> tuple[GunSet, list, dict]:
    """The guns of a simulate task, the raster polylines (k_i, 3) (for pictures) and facts for the report."""
    if spec.guns_csv is not None:
        path = context.resolve(spec.guns_csv)
        return read_guns_csv(path), [], {"source": "guns_csv", "guns_csv": str(path)}
    raster = spec.raster
    margin = raster.margin_mm if raster.margin_mm is not None else context.gun.footprint_radius(raster.standoff_mm)
    guns, lines = raster_guns(context.surface.bounds, raster.standoff_mm, raster.pitch_mm, raster.speed_mm_s,
                              direction=raster.direction, sample_mm=raster.sample_mm, margin_mm=margin)
    length = float(sum(np.linalg.norm(np.diff(line, axis=0), axis=1).sum() for line in lines))
    return guns, lines, {"source": "raster", "lines": len(lines), "margin_mm": margin, "impact_path_length_mm": length}


def run(spec: SimulateTask, context: TaskContext) -> TaskResult:
    """Simulate the coating of the task's guns; its tables and images."""
    prefix = context.prefix(KIND)
    guns, lines, facts = simulate_guns(spec, context)
    heights, metrics = simulate_coating(guns, context, spec.visibility)
    output = context.scene.output
    outputs = []
    if output.csv:
        outputs += [coating_table(f"{prefix}/coating.csv", context, context.target, heights),
                    Table(f"{prefix}/guns.csv", *gun_table(guns))]
    if output.images:
        outputs += coating_map_images(context, prefix, heights, context.target, metrics)
        if "guns" in output.images:
            outputs.append(error_image(
                f"{prefix}/guns.png", context, relative_error_percent(heights, context.target),
                title=f"{context.scene.name}: {len(guns):,} gun configurations over the coating error",
                points=guns.positions, point_values=guns.times, point_label="spray time [s]", point_name="gun",
                polylines=lines or None, polyline_label="raster lines"))
    return TaskResult({"kind": KIND, "guns": facts, "metrics": metrics}, handed_on=guns, outputs=outputs)
