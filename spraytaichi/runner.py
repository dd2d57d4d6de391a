"""The scene runner: a validated scene in, a complete result folder out.

It builds the workpiece, the target and the gun once, runs each task through its module in
spraytaichi.tasks (dispatched by kind), hands the outputs a task describes to io (tables, text) and
render (images), and writes report.json and the results page index.html, all into a temporary folder that replaces the destination at
the end (spraytaichi.io.output.ResultFolder).
"""

from __future__ import annotations

import datetime
import platform
from pathlib import Path

import numpy as np
import yaml

from . import __version__
from .compute import device
from .deposition import targets
from .deposition.gun import GunModel
from .errors import MeshError, PathError, RenderError, SceneError
from .io.guns_csv import read_guns_csv
from .io.output import ResultFolder, write_json
from .io.results_page import PAGE_NAME, write_results_page
from .io.tables import write_records, write_table, write_text
from .paths.patterns import seed_sources
from .progress import StageTimer
from .scene import ConstantTarget, FileTarget, GaussianTarget, Scene, gun_model_kwargs, load_scene, resolve
from .surface.mesh import Surface, load_surface
from .surface.repair import describe_repair
from .tasks import task_module
from .tasks.context import Image, Records, Table, TaskContext


def build_surface(scene: Scene, base: Path, seed: int) -> Surface:
    """The workpiece surface of a scene: a parametric shape or a mesh file, measuring distances as the
    workpiece's `geodesics` key says."""
    surface = workpiece_surface(scene.workpiece, base, seed)
    surface.exact_geodesics = scene.workpiece.geodesics == "exact"
    return surface


def workpiece_surface(workpiece, base: Path, seed: int) -> Surface:
    """The surface of a scene's workpiece entry: a parametric shape or a mesh file."""
    if workpiece.mesh is not None:
        return load_surface(resolve(base, workpiece.mesh), workpiece.units, repair=workpiece.repair)
    if workpiece.shape == "lobed_plate":  # the thesis's Sec. 4.4.6 plate: a grid, not a make_shape shape
        from .surface.lobed_plate import lobed_plate

        n = 129 if workpiece.edge_mm is None else max(3, int(round(240.0 / workpiece.edge_mm)) + 1)
        return lobed_plate(n)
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


def write_outputs(folder: ResultFolder, outputs: list, timer: StageTimer) -> list[str]:
    """Write a task's outputs into the result folder, in order; returns the names of the files written.
    An optional image whose renderer fails is skipped with a message (the run goes on)."""
    written = []
    images = [output.name.rsplit("/", 1)[-1] for output in outputs if isinstance(output, Image)]
    for output in outputs:
        if isinstance(output, Image):
            continue
        path = folder.file(output.name)
        if isinstance(output, Table):
            write_table(path, output.header, output.rows)
        elif isinstance(output, Records):
            write_records(path, output.fieldnames, output.rows)
        else:
            write_text(path, output.text)
        written.append(output.name)
    if images:
        with timer.stage("images", ", ".join(images)):
            for output in outputs:
                if not isinstance(output, Image):
                    continue
                try:
                    output.draw(folder.file(output.name))
                except RenderError as error:
                    if not output.optional:
                        raise
                    timer.say(f"  {output.name} skipped: {error}")
                    continue
                written.append(output.name)
    return written


def run_task(entry, context: TaskContext, folder: ResultFolder) -> dict:
    """Run one task through its module, write its outputs; returns its report entry."""
    stage_start = context.timer.snapshot()
    result = task_module(entry.kind).run(entry.spec, context)
    files = write_outputs(folder, result.outputs, context.timer)
    report = dict(result.report)
    report.setdefault("timings_s", context.timer.since(stage_start))
    report["files"] = files
    context.results[entry.kind] = result
    return report


def check_task_inputs(scene: Scene, base: Path) -> None:
    """Open every file a task reads (gun tables) and raise its error now, before the heavy work."""
    for entry in scene.tasks:
        if entry.kind == "simulate" and entry.spec.guns_csv is not None:
            read_guns_csv(resolve(base, entry.spec.guns_csv))


def prepare_workpiece(scene: Scene, base: Path, seed: int, timer: StageTimer) -> tuple[Surface, GunModel, np.ndarray]:
    """The checked surface, gun model and target (n_vertices,) mm of a scene: everything a run builds
    before its tasks, except the compute device and the BVH."""
    with timer.stage("workpiece", scene.workpiece.shape or scene.workpiece.mesh):
        surface = build_surface(scene, base, seed)
    if surface.repair is not None:
        timer.say(f"  {describe_repair(surface.repair)}")
    timer.say(f"  {surface.n_vertices:,} vertices, {surface.n_faces:,} faces, area {surface.area:,.0f} mm^2")
    gun = GunModel(**gun_model_kwargs(scene.gun))
    target = build_target(scene, base, surface.vertices)
    check_target(target)
    check_seed_names(scene, surface)
    return surface, gun, target


def check_seed_names(scene: Scene, surface: Surface) -> None:
    """Raise SceneError now, before any task runs, for a seed curve named by a boundary side that the surface
    does not have (a mesh file has no named sides) or 'boundary' on a closed surface; a task would otherwise
    refuse it only after the tasks before it (a cover: minutes) have run."""
    for index, entry in enumerate(scene.tasks):
        seed = getattr(entry.spec, "seed_curve", None)
        if not isinstance(seed, str) or seed == "from_optimisation":
            continue
        try:
            seed_sources(surface, seed)
        except PathError as error:
            raise SceneError(f"tasks.{index}.{entry.kind}.seed_curve: {error}") from None


def validate_scene(scene_path: str | Path) -> tuple[Scene, Surface]:
    """Check a scene as a run would before its tasks (schema, files, gun tables, the mesh, the target)
    without computing anything; returns the scene and its surface, or raises the run's error."""
    scene, base = load_scene(scene_path)
    check_task_inputs(scene, base)
    surface, _, _ = prepare_workpiece(scene, base, scene.random_seed, StageTimer(quiet=True))
    return scene, surface


def run_scene(scene_path: str | Path, out_dir: str | Path | None = None, arch: str | None = None,
              seed: int | None = None, quiet: bool = False, scheduler: str | None = None, workers: int | None = None,
              scene_data: dict | None = None) -> dict:
    """Run every task of a scene file and write the result folder; returns the report dict.

    scheduler: a Dask scheduler address for the parallel work (default: the scene's compute.scheduler);
    workers: the local cluster's size (before the placement task's `workers`); scene_data: the scene's
    content to run instead of the file's (a sweep variant; relative paths refer to the file's folder)."""
    started = datetime.datetime.now(datetime.timezone.utc)
    timer = StageTimer(quiet=quiet)
    scene, base = load_scene(scene_path, scene_data)
    seed = scene.random_seed if seed is None else seed
    destination = Path(out_dir) if out_dir is not None else Path("results") / scene.name
    for note in scene.deprecations:
        timer.say(f"warning: {note}")
    check_task_inputs(scene, base)
    with ResultFolder(destination) as folder:
        with timer.stage("compute device"):
            arch_name = device.init(arch or scene.arch)
        surface, gun, target = prepare_workpiece(scene, base, seed, timer)
        with timer.stage("bvh", f"{surface.n_faces:,} triangles"):
            bvh = surface.bvh
        context = TaskContext(scene=scene, base=base, surface=surface, bvh=bvh, gun=gun, target=target, seed=seed,
                              arch=arch_name, timer=timer, scheduler=scheduler or scene.compute.scheduler,
                              workers=workers)
        task_reports = []
        for index, entry in enumerate(scene.tasks):
            timer.say(f"task {index + 1}/{len(scene.tasks)}: {entry.kind}")
            context.index = index
            task_reports.append(run_task(entry, context, folder))
        report = {
            "spraytaichi_version": __version__,
            "scene_file": str(Path(scene_path).resolve()),
            "scene": scene.model_dump(mode="json"),
            "seed": seed,
            "scene_warnings": scene.deprecations,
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
        scene_text = (Path(scene_path).read_text(encoding="utf-8", errors="replace") if scene_data is None
                      else yaml.safe_dump(scene_data, sort_keys=False))
        write_results_page(folder.file(PAGE_NAME), report, scene_text)
    timer.say(f"results in {destination.resolve()} (open {PAGE_NAME} in a browser)")
    return report
