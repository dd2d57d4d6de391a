"""The gun configuration cover planner (thesis chapter 2, Algorithm 1): plain data in, plain data out.

Steps (`plan_cover`):
1. Spray directions: the surface's vertex normals, optionally smoothed by implicit diffusion (Sec. 2.5.4).
2. Guns: one per re-sampled point of the surface (`resample_uniform`, spacing `spacing_mm`, one gun per
   spacing^2), base point m_j, axis a_j = the interpolated (smoothed) normal, A_j its Voronoi area,
   rho_j = 1 / A_j. With boundary="extend" the re-sampling runs on the surface plus the virtual
   extension of Sec. 2.5.1 (layout.extend_boundary, default width the footprint radius at d_s), so
   guns also stand beyond the boundary. With boundary="exclude_band" there is no extension and the
   samples within `boundary_width_mm` of the boundary carry no weight in the error (Sec. 3.6.3);
   boundary="none" does neither.
3. Height samples: the mesh vertices with their mixed Voronoi areas (the thesis's choice, Sec. 2.5.3;
   samples="vertices", the default, so the error map is exactly the optimised error), or re-sampled
   points (samples="resampled", spacing `sample_spacing_mm`; the target is interpolated to them and the
   final cover is checked once more at the vertices).
4. Pairs: cone culling with every gun at d_max (a cone whose apex moves back along its axis contains
   the cone of the nearer apex, so the list holds every pair at any d <= d_max), then visibility by ray
   casting through the BVH at the initial distance d_s, once (Sec. 2.7); `visibility_every` = k > 0
   recomputes it at the current distances every k LM iterations (for parts with undercuts). Guns that
   reach no sample are dropped (a warning says how many); samples no gun reaches are reported.
5. Objective (cover.objective) and bound-constrained Levenberg-Marquardt (cover.solver) from the 1-D
   initialisation of Sec. 2.7: d_j = d_s and the one t_M that minimises the error; v_s = 1 / t_M.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..compute.bvh import TriangleBVH
from ..deposition.coating import (
    GunSet,
    PairList,
    SamplePoints,
    coating_heights,
    cone_pairs,
    influence_pairs,
    sample_points_at_vertices,
    visible_pairs,
)
from ..deposition.gun import GunModel
from ..errors import MeshError, SprayTaichiError
from ..surface.mesh import Surface
from ..surface.resample import resample_uniform
from .layout import extend_boundary, gun_interpolation_matrix
from .objective import CoverProblem, CoverWeights
from .solver import levenberg_marquardt

BOUNDARY_MODES = ("extend", "exclude_band", "none")
SAMPLE_MODES = ("vertices", "resampled")
TIME_FLOOR_FRACTION = 1e-3


class CoverError(SprayTaichiError):
    """The cover cannot be planned from this input (bad target, bounds, spacing, or no gun reaches a sample)."""


class CoverWarning(UserWarning):
    """The cover was planned, but something in the input was corrected or cannot be met."""


@dataclass(frozen=True)
class CoverOptions:
    """Options of `plan_cover` (lengths mm; see the module docstring for the meaning)."""

    spacing_mm: float = 4.0
    desired_mm: float = 100.0
    min_mm: float = 50.0
    max_mm: float = 130.0
    weights: CoverWeights = CoverWeights()
    samples: str = "vertices"
    sample_spacing_mm: float | None = None
    normal_smoothing_mm2: float = 0.0
    normal_smoothing_steps: int = 1
    boundary: str = "extend"
    boundary_width_mm: float | None = None
    visibility: bool = True
    visibility_every: int = 0
    max_iterations: int = 30
    ftol: float = 1e-6
    inner_iterations: int = 200
    resample_iterations: int = 30
    seed: int = 0

    def __post_init__(self):
        for name in ("spacing_mm", "desired_mm", "min_mm", "max_mm"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise CoverError(f"cover: {name} must be a positive number, got {value!r}")
        if self.min_mm > self.max_mm:
            raise CoverError(f"cover: distance min {self.min_mm} mm is larger than max {self.max_mm} mm")
        if not (self.min_mm <= self.desired_mm <= self.max_mm):
            raise CoverError(f"cover: desired distance {self.desired_mm} mm lies outside [min, max] = "
                             f"[{self.min_mm}, {self.max_mm}] mm")
        w = self.weights
        for name in ("error", "distance", "time", "regular"):
            if not (math.isfinite(getattr(w, name)) and getattr(w, name) >= 0):
                raise CoverError(f"cover: weight {name} must be >= 0, got {getattr(w, name)!r}")
        if not w.error > 0:
            raise CoverError("cover: the error weight must be > 0 (otherwise the coating is not optimised at all)")
        if self.boundary not in BOUNDARY_MODES:
            raise CoverError(f"cover: boundary must be one of {BOUNDARY_MODES}, got {self.boundary!r}")
        if self.samples not in SAMPLE_MODES:
            raise CoverError(f"cover: samples must be one of {SAMPLE_MODES}, got {self.samples!r}")

    def extension_width(self, gun: GunModel) -> float:
        return self.boundary_width_mm if self.boundary_width_mm is not None else gun.footprint_radius(self.desired_mm)


@dataclass
class CoverResult:
    """A planned cover.

    base (n, 3) mm, axis (n, 3) unit (guns spray along -axis), distance (n,) mm, time_density (n,) s/mm^2,
    area (n,) mm^2, spray_time (n,) s = t_M * A, position (n, 3) = base + axis * distance, beyond_boundary
    (n,) bool (base on the virtual extension); sample_pos (m, 3), target (m,), heights (m,) mm,
    sample_weight (m,); vertex_heights (V,) mm and vertex_target (V,) at the mesh vertices; history: one dict
    per LM iteration (cost, rmse_percent, max_percent, seconds); metrics: a flat dict for reports;
    warnings: what was corrected; pair_ptr (m+1,) int32 and pair_gun (P,) int32: the (sample, gun) pairs
    (CSR by sample, gun indices into base) of the last visibility computation, i.e. the pairs the final
    heights are summed over.
    """

    base: np.ndarray
    axis: np.ndarray
    distance: np.ndarray
    time_density: np.ndarray
    area: np.ndarray
    beyond_boundary: np.ndarray
    sample_pos: np.ndarray
    target: np.ndarray
    heights: np.ndarray
    sample_weight: np.ndarray
    vertex_heights: np.ndarray
    vertex_target: np.ndarray
    history: list
    metrics: dict
    warnings: list = field(default_factory=list)
    pair_ptr: np.ndarray | None = None
    pair_gun: np.ndarray | None = None

    @property
    def spray_time(self) -> np.ndarray:
        return self.time_density * self.area

    @property
    def position(self) -> np.ndarray:
        return self.base + self.axis * self.distance[:, None]


def _warn(messages: list, text: str) -> None:
    messages.append(text)
    warnings.warn(text, CoverWarning, stacklevel=3)


def check_vertex_target(vertex_target: np.ndarray, n_vertices: int) -> np.ndarray:
    target = np.asarray(vertex_target, dtype=np.float64).reshape(-1)
    if len(target) != n_vertices:
        raise CoverError(f"cover: the target has {len(target)} values but the mesh has {n_vertices} vertices")
    if not np.isfinite(target).all():
        raise CoverError("cover: the target thickness has NaN or infinite values")
    if (target < 0).any():
        raise CoverError(f"cover: the target thickness is negative at {int((target < 0).sum())} vertices "
                         f"(lowest {target.min():.4g} mm); thicknesses must be >= 0")
    if not target.max() > 0:
        raise CoverError("cover: the target thickness is zero everywhere; there is nothing to coat and errors "
                         "relative to the mean target are undefined")
    return target


def guns_at(base: np.ndarray, axis: np.ndarray, distance, times: np.ndarray | None = None) -> GunSet:
    """The guns at `distance` (a number or (n,) mm) along their axes (n, 3) from the base points (n, 3),
    spraying along -axis for times (n,) s (zero: guns for pair and visibility tests only)."""
    distance = np.asarray(distance, dtype=np.float64)
    positions = base + axis * (distance[:, None] if distance.ndim else distance)
    return GunSet(positions, -axis, np.zeros(len(base)) if times is None else times, normalise_directions=False)


def _boundary_band(surface: Surface, points: np.ndarray, width: float) -> np.ndarray:
    """(k,) bool: points closer than width to a boundary edge (distance to edge points sampled at width/8)."""
    from scipy.spatial import cKDTree

    samples = []
    for loop in surface.boundary_loops:
        a = surface.vertices[loop]
        b = np.roll(a, -1, axis=0)
        steps = max(2, int(np.ceil(np.linalg.norm(b - a, axis=1).max() / max(width / 8, 1e-9))))
        s = np.linspace(0.0, 1.0, steps, endpoint=False)
        samples.append((a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]).reshape(-1, 3))
    if not samples:
        return np.zeros(len(points), dtype=bool)
    distance, _ = cKDTree(np.concatenate(samples)).query(points)
    return distance < width


def plan_cover(surface: Surface, gun: GunModel, vertex_target: np.ndarray, options: CoverOptions = CoverOptions(),
               bvh: TriangleBVH | None = None, log=None) -> CoverResult:
    """Plan a gun configuration cover for the target thickness given at the mesh vertices, (V,) mm."""
    say = log or (lambda text: None)
    messages: list[str] = []
    timings: dict[str, float] = {}
    clock = time.perf_counter()
    target_v = check_vertex_target(vertex_target, surface.n_vertices)
    opts = options
    footprint_d = gun.footprint_radius(opts.desired_mm)
    if opts.spacing_mm > math.sqrt(surface.area):
        raise CoverError(f"cover: spacing_mm {opts.spacing_mm} is larger than the part (area {surface.area:.4g} mm^2, "
                         f"side about {math.sqrt(surface.area):.4g} mm); use a spacing well below the part size")
    if opts.spacing_mm > footprint_d:
        _warn(messages, f"cover: spacing_mm {opts.spacing_mm} exceeds the footprint radius {footprint_d:.3g} mm at the "
                        "desired distance; neighbouring spray cones barely overlap and the coating will be uneven")

    normals = surface.smoothed_normals(opts.normal_smoothing_mm2, opts.normal_smoothing_steps) \
        if opts.normal_smoothing_mm2 > 0 else surface.vertex_normals
    # guns
    width = opts.extension_width(gun)
    if opts.boundary == "extend" and surface.boundary_loops:
        edge = min(opts.spacing_mm, surface.mean_edge_length)
        gv, gf, gn = extend_boundary(surface.vertices, surface.faces, normals, surface.boundary_loops, width, edge)
    else:
        gv, gf, gn = surface.vertices, surface.faces, normals
    try:
        gun_pts = resample_uniform(gv, gf, gn, opts.spacing_mm, seed=opts.seed, iterations=opts.resample_iterations)
    except MeshError as error:
        raise CoverError(f"cover: cannot place guns: {error}") from None
    base, axis, area = gun_pts.points, gun_pts.normals, gun_pts.areas
    beyond = gun_pts.face_index >= surface.n_faces
    # A gun whose Voronoi cell holds no surface (where the extension folds over the part, on parts with many
    # boundary loops) would get rho = 1 / A = inf; it sprays nothing, so it goes.
    empty = ~(area > 0)
    if empty.any():
        _warn(messages, f"cover: {int(empty.sum())} of {len(base)} guns stand for no surface area (where the boundary "
                        "extension folds over the part) and were dropped")
        base, axis, area, beyond = base[~empty], axis[~empty], area[~empty], beyond[~empty]
    if len(base) < 3:
        raise CoverError(f"cover: spacing_mm {opts.spacing_mm} leaves only {len(base)} guns on the part; use a smaller spacing")

    # samples
    if opts.samples == "vertices":
        s_pos, s_normal, s_face, s_area = surface.vertices, surface.vertex_normals, surface.vertex_face, surface.vertex_areas
        s_target = target_v
    else:
        try:
            sp_pts = resample_uniform(surface.vertices, surface.faces, surface.vertex_normals,
                                      opts.sample_spacing_mm or opts.spacing_mm, seed=opts.seed + 1,
                                      iterations=opts.resample_iterations)
        except MeshError as error:
            raise CoverError(f"cover: cannot place samples: {error}") from None
        s_pos, s_normal, s_face, s_area = sp_pts.points, sp_pts.normals, sp_pts.face_index, sp_pts.areas
        s_target = np.einsum("kc,kc->k", sp_pts.barycentric, target_v[surface.faces[sp_pts.face_index]])
    s_weight = np.ones(len(s_pos))
    if opts.boundary == "exclude_band":
        s_weight[_boundary_band(surface, s_pos, width)] = 0.0
        if not s_weight.any():
            raise CoverError(f"cover: the boundary band of {width:.3g} mm covers every sample; use a smaller "
                             "boundary_width_mm")
    if not np.sum(s_weight * s_target) > 0:
        raise CoverError("cover: the target thickness is zero at every sample whose error counts")
    timings["placement"] = time.perf_counter() - clock
    say(f"  {len(base):,} guns ({int(beyond.sum()):,} beyond the boundary), {len(s_pos):,} samples")

    # pairs: cone at d_max, visibility at d_s
    clock = time.perf_counter()
    samples = SamplePoints(s_pos, s_normal, s_face, s_area)
    cone = cone_pairs(gun, guns_at(base, axis, opts.max_mm), samples)
    timings["cone_pairs"] = time.perf_counter() - clock
    clock = time.perf_counter()
    if bvh is None and opts.visibility:
        bvh = surface.bvh
    cone_ptr, cone_gun = cone.sample_ptr, cone.gun

    def pairs_at(distance):
        """(sample_ptr, pair_gun) of the cone pairs visible with the guns at `distance` (n,) mm."""
        pairs = PairList(cone_ptr, cone_gun, len(cone_gun))
        if opts.visibility:
            pairs = visible_pairs(bvh, pairs, guns_at(base, axis, distance), samples)
        return pairs.sample_ptr, pairs.gun

    sample_ptr, pair_gun = pairs_at(np.full(len(base), opts.desired_mm))
    timings["visibility"] = time.perf_counter() - clock
    n_blocked = len(cone_gun) - len(pair_gun)
    # guns that reach no sample
    reach = np.bincount(pair_gun, minlength=len(base)) > 0
    if not reach.any():
        raise CoverError("cover: no gun reaches any sample (every spray cone is empty or occluded); check the "
                         "normals' orientation, the distances and the part")
    if not reach.all():
        dropped = int((~reach).sum())
        _warn(messages, f"cover: {dropped} of {len(base)} guns reach no sample at d <= {opts.max_mm} mm (outside "
                        "every cone or occluded) and were dropped")
        keep = np.flatnonzero(reach)
        renumber = np.full(len(base), -1, dtype=np.int64)
        renumber[keep] = np.arange(len(keep))
        base, axis, area, beyond = base[keep], axis[keep], area[keep], beyond[keep]
        cone_mask = reach[cone_gun]
        counts = np.bincount(np.repeat(np.arange(len(s_pos)), np.diff(cone_ptr))[cone_mask], minlength=len(s_pos))
        cone_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        cone_gun = renumber[cone_gun[cone_mask]].astype(np.int32)
        pair_gun = renumber[pair_gun].astype(np.int32)
    unreached = int(((np.diff(sample_ptr) == 0) & (s_weight > 0)).sum())
    if unreached:
        _warn(messages, f"cover: {unreached} samples are reached by no gun; their coating stays zero")
    if len(base) < 3:
        raise CoverError(f"cover: only {len(base)} guns reach a sample; at least 3 are needed")

    clock = time.perf_counter()
    interpolation = gun_interpolation_matrix(base, axis)
    timings["gun_graph"] = time.perf_counter() - clock
    problem = CoverProblem(gun=gun, gun_base=base, gun_axis=axis, gun_area=area, sample_pos=s_pos,
                           sample_normal=s_normal, target=s_target, sample_weight=s_weight, sample_ptr=sample_ptr,
                           pair_gun=pair_gun, interpolation=interpolation, weights=opts.weights, d_s=opts.desired_mm)
    n = problem.n
    # 1-D initialisation (Sec. 2.7)
    clock = time.perf_counter()
    t0 = problem.uniform_time_density()
    if not t0 > 0:
        raise CoverError("cover: the initial uniform spray time density is not positive: the guns at the desired "
                         "distance deposit nothing on the samples")
    problem.v_s = 1.0 / t0
    x0 = np.concatenate([np.full(n, opts.desired_mm), np.full(n, t0)])
    lower = np.concatenate([np.full(n, opts.min_mm), np.full(n, TIME_FLOOR_FRACTION * t0)])
    upper = np.concatenate([np.full(n, opts.max_mm), np.full(n, np.inf)])

    def record(iteration, x, cost, h):
        stats = problem.error_stats(h)
        say(f"  LM iteration {iteration}: objective {cost:.4g}, rmse {stats['rmse_percent']:.4f} %, "
            f"max {stats['max_percent']:.4f} %")
        return stats

    def evaluate(x):
        return problem.residual(x)

    visibility_state = {"seconds": 0.0, "count": 0}

    def on_iteration(iteration, x):
        if not (opts.visibility and opts.visibility_every > 0 and iteration % opts.visibility_every == 0):
            return False
        start = time.perf_counter()
        ptr, gun_ids = pairs_at(x[:n])
        problem.set_pairs(ptr, gun_ids)
        visibility_state["seconds"] += time.perf_counter() - start
        visibility_state["count"] += 1
        return True

    result = levenberg_marquardt(evaluate, x0, lower, upper, max_iterations=opts.max_iterations, ftol=opts.ftol,
                                 inner_iterations=opts.inner_iterations, on_iteration=on_iteration, record=record)
    timings["optimisation"] = time.perf_counter() - clock - visibility_state["seconds"]
    timings["visibility"] += visibility_state["seconds"]
    d, t = result.x[:n], result.x[n:]
    heights = problem.heights(result.x)
    if not np.isfinite(heights).all() or not np.isfinite(result.x).all():
        raise CoverError("cover: the optimisation produced non-finite values (duplicate guns on samples?)")

    # the coating at the mesh vertices
    if opts.samples == "vertices":
        vertex_heights = heights
    else:
        clock = time.perf_counter()
        guns = guns_at(base, axis, d, t * area)
        vertex_samples = sample_points_at_vertices(surface)
        vertex_pairs = influence_pairs(bvh, gun, guns, vertex_samples, visibility=opts.visibility)
        vertex_heights = coating_heights(gun, guns, vertex_samples, vertex_pairs)
        timings["vertex_check"] = time.perf_counter() - clock

    initial = result.history[0]
    final = problem.error_stats(heights)
    metrics = {
        **final,
        "initial_rmse_percent": initial["rmse_percent"], "initial_max_percent": initial["max_percent"],
        "initial_mean_percent": initial["mean_percent"],
        "objective": result.cost, "initial_objective": initial["cost"],
        "iterations": result.iterations, "evaluations": result.evaluations, "stop_reason": result.message,
        "n_guns": n, "n_guns_beyond_boundary": int(beyond.sum()), "n_samples": len(s_pos),
        "n_samples_in_error": int((s_weight > 0).sum()), "n_cone_pairs": int(len(cone_gun)),
        "n_visible_pairs": int(len(problem.pair_gun)), "n_visible_pairs_initial": int(len(pair_gun)),
        "n_blocked_pairs_initial": int(n_blocked),
        "boundary": opts.boundary, "boundary_width_mm": width if opts.boundary != "none" else 0.0,
        "samples": opts.samples, "visibility_recomputed": visibility_state["count"],
        "initial_time_density_s_mm2": t0, "v_s_mm2_s": problem.v_s,
        "distance_min_mm": float(d.min()), "distance_max_mm": float(d.max()), "distance_mean_mm": float(d.mean()),
        "time_density_min_s_mm2": float(t.min()), "time_density_max_s_mm2": float(t.max()),
        "time_density_mean_s_mm2": float(t.mean()), "total_spray_time_s": float(np.sum(t * area)),
        "timings_s": timings,
    }
    if opts.samples == "resampled":
        e = (vertex_heights - target_v) / float(np.mean(target_v)) * 100.0
        metrics["vertex_check"] = {"rmse_percent": float(np.sqrt(np.mean(e**2))), "max_percent": float(np.abs(e).max()),
                                   "mean_percent": float(np.abs(e).mean())}
    return CoverResult(base=base, axis=axis, distance=d, time_density=t, area=area, beyond_boundary=beyond,
                       sample_pos=s_pos, target=s_target, heights=heights, sample_weight=s_weight,
                       vertex_heights=vertex_heights, vertex_target=target_v, history=result.history,
                       metrics=metrics, warnings=messages, pair_ptr=problem.sample_ptr, pair_gun=problem.pair_gun)
