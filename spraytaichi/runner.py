"""The scene runner: a validated scene in, a complete result folder out.

This is the only layer that reads scene files and writes result files. It builds the workpiece, the
target and the gun, runs the tasks through the planners and the deposition model, and writes
report.json, CSV tables and images into a temporary folder that replaces the destination at the end.
"""

from __future__ import annotations

import datetime
import platform
from pathlib import Path

import numpy as np

from . import __version__
from .compute import device
from .compute.bvh import TriangleBVH
from .deposition import targets
from .deposition.coating import GunSet, coating_heights, influence_pairs, sample_points_at_vertices
from .deposition.gun import GunModel
from .deposition.metrics import coating_metrics, relative_error_percent
from .errors import MeshError, SceneError
from .io.guns_csv import read_guns_csv, write_guns_csv
from .io.output import ResultFolder, write_json
from .paths.raster import raster_guns
from .progress import StageTimer
from .scene import ConstantTarget, FileTarget, GaussianTarget, Scene, gun_model_kwargs, load_scene, resolve
from .surface.mesh import Surface, load_surface


def build_surface(scene: Scene, base: Path, seed: int) -> Surface:
    """The workpiece surface of a scene: a parametric shape or a mesh file."""
    workpiece = scene.workpiece
    if workpiece.mesh is not None:
        return load_surface(resolve(base, workpiece.mesh), workpiece.units)
    from .surface.shapes import make_shape

    params = workpiece.shape_params()
    edge = params.pop("edge_mm", 4.0)
    try:
        shape = make_shape(workpiece.shape, edge_mm=edge, jitter=workpiece.jitter, seed=seed, **params)
    except MeshError as error:
        raise SceneError(f"workpiece: {error}") from None
    return Surface(shape.vertices, shape.faces, given_normals=shape.normals, name=workpiece.shape,
                   boundary_sides=shape.boundary_sides)


def build_target(scene: Scene, base: Path, points: np.ndarray) -> np.ndarray:
    """Target thickness at the given points (mesh vertices), (S,) mm."""
    target = scene.target
    if isinstance(target, ConstantTarget):
        return targets.constant_target(points, target.thickness_mm)
    if isinstance(target, GaussianTarget):
        center = None if target.center_mm is None else np.asarray(target.center_mm)
        return targets.gaussian_target(points, target.base_mm, target.peak_mm, target.sigma_mm, center)
    assert isinstance(target, FileTarget)
    return read_target_file(resolve(base, target.path), len(points))


def read_target_file(path: Path, n_points: int) -> np.ndarray:
    """Per-vertex thickness from a .npy file or a text file with one number per line."""
    try:
        values = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, delimiter=",", ndmin=1)
    except (ValueError, OSError) as error:
        raise SceneError(f"target.path: cannot read {path}: {error}") from None
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if len(values) != n_points:
        raise SceneError(f"target.path: {path} has {len(values)} values but the mesh has {n_points} vertices")
    if not np.isfinite(values).all() or (values < 0).any():
        raise SceneError(f"target.path: {path} must hold finite thicknesses >= 0")
    return values


def check_target(target: np.ndarray) -> None:
    """Errors are reported relative to the mean target, so it must be positive, and no value negative."""
    if (target < 0.0).any():
        worst = int(np.argmin(target))
        raise SceneError(f"target: the target thickness is negative at {int((target < 0).sum())} vertices "
                         f"(lowest {target[worst]:.4g} mm at vertex {worst}); thicknesses must be >= 0")
    if not (np.mean(target) > 0.0):
        raise SceneError("target: the target thickness is zero everywhere; errors relative to its mean are undefined")


def simulate_guns(task, scene: Scene, base: Path, surface: Surface, gun: GunModel) -> tuple[GunSet, list, dict]:
    """The guns of a simulate task, the raster polylines (for pictures) and facts for the report."""
    if task.guns_csv is not None:
        guns = read_guns_csv(resolve(base, task.guns_csv))
        return guns, [], {"source": "guns_csv", "guns_csv": str(resolve(base, task.guns_csv))}
    raster = task.raster
    margin = raster.margin_mm if raster.margin_mm is not None else gun.footprint_radius(raster.standoff_mm)
    guns, lines = raster_guns(surface.bounds, raster.standoff_mm, raster.pitch_mm, raster.speed_mm_s,
                              direction=raster.direction, sample_mm=raster.sample_mm, margin_mm=margin)
    length = float(sum(np.linalg.norm(np.diff(line, axis=0), axis=1).sum() for line in lines))
    return guns, lines, {"source": "raster", "lines": len(lines), "margin_mm": margin, "impact_path_length_mm": length}


def simulate_coating(guns: GunSet, surface: Surface, bvh: TriangleBVH, gun: GunModel, target: np.ndarray,
                     timer: StageTimer, visibility: bool = True) -> tuple[np.ndarray, dict]:
    """Coating heights (n,) at the mesh vertices from the guns, and the metrics of a simulate report."""
    samples = sample_points_at_vertices(surface)
    with timer.stage("visibility", f"{len(guns):,} guns x {len(samples):,} samples"):
        pairs = influence_pairs(bvh, gun, guns, samples, visibility=visibility)
    timer.say(f"  {pairs.n_cone_pairs:,} pairs in the cones, {pairs.n_blocked:,} blocked")
    with timer.stage("deposition", f"{len(pairs):,} pairs"):
        heights = coating_heights(gun, guns, samples, pairs)
    if not np.isfinite(heights).all():
        raise MeshError("the simulated coating has non-finite values (check for duplicate sample points or guns on the surface)")
    metrics = coating_metrics(heights, target, samples.areas)
    sprayed = gun.flow * guns.total_time
    metrics.update({
        "sprayed_volume_mm3": sprayed,
        "transfer_efficiency": metrics["deposited_volume_mm3"] / sprayed if sprayed > 0 else 0.0,
        "n_guns": len(guns), "n_samples": len(samples), "n_cone_pairs": pairs.n_cone_pairs,
        "n_visible_pairs": len(pairs), "spray_time_s": guns.total_time,
    })
    timer.say(f"  rmse {metrics['rmse_percent']:.3f} %, max {metrics['max_percent']:.3f} %, "
              f"mean {metrics['mean_percent']:.3f} % of the mean target {metrics['target_mean_mm']:.4g} mm")
    return heights, metrics


def run_simulate(task, index: int, scene: Scene, base: Path, surface: Surface, bvh: TriangleBVH, gun: GunModel,
                 target: np.ndarray, folder: ResultFolder, timer: StageTimer) -> dict:
    """Simulate the coating of given guns at the mesh vertices; write its tables and images."""
    prefix = f"{index + 1:02d}_simulate"
    stage_start = timer.snapshot()
    guns, lines, facts = simulate_guns(task, scene, base, surface, gun)
    heights, metrics = simulate_coating(guns, surface, bvh, gun, target, timer, task.visibility)
    files = []
    if scene.output.csv:
        coating_table = np.column_stack([surface.vertices, target, heights, relative_error_percent(heights, target),
                                         surface.vertex_areas])
        name = f"{prefix}/coating.csv"
        np.savetxt(folder.file(name), coating_table, delimiter=",", fmt="%.9g", comments="",
                   header="x_mm,y_mm,z_mm,target_mm,coating_mm,error_percent,area_mm2")
        files.append(name)
        name = f"{prefix}/guns.csv"
        write_guns_csv(folder.file(name), guns)
        files.append(name)
    if scene.output.images:
        with timer.stage("images", ", ".join(scene.output.images)):
            files += render_simulate_images(scene, surface, guns, lines, heights, target, metrics, folder, prefix)
    timings = timer.since(stage_start)
    return {"kind": "simulate", "guns": facts, "metrics": metrics, "timings_s": timings, "files": files}


def render_coating_maps(scene: Scene, surface: Surface, heights: np.ndarray, target: np.ndarray, metrics: dict,
                        folder: ResultFolder, prefix: str, label: str = "") -> list[str]:
    """The error map and the height map of a simulated coating, where the scene's output asks for them."""
    from .render.images import render_vertex_field

    size = {"width_px": scene.output.width_px, "height_px": scene.output.height_px}
    lead = f"{scene.name}: {label + ' ' if label else ''}"
    written = []
    if "coating_error" in scene.output.images:
        name = f"{prefix}/coating_error.png"
        render_vertex_field(surface.vertices, surface.faces, relative_error_percent(heights, target), folder.file(name),
                            title=f"{lead}coating error  rmse {metrics['rmse_percent']:.3f} %  "
                                  f"max {metrics['max_percent']:.3f} %",
                            colorbar_label="error relative to mean target [%]", cmap="RdBu_r", symmetric=True, **size)
        written.append(name)
    if "coating_height" in scene.output.images:
        name = f"{prefix}/coating_height.png"
        render_vertex_field(surface.vertices, surface.faces, heights, folder.file(name),
                            title=f"{lead}coating height (target mean {metrics['target_mean_mm']:.4g} mm)",
                            colorbar_label="coating height [mm]", cmap="viridis", symmetric=False, **size)
        written.append(name)
    return written


def render_simulate_images(scene: Scene, surface: Surface, guns: GunSet, lines: list, heights: np.ndarray,
                           target: np.ndarray, metrics: dict, folder: ResultFolder, prefix: str) -> list[str]:
    """The error map, the height map and the guns picture requested by the scene's output section."""
    from .render.images import render_vertex_field

    size = {"width_px": scene.output.width_px, "height_px": scene.output.height_px}
    written = render_coating_maps(scene, surface, heights, target, metrics, folder, prefix)
    if "guns" in scene.output.images:
        name = f"{prefix}/guns.png"
        render_vertex_field(surface.vertices, surface.faces, relative_error_percent(heights, target), folder.file(name),
                            title=f"{scene.name}: {len(guns):,} gun configurations over the coating error",
                            colorbar_label="coating error [%]", cmap="RdBu_r", symmetric=True,
                            points=guns.positions, point_values=guns.times, point_cmap="viridis",
                            point_label="spray time [s]", polylines=lines or None, **size)
        written.append(name)
    return written


def cover_options(task, scene: Scene, seed: int):
    """CoverOptions of the planner from a scene's cover task."""
    from .cover import CoverOptions, CoverWeights

    return CoverOptions(
        spacing_mm=task.spacing_mm, desired_mm=task.distance_mm.desired, min_mm=task.distance_mm.min,
        max_mm=task.distance_mm.max,
        weights=CoverWeights(task.weights.error, task.weights.distance, task.weights.time, task.weights.regular),
        samples=task.samples, sample_spacing_mm=task.sample_spacing_mm,
        normal_smoothing_mm2=task.normal_smoothing.tau_mm2, normal_smoothing_steps=task.normal_smoothing.steps,
        boundary=task.boundary.mode, boundary_width_mm=task.boundary.width_mm, visibility=task.visibility,
        visibility_every=task.visibility_every, max_iterations=task.max_iterations, ftol=task.ftol,
        inner_iterations=task.inner_iterations, seed=seed)


COVER_CSV_HEADER = ("base_x_mm,base_y_mm,base_z_mm,dir_x,dir_y,dir_z,distance_mm,time_density_s_mm2,spray_time_s,"
                    "gun_x_mm,gun_y_mm,gun_z_mm,area_mm2,beyond_boundary")


def run_cover(task, index: int, scene: Scene, base: Path, surface: Surface, bvh: TriangleBVH, gun: GunModel,
              target: np.ndarray, folder: ResultFolder, timer: StageTimer, seed: int) -> dict:
    """Plan a gun configuration cover; write the cover CSV, the maps, the convergence plot."""
    import warnings

    from .cover import CoverError, CoverWarning, plan_cover

    prefix = f"{index + 1:02d}_cover"
    try:
        options = cover_options(task, scene, seed)
    except CoverError as error:
        raise SceneError(f"tasks.{index}.cover: {error}") from None
    with timer.stage("cover", f"guns every {task.spacing_mm} mm, d in [{task.distance_mm.min}, {task.distance_mm.max}] mm"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CoverWarning)
            result = plan_cover(surface, gun, target, options, bvh=bvh, log=timer.say)
    for text in result.warnings:
        timer.say(f"  warning: {text}")
    metrics = dict(result.metrics)
    timings = metrics.pop("timings_s")
    sprayed = gun.flow * float(np.sum(result.spray_time))
    metrics["deposited_volume_mm3"] = float(np.dot(result.vertex_heights, surface.vertex_areas))
    metrics["target_volume_mm3"] = float(np.dot(result.vertex_target, surface.vertex_areas))
    metrics["sprayed_volume_mm3"] = sprayed
    metrics["transfer_efficiency"] = metrics["deposited_volume_mm3"] / sprayed if sprayed > 0 else 0.0
    timer.say(f"  rmse {metrics['rmse_percent']:.4f} % (from {metrics['initial_rmse_percent']:.3f} %), "
              f"max {metrics['max_percent']:.4f} % (from {metrics['initial_max_percent']:.3f} %), "
              f"{metrics['iterations']} iterations, {metrics['n_guns']:,} guns, {metrics['n_samples']:,} samples")
    files = []
    if scene.output.csv:
        name = f"{prefix}/cover.csv"
        table = np.column_stack([result.base, -result.axis, result.distance, result.time_density, result.spray_time,
                                 result.position, result.area, result.beyond_boundary.astype(float)])
        np.savetxt(folder.file(name), table, delimiter=",", fmt="%.9g", comments="", header=COVER_CSV_HEADER)
        files.append(name)
        name = f"{prefix}/coating.csv"
        error = relative_error_percent(result.vertex_heights, result.vertex_target)
        np.savetxt(folder.file(name), np.column_stack([surface.vertices, result.vertex_target, result.vertex_heights, error,
                                                       surface.vertex_areas]),
                   delimiter=",", fmt="%.9g", comments="", header="x_mm,y_mm,z_mm,target_mm,coating_mm,error_percent,area_mm2")
        files.append(name)
        name = f"{prefix}/convergence.csv"
        keys = ["iteration", "cost", "rmse_percent", "max_percent", "mean_percent", "lam", "seconds"]
        np.savetxt(folder.file(name), np.array([[h[k] for k in keys] for h in result.history]), delimiter=",",
                   fmt="%.9g", comments="", header=",".join(keys))
        files.append(name)
    if scene.output.images:
        with timer.stage("images", ", ".join(scene.output.images)):
            files += render_cover_images(scene, surface, result, folder, prefix)
    report = {"kind": "cover", "options": scene.tasks[index].cover.model_dump(mode="json"), "metrics": metrics,
              "warnings": result.warnings, "timings_s": timings, "history": result.history, "files": files}
    return report, result


def render_cover_images(scene: Scene, surface: Surface, result, folder: ResultFolder, prefix: str) -> list[str]:
    """Error, height, distance and spray-time maps and the convergence plot named in output.images."""
    from scipy.spatial import cKDTree

    size = {"width_px": scene.output.width_px, "height_px": scene.output.height_px}
    metrics = result.metrics
    images = scene.output.images
    written = []
    if "convergence" in images:
        from .render.plots import plot_convergence

        name = f"{prefix}/convergence.png"
        plot_convergence(result.history, folder.file(name), title=f"{scene.name}: cover optimisation")
        written.append(name)
    wanted = [k for k in ("coating_error", "coating_height", "cover_distance", "cover_time_density") if k in images]
    if not wanted:
        return written
    from .render.images import render_vertex_field

    error = relative_error_percent(result.vertex_heights, result.vertex_target)
    nearest = cKDTree(result.base).query(surface.vertices)[1]
    on_part = ~result.beyond_boundary
    positions = result.position
    if "coating_error" in images:
        name = f"{prefix}/coating_error.png"
        render_vertex_field(surface.vertices, surface.faces, error, folder.file(name),
                            title=f"{scene.name}: cover coating error  rmse {metrics['rmse_percent']:.4f} %  "
                                  f"max {metrics['max_percent']:.4f} %",
                            colorbar_label="error relative to mean target [%]", cmap="RdBu_r", symmetric=True, **size)
        written.append(name)
    if "coating_height" in images:
        name = f"{prefix}/coating_height.png"
        render_vertex_field(surface.vertices, surface.faces, result.vertex_heights, folder.file(name),
                            title=f"{scene.name}: cover coating height", colorbar_label="coating height [mm]",
                            cmap="viridis", symmetric=False, **size)
        written.append(name)
    gun_maps = (  # image name, per-gun values, title, unit label, colour map
        ("cover_distance", result.distance, "gun distance", "gun distance [mm]", "viridis"),
        ("cover_time_density", result.time_density, "spray time density", "spray time density [s/mm^2]", "magma"),
    )
    for key, values, label, unit, cmap in gun_maps:
        if key not in images:
            continue
        name = f"{prefix}/{key}.png"
        render_vertex_field(surface.vertices, surface.faces, values[nearest], folder.file(name),
                            title=f"{scene.name}: {label} (surface: nearest gun; spheres: guns)",
                            colorbar_label=unit, cmap=cmap, symmetric=False, points=positions[on_part],
                            point_values=values[on_part], point_label=unit, **size)
        written.append(name)
    return written


def run_scene(scene_path: str | Path, out_dir: str | Path | None = None, arch: str | None = None,
              seed: int | None = None, quiet: bool = False) -> dict:
    """Run every task of a scene file and write the result folder; returns the report dict."""
    started = datetime.datetime.now(datetime.timezone.utc)
    timer = StageTimer(quiet=quiet)
    scene, base = load_scene(scene_path)
    seed = scene.seed if seed is None else seed
    destination = Path(out_dir) if out_dir is not None else Path("results") / scene.name
    with ResultFolder(destination) as folder:
        with timer.stage("compute device"):
            arch_name = device.init(arch or scene.arch)
        with timer.stage("workpiece", scene.workpiece.shape or scene.workpiece.mesh):
            surface = build_surface(scene, base, seed)
        timer.say(f"  {surface.n_vertices:,} vertices, {surface.n_faces:,} faces, area {surface.area:,.0f} mm^2")
        gun = GunModel(**gun_model_kwargs(scene.gun))
        target = build_target(scene, base, surface.vertices)
        check_target(target)
        with timer.stage("bvh", f"{surface.n_faces:,} triangles"):
            bvh = surface.bvh
        task_reports = []
        last_cover = None  # the CoverResult of the latest cover task, for spray paths by velocity adaptation
        for index, task in enumerate(scene.tasks):
            timer.say(f"task {index + 1}/{len(scene.tasks)}: {task.kind}")
            if task.kind == "cover":
                report, last_cover = run_cover(task.spec, index, scene, base, surface, bvh, gun, target, folder, timer,
                                               seed)
                task_reports.append(report)
            elif task.kind == "spray_path":
                from .spray_path_task import run_spray_path

                task_reports.append(run_spray_path(task.spec, index, scene, surface, bvh, gun, target, folder, timer,
                                                   cover=last_cover))
            elif task.kind == "placement":
                from .placement_task import run_placement

                task_reports.append(run_placement(task.spec, index, scene, surface, folder, timer, seed, base=base))
            else:
                task_reports.append(run_simulate(task.spec, index, scene, base, surface, bvh, gun, target, folder,
                                                 timer))
        report = {
            "spraytaichi_version": __version__,
            "scene_file": str(Path(scene_path).resolve()),
            "scene": scene.model_dump(mode="json"),
            "seed": seed,
            "arch": arch_name,
            "machine": {"python": platform.python_version(), "platform": platform.platform()},
            "mesh": surface.summary(),
            "gun": gun.describe(),
            "tasks": task_reports,
            "timings_s": dict(timer.timings),
            "started_utc": started.isoformat(timespec="seconds"),
            "wall_time_s": (datetime.datetime.now(datetime.timezone.utc) - started).total_seconds(),
        }
        write_json(folder.file("report.json"), report)
    timer.say(f"results in {destination.resolve()}")
    return report
