"""Isolines by marching triangles, discrete gradients and geodesic Gaussian convolution, against closed forms."""

import math

import numpy as np
import pytest
from helpers import cylinder_patch, grid_plane

from spraytaichi.errors import GeodesicError
from spraytaichi.geodesic import face_gradients, gaussian_convolution, isolines, level_sets, vertex_gradients
from spraytaichi.geodesic.fields import GaussianSmoother
from spraytaichi.geodesic.level_sets import edge_table, walked_level_isolines
from spraytaichi.surface.operators import vertex_normals


@pytest.fixture(scope="module")
def jittered_plane():
    return grid_plane(size_mm=200.0, edge_mm=2.0, jitter=0.3, seed=3)


def signed_area_xy(points):
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def test_straight_isolines_of_a_linear_function(jittered_plane):
    vertices, faces = jittered_plane
    lines = isolines(vertices, faces, vertices[:, 0], [-55.5, 0.25, 71.0])
    assert [line.value for line in lines] == [-55.5, 0.25, 71.0]
    for line in lines:
        assert not line.closed
        np.testing.assert_allclose(line.points[:, 0], line.value, atol=1e-9)
        assert line.length == pytest.approx(200.0, abs=1e-9)
        # the function x grows to the left of the travel direction, seen from +z: travel along -y
        assert line.points[0, 1] == pytest.approx(100.0) and line.points[-1, 1] == pytest.approx(-100.0)
        rebuilt = np.einsum("kc,kcd->kd", line.bary, vertices[faces[line.face]])
        np.testing.assert_allclose(rebuilt, line.points, atol=1e-9)
        assert (line.bary >= 0).all()
        np.testing.assert_allclose(line.normals, np.tile([0, 0, 1.0], (len(line), 1)), atol=1e-12)


def test_circles_are_closed_clockwise_loops(jittered_plane):
    vertices, faces = jittered_plane
    radius = np.hypot(vertices[:, 0], vertices[:, 1])
    (loop,) = isolines(vertices, faces, radius, 40.0)
    assert loop.closed
    # the points lie on the circle up to the chord error of linear interpolation over an edge, h^2 / (8 r)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    longest = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1).max()
    np.testing.assert_allclose(np.hypot(loop.points[:, 0], loop.points[:, 1]), 40.0, atol=longest ** 2 / (8 * 40.0))
    assert loop.length == pytest.approx(2 * math.pi * 40.0, rel=2e-4)
    assert signed_area_xy(loop.points) == pytest.approx(-math.pi * 40.0 ** 2, rel=1e-3)  # clockwise: r grows outwards
    assert np.linalg.norm(np.diff(loop.points, axis=0), axis=1).min() > 0


def test_a_level_through_vertices_has_no_repeated_points():
    vertices, faces = grid_plane(size_mm=20.0, edge_mm=2.0)
    (line,) = isolines(vertices, faces, vertices[:, 0], 4.0)  # x = 4 runs through a column of vertices
    assert np.linalg.norm(np.diff(line.points, axis=0), axis=1).min() > 1e-9
    np.testing.assert_allclose(line.points[:, 0], 4.0, atol=1e-12)
    assert line.length == pytest.approx(20.0)


def test_isoline_errors_name_the_problem(jittered_plane):
    vertices, faces = jittered_plane
    values = vertices[:, 0].copy()
    with pytest.raises(GeodesicError, match=r"iso-value 150 is outside the function's range \[-100, 100\]"):
        isolines(vertices, faces, values, [10.0, 150.0])
    values[7] = np.nan
    with pytest.raises(GeodesicError, match="vertex 7 has nan"):
        isolines(vertices, faces, values, 10.0)


def test_gradients_of_linear_functions_are_exact(jittered_plane):
    vertices, faces = jittered_plane
    values = 2.0 * vertices[:, 0] - 0.5 * vertices[:, 1]
    np.testing.assert_allclose(face_gradients(vertices, faces, values), np.tile([2.0, -0.5, 0.0], (len(faces), 1)),
                               atol=1e-10)
    np.testing.assert_allclose(vertex_gradients(vertices, faces, values), np.tile([2.0, -0.5, 0.0], (len(vertices), 1)),
                               atol=1e-10)


def test_vertex_gradient_of_arc_length_on_a_cylinder():
    radius = 100.0
    vertices, faces, normals = cylinder_patch(radius=radius, angle=1.5, n_around=150, n_along=60)
    arc = radius * np.arctan2(vertices[:, 0], vertices[:, 2] + radius)  # distance along the circle from the top
    gradient = vertex_gradients(vertices, faces, arc, normals)
    expected = np.column_stack([np.cos(arc / radius), np.zeros(len(arc)), -np.sin(arc / radius)])
    np.testing.assert_allclose(gradient, expected, atol=2e-3)


def test_gaussian_convolution_of_a_quadratic_matches_the_truncated_gaussian_moment():
    # On a regular grid the neighbourhoods are symmetric, so a quadratic gains exactly the second moment.
    vertices, faces = grid_plane(size_mm=200.0, edge_mm=2.0)
    radius = 10.0
    sigma = radius / 2
    # second moment per axis of a 2-D Gaussian truncated at r = 2 sigma: sigma^2 (1 - 3 e^-2) / (1 - e^-2)
    moment = sigma ** 2 * (1 - 3 * math.exp(-2)) / (1 - math.exp(-2))
    values = vertices[:, 0] ** 2
    smoothed = gaussian_convolution(vertices, faces, values, radius)
    inner = np.abs(vertices[:, :2]).max(axis=1) < 100 - radius - 2
    np.testing.assert_allclose(smoothed[inner] - values[inner], moment, rtol=0.02)


def test_gaussian_convolution_nearly_keeps_linear_functions_on_an_irregular_mesh(jittered_plane):
    vertices, faces = jittered_plane
    smoothed = gaussian_convolution(vertices, faces, vertices[:, 0], 10.0)
    inner = np.abs(vertices[:, :2]).max(axis=1) < 100 - 12
    # the weighted centroid of a neighbourhood of jittered vertices stays within 15 % of the 2 mm edge
    # of the vertex (measured: mean 0.03 mm, max 0.18 mm), so a linear function moves at most that much
    assert np.abs(smoothed[inner] - vertices[inner, 0]).max() < 0.3
    assert np.abs(smoothed[inner] - vertices[inner, 0]).mean() < 0.06


def test_convolution_kernel_matches_scipy_and_keeps_constants(jittered_plane):
    vertices, faces = jittered_plane
    smoother = GaussianSmoother(vertices, faces, 6.0)
    rng = np.random.default_rng(0)
    field = rng.normal(size=(len(vertices), 3, 3))
    np.testing.assert_allclose(smoother.apply(field), smoother.apply_numpy(field), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(smoother.apply(np.full(len(vertices), 4.5)), 4.5, rtol=1e-14)
    assert 20 < smoother.mean_neighbourhood < 40  # about pi r^2 / (area per vertex = 4 mm^2)


def test_convolution_does_not_mix_two_sheets_close_in_space():
    top_v, top_f = grid_plane(size_mm=40.0, edge_mm=2.0)
    bottom_v = top_v - [0, 0, 2.0]  # a parallel sheet 2 mm below, not connected over the surface
    vertices = np.vstack([top_v, bottom_v])
    faces = np.vstack([top_f, top_f + len(top_v)])
    values = np.concatenate([np.zeros(len(top_v)), np.ones(len(top_v))])
    smoothed = gaussian_convolution(vertices, faces, values, 8.0)
    np.testing.assert_allclose(smoothed, values, atol=1e-12)


def test_convolution_rejects_bad_input(jittered_plane):
    vertices, faces = jittered_plane
    with pytest.raises(GeodesicError, match="radius must be a positive"):
        GaussianSmoother(vertices, faces, 0.0)
    smoother = GaussianSmoother(vertices, faces, 5.0)
    with pytest.raises(GeodesicError, match="one entry per vertex"):
        smoother.apply(np.zeros(10))


def walked_reference(vertices, faces, values, levels):
    """The isolines of each level by the per-level walk, concatenated in the order of levels."""
    vertices, faces = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    edges = edge_table(faces)
    normals = vertex_normals(vertices, faces)
    return [line for level in levels
            for line in walked_level_isolines(vertices, faces, values, float(level), *edges, normals)]


def assert_same_isolines(got, expected):
    assert len(got) == len(expected)
    for a, b in zip(got, expected):
        assert a.value == b.value and a.closed == b.closed
        for field in ("points", "face", "bary", "normals", "on_surface"):
            x, y = getattr(a, field), getattr(b, field)
            assert x.dtype == y.dtype and np.array_equal(x, y), field


def test_all_levels_at_once_equal_the_per_level_walk_bit_for_bit():
    # sin * cos on a jittered plate: saddle points, loops around the extrema and lines ending on the rim;
    # levels through vertices (merged points), unsorted and repeated levels
    vertices, faces = grid_plane(size_mm=120.0, edge_mm=3.0, jitter=0.3, seed=5)
    values = np.sin(vertices[:, 0] / 15.0) * np.cos(vertices[:, 1] / 12.0)
    levels = np.concatenate([np.linspace(-0.95, 0.95, 12)[::-1], values[[7, 300, 901]], [0.0, 0.0, values.max()]])
    got = isolines(vertices, faces, values, levels)
    expected = walked_reference(vertices, faces, values, levels)
    assert sum(line.closed for line in expected) >= 10 and sum(not line.closed for line in expected) >= 10
    assert_same_isolines(got, expected)


def isolines_recording_walks(monkeypatch, vertices, faces, values, levels):
    """isolines(...) and the list of the levels it sent to walked_level_isolines."""
    walked = []

    def recording_walk(*args):
        walked.append(args[3])
        return walked_level_isolines(*args)

    monkeypatch.setattr(level_sets, "walked_level_isolines", recording_walk)
    return isolines(vertices, faces, values, levels), walked


def test_a_level_on_a_non_manifold_edge_is_walked_and_keeps_its_place(monkeypatch):
    # a fin triangle on an interior edge of the plate makes that edge shared by three faces: the levels
    # crossing it go to the walk, the others through the vectorised pass, and the order stays by level
    vertices, faces = grid_plane(size_mm=20.0, edge_mm=2.0)
    edge = faces[60, :2]
    vertices = np.vstack([vertices, vertices[edge].mean(axis=0) + [0.0, 0.0, 2.0]])
    faces = np.vstack([faces, [edge[1], edge[0], len(vertices) - 1]])
    values = vertices[:, 0] + 0.1 * vertices[:, 1]
    crossing = float(values[edge].mean())
    levels = [-3.3, crossing, 4.1]
    expected = walked_reference(vertices, faces, values, levels)
    got, walked = isolines_recording_walks(monkeypatch, vertices, faces, values, levels)
    assert walked == [crossing]
    assert_same_isolines(got, expected)
    assert [line.value for line in got][0] == -3.3 and got[-1].value == 4.1


def test_levels_closer_than_a_face_is_wide_equal_the_walk_bit_for_bit():
    # 0.4 mm apart on 3 mm faces: most crossed faces hold several levels (the general branch of the ranking)
    vertices, faces = grid_plane(size_mm=30.0, edge_mm=3.0, jitter=0.3, seed=2)
    values = vertices[:, 0] + 0.3 * vertices[:, 1] + 0.01 * vertices[:, 0] ** 2
    levels = np.arange(-14.0, 14.0, 0.4)
    corner = values[faces]
    per_face = (levels[None, :] >= corner.min(axis=1)[:, None]) & (levels[None, :] < corner.max(axis=1)[:, None])
    assert per_face.sum(axis=1).max() >= 3
    assert_same_isolines(isolines(vertices, faces, values, levels), walked_reference(vertices, faces, values, levels))


def test_a_face_wound_the_other_way_sends_the_levels_through_it_to_the_walk(monkeypatch):
    # one interior face turned over: its edges are left twice or entered twice by the pieces of a level
    vertices, faces = grid_plane(size_mm=20.0, edge_mm=2.0)
    faces = faces.copy()
    faces[70] = faces[70, [0, 2, 1]]
    values = vertices[:, 0] + 0.1 * vertices[:, 1]
    corner = values[faces[70]]
    through = float(0.5 * (corner.min() + corner.max()))
    levels = [-5.3, through, 6.1]
    expected = walked_reference(vertices, faces, values, levels)
    got, walked = isolines_recording_walks(monkeypatch, vertices, faces, values, levels)
    assert walked == [through]
    assert_same_isolines(got, expected)
    assert level_sets.packed_isolines(vertices, faces, values, levels) is None


def test_packed_isolines_hold_the_same_lines_as_isolines():
    vertices, faces = grid_plane(size_mm=120.0, edge_mm=3.0, jitter=0.3, seed=5)
    values = np.sin(vertices[:, 0] / 15.0) * np.cos(vertices[:, 1] / 12.0)
    levels = np.concatenate([np.linspace(-0.9, 0.9, 9)[::-1], [0.0, 0.0]])
    edges = edge_table(faces, across=True)
    packed = level_sets.packed_isolines(vertices, faces, values, levels, edges=edges)
    lines = isolines(vertices, faces, values, levels, edges=edges)
    assert len(packed) == len(lines) and sum(packed.closed) >= 5
    assert_same_isolines(packed.lines(), lines)
    assert [line.value for line in lines] == packed.value.tolist()
    # every point lies on the half-edge it names: its two barycentric coordinates there sum to 1
    corner = packed.half_edge % 3
    rows = np.arange(len(corner))
    on_edge = packed.bary[rows, corner] + packed.bary[rows, (corner + 1) % 3]
    np.testing.assert_allclose(on_edge, 1.0, rtol=0, atol=1e-15)
    assert np.array_equal(packed.half_edge // 3, packed.face)


def test_face_across_names_the_other_face_of_each_edge():
    vertices, faces = grid_plane(size_mm=10.0, edge_mm=2.0)
    edge = faces[12, :2]
    faces = np.vstack([faces, [edge[1], edge[0], len(vertices)]])  # a fin on an interior edge
    edges, face_edges, across = edge_table(faces, across=True)
    owners = {}
    for f in range(len(faces)):
        for k in range(3):
            owners.setdefault(int(face_edges[f, k]), []).append(f)
    for f in range(len(faces)):
        for k in range(3):
            others = [g for g in owners[int(face_edges[f, k])] if g != f]
            expected = -1 if not others else others[0] if len(others) == 1 else -2
            assert across[f, k] == expected
    assert (across == -2).sum() == 3 and (across == -1).any()
