"""Discrete curvatures of App. B and the isoline objectives of Sec. 4.4.4 / 4.5.2 against closed forms."""

import math

import numpy as np
import pytest
from helpers import grid_plane

from spraytaichi.errors import GeodesicError
from spraytaichi.geodesic.level_sets import isolines
from spraytaichi.paths import isoline_quality as iq
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


def shape_surface(name, **kw):
    shape = make_shape(name, **kw)
    return Surface(shape.vertices, shape.faces, given_normals=shape.normals, name=name)


def line_lengths(line):
    """Length each point stands for: half of each neighbouring segment."""
    points = np.vstack([line.points[-1:], line.points, line.points[:1]]) if line.closed else line.points
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    if line.closed:
        return 0.5 * (seg[:-1] + seg[1:])
    share = np.zeros(len(line.points))
    share[1:-1] = 0.5 * (seg[:-1] + seg[1:])
    return share


@pytest.fixture(scope="module")
def jittered_plane():
    vertices, faces = grid_plane(size_mm=160.0, edge_mm=2.0, jitter=0.25, seed=3)  # 0.3 folds a face
    return Surface(vertices, faces, name="plane")


def test_circles_on_a_plane_turn_by_two_pi_and_curve_by_one_over_r(jittered_plane):
    s = jittered_plane
    values = np.linalg.norm(s.vertices[:, :2] - [3.0, -2.0], axis=1)
    for radius in (15.0, 40.0):
        (line,) = isolines(s.vertices, s.faces, values, radius, vertex_normals=s.vertex_normals)
        curvature = iq.isoline_curvatures(line, s.vertices, s.faces)
        # a closed plane polygon turns by exactly 2 pi (counter-clockwise: the function grows to the left,
        # so the loop round the centre runs clockwise seen from +z and turns by -2 pi)
        assert abs(abs(curvature.geodesic.sum()) - 2.0 * math.pi) < 1e-9
        assert np.abs(curvature.normal).max() < 1e-12
        # per unit length: 1 / R (the polygon's length is within 0.2 % of the circle's at these sizes)
        mean = abs(curvature.geodesic.sum()) / line.length
        assert mean == pytest.approx(1.0 / radius, rel=3e-3)
        # locally the polygon's turning is noisy (its corners sit where the mesh edges cut the circle, up
        # to h^2 / 8R inside it, and a short chord beside a vertex points anywhere); the group sums of
        # Sec. 4.5.2 telescope to the turn between the group's first and last chord, so their noise falls
        # as 1 / group
        lengths = line_lengths(line)
        k = len(line.points) // 20 * 20
        single = np.abs(curvature.geodesic[:k]) / lengths[:k]
        grouped = np.abs(curvature.geodesic[:k].reshape(-1, 20).sum(axis=1)) / lengths[:k].reshape(-1, 20).sum(axis=1)
        assert np.median(np.abs(grouped * radius - 1.0)) < 0.1
        assert np.std(grouped * radius) < 0.1 * np.std(single * radius)


def test_straight_isolines_on_a_plane_do_not_turn(jittered_plane):
    s = jittered_plane
    values = s.vertices[:, :2] @ np.array([math.cos(0.4), math.sin(0.4)])
    lines = isolines(s.vertices, s.faces, values, [-30.0, 0.0, 25.0], vertex_normals=s.vertex_normals)
    objectives = iq.direction_objectives(lines, s.vertices, s.faces, group=1)
    assert objectives.count == 3
    assert objectives.geodesic < 1e-9 and objectives.normal < 1e-12


def test_helices_on_a_cylinder_are_geodesics_with_normal_curvature_cos2_over_r():
    radius = 100.0
    s = shape_surface("cylinder", edge_mm=2.0, radius_mm=radius, size_mm=(200.0, 200.0))
    # the cylinder's arc length across x and its axis along y: a linear function of them has straight
    # (unrolled) level sets, i.e. helices that make the angle psi with the circumferential direction
    arc = radius * np.arctan2(s.vertices[:, 0], s.vertices[:, 2] + radius)
    for psi in (0.0, 0.5, 1.0):
        values = -math.sin(psi) * arc + math.cos(psi) * s.vertices[:, 1]
        lines = isolines(s.vertices, s.faces, values, [-20.0, 10.0], vertex_normals=s.vertex_normals)
        total_length = sum(line.length for line in lines)
        kn = sum(iq.isoline_curvatures(line, s.vertices, s.faces).normal.sum() for line in lines)
        kg = sum(np.abs(iq.isoline_curvatures(line, s.vertices, s.faces).geodesic).sum() for line in lines)
        # Euler: kappa_n = cos^2(psi) / R (positive: convex seen from the outward normal); kappa_g = 0
        assert kn / total_length == pytest.approx(math.cos(psi) ** 2 / radius, rel=0.02, abs=2e-5)
        assert kg / total_length < 0.02 / radius


def test_circles_of_latitude_on_a_sphere():
    radius = 150.0
    s = shape_surface("sphere", edge_mm=2.0, radius_mm=radius, size_mm=(240.0, 240.0))
    centre = np.array([0.0, 0.0, -radius])
    polar = np.arccos(np.clip((s.vertices - centre)[:, 2] / radius, -1, 1))
    for theta in (0.3, 0.6):
        (line,) = isolines(s.vertices, s.faces, polar, theta, vertex_normals=s.vertex_normals)
        curvature = iq.isoline_curvatures(line, s.vertices, s.faces)
        # kappa_g = cot(theta) / R, kappa_n = 1 / R; integrated over the circle 2 pi cos(theta), 2 pi sin(theta)
        assert abs(curvature.geodesic.sum()) / line.length == pytest.approx(1.0 / (math.tan(theta) * radius), rel=0.01)
        assert curvature.normal.sum() / line.length == pytest.approx(1.0 / radius, rel=0.01)


def test_grouping_sums_before_the_absolute_value():
    values = np.array([0.0, 1.0, -1.0, 1.0, -1.0, 0.0])
    assert iq.grouped_absolute_sum(values, 1, closed=False) == pytest.approx(4.0)
    assert iq.grouped_absolute_sum(values, 2, closed=False) == pytest.approx(0.0)
    assert iq.grouped_absolute_sum(np.array([1.0, -1.0, 1.0]), 2, closed=True) == pytest.approx(2.0)  # wraps
    with pytest.raises(GeodesicError, match="group size"):
        iq.grouped_absolute_sum(values, 0, closed=False)


def test_weighted_sum_of_eq_4_10():
    objectives = np.array([[10.0, 2.0, 3.0], [5.0, 8.0, 1.0]])
    assert iq.weighted_sum(objectives, [1.0, 0.5, 2.0]).tolist() == [17.0, 11.0]
    with pytest.raises(GeodesicError, match="three numbers"):
        iq.weighted_sum(objectives, [1.0, -1.0, 0.0])


def test_vertex_isoline_curvature_of_a_point_distance_is_one_over_r(jittered_plane):
    vertices, faces = grid_plane(size_mm=160.0, edge_mm=2.0)
    r = np.linalg.norm(vertices[:, :2], axis=1)
    kappa = iq.vertex_isoline_curvature(vertices, faces, r)
    ring = iq.interior_mask(len(vertices), faces) & (r > 20.0) & (r < 70.0)
    assert np.median(np.abs(kappa[ring] * r[ring] - 1.0)) < 2e-3  # regular grid: pointwise
    # irregular mesh: the pointwise values are noisy (several %), their area-weighted mean is not
    s = jittered_plane
    r = np.linalg.norm(s.vertices[:, :2], axis=1)
    kappa = iq.vertex_isoline_curvature(s.vertices, s.faces, r, s.vertex_areas)
    ring = iq.interior_mask(s.n_vertices, s.faces) & (r > 20.0) & (r < 70.0)
    area = s.vertex_areas[ring]
    assert (area * kappa[ring]).sum() / area.sum() == pytest.approx((area / r[ring]).sum() / area.sum(), rel=2e-3)
    # f_kg of Sec. 4.4.4 over that ring: the area-weighted mean of 1 / r^2
    expected = float((s.vertex_areas[ring] / r[ring] ** 2).sum() / s.vertex_areas[ring].sum())
    assert iq.contour_curvature_objective(s.vertices, s.faces, r, ring, s.vertex_areas) == pytest.approx(expected, rel=0.05)
    # straight isolines: no curvature
    flat = iq.vertex_isoline_curvature(s.vertices, s.faces, s.vertices[:, 0] + 0.3 * s.vertices[:, 1], s.vertex_areas)
    assert np.abs(flat[iq.interior_mask(s.n_vertices, s.faces)]).max() < 1e-9


def test_gradient_objective_penalises_lengths_outside_one_to_two(jittered_plane):
    s = jittered_plane
    x = s.vertices[:, 0]
    assert iq.gradient_objective(s.vertices, s.faces, 1.5 * x) == pytest.approx(0.0, abs=1e-12)
    assert iq.gradient_objective(s.vertices, s.faces, 3.0 * x) == pytest.approx(1.0, rel=1e-6)   # (3 - 2)^2
    assert iq.gradient_objective(s.vertices, s.faces, 0.5 * x) == pytest.approx(0.25, rel=1e-6)  # (1 - 0.5)^2


def test_peaks_are_counted_on_the_interior(jittered_plane):
    s = jittered_plane
    xy = s.vertices[:, :2]
    centres = np.array([[-40.0, -30.0], [35.0, 10.0], [0.0, 50.0]])
    bumps = sum(np.exp(-np.sum((xy - c) ** 2, axis=1) / (2 * 12.0 ** 2)) for c in centres)
    assert iq.count_peaks(s.faces, bumps) == 3
    # a maximum on the boundary is no peak: a tilted plane has none inside
    assert iq.count_peaks(s.faces, xy[:, 0] + 0.2 * xy[:, 1]) == 0


def test_axis_graph_objectives_on_a_chain():
    # a chain 0 - 1 - 2 with 10 mm edges; the leaves are 5 mm from the contour
    edges, lengths, contour = np.array([[0, 1], [1, 2]]), np.array([10.0, 10.0]), np.array([5.0, 5.0, 5.0])
    # a weight minimum at the middle node: 1 - (4 + 6) / 2 = -4, counted for the ordered pairs (j, k), (k, j),
    # each divided by C(2, 2) = 1; the leaves lie above their interpolation 1 * 5 / 15
    assert iq.weight_minima_penalty([4.0, 1.0, 6.0], edges, lengths, contour) == pytest.approx(2 * 16.0)
    assert iq.weight_minima_penalty([3.0, 5.0, 3.0], edges, lengths, contour) == pytest.approx(0.0)
    # f_iso: slopes |w_j - w_i| / d: middle node 0.3 and 0.5 -> 2 (0.2)^2; leaves: 0.3 vs 4 / 5 and 0.5 vs 6 / 5
    expected = 2 * 0.2 ** 2 + (0.3 - 0.8) ** 2 + (0.5 - 1.2) ** 2
    assert iq.axis_gradient_uniformity([4.0, 1.0, 6.0], edges, lengths, contour) == pytest.approx(expected)
    with pytest.raises(GeodesicError, match="positive length"):
        iq.axis_gradient_uniformity([1.0, 2.0], np.array([[0, 1]]), np.array([0.0]), np.array([1.0, 1.0]))


def test_packed_isolines_and_curvature_tables_give_the_same_objectives_bit_for_bit():
    # a free-form panel nobody tuned for: the objectives from a list of Isolines, from the packed form, and with
    # the per-mesh tables are the same numbers
    from spraytaichi.geodesic.level_sets import edge_table, packed_isolines
    from spraytaichi.surface.panels import wavy_panel

    vertices, faces = wavy_panel(n_vertices=3000, seed=2)
    s = Surface(vertices, faces, name="wavy_panel")
    values = np.linalg.norm(s.vertices - s.vertices[len(s.vertices) // 3], axis=1)
    levels = np.arange(5.0, values.max() - 1e-3, 5.0)
    edges = edge_table(s.faces, across=True)
    lines = isolines(s.vertices, s.faces, values, levels, vertex_normals=s.vertex_normals, edges=edges)
    packed = packed_isolines(s.vertices, s.faces, values, levels, vertex_normals=s.vertex_normals, edges=edges)
    tables = iq.curvature_tables(s.vertices, s.faces, s.face_normals)
    assert sum(line.closed for line in lines) >= 3 and sum(not line.closed for line in lines) >= 3
    reference = iq.direction_objectives(lines, s.vertices, s.faces, face_normals=s.face_normals).as_array()
    for found, with_tables in ((packed, None), (lines, tables), (packed, tables)):
        got = iq.direction_objectives(found, s.vertices, s.faces, face_normals=s.face_normals, tables=with_tables)
        assert np.array_equal(got.as_array(), reference)
    kappa = iq.isolines_curvatures(lines, s.vertices, s.faces, s.face_normals)
    for a, b in zip(iq.isolines_curvatures(packed, s.vertices, s.faces, tables=tables), kappa):
        assert np.array_equal(a, b)
    assert reference[1] > 0.5 and reference[2] > 1.0  # the panel bends and the circles turn
