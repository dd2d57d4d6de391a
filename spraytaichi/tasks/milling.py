"""Scene task `milling`: a ball-end finishing path of bounded cusp height and its simulated cusps
(thesis Sec. 3.5).

Wiring only: the planner is spraytaichi.paths.milling (curvature tensors, the Eq. 3.5 metric or a
constant spacing, the isolines as a zigzag or a spiral, the milling simulation and its statistics).
Metrics: cusp_max_mm, cusp_p95_mm, cusp_mean_mm over the interior (vertices at least one path interval
from the boundary: the spacing of an isotropic path, the largest Eq. 3.3 interval of a cusp-adapted
one), the cusp maxima between neighbouring segments (ridge_*, see paths.milling.cusp_report),
path_length_mm (impact moves, seam and centre passes included), n_segments, n_seam_passes and
seam_length_mm (the passes along the distance field's seams, spraytaichi.paths.milling_seams; task key
seam_passes), n_centre_passes and centre_pass_length_mm (the passes along the middle of the holes
inside the last loops, spraytaichi.paths.milling_centres; task key centre_passes). A cusp_adapted path is
corrected in closed loop by the exact ridge heights (spraytaichi.paths.milling_feedback; task key
cusp_iterations), one progress line and one record (path fact cusp_feedback) per measured plan, then
closed where the exact ridges still exceed 1.08 h_0 by short passes through them (n_closing_passes,
closing_length_mm). Outputs: path.csv, cusp.csv and the image cusp_height.png
(the cusp map with the path over it). Hands on the MillingPlan.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import GeodesicError, MeshError, PathError, SceneError
from ..paths import milling, milling_feedback
from ..surface.curvature import curvature_tensors
from .coating import field_image
from .context import Table, TaskContext, TaskResult
from .spray_path import impact_polylines

if TYPE_CHECKING:  # the spec models live in the scene schema, a layer above
    from ..scene import MillingTask

KIND = "milling"
PATH_CSV_HEADER = "x_mm,y_mm,z_mm,nx,ny,nz,segment,impact_to_next,interval_mm,iso_value"
CUSP_CSV_HEADER = "x_mm,y_mm,z_mm,cusp_mm,ridge_max_mm,interior"


def run(spec: MillingTask, context: TaskContext) -> TaskResult:
    """Plan the path, simulate the milling; the report, tables and the cusp image."""
    from .isoline_optimisation import optimised_distances, resolve_optimised_seed

    distances = optimised_distances(spec, context)  # a contour-mode optimisation's depth, or None
    spec = resolve_optimised_seed(spec, context, KIND)  # seed_curve: from_optimisation
    prefix, surface, timer = context.prefix(KIND), context.surface, context.timer
    seed = spec.seed_curve if isinstance(spec.seed_curve, str) else spec.seed_curve.model_dump()
    cap = spec.cap_mm if spec.cap_mm is not None else min(0.2 * spec.tool_radius_mm, 10.0 * spec.cusp_height_mm)
    try:
        with timer.stage("curvature", f"{surface.n_vertices:,} vertices"):
            curvature = curvature_tensors(surface)
        label = spec.metric if spec.metric == "cusp_adapted" else (
            f"isotropic, spacing {spec.spacing_mm:g} mm" if spec.spacing_mm else "isotropic, spacing for h_0 at the most convex point")
        options = dict(tool_radius_mm=spec.tool_radius_mm, cusp_height_mm=spec.cusp_height_mm, metric=spec.metric,
                       pattern=spec.pattern, seed=seed, spiral=spec.spiral, first_offset=spec.first_offset,
                       spacing_mm=spec.spacing_mm, curvature=curvature, distances=distances,
                       seam_passes=spec.seam_passes, centre_passes=spec.centre_passes, sample_mm=spec.sample_mm)
        iterations = feedback_iterations(spec)
        records = []
        if iterations:
            with timer.stage("path", f"{spec.pattern}, {label}, {iterations} cusp feedback iterations"):
                plan, records, _ = milling_feedback.plan_with_feedback(surface, iterations=iterations, cap_mm=cap,
                                                                       say=timer.say, **options)
        else:
            with timer.stage("path", f"{spec.pattern}, {label}"):
                plan = milling.plan_milling_path(surface, **options)
        path = plan.path
        timer.say(f"  {path.n_segments} segments, {len(path):,} points, impact {path.impact_length:,.0f} mm, "
                  f"non-impact {path.travel_length:,.0f} mm"
                  + (f"; {plan.n_seam_passes} seam passes, {plan.seam_length_mm:,.0f} mm" if plan.n_seam_passes else "")
                  + (f"; {plan.n_centre_passes} centre passes, {plan.centre_pass_length_mm:,.0f} mm"
                     if plan.n_centre_passes else "")
                  + (f"; {plan.n_closing_passes} closing passes, {plan.closing_length_mm:,.0f} mm"
                     if plan.n_closing_passes else ""))
        with timer.stage("milling", f"ball r = {spec.tool_radius_mm:g} mm, samples every {spec.sample_mm:g} mm"):
            cusp = milling.cusp_heights(surface, path, spec.tool_radius_mm, spec.sample_mm, cap, curvature)
            stats, ridge = milling.cusp_report(surface, plan, cusp, spec.tool_radius_mm, spec.cusp_height_mm,
                                               spec.sample_mm, cap, exact=spec.exact_statistic)
    except (PathError, GeodesicError, MeshError) as error:
        raise SceneError(f"tasks.{context.index}.milling: {error}") from None
    h0 = spec.cusp_height_mm
    timer.say(f"  interior (>= {stats['band_mm']:.3g} mm from the boundary): cusp max {stats['cusp_max_mm']:.4g} mm, "
              f"p95 {stats['cusp_p95_mm']:.4g} mm; maxima between segments {stats['ridge_min_mm'] / h0:.2f}.."
              f"{stats['ridge_max_mm'] / h0:.2f} h_0 (p5..p95 {stats['ridge_p5_mm'] / h0:.2f}..{stats['ridge_p95_mm'] / h0:.2f})")
    metrics = {**stats, "path_length_mm": path.impact_length, "non_impact_length_mm": path.travel_length,
               "n_segments": path.n_segments, "n_seam_passes": plan.n_seam_passes,
               "seam_length_mm": plan.seam_length_mm, "n_centre_passes": plan.n_centre_passes,
               "centre_pass_length_mm": plan.centre_pass_length_mm, "n_closing_passes": plan.n_closing_passes,
               "closing_length_mm": plan.closing_length_mm}
    facts = {"pattern": spec.pattern, "spiral": spec.spiral, "metric": spec.metric, "tool_radius_mm": spec.tool_radius_mm,
             "ridge_statistic": "exact" if spec.exact_statistic else "sampled",
             "cusp_height_mm": h0, "spacing_mm": plan.spacing if plan.metric == "isotropic" else None,
             "interval_min_mm": float(np.min(path.interval)), "interval_max_mm": float(np.max(path.interval)),
             "curvature_k1_max": float(curvature.k1.max()), "curvature_k2_min": float(curvature.k2.min()),
             "cap_mm": cap, "points": len(path)}
    if records:
        facts["cusp_feedback"] = records  # one record per measured plan; the metrics are the last plan's
    if distances is not None:
        facts["distance_field"] = "the contour-parallel depth of the isoline_optimisation task"
    outputs = []
    if context.scene.output.csv:
        outputs += [path_table(f"{prefix}/path.csv", path), cusp_table(f"{prefix}/cusp.csv", surface, cusp, ridge)]
    if "cusp_height" in context.scene.output.images:
        outputs.append(field_image(
            f"{prefix}/cusp_height.png", context, cusp,
            title=f"{context.scene.name}: cusp height, {spec.pattern.replace('_', '-')}{' spiral' if spec.spiral else ''}, "
                  f"{label} ({path.n_segments} segments, {path.impact_length / 1000:.2f} m)",
            subtitle=f"ball r = {spec.tool_radius_mm:g} mm, h_0 = {h0:g} mm; interior: max {stats['cusp_max_mm']:.3g} mm, "
                     f"maxima between segments {stats['ridge_p5_mm'] / h0:.2f}..{stats['ridge_p95_mm'] / h0:.2f} h_0 (p5..p95)",
            colorbar_label="material left (cusp height) [mm]", cmap="viridis", symmetric=False, vmin=0.0,
            vmax=1.5 * h0, polylines=impact_polylines(path), polyline_label="tool path (cutter contact)"))
    return TaskResult({"kind": KIND, "path": facts, "metrics": metrics}, handed_on=plan, outputs=outputs)


def feedback_iterations(spec: MillingTask) -> int:
    """The closed-loop corrections of the interval (paths.milling_feedback): cusp_iterations, by default
    milling_feedback.DEFAULT_ITERATIONS for the cusp_adapted metric and none for the isotropic one."""
    if spec.metric != "cusp_adapted":
        return 0
    return milling_feedback.DEFAULT_ITERATIONS if spec.cusp_iterations is None else spec.cusp_iterations


def path_table(name: str, path) -> Table:
    """path.csv: one row per cutter contact point (point, normal, segment, impact move to the next
    point, local path interval, iso-value)."""
    impact_next = np.concatenate([path.impact_move, [False]]).astype(float)
    rows = np.column_stack([path.points, path.normals, path.segment, impact_next, path.interval, path.iso_value])
    return Table(name, PATH_CSV_HEADER, rows)


def cusp_table(name: str, surface, cusp: np.ndarray, ridge: np.ndarray) -> Table:
    """cusp.csv: one row per vertex (position, material left, the cusp maximum between the neighbouring
    segments, NaN outside the statistics' interior, and 1 where the vertex counts as interior)."""
    inside = np.isfinite(ridge)
    rows = np.column_stack([surface.vertices, cusp, ridge, inside.astype(float)])
    return Table(name, CUSP_CSV_HEADER, rows)
