"""Line plots with matplotlib (Agg backend): convergence of the cover optimisation."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_convergence(history: list[dict], out_png: str | Path, *, title: str) -> str:
    """Objective (log scale, left) and rmse / max coating error in % (right) per LM iteration.

    history: dicts with keys iteration, cost, rmse_percent, max_percent (as cover.solver records them).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    it = np.array([h["iteration"] for h in history])
    cost = np.array([h["cost"] for h in history])
    rmse = np.array([h["rmse_percent"] for h in history])
    worst = np.array([h["max_percent"] for h in history])
    figure, left = plt.subplots(figsize=(7, 4.5), dpi=120)
    left.semilogy(it, cost, "o-", color="black", label="objective Z")
    left.set_xlabel("Levenberg-Marquardt iteration")
    left.set_ylabel("objective Z")
    right = left.twinx()
    right.semilogy(it, rmse, "s--", color="tab:blue", label="rmse [%]")
    right.semilogy(it, worst, "^--", color="tab:red", label="max [%]")
    right.set_ylabel("coating error [% of mean target]")
    lines = left.get_lines() + right.get_lines()
    left.legend(lines, [line.get_label() for line in lines], loc="upper right")
    left.set_title(title)
    left.grid(True, which="both", alpha=0.3)
    figure.tight_layout()
    figure.savefig(out_png)
    plt.close(figure)
    return str(out_png)
