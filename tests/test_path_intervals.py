"""The path interval omega of Eq. 3.8 from the distances to the neighbouring lines, against closed forms,
and the free-form test panels."""

import numpy as np
import pytest

from spraytaichi.geodesic.level_sets import Isoline
from spraytaichi.paths.patterns import NEIGHBOUR_TOLERANCE, PolylineDistance, neighbour_intervals, running_median
from spraytaichi.surface.panels import cad_panel, lower_edge_polyline, wavy_height, wavy_panel


def flat_line(value: float, xy: np.ndarray, closed: bool = False) -> Isoline:
    """An isoline in the plane z = 0 through the points xy (k, 2); no mesh location needed here."""
    points = np.column_stack([xy, np.zeros(len(xy))])
    count = len(points)
    return Isoline(value=value, points=points, face=np.zeros(count, dtype=np.int64), bary=np.full((count, 3), 1 / 3),
                   normals=np.tile([0.0, 0.0, 1.0], (count, 1)), closed=closed)


def noisy(lines, spacing, rng, level=0.04):
    """Fallback intervals: the spacing with +-level noise, as the per-face gradient gives on a mesh."""
    return [spacing * (1.0 + rng.uniform(-level, level, len(line))) for line in lines]


def test_parallel_lines_give_their_spacing_despite_a_noisy_gradient_estimate():
    spacing = 8.0
    x = np.linspace(0.0, 100.0, 137)  # points not aligned between the lines
    lines = [flat_line(4.0 + spacing * k, np.column_stack([x + 0.3 * k, np.full_like(x, 4.0 + spacing * k)]))
             for k in range(6)]
    rng = np.random.default_rng(1)
    result = neighbour_intervals(lines, spacing, noisy(lines, spacing, rng))
    for line, interval in zip(lines, result):
        inner = (line.points[:, 0] > 2.0) & (line.points[:, 0] < 98.0)  # ends: the neighbour's end is beside
        np.testing.assert_allclose(interval[inner], spacing, rtol=1e-9)


def test_concentric_circles_give_their_radial_spacing():
    spacing = 6.0
    lines = []
    for k in range(1, 8):
        radius = spacing * k
        angle = np.linspace(0.0, 2 * np.pi, int(40 * k), endpoint=False) + 0.1 * k
        lines.append(flat_line(radius, radius * np.column_stack([np.cos(angle), np.sin(angle)]), closed=True))
    result = neighbour_intervals(lines, spacing, noisy(lines, spacing, np.random.default_rng(2)))
    def sag(k):  # the sides of the polygon of loop k lie inside its circle by up to r (1 - cos(pi / n))
        return spacing * k * (1.0 - np.cos(np.pi / (40 * k))) if k >= 1 else 0.0

    for k, interval in zip(range(1, 8), result):
        np.testing.assert_allclose(interval, spacing, atol=sag(k - 1) + sag(k + 1) + 1e-9)


def test_a_fan_of_lines_gives_r_sin_of_the_angle_step():
    """Rays from the origin at angles k * step: the distance from a point at radius r on one ray to its
    neighbours is r sin(step); the gradient estimate is r * step (the angle field's |grad| = 1 / r)."""
    step = 0.08
    radius = np.linspace(20.0, 80.0, 61)
    lines = [flat_line(step * k, np.column_stack([radius * np.cos(step * k), radius * np.sin(step * k)]))
             for k in range(5)]
    fallback = [radius * step for _ in lines]
    result = neighbour_intervals(lines, step, fallback)
    for interval in result[1:-1]:
        inner = slice(1, -1)  # the end points' feet on the neighbour ray lie inside it too, but keep clear
        np.testing.assert_allclose(interval[inner], radius[inner] * np.sin(step), rtol=1e-9)
    # one neighbour only; the first point's foot lies before the start of the neighbour ray
    np.testing.assert_allclose(result[0][1:], radius[1:] * np.sin(step), rtol=1e-9)


def test_a_missing_or_far_neighbour_keeps_the_reference():
    spacing = 5.0
    x = np.linspace(0.0, 50.0, 51)
    short = flat_line(spacing, np.column_stack([x[x <= 20.0], np.full((x <= 20.0).sum(), spacing)]))
    lines = [flat_line(0.0, np.column_stack([x, np.zeros_like(x)])), short]
    fallback = [np.full(len(line), 5.1) for line in lines]
    first = neighbour_intervals(lines, spacing, fallback)[0]
    np.testing.assert_allclose(first[x <= 20.0], spacing, rtol=1e-9)
    # past the short line's end its distance grows beyond the tolerance: the reference stays
    far = (x > 20.0) & (np.hypot(x - 20.0, spacing) > (1 + NEIGHBOUR_TOLERANCE) * 5.1)
    np.testing.assert_allclose(first[far], 5.1)
    assert far.sum() > 20
    alone = neighbour_intervals(lines[:1], spacing, fallback[:1])[0]
    np.testing.assert_allclose(alone, 5.1)


def test_polyline_distance_is_the_exact_point_to_segment_distance():
    rng = np.random.default_rng(3)
    line = np.column_stack([np.linspace(0.0, 30.0, 4), np.array([0.0, 5.0, -2.0, 1.0]), np.zeros(4)])  # long segments
    points = np.column_stack([rng.uniform(0, 30, 50), rng.uniform(-6, 6, 50), rng.uniform(-1, 1, 50)])
    got = PolylineDistance([line], [False], 1.0).distance(points)
    a, b = line[:-1], line[1:]
    t = np.clip(np.einsum("pkd,kd->pk", points[:, None] - a, b - a) / np.sum((b - a) ** 2, axis=1), 0, 1)
    expected = np.linalg.norm(points[:, None] - (a + t[..., None] * (b - a)), axis=2).min(axis=1)
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_running_median_removes_an_outlier_and_keeps_a_trend():
    x = np.linspace(0.0, 40.0, 41)
    points = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    values = 8.0 + 0.01 * x
    values[20] = 6.0
    result = running_median(points, values, False, 8.0)
    np.testing.assert_allclose(result[15:26], 8.0 + 0.01 * x[15:26], atol=0.011)


def test_wavy_panel_and_cad_panel_are_deterministic_height_fields():
    vertices, faces = wavy_panel(4000, seed=5)
    again, _ = wavy_panel(4000, seed=5)
    np.testing.assert_array_equal(vertices, again)
    assert 3800 <= len(vertices) <= 4200
    assert np.ptp(vertices[:, 0]) == pytest.approx(240.0) and np.ptp(vertices[:, 1]) == pytest.approx(180.0)
    np.testing.assert_allclose(vertices[:, 2], wavy_height(vertices[:, 0], vertices[:, 1], 5))
    for v, f in ((vertices, faces), cad_panel(seed=5)):
        p = v[f]
        normal_z = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
        assert (normal_z > 0).all()  # every face up, none degenerate
        xy_area = 0.5 * normal_z.sum()
        assert xy_area == pytest.approx(240.0 * 180.0, rel=1e-9)  # the triangles tile the rectangle
    v, f = cad_panel(seed=5)
    edges = np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=2)
    assert (edges.max(axis=1) / edges.min(axis=1)).max() > 8  # CAD-style slivers
    seed = lower_edge_polyline(seed=5)
    assert np.allclose(seed[:, 1], -90.0) and np.allclose(seed[:, 2], wavy_height(seed[:, 0], seed[:, 1], 5))


@pytest.mark.slow
def test_isolines_meeting_the_far_edge_at_an_angle_get_passes_along_it(taichi_cpu):
    """Half circles around a point seed in the middle of a 200 mm plate's lower edge meet the upper edge
    at angles up to 63 deg; passes copied from the last level only left the upper edge 47 % short
    (measured 2026-12-18). With passes wherever a line has no neighbour on the far side, the constant-speed
    path lays the planned height along the far edge and into its corners."""
    from spraytaichi.compute.bvh import TriangleBVH
    from spraytaichi.deposition.coating import coating_heights, influence_pairs, sample_points_at_vertices
    from spraytaichi.deposition.gun import GunModel
    from spraytaichi.paths.patterns import direction_parallel
    from spraytaichi.paths.spray_path import add_overruns, constant_speed_path, path_guns, speed_for_height
    from spraytaichi.surface.mesh import Surface
    from spraytaichi.surface.shapes import make_shape

    shape = make_shape("plane", edge_mm=4.0)
    plate = Surface(shape.vertices, shape.faces, given_normals=shape.normals, boundary_sides=shape.boundary_sides)
    gun = GunModel()
    radius = gun.footprint_radius(100.0)
    path = direction_parallel(plate, {"point": [0.0, -100.0, 0.0]}, 10.0, edge_passes=int(np.ceil(radius / 10.0)))
    spray = constant_speed_path(add_overruns(path, radius, plate), standoff_mm=100.0,
                                speed_mm_s=speed_for_height(gun, 0.02, 10.0))
    guns = path_guns(spray, 1.0)
    samples = sample_points_at_vertices(plate)
    heights = coating_heights(gun, guns, samples, influence_pairs(TriangleBVH(plate.vertices, plate.faces), gun, guns,
                                                                   samples))
    error = heights / 0.02 - 1.0
    xy = plate.vertices[:, :2]
    away_from_seed = np.linalg.norm(xy - [0.0, -100.0], axis=1) > 60.0  # the seed point is on the rim: left out
    assert np.abs(error[away_from_seed]).max() < 0.01
    upper = xy[:, 1] > 99.9
    assert np.abs(error[upper]).max() < 0.01
