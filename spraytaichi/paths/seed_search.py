"""Direction-parallel seed curve optimisation (thesis Sec. 4.5, Algorithm 4).

The seed curve S of a direction-parallel path is the bisector (medial axis) of two surface points p, q:
the zero isoline of d_p - d_q (Sec. 4.5.1). Its distance function d_S gives the paths as the isolines
d_S = i * spacing, i = 1, 2, ...; their quality is f_# (how many isolines), f_kn and f_kg (summed
absolute normal and geodesic curvature, spraytaichi.paths.isoline_quality).

Grid search (Sec. 4.5.3): sample points p spread over the surface by Turk's re-sampling
(spraytaichi.surface.resample); around each p the geodesic semicircle of radius r sampled by
straightest geodesics in `n_directions` directions covering [0, pi) (spraytaichi.geodesic.straightest);
every pair (p, q) is evaluated (one distance solve for d_q, one for d_S; d_p once per sample point).
Then, per sample point, `n_refine` more directions are placed around its Pareto-optimal directions
(within half a coarse step either side). The result holds every evaluation, the Pareto set over all of
them (non-dominated in (f_#, f_kn, f_kg)) and the choice of Eq. 4.10 for given weights.

Directions are angles in the tangent plane at p from the projection of the x axis (the y axis where x
is normal to the surface), counter-clockwise seen from the normal side.
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import PathError
from ..geodesic.level_sets import Isoline, edge_table, isolines, packed_isolines
from ..geodesic.straightest import face_neighbours, straightest_geodesics
from ..surface.resample import resample_uniform
from .isoline_quality import CurvatureTables, curvature_tables, direction_objectives, weighted_sum

OBJECTIVE_NAMES = ("f_count", "f_kn", "f_kg")


@dataclass
class SeedEvaluation:
    """One evaluated seed: objectives (3,) [f_#, f_kn, f_kg]; seed: the bisector polylines [(k_i, 3)];
    lines: the isolines of its distance function; distance (n,) d_S."""

    objectives: np.ndarray
    seed: list[np.ndarray]
    lines: list[Isoline]
    distance: np.ndarray


@dataclass
class SeedSearchResult:
    """All evaluations of a grid search.

    sample_points (P, 3) mm: the points p, located by sample_face (P,) and sample_bary (P, 3); pair_point (E,)
    int index of p; angle (E,) rad direction of q (turned by pi where the walk had to, see semicircle_point);
    q_points (E, 3) mm, located by q_face (E,) and q_bary (E, 3); objectives (E, 3) [f_#, f_kn, f_kg]; refined (E,) bool: a refinement direction;
    pareto (E,) bool: non-dominated among all E; chosen: index of the selected pair; chosen_seed: its
    bisector polylines; chosen_lines: its isolines; radius_mm, spacing_mm, group: the settings;
    seconds: wall time; solves: distance solves made; timings_s: seconds in the d_q solves
    ("point_distances_s") and in the rest of the pair evaluations ("seed_evaluations_s": bisector, the
    seed's distance, isolines, objectives).
    """

    sample_points: np.ndarray
    sample_face: np.ndarray
    sample_bary: np.ndarray
    pair_point: np.ndarray
    angle: np.ndarray
    q_points: np.ndarray
    q_face: np.ndarray
    q_bary: np.ndarray
    objectives: np.ndarray
    refined: np.ndarray
    pareto: np.ndarray
    chosen: int
    chosen_seed: list[np.ndarray]
    chosen_lines: list[Isoline]
    chosen_distance: np.ndarray
    radius_mm: float
    spacing_mm: float
    group: int
    seconds: float
    solves: int
    weights: np.ndarray | None = None
    timings_s: dict = field(default_factory=dict)

    @property
    def evaluations(self) -> int:
        return len(self.objectives)


def pareto_mask(values: np.ndarray) -> np.ndarray:
    """(k,) bool: rows of values (k, m) not dominated by another row (no worse everywhere, better somewhere)."""
    values = np.asarray(values, dtype=np.float64)
    keep = np.ones(len(values), dtype=bool)
    for i in range(len(values)):
        dominated = np.all(values <= values[i], axis=1) & np.any(values < values[i], axis=1)
        keep[i] = not dominated.any()
    return keep


def balanced_choice(objectives: np.ndarray, pareto: np.ndarray) -> int:
    """Index of the Pareto member with the smallest sum of objectives scaled to [0, 1] over the front."""
    members = np.flatnonzero(pareto)
    front = objectives[members]
    span = front.max(axis=0) - front.min(axis=0)
    scaled = (front - front.min(axis=0)) / np.where(span > 0, span, 1.0)
    return int(members[np.argmin(scaled.sum(axis=1))])


def bisector(surface, d_p: np.ndarray, d_q: np.ndarray, *, edges: tuple | None = None) -> list[np.ndarray]:
    """The zero isoline of d_p - d_q as polylines [(k_i, 3)] (a closed piece repeats its first point).

    d_p, d_q (n,) distances from the two points; edges: edge_table(surface.faces) to reuse. PathError when
    the two fields do not cross.
    """
    return [seed_polyline(line) for line in bisector_isolines(surface, d_p, d_q, edges=edges)]


def bisector_isolines(surface, d_p: np.ndarray, d_q: np.ndarray, *, edges: tuple | None = None) -> list[Isoline]:
    """The pieces of bisector() as Isolines (points located by face and barycentric coordinates); pieces of
    fewer than two points (counting a closed piece's repeated first point) are left out. PathError as bisector."""
    difference = d_p - d_q
    if not (difference.min() < 0.0 < difference.max()):
        raise PathError("the two points have no bisector: their distance fields do not cross (the same point?)")
    pieces = [line for line in isolines(surface.vertices, surface.faces, difference, 0.0,
                                        vertex_normals=surface.vertex_normals, edges=edges)
              if len(seed_polyline(line)) >= 2]
    if not pieces:
        raise PathError("the bisector of the two points is empty")
    return pieces


def seed_polyline(line: Isoline) -> np.ndarray:
    """The points (k, 3) of an isoline as a polyline (a closed line repeats its first point)."""
    return np.vstack([line.points, line.points[:1]]) if line.closed else line.points


def seed_segments(lines: list[Isoline]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The segments of isolines with their faces: face (s,), start (s, 3), end (s, 3) mm. The segment from
    point j to j + 1 lies in the face of point j (spraytaichi.geodesic.level_sets), so a distance solve
    from them needs no point location (GeodesicSolver.solve_face_segments)."""
    face = np.concatenate([line.face if line.closed else line.face[:-1] for line in lines])
    start = np.concatenate([line.points if line.closed else line.points[:-1] for line in lines])
    end = np.concatenate([np.roll(line.points, -1, axis=0) if line.closed else line.points[1:] for line in lines])
    return face, start, end


def evaluate_seed(surface, seed: list[np.ndarray], spacing_mm: float, *, group: int = 3,
                  edges: tuple | None = None, seed_lines: list[Isoline] | None = None,
                  tables: CurvatureTables | None = None) -> SeedEvaluation:
    """Distance from the seed polylines [(k_i, 3)], its isolines at i * spacing (i >= 1), their objectives.

    group: curvature values summed before the absolute value; edges: edge_table(surface.faces, across=True)
    to reuse; seed_lines: the seed as the isolines it was taken from (bisector_isolines): then the distance
    is solved from their segments in their known faces (solve_face_segments), without locating the polyline
    points; tables: curvature_tables(surface.vertices, surface.faces, surface.face_normals) to reuse.
    """
    distance = _seed_distance(surface, seed, seed_lines)
    levels = _seed_levels(distance, spacing_mm)
    lines = isolines(surface.vertices, surface.faces, distance, levels, vertex_normals=surface.vertex_normals,
                     edges=edges) if len(levels) else []
    objectives = direction_objectives(lines, surface.vertices, surface.faces, group=group,
                                      face_normals=surface.face_normals, tables=tables)
    return SeedEvaluation(objectives.as_array(), seed, lines, distance)


def _seed_distance(surface, seed: list[np.ndarray] | None, seed_lines: list[Isoline] | None) -> np.ndarray:
    """The distance (n,) from the seed (its isolines' segments where given), PathError where it does not reach
    every vertex."""
    if seed_lines is not None:
        distance, _ = surface.geodesic_solver.solve_face_segments(*seed_segments(seed_lines))
    else:
        distance, _ = surface.geodesic_solver.solve(seed)
    if not np.isfinite(distance).all():
        raise PathError(f"{int((~np.isfinite(distance)).sum())} vertices are not reachable from the seed "
                        "(a mesh with several components?)")
    return distance


def _seed_levels(distance: np.ndarray, spacing_mm: float) -> np.ndarray:
    """The path levels i * spacing (i >= 1) strictly inside the distance's range: one at the far rim itself
    would trace round-off."""
    return np.arange(spacing_mm, float(distance.max()) - 1e-6 * spacing_mm, spacing_mm)


def bisector_evaluation(surface, d_p: np.ndarray, d_q: np.ndarray, spacing_mm: float, *, group: int = 3,
                        edges: tuple | None = None, tables: CurvatureTables | None = None) -> SeedEvaluation:
    """evaluate_seed of the bisector of two points (distances d_p, d_q (n,)), solved from its segments."""
    lines = bisector_isolines(surface, d_p, d_q, edges=edges)
    return evaluate_seed(surface, [seed_polyline(line) for line in lines], spacing_mm, group=group, edges=edges,
                         seed_lines=lines, tables=tables)


def bisector_objectives(surface, d_p: np.ndarray, d_q: np.ndarray, spacing_mm: float, *, group: int = 3,
                        edges: tuple | None = None, tables: CurvatureTables | None = None) -> np.ndarray:
    """bisector_evaluation(...).objectives (3,) [f_#, f_kn, f_kg], the same values, without an Isoline object for
    each isoline of the seed's distance (packed_isolines; the grid search keeps only the objectives)."""
    lines = bisector_isolines(surface, d_p, d_q, edges=edges)
    distance = _seed_distance(surface, None, lines)
    levels = _seed_levels(distance, spacing_mm)
    found = []
    if len(levels):
        found = packed_isolines(surface.vertices, surface.faces, distance, levels,
                                vertex_normals=surface.vertex_normals, edges=edges)
        if found is None:  # a level crosses a non-manifold edge: the Isoline route walks it
            found = isolines(surface.vertices, surface.faces, distance, levels, vertex_normals=surface.vertex_normals,
                             edges=edges)
    return direction_objectives(found, surface.vertices, surface.faces, group=group, face_normals=surface.face_normals,
                                tables=tables).as_array()


def tangent_reference(surface, face: int) -> np.ndarray:
    """Unit direction (3,) of angle 0 in the plane of the face: the x axis projected (or the y axis)."""
    normal = surface.face_normals[face]
    for axis in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        projected = axis - (axis @ normal) * normal
        if np.linalg.norm(projected) > 0.3:
            return projected / np.linalg.norm(projected)
    raise PathError("no tangent reference direction")  # cannot happen: x and y cannot both be normal


def semicircle_point(surface, face: int, bary: np.ndarray, angle: float, radius_mm: float,
                     neighbours: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, float]:
    """End (face, bary (3,), point (3,), angle) of the straightest geodesic of length radius from (face, bary)
    at angle. A walk that the boundary stops before half the radius (p on or near the rim, pointing out)
    is replaced by the walk at angle + pi when that one gets further: its bisector has the same direction.
    """
    q_face, q_bary, q_point, used = semicircle_points(surface, face, bary, np.array([angle]), radius_mm, neighbours)
    return int(q_face[0]), q_bary[0], q_point[0], float(used[0])


def semicircle_points(surface, face: int, bary: np.ndarray, angles: np.ndarray, radius_mm: float,
                      neighbours: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """semicircle_point for angles (k,) at once (the walks stepped together, straightest_geodesics):
    face (k,), bary (k, 3), point (k, 3), angle (k,)."""
    angles = np.asarray(angles, dtype=np.float64)
    reference = tangent_reference(surface, face)
    side = np.cross(surface.face_normals[face], reference)

    def walk(turned: np.ndarray):
        directions = np.cos(turned)[:, None] * reference + np.sin(turned)[:, None] * side
        return straightest_geodesics(surface, np.full(len(turned), face), np.repeat(np.asarray(bary)[None], len(turned),
                                     axis=0), directions, radius_mm, neighbours=neighbours)

    ends = walk(angles)
    used = angles.copy()
    short = np.flatnonzero(ends.length < 0.5 * radius_mm)
    if len(short):
        back = walk(angles[short] + math.pi)
        better = back.length > ends.length[short]
        rows = short[better]
        ends.face[rows], ends.bary[rows], ends.points[rows] = back.face[better], back.bary[better], back.points[better]
        used[rows] = angles[rows] + math.pi
    return ends.face, ends.bary, ends.points, used


def refinement_angles(angles: np.ndarray, objectives: np.ndarray, n_refine: int, step: float) -> np.ndarray:
    """n_refine new angles within half a coarse step of the Pareto-optimal ones among `angles` (k,) with
    objectives (k, 3), shared out in turn (the first front members get one more when they do not divide).
    They are taken modulo pi, the period of the bisector's direction (an angle just below 0 becomes one
    just below pi: the same direction, q on the other side of p)."""
    if n_refine <= 0 or len(angles) == 0:
        return np.zeros(0)
    best = np.flatnonzero(pareto_mask(objectives))
    best = best[np.argsort(weighted_sum(_scaled(objectives)[best], np.ones(3)))][:n_refine]
    counts = np.full(len(best), n_refine // len(best))
    counts[: n_refine % len(best)] += 1
    new = []
    for index, count in zip(best, counts):
        half = int(math.ceil(count / 2))
        offsets = [sign * s * step / (2 * half + 2) for s in range(1, half + 1) for sign in (1, -1)][:count]
        new += [angles[index] + offset for offset in offsets]
    return np.mod(np.array(new), math.pi)


def _scaled(objectives: np.ndarray) -> np.ndarray:
    low, high = objectives.min(axis=0), objectives.max(axis=0)
    return (objectives - low) / np.where(high > low, high - low, 1.0)


@dataclass
class GridSettings:
    """What the evaluations of one sample point need: the isoline spacing (mm), the semicircle radius (mm),
    the curvature group, the coarse directions on [0, pi) and the refinement directions per point."""

    spacing_mm: float
    radius_mm: float
    group: int
    n_directions: int
    n_refine: int


@dataclass
class PointOutcome:
    """The evaluations of one sample point p: records [(p index, angle, q point (3,), objectives (3,),
    refined, q face, q bary (3,))] in evaluation order, the distance solves made and the seconds in the
    d_q solves and in the rest of the pair evaluations (keys of SeedSearchResult.timings_s)."""

    records: list
    solves: int
    timings_s: dict


def search_point(surface, face: int, bary: np.ndarray, p_index: int, settings: GridSettings, *,
                 neighbours: np.ndarray, edges: tuple, tables: CurvatureTables | None = None) -> PointOutcome:
    """Steps 2-4 of the grid search for the sample point p = (face, bary (3,)): d_p, the coarse directions,
    then the refinement directions around its Pareto-optimal ones (refinement_angles).

    neighbours: face_neighbours(surface.faces); edges: edge_table(surface.faces, across=True); tables:
    curvature_tables(surface.vertices, surface.faces, surface.face_normals) (the same objectives without it).
    """
    solver = surface.geodesic_solver
    records: list[tuple] = []
    timings = {"point_distances_s": 0.0, "seed_evaluations_s": 0.0}
    d_p, _ = solver.solve((np.array([face]), np.asarray(bary)[None]))
    solves = 1

    def evaluate(q_face: int, q_bary: np.ndarray, q_point: np.ndarray, used: float, refined: bool) -> None:
        nonlocal solves
        t0 = time.perf_counter()
        d_q, _ = solver.solve((np.array([q_face]), q_bary[None]))
        t1 = time.perf_counter()
        solves += 2
        try:
            values = bisector_objectives(surface, d_p, d_q, settings.spacing_mm, group=settings.group, edges=edges,
                                         tables=tables)
        except PathError:
            values = np.full(3, np.inf)  # q fell onto p (a walk stopped at once by the boundary)
        t2 = time.perf_counter()
        timings["point_distances_s"] += t1 - t0
        timings["seed_evaluations_s"] += t2 - t1
        records.append((p_index, used, q_point, values, refined, q_face, q_bary))

    step = math.pi / settings.n_directions
    coarse = np.arange(settings.n_directions) * step
    for stage, refined in ((coarse, False), (None, True)):
        if refined:  # the refinement directions depend on the coarse objectives
            mine = np.array([r[3] for r in records])
            finite = np.isfinite(mine).all(axis=1)
            stage = refinement_angles(coarse[finite], mine[finite], settings.n_refine, step)
            if len(stage) == 0:
                break
        q_face, q_bary, q_point, used = semicircle_points(surface, face, bary, stage, settings.radius_mm, neighbours)
        for j in range(len(stage)):
            evaluate(int(q_face[j]), q_bary[j], q_point[j], float(used[j]), refined)
    return PointOutcome(records, solves, timings)


@dataclass
class PointProblem:
    """What a worker process needs to evaluate sample points: the mesh (vertices (n, 3), faces (m, 3),
    given normals or None, name, whether distances are exact), the sample points' faces (P,) and
    barycentric coordinates (P, 3), and the settings."""

    vertices: np.ndarray
    faces: np.ndarray
    given_normals: np.ndarray | None
    name: str
    exact_geodesics: bool
    sample_face: np.ndarray
    sample_bary: np.ndarray
    settings: GridSettings


# in a worker process: token of a search -> (surface, face neighbours, edge table, curvature tables), built on
# its first task
_worker_state: dict[str, tuple] = {}
_worker_lock = threading.Lock()


def search_point_task(token: str, problem: PointProblem, p_index: int) -> PointOutcome:
    """A cluster task: search_point for sample point p_index on this worker's copy of the surface (built
    from the scattered problem on first use; it keeps its geodesic solver for the following points)."""
    from ..surface.mesh import Surface

    with _worker_lock:
        state = _worker_state.get(token)
        if state is None:
            surface = Surface(problem.vertices, problem.faces, given_normals=problem.given_normals, name=problem.name,
                              exact_geodesics=problem.exact_geodesics)
            state = _worker_state[token] = (surface, face_neighbours(surface.faces),
                                            edge_table(surface.faces, across=True), search_tables(surface))
        surface, neighbours, edges, tables = state
        return search_point(surface, int(problem.sample_face[p_index]), problem.sample_bary[p_index], p_index,
                            problem.settings, neighbours=neighbours, edges=edges, tables=tables)


def search_tables(surface) -> CurvatureTables:
    """The curvature tables of the surface's mesh and face normals, built once per search (curvature_tables)."""
    return curvature_tables(surface.vertices, surface.faces, surface.face_normals)


def release_search(token: str) -> bool:
    """Run on every worker when a search ends: drop its surface copy, if built."""
    with _worker_lock:
        return _worker_state.pop(token, None) is not None


def search_points_on_cluster(surface, samples, settings: GridSettings, workers: int | None, scheduler: str | None,
                             progress: Callable[[str], None] | None) -> list[PointOutcome]:
    """search_point for every sample point, one cluster task each (spraytaichi.compute.cluster: a new local
    cluster of `workers` processes, or the scheduler at `scheduler`); the outcomes in sample order."""
    from ..compute.cluster import TaskProgress, cluster_line, describe_client, gather_in_order, open_client

    problem = PointProblem(surface.vertices, surface.faces, surface.given_normals, surface.name, surface.exact_geodesics,
                           np.asarray(samples.face_index), np.asarray(samples.barycentric), settings)
    token = uuid.uuid4().hex
    with open_client(scheduler, workers) as client:
        if progress is not None:
            progress(cluster_line(describe_client(client)))
        shared = client.scatter(problem, broadcast=True, hash=False)
        futures = [client.submit(search_point_task, token, shared, k, pure=False) for k in range(len(samples.points))]
        try:
            return gather_in_order(futures, TaskProgress(progress, label="seed search", every_s=10.0))
        finally:
            client.run(release_search, token)


def search_seed(surface, *, spacing_mm: float, n_points: int = 33, n_directions: int = 20, n_refine: int = 20,
                radius_mm: float | None = None, group: int = 3, weights=None, seed: int = 0, workers: int = 1,
                scheduler: str | None = None, progress: Callable[[str], None] | None = None) -> SeedSearchResult:
    """The grid search of Sec. 4.5.3 on a Surface (see the module docstring).

    spacing_mm: isoline spacing Delta d; n_points sample points (Turk re-sampling, random start `seed`);
    n_directions coarse directions on [0, pi) and n_refine refinement directions per sample point;
    radius_mm: the semicircle radius (default half the sample spacing sqrt(area / n_points));
    group: curvature values summed before the absolute value; weights (3,) [c_#, c_kn, c_kg] of Eq. 4.10
    choose the solution (None: the balanced Pareto member, see balanced_choice); progress(line) gets a
    line after every sample point (on a cluster: every 10 s). workers: 1 evaluates in this process;
    more (or a Dask `scheduler` address) evaluates the sample points in parallel, one cluster task each
    (search_points_on_cluster); the evaluations and the choice are the same either way.
    """
    if n_points < 1 or n_directions < 1 or n_refine < 0:
        raise PathError(f"the grid search needs n_points >= 1, n_directions >= 1 and n_refine >= 0, got "
                        f"{n_points}, {n_directions}, {n_refine}")
    if not (np.isfinite(spacing_mm) and spacing_mm > 0):
        raise PathError(f"the isoline spacing must be a positive number of mm, got {spacing_mm}")
    if workers < 1:
        raise PathError(f"the seed search needs workers >= 1, got {workers}")
    start = time.perf_counter()
    sample_spacing = math.sqrt(surface.area / n_points)
    radius = 0.5 * sample_spacing if radius_mm is None else float(radius_mm)
    if not (np.isfinite(radius) and radius > 0):
        raise PathError(f"the semicircle radius must be a positive number of mm, got {radius_mm}")
    samples = resample_uniform(surface.vertices, surface.faces, surface.vertex_normals, sample_spacing, seed=seed)
    settings = GridSettings(float(spacing_mm), radius, group, n_directions, n_refine)
    neighbours = face_neighbours(surface.faces)
    edges = edge_table(surface.faces, across=True)
    tables = search_tables(surface) if workers == 1 and not scheduler else None
    solver = surface.geodesic_solver
    if workers > 1 or scheduler:
        outcomes = search_points_on_cluster(surface, samples, settings, workers, scheduler, progress)
    else:
        outcomes = []
        for p_index in range(len(samples.points)):
            outcomes.append(search_point(surface, int(samples.face_index[p_index]), samples.barycentric[p_index],
                                         p_index, settings, neighbours=neighbours, edges=edges, tables=tables))
            if progress is not None:
                progress(f"seed search: sample point {p_index + 1}/{len(samples.points)}, "
                         f"{sum(len(o.records) for o in outcomes)} evaluations, {time.perf_counter() - start:.1f} s")
    records = [record for outcome in outcomes for record in outcome.records]
    solves = sum(outcome.solves for outcome in outcomes)
    timings = {key: sum(outcome.timings_s[key] for outcome in outcomes) for key in outcomes[0].timings_s}
    objectives = np.array([r[3] for r in records])
    valid = np.isfinite(objectives).all(axis=1)
    if not valid.any():
        raise PathError("no pair of points gave a seed curve")
    pareto = np.zeros(len(records), dtype=bool)
    pareto[valid] = pareto_mask(objectives[valid])
    if weights is None:
        chosen = balanced_choice(np.where(valid[:, None], objectives, 0.0), pareto)
    else:
        score = np.where(valid, weighted_sum(np.where(valid[:, None], objectives, 0.0), weights), np.inf)
        chosen = int(np.argmin(score))
    p_index, q_face, q_bary = records[chosen][0], records[chosen][5], records[chosen][6]
    d_p, _ = solver.solve((samples.face_index[p_index:p_index + 1], samples.barycentric[p_index:p_index + 1]))
    d_q, _ = solver.solve((np.array([q_face]), q_bary[None]))
    best = bisector_evaluation(surface, d_p, d_q, spacing_mm, group=group, edges=edges, tables=tables)
    solves += 3
    return SeedSearchResult(
        sample_points=samples.points, sample_face=samples.face_index, sample_bary=samples.barycentric,
        pair_point=np.array([r[0] for r in records], dtype=np.int64), angle=np.array([r[1] for r in records]),
        q_points=np.array([r[2] for r in records]), q_face=np.array([r[5] for r in records], dtype=np.int64),
        q_bary=np.array([r[6] for r in records]), objectives=objectives,
        refined=np.array([r[4] for r in records], dtype=bool), pareto=pareto, chosen=chosen, chosen_seed=best.seed,
        chosen_lines=best.lines, chosen_distance=best.distance, radius_mm=radius, spacing_mm=float(spacing_mm),
        group=group, seconds=time.perf_counter() - start, solves=solves,
        weights=None if weights is None else np.asarray(weights, dtype=np.float64), timings_s=timings)


def evaluate_pair(surface, result: SeedSearchResult, index: int) -> SeedEvaluation:
    """Evaluate pair `index` of a search result again (its bisector, distance, isolines and objectives),
    from the same source locations, e.g. to draw members of the Pareto set."""
    k = int(result.pair_point[index])
    d_p, _ = surface.geodesic_solver.solve((result.sample_face[k:k + 1], result.sample_bary[k:k + 1]))
    d_q, _ = surface.geodesic_solver.solve((result.q_face[index:index + 1], result.q_bary[index:index + 1]))
    return bisector_evaluation(surface, d_p, d_q, result.spacing_mm, group=result.group)


def extremal_members(result: SeedSearchResult) -> dict[str, int]:
    """Indices of the Pareto members that are best in each objective (ties broken by the other two):
    {'f_count': i, 'f_kn': j, 'f_kg': k}."""
    members = np.flatnonzero(result.pareto)
    found = {}
    for column, name in enumerate(OBJECTIVE_NAMES):
        others = [c for c in range(3) if c != column]
        order = np.lexsort((result.objectives[members, others[1]], result.objectives[members, others[0]],
                            result.objectives[members, column]))
        found[name] = int(members[order[0]])
    return found


def lower_boundary_seed(surface) -> list[np.ndarray]:
    """The default seed the search is compared with: the named side 'lower' of a parametric shape, else the
    boundary vertices within 1 % of the bounding box's y extent of its lowest y, in order along x."""
    sides = surface.boundary_sides or {}
    if "lower" in sides:
        return [surface.vertices[np.asarray(sides["lower"], dtype=np.int64)]]
    boundary = np.flatnonzero(surface.boundary_vertices)
    if len(boundary) < 2:
        raise PathError("the surface has no boundary to take a lower boundary seed from")
    y = surface.vertices[boundary, 1]
    low = boundary[y <= y.min() + 0.01 * (surface.bounds[1, 1] - surface.bounds[0, 1])]
    if len(low) < 2:
        raise PathError("the lower boundary has fewer than two vertices")
    return [surface.vertices[low[np.argsort(surface.vertices[low, 0])]]]
