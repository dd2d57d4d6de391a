"""Coating error statistics, as the thesis reports them (Sec. 2.8): errors relative to the mean target."""

from __future__ import annotations

import numpy as np


def relative_error_percent(heights: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(S,) (h - h_target) / mean(h_target) * 100."""
    return (heights - target) / float(np.mean(target)) * 100.0


def coating_metrics(heights: np.ndarray, target: np.ndarray, areas: np.ndarray) -> dict:
    """Error statistics over the samples (each sample counts once, as in the thesis).

    rmse_percent: root mean square of the relative error; max_percent: largest |relative error|;
    mean_percent: mean |relative error|; bias_percent: mean signed relative error;
    deposited_volume_mm3: sum of h * area; target_volume_mm3: sum of h_target * area.
    """
    error = relative_error_percent(heights, target)
    return {
        "rmse_percent": float(np.sqrt(np.mean(error**2))),
        "max_percent": float(np.max(np.abs(error))),
        "mean_percent": float(np.mean(np.abs(error))),
        "bias_percent": float(np.mean(error)),
        "deposited_volume_mm3": float(np.dot(heights, areas)),
        "target_volume_mm3": float(np.dot(target, areas)),
        "height_min_mm": float(np.min(heights)),
        "height_max_mm": float(np.max(heights)),
        "target_mean_mm": float(np.mean(target)),
    }
