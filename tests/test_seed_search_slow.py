"""Sec. 4.5.4 on the die part (24,000 triangles) and on a wavy panel nobody tuned for, on a reduced grid.

The thesis's grid (33 points x (20 + 20) directions) is scenes/isoline_direction_die_part.yaml; here
4 points x (5 + 3) directions keep each test within a minute.
"""

import numpy as np
import pytest

from spraytaichi.paths import seed_search as ss
from spraytaichi.surface.locate import surface_locator
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.panels import wavy_panel
from spraytaichi.surface.shapes import make_shape

pytestmark = pytest.mark.slow
WEIGHTS = [1.0, 0.2, 0.2]


def check_search(surface, result):
    """What holds for any grid search: counts, the Pareto set, Eq. 4.10, and the seed is a bisector."""
    assert result.evaluations == 4 * (5 + 3)
    valid = np.isfinite(result.objectives).all(axis=1)
    assert valid.sum() >= 0.75 * result.evaluations
    assert np.array_equal(result.pareto[valid], ss.pareto_mask(result.objectives[valid]))
    assert not result.pareto[~valid].any()
    score = np.where(valid, np.nan_to_num(result.objectives, posinf=0.0) @ WEIGHTS, np.inf)
    assert result.chosen == int(np.argmin(score))
    # check of the chosen seed: fresh distances from its p and q are equal on it (the same source faces:
    # the window solver's approximation, ~0.03 %, depends on the face a point source is seeded in)
    locate = surface_locator(surface).locate
    k, c = result.pair_point[result.chosen], result.chosen
    p, q = result.sample_points[k], result.q_points[c]
    d_p = surface.geodesic_solver.solve((result.sample_face[k:k + 1], result.sample_bary[k:k + 1]))[0]
    d_q = surface.geodesic_solver.solve((result.q_face[c:c + 1], result.q_bary[c:c + 1]))[0]
    seed = np.vstack(result.chosen_seed)
    face, bary, gap = locate(seed)
    assert gap.max() < 1e-6
    corners = surface.faces[face]
    difference = np.einsum("ki,ki->k", bary, d_p[corners] - d_q[corners])
    assert np.abs(difference).max() < 1e-6  # linear interpolation: the zero isoline is exact
    # the seed passes between p and q
    assert np.linalg.norm(seed - 0.5 * (p + q), axis=1).min() < 0.6 * result.radius_mm
    # the Pareto set holds a trade-off (thesis: from count-dominant to curvature-dominant solutions)
    best_count = int(np.argmin(np.where(valid, result.objectives[:, 0] + 1e-9 * result.objectives[:, 1], np.inf)))
    best_normal = int(np.argmin(np.where(valid, result.objectives[:, 1], np.inf)))
    assert result.pareto[best_count] and result.pareto[best_normal]
    return valid


def test_die_part_seed_search(taichi_cpu):
    shape = make_shape("die_part", edge_mm=2.73)
    surface = Surface(shape.vertices, shape.faces, given_normals=shape.normals, name="die_part",
                      boundary_sides=shape.boundary_sides)
    assert 23_500 < surface.n_faces < 24_500  # the thesis's 24,025
    result = ss.search_seed(surface, spacing_mm=10.0, n_points=4, n_directions=5, n_refine=3, weights=WEIGHTS)
    check_search(surface, result)


def test_wavy_panel_seed_search(taichi_cpu):
    vertices, faces = wavy_panel(n_vertices=12_000, seed=2)
    surface = Surface(vertices, faces, name="wavy_panel")
    result = ss.search_seed(surface, spacing_mm=10.0, n_points=4, n_directions=5, n_refine=3, weights=WEIGHTS, seed=1)
    check_search(surface, result)


def test_the_search_on_two_worker_processes_gives_the_same_evaluations(taichi_cpu):
    shape = make_shape("plane", edge_mm=2.5, size_mm=(160.0, 80.0), jitter=0.2, seed=4)
    plate = Surface(shape.vertices, shape.faces, given_normals=shape.normals, name="plane")
    settings = dict(spacing_mm=10.0, n_points=4, n_directions=4, n_refine=2, weights=WEIGHTS)
    here = ss.search_seed(plate, **settings)
    lines = []
    there = ss.search_seed(plate, workers=2, progress=lines.append, **settings)
    assert there.evaluations == here.evaluations == 4 * (4 + 2) and there.solves == here.solves
    np.testing.assert_array_equal(there.pair_point, here.pair_point)
    np.testing.assert_allclose(there.q_points, here.q_points, rtol=0, atol=1e-12)
    np.testing.assert_allclose(there.objectives, here.objectives, rtol=1e-12)
    assert there.chosen == here.chosen and np.array_equal(there.pareto, here.pareto)
    assert any("local cluster" in line and "2 worker" in line for line in lines)
