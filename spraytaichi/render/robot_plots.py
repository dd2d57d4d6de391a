"""Plots of placement optimisation (matplotlib, Agg): sub-objective projections with Pareto fronts
(thesis Fig. 5.4-5.9), best fitness against evaluations (Fig. 5.6/5.9), feasible base positions.

The methods' results are `robot.method_result.MethodResult`; their `objectives` columns are the weighted
terms lambda_l F_l, lambda_alpha F_alpha, lambda_c F_c of Eq. 5.34. Every function writes a PNG and
returns its path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spraytaichi.errors import RenderError

OBJECTIVE_LABELS = ("lambda_l F_l (joint limits)", "lambda_alpha F_alpha (acceleration)", "lambda_c F_c (condition)")
PAIRS = ((0, 1), (0, 2), (1, 2))


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _log_if_wide(ax) -> None:
    """Log scale on an axis whose plotted positive values span more than two decades."""
    data = [c.get_offsets() for c in ax.collections if len(c.get_offsets())]
    if not data:
        return
    values = np.concatenate(data)
    for column, setter in ((0, ax.set_xscale), (1, ax.set_yscale)):
        v = values[:, column]
        if np.all(v > 0) and v.max() > 100 * v.min():
            setter("log")


def plot_objective_projections(sampling, out_png: str | Path, *, title: str, sampling_front=None, mo=None,
                               others=()) -> str:
    """Three 2-D projections of the sub-objectives: the feasible samples of `sampling` (red) with their
    Pareto front (blue), the Pareto set of a multi-objective run `mo` (green), and the feasible
    evaluations of `others` (one colour each).

    sampling_front (f,) bool: which of the f feasible samples `sampling.objectives[sampling.feasible]`
    form the Pareto front (e.g. `pareto_mask` of them); needed when sampling has feasible samples."""
    sampled = None
    if sampling is not None and sampling.n_feasible:
        sampled = sampling.objectives[sampling.feasible]
        front = _front_mask(sampling_front, len(sampled))
    plt = _pyplot()
    figure, axes = plt.subplots(1, 3, figsize=(15, 4.6), dpi=110)
    for ax, (i, j) in zip(axes, PAIRS):
        if sampled is not None:
            ax.scatter(sampled[:, i], sampled[:, j], s=4, c="tab:red", alpha=0.4,
                       label=f"{sampling.method} ({len(sampled)} feasible)")
            ax.scatter(sampled[front, i], sampled[front, j], s=14, c="tab:blue", label=f"Pareto front ({front.sum()})")
        if mo is not None and mo.pareto_objectives is not None and len(mo.pareto_objectives):
            P = mo.pareto_objectives
            ax.scatter(P[:, i], P[:, j], s=14, c="tab:green", marker="^", label=f"{mo.method} Pareto set ({len(P)})")
        for result in others:
            if result.n_feasible:
                F = result.objectives[result.feasible]
                ax.scatter(F[:, i], F[:, j], s=6, alpha=0.6, label=result.method)
        ax.set_xlabel(OBJECTIVE_LABELS[i])
        ax.set_ylabel(OBJECTIVE_LABELS[j])
        _log_if_wide(ax)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out_png)
    plt.close(figure)
    return str(out_png)


def _front_mask(front, n_feasible: int) -> np.ndarray:
    """front as a (n_feasible,) bool array, or RenderError when it is missing or has another length."""
    if front is None:
        raise RenderError("plot_objective_projections needs sampling_front, the Pareto mask of the feasible samples")
    front = np.asarray(front, dtype=bool)
    if front.shape != (n_feasible,):
        raise RenderError(f"sampling_front must have shape ({n_feasible},), got {front.shape}")
    return front


def plot_fitness_history(results: dict, out_png: str | Path, *, title: str) -> str:
    """Best feasible fitness so far against the number of evaluations, one line per method (log x)."""
    plt = _pyplot()
    figure, ax = plt.subplots(figsize=(8, 5), dpi=110)
    for result in results.values():
        h = result.history
        if len(h) == 0:
            continue
        # only the part where a feasible placement is known (penalties are >= 1e3)
        ok = h[:, 1] < 1e3
        if ok.any():
            ax.step(h[ok, 0], h[ok, 1], where="post", label=f"{result.method} ({result.best_fitness:.5g})")
    ax.set_xscale("log")
    ax.set_xlabel("objective evaluations")
    ax.set_ylabel("best fitness so far (Eq. 5.34)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title)
    figure.tight_layout()
    figure.savefig(out_png)
    plt.close(figure)
    return str(out_png)


def plot_reduction(reduction, out_png: str | Path, *, title: str) -> str:
    """Feasible base-origin grid nodes of each heuristic (columns), projected on x-y and x-z (rows)."""
    plt = _pyplot()
    names = list(reduction.masks)
    figure, axes = plt.subplots(2, len(names), figsize=(4.5 * len(names), 8), dpi=110, squeeze=False)
    nodes = reduction.grid.nodes()
    for column, name in enumerate(names):
        P = nodes[reduction.masks[name]]
        for row, (i, j, label) in enumerate(((0, 1, "y [m]"), (0, 2, "z [m]"))):
            ax = axes[row, column]
            ax.scatter(P[:, i], P[:, j], s=2, alpha=0.3)
            ax.set_xlabel("x [m]")
            ax.set_ylabel(label)
            ax.set_aspect("equal")
            if row == 0:
                ax.set_title(f"{name.replace('_', ' ')}: {len(P)} nodes")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out_png)
    plt.close(figure)
    return str(out_png)
