"""Medial axes on the parts nobody tuned for (docs/medial_axes.md): the die part, the wavy free-form
panel and its CAD-style triangulation, and a notched plate before and after pruning.

Run from the repository root:  PYTHONPATH=$PWD python docs/images/medial_axes.py
Writes docs/images/medial_axes.png and prints what each axis looks like.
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
from spraytaichi.surface.mesh import Surface  # noqa: E402
from spraytaichi.surface.panels import cad_panel, wavy_panel  # noqa: E402
from spraytaichi.surface.shapes import make_shape  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from test_medial_axis import notched_rectangle, polygon_plate  # noqa: E402


def describe(name, surface, axis, seconds):
    degree = axis.degree
    print(f"{name}: {surface.n_faces} faces, mean edge {surface.mean_edge_length:.2f} mm, {seconds:.2f} s; "
          f"axis {axis.count} points, length {axis.length:.0f} mm, {int((degree == 1).sum())} leaves, "
          f"{int((degree >= 3).sum())} branching points, distance {axis.distance.min():.1f}-{axis.distance.max():.1f} mm"
          + (f"; pruning removed {axis.removed.count} points" if axis.removed is not None else ""))


def draw(ax, surface, axis, title, removed=None):
    for loop in surface.boundary_loops:
        ring = surface.vertices[np.append(loop, loop[0])]
        ax.plot(ring[:, 0], ring[:, 1], color="0.3", lw=0.8)
    if removed is not None and removed.count:
        for i, j in removed.edges:
            ax.plot(removed.points[[i, j], 0], removed.points[[i, j], 1], color="0.7", lw=1.2)
    segments = axis.points[axis.edges][:, :, :2]
    colour = axis.distance[axis.edges].mean(axis=1)
    from matplotlib.collections import LineCollection

    lines = LineCollection(segments, array=colour, cmap="viridis", linewidths=2.0)
    ax.add_collection(lines)
    plt.colorbar(lines, ax=ax, shrink=0.7, label="distance to the boundary (mm)")
    ax.set_title(title, fontsize=9)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")


def main():
    ensure_init()
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
    mesh = make_shape("die_part", edge_mm=3.0)
    die = Surface(mesh.vertices, mesh.faces, name="die part")
    start = time.perf_counter()
    axis = medial_axis(die)
    describe("die part", die, axis, time.perf_counter() - start)
    draw(axes[0, 0], die, axis, f"die part ({die.n_faces} triangles, 60 mm deep): medial axis of the flange edge")
    vertices, faces = wavy_panel()
    panel = Surface(vertices, faces, name="wavy panel")
    start = time.perf_counter()
    axis = medial_axis(panel, pruning=MedialAxisPruning())
    describe("wavy panel, pruned", panel, axis, time.perf_counter() - start)
    draw(axes[0, 1], panel, axis, f"wavy panel ({panel.n_faces} triangles), pruned (slope 0.5; grey: removed)",
         axis.removed)
    vertices, faces = cad_panel()
    cad = Surface(vertices, faces, name="CAD-style panel")
    start = time.perf_counter()
    axis = medial_axis(cad)
    describe("CAD-style panel", cad, axis, time.perf_counter() - start)
    draw(axes[1, 0], cad, axis, f"the same panel tessellated as a CAD export ({cad.n_faces} long thin triangles)")
    plate = polygon_plate(notched_rectangle(160.0, 60.0, [(-20.0, 6.0, 4.0, -1), (20.0, 6.0, 4.0, 1)]), 2.0, 0.3, 7)
    start = time.perf_counter()
    axis = medial_axis(plate, pruning=MedialAxisPruning())
    describe("notched plate, pruned", plate, axis, time.perf_counter() - start)
    draw(axes[1, 1], plate, axis, "notched 160 x 60 mm plate, pruned (slope 0.5; grey: removed)", axis.removed)
    fig.tight_layout()
    out = Path(__file__).with_suffix(".png")
    fig.savefig(out, dpi=110)
    print("wrote", out)


if __name__ == "__main__":
    main()
