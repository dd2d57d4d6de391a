"""Polyline source seeding (spraytaichi.geodesic.sources): the batched resampling against a piece-by-piece
cut, and the off-surface error naming the right polyline and point when all polylines are checked at once."""

import math

import numpy as np
import pytest

from spraytaichi.errors import GeodesicError
from spraytaichi.geodesic.distance import GeodesicSolver
from spraytaichi.geodesic.sources import resample_polylines
from spraytaichi.surface.shapes import make_shape


def cut_piece_by_piece(points: np.ndarray, spacing: float) -> np.ndarray:
    """Reference: a piece p -> q of length L in ceil(L / spacing) (at least 1) equal parts, ends kept."""
    rows = [points[:1]]
    for p, q in zip(points[:-1], points[1:]):
        count = max(1, math.ceil(np.linalg.norm(q - p) / spacing))
        rows.append(p + (np.arange(1, count + 1)[:, None] / count) * (q - p))
    return np.concatenate(rows)


def test_resampling_all_polylines_at_once_equals_cutting_each_piece():
    rng = np.random.default_rng(5)
    spacing = 0.5
    polylines = [
        rng.normal(scale=3.0, size=(40, 3)),                       # random pieces
        np.array([[1.0, 2.0, 3.0]]),                               # one point: kept as it is
        np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),  # a zero-length piece: one part
        np.array([[0.0, 0.0, 0.0], [1.5, 0.0, 0.0], [1.5, 2.0, 0.0]]),  # lengths 3 and 4 spacings exactly
        np.cumsum(rng.uniform(0.0, 0.5, size=(30, 3)), axis=0),    # pieces about one spacing long
    ]
    samples, owner = resample_polylines(polylines, spacing)
    expected = [cut_piece_by_piece(p, spacing) for p in polylines]
    assert np.array_equal(samples, np.concatenate(expected))
    assert np.array_equal(owner, np.repeat(np.arange(len(polylines)), [len(e) for e in expected]))
    # closed form of the exact multiples: 1 + 3 + 4 samples, 0.5 apart
    exact = samples[owner == 3]
    assert len(exact) == 8
    assert np.allclose(np.linalg.norm(np.diff(exact, axis=0), axis=1), spacing, rtol=0, atol=1e-12)


def test_off_surface_point_names_its_polyline_and_index(taichi_cpu):
    shape = make_shape("plane", edge_mm=20.0, size_mm=(100.0, 100.0))  # the plane z = 0
    solver = GeodesicSolver(shape.vertices, shape.faces)
    on = np.array([[-20.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    off = np.array([[-20.0, 10.0, 0.0], [0.0, 10.0, 0.0], [20.0, 10.0, 5.0], [30.0, 10.0, 7.0]])
    with pytest.raises(GeodesicError, match=r"point 2 of polyline 2 is 5 mm from the surface"):
        solver.solve([on, on[:1], off, on])


def test_the_per_face_tables_of_segment_seeding_match_their_definitions(taichi_cpu):
    shape = make_shape("plane", edge_mm=4.0, size_mm=(40.0, 30.0), jitter=0.2, seed=1)
    mesh = GeodesicSolver(shape.vertices, shape.faces)._seed_mesh
    ring, start = mesh.face_rings
    for f in range(len(mesh.faces)):
        around = np.flatnonzero(np.isin(mesh.faces, mesh.faces[f]).any(axis=1))  # faces sharing a vertex with f
        assert np.array_equal(ring[start[f]:start[f + 1]], around)
    triangles = mesh.vertices[mesh.faces]
    e1, e2 = triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    np.testing.assert_array_equal(mesh.face_frames[:, :9], np.hstack([triangles[:, 0], e1, e2]))
    np.testing.assert_allclose(mesh.face_frames[:, 9], (e1 * e1).sum(axis=1), rtol=1e-14)
    edges = np.roll(mesh.layout, -1, axis=1) - mesh.layout
    np.testing.assert_array_equal(mesh.layout_edges[:, :6], edges.reshape(-1, 6))
    np.testing.assert_allclose(mesh.layout_edges[:, 6:], np.linalg.norm(edges, axis=2), rtol=1e-15)


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Closed form: the distance (n,) of points (n, 3) from the segment a -> b (3,)."""
    t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1)


@pytest.mark.parametrize("through_a_vertex", [False, True])
def test_a_straight_isoline_seeds_its_line_distance_with_the_windows_of_one_segment(taichi_cpu, through_a_vertex):
    from spraytaichi.geodesic.level_sets import isolines
    from spraytaichi.geodesic.sources import corner_ends
    from spraytaichi.paths.seed_search import seed_segments

    shape = make_shape("plane", edge_mm=2.73, size_mm=(100.0, 100.0), seed=3)  # the plane z = 0, jittered lattice
    solver = GeodesicSolver(shape.vertices, shape.faces)
    value = shape.vertices[:, 0] + 0.3 * shape.vertices[:, 1]
    # a level between vertex values, or the value of a vertex near the middle (the line runs through it)
    middle = int(np.argmin(np.linalg.norm(shape.vertices, axis=1)))
    level = value[middle] if through_a_vertex else 0.31
    (line,) = isolines(shape.vertices, shape.faces, value, level)
    faces, start, end = seed_segments([line])
    assert corner_ends(solver._seed_mesh, faces, start, end).any() == through_a_vertex
    d, sid = solver.solve_face_segments(faces, start, end)
    from_segments = solver.windows_processed
    # a straight line from rim to rim: the exact distance is the closed form, to round-off
    np.testing.assert_allclose(d, segment_distance(shape.vertices, line.points[0], line.points[-1]), rtol=0,
                               atol=1e-9)
    assert (sid == 0).all()
    # the same line as one polyline piece (its collinear parts merge into one window per edge): the isoline's
    # segments, laid into their own faces, cost no more than that (0.77 and 0.89 times here; with point windows in
    # the faces beyond each segment end as well they cost 1.76 and 1.81 times)
    solver.solve([np.vstack([line.points[0], line.points[-1]])])
    assert from_segments <= 1.2 * solver.windows_processed


def test_a_bisector_seeded_from_its_segments_is_as_accurate_as_the_solver_on_a_saddle_rich_mesh(taichi_cpu):
    from geodesic_helpers import MEAN_BAR, P99_BAR

    from spraytaichi.paths.seed_search import bisector_isolines, seed_segments
    from spraytaichi.surface.locate import surface_locator
    from spraytaichi.surface.mesh import Surface
    from spraytaichi.surface.saddle_rich import noisy_plate

    surface = Surface(*noisy_plate(), name="noisy plate")  # 19,602 faces, most vertices saddles
    face, bary, _ = surface_locator(surface).locate(np.array([[-30.0, 10.0, 0.0], [-10.0, -5.0, 0.0]]))
    d_p, d_q = (surface.geodesic_solver.solve((face[k:k + 1], bary[k:k + 1]))[0] for k in range(2))
    segments = seed_segments(bisector_isolines(surface, d_p, d_q))
    d, _ = surface.geodesic_solver.solve_face_segments(*segments)
    exact, _ = surface.exact_geodesic_solver.solve_face_segments(*segments)
    far = exact > 2.0 * surface.geodesic_solver.mean_edge_3d
    relative = np.abs(d[far] - exact[far]) / exact[far]
    # issue 10's bars for the default mode, and no value below the exact one beyond round-off (measured: mean
    # 1.4e-4, 99th percentile about 1e-3, largest absolute error 0.15 mm)
    assert relative.mean() <= MEAN_BAR and np.quantile(relative, 0.99) <= P99_BAR
    assert np.abs(d - exact).max() < 0.3
    assert (d >= exact - 1e-9 * np.maximum(exact, 1.0)).all()
