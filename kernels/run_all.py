"""Run every kernel speed test and print one table (`make bench`).

The deposition, occlusion and cover kernels share the die-part problem; the geodesic, smoothing and
inverse-kinematics, shape-meshing, milling and isoline-objective tests build their own inputs (see each file's docstring).

    python kernels/run_all.py [--arch cpu|cuda] [--json results/bench.json]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_cover  # noqa: E402
import bench_deposition  # noqa: E402
import bench_error_iteration  # noqa: E402
import bench_geodesic  # noqa: E402
import bench_ik  # noqa: E402
import bench_isoline_objective  # noqa: E402
import bench_isolines  # noqa: E402
import bench_milling  # noqa: E402
import bench_occlusion  # noqa: E402
import bench_placement  # noqa: E402
import bench_shapes  # noqa: E402
import bench_smoothing  # noqa: E402
from common import bench_arguments, die_problem, print_table, write_results  # noqa: E402


def main() -> None:
    args = bench_arguments(__doc__)
    from spraytaichi.compute import device

    arch = device.init(args.arch)
    start = time.perf_counter()
    problem = die_problem()
    print(f"problem: die part {problem.surface.n_faces:,} triangles, {len(problem.samples):,} samples, "
          f"{len(problem.guns):,} guns at 100 mm (set-up {time.perf_counter() - start:.1f} s, arch {arch})")
    rows = (bench_occlusion.run(problem, args.repeats) + bench_deposition.run(problem, args.repeats)
            + bench_cover.run(problem, args.repeats) + bench_geodesic.run(problem, args.repeats)
            + bench_smoothing.run(args.repeats) + bench_ik.run(args.repeats) + bench_ik.run_joint_path(args.repeats)
            + bench_placement.run(args.repeats) + bench_shapes.run(args.repeats) + bench_milling.run(args.repeats)
            + bench_error_iteration.run(args.repeats) + bench_isoline_objective.run(args.repeats)
            + bench_isolines.run(args.repeats))
    for row in rows:
        row["arch"] = arch
    print_table(rows)
    write_results(args.json, rows)


if __name__ == "__main__":
    main()
