"""Mode `contour` of the scene task `isoline_optimisation`: contour-parallel isolines by weighted medial axes
(thesis Sec. 4.4).

Wiring only: the planners are spraytaichi.geodesic.medial_axis (the pruned axis of the boundary) and
spraytaichi.paths.contour_optimisation (control nodes, the contour-parallel depth of Eq. 4.5 / 4.8, the
objectives of Sec. 4.4.4, CMA-ES on Eq. 4.9 or the MO-CMA-ES Pareto set with its balanced member).

Metrics: f_kg, f_top, f_grad, f_iso and the combined objective (Eq. 4.9 with the task's objective weights)
of the start (the boundary distance) and of the chosen weights, their peaks (persistent_peaks, prominence
one mean edge length), evaluations, seconds. Outputs: weights.csv (the control nodes, their start and
chosen weights), axis.csv (the pruned axis), isolines.csv (the optimised isolines), front.csv (the Pareto
set, when pareto), front.png (its pairwise projections, Fig. 4.6), original_isolines.png and isolines.png
(Fig. 4.7-4.8; with pareto also pareto_f_kg.png, ... pareto_f_iso.png, the extremal members of Fig. 4.7
(a)-(d)), medial_axis.png (the axis and its nodes over the boundary distance). Hands on an
OptimisedContour; a later contour_parallel spray_path (method constant or velocity) or milling task (metric
isotropic) with `seed_curve: from_optimisation` follows the isolines of its depth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import GeodesicError, PathError, SceneError
from ..geodesic.level_sets import isolines
from ..geodesic.medial_axis import MedialAxisPruning, medial_axis
from ..paths.contour_optimisation import (
    ObjectiveWeights,
    axis_chains,
    combined_objective,
    contour_problem,
    optimise_contour,
    pareto_contour,
    persistent_peaks,
)
from .coating import field_image
from .context import Image, Table, TaskContext, TaskResult

if TYPE_CHECKING:  # the spec models live in the scene schema, a layer above
    from ..scene import IsolineOptimisationTask

KIND = "isoline_optimisation"
OBJECTIVE_NAMES = ("f_kg", "f_top", "f_grad", "f_iso")
OBJECTIVE_LABELS = ("f_kg (1/mm^2)", "f_top", "f_grad", "f_iso")
LIFT_MM = 0.3  # polylines are drawn this far over the surface along the normals


@dataclass
class OptimisedContour:
    """What contour mode hands on: depth (n,) mm, the optimised contour-parallel function (0 on the
    boundary, positive inside; its isolines are the paths); weights (N,) the chosen node weights;
    objectives (4,) [f_kg, f_top, f_grad, f_iso] at them."""

    depth: np.ndarray
    weights: np.ndarray
    objectives: np.ndarray


def run_contour(spec: IsolineOptimisationTask, context: TaskContext) -> TaskResult:
    """Axis, problem, CMA-ES or MO-CMA-ES; the report, tables and images."""
    prefix, surface, timer = context.prefix(KIND), context.surface, context.timer
    combine = ObjectiveWeights(**spec.objective_weights.model_dump())
    front = None
    try:
        with timer.stage("medial axis", f"pruning {spec.pruning.rule} {spec.pruning.threshold:g}, "
                                        f"{surface.n_faces:,} faces"):
            axis = medial_axis(surface, pruning=MedialAxisPruning(spec.pruning.rule, spec.pruning.threshold))
        with timer.stage("contour problem", f"{axis.count} axis points"):
            problem = contour_problem(surface, axis)
        context.say(f"  {problem.nodes.count} control nodes (deviation {problem.nodes.deviation:.3g} mm)")
        if spec.pareto:
            with timer.stage("MO-CMA-ES", f"population {spec.population}, {spec.budget:,} evaluations"):
                front = pareto_contour(problem, population=spec.population, max_evaluations=spec.budget,
                                       seed=context.seed, timer=timer)
            chosen_row = front.balanced()
            weights, evaluations, seconds = front.weights[chosen_row], front.evaluations, front.seconds
        else:
            with timer.stage("CMA-ES", f"Eq. 4.9, {spec.budget:,} evaluations"):
                result = optimise_contour(problem, weights=combine, max_evaluations=spec.budget, seed=context.seed,
                                          timer=timer)
            weights, evaluations, seconds = result.weights, result.evaluations, result.seconds
    except (GeodesicError, PathError) as error:
        raise SceneError(f"tasks.{context.index}.{KIND}: {error}") from None
    start = problem.initial_weights
    start_depth, depth = problem.depth(start), problem.depth(weights)
    before, after = problem.objectives(start, start_depth), problem.objectives(weights, depth)
    h = surface.mean_edge_length
    peaks = (persistent_peaks(surface.faces, start_depth, h), persistent_peaks(surface.faces, depth, h))
    context.say(f"  peaks {peaks[0]} -> {peaks[1]}; f (Eq. 4.9) {combined_objective(before, combine):.4g} -> "
                f"{combined_objective(after, combine):.4g} in {evaluations:,} evaluations, {seconds:.1f} s")
    metrics = {
        "start": objective_dict(before.as_array()), "chosen": objective_dict(after.as_array()),
        "combined_start": combined_objective(before, combine), "combined_chosen": combined_objective(after, combine),
        "peaks_start": peaks[0], "peaks_chosen": peaks[1], "evaluations": evaluations, "seconds": seconds,
        "seconds_per_evaluation": seconds / max(evaluations, 1),
    }
    if front is not None:
        metrics["pareto_size"] = len(front.objectives)
        metrics["pareto_extremes"] = {name: objective_dict(front.objectives[front.extremal(k)])
                                      for k, name in enumerate(OBJECTIVE_NAMES)}
        metrics["pareto_extreme_peaks"] = {
            name: persistent_peaks(surface.faces, problem.depth(front.weights[front.extremal(k)]), h)
            for k, name in enumerate(OBJECTIVE_NAMES)}
        metrics["generations"] = front.generations
        metrics["selection_seconds"] = front.selection_seconds
    facts = {"mode": spec.mode, "choice": "balanced Pareto member" if spec.pareto else "CMA-ES on Eq. 4.9",
             "objective_weights": combine.as_array().tolist(), "budget": spec.budget,
             "population": spec.population if spec.pareto else None,
             "pruning": {"rule": spec.pruning.rule, "threshold": spec.pruning.threshold},
             "axis_points": axis.count, "axis_length_mm": axis.length, "nodes": problem.nodes.count,
             "node_deviation_mm": problem.nodes.deviation, "peak_prominence_mm": h, "spacing_mm": spec.spacing_mm}
    handed_on = OptimisedContour(depth, weights, after.as_array())
    outputs = contour_outputs(context, prefix, spec, problem, start_depth, depth, weights, front, peaks)
    return TaskResult({"kind": KIND, "search": facts, "metrics": metrics}, handed_on=handed_on, outputs=outputs)


def objective_dict(values: np.ndarray) -> dict:
    return {name: float(value) for name, value in zip(OBJECTIVE_NAMES, values)}


def contour_outputs(context: TaskContext, prefix: str, spec, problem, start_depth, depth, weights, front,
                    peaks) -> list:
    """The CSV tables and the images named in output.images (module docstring)."""
    surface, name = context.surface, context.scene.name
    lines = depth_isolines(surface, depth, spec.spacing_mm)
    outputs = []
    if context.scene.output.csv:
        outputs += [weights_table(f"{prefix}/weights.csv", problem, weights), axis_table(f"{prefix}/axis.csv", problem),
                    isoline_table(f"{prefix}/isolines.csv", lines)]
        if front is not None:
            outputs.append(front_table(f"{prefix}/front.csv", front))
    images = context.scene.output.images
    if "front" in images and front is not None:
        outputs.append(front_image(f"{prefix}/front.png", front,
                                   f"{name}: Pareto set of {front.evaluations:,} evaluations ({len(front.objectives)} "
                                   f"members)"))
    if "isolines" in images:
        original = depth_isolines(surface, start_depth, spec.spacing_mm)
        axis_lines = axis_polylines(problem)
        outputs.append(isoline_image(f"{prefix}/original_isolines.png", context, start_depth, original, axis_lines,
                                     f"{name}: boundary distance, {peaks[0]} peak(s)"))
        outputs.append(isoline_image(f"{prefix}/isolines.png", context, depth, lines, axis_lines,
                                     f"{name}: optimised contour-parallel depth, {peaks[1]} peak(s)"))
        if front is not None:  # Fig. 4.7 (a)-(d): the extremal members beside the balanced one and the original
            h = surface.mean_edge_length
            for k, objective in enumerate(OBJECTIVE_NAMES):
                row = front.extremal(k)
                extreme = problem.depth(front.weights[row])
                outputs.append(isoline_image(
                    f"{prefix}/pareto_{objective}.png", context, extreme,
                    depth_isolines(surface, extreme, spec.spacing_mm), axis_lines,
                    f"{name}: Pareto member of least {objective} ({front.objectives[row, k]:.4g}), "
                    f"{persistent_peaks(surface.faces, extreme, h)} peak(s)"))
        nodes = problem.axis.points[problem.nodes.point]
        outputs.append(field_image(f"{prefix}/medial_axis.png", context, problem.boundary_distance,
                                   title=f"{name}: pruned medial axis ({problem.axis.count} points, "
                                         f"{problem.nodes.count} control nodes)",
                                   colorbar_label="distance to the boundary [mm]", cmap="viridis", symmetric=False,
                                   polylines=axis_lines, polyline_label="medial axis",
                                   points=nodes + LIFT_MM * normals_at(surface, nodes)))
    return outputs


def depth_isolines(surface, values: np.ndarray, spacing_mm: float) -> list:
    """Isolines of values (n,) at spacing, 2 spacing, ... below its maximum (none if it is lower)."""
    levels = np.arange(spacing_mm, float(values.max()), spacing_mm)
    if len(levels) == 0:
        return []
    return [line for line in isolines(surface.vertices, surface.faces, values, levels,
                                      vertex_normals=surface.vertex_normals) if len(line.points) >= 2]


def isoline_polylines(lines) -> list[np.ndarray]:
    """Isolines as polylines (k_i, 3) lifted over the surface (closed ones closed)."""
    return [np.vstack([line.points, line.points[:1]]) + LIFT_MM * np.vstack([line.normals, line.normals[:1]])
            if line.closed else line.points + LIFT_MM * line.normals for line in lines]


def axis_polylines(problem) -> list[np.ndarray]:
    """The pruned axis as polylines (its chains between nodes), lifted over the surface."""
    points = problem.axis.points + LIFT_MM * normals_at(problem.surface, problem.axis.points)
    return [points[chain] for chain in axis_chains(problem.axis)]


def normals_at(surface, points: np.ndarray) -> np.ndarray:
    """(k, 3) vertex normals of the nearest vertices of points (k, 3)."""
    _, nearest = surface.vertex_kdtree.query(points)
    return surface.vertex_normals[nearest]


def isoline_image(name: str, context: TaskContext, values: np.ndarray, lines, axis_lines, title: str) -> Image:
    """values (n,) with its isolines and the axis edges (polylines) over it."""
    return field_image(name, context, values, title=title, colorbar_label="contour-parallel depth [mm]",
                       cmap="viridis", symmetric=False, polylines=isoline_polylines(lines) + axis_lines,
                       polyline_label="isolines and medial axis")


def weights_table(name: str, problem, weights: np.ndarray) -> Table:
    """weights.csv: one row per control node (position, boundary distance = start weight, chosen weight)."""
    points = problem.axis.points[problem.nodes.point]
    rows = np.column_stack([np.arange(problem.nodes.count), points, problem.initial_weights, weights,
                            problem.fixed.astype(float)])
    return Table(name, "node,x_mm,y_mm,z_mm,start_weight_mm,weight_mm,fixed", rows)


def axis_table(name: str, problem) -> Table:
    """axis.csv: the pruned axis's points and their distance to the boundary."""
    axis = problem.axis
    return Table(name, "x_mm,y_mm,z_mm,face,boundary_distance_mm", np.column_stack([axis.points, axis.face,
                                                                                    axis.distance]))


def isoline_table(name: str, lines) -> Table:
    """isolines.csv: the optimised isolines' points with their line index and iso-value."""
    header = "line,iso_value_mm,x_mm,y_mm,z_mm"
    if not lines:
        return Table(name, header, np.zeros((0, 5)))
    rows = np.vstack([np.column_stack([np.full(len(line.points), k), np.full(len(line.points), line.value),
                                       line.points]) for k, line in enumerate(lines)])
    return Table(name, header, rows)


def front_table(name: str, front) -> Table:
    """front.csv: the Pareto set's objectives, the balanced (chosen) member marked."""
    chosen = np.zeros(len(front.objectives))
    chosen[front.balanced()] = 1.0
    return Table(name, ",".join(OBJECTIVE_NAMES) + ",chosen", np.column_stack([front.objectives, chosen]))


def front_image(name: str, front, title: str) -> Image:
    def draw(path):
        from ..render.front_plots import plot_front_pairs

        return plot_front_pairs(front.objectives, path, title=title, labels=OBJECTIVE_LABELS, chosen=front.balanced(),
                                reference=front.start_objectives, reference_label="boundary distance (start)")

    return Image(name, draw)


def optimised_contour_spec(spec, context: TaskContext, kind: str, result):
    """The spec of a task with `seed_curve: from_optimisation` after a contour-mode optimisation: checked
    (pattern contour_parallel; a spray_path of method constant or velocity, a milling task of metric
    isotropic) and its seed set to the boundary, the contour the depth is parallel to."""
    where = f"tasks.{context.index}.{kind}"
    if spec.pattern != "contour_parallel":
        raise SceneError(f"{where}: the contour-mode optimisation gives a contour-parallel depth function; "
                         "use pattern 'contour_parallel' with seed_curve 'from_optimisation'")
    if kind == "spray_path" and spec.method not in ("constant", "velocity"):
        raise SceneError(f"{where}: method '{spec.method}' builds its own isolines; after a contour-mode "
                         "optimisation use method 'constant' or 'velocity'")
    if kind == "milling" and spec.metric != "isotropic":
        raise SceneError(f"{where}: metric '{spec.metric}' builds its own anisotropic distance; after a "
                         "contour-mode optimisation use metric 'isotropic' (the loops follow the optimised depth)")
    data = spec.model_dump(exclude_unset=True)  # what the scene set, so key checks see the same keys
    data["seed_curve"] = "boundary"
    return type(spec).model_validate(data)
