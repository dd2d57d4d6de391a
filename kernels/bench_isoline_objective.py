"""Kernel speed test: one direction-parallel objective evaluation (thesis Sec. 4.5.2-4.5.4).

One evaluation of the seed search: the distance from a bisector seed (a polyline source on this
solver's window propagation), its isolines every 10 mm, and their discrete curvatures and objectives
(f_#, f_kn, f_kg). On the die part at about 24,000 faces (the thesis's 24,025: "500 milliseconds per
distance") and on a wavy panel of 16,641 vertices, about 33,000 faces (the thesis's contour-parallel
mesh size). The reference is the same evaluation with potpourri3d's heat-method distance from the
seed's nearest vertices (set up once, not timed). The time of each part of this evaluation (distance,
isolines, objectives) is reported next to the total; the bisector's own cost (one more point distance
and the zero isoline) comes on top in the search and is reported as `bisector_s`.

    python kernels/bench_isoline_objective.py [--arch cpu] [--repeats N] [--json F]
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from common import standalone_main, time_call


def problems():
    from spraytaichi.surface.mesh import Surface
    from spraytaichi.surface.panels import wavy_panel
    from spraytaichi.surface.shapes import make_shape

    shape = make_shape("die_part", edge_mm=2.73)
    yield "die part", Surface(shape.vertices, shape.faces, given_normals=shape.normals, name="die_part")
    vertices, faces = wavy_panel(n_vertices=16_641)
    yield "wavy panel", Surface(vertices, faces, name="wavy_panel")


def bisector_seed(surface):
    """The bisector of two points 25 mm apart across the middle of the part, and its cost (s)."""
    from spraytaichi.paths.seed_search import bisector
    from spraytaichi.surface.locate import surface_locator

    centre = surface.vertices[np.argmin(np.linalg.norm(surface.vertices[:, :2], axis=1))]
    points = np.array([centre + [-12.5, 0.0, 0.0], centre + [12.5, 0.0, 0.0]])
    face, bary, _ = surface_locator(surface).locate(points)
    d_p = surface.geodesic_solver.solve((face[:1], bary[:1]))[0]  # once per sample point in the search
    start = time.perf_counter()
    d_q = surface.geodesic_solver.solve((face[1:], bary[1:]))[0]  # once per pair
    seed = bisector(surface, d_p, d_q)
    return seed, time.perf_counter() - start


def run(repeats: int = 5) -> list[dict]:
    import potpourri3d as pp3d

    from spraytaichi.geodesic.level_sets import edge_table, isolines
    from spraytaichi.paths.isoline_quality import direction_objectives
    from spraytaichi.paths.seed_search import evaluate_seed

    rows = []
    for name, surface in problems():
        edges = edge_table(surface.faces)
        surface.face_normals, surface.vertex_normals  # cached before timing
        surface.geodesic_solver.solve([0])  # set up and compile
        seed, bisector_s = bisector_seed(surface)

        def ours():
            return evaluate_seed(surface, seed, 10.0, group=3, edges=edges)

        heat = pp3d.MeshHeatMethodDistanceSolver(surface.vertices, surface.faces)
        _, nearest = surface.vertex_kdtree.query(np.vstack(seed))
        sources = np.unique(nearest)

        def reference():
            distance = heat.compute_distance_multisource(sources)
            levels = np.arange(10.0, distance.max() - 1e-6, 10.0)
            lines = isolines(surface.vertices, surface.faces, distance, levels, vertex_normals=surface.vertex_normals,
                             edges=edges)
            return direction_objectives(lines, surface.vertices, surface.faces, face_normals=surface.face_normals)

        taichi = time_call(ours, repeats)
        heat_time = time_call(reference, repeats)
        parts = split_times(surface, seed, edges, repeats)
        evaluation = ours()
        rows.append({"kernel": f"isoline objective ({name})", "size": f"{surface.n_faces:,} faces",
                     "taichi": taichi, "reference_name": "potpourri3d heat + same", "reference": heat_time,
                     "ratio": taichi["median_s"] / heat_time["median_s"], "parts_s": parts, "bisector_s": bisector_s,
                     "objectives": evaluation.objectives.tolist(), "isolines": len(evaluation.lines)})
    return rows


def split_times(surface, seed, edges, repeats: int) -> dict:
    """Median seconds of the three parts of one evaluation: distance, isolines, objectives."""
    from spraytaichi.geodesic.level_sets import isolines
    from spraytaichi.paths.isoline_quality import direction_objectives

    parts = {"distance_s": [], "isolines_s": [], "objectives_s": []}
    for _ in range(repeats):
        t0 = time.perf_counter()
        distance, _ = surface.geodesic_solver.solve(seed)
        t1 = time.perf_counter()
        levels = np.arange(10.0, distance.max() - 1e-6, 10.0)
        lines = isolines(surface.vertices, surface.faces, distance, levels, vertex_normals=surface.vertex_normals,
                         edges=edges)
        t2 = time.perf_counter()
        direction_objectives(lines, surface.vertices, surface.faces, face_normals=surface.face_normals)
        t3 = time.perf_counter()
        for key, value in zip(parts, (t1 - t0, t2 - t1, t3 - t2)):
            parts[key].append(value)
    return {key: statistics.median(values) for key, values in parts.items()}


def report(rows: list[dict]) -> None:
    for row in rows:
        parts = ", ".join(f"{key[:-2]} {1e3 * value:.0f} ms" for key, value in row["parts_s"].items())
        print(f"  {row['kernel']}: {parts}; bisector (one point distance + zero isoline) "
              f"{1e3 * row['bisector_s']:.0f} ms; {row['isolines']} isolines, objectives {row['objectives']}")


if __name__ == "__main__":
    standalone_main(run, __doc__, report)
