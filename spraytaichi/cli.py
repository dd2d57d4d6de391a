"""Command line: `spraytaichi run SCENE.yaml --out DIR [--arch cpu|cuda] [--seed N] [--scheduler ADDRESS]
[--workers N]`, `spraytaichi validate SCENE.yaml`, `spraytaichi study cover-figures --out DIR`,
`spraytaichi study sweep SCENE.yaml --vary KEY=v1,v2,... [--scheduler ADDRESS] [--workers N] [--out DIR]`.

Bad input ends with one line `error: ...` on stderr and exit status 2; nothing half-written is left.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from . import __version__
from .errors import SceneError, SprayTaichiError

# Taichi prints a banner when it is first imported (after this point, on the first compute call) unless
# this is set: a run prints only the tool's own lines. (compute.device silences ti.init's own line.)
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "False")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spraytaichi", description="Spray-coating path planning and simulation on triangle meshes.")
    parser.add_argument("--version", action="version", version=f"spraytaichi {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run a scene file and write a result folder")
    run.add_argument("scene", help="scene YAML file")
    run.add_argument("--out", help="result folder (default: results/<scene name>)")
    run.add_argument("--arch", choices=["cpu", "cuda"], help="Taichi compute arch (default: scene 'arch', SPRAYTAICHI_ARCH, else cpu)")
    run.add_argument("--seed", type=int, help="random seed (default: the scene's seed)")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.add_argument("--scheduler", help="address of a Dask scheduler for the parallel work (default: the scene's "
                                         "compute.scheduler, else a local cluster)")
    run.add_argument("--workers", type=int, help="local cluster size (default: the placement task's workers, else one "
                                                 "per core; 1: in this process)")
    check = commands.add_parser("validate", help="check a scene file (schema, files, gun tables, mesh, target) without running it")
    check.add_argument("scene", help="scene YAML file")
    study = commands.add_parser("study", help="run a parameter study and write its plots and numbers")
    studies = study.add_subparsers(dest="name", required=True)
    figures = studies.add_parser("cover-figures", help="thesis Fig. 2.4-2.6 on flat plates")
    figures.add_argument("--out", required=True, help="folder for the PNGs and the JSON of the numbers")
    figures.add_argument("--quick", action="store_true", help="small plates and few points (under a minute)")
    figures.add_argument("--arch", choices=["cpu", "cuda"], help="Taichi compute arch (default: SPRAYTAICHI_ARCH, else cpu)")
    sweep = studies.add_parser("sweep", help="run a scene once per value of one key (cluster tasks); CSV and plot of "
                                             "the metrics against it")
    sweep.add_argument("scene", help="scene YAML file")
    sweep.add_argument("--vary", required=True, metavar="KEY=v1,v2,...",
                       help="dotted key path into the scene and its values, e.g. workpiece.fillet_mm=5,8,12")
    sweep.add_argument("--out", help="sweep folder (default: results/<scene name>_sweep_<key>)")
    sweep.add_argument("--scheduler", help="address of a Dask scheduler (default: a local cluster)")
    sweep.add_argument("--workers", type=int, help="local cluster size (default: one per variant, at most one per "
                                                   "core; 1: one after another in this process)")
    return parser


def task_summary(task: dict) -> str:
    """One line of a task's result for the terminal."""
    metrics = task["metrics"]
    if task["kind"] == "placement":
        if task.get("result") != "feasible":
            return f"{task.get('result', 'no result')}"
        return f"best fitness {metrics['fitness']:.6g} ({metrics['method']})"
    if task["kind"] == "milling":
        return (f"path {metrics['path_length_mm']:.0f} mm in {metrics['n_segments']} segments; interior cusp max "
                f"{metrics['cusp_max_mm']:.4g} mm, p95 {metrics['cusp_p95_mm']:.4g} mm, mean {metrics['cusp_mean_mm']:.4g} mm; "
                f"maxima between segments {metrics['ridge_min_over_h0']:.2f}..{metrics['ridge_max_over_h0']:.2f} h_0")
    if task["kind"] == "relaxation":
        return (f"rigid feasible {metrics['rigid_feasible']}, collision free {metrics['collision_free']}, within limits "
                f"{metrics['within_limits']}; deviation max {metrics['deviation_max_mm']:.2f} mm, rms "
                f"{metrics['deviation_rms_mm']:.2f} mm, {metrics['deviation_max_deg']:.3f} deg; fitness "
                f"{metrics['fitness']:.6g}; {metrics['evaluations']} evaluations")
    if task["kind"] == "isoline_optimisation" and task["search"]["mode"] == "contour":
        return (f"peaks {metrics['peaks_start']} -> {metrics['peaks_chosen']}; f (Eq. 4.9) "
                f"{metrics['combined_start']:.4g} -> {metrics['combined_chosen']:.4g}; {metrics['evaluations']} "
                f"evaluations, {metrics['seconds']:.1f} s")
    if task["kind"] == "isoline_optimisation":
        chosen, default = metrics["chosen"], metrics["lower_boundary_seed"]
        return (f"chosen seed f_# {chosen['f_count']}, f_kn {chosen['f_kn_rad']:.1f}, f_kg {chosen['f_kg_rad']:.1f} rad "
                f"(lower boundary: {default['f_count']}, {default['f_kn_rad']:.1f}, {default['f_kg_rad']:.1f}); "
                f"{metrics['evaluations']} evaluations, {metrics['pareto_size']} Pareto-optimal, "
                f"{metrics['seconds']:.1f} s")
    line = (f"rmse {metrics['rmse_percent']:.4f} %  max {metrics['max_percent']:.4f} %  "
            f"mean |error| {metrics['mean_percent']:.4f} %  deposited {metrics['deposited_volume_mm3']:.1f} mm^3")
    inside = metrics.get("interior")
    if inside:  # spray paths: the thesis judges them away from the boundary band
        line += (f"; at least {inside['band_mm']:.3g} mm inside the boundary: rmse {inside['rmse_percent']:.4f} %  "
                 f"max {inside['max_percent']:.4f} %")
    return line


def check_workers(workers: int | None) -> None:
    """--workers must be a positive count."""
    if workers is not None and not 1 <= workers <= 256:
        raise SceneError(f"--workers: give a number of worker processes from 1 to 256, got {workers}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    warnings.simplefilter("default")
    # deprecations inside third-party packages are theirs to fix, not the user's to read
    for package in ("taichi", "open3d", "pybullet", "trimesh", "comocma", "moarchiving", "cma"):
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=rf"{package}(\.|$)")
    try:
        if args.command == "validate":
            from .runner import validate_scene

            scene, surface = validate_scene(args.scene)
            for note in scene.deprecations:
                print(f"warning: {note}", file=sys.stderr)
            print(f"{args.scene}: valid scene '{scene.name}' with {len(scene.tasks)} task(s): "
                  + ", ".join(task.kind for task in scene.tasks)
                  + f"; workpiece {surface.n_vertices:,} vertices, {surface.n_faces:,} faces")
            return 0
        if args.command == "study" and args.name == "sweep":
            from .sweep import run_sweep

            check_workers(args.workers)
            summary = run_sweep(args.scene, args.vary, args.out, scheduler=args.scheduler, workers=args.workers,
                                say=lambda text: print(text, file=sys.stderr, flush=True))
            failed = [row for row in summary["variants"] if row["status"] != "ok"]
            for row in summary["variants"]:
                print(f"{summary['key']}={row['value']}: {row['status']} in {row['wall_time_s']:.1f} s")
            print(f"study sweep: wrote sweep.csv, sweep.png, sweep.json and {len(summary['variants'])} result "
                  f"folders to {summary['folder']}")
            return 1 if failed else 0
        if args.command == "study":
            from .compute import device
            from .studies.cover_figures import run_cover_figures

            device.init(args.arch)
            numbers = run_cover_figures(args.out, quick=args.quick, log=print)
            print(f"study {args.name}: wrote " + ", ".join(numbers["images"]) + f", cover_figures.json to {args.out}")
            return 0
        from .runner import run_scene

        check_workers(args.workers)
        report = run_scene(args.scene, args.out, arch=args.arch, seed=args.seed, quiet=args.quiet,
                           scheduler=args.scheduler, workers=args.workers)
        if "repair" in report["mesh"]:  # a mesh file was loaded: say what repair changed
            from .surface.repair import describe_repair

            print(describe_repair(report["mesh"]["repair"]))
        for index, task in enumerate(report["tasks"]):
            print(f"task {index + 1} {task['kind']}: {task_summary(task)}")
        return 0
    except SprayTaichiError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # the result folder has already removed its partial files
        print("interrupted: no result was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
