"""Kernel speed test: geodesic Gaussian convolution of a metric-tensor field (thesis Sec. 3.4.4).

Smoothing a 3x3 tensor per vertex (9 channels) over neighbourhoods of radius 10 mm on the saddle at
about 20,000 vertices: the Taichi weighted-average kernel against scipy.sparse (CSR matrix times the
(n, 9) field, divided by the row sums) on the same neighbourhoods and weights. The set-up (KD-tree
neighbourhoods, graph-distance filter, weights) is timed once and reported apart.

    python kernels/bench_smoothing.py [--arch cpu|cuda] [--repeats N] [--json F]
"""

from __future__ import annotations

import time

import numpy as np
from common import standalone_main, time_call


def run(repeats: int = 7, edge_mm: float = 1.45, radius_mm: float = 10.0) -> list[dict]:
    from spraytaichi.geodesic.fields import GaussianSmoother
    from spraytaichi.surface.shapes import make_shape

    shape = make_shape("saddle", edge_mm=edge_mm)
    start = time.perf_counter()
    smoother = GaussianSmoother(shape.vertices, shape.faces, radius_mm)
    setup = time.perf_counter() - start
    rng = np.random.default_rng(0)
    field = rng.normal(size=(len(shape.vertices), 3, 3))
    taichi = time_call(lambda: smoother.apply(field), repeats)
    reference = time_call(lambda: smoother.apply_numpy(field), repeats)
    difference = float(np.abs(smoother.apply(field) - smoother.apply_numpy(field)).max())
    return [{"kernel": "tensor smoothing (9 channels)",
             "size": f"{len(shape.vertices):,} v, {smoother.mean_neighbourhood:.0f}/nbhd", "taichi": taichi,
             "reference_name": "scipy.sparse CSR", "reference": reference,
             "ratio": taichi["median_s"] / reference["median_s"], "setup_s": setup, "max_abs_difference": difference}]


def report(rows: list[dict]) -> None:
    """The set-up time and the largest difference to scipy."""
    print(f"neighbourhood set-up {rows[0]['setup_s']:.2f} s; max |taichi - scipy| {rows[0]['max_abs_difference']:.2e}")


if __name__ == "__main__":
    standalone_main(run, __doc__, report)
