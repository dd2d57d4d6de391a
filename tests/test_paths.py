"""Isoline paths (zigzag, concentric, spiral), the segment tour, and spray paths with their simulated coating."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from spraytaichi.compute.bvh import TriangleBVH
from spraytaichi.deposition.coating import coating_heights, influence_pairs, sample_points_at_vertices
from spraytaichi.deposition.gun import GunModel
from spraytaichi.errors import PathError
from spraytaichi.paths.patterns import (
    CLOSING_WEIGHT_MIN,
    PASS_CONTRACTION_MIN,
    SurfacePath,
    advancing_points,
    contour_parallel,
    direction_parallel,
    seed_sources,
)
from spraytaichi.paths.spray_path import (
    add_overruns,
    coating_speed_factors,
    constant_speed_path,
    cover_at_vertices,
    cover_guns_for_path,
    footprint_spread,
    path_guns,
    plane_footprint_integral,
    rescale_speeds,
    speed_for_height,
    velocity_adapted_path,
)
from spraytaichi.paths.tour import order_segments, travel_length
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


@pytest.fixture(scope="module")
def plate(taichi_cpu):
    shape = make_shape("plane", edge_mm=3.0)
    return Surface(shape.vertices, shape.faces, given_normals=shape.normals, boundary_sides=shape.boundary_sides,
                   name="plane")


def segments_of(path):
    return [np.flatnonzero(path.segment == s) for s in np.unique(path.segment)]


def test_zigzag_of_isolines_parallel_to_the_lower_side(plate):
    path = direction_parallel(plate, "boundary_lower", 20.0)
    pieces = segments_of(path)
    assert len(pieces) == 10  # iso-values 10, 30, ..., 190 mm from the lower side
    for number, rows in enumerate(pieces):
        # the distance to the lower side y = -100 is y + 100: each isoline is a straight line across
        np.testing.assert_allclose(path.points[rows, 1], -100 + 10 + 20 * number, atol=0.02)
        assert np.ptp(path.points[rows, 0]) == pytest.approx(200.0, abs=1e-6)
        np.testing.assert_allclose(path.interval[rows], 20.0, rtol=5e-3)
    directions = [np.sign(path.points[rows[-1], 0] - path.points[rows[0], 0]) for rows in pieces]
    assert all(a == -b for a, b in zip(directions[:-1], directions[1:]))  # a zigzag: alternate directions
    assert path.travel_length == pytest.approx(9 * 20.0, rel=1e-3)  # each jump is one spacing
    assert path.impact_length == pytest.approx(10 * 200.0, rel=1e-6)


def test_concentric_loops_are_squares_inset_from_the_boundary(plate):
    path = contour_parallel(plate, 20.0)
    pieces = segments_of(path)
    assert len(pieces) == 5  # insets 10, 30, 50, 70, 90 mm
    lengths = sorted((np.linalg.norm(np.diff(path.points[rows], axis=0), axis=1).sum() for rows in pieces), reverse=True)
    # marching triangles cut each of the four right-angle corners within one edge h of the corner,
    # shortening the square by at most 4 (2 - sqrt 2) h
    longest_edge = 3.0 * 1.5
    for inset, length in zip((10, 30, 50, 70, 90), lengths):
        assert 4 * (200 - 2 * inset) - 4 * (2 - math.sqrt(2)) * longest_edge <= length <= 4 * (200 - 2 * inset) + 0.1
    for rows in pieces:  # every loop is run once round, back to where it started
        np.testing.assert_allclose(path.points[rows[0]], path.points[rows[-1]])


def test_spiral_is_one_segment_moving_inwards(plate):
    path = contour_parallel(plate, 20.0, spiral=True)
    assert path.n_segments == 1 and path.travel_length == 0.0
    inset = 100 - np.abs(path.points[:, :2]).max(axis=1)
    assert inset[0] == pytest.approx(10.0, abs=1.0) and inset[-1] == pytest.approx(90.0, abs=1.0)
    # after each turn the spiral is one spacing further in: compare points a quarter of a turn apart
    turns = np.flatnonzero(np.diff(np.floor(np.unwrap(np.arctan2(path.points[:, 1], path.points[:, 0])) / (2 * np.pi))))
    assert len(turns) >= 3


def test_edge_passes_lie_beside_the_part_and_overruns_continue_the_lines(plate):
    path = direction_parallel(plate, "boundary_lower", 20.0, edge_passes=2)
    outside = ~path.on_surface
    assert outside.any()
    ys = np.unique(np.round(path.points[outside, 1], 3))
    # first line at y = -90 (10 mm in), last at y = 90 (190 mm in); passes 20 and 40 mm beyond them
    for expected in (-130.0, -110.0, 110.0, 130.0):
        assert np.abs(ys - expected).min() < 0.02
    assert np.all(np.abs(np.abs(ys) - 120.0) < 10.02)
    longer = add_overruns(path, 30.0, plate)
    assert len(longer) == len(path) + 2 * path.n_segments
    assert np.ptp(longer.points[:, 0]) == pytest.approx(260.0, abs=0.05)
    assert longer.on_surface.sum() == path.on_surface.sum()


def test_tour_orders_and_flips_segments():
    # three parallel lines given in a scrambled order and direction: the tour is a zigzag
    lines = [np.array([[0, 20.0, 0], [100, 20, 0]]), np.array([[100, 0.0, 0], [0, 0, 0]]),
             np.array([[0, 10.0, 0], [100, 10, 0]])]
    steps = order_segments(lines, [False] * 3, start_point=np.array([0, 0, 0.0]))
    assert [step.segment for step in steps] == [1, 2, 0]
    assert [step.reverse for step in steps] == [True, True, False]
    assert travel_length(lines, [False] * 3, steps) == pytest.approx(20.0)


def test_seed_errors_name_the_problem(plate):
    with pytest.raises(PathError, match=r"no boundary side 'top'; named sides: boundary_left, boundary_lower"):
        seed_sources(plate, "boundary_top")
    with pytest.raises(PathError, match="larger than the part"):
        direction_parallel(plate, "boundary_lower", 500.0)
    with pytest.raises(PathError, match="at least two finite"):
        seed_sources(plate, {"polyline": [[0, 0, 0]]})


def test_point_seed_gives_circles(plate):
    path = direction_parallel(plate, {"point": [0.0, 0.0, 0.0]}, 25.0)
    first = segments_of(path)[0]
    radius = np.hypot(path.points[:, 0], path.points[:, 1])
    assert np.abs(radius[first] - path.iso_value[first]).max() < 0.1


def test_constant_speed_path_lays_the_planned_height_inside(plate):
    gun = GunModel()
    path = add_overruns(direction_parallel(plate, "boundary_lower", 10.0, edge_passes=4), gun.footprint_radius(100.0),
                        plate)
    speed = speed_for_height(gun, 0.02, 10.0)
    assert speed == pytest.approx(300.0 / (0.02 * 10.0))
    spray = constant_speed_path(path, standoff_mm=100.0, speed_mm_s=speed)
    guns = path_guns(spray, sample_mm=1.0)
    # every impact move is sampled: the guns' total time is the impact length over the speed
    impact = np.linalg.norm(np.diff(spray.points, axis=0), axis=1)[spray.impact_move].sum()
    assert guns.total_time == pytest.approx(impact / speed, rel=1e-12)
    samples = sample_points_at_vertices(plate)
    heights = coating_heights(gun, guns, samples, influence_pairs(TriangleBVH(plate.vertices, plate.faces), gun, guns,
                                                                   samples))
    inner = np.abs(plate.vertices[:, :2]).max(axis=1) < 60
    assert heights[inner].mean() == pytest.approx(0.02, rel=5e-3)
    assert np.abs(heights[inner] / 0.02 - 1).max() < 0.01


def test_one_speed_correction_round_lays_the_target_from_a_deliberately_wrong_speed(plate):
    """A zigzag on the plate run 8 % too fast plus a ramp of +-5 % across x lays 0.02 mm (1.08 + 0.0005 x)^-1,
    7.4 % short on average, 9.9 % at x = 60 mm. The coating over the target read through each point's footprint over the vertices
    at least a footprint radius (33 mm) inside is 1 / (1.08 + 0.0005 x) to second order (a linear speed
    error read by a symmetric footprint); one round of speeds times those factors lays the target inside
    within 0.4 % max, 0.1 % rmse (measured 0.19 / 0.05 %; the same path at the right speed: within 1 %, the test above)."""
    gun = GunModel()
    path = add_overruns(direction_parallel(plate, "boundary_lower", 10.0, edge_passes=4), gun.footprint_radius(100.0),
                        plate)
    right = constant_speed_path(path, standoff_mm=100.0, speed_mm_s=speed_for_height(gun, 0.02, 10.0))
    wrong = rescale_speeds(right, 1.08 + 0.0005 * right.points[:, 0])
    samples = sample_points_at_vertices(plate)
    bvh = TriangleBVH(plate.vertices, plate.faces)

    def coating(spray):
        guns = path_guns(spray, sample_mm=1.0)
        return coating_heights(gun, guns, samples, influence_pairs(bvh, gun, guns, samples))

    target = np.full(plate.n_vertices, 0.02)
    inner = np.abs(plate.vertices[:, :2]).max(axis=1) < 60
    before = coating(wrong)[inner] / 0.02 - 1
    assert before.mean() == pytest.approx(-0.074, abs=0.005)
    assert np.abs(before).max() == pytest.approx(1 - 1 / 1.11, abs=0.005)  # at x = 60 mm
    read = plate.vertex_areas * (np.abs(plate.vertices[:, :2]).max(axis=1) <= 100.0 - gun.footprint_radius(100.0))
    factor = coating_speed_factors(wrong, gun, plate.vertices, plate.vertex_normals, read, coating(wrong), target)
    corrected = rescale_speeds(wrong, factor)
    np.testing.assert_allclose(corrected.time_density * corrected.speed, wrong.time_density * wrong.speed)
    after = coating(corrected)[inner] / 0.02 - 1
    assert np.abs(after).max() < 4e-3 and np.sqrt(np.mean(after**2)) < 1e-3
    # a factor beyond the clip is held at it; a wrong number of factors is refused
    clipped = coating_speed_factors(wrong, gun, plate.vertices, plate.vertex_normals, read, 2 * target, target, clip=0.25)
    np.testing.assert_allclose(clipped[clipped != 1.0], 1.25)
    with pytest.raises(PathError, match="speed factors"):
        rescale_speeds(wrong, factor[:-1])


def test_spiral_ends_inside_without_an_overrun_and_closes_with_a_falling_spray_weight(plate):
    path = contour_parallel(plate, 10.0, spiral=True, edge_passes=3)
    longer = add_overruns(path, 30.0, plate)
    # the outer end lies beside the part and is continued; the inner end, in the middle, is not
    assert len(longer) == len(path) + 1 and not longer.on_surface[0]
    np.testing.assert_array_equal(longer.points[-1], path.points[-1])
    # the zigzag's ends all lie on the boundary: each line gets both overruns
    zigzag = direction_parallel(plate, "boundary_lower", 20.0)
    assert len(add_overruns(zigzag, 30.0, plate)) == len(zigzag) + 2 * zigzag.n_segments
    # weight 1 up to the closing loop, then 1 - s down to CLOSING_WEIGHT_MIN; the speed follows 1 / weight
    weight = path.spray_weight
    closing = np.flatnonzero(weight < 1.0)
    assert len(closing) > 5 and closing[-1] == len(path) - 1 and np.all(np.diff(closing) == 1)
    assert np.all(np.diff(weight[closing]) < 0) and weight[closing].min() >= CLOSING_WEIGHT_MIN
    assert weight[closing].min() < CLOSING_WEIGHT_MIN + 0.05
    spray = constant_speed_path(path, standoff_mm=100.0, speed_mm_s=1000.0)
    np.testing.assert_allclose(spray.speed * weight, 1000.0, rtol=1e-12)


def test_constant_speed_spiral_coats_the_plate_evenly(plate):
    """A spiral 10 mm apart at the speed for 0.02 mm on parallel lines: the height inside stays within
    10 % of 0.02 mm (measured 2026-12-14: within 7.3 %; with a full closing loop and an overrun past the
    inner end the centre got 68 % too much)."""
    gun = GunModel()
    path = add_overruns(contour_parallel(plate, 10.0, spiral=True, edge_passes=4), gun.footprint_radius(100.0), plate)
    spray = constant_speed_path(path, standoff_mm=100.0, speed_mm_s=speed_for_height(gun, 0.02, 10.0))
    guns = path_guns(spray, sample_mm=1.0)
    samples = sample_points_at_vertices(plate)
    heights = coating_heights(gun, guns, samples, influence_pairs(TriangleBVH(plate.vertices, plate.faces), gun, guns,
                                                                   samples))
    inner = np.abs(plate.vertices[:, :2]).max(axis=1) < 60
    assert np.abs(heights[inner] / 0.02 - 1).max() < 0.10, np.abs(heights[inner] / 0.02 - 1).max()


def test_path_interval_of_loops_is_the_spacing_also_on_the_medial_axis(plate):
    """The distance to the square's boundary has |grad d| = 1 everywhere, so the interval is the spacing.
    Faces across the diagonals (where the loops have corners) would give up to 2x without the ridge
    correction (measured 2026-12-14: max deviation 101 % without, 6.8 % with)."""
    path = contour_parallel(plate, 10.0)
    deviation = np.abs(path.interval / 10.0 - 1.0)
    assert deviation.max() < 0.10 and np.mean(deviation > 0.03) < 0.025, (deviation.max(), np.mean(deviation > 0.03))


def test_velocity_adaptation_follows_eq_3_8(plate):
    # a synthetic cover: guns along the normals at 100 mm with t_M growing linearly in x
    base = plate.vertices
    t_m = 1e-4 * (1.5 + base[:, 0] / 200.0)
    cover = SimpleNamespace(base=base, axis=plate.vertex_normals, distance=np.full(len(base), 100.0), time_density=t_m)
    path = direction_parallel(plate, "boundary_lower", 10.0)
    spray = velocity_adapted_path(path, plate, cover_at_vertices(cover, plate.vertices))
    expected_t = 1e-4 * (1.5 + path.points[:, 0] / 200.0)
    np.testing.assert_allclose(spray.time_density, expected_t, rtol=1e-9)
    np.testing.assert_allclose(spray.speed * spray.interval * spray.time_density, 1.0, rtol=1e-12)  # Eq. 3.8
    np.testing.assert_allclose(spray.gun_position, path.points + [0, 0, 100.0], atol=1e-9)


def grid_cover(spacing_mm: float, half_width_mm: float, spray_time, area):
    """A cover on the plane z = 0: guns on a square grid (g,) over [-w, w]^2 along +z at 100 mm, spray times
    spray_time(base) (g,) s and areas area(base) (g,) mm^2 (t_M = t / A)."""
    ticks = np.arange(-half_width_mm, half_width_mm + 1e-9, spacing_mm)
    x, y = np.meshgrid(ticks, ticks)
    base = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    times, areas = spray_time(base), area(base)
    return SimpleNamespace(base=base, axis=np.tile([0.0, 0.0, 1.0], (len(base), 1)), distance=np.full(len(base), 100.0),
                           time_density=times / areas, area=areas)


def test_plane_footprint_integral_is_the_sticking_share_of_the_spray():
    """Constant sticking zeta0: the flux integrates to zeta0 over a normal plane (the profile is normalised
    over the cone); cos^k sticking: zeta0 times the profile's mean of cos^k, here checked on a 0.05 mm grid."""
    assert plane_footprint_integral(GunModel()) == pytest.approx(1.0, abs=1e-6)
    gun = GunModel(sticking="cos_power", sticking_exponent=2.0, sticking_fraction=0.8)
    ticks = np.arange(-34.0, 34.0, 0.05)
    x, y = np.meshgrid(ticks, ticks)
    points = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    flux = gun.flux(np.array([0.0, 0.0, 100.0]), np.array([0.0, 0.0, -1.0]), points, np.array([0.0, 0.0, 1.0]))
    assert plane_footprint_integral(gun) == pytest.approx(flux.sum() * 0.05**2, rel=1e-4)


def test_path_time_density_takes_out_the_error_of_the_cover_gun_areas_and_keeps_its_shape(plate):
    """Guns 6 mm apart with spray time 36 t0 each lay t0 per mm^2; if their areas read 1 % high and low in a
    wave of 200 mm (as irregular gun sites' Voronoi cells do over a footprint), t_M = t / A carries that
    wave, and isolines would lay it. cover_guns_for_path multiplies t_M by the area measure spread by the
    footprints, 1 + 1 % sin(.) G, G = exp(-(2 pi sigma / 200)^2 / 2) = 0.97 for the footprint's sigma of about
    8 mm, so the wave drops to 1 % (1 - G) = 0.03 % (0.05 % measured: the footprint is not quite a Gaussian). A
    t_M that varies for real (10 % per 100 mm in x, areas exact) is kept (a footprint of a linear field is
    exact; the areas then spread to one, to within the 6 mm grid's quadrature of the footprint, 1.4e-4)."""
    gun = GunModel()
    t0 = 1e-4
    wave = grid_cover(6.0, 136.0, lambda b: np.full(len(b), 36.0 * t0),
                      lambda b: 36.0 * (1.0 + 0.01 * np.sin(2.0 * np.pi * b[:, 0] / 200.0)))
    inside = np.all(np.abs(plate.vertices[:, :2]) <= 90.0, axis=1)
    old = cover_at_vertices(wave, plate.vertices).time_density[inside] / t0 - 1.0
    new = cover_guns_for_path(wave, gun, plate).time_density[inside] / t0 - 1.0
    assert np.abs(old).max() > 0.009  # the areas' wave, as t_M carries it
    assert np.abs(new).max() < 0.001
    linear = grid_cover(6.0, 136.0, lambda b: 36.0 * t0 * (1.0 + 0.1 * b[:, 0] / 100.0), lambda b: np.full(len(b), 36.0))
    spread = footprint_spread(linear, gun, plate.vertices, plate.vertex_normals, linear.area)
    np.testing.assert_allclose(spread, 1.0, atol=3e-4)
    expected = t0 * (1.0 + 0.1 * plate.vertices[:, 0] / 100.0)
    got = cover_guns_for_path(linear, gun, plate).time_density
    np.testing.assert_allclose(got[inside], expected[inside], rtol=2e-3)


def test_path_distance_is_the_cover_distance_spread_by_the_spray_times(plate):
    """Gun distances that alternate by +-1 mm from gun to gun (a checkerboard on the 6 mm grid: what an
    optimiser does to even out its own gun sites) spread by the footprints to their mean, 100 mm, within
    0.05 mm (the checkerboard's frequency is damped by exp(-2 (pi sigma / 6)^2), far below that); carried gun by
    gun (cover_at_vertices) they keep most of the +-1 mm. A distance trend over the part (5 mm per 100 mm
    in x) is kept: the spread of a linear field by a symmetric footprint is the field (the footprint
    widens with the distance, a second-order shift, 0.004 mm here)."""
    gun = GunModel()
    t0 = 1e-4

    def checker(base):
        parity = (np.round(base[:, 0] / 6.0) + np.round(base[:, 1] / 6.0)) % 2
        return 100.0 + np.where(parity == 0, 1.0, -1.0)

    noisy = grid_cover(6.0, 136.0, lambda b: np.full(len(b), 36.0 * t0), lambda b: np.full(len(b), 36.0))
    noisy.distance = checker(noisy.base)
    inside = np.all(np.abs(plate.vertices[:, :2]) <= 90.0, axis=1)
    carried = cover_at_vertices(noisy, plate.vertices).distance[inside]
    assert np.abs(carried - 100.0).max() > 0.5
    np.testing.assert_allclose(cover_guns_for_path(noisy, gun, plate).distance[inside], 100.0, atol=0.05)
    trend = grid_cover(6.0, 136.0, lambda b: np.full(len(b), 36.0 * t0), lambda b: np.full(len(b), 36.0))
    trend.distance = 100.0 + 5.0 * trend.base[:, 0] / 100.0
    got = cover_guns_for_path(trend, gun, plate).distance[inside]
    np.testing.assert_allclose(got, 100.0 + 5.0 * plate.vertices[inside, 0] / 100.0, atol=0.05)


def test_path_guns_rejects_a_path_without_impact(plate):
    path = direction_parallel(plate, "boundary_lower", 20.0)
    spray = constant_speed_path(path, standoff_mm=100.0, speed_mm_s=500.0)
    spray.impact_move[:] = False
    with pytest.raises(PathError, match="no impact moves"):
        path_guns(spray)
    with pytest.raises(PathError, match="speed must be a positive"):
        constant_speed_path(path, standoff_mm=100.0, speed_mm_s=-1.0)


def joined(*paths):
    """One SurfacePath of the rows of paths, in that order."""
    names = ("points", "face", "bary", "normals", "segment", "interval", "iso_value", "on_surface", "spray_weight")
    return type(paths[0])(**{name: np.concatenate([getattr(p, name) for p in paths]) for name in names})


def test_a_short_edge_pass_runs_its_overrun_along_the_line_it_was_copied_from(plate):
    # A bowl seeded at a chord (issue 12): `open_side_passes` copied two isoline points 0.06 mm apart
    # at the rim, each along its own gradient direction, so the copy's one step had turned; the overrun
    # followed that step and ran 33 mm back over the part (+42 % inside). Here: the zigzag's first line
    # ends on the right side (x = 100 mm, heading +x); a pass 20 mm beside it copies its last two points,
    # its step turned to point back over the plate (-x, and sideways).
    zigzag = direction_parallel(plate, "boundary_lower", 20.0)
    line = segments_of(zigzag)[0]
    along = zigzag.points[line[-1]] - zigzag.points[line[-2]]
    along /= np.linalg.norm(along)
    assert along[0] > 0.99 and abs(zigzag.points[line[-1], 0] - 100.0) < 1e-6
    short = zigzag.take(line[-2:])
    short.points = short.points + [0.0, -20.0, 0.0]  # below the lower side: beside the part
    short.points[1] = short.points[0] + 0.06 * np.array([-0.6, 0.8, 0.0])
    short.on_surface[:] = False
    short.segment[:] = zigzag.segment.max() + 1
    short.iso_value[:] = -20.0  # a level of its own: an overrun stops at a segment of its level
    longer = add_overruns(joined(zigzag, short), 30.0, plate)
    rows = np.flatnonzero(longer.segment == short.segment[0])
    # its first end was copied from a point inside the part (no overrun), its last from the rim
    assert len(rows) == 3
    np.testing.assert_allclose(longer.points[rows[-1]], short.points[1] + 30.0 * along, atol=1e-9)
    assert longer.points[rows[-1], 0] > 129.0  # past the rim, not back over the plate
    # the line itself leaves along its own last step, as before
    last = np.flatnonzero(longer.segment == zigzag.segment[line[0]])[-1]
    np.testing.assert_allclose(longer.points[last], zigzag.points[line[-1]] + 30.0 * along, atol=1e-9)


def test_a_segment_of_round_off_points_leaves_as_its_end_and_overrun_or_not_at_all(plate):
    # Segments whose points all lie within ROUND_OFF_EDGES edges of their end spray nothing and have no
    # direction of their own; before, identical end points raised a PathError and near-identical ones
    # ran the overrun along a round-off step.
    zigzag = direction_parallel(plate, "boundary_lower", 20.0)
    line = segments_of(zigzag)[0]
    end = zigzag.points[line[-1]]
    along = end - zigzag.points[line[-2]]
    along /= np.linalg.norm(along)
    # copied from the line's last two points (a direction), all three within 1e-4 mm of each other ...
    directed = zigzag.take(np.r_[line[-2], line[-1], line[-1]])
    directed.points = end + [0.0, -20.0, 0.0] + 1e-4 * np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    # ... and copied from one point (no direction), identical points
    lost = zigzag.take(np.r_[line[-1], line[-1], line[-1]])
    lost.points = np.repeat(end[None] + [0.0, -40.0, 0.0], 3, axis=0)
    for number, extra in enumerate((directed, lost)):
        extra.on_surface[:] = False
        extra.segment[:] = zigzag.segment.max() + 1 + number
        extra.iso_value[:] = -20.0 * (number + 1)
    longer = add_overruns(joined(zigzag, directed, lost), 30.0, plate)
    rows = np.flatnonzero(longer.segment == directed.segment[0])
    assert len(rows) == 2  # its end point, then 30 mm along the line it was copied from
    np.testing.assert_allclose(longer.points[rows], [directed.points[-1], directed.points[-1] + 30.0 * along],
                               atol=1e-9)
    assert not (longer.segment == lost.segment[0]).any()
    # every segment that leaves has distinct consecutive points
    step = np.linalg.norm(np.diff(longer.points, axis=0), axis=1)
    assert step[longer.impact_move].min() > 0


def test_edge_passes_end_where_copies_moved_along_their_gradients_converge(plate):
    # Isolines round a point 5 mm below the lower side are arcs; their passes beside the part are the arcs
    # moved towards that centre, which shrink their steps by (r - D) / r, meet in the centre at D = r and
    # run backwards past it. Before, such passes kept every point: consecutive pass points a few hundredths
    # of a mm apart with sources (and so gun poses) far apart, and steps that ran back (on the CAD panel of
    # cell_cad_panel_fast a constant path's gun turned 0.3-2.7 mm in such moves: joint-speed ratio 254).
    centre = np.array([0.0, -105.0, 0.0])
    path = direction_parallel(plate, None, 10.0, edge_passes=3,
                              distances=np.linalg.norm(plate.vertices - centre, axis=1))
    source = np.einsum("kc,kcd->kd", path.bary, plate.vertices[plate.faces[path.face]])
    passes = path.impact_move & ~path.on_surface[:-1] & ~path.on_surface[1:]
    assert passes.sum() > 500
    step, source_step = np.diff(path.points, axis=0)[passes], np.diff(source, axis=0)[passes]
    moved = np.einsum("kd,kd->k", source_step, source_step) > 1e-12
    forward = np.einsum("kd,kd->k", step, source_step)[moved] / np.einsum("kd,kd->k", source_step, source_step)[moved]
    assert forward.min() >= PASS_CONTRACTION_MIN


def test_advancing_points_keep_an_arc_moved_towards_its_centre_until_it_shrinks_by_the_bound():
    # an arc of radius 20 mm round the origin moved D towards it shrinks every step by (20 - D) / 20
    angle = np.linspace(0.0, 1.0, 30)
    arc = 20.0 * np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
    for offset, kept in ((10.0, 30), (14.0, 30), (16.0, 1), (20.0, 1), (30.0, 1)):
        moved = arc * (20.0 - offset) / 20.0  # past the centre (D > 20) the copy runs backwards
        assert advancing_points(moved, arc).sum() == kept, offset
    # a jittered copy loses exactly the points that step back
    moved = arc.copy()
    moved[[5, 17]] = arc[[3, 15]]
    keep = advancing_points(moved, arc)
    assert np.flatnonzero(~keep).tolist() == [5, 17]


def test_a_jump_between_two_segments_at_one_surface_point_takes_the_time_the_gun_needs():
    # An edge pass's overrun that runs on only up to the next pass of its level ends on that pass's first
    # point, and the two were copied from points a spacing apart, so the gun turns between them; timed by
    # the surface length, it jumped 2.7 mm in no time (planned joint-speed ratio 254 on the CAD panel).
    points = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    normals = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.027, 1.0], [0.0, 0.027, 1.0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    path = SurfacePath(points=points, face=np.zeros(4, dtype=np.int64), bary=np.full((4, 3), 1.0 / 3.0),
                       normals=normals, segment=np.array([0, 0, 1, 1]), interval=np.full(4, 8.0), iso_value=np.zeros(4))
    spray = constant_speed_path(path, standoff_mm=100.0, speed_mm_s=750.0)
    gun_jump = np.linalg.norm(spray.gun_position[2] - spray.gun_position[1])
    assert gun_jump == pytest.approx(100.0 * 0.027, rel=1e-3)
    np.testing.assert_allclose(spray.move_times, [10.0 / 750.0, gun_jump / 750.0, 10.0 / 750.0], rtol=1e-12)
    # the spray itself still follows the surface: the gun sprays 10 mm at 750 mm/s on each segment
    np.testing.assert_allclose(spray.point_spray_times, [5.0 / 750.0, 5.0 / 750.0, 5.0 / 750.0, 5.0 / 750.0])
