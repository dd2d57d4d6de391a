"""The window solver's state between solves and its work counters (spraytaichi.compute.geodesic_windows).

Each solve empties a half-edge's window slots when its first window of the solve arrives, so a solve must not
depend on what was solved before on the same mesh; the counters must account for every heap entry."""

import numpy as np

from spraytaichi.geodesic.distance import GeodesicSolver
from spraytaichi.surface.saddle_rich import noisy_sphere, torus


def test_a_solve_does_not_depend_on_the_solves_before_it(taichi_cpu):
    """Solves in a different order on one solver, and on a fresh one, give bit-identical distances and ids."""
    vertices, faces = torus(48, 16)
    used = GeodesicSolver(vertices, faces)
    first, first_id = used.solve([5])
    used.solve([100, 300], weights=[0.0, 4.0])  # many slots filled
    local, local_id = used.solve([200], max_distance=8.0)  # few slots: the rest must have been emptied
    again, again_id = used.solve([5])
    fresh_local, fresh_local_id = GeodesicSolver(vertices, faces).solve([200], max_distance=8.0)
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(again_id, first_id)
    np.testing.assert_array_equal(local, fresh_local)
    np.testing.assert_array_equal(local_id, fresh_local_id)
    assert np.isinf(local).sum() > len(vertices) // 2  # the local solve really stopped early


def test_the_work_counters_account_for_every_heap_entry(taichi_cpu):
    """Every push is a vertex improvement or a stored window, and every pop is processed, stale or dropped."""
    vertices, faces = noisy_sphere(subdivisions=3)
    solver = GeodesicSolver(vertices, faces)
    solver.solve([7])
    c = solver.work_counters
    assert c["heap_overflow"] == 0 and c["heap_size"] == 0
    assert c["heap_pushes"] == c["vertex_pushes"] + c["windows_stored"]
    assert c["heap_pushes"] == (c["vertices_processed"] + c["stale_vertex_pops"] + c["windows_processed"]
                                + c["windows_dropped_at_pop"] + c["stale_window_pops"])
    assert c["windows_processed"] == solver.windows_processed
    assert c["vertices_processed"] >= len(vertices)  # every vertex of the closed mesh is reached and processed
    assert c["windows_stored"] <= c["windows_offered"]
