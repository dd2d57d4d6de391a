"""Pareto fronts of multi-objective values (minimisation)."""

from __future__ import annotations

import numpy as np


def pareto_mask(F: np.ndarray) -> np.ndarray:
    """Non-dominated rows (k,) bool of objective values F (k, m) (minimisation): a row is dominated when
    another is no worse in every entry and better in one."""
    F = np.asarray(F, float)
    keep = np.ones(len(F), bool)
    order = np.argsort(F.sum(axis=1))
    for i in order:
        if not keep[i]:
            continue
        dominated = np.all(F[i] <= F, axis=1) & np.any(F[i] < F, axis=1)
        keep &= ~dominated
    return keep
