"""Contour-parallel isoline optimisation (docs/medial_axes.md, thesis Sec. 4.4.6): the thesis-size lobed
plate (three peaks) optimised by CMA-ES on Eq. 4.9, the wavy free-form panel and a peanut-shaped plate on
an irregular Delaunay mesh likewise (neither tuned on), and a short MO-CMA-ES run on the plate whose front is drawn as pairwise projections (Fig. 4.6).

Run from the repository root:  PYTHONPATH=$PWD python docs/images/contour_optimisation.py [pareto_evaluations]
Writes docs/images/contour_optimisation.png and docs/images/contour_pareto.png and prints the numbers.
"""

import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spraytaichi.compute.device import ensure_init  # noqa: E402
from spraytaichi.geodesic import MedialAxisPruning, medial_axis  # noqa: E402
from spraytaichi.paths.contour_optimisation import (  # noqa: E402
    contour_problem,
    optimise_contour,
    pareto_contour,
    persistent_peaks,
)
from spraytaichi.progress import StageTimer  # noqa: E402
from spraytaichi.surface.lobed_plate import lobed_plate  # noqa: E402
from spraytaichi.surface.mesh import Surface  # noqa: E402
from spraytaichi.surface.panels import wavy_panel  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from test_medial_axis import polygon_plate  # noqa: E402

NAMES = ["f_kg", "f_top", "f_grad", "f_iso"]


def peanut():
    """Two lobes and a waist, r(t) = 40 + 22 cos 2t stretched 1.4 times along x, irregular 2 mm mesh."""
    t = np.linspace(0.0, 2.0 * np.pi, 400, endpoint=False)
    r = 40.0 + 22.0 * np.cos(2.0 * t)
    return polygon_plate(np.column_stack([1.4 * r * np.cos(t), r * np.sin(t)]), 2.0, 0.3, seed=5)


def run(name, surface, timer):
    h = surface.mean_edge_length
    start = time.perf_counter()
    axis = medial_axis(surface, pruning=MedialAxisPruning())
    problem = contour_problem(surface, axis)
    setup = time.perf_counter() - start
    w0 = problem.initial_weights
    start = time.perf_counter()
    for _ in range(20):
        problem.objectives(w0)
    one = (time.perf_counter() - start) / 20
    start = time.perf_counter()
    problem.depth(w0, exact=True)
    exact = time.perf_counter() - start
    result = optimise_contour(problem, max_evaluations=2000, seed=0, timer=timer)
    before = persistent_peaks(surface.faces, problem.depth(w0), h)
    after = persistent_peaks(surface.faces, problem.depth(result.weights), h)
    gap = np.abs(problem.depth(result.weights, exact=True) - problem.depth(result.weights)).max()
    print(f"{name}: {surface.n_vertices} vertices, {surface.n_faces} faces, h {h:.3f} mm; axis {axis.count} points, "
          f"{problem.nodes.count} nodes (deviation {problem.nodes.deviation:.3f} mm); set-up {setup:.2f} s; one "
          f"evaluation {1e3 * one:.1f} ms (with the Eq. 4.4 geodesic solve instead: {1e3 * exact:.0f} ms)")
    print(f"  peaks {before} -> {after}; f {result.start_fitness:.4g} -> {result.fitness:.4g} in {result.evaluations} "
          f"evaluations, {result.seconds:.1f} s; objectives {np.round(result.start_objectives.as_array(), 5).tolist()} "
          f"-> {np.round(result.objectives.as_array(), 5).tolist()}; axis-graph vs geodesic Eq. 4.4 at the result: "
          f"{gap:.3g} mm")
    return problem, result


def draw_isolines(ax, surface, depth, axis, title, step=3.0):
    v = surface.vertices
    ax.tricontour(v[:, 0], v[:, 1], surface.faces, depth, levels=np.arange(step, depth.max(), step), linewidths=0.6,
                  colors="k")
    ax.plot(*axis.points[:, :2].T, ".", ms=1.5, color="tab:red")
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.axis("off")


def main(pareto_evaluations: int = 2500):
    ensure_init()
    timer = StageTimer("contour")
    plate = lobed_plate()
    panel = Surface(*wavy_panel())
    plate_problem, plate_result = run("lobed plate", plate, timer)
    panel_problem, panel_result = run("wavy panel", panel, timer)
    nut = peanut()
    nut_problem, nut_result = run("peanut", nut, timer)
    fig, axes = plt.subplots(3, 2, figsize=(11, 9.5))
    for row, (surface, problem, result, name) in enumerate([(plate, plate_problem, plate_result, "lobed plate"),
                                                           (panel, panel_problem, panel_result, "wavy panel"),
                                                           (nut, nut_problem, nut_result, "peanut")]):
        h = surface.mean_edge_length
        for col, (weights, label) in enumerate([(problem.initial_weights, "original d_S"),
                                                (result.weights, "optimised, Eq. 4.9")]):
            depth = problem.depth(weights)
            peaks = persistent_peaks(surface.faces, depth, h)
            draw_isolines(axes[row, col], surface, depth, problem.axis, f"{name}: {label}, {peaks} peak(s)")
        axes[row, 1].plot(*problem.axis.points[problem.nodes.point, :2].T, "o", ms=3, color="tab:blue")
    fig.tight_layout()
    out = Path(__file__).with_name("contour_optimisation.png")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    if pareto_evaluations > 0:
        population = 50
        front = pareto_contour(plate_problem, population=population, max_evaluations=pareto_evaluations, seed=0,
                               timer=timer)
        print(f"Pareto: population {population}, {front.evaluations} evaluations, {front.seconds:.1f} s, "
              f"{len(front.objectives)} non-dominated; min {np.round(front.objectives.min(axis=0), 5).tolist()}")
        fig, axes = plt.subplots(2, 3, figsize=(11, 6.5))
        pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
        for k, (i, j) in enumerate(pairs):
            ax = axes.flat[k]
            ax.scatter(front.objectives[:, i], front.objectives[:, j], s=4)
            ax.scatter(*front.start_objectives[[i, j]], marker="x", color="k")
            ax.set_xlabel(NAMES[i])
            ax.set_ylabel(NAMES[j])
            ax.set_title(f"view {k + 1}", fontsize=9)
        fig.tight_layout()
        out = Path(__file__).with_name("contour_pareto.png")
        fig.savefig(out, dpi=110)
        print(f"wrote {out}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2500)
