"""Shared set-up of the kernel speed tests: timing, the thesis-sized die-part problem, result rows.

Timing rule: the first call (which compiles the Taichi kernel, or loads it from the offline cache)
is reported separately as `first_call_s`; then `repeats` calls are timed and the median is reported.
"""

from __future__ import annotations

import json
import math
import platform
import statistics
import time
from dataclasses import dataclass
from pathlib import Path


def time_call(function, repeats: int = 7) -> dict:
    """Median wall time of `function()` after one warm-up call; also min, first call, all runs."""
    start = time.perf_counter()
    function()
    first = time.perf_counter() - start
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        runs.append(time.perf_counter() - start)
    return {"median_s": statistics.median(runs), "min_s": min(runs), "first_call_s": first, "runs_s": runs}


@dataclass
class DieProblem:
    """The thesis's complex part (Sec. 2.8): ~25,000 triangles, 7,500 samples, ~3,000 guns at 100 mm."""

    surface: object
    samples: object
    guns: object
    gun_model: object


def die_problem(edge_mm: float = 2.7, n_samples: int = 7500, n_guns: int = 3000, standoff_mm: float = 100.0,
                seed: int = 0) -> DieProblem:
    from spraytaichi.deposition.coating import GunSet, SamplePoints
    from spraytaichi.deposition.gun import GunModel
    from spraytaichi.surface.mesh import Surface
    from spraytaichi.surface.resample import resample_uniform
    from spraytaichi.surface.shapes import make_shape

    shape = make_shape("die_part", edge_mm=edge_mm)
    surface = Surface(shape.vertices, shape.faces, given_normals=shape.normals, name="die_part")
    sample_pts = resample_uniform(surface.vertices, surface.faces, surface.vertex_normals,
                                  math.sqrt(surface.area / n_samples), seed=seed)
    gun_pts = resample_uniform(surface.vertices, surface.faces, surface.vertex_normals,
                               math.sqrt(surface.area / n_guns), seed=seed + 1)
    samples = SamplePoints(sample_pts.points, sample_pts.normals, sample_pts.face_index, sample_pts.areas)
    guns = GunSet(gun_pts.points + standoff_mm * gun_pts.normals, -gun_pts.normals,
                  gun_pts.areas * 1.0e-3)  # spray time density 0.001 s/mm^2 (thesis Sec. 2.8) times area
    return DieProblem(surface, samples, guns, GunModel())


def machine() -> dict:
    import os

    return {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine()}


def write_results(path: str | Path | None, rows: list[dict]) -> None:
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"machine": machine(), "date": time.strftime("%Y-%m-%d %H:%M"), "results": rows},
                               indent=2, allow_nan=False) + "\n")


def print_table(rows: list[dict]) -> None:
    print(f"{'kernel':<44}{'size':>26}{'taichi ms':>12}{'reference':>28}{'ref ms':>10}{'ratio':>8}{'first s':>9}")
    for row in rows:
        reference = f"{1e3 * row['reference']['median_s']:>10.2f}" if row["reference"] else f"{'-':>10}"
        ratio = f"{row['ratio']:>8.2f}" if row["ratio"] is not None else f"{'-':>8}"
        print(f"{row['kernel']:<44}{row['size']:>26}{1e3 * row['taichi']['median_s']:>12.2f}{row['reference_name']:>28}"
              f"{reference}{ratio}{row['taichi']['first_call_s']:>9.2f}")


def bench_arguments(doc: str):
    """Command-line options shared by the kernel speed tests."""
    import argparse

    parser = argparse.ArgumentParser(description=doc)
    parser.add_argument("--arch", default=None, choices=["cpu", "cuda"], help="Taichi arch (default cpu)")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs after the warm-up call")
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    return parser.parse_args()


def standalone_main(run, doc: str, report=None) -> None:
    """Entry point of a kernel speed test with its own input: run(repeats) -> rows; report(rows) prints
    extra lines after the table (optional)."""
    from spraytaichi.compute import device

    args = bench_arguments(doc)
    arch = device.init(args.arch)
    rows = run(args.repeats)
    for row in rows:
        row["arch"] = arch
    print_table(rows)
    if report is not None:
        report(rows)
    write_results(args.json, rows)


def bench_main(run, doc: str) -> None:
    """Entry point of one kernel speed test file: run(problem, repeats) -> rows on the die problem."""
    from spraytaichi.compute import device

    args = bench_arguments(doc)
    arch = device.init(args.arch)
    rows = run(die_problem(), args.repeats)
    for row in rows:
        row["arch"] = arch
    print_table(rows)
    write_results(args.json, rows)
