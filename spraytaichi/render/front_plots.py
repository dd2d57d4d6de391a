"""Plots of a three-objective solution set (matplotlib, Agg): the pairwise projections and a 3-D view with
the Pareto set marked, as thesis Fig. 4.10 (direction-parallel seed search) and Fig. 4.6."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spraytaichi.errors import RenderError

PAIRS = ((0, 1), (0, 2), (1, 2))


def _mark_choice(ax, objectives, pair, labels, chosen, reference, reference_label: str, legend: bool) -> None:
    """On one projection (objectives i, j): the chosen member (red star), the reference (black cross), the
    axis labels, a grid and (legend) the legend."""
    i, j = pair
    if chosen is not None:
        ax.scatter(objectives[chosen, i], objectives[chosen, j], s=120, c="tab:red", marker="*", label="chosen")
    if reference is not None:
        ax.scatter(reference[i], reference[j], s=60, c="k", marker="x", label=reference_label)
    ax.set_xlabel(labels[i])
    ax.set_ylabel(labels[j])
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(fontsize=7, loc="best")


def plot_front(objectives, pareto, out_png: str | Path, *, title: str, labels: tuple[str, str, str], chosen=None,
               reference=None, reference_label: str = "reference") -> str:
    """All solutions (grey) and the Pareto set (blue) of objectives (k, 3) in three 2-D projections and 3-D.

    pareto (k,) bool; chosen: index of the selected solution (red star); reference (3,) another solution to
    compare with (black cross, reference_label). Rows with a non-finite value are left out. Returns the path.
    """
    objectives = np.asarray(objectives, dtype=np.float64)
    pareto = np.asarray(pareto, dtype=bool)
    if objectives.ndim != 2 or objectives.shape[1] != 3 or pareto.shape != (len(objectives),):
        raise RenderError(f"plot_front needs objectives (k, 3) and pareto (k,), got {objectives.shape}, {pareto.shape}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    finite = np.isfinite(objectives).all(axis=1)
    rest, front = objectives[finite & ~pareto], objectives[finite & pareto]
    figure = plt.figure(figsize=(16, 4.4), dpi=110)
    for slot, (i, j) in enumerate(PAIRS):
        ax = figure.add_subplot(1, 4, slot + 1)
        ax.scatter(rest[:, i], rest[:, j], s=6, c="0.6", label=f"evaluated ({finite.sum()})")
        ax.scatter(front[:, i], front[:, j], s=16, c="tab:blue", label=f"Pareto set ({len(front)})")
        _mark_choice(ax, objectives, (i, j), labels, chosen, reference, reference_label, legend=slot == 0)
    ax = figure.add_subplot(1, 4, 4, projection="3d")
    ax.scatter(rest[:, 0], rest[:, 1], rest[:, 2], s=4, c="0.6")
    ax.scatter(front[:, 0], front[:, 1], front[:, 2], s=12, c="tab:blue")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_zlabel(labels[2])
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out_png)
    plt.close(figure)
    return str(out_png)


def plot_front_pairs(objectives, out_png: str | Path, *, title: str, labels, chosen=None, reference=None,
                     reference_label: str = "reference") -> str:
    """A Pareto set of objectives (k, d), d >= 2, in all d (d - 1) / 2 pairwise projections (as thesis
    Fig. 4.6); chosen: index of the selected member (red star); reference (d,): another solution (black
    cross). Rows with a non-finite value are left out. Returns the path."""
    objectives = np.asarray(objectives, dtype=np.float64)
    if objectives.ndim != 2 or objectives.shape[1] < 2 or len(labels) != objectives.shape[1]:
        raise RenderError(f"plot_front_pairs needs objectives (k, d >= 2) and d labels, got {objectives.shape}, "
                          f"{len(labels)} labels")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    finite = np.isfinite(objectives).all(axis=1)
    pairs = [(i, j) for i in range(objectives.shape[1]) for j in range(i + 1, objectives.shape[1])]
    columns = min(3, len(pairs))
    rows = (len(pairs) + columns - 1) // columns
    figure, axes = plt.subplots(rows, columns, figsize=(4.6 * columns, 4.0 * rows), dpi=110, squeeze=False)
    for slot, (i, j) in enumerate(pairs):
        ax = axes.flat[slot]
        ax.scatter(objectives[finite, i], objectives[finite, j], s=10, c="tab:blue",
                   label=f"Pareto set ({finite.sum()})")
        _mark_choice(ax, objectives, (i, j), labels, chosen, reference, reference_label, legend=slot == 0)
    for ax in list(axes.flat)[len(pairs):]:
        ax.axis("off")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out_png)
    plt.close(figure)
    return str(out_png)
