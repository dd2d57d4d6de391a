"""The plot of a scene sweep (`spraytaichi study sweep`): every plotted metric against the varied key."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import RenderError


def sweep_positions(values: list) -> tuple[np.ndarray, list[str] | None]:
    """x positions of the variants (k,): the values themselves when all are numbers, else 0..k-1 with
    the values as tick labels (returned second; None for numbers)."""
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    if numeric:
        return np.asarray(values, dtype=np.float64), None
    return np.arange(len(values), dtype=np.float64), [str(v) for v in values]


def plot_sweep(out_png: str | Path, key: str, values: list, metrics: dict, *, title: str) -> str:
    """One small panel per metric: metrics maps a name to its value per variant (k,) (nan: none), drawn
    against the varied key's values (k,). Returns the path written."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    if not metrics:
        raise RenderError("plot_sweep: no metric to plot")
    x, labels = sweep_positions(values)
    for name, column in metrics.items():
        if len(column) != len(x):
            raise RenderError(f"plot_sweep: metric {name!r} has {len(column)} values for {len(x)} variants")
    n = len(metrics)
    columns = min(3, n)
    rows = math.ceil(n / columns)
    figure = Figure(figsize=(4.2 * columns, 3.0 * rows + 0.6), dpi=110)
    for panel, (name, column) in enumerate(metrics.items(), start=1):
        axes = figure.add_subplot(rows, columns, panel)
        y = np.asarray(column, dtype=np.float64)
        order = np.argsort(x, kind="stable")
        axes.plot(x[order], y[order], "o-", markersize=4)
        axes.set_title(name, fontsize=9)
        axes.set_xlabel(key, fontsize=8)
        axes.tick_params(labelsize=8)
        axes.grid(True, alpha=0.3)
        if labels is not None:
            axes.set_xticks(x, labels)
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out_png)
    return str(out_png)
