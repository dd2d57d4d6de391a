"""Kernel speed test: isolines of many levels at once (thesis Sec. 3.3.3) against the per-level walk.

`isolines` marches every level in one vectorised pass; the reference is `walked_level_isolines` called
once per level, the method it replaced (same output bit for bit, see tests/test_level_sets.py). Problems:
the geodesic distance from the rim of the die part at about 24,000 faces and from the centre of a wavy
panel of 16,641 vertices (potpourri3d heat method, not timed), isolines every 10 mm, as in one seed-search
evaluation (kernels/bench_isoline_objective.py).

    python kernels/bench_isolines.py [--repeats N] [--json F]
"""

from __future__ import annotations

import numpy as np
from common import standalone_main, time_call


def problems():
    import potpourri3d as pp3d

    from spraytaichi.surface.panels import wavy_panel
    from spraytaichi.surface.shapes import make_shape

    shape = make_shape("die_part", edge_mm=2.73)
    rim = pp3d.MeshHeatMethodDistanceSolver(shape.vertices, shape.faces)
    yield "die part, distance from the rim", shape.vertices, shape.faces, rim.compute_distance_multisource(
        list(shape.boundary_sides["outer"]))
    vertices, faces = wavy_panel(n_vertices=16_641)
    centre = int(np.argmin(np.linalg.norm(vertices[:, :2], axis=1)))
    yield "wavy panel, distance from the centre", vertices, faces, pp3d.MeshHeatMethodDistanceSolver(
        vertices, faces).compute_distance(centre)


def run(repeats: int = 5) -> list[dict]:
    from spraytaichi.geodesic.level_sets import edge_table, isolines, walked_level_isolines
    from spraytaichi.surface.operators import vertex_normals

    rows = []
    for name, vertices, faces, distance in problems():
        vertices, faces = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
        edges = edge_table(faces)
        normals = vertex_normals(vertices, faces)
        levels = np.arange(10.0, distance.max() - 1e-6, 10.0)

        def ours():
            return isolines(vertices, faces, distance, levels, vertex_normals=normals, edges=edges)

        def reference():
            return [line for level in levels
                    for line in walked_level_isolines(vertices, faces, distance, float(level), *edges, normals)]

        fast = time_call(ours, repeats)
        walked = time_call(reference, repeats)
        rows.append({"kernel": f"isolines ({name})", "size": f"{len(faces):,} faces, {len(levels)} levels",
                     "taichi": fast, "reference_name": "per-level walk", "reference": walked,
                     "ratio": fast["median_s"] / walked["median_s"], "isolines": len(ours())})
    return rows


def report(rows: list[dict]) -> None:
    for row in rows:
        print(f"  {row['kernel']}: {row['isolines']} isolines; all levels at once "
              f"{1e3 * row['taichi']['median_s']:.1f} ms, per-level walk {1e3 * row['reference']['median_s']:.1f} ms")


if __name__ == "__main__":
    standalone_main(run, __doc__, report)
