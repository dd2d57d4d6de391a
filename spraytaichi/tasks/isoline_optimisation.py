"""Scene task `isoline_optimisation`: the seed curve of direction-parallel paths by grid search (Sec. 4.5).

Wiring only: the planner is spraytaichi.paths.seed_search (bisector seeds of point pairs, straightest-geodesic
semicircles, the objectives of spraytaichi.paths.isoline_quality, the Pareto set and Eq. 4.10).

Metrics: f_#, f_kn, f_kg of the chosen seed and of the default seed along the lower boundary, the numbers
of evaluations, distance solves and Pareto members, seconds. Outputs: front.csv (every evaluated pair),
seed.csv (the chosen bisector), isolines.csv (its isolines), front.png (Fig. 4.10), isolines.png and
default_isolines.png (Fig. 4.11: the distance field with its isolines and the seed). Hands on an
OptimisedSeed; a later spray_path or milling task with `seed_curve: from_optimisation` uses it.
Mode `contour` (Sec. 4.4) is wired in spraytaichi.tasks.isoline_contour (it hands on an OptimisedContour,
whose depth a later contour_parallel spray_path with `seed_curve: from_optimisation` follows).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import GeodesicError, PathError, SceneError
from ..paths import seed_search
from .coating import field_image
from .context import Image, Table, TaskContext, TaskResult
from .isoline_contour import OptimisedContour, optimised_contour_spec, run_contour

if TYPE_CHECKING:  # the spec models live in the scene schema, a layer above
    from ..scene import IsolineOptimisationTask

KIND = "isoline_optimisation"
FROM_OPTIMISATION = "from_optimisation"
FRONT_CSV_HEADER = ("p_x_mm,p_y_mm,p_z_mm,angle_deg,q_x_mm,q_y_mm,q_z_mm,f_count,f_kn_rad,f_kg_rad,refined,pareto,"
                    "weighted_sum")
OBJECTIVE_LABELS = ("f_# (isolines)", "f_kn (sum |normal curvature|, rad)", "f_kg (sum |geodesic curvature|, rad)")


@dataclass
class OptimisedSeed:
    """What the task hands on: seed, the chosen bisector polylines [(k_i, 3)] mm; objectives (3,)."""

    seed: list[np.ndarray]
    objectives: np.ndarray

    def seed_polyline(self) -> np.ndarray:
        """The longest piece of the seed (k, 3), the polyline a path planner starts from."""
        return max(self.seed, key=lambda piece: float(np.linalg.norm(np.diff(piece, axis=0), axis=1).sum()))


def run(spec: IsolineOptimisationTask, context: TaskContext) -> TaskResult:
    """Grid search, the default seed for comparison; the report, tables and images (mode contour:
    isoline_contour.run_contour)."""
    if spec.mode == "contour":
        return run_contour(spec, context)
    prefix, surface, timer = context.prefix(KIND), context.surface, context.timer
    weights = None if spec.pareto else spec.weights.as_array()
    workers = search_workers(context, spec)
    try:
        with timer.stage("seed search", f"{spec.sample_points} points x ({spec.directions} + "
                                        f"{spec.refinement_directions}) directions, {surface.n_faces:,} faces"):
            result = seed_search.search_seed(
                surface, spacing_mm=spec.spacing_mm, n_points=spec.sample_points, n_directions=spec.directions,
                n_refine=spec.refinement_directions, radius_mm=spec.radius_mm, group=spec.curvature_group,
                weights=weights, seed=context.seed, workers=workers, scheduler=context.scheduler,
                progress=context.say)
        with timer.stage("default seed", "the lower boundary"):
            default = seed_search.evaluate_seed(surface, seed_search.lower_boundary_seed(surface), spec.spacing_mm,
                                                group=spec.curvature_group)
    except (PathError, GeodesicError) as error:
        raise SceneError(f"tasks.{context.index}.{KIND}: {error}") from None
    extremal = seed_search.extremal_members(result)
    chosen = result.objectives[result.chosen]
    context.say(f"  chosen seed: f_# {chosen[0]:.0f}, f_kn {chosen[1]:.1f}, f_kg {chosen[2]:.1f}; lower boundary: "
                f"f_# {default.objectives[0]:.0f}, f_kn {default.objectives[1]:.1f}, f_kg {default.objectives[2]:.1f}")
    metrics = {
        "chosen": objective_dict(chosen), "lower_boundary_seed": objective_dict(default.objectives),
        "evaluations": result.evaluations, "distance_solves": result.solves, "pareto_size": int(result.pareto.sum()),
        "seconds": result.seconds, "seconds_per_evaluation": result.seconds / max(result.evaluations, 1),
        "search_timings_s": result.timings_s,
        "pareto_extremes": {name: objective_dict(result.objectives[index]) for name, index in extremal.items()},
    }
    facts = {"mode": spec.mode, "choice": "balanced Pareto member" if spec.pareto else "weighted sum (Eq. 4.10)",
             "weights": None if weights is None else weights.tolist(), "spacing_mm": spec.spacing_mm,
             "radius_mm": result.radius_mm, "curvature_group": spec.curvature_group,
             "sample_points": len(result.sample_points), "chosen_index": result.chosen,
             "chosen_angle_deg": float(np.degrees(result.angle[result.chosen])),
             "chosen_p_mm": result.sample_points[result.pair_point[result.chosen]].tolist(),
             "chosen_q_mm": result.q_points[result.chosen].tolist(), "seed_pieces": len(result.chosen_seed),
             "workers": workers, "scheduler": context.scheduler}
    handed_on = OptimisedSeed(result.chosen_seed, chosen)
    outputs = task_outputs(context, prefix, result, default, weights, extremal)
    return TaskResult({"kind": KIND, "search": facts, "metrics": metrics}, handed_on=handed_on, outputs=outputs)


# below this many evaluations a search stays in this process by default: a local cluster's start-up (about 3 s
# of CPU per worker: imports, Taichi, the surface and its solver) costs more than it saves
PARALLEL_MIN_EVALUATIONS = 200


def search_workers(context: TaskContext, spec=None) -> int:
    """Worker processes of the grid search: the CLI's --workers (1: in this process), else default_workers for
    the spec's grid (1 without a spec)."""
    if context.workers is not None:
        return int(context.workers)
    if spec is None:
        return 1
    return default_workers(spec.sample_points, spec.sample_points * (spec.directions + spec.refinement_directions))


def default_workers(n_points: int, n_evaluations: int) -> int:
    """One worker process per core, at most one per sample point (a sample point is one cluster task); 1 (in
    this process) for a search of fewer than PARALLEL_MIN_EVALUATIONS evaluations or on one core."""
    from ..compute.cluster import default_workers as cores

    if n_evaluations < PARALLEL_MIN_EVALUATIONS:
        return 1
    return max(1, min(cores(), int(n_points)))

def objective_dict(values: np.ndarray) -> dict:
    return {"f_count": int(values[0]), "f_kn_rad": float(values[1]), "f_kg_rad": float(values[2])}


def task_outputs(context: TaskContext, prefix: str, result, default, weights, extremal: dict) -> list:
    """The CSV tables and the images named in output.images (with `isolines`: the chosen seed, the
    lower-boundary seed, and the Pareto members best in f_# and in f_kn, as Fig. 4.11)."""
    outputs = []
    if context.scene.output.csv:
        outputs += [front_table(f"{prefix}/front.csv", result, weights), seed_table(f"{prefix}/seed.csv",
                                                                                     result.chosen_seed),
                    isoline_table(f"{prefix}/isolines.csv", result.chosen_lines)]
    images = context.scene.output.images
    name = context.scene.name
    if "front" in images:
        outputs.append(front_image(f"{prefix}/front.png", result, default.objectives,
                                   f"{name}: {result.evaluations} seeds evaluated, Pareto set in blue"))
    if "isolines" in images:
        chosen = result.objectives[result.chosen]
        outputs.append(isoline_image(f"{prefix}/isolines.png", context, result.chosen_distance, result.chosen_lines,
                                     result.chosen_seed, f"{name}: optimised seed (bisector), {summary(chosen)}"))
        outputs.append(isoline_image(f"{prefix}/default_isolines.png", context, default.distance, default.lines,
                                     default.seed, f"{name}: lower-boundary seed, {summary(default.objectives)}"))
        for key, label in (("f_count", "fewest isolines"), ("f_kn", "least normal curvature")):
            member = seed_search.evaluate_pair(context.surface, result, extremal[key])
            outputs.append(isoline_image(f"{prefix}/pareto_{key}.png", context, member.distance, member.lines,
                                         member.seed, f"{name}: Pareto member with the {label}, "
                                                      f"{summary(member.objectives)}"))
    return outputs


def summary(values: np.ndarray) -> str:
    return f"f_# {values[0]:.0f}, f_kn {values[1]:.1f} rad, f_kg {values[2]:.1f} rad"


def front_table(name: str, result, weights) -> Table:
    """front.csv: one row per evaluated pair (p, direction, q, objectives, refined, Pareto, weighted sum)."""
    valid = np.isfinite(result.objectives).all(axis=1)  # inf: a pair without a bisector
    score = np.full(len(result.objectives), np.nan if weights is None else np.inf)
    if weights is not None:
        score[valid] = result.objectives[valid] @ weights
    rows = np.column_stack([result.sample_points[result.pair_point], np.degrees(result.angle), result.q_points,
                            result.objectives, result.refined.astype(float), result.pareto.astype(float), score])
    return Table(name, FRONT_CSV_HEADER, rows)


def seed_table(name: str, seed: list[np.ndarray]) -> Table:
    """seed.csv: the chosen bisector's points, with the index of the piece each belongs to."""
    rows = np.vstack([np.column_stack([np.full(len(piece), k), piece]) for k, piece in enumerate(seed)])
    return Table(name, "piece,x_mm,y_mm,z_mm", rows)


def isoline_table(name: str, lines) -> Table:
    """isolines.csv: the points of the chosen seed's isolines, with their line index and iso-value."""
    if not lines:
        return Table(name, "line,iso_value_mm,x_mm,y_mm,z_mm", np.zeros((0, 5)))
    rows = np.vstack([np.column_stack([np.full(len(line), k), np.full(len(line), line.value), line.points])
                      for k, line in enumerate(lines)])
    return Table(name, "line,iso_value_mm,x_mm,y_mm,z_mm", rows)


def front_image(name: str, result, reference: np.ndarray, title: str) -> Image:
    def draw(path):
        from ..render.front_plots import plot_front

        return plot_front(result.objectives, result.pareto, path, title=title, labels=OBJECTIVE_LABELS,
                          chosen=result.chosen, reference=reference, reference_label="lower-boundary seed")

    return Image(name, draw)


def isoline_image(name: str, context: TaskContext, distance: np.ndarray, lines, seed, title: str) -> Image:
    """The seed's distance field with its isolines (black) and the seed (lifted 0.3 mm over the surface)."""
    lift = 0.3
    polylines = [np.vstack([line.points, line.points[:1]]) + lift * np.vstack([line.normals, line.normals[:1]])
                 if line.closed else line.points + lift * line.normals for line in lines]
    polylines += [piece + lift * surface_normal_at(context.surface, piece) for piece in seed]
    return field_image(name, context, distance, title=title, colorbar_label="distance from the seed [mm]",
                       cmap="viridis", symmetric=False, polylines=polylines, polyline_label="isolines and seed")


def surface_normal_at(surface, points: np.ndarray) -> np.ndarray:
    """(k, 3) vertex normals of the nearest vertices of points (k, 3)."""
    _, nearest = surface.vertex_kdtree.query(points)
    return surface.vertex_normals[nearest]


def resolve_optimised_seed(spec, context: TaskContext, kind: str):
    """The spec of a spray_path or milling task with `seed_curve: from_optimisation` replaced by the polyline
    of the latest isoline_optimisation task (validated again through the spec's own model); others as given."""
    if spec.seed_curve != FROM_OPTIMISATION:
        return spec
    result = context.results.get(KIND)
    if result is None:
        raise SceneError(f"tasks.{context.index}.{kind}: seed_curve '{FROM_OPTIMISATION}' takes the seed of an "
                         f"earlier '{KIND}' task; put one before this task")
    if isinstance(result.handed_on, OptimisedContour):
        return optimised_contour_spec(spec, context, kind, result)
    polyline = result.handed_on.seed_polyline()
    if len(result.handed_on.seed) > 1:
        context.say(f"  the optimised seed has {len(result.handed_on.seed)} pieces; the longest is the seed curve")
    data = spec.model_dump(exclude_unset=True)  # what the scene set, so key checks see the same keys
    data["seed_curve"] = {"polyline": polyline.tolist()}
    return type(spec).model_validate(data)


def optimised_distances(spec, context: TaskContext):
    """The depth (n,) of the latest contour-mode isoline_optimisation for a task with `seed_curve:
    from_optimisation` (the distance field its contour-parallel isolines follow); None otherwise."""
    if spec.seed_curve != FROM_OPTIMISATION:
        return None
    result = context.results.get(KIND)
    if result is None or not isinstance(result.handed_on, OptimisedContour):
        return None
    return result.handed_on.depth
