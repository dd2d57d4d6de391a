"""Kernel speed test: the ball-end milling simulation (thesis Sec. 3.5.3) on the saddle of Fig. 3.10.

The saddle at 1.25 mm edges (about 31,000 vertices), the isotropic spiral from the centre for a
25 mm ball and h_0 = 0.1 mm (as scenes/milling_saddle.yaml, first_offset 0.5), sampled every
0.5 mm (about 28,600 ball positions). The Taichi kernel (uniform grid of the ball centres, one
thread per vertex) against the numpy reference (scipy cKDTree neighbour lists within r + cap of each
vertex, the line-ball test vectorised) on the same vertices and balls; the path planning is set-up, timed once and reported
apart, and the first call (kernel compile or cache load) is reported separately.

    python kernels/bench_milling.py [--arch cpu|cuda] [--repeats N] [--json F]
"""

from __future__ import annotations

import time

import numpy as np
from common import standalone_main, time_call


def run(repeats: int = 5, edge_mm: float = 1.25) -> list[dict]:
    from spraytaichi.compute.milling_kernels import material_left, material_left_reference, tool_reach
    from spraytaichi.paths import milling
    from spraytaichi.surface.mesh import Surface
    from spraytaichi.surface.shapes import make_shape

    shape = make_shape("saddle", edge_mm=edge_mm, jitter=0.3)
    surface = Surface(shape.vertices, shape.faces, given_normals=shape.normals, name="saddle")
    radius, h0 = 25.0, 0.1
    start = time.perf_counter()
    plan = milling.plan_milling_path(surface, tool_radius_mm=radius, cusp_height_mm=h0, metric="isotropic",
                                     pattern="contour_parallel", spiral=True, seed={"point": [0.0, 0.0, 0.0]})
    setup = time.perf_counter() - start
    contact, normals = milling.path_samples(plan.path, 0.5)
    centres = contact + radius * normals
    cap = min(0.2 * radius, 10 * h0)
    reach = tool_reach(radius, cap, float(plan.curvature.k1.max()))
    vertices, vertex_normals = surface.vertices, surface.vertex_normals

    def ours():
        return material_left(vertices, vertex_normals, centres, radius, cap, reach)

    def reference():
        return material_left_reference(vertices, vertex_normals, centres, radius, cap)

    taichi = time_call(ours, repeats)
    numpy_time = time_call(reference, max(1, min(repeats, 3)))
    difference = float(np.abs(ours() - reference()).max())
    return [{"kernel": "milling simulation (ball-line)", "size": f"{surface.n_vertices:,} v x {len(centres):,} balls",
             "taichi": taichi, "reference_name": "numpy + cKDTree", "reference": numpy_time,
             "ratio": taichi["median_s"] / numpy_time["median_s"], "setup_s": setup,
             "max_abs_difference_mm": difference}]


if __name__ == "__main__":
    standalone_main(run, __doc__)
