"""Scene files: the YAML contract between users and the runner, validated with pydantic.

A scene names the workpiece (a parametric `shape` or a `mesh` file), the `target` coating, the `gun`,
a list of `tasks` and the `output`. Every mistake (unknown key, wrong type, value out of range,
missing file) becomes one SceneError whose lines name the key path, the bad value and what is
allowed. Paths inside a scene are relative to the scene file's folder.

    name: plane-raster
    workpiece: {shape: plane, size_mm: [200, 200], edge_mm: 2}     # or {mesh: part.stl, units: mm}
    target: {kind: constant, thickness_mm: 0.02}                  # gaussian: base_mm, peak_mm, sigma_mm
    gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
    tasks:
      - simulate: {raster: {standoff_mm: 100, pitch_mm: 20, speed_mm_s: 750}}
    output: {images: [coating_error, coating_height, guns]}
"""

from __future__ import annotations

import math
import typing
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, field_validator, model_validator

from .errors import SceneError
from .tasks import TASK_MODULES

SHAPES = ("plane", "saddle", "cylinder", "sphere", "interior_cylinder", "interior_sphere", "hood_small", "hood_large",
          "die_part", "lobed_plate")
IMAGE_NAMES = ("coating_error", "coating_height", "guns", "cover_distance", "cover_time_density", "convergence", "path",
               "cusp_height", "front", "isolines")
TASK_KINDS = tuple(TASK_MODULES)  # the kinds that have a task module (spraytaichi.tasks)
PLANNED_TASKS: dict = {}
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class Strict(BaseModel):
    """Base of all scene models: unknown keys are errors, no NaN/inf numbers."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Workpiece(Strict):
    """Either a parametric `shape` (with its size parameters) or a `mesh` file with `units`; `repair`
    (mesh files only) repairs the mesh on load, false refuses a mesh that needs it. `geodesics`: how every
    distance on the part is measured: `fast` (the default window solver, about 0.03 % mean error on
    saddle-rich meshes) or `exact` (exact polyhedral distances up to round-off, 1.4-2x the time on noisy
    and CAD meshes, much more on meshes with many nearly flat saddle vertices)."""

    shape: Literal[SHAPES] | None = None
    mesh: str | None = None
    units: Literal["mm", "cm", "m", "inch"] = "mm"
    repair: bool = True
    edge_mm: PositiveFloat | None = None
    size_mm: tuple[PositiveFloat, PositiveFloat] | None = None
    radius_mm: PositiveFloat | None = None
    height_mm: PositiveFloat | None = None
    draft_deg: Annotated[float, Field(ge=0, lt=90)] | None = None
    fillet_mm: PositiveFloat | None = None
    flange_mm: PositiveFloat | None = None
    corner_radius_mm: PositiveFloat | None = None
    crown_asymmetry: Annotated[float, Field(ge=-0.5, le=0.5)] | None = None
    jitter: Annotated[float, Field(ge=0, le=0.4)] = 0.0
    geodesics: Literal["fast", "exact"] = "fast"

    @model_validator(mode="after")
    def _one_source(self):
        if (self.shape is None) == (self.mesh is None):
            raise ValueError("give exactly one of 'shape' (one of " + ", ".join(SHAPES) + ") or 'mesh' (a file path)")
        if self.mesh is not None:
            used = [key for key in self.shape_params() if key != "edge_mm"] + (["edge_mm"] if self.edge_mm else [])
            if used:
                raise ValueError(f"keys {used} only apply to a parametric 'shape', not to a 'mesh' file")
        elif "repair" in self.model_fields_set:
            raise ValueError("key 'repair' only applies to a 'mesh' file (parametric shapes need no repair)")
        elif self.shape == "lobed_plate":
            used = [key for key in self.shape_params() if key != "edge_mm"] + (["jitter"] if self.jitter else [])
            if used:
                raise ValueError(f"shape 'lobed_plate' (the thesis's Sec. 4.4.6 plate, a grid) takes only edge_mm "
                                 f"(the grid step along its 240 mm bottom edge; default 1.875, 129 x 129 vertices), "
                                 f"not {used}")
        return self

    def shape_params(self) -> dict:
        """The shape parameters that were given (None ones left out)."""
        keys = ("edge_mm", "size_mm", "radius_mm", "height_mm", "draft_deg", "fillet_mm", "flange_mm", "corner_radius_mm",
                "crown_asymmetry")
        return {key: getattr(self, key) for key in keys if getattr(self, key) is not None}


class ConstantTarget(Strict):
    kind: Literal["constant"]
    thickness_mm: PositiveFloat


class GaussianTarget(Strict):
    """h = base + peak * exp(-|p - c|^2 / (2 sigma^2)), c the given centre or the surface point nearest
    the bounding-box centre (thesis Sec. 2.8)."""

    kind: Literal["gaussian"]
    base_mm: NonNegativeFloat
    peak_mm: float = Field(allow_inf_nan=False)
    sigma_mm: PositiveFloat
    center_mm: tuple[float, float, float] | None = None


class FileTarget(Strict):
    """One thickness per mesh vertex, mm: a .npy array or a text/CSV file with one number per line."""

    kind: Literal["file"]
    path: str


Target = Annotated[ConstantTarget | GaussianTarget | FileTarget, Field(discriminator="kind")]


class Gun(Strict):
    opening_angle_deg: Annotated[float, Field(gt=0, lt=90)] = 18.33
    flow_mm3_s: PositiveFloat = 300.0
    profile: Literal["uniform", "gaussian", "beta"] = "gaussian"
    profile_width_deg: PositiveFloat | None = None
    beta: Annotated[float, Field(ge=1)] = 2.0
    sticking: Literal["constant", "cos_power"] = "constant"
    sticking_fraction: Annotated[float, Field(gt=0, le=1)] = 1.0
    sticking_exponent: NonNegativeFloat = 1.0


class Raster(Strict):
    """Straight lines above the part (spraying along -z), parallel to `direction`, `pitch_mm` apart,
    at `standoff_mm` above the highest point, travelled at `speed_mm_s` and sampled every `sample_mm`.
    The lines overrun the part by `margin_mm` (default: the footprint radius at the stand-off)."""

    standoff_mm: PositiveFloat
    pitch_mm: PositiveFloat
    speed_mm_s: PositiveFloat
    direction: Literal["x", "y"] = "x"
    sample_mm: PositiveFloat = 2.0
    margin_mm: NonNegativeFloat | None = None


class SimulateTask(Strict):
    """Simulate the coating that given guns deposit at the mesh vertices and compare with the target."""

    guns_csv: str | None = None
    raster: Raster | None = None
    visibility: bool = True

    @model_validator(mode="after")
    def _one_source(self):
        if (self.guns_csv is None) == (self.raster is None):
            raise ValueError("give exactly one of 'guns_csv' (a CSV file) or 'raster' (standoff_mm, pitch_mm, speed_mm_s)")
        return self


class CoverDistance(Strict):
    """Gun distances d_s (desired, also the normaliser of Eq. 2.19/2.22) and the bounds d_min <= d <= d_max."""

    desired: PositiveFloat = 100.0
    min: PositiveFloat = 50.0
    max: PositiveFloat = 130.0

    @model_validator(mode="after")
    def _ordered(self):
        if self.min > self.max:
            raise ValueError(f"min ({self.min} mm) must not exceed max ({self.max} mm)")
        if not (self.min <= self.desired <= self.max):
            raise ValueError(f"desired ({self.desired} mm) must lie in [min, max] = [{self.min}, {self.max}] mm")
        return self


class CoverWeightsSpec(Strict):
    """C_e, C_d, C_t, C_sd of Eq. 2.13 (thesis Sec. 2.8 defaults)."""

    error: PositiveFloat = 1.0
    distance: NonNegativeFloat = 20.0
    time: NonNegativeFloat = 20.0
    regular: NonNegativeFloat = 0.008


class NormalSmoothing(Strict):
    """Implicit diffusion of the vertex normals before they become spray directions (Sec. 2.5.4)."""

    tau_mm2: NonNegativeFloat = 0.0
    steps: Annotated[int, Field(ge=0, le=100)] = 1


class CoverBoundary(Strict):
    """extend: guns also on a virtual extension of the surface (Sec. 2.5.1); exclude_band: samples within
    width_mm of the boundary do not count in the error (Sec. 3.6.3); none: neither. width_mm default: the
    footprint radius at the desired distance."""

    mode: Literal["extend", "exclude_band", "none"] = "extend"
    width_mm: PositiveFloat | None = None


class CoverTask(Strict):
    """Optimise a gun configuration cover (thesis chapter 2): one gun per spacing_mm^2 of surface."""

    distance_mm: CoverDistance = CoverDistance()
    weights: CoverWeightsSpec = CoverWeightsSpec()
    spacing_mm: PositiveFloat = 4.0
    samples: Literal["vertices", "resampled"] = "vertices"
    sample_spacing_mm: PositiveFloat | None = None
    normal_smoothing: NormalSmoothing = NormalSmoothing()
    boundary: CoverBoundary = CoverBoundary()
    visibility: bool = True
    visibility_every: Annotated[int, Field(ge=0)] = 0
    max_iterations: Annotated[int, Field(ge=0, le=1000)] = 30
    ftol: Annotated[float, Field(gt=0, lt=1)] = 1e-6
    inner_iterations: Annotated[int, Field(ge=1, le=100000)] = 200


class PolylineSeed(Strict):
    """A seed curve given as points [x, y, z] (mm) on the surface."""

    polyline: list[tuple[float, float, float]] = Field(min_length=2)


class PointSeed(Strict):
    """A seed point [x, y, z] (mm) on or near the surface."""

    point: tuple[float, float, float]


# Rounds of the velocity path's speed correction by its simulated coating. Inside rmse / max % on the bowl
# seeded at a chord: as planned 0.055 / 0.349, one round 0.038 / 0.217, two 0.030 / 0.167 (the constant path
# on the same isolines 0.038 / 0.276: two rounds are what makes the velocity path better than it there);
# about 0.5 s CPU a round. Two by default: every inside figure measured improves (session 9); the one figure
# that rises is the whole-part max on the wavy panel of test_freeform_paths_slow, 0.357 -> 0.422 -> 0.485 %
# over the rounds (constant path 0.928 %; inside 0.114 / 0.353 -> 0.056 / 0.157 %): the rim band, which the
# read leaves out, is not corrected.
SPEED_CORRECTIONS_DEFAULT = 2


class SprayPathTask(Strict):
    """A spray path along isolines of a geodesic distance (thesis Sec. 3.3-3.4, 3.6.1), simulated.

    pattern direction_parallel: isolines of the distance to `seed_curve` (a boundary side such as
    'boundary_lower', 'boundary', a polyline or a point) joined as a zigzag; contour_parallel: loops
    parallel to the boundary, concentric or (`spiral: true`) as a spiral. Isolines are `spacing_mm`
    apart, the first at first_offset * spacing from the seed. `edge_passes` extra lines run beside the
    part ('auto': enough to cover the footprint radius) and open lines overrun the boundary by
    `overrun_mm` (default: the footprint radius). method constant: the gun along the normals at
    `standoff_mm`, at `speed_mm_s` (default: the speed that lays the mean target on a plane); method
    velocity: poses and spray time densities from the cover of the previous cover task, speeds by
    Eq. 3.8. Method interval (Sec. 3.6.1, Eq. 3.10): the cover's poses, a gun speed field (constant
    `speed_mm_s`, default the speed whose intervals average `spacing_mm`; or with `speed_limits_mm_s`
    [min, max] the velocity-adapted speeds of the isotropic path clipped to that range; or with
    `speed_field` (RobotSpeedField) clipped to the range and to the robot's joint-speed limits along
    that path) and isolines whose interval is 1 / (v t_M). Method error_controlled (Sec. 3.6.2, Eq. 3.11): the constant path,
    then `error_control.iterations` updates of its interval by the coating error. The moving gun is
    simulated in steps of `sample_mm`. Metrics are reported for the whole part and for the vertices at
    least `error_band_mm` (default: the footprint radius) from the boundary. `seed_curve: from_optimisation`
    takes the seed curve chosen by an earlier isoline_optimisation task. The rim blend (`rim_blend`) sets
    the spray weights of the overruns and edge passes beside the part by the coverage the part already
    gets (least squares against the target over the whole part; see spraytaichi.paths.rim_blend), each
    weight keeping the gun speed beside the part inside the path's speed range: `speed_limits_mm_s`, the
    `speed_field`'s range and the robot's limits along the path, or, for paths without limits,
    [v_min / f, f v_max] over the path's own speeds v on the part at full spray (the closing loop of a
    spiral, which speeds up to lay less, counts at its unweighted speed), f = `rim_blend_speed_factor`
    (default 2; 1: beside the part only speeds the path runs on the part). `rim_blend: true` runs it for
    every method, `false` for none; `auto` (the default) runs it for every method without a `speed_field`
    (constant and interval at one speed included: the blend sets the gun speed beside the part only, so
    they keep their one speed over the part) and leaves it off with a `speed_field` (beside a robot's
    limits it makes the held coating worse). The report's path facts say which (`rim_blend`: "on", "off",
    "auto: on", "auto: off"). Method velocity only: `speed_corrections` rounds (default 2; 0: the path as
    planned) each scale the gun speed at every path point by the simulated coating over the target read
    through that point's footprint over the vertices at least the error band inside (clipped to a factor
    within [0.8, 1.25] per round) and simulate again (spraytaichi.paths.spray_path.coating_speed_factors);
    the report's metrics list each round's (speed_corrections).
    """

    class ErrorControl(Strict):
        """Sec. 3.6.2: `iterations` updates omega <- omega bar(h / h_target) (Eq. 3.11); the ratio smoothed
        by geodesic Gaussian convolution of `smoothing_radius_mm` (none: unsmoothed); the update taken
        at least `band_mm` (default: the footprint radius) inside the boundary and filled into the band
        from there; `measured`: a thickness CSV of the constant path sprayed on the real part (per vertex,
        or x_mm,y_mm,z_mm,thickness_mm points) that replaces the first simulation."""

        iterations: Annotated[int, Field(ge=1, le=50)] = 2
        smoothing_radius_mm: PositiveFloat | None = None
        band_mm: NonNegativeFloat | None = None
        measured: str | None = None

    pattern: Literal["direction_parallel", "contour_parallel"] = "direction_parallel"
    seed_curve: str | PolylineSeed | PointSeed = "boundary_lower"
    spiral: bool = False
    spacing_mm: PositiveFloat = 10.0
    first_offset: Annotated[float, Field(ge=0, le=1)] = 0.5
    edge_passes: Annotated[int, Field(ge=0, le=50)] | Literal["auto"] = "auto"
    overrun_mm: NonNegativeFloat | None = None
    method: Literal["constant", "velocity", "interval", "error_controlled"] = "constant"
    standoff_mm: PositiveFloat = 100.0
    speed_mm_s: PositiveFloat | None = None
    speed_limits_mm_s: tuple[PositiveFloat, PositiveFloat] | None = None
    speed_field: RobotSpeedField | None = None
    error_control: ErrorControl | None = None
    sample_mm: PositiveFloat = 1.0
    smoothing_radius_mm: PositiveFloat | None = None
    visibility: bool = True
    error_band_mm: NonNegativeFloat | None = None
    rim_blend: bool | Literal["auto"] = "auto"
    rim_blend_speed_factor: Annotated[float, Field(ge=1.0, le=10.0)] = 2.0
    speed_corrections: Annotated[int, Field(ge=0, le=10)] = SPEED_CORRECTIONS_DEFAULT

    @model_validator(mode="after")
    def _method_keys(self):
        if "speed_corrections" in self.model_fields_set and self.method != "velocity":
            raise ValueError(f"key 'speed_corrections' only applies to method 'velocity', not {self.method!r}")
        if self.error_control is not None and self.method != "error_controlled":
            raise ValueError(f"key 'error_control' only applies to method 'error_controlled', not {self.method!r}")
        if self.speed_limits_mm_s is not None:
            if self.method != "interval":
                raise ValueError(f"key 'speed_limits_mm_s' only applies to method 'interval', not {self.method!r}")
            if self.speed_limits_mm_s[0] > self.speed_limits_mm_s[1]:
                raise ValueError(f"speed_limits_mm_s must be [min, max] with min <= max, got {list(self.speed_limits_mm_s)}")
            if self.speed_mm_s is not None:
                raise ValueError("give either speed_mm_s (a constant speed) or speed_limits_mm_s, not both")
        if self.speed_field is not None:
            if self.method != "interval":
                raise ValueError(f"key 'speed_field' only applies to method 'interval', not {self.method!r}")
            if self.speed_mm_s is not None or self.speed_limits_mm_s is not None:
                raise ValueError("give one of speed_mm_s, speed_limits_mm_s and speed_field, not several")
        if self.method == "error_controlled" and self.error_control is None:
            self.error_control = SprayPathTask.ErrorControl()
        return self


class MillingTask(Strict):
    """A ball-end finishing path of bounded cusp height, simulated (thesis Sec. 3.5).

    A ball of radius `tool_radius_mm` should leave cusps of at most `cusp_height_mm` (h_0). pattern
    direction_parallel: a zigzag of the isolines of the distance to `seed_curve` (a boundary side, a
    polyline or a point); contour_parallel: loops round the seed (default the boundary; a point seed
    with `spiral: true` gives a spiral from that point, Fig. 3.10). metric cusp_adapted: isolines of the
    Eq. 3.5 anisotropic distance at increment 1 (the interval follows the curvature across the path);
    isotropic: isolines `spacing_mm` apart (default: the spacing that meets h_0 by Eq. 3.3 at the most
    convex point). The first isoline lies first_offset intervals from the seed (a spiral from a point
    starts at the point: 0.75 keeps its first turns near one interval apart). The milling is simulated with ball positions every `sample_mm` along the
    path; the material left is reported up to `cap_mm` (default min(r / 5, 10 h_0)). `seam_passes`
    (default true): a pass along each seam of the distance field (where two fronts of isolines meet at
    an angle and their corners leave holes wider than one interval), after the isolines. `centre_passes`
    (default true): a pass along the middle of every hole the milling simulation finds inside the last
    loops (the distance maximum inside the last loop round a boundary, where the cusp exceeds 1.1 h_0),
    after the seam passes; a path without such a hole is unchanged. `exact_statistic` (default false): the
    maxima between segments (ridge_*) from the exact ridge heights (a ball swept along the path, the apexes
    of the ridges found by bisection) instead of face samples a quarter interval apart, which read the
    sharp ridges up to 44 % low; it costs 3-5x the statistic's time. `cusp_iterations` (metric
    cusp_adapted; default None: paths.milling_feedback.DEFAULT_ITERATIONS = 2): closed-loop corrections of
    the interval, each measuring the exact ridge heights of the path and narrowing the local interval by
    sqrt(1.05 h_0 / h) where a ridge h exceeds 1.05 h_0 (widening it by sqrt(h_0 / h) where h is below
    0.8 h_0), then planning again; then short closing passes through what is still above 1.08 h_0 (up to
    two measured rounds). 0 plans by Eq. 3.5 alone. Each round costs one exact statistic (and a plan).
    """

    tool_radius_mm: PositiveFloat
    cusp_height_mm: PositiveFloat
    pattern: Literal["direction_parallel", "contour_parallel"] = "direction_parallel"
    seed_curve: str | PolylineSeed | PointSeed = "boundary_lower"
    spiral: bool = False
    metric: Literal["isotropic", "cusp_adapted"] = "cusp_adapted"
    spacing_mm: PositiveFloat | None = None
    first_offset: Annotated[float, Field(ge=0, le=1)] = 0.5
    sample_mm: PositiveFloat = 0.5
    cap_mm: PositiveFloat | None = None
    seam_passes: bool = True
    centre_passes: bool = True
    exact_statistic: bool = False
    cusp_iterations: Annotated[int, Field(ge=0, le=10)] | None = None

    @model_validator(mode="after")
    def _spacing_for_isotropic(self):
        if self.cusp_iterations and self.metric != "cusp_adapted":
            raise ValueError(f"cusp_iterations ({self.cusp_iterations}) applies to metric 'cusp_adapted' only (the "
                             "correction scales the Eq. 3.5 metric)")
        if self.spacing_mm is not None and self.metric != "isotropic":
            raise ValueError("spacing_mm applies to metric 'isotropic' only (the 'cusp_adapted' metric sets the "
                             "interval from the curvature)")
        if self.cusp_height_mm >= self.tool_radius_mm:
            raise ValueError(f"cusp_height_mm ({self.cusp_height_mm:g}) must be smaller than tool_radius_mm "
                             f"({self.tool_radius_mm:g})")
        return self


class IsolineWeights(Strict):
    """c_#, c_kn, c_kg of Eq. 4.10: the weights of the number of isolines and of their summed absolute normal
    and geodesic curvature (rad) in the weighted sum that chooses the seed."""

    count: NonNegativeFloat = 1.0
    normal_curvature: NonNegativeFloat = 1.0
    geodesic_curvature: NonNegativeFloat = 1.0

    def as_array(self):
        import numpy as np

        return np.array([self.count, self.normal_curvature, self.geodesic_curvature])


class MedialAxisPruningSpec(Strict):
    """Pruning of the medial axis (geodesic.MedialAxisPruning): rule 'slope', threshold >= 0."""

    rule: Literal["slope"] = "slope"
    threshold: NonNegativeFloat = 0.5


class ContourObjectiveWeights(Strict):
    """c_kg, c_top, c_grad, c_iso of Eq. 4.9 (the thesis's 100 / 30 / 300 / 1 by default)."""

    kg: NonNegativeFloat = 100.0
    top: NonNegativeFloat = 30.0
    grad: NonNegativeFloat = 300.0
    iso: NonNegativeFloat = 1.0


DIRECTION_KEYS = ("sample_points", "directions", "refinement_directions", "radius_mm", "curvature_group", "weights")
CONTOUR_KEYS = ("pruning", "objective_weights", "budget", "population")


class IsolineOptimisationTask(Strict):
    """Isoline optimisation (thesis chapter 4). Mode direction (Sec. 4.5): the seed curve of direction-parallel
    paths is the bisector of two surface points, found by grid search: `sample_points` points spread by Turk
    re-sampling, for each a geodesic semicircle of `radius_mm` (default half the sample spacing) sampled
    in `directions` directions plus `refinement_directions` around its Pareto-optimal ones; isolines
    `spacing_mm` apart, curvatures summed in groups of `curvature_group` before the absolute value. The
    seed is chosen by the weighted sum of `weights` (Eq. 4.10), or with `pareto: true` as the balanced
    member of the Pareto set. A later spray_path or milling task takes it with `seed_curve: from_optimisation`.
    Mode contour (Sec. 4.4): the boundary's medial axis (pruned by `pruning`) carries node weights that
    shape a contour-parallel depth function; CMA-ES minimises Eq. 4.9 with `objective_weights` in `budget`
    evaluations, or with `pareto: true` MO-CMA-ES with `population` individuals finds the Pareto set of
    (f_kg, f_top, f_grad, f_iso) in `budget` evaluations and its balanced member is chosen; isolines are
    drawn `spacing_mm` apart. A later contour_parallel spray_path with `seed_curve: from_optimisation`
    follows the isolines of the optimised depth."""

    mode: Literal["direction", "contour"] = "direction"
    spacing_mm: PositiveFloat = 10.0
    sample_points: Annotated[int, Field(ge=1, le=10000)] = 33
    directions: Annotated[int, Field(ge=1, le=360)] = 20
    refinement_directions: Annotated[int, Field(ge=0, le=360)] = 20
    radius_mm: PositiveFloat | None = None
    curvature_group: Annotated[int, Field(ge=1, le=100)] = 3
    weights: IsolineWeights = IsolineWeights()
    pareto: bool = False
    pruning: MedialAxisPruningSpec = MedialAxisPruningSpec()
    objective_weights: ContourObjectiveWeights = ContourObjectiveWeights()
    budget: Annotated[int, Field(ge=1, le=10_000_000)] = 2000
    population: Annotated[int, Field(ge=2, le=10000)] = 250

    @model_validator(mode="after")
    def _mode_keys(self):
        given = self.model_fields_set
        other = DIRECTION_KEYS if self.mode == "contour" else CONTOUR_KEYS
        wrong = [key for key in other if key in given]
        if wrong:
            raise ValueError(f"keys {wrong} do not apply to mode '{self.mode}' (mode direction: "
                             f"{', '.join(DIRECTION_KEYS)}; mode contour: {', '.join(CONTOUR_KEYS)})")
        chosen_by = "objective_weights" if self.mode == "contour" else "weights"
        if self.pareto and chosen_by in given:
            raise ValueError(f"give either {chosen_by} (the weighted sum chooses the "
                             f"{'weights' if self.mode == 'contour' else 'seed'}) or pareto: true (the balanced "
                             "member of the Pareto set), not both")
        if self.mode == "contour" and "population" in given and not self.pareto:
            raise ValueError("key 'population' (the MO-CMA-ES population) only applies with pareto: true")
        if self.mode == "contour" and self.pareto and self.budget < self.population:
            raise ValueError(f"budget ({self.budget}) must be at least the population ({self.population}): "
                             "every individual is evaluated once at the start")
        return self


PLACEMENT_METHODS = ("regular_sampling", "lhs", "mo_cma_es_rs", "mo_cma_es_lhs", "cma_es", "mu_plus_lambda",
                     "nelder_mead", "gradient_fd", "gradient_rs")


class PlacementToolPath(Strict):
    """The tool path, re-sampled to about n_poses poses (thesis: 3,714). source raster: a zigzag raster
    over the workpiece (standoff_mm, pitch_mm, speed_mm_s); from_spray_path: the gun poses and time
    stamps of the latest earlier spray_path task (the switch points between impact and non-impact
    moves are kept as poses, so there may be a few more). roll_deg: rotations of the gun about its spray
    axis to search (Sec. 5.3.4, a symmetric cone): the placement search runs once per angle, the best
    confirmed placement wins. `tool_path: from_spray_path` is short for {source: from_spray_path}."""

    source: Literal["raster", "from_spray_path"] = "raster"
    n_poses: Annotated[int, Field(ge=2, le=200000)] = 3714
    standoff_mm: PositiveFloat = 200.0
    pitch_mm: PositiveFloat = 50.0
    speed_mm_s: PositiveFloat = 500.0
    roll_deg: list[float] = Field(default_factory=lambda: [0.0], min_length=1, max_length=36)

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, data):
        if isinstance(data, str):
            if data not in ("raster", "from_spray_path"):
                raise ValueError(f"tool_path must be 'raster', 'from_spray_path' or a mapping, got {data!r}")
            return {"source": data}
        return data

    @model_validator(mode="after")
    def _raster_keys(self):
        raster_only = sorted(set(self.model_fields_set) & {"standoff_mm", "pitch_mm", "speed_mm_s"})
        if self.source == "from_spray_path" and raster_only:
            raise ValueError(f"keys {raster_only} only apply to source 'raster'; from_spray_path takes the "
                             "spray path's own stand-off and speeds")
        return self


class PlacementExecution(Strict):
    """The executed-coating check of a placement on a from_spray_path tool path: the final joint
    trajectory (joint speeds capped by the robot's limits) is sampled at `controller_rate_hz`, its
    TCP path simulated with the deposition kernels and compared with the planned coating; the RAPID
    module switches the gun through the digital output `gun_signal` and names `tool_name` / `wobj_name`."""

    check: bool = True
    controller_rate_hz: Annotated[float, Field(gt=0, le=10000)] = 250.0
    gun_signal: str = Field(default="doSpray", pattern=r"^[A-Za-z][A-Za-z0-9_]{0,31}$")
    tool_name: str = Field(default="tSprayGun", pattern=r"^[A-Za-z][A-Za-z0-9_]{0,31}$")
    wobj_name: str = Field(default="wobjPart", pattern=r"^[A-Za-z][A-Za-z0-9_]{0,31}$")
    zone: Literal["fine", "z0", "z1", "z5", "z10"] = "z1"


class PlacementWeights(Strict):
    """lambda_l, lambda_alpha, lambda_c of Eq. 5.34 (thesis defaults)."""

    joint_limits: NonNegativeFloat = 0.0005
    acceleration: NonNegativeFloat = 0.002
    condition: NonNegativeFloat = 5e-8


class PlacementBudgets(Strict):
    """Sizes and budgets of the placement methods (thesis Sec. 5.5-5.7 defaults)."""

    lhs_samples: Annotated[int, Field(ge=1, le=10000000)] = 5000
    cma_max_evaluations: Annotated[int, Field(ge=1, le=10000000)] = 9000
    cma_design_samples: Annotated[int, Field(ge=0, le=10000000)] = 3000  # 0: start from the best LHS point
    cma_starts: Annotated[int, Field(ge=1, le=1000)] = 12
    cma_first_round: Annotated[int, Field(ge=1, le=10000000)] = 120
    es_mu: Annotated[int, Field(ge=1, le=10000)] = 25
    es_lambda: Annotated[int, Field(ge=1, le=100000)] = 50
    es_generations: Annotated[int, Field(ge=1, le=100000)] = 50
    nelder_mead_max_evaluations: Annotated[int, Field(ge=1, le=10000000)] = 1500
    gradient_max_iterations: Annotated[int, Field(ge=1, le=100000)] = 50
    mo_kernels: Annotated[int, Field(ge=1, le=1000)] = 25
    mo_iterations: Annotated[int, Field(ge=1, le=100000)] = 50


class PlacementTask(Strict):
    """Workpiece placement in the robot cell (thesis Sec. 5.5-5.7): methods run in this list's order
    after the sampling methods; tool is a 4x4 flange->TCP file (m) or the robot's default gun."""

    robot: Literal["irb4600"] = "irb4600"
    tool: str | None = None
    tool_path: PlacementToolPath = PlacementToolPath()
    execution: PlacementExecution = PlacementExecution()
    weights: PlacementWeights = PlacementWeights()
    reduction: Literal["distance_ball", "ball_intersection", "obstacle_aware"] = "obstacle_aware"
    grid: tuple[Annotated[int, Field(ge=2, le=200)], Annotated[int, Field(ge=2, le=200)],
                Annotated[int, Field(ge=2, le=200)]] = (36, 36, 30)
    healpix_nside: Annotated[int, Field(ge=1, le=16)] = 2
    methods: list[Literal[PLACEMENT_METHODS]] = Field(default_factory=lambda: list(PLACEMENT_METHODS), min_length=1)
    budgets: PlacementBudgets = PlacementBudgets()
    start_step_mm: PositiveFloat = 50.0
    start_step_deg: PositiveFloat = 5.0
    min_height_mm: float = 0.0
    max_tilt_deg: Annotated[float, Field(ge=0, le=180)] = 90.0
    collisions: bool = True
    clearance_margin_mm: NonNegativeFloat = 10.0
    workers: Annotated[int, Field(ge=1, le=256)] | None = None
    plots: bool = True
    images: bool = True


RELAXATION_MODES = ("workpiece", "path_following", "combined", "coating")
RELAXATION_MODES_BUILT = ("workpiece", "path_following", "combined", "coating")


class WorkpiecePose(Strict):
    """A workpiece pose M_T_P in the robot base frame: translation (m) and roll, pitch, yaw (deg) about the
    fixed x, y, z axes (R = Rz(yaw) Ry(pitch) Rx(roll))."""

    xyz_m: tuple[float, float, float]
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)


class RobotSpeedField(Strict):
    """spray_path method interval's gun speed field from the robot (end of thesis Sec. 3.6.1): the gun
    poses of the first isotropic path (the cover's poses) as a tool path of about n_poses poses, turned
    by roll_deg about the spray axis, carried into the robot's base frame by workpiece_pose; the speed
    at each path point is its Eq. 3.8 speed clipped to [min, min(max, the robot's joint-speed limit
    there)] of speed_range_mm_s. tool: a 4x4 flange->TCP file (m) or the robot's default gun.
    envelope_radius_mm: the robot's limits enter as their smooth lower envelope over balls of this
    radius (paths.interval.speed_lower_envelope; none: clipped as they are, with their jumps);
    rounds: that many times the limits are measured again along the path planned from the field and
    the field lowered where that path asks more than the robot can do. hold: the final path's speeds are
    lowered to the limits measured along it and the time lost there taken back beside it, within a
    footprint along the pass (paths.interval.held_speeds), so that the robot can run the path as planned
    (false: the planned speeds, which the robot may not hold everywhere). Either way the report gives the
    coating as the robot holds the path (metrics.held: its speeds capped by those limits)."""

    robot: Literal["irb4600"] = "irb4600"
    workpiece_pose: WorkpiecePose
    tool: str | None = None
    roll_deg: float = 0.0
    speed_range_mm_s: tuple[PositiveFloat, PositiveFloat]
    n_poses: Annotated[int, Field(ge=2, le=200000)] = 3714
    envelope_radius_mm: PositiveFloat | None = None
    rounds: Annotated[int, Field(ge=0, le=10)] = 0
    hold: bool = False

    @model_validator(mode="after")
    def _range(self):
        if self.speed_range_mm_s[0] > self.speed_range_mm_s[1]:
            raise ValueError(f"speed_range_mm_s must be [min, max] with min <= max, got {list(self.speed_range_mm_s)}")
        return self


class RelaxationWeightsSpec(Strict):
    """lambda of Eq. 5.44 (thesis Sec. 5.8.3) and of the path-following terms (Sec. 5.9.1)."""

    acceleration: NonNegativeFloat = 0.1
    condition: NonNegativeFloat = 1e-3
    collision: NonNegativeFloat = 0.1
    joint_limits: NonNegativeFloat = 1.0
    workpiece_rotation: NonNegativeFloat = 1e6
    workpiece_translation: NonNegativeFloat = 0.01
    path_rotation: NonNegativeFloat = 1000.0
    path_translation: NonNegativeFloat = 0.01
    coating: NonNegativeFloat = 1e6


class RelaxationTask(Strict):
    """Relaxed manipulator-path optimisation (thesis Sec. 5.8, 5.9.2): B-spline joint path, L-BFGS-B.

    mode 'workpiece' (Sec. 5.8), 'path_following' (Sec. 5.9.2, needs workpiece_pose) or 'combined'
    (Sec. 5.9.1: path and placement together, from workpiece_pose or the base frame's identity as in the
    thesis); workpiece_pose: an explicit pose, or 'placement' for the result of an earlier placement
    task in the scene (in mode 'workpiece' it gives the initial path: the rigid IK path there).
    rotation_distance: 'full' orientation distance, or 'spray_direction' only (a symmetric spray cone,
    Fig. 5.21: the turn about the spray axis is free); mode 'coating' (Sec. 5.9.3, first version): the
    'path_following' fit at workpiece_pose, then its time line reparametrised (the rate ds/dt a B-spline
    with control values in rate_bounds) to minimise the coating error against the scene's target on the
    interior (coating_band_mm from the boundary; default one footprint radius at the stand-off), poses
    fixed; then (coating_variables 'path_and_rate', Sec. 5.9.3 in full) the joint path, the rate and,
    with coating_pose, the workpiece pose together (coating_path_evaluations L-BFGS-B evaluations in
    coating_rounds runs, the pair list rebuilt between them; lambda_a,wt lowered to
    coating_path_translation, the thesis's 1e-3); pose_scaling: the variable scaling of the combined
    mode, mm and rad per unit of the pose variables (the thesis's 80 and 0.5). coating_check: simulate the
    coating of the given tool path and of the final path (Fig. 5.13's comparison)."""

    mode: Literal[RELAXATION_MODES] = "workpiece"
    robot: Literal["irb4600"] = "irb4600"
    tool: str | None = None
    tool_path: PlacementToolPath = PlacementToolPath()
    weights: RelaxationWeightsSpec = RelaxationWeightsSpec()
    placement_weights: PlacementWeights = PlacementWeights()
    control_points: Annotated[int, Field(ge=4, le=100000)] = 371
    quadrature_points: Annotated[int, Field(ge=2, le=200000)] = 1238
    collision_points: Annotated[int, Field(ge=2, le=200000)] = 371
    wrist_grid: tuple[Annotated[int, Field(ge=1, le=100)], Annotated[int, Field(ge=1, le=100)],
                      Annotated[int, Field(ge=1, le=100)]] = (5, 9, 5)
    initial_configuration_deg: tuple[float, float, float, float, float, float] | None = None
    max_evaluations: Annotated[int, Field(ge=1, le=1000000)] = 300
    fallback: bool = True
    fallback_max_evaluations: Annotated[int, Field(ge=1, le=1000000)] = 300
    workpiece_pose: WorkpiecePose | Literal["placement"] | None = None
    rotation_distance: Literal["full", "spray_direction"] = "full"
    pose_scaling: tuple[PositiveFloat, PositiveFloat] = (80.0, 0.5)
    coating_check: bool = False
    rate_bounds: tuple[PositiveFloat, PositiveFloat] = (0.1, 10.0)
    coating_band_mm: NonNegativeFloat | None = None
    coating_max_evaluations: Annotated[int, Field(ge=1, le=1000000)] = 300
    coating_variables: Literal["rate", "path_and_rate"] = "path_and_rate"
    coating_pose: bool = False
    coating_path_translation: NonNegativeFloat = 1e-3
    coating_path_evaluations: Annotated[int, Field(ge=1, le=1000000)] = 300
    coating_rounds: Annotated[int, Field(ge=1, le=100)] = 3
    min_height_mm: float = 0.0
    max_tilt_deg: Annotated[float, Field(ge=0, le=180)] = 90.0
    clearance_margin_mm: NonNegativeFloat = 10.0
    plots: bool = True
    images: bool = True

    @model_validator(mode="after")
    def _built_modes(self):
        if self.mode not in RELAXATION_MODES_BUILT:
            raise ValueError(f"relaxation mode '{self.mode}' is not built yet (built: "
                             + ", ".join(RELAXATION_MODES_BUILT) + "; not built yet: "
                             + ", ".join(m for m in RELAXATION_MODES if m not in RELAXATION_MODES_BUILT) + ")")
        if self.mode in ("path_following", "coating") and self.workpiece_pose is None:
            raise ValueError(f"relaxation mode '{self.mode}' needs a workpiece_pose " + "({xyz_m: [...], rpy_deg: "
                             "[...]} or 'placement')")
        if self.quadrature_points > self.tool_path.n_poses or self.collision_points > self.tool_path.n_poses:
            raise ValueError(f"quadrature_points and collision_points must not exceed tool_path.n_poses "
                             f"({self.tool_path.n_poses})")
        return self


class TaskEntry(Strict):
    """One task: a mapping with a single key naming the task kind."""

    simulate: SimulateTask | None = None
    cover: CoverTask | None = None
    spray_path: SprayPathTask | None = None
    placement: PlacementTask | None = None
    milling: MillingTask | None = None
    relaxation: RelaxationTask | None = None
    isoline_optimisation: IsolineOptimisationTask | None = None

    @model_validator(mode="before")
    @classmethod
    def _known_kind(cls, data):
        if isinstance(data, dict):
            for key in data:
                if key in PLANNED_TASKS:
                    raise ValueError(f"task '{key}' ({PLANNED_TASKS[key]}) is not available in this version; "
                                     "available task kinds: " + ", ".join(TASK_KINDS))
        return data

    @model_validator(mode="after")
    def _exactly_one(self):
        given = [name for name in type(self).model_fields if getattr(self, name) is not None]
        if len(given) != 1:
            raise ValueError("each task is a mapping with exactly one key, the task kind (available: "
                             + ", ".join(TASK_KINDS) + ")")
        if given[0] not in TASK_MODULES:
            raise ValueError(f"task kind '{given[0]}' has no task module in spraytaichi.tasks")
        return self

    @property
    def kind(self) -> str:
        return next(name for name in type(self).model_fields if getattr(self, name) is not None)

    @property
    def spec(self) -> BaseModel:
        return getattr(self, self.kind)


class Output(Strict):
    images: list[Literal[IMAGE_NAMES]] = list(IMAGE_NAMES)
    width_px: Annotated[int, Field(ge=200, le=8000)] = 1200
    height_px: Annotated[int, Field(ge=200, le=8000)] = 900
    csv: bool = True


class Compute(Strict):
    """Where parallel work runs (placement evaluations): `scheduler`, the address of an existing Dask
    scheduler (e.g. tcp://10.0.0.5:8786); without it a local cluster (CLI --workers, the placement
    task's `workers`)."""

    scheduler: str | None = Field(default=None, min_length=1)


class Scene(Strict):
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    description: str | None = None
    random_seed: int = 0
    arch: Literal["cpu", "cuda"] | None = None
    workpiece: Workpiece
    target: Target
    gun: Gun = Gun()
    tasks: list[TaskEntry] = Field(min_length=1)
    output: Output = Output()
    compute: Compute = Compute()
    # one line per renamed key found in the file (the old name still works for this release)
    _deprecations: list[str] = PrivateAttr(default_factory=list)

    @property
    def deprecations(self) -> list[str]:
        return list(self._deprecations)

    @model_validator(mode="after")
    def _optimised_seed_after_optimisation(self):
        for index, task in enumerate(self.tasks):
            if task.kind in ("spray_path", "milling") and task.spec.seed_curve == "from_optimisation":
                if not any(earlier.kind == "isoline_optimisation" for earlier in self.tasks[:index]):
                    raise ValueError(f"tasks.{index}.{task.kind}.seed_curve: 'from_optimisation' needs an "
                                     "'isoline_optimisation' task before this one")
        return self

    @field_validator("tasks", mode="before")
    @classmethod
    def _tasks_list(cls, value):
        if not isinstance(value, list):
            raise ValueError("tasks must be a list, e.g. '- simulate: {...}'")
        return value


def _allowed_keys(loc: tuple) -> list[str] | None:
    """Field names allowed at the mapping that holds loc[-1], found by walking the models."""
    model: typing.Any = Scene
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        if isinstance(model, type) and issubclass(model, BaseModel) and part in model.model_fields:
            model = _unwrap_model(model.model_fields[part].annotation)
        elif model is not None:
            # a discriminated-union tag such as 'constant' in ('target', 'constant', ...)
            members = [m for m in _union_models(model)
                       if "kind" in m.model_fields and part in typing.get_args(m.model_fields["kind"].annotation)]
            model = members[0] if members else None
    if isinstance(model, type) and issubclass(model, BaseModel):
        return sorted(model.model_fields)
    return None


def _union_models(annotation) -> list:
    found = []
    for arg in typing.get_args(annotation):
        found += _union_models(arg) if typing.get_args(arg) else ([arg] if isinstance(arg, type) and issubclass(arg, BaseModel) else [])
    return found


def _unwrap_model(annotation):
    """The BaseModel class inside Optional[...] / list[...] / Annotated[...], or the union itself."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    models = _union_models(annotation)
    if len(models) == 1:
        return models[0]
    return annotation if models else None


def format_validation_error(error: ValidationError, source: str) -> str:
    """One line per problem: key path, what is wrong, the bad value."""
    lines = []
    for item in error.errors():
        loc = tuple(item["loc"])
        # drop the union tag pydantic puts after 'target' (target.constant.thickness_mm -> target.thickness_mm)
        shown_loc = loc[:1] + loc[2:] if loc[:1] == ("target",) and len(loc) > 2 else loc
        path = ".".join(str(part) for part in shown_loc) or "(top level)"
        if item["type"] == "extra_forbidden":
            allowed = _allowed_keys(loc)
            hint = f"; allowed keys here: {', '.join(allowed)}" if allowed else ""
            lines.append(f"{path}: unknown key{hint}")
            continue
        message = item["msg"].removeprefix("Value error, ")
        value = item.get("input")
        shown = "" if isinstance(value, dict) or item["type"] == "missing" else f" (got {value!r})"
        lines.append(f"{path}: {message}{shown}")
    return f"{source}: invalid scene:\n  " + "\n  ".join(lines)


RENAMED_KEYS = {  # key path (a task kind for task keys) -> (old name, new name); old names work for one release
    "": ("seed", "random_seed"),
    "spray_path": ("seed", "seed_curve"),
}


def rename_deprecated_keys(data: dict) -> tuple[dict, list[str]]:
    """A copy of the scene data with renamed keys under their new names, and one note per rename.
    A mapping that holds both the old and the new name is left as it is (validation then names the
    unknown old key)."""
    data, notes = dict(data), []

    def rename(mapping: dict, where: str, old: str, new: str) -> dict:
        if old in mapping and new not in mapping:
            mapping = dict(mapping)
            mapping[new] = mapping.pop(old)
            notes.append(f"{where}{old}: this key is now called '{new}'; the old name is deprecated and will be "
                         "removed in the next release")
        return mapping

    old, new = RENAMED_KEYS[""]
    data = rename(data, "", old, new)
    tasks = data.get("tasks")
    if isinstance(tasks, list):
        data["tasks"] = list(tasks)
        for index, task in enumerate(tasks):
            if not isinstance(task, dict):
                continue
            for kind, (old, new) in RENAMED_KEYS.items():
                if kind and isinstance(task.get(kind), dict):
                    data["tasks"][index] = {**task, kind: rename(task[kind], f"tasks.{index}.{kind}.", old, new)}
    return data, notes


def parse_scene(data: object, source: str = "scene") -> Scene:
    """Validate a scene given as plain data (e.g. yaml.safe_load output). Renamed keys are accepted
    under their old names and listed in Scene.deprecations."""
    if not isinstance(data, dict):
        raise SceneError(f"{source}: a scene must be a mapping with keys name, workpiece, target, gun, tasks, output")
    data, notes = rename_deprecated_keys(data)
    try:
        scene = Scene.model_validate(data)
    except ValidationError as error:
        raise SceneError(format_validation_error(error, source)) from None
    scene._deprecations = notes
    return scene


def load_scene(path: str | Path, data: dict | None = None) -> tuple[Scene, Path]:
    """Read and validate a scene file; returns (scene, folder that relative paths refer to). data: the
    scene's content to use instead of the file's (a variant of it, `spraytaichi study sweep`); its
    relative paths still refer to the file's folder.

    Files named in the scene (mesh, guns_csv, target file) are checked to exist here, so a typo fails
    before any computation.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"scene file not found: {path.resolve()}")
    if data is None:
        data = read_scene_data(path)
    scene = parse_scene(data, str(path))
    base = path.resolve().parent
    check_files(scene, base, str(path))
    return scene, base


def read_scene_data(path: Path) -> object:
    """The plain data of a scene file (yaml.safe_load), or SceneError when it is not valid YAML."""
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise SceneError(f"{path}: not valid YAML: {error}") from None


def check_files(scene: Scene, base: Path, source: str) -> None:
    """Raise SceneError naming the key and the full path of every referenced file that is missing."""
    referenced = []
    if scene.workpiece.mesh is not None:
        referenced.append(("workpiece.mesh", scene.workpiece.mesh))
    if isinstance(scene.target, FileTarget):
        referenced.append(("target.path", scene.target.path))
    for index, task in enumerate(scene.tasks):
        if task.kind == "simulate" and task.simulate.guns_csv is not None:
            referenced.append((f"tasks.{index}.simulate.guns_csv", task.simulate.guns_csv))
        if task.kind == "placement" and task.placement.tool is not None:
            referenced.append((f"tasks.{index}.placement.tool", task.placement.tool))
        if task.kind == "spray_path" and task.spray_path.speed_field is not None and task.spray_path.speed_field.tool:
            referenced.append((f"tasks.{index}.spray_path.speed_field.tool", task.spray_path.speed_field.tool))
    missing = [f"{key}: file not found: {resolve(base, name)}" for key, name in referenced if not resolve(base, name).is_file()]
    if missing:
        raise SceneError(f"{source}: invalid scene:\n  " + "\n  ".join(missing))


def resolve(base: Path, name: str) -> Path:
    """A scene path: absolute as given, else relative to the scene file's folder."""
    candidate = Path(name).expanduser()
    return candidate if candidate.is_absolute() else base / candidate


def gun_model_kwargs(gun: Gun) -> dict:
    """Keyword arguments of spraytaichi.deposition.gun.GunModel for a scene's gun section."""
    return {
        "opening_angle": math.radians(gun.opening_angle_deg),
        "flow": gun.flow_mm3_s,
        "profile": gun.profile,
        "profile_width": None if gun.profile_width_deg is None else math.radians(gun.profile_width_deg),
        "beta": gun.beta,
        "sticking": gun.sticking,
        "sticking_fraction": gun.sticking_fraction,
        "sticking_exponent": gun.sticking_exponent,
    }
