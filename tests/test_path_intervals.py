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


def square_loop(value: float, half: float, step: float) -> Isoline:
    """The closed square of half-size `half` round the origin, sampled every `step` mm (corners included)."""
    count = int(round(2 * half / step))
    s = np.linspace(-half, half, count, endpoint=False)
    xy = np.vstack([np.column_stack([s, np.full(count, -half)]), np.column_stack([np.full(count, half), s]),
                    np.column_stack([-s, np.full(count, half)]), np.column_stack([np.full(count, -half), -s])])
    return flat_line(value, xy, closed=True)


def test_gaps_count_between_the_two_estimates_and_a_loop_round_a_top_keeps_the_corrected_one():
    """Nested squares one spacing apart, the distance to the outermost growing inwards: the interval is the
    spacing on the sides of every loop and on the whole innermost one (whose corners see the next loop's
    sides one spacing away). On the innermost loop, round the top of the distance, the plain estimate
    reads 1.4 spacings (its faces all straddle the medial axis), the ridge-corrected one the spacing: the
    gap counts, as it lies between them. Where the innermost loop has no neighbour within either estimate
    (its neighbour two spacings away) it keeps the corrected estimate, not the plain one."""
    spacing = 8.0

    def estimates(lines):
        plain = [np.full(len(line), spacing * (1.4 if k == 4 else 1.0)) for k, line in enumerate(lines)]
        return plain, [np.full(len(line), spacing) for line in lines]

    lines = [square_loop(spacing * k, 4.0 + spacing * (4 - k), 0.5) for k in range(5)]  # k = 4: innermost
    plain, corrected = estimates(lines)
    result = neighbour_intervals(lines, spacing, plain, corrected=corrected)
    np.testing.assert_allclose(result[4], spacing, rtol=1e-9)
    for line, interval in zip(lines[:4], result[:4]):
        # beside a corner the next loop's corner is within the tolerance and counts: only the sides
        sides = np.abs(line.points[:, :2]).min(axis=1) < np.abs(line.points[:, :2]).max(axis=1) - spacing
        np.testing.assert_allclose(interval[sides], spacing, rtol=1e-9)
    # checked against the plain estimate alone, the innermost loop's gap is rejected
    np.testing.assert_allclose(neighbour_intervals(lines, spacing, plain)[4], 1.4 * spacing)
    far = [square_loop(spacing * k, 20.0 + spacing * (3 - k), 0.5) for k in range(4)] + [square_loop(4 * spacing, 4.0, 0.5)]
    plain, corrected = estimates(far)
    np.testing.assert_allclose(neighbour_intervals(far, spacing, plain, corrected=corrected)[4], spacing)
    np.testing.assert_allclose(neighbour_intervals(far, spacing, plain)[4], 1.4 * spacing)


def arc_seeded_bowl():
    """U2's untuned bowl rebuilt (a paraboloid of apex radius 300 mm, rim radius 100 mm, Delaunay triangles
    over a 3 mm grid) and a seed along 98 degrees of its rim: a Surface and the seed."""
    from scipy.spatial import Delaunay

    from spraytaichi.surface.mesh import Surface

    rim = 100.0 * np.column_stack([np.cos(t := np.linspace(0, 2 * np.pi, 209, endpoint=False)), np.sin(t)])
    grid = np.mgrid[-100:100:3.0, -100:100:3.0].reshape(2, -1).T + 0.3
    xy = np.vstack([rim, grid[np.linalg.norm(grid, axis=1) < 98.5]])
    faces = Delaunay(xy).simplices.astype(np.int64)
    vertices = np.column_stack([xy, (xy ** 2).sum(axis=1) / 600.0])
    p = vertices[faces]
    down = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2] < 0
    faces[down] = faces[down][:, [0, 2, 1]]
    angle = np.radians(np.linspace(-139.5, -41.5, 58))
    seed = np.column_stack([100.0 * np.cos(angle), 100.0 * np.sin(angle), np.full(58, 100.0 ** 2 / 600.0)])
    return Surface(vertices, faces, name="bowl"), {"polyline": seed.tolist()}


def test_zigzag_interval_on_the_ridge_of_a_distance_is_the_spacing(taichi_cpu):
    """Past the bowl's centre the fronts from the arc's two ends meet on a ridge (the isolines' V corners).
    A geodesic distance has |grad d| = 1, so the path interval is the spacing there too (by the coarea
    formula the strip between two levels has the area spacing x length). The fast geodesic mode's distance
    overshoots beside the ridge (1.0 mm here) unevenly from vertex to vertex, and its face gradients there
    read up to 1.25. Checked against the ridge-corrected estimate alone (a maximum over neighbouring faces)
    the gaps to the neighbour lines were rejected: the ridge band's mean interval was 9.38 mm and its 5th
    percentile 8.55 mm (measured 2026-12-18; the velocity path ran 6 % too fast along the ridge); checked
    against the range between it and the plain estimate, 9.96 mm and 9.70 mm."""
    from spraytaichi.paths.patterns import direction_parallel

    surface, seed = arc_seeded_bowl()
    path = direction_parallel(surface, seed, 10.0)
    x, y = path.points[:, 0], path.points[:, 1]
    ridge = path.on_surface & (np.abs(x) < 15.0) & (y > 10.0) & (y < 85.0)
    assert ridge.sum() > 100
    interval = path.interval[ridge]
    assert abs(interval.mean() - 10.0) < 0.15 and np.percentile(interval, 5) > 9.5, (interval.mean(), np.percentile(interval, 5))
    inside = path.on_surface & (np.hypot(x, y) < 85.0)
    assert np.percentile(path.interval[inside], 1) > 9.5
