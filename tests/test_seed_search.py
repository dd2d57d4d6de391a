"""Direction-parallel seed search (Sec. 4.5) on plates, where bisectors are straight lines."""

import math

import numpy as np
import pytest

from spraytaichi.errors import GeodesicError, PathError
from spraytaichi.paths import seed_search as ss
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


@pytest.fixture(scope="module")
def plate(taichi_cpu):
    """A 160 x 80 mm plate, irregular triangulation."""
    shape = make_shape("plane", edge_mm=2.5, size_mm=(160.0, 80.0), jitter=0.2, seed=4)
    return Surface(shape.vertices, shape.faces, given_normals=shape.normals, name="plane",
                   boundary_sides=shape.boundary_sides)


def point_distance(surface, point):
    from spraytaichi.surface.locate import surface_locator

    face, bary, _ = surface_locator(surface).locate(np.asarray(point, dtype=float)[None])
    return surface.geodesic_solver.solve((face, bary))[0]


def test_the_bisector_of_two_points_on_a_plate_is_their_perpendicular_bisector(plate):
    d_p, d_q = point_distance(plate, [-10.0, 5.0, 0.0]), point_distance(plate, [10.0, 5.0, 0.0])
    (line,) = ss.bisector(plate, d_p, d_q)
    # d_p - d_q is interpolated linearly along the edges: its zero moves by about h^2 / (8 r), r ~ 10 mm
    assert np.abs(line[:, 0]).max() < 0.1
    assert line[:, 1].min() == pytest.approx(-40.0) and line[:, 1].max() == pytest.approx(40.0)
    with pytest.raises(PathError, match="no bisector"):
        ss.bisector(plate, d_p, d_p)


def test_a_straight_seed_gives_straight_isolines_on_both_sides(plate):
    seed = [np.array([[-23.0, -40.0, 0.0], [-23.0, 40.0, 0.0]])]
    evaluation = ss.evaluate_seed(plate, seed, 10.0)
    # |x + 23| reaches 103 mm to the right and 57 mm to the left: levels 10..100 and 10..50
    assert evaluation.objectives[0] == 10 + 5
    assert evaluation.objectives[1] < 1e-9          # a plane does not bend
    assert evaluation.objectives[2] < 0.02          # straight lines do not turn (rad, summed over 18 lines)
    # a point seed gives circles: their geodesic curvature sums to about 2 pi per full circle
    point = ss.evaluate_seed(plate, [np.array([[0.0, 0.0, 0.0]])], 10.0)
    assert point.objectives[2] > 2.0 * math.pi


def test_lower_boundary_seed_is_the_named_side(plate):
    (line,) = ss.lower_boundary_seed(plate)
    assert np.allclose(line[:, 1], -40.0) and len(line) > 10


def test_pareto_mask_against_brute_force():
    rng = np.random.default_rng(0)
    values = rng.integers(0, 6, size=(60, 3)).astype(float)
    mask = ss.pareto_mask(values)
    for i, row in enumerate(values):
        dominated = any(np.all(other <= row) and np.any(other < row) for other in values)
        assert mask[i] == (not dominated)


def test_refinement_angles_lie_within_half_a_step_of_the_front():
    angles = np.arange(4) * math.pi / 4
    objectives = np.array([[3.0, 1.0, 1.0], [1.0, 3.0, 1.0], [3.0, 3.0, 3.0], [4.0, 4.0, 4.0]])
    new = ss.refinement_angles(angles, objectives, 5, math.pi / 4)
    assert len(new) == 5
    gap = np.abs(new[:, None] - angles[None, :2]) % math.pi
    nearest = np.min(np.minimum(gap, math.pi - gap), axis=1)  # angles are directions modulo pi
    assert (nearest > 0).all() and (nearest < math.pi / 8).all()


def test_grid_search_on_a_plate_finds_the_seed_along_the_long_side(plate):
    lines = []
    result = ss.search_seed(plate, spacing_mm=10.0, n_points=4, n_directions=4, n_refine=2, weights=[1.0, 0.0, 0.0],
                            progress=lines.append)
    assert result.evaluations == 4 * (4 + 2) and len(lines) == 4
    # every second point lies the semicircle's radius from its sample point (a plane: exactly)
    walked = np.linalg.norm(result.q_points - result.sample_points[result.pair_point], axis=1)
    assert np.all((np.abs(walked - result.radius_mm) < 1e-9) | (walked < result.radius_mm))
    assert np.array_equal(result.pareto, ss.pareto_mask(result.objectives))
    assert result.chosen == int(np.argmin(result.objectives[:, 0]))
    # a line across the short side needs 6 or 7 isolines at 10 mm (the plate is 80 mm wide), one
    # across the long side 14: the best seed runs along the long side (q beside p in y, angle pi / 2)
    best = result.objectives[result.chosen]
    assert best[0] <= 7 and abs(result.angle[result.chosen] - math.pi / 2) < math.pi / 4
    assert np.abs(np.vstack(result.chosen_seed)[:, 1] - np.vstack(result.chosen_seed)[:, 1].mean()).max() < 1.0
    # evaluating a pair again gives the same objectives; the extremal members are Pareto members
    again = ss.evaluate_pair(plate, result, result.chosen)
    np.testing.assert_allclose(again.objectives, result.objectives[result.chosen])
    extremal = ss.extremal_members(result)
    assert all(result.pareto[i] for i in extremal.values())
    assert result.objectives[extremal["f_count"], 0] == result.objectives[:, 0].min()
    # the lower boundary needs 7 (levels 10..70 on one side)
    assert ss.evaluate_seed(plate, ss.lower_boundary_seed(plate), 10.0).objectives[0] == 7


def test_the_bisector_distance_from_its_segments_in_their_faces_is_the_polyline_distance(plate):
    d_p, d_q = point_distance(plate, [-33.0, 5.0, 0.0]), point_distance(plate, [-13.0, 5.0, 0.0])
    lines = ss.bisector_isolines(plate, d_p, d_q)
    from_segments, sid = plate.geodesic_solver.solve_face_segments(*ss.seed_segments(lines))
    from_polyline, _ = plate.geodesic_solver.solve([ss.seed_polyline(line) for line in lines])
    # a plane: the exact distance from the polyline (which runs within 0.1 mm of x = -23) is the smallest
    # distance from its segments. The solver keeps 3 windows per half-edge, and this kinked line needs more in
    # places: both forms are within 0.015 mm of it (segments 0.0119, polyline 0.0144), the segments in their
    # faces no less accurate than the located polyline
    vertices = plate.vertices
    exact = np.full(len(vertices), np.inf)
    for _, a, b in zip(*ss.seed_segments(lines)):
        t = np.clip((vertices - a) @ (b - a) / max((b - a) @ (b - a), 1e-300), 0.0, 1.0)
        exact = np.minimum(exact, np.linalg.norm(vertices - (a + t[:, None] * (b - a)), axis=1))
    assert np.abs(from_segments - exact).max() <= np.abs(from_polyline - exact).max() < 0.015
    assert np.abs(from_segments - np.abs(plate.vertices[:, 0] + 23.0)).max() < 0.1
    assert (sid == 0).all()
    # as test_a_straight_seed_gives_straight_isolines_on_both_sides: levels 10..100 and 10..50
    evaluation = ss.bisector_evaluation(plate, d_p, d_q, 10.0)
    assert evaluation.objectives[0] == 10 + 5 and evaluation.objectives[1] < 1e-9
    with pytest.raises(GeodesicError, match="outside"):
        plate.geodesic_solver.solve_face_segments([plate.n_faces], np.zeros((1, 3)), np.ones((1, 3)))


def test_the_grid_search_objectives_equal_the_full_evaluation_bit_for_bit(plate):
    # bisector_objectives (packed isolines, per-mesh tables) against bisector_evaluation (Isoline objects)
    from spraytaichi.geodesic.level_sets import edge_table

    edges = edge_table(plate.faces, across=True)
    tables = ss.search_tables(plate)
    d_p = point_distance(plate, [-12.0, 4.0, 0.0])
    for q in ([9.0, -6.0, 0.0], [0.5, 25.0, 0.0], [-30.0, 30.0, 0.0]):
        d_q = point_distance(plate, q)
        full = ss.bisector_evaluation(plate, d_p, d_q, 10.0, group=3, edges=edges)
        assert full.objectives[0] >= 5
        for with_tables in (None, tables):
            got = ss.bisector_objectives(plate, d_p, d_q, 10.0, group=3, edges=edges, tables=with_tables)
            assert np.array_equal(got, full.objectives)
