"""Speed test of the parametric shape meshing (spraytaichi.surface.shapes), no Taichi kernel involved.

Every shape at its test edge length (4 mm, die part 2.9 mm) and the plane at 1 mm (about 90,000
triangles), each timed with `time_call`. The reference for the plain lattices is scipy's Delaunay of the
same points, which the row-by-row triangulation replaces (same triangles, about ten times faster on the
large hood). Was a pass/fail timing bar in tests/test_shapes.py (2 s per shape, 5 s for the fine plane);
the tests now check the counts those bars protected.

    python kernels/bench_shapes.py [--repeats N] [--json F]
"""

from __future__ import annotations

from common import bench_arguments, print_table, time_call, write_results


def run(repeats: int = 5) -> list[dict]:
    from scipy.spatial import Delaunay

    from spraytaichi.surface.shapes import SHAPE_NAMES, make_shape

    cases = [(name, 2.9 if name == "die_part" else 4.0) for name in SHAPE_NAMES] + [("plane", 1.0)]
    rows = []
    for name, edge in cases:
        mesh = make_shape(name, edge_mm=edge)
        build = time_call(lambda: make_shape(name, edge_mm=edge), repeats)
        reference = None
        if name != "die_part":  # a plain lattice: its parameter points are the vertices' xy for the plane
            points = mesh.vertices[:, :2]
            reference = time_call(lambda: Delaunay(points), repeats)
        rows.append({"kernel": f"make_shape {name} (edge {edge:g} mm)",
                     "size": f"{len(mesh.vertices):,} v, {len(mesh.faces):,} f", "taichi": build,
                     "reference_name": "scipy Delaunay of the xy" if reference else "-", "reference": reference,
                     "ratio": build["median_s"] / reference["median_s"] if reference else None})
    return rows


def main() -> None:
    args = bench_arguments(__doc__)
    rows = run(args.repeats)
    print_table(rows)
    write_results(args.json, rows)


if __name__ == "__main__":
    main()
