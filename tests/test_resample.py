"""Tests of the uniform surface re-sampling (spraytaichi.surface.resample).

The test meshes are built here with numpy: a jittered flat square, a half-cylinder, a deep-drawing-like
profile (floor, 5 mm fillet, near-vertical wall, fillet, flange) and a thin hairpin fin.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from spraytaichi.errors import MeshError
from spraytaichi.surface.projection import face_rings, project_locally
from spraytaichi.surface.resample import (
    SurfaceSamples,
    resample_uniform,
    samples_at_vertices,
)

HEX_NN_FACTOR = np.sqrt(2.0 / np.sqrt(3.0))  # nearest-neighbour distance of a hexagonal packing / spacing


# ---------------------------------------------------------------------------------------------------
# Test meshes
# ---------------------------------------------------------------------------------------------------


def grid_faces(nu, nv):
    """(2 (nu-1)(nv-1), 3) faces of a nu x nv vertex grid with vertex index i * nv + j."""
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def vertex_normals(vertices, faces):
    """(n, 3) area-weighted unit vertex normals."""
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    n = np.zeros_like(vertices)
    for corner in range(3):
        np.add.at(n, faces[:, corner], fn)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def mesh_area(vertices, faces):
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()


def flat_square(size=200.0, edge=1.5, jitter=0.2, seed=1):
    """size x size mm square in z = 0, grid with about `edge` mm edges, interior vertices jittered."""
    n = int(round(size / edge)) + 1
    u, w = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n), indexing="ij")
    v = np.stack([u.ravel(), w.ravel(), np.zeros(n * n)], axis=1)
    inner = (v[:, 0] > 0) & (v[:, 0] < size) & (v[:, 1] > 0) & (v[:, 1] < size)
    rng = np.random.default_rng(seed)
    v[inner, :2] += rng.uniform(-jitter, jitter, (inner.sum(), 2)) * (size / (n - 1))
    f = grid_faces(n, n)
    return v, f, vertex_normals(v, f)


def cylinder_patch(radius=60.0, angle=np.pi, length=150.0, edge=2.0):
    """Half cylinder about the y axis; returns vertices, faces, normals and the angular step."""
    na = int(round(radius * angle / edge)) + 1
    nl = int(round(length / edge)) + 1
    t, y = np.meshgrid(np.linspace(0, angle, na), np.linspace(0, length, nl), indexing="ij")
    v = np.stack([radius * np.cos(t.ravel()), y.ravel(), radius * np.sin(t.ravel())], axis=1)
    f = grid_faces(na, nl)
    return v, f, vertex_normals(v, f), angle / (na - 1)


def turtle_profile(commands, edge):
    """Polyline in the xz plane from ('line', length) and ('arc', radius, turn_rad) commands.

    Returns points (p, 2) and the command index each point belongs to (p,) (the start point gets 0).
    """
    pts, labels = [np.zeros(2)], [0]
    heading = 0.0
    for label, cmd in enumerate(commands):
        start = pts[-1]
        if cmd[0] == "line":
            n = max(1, int(np.ceil(cmd[1] / edge)))
            s = np.linspace(0, cmd[1], n + 1)[1:]
            new = start + s[:, None] * np.array([np.cos(heading), np.sin(heading)])
        else:
            radius, turn = cmd[1], cmd[2]
            n = max(2, int(np.ceil(radius * abs(turn) / edge)))
            side = np.sign(turn)
            centre = start + side * radius * np.array([-np.sin(heading), np.cos(heading)])
            phi = heading - side * np.pi / 2 + np.linspace(0, turn, n + 1)[1:]
            new = centre + radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)
            heading += turn
        pts.extend(new)
        labels.extend([label] * len(new))
    return np.array(pts), np.array(labels)


def extrude(profile, labels, length, edge):
    """Extrude an xz profile (p, 2) along y; returns vertices, faces, normals and a label per face."""
    ny = int(round(length / edge)) + 1
    p = len(profile)
    y = np.linspace(0, length, ny)
    v = np.stack(
        [np.repeat(profile[:, 0], ny), np.tile(y, p), np.repeat(profile[:, 1], ny)], axis=1
    )
    f = grid_faces(p, ny)
    # grid_faces lists quads in (i, j) order twice; the face between profile points i and i+1 gets label[i+1].
    quad_i = np.repeat(np.arange(p - 1), ny - 1)
    face_labels = np.concatenate([labels[quad_i + 1], labels[quad_i + 1]])
    return v, f, vertex_normals(v, f), face_labels


def die_part(edge=1.5):
    """Deep-drawing-like profile: floor, 5 mm fillet, 85 degree wall 40 mm, 5 mm fillet, flange."""
    wall = np.radians(85.0)
    profile, labels = turtle_profile(
        [("line", 50.0), ("arc", 5.0, wall), ("line", 40.0), ("arc", 5.0, -wall), ("line", 50.0)], edge
    )
    return extrude(profile, labels, 120.0, edge)


def hairpin_fin(gap=1.0, edge=1.0):
    """Floor, fillet, 30 mm wall up, half circle of diameter `gap`, wall down, fillet, floor."""
    profile, labels = turtle_profile(
        [
            ("line", 40.0),
            ("arc", 3.0, np.pi / 2),
            ("line", 30.0),
            ("arc", gap / 2, -np.pi),
            ("line", 30.0),
            ("arc", 3.0, np.pi / 2),
            ("line", 40.0),
        ],
        edge,
    )
    return extrude(profile, labels, 80.0, edge)


# ---------------------------------------------------------------------------------------------------
# Checks shared by the tests
# ---------------------------------------------------------------------------------------------------


def assert_on_mesh(samples: SurfaceSamples, vertices, faces, vertex_normals_):
    """Points lie in their faces, barycentric coordinates are valid, normals match the interpolation."""
    tri = vertices[faces[samples.face_index]]
    assert samples.barycentric.min() >= -1e-12
    np.testing.assert_allclose(samples.barycentric.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("kc,kcd->kd", samples.barycentric, tri), samples.points, atol=1e-9)
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    plane_dist = np.abs(np.einsum("kd,kd->k", samples.points - tri[:, 0], fn))
    assert plane_dist.max() < 1e-9
    n = np.einsum("kc,kcd->kd", samples.barycentric, vertex_normals_[faces[samples.face_index]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(samples.normals, n, atol=1e-12)


def assert_area_band(relative_areas):
    """Interior cell areas / spacing^2.

    The mean is a few per cent above 1 because the points on the boundary have half cells. Around it:
    spread below 12 %, 97 % of the cells within +-30 %, none beyond +-50 %. After 30 iterations the
    points form a slightly disordered hexagonal pattern whose few 5- and 7-fold defects give single
    cells up to about 1.4 times the mean, so "every cell within +-30 %" is not a property of the method
    at this iteration count (it is after about 200 iterations).
    """
    mean = relative_areas.mean()
    assert 0.97 < mean < 1.12
    rel = relative_areas / mean
    assert rel.std() < 0.12
    assert np.mean(np.abs(rel - 1.0) < 0.3) > 0.97
    assert rel.min() > 0.5 and rel.max() < 1.5


def nearest_neighbour_distances(points):
    d, _ = cKDTree(points).query(points, k=2)
    return d[:, 1]


def interior_mask(points, size, margin):
    return np.all((points[:, :2] > margin) & (points[:, :2] < size - margin), axis=1)


# ---------------------------------------------------------------------------------------------------
# Tests
# ---------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plane_result():
    v, f, n = flat_square()
    return v, f, n, resample_uniform(v, f, n, 4.0, seed=3)


def test_plane_count_and_on_mesh(plane_result):
    v, f, n, s = plane_result
    assert len(s.points) == round(mesh_area(v, f) / 16.0) == 2500
    assert s.points.shape == (2500, 3) and s.normals.shape == (2500, 3) and s.areas.shape == (2500,)
    assert s.face_index.dtype == np.int64 and s.points.dtype == np.float64
    assert_on_mesh(s, v, f, n)


def test_plane_uniform_nearest_neighbour(plane_result):
    v, f, n, s = plane_result
    spacing = 4.0
    inner = interior_mask(s.points, 200.0, 2 * spacing)
    d = nearest_neighbour_distances(s.points)[inner]
    hex_d = HEX_NN_FACTOR * spacing
    assert abs(d.mean() / hex_d - 1.0) < 0.15
    assert d.std() / d.mean() < 0.15
    # The random start is far from uniform (about 0.52 for a Poisson process).
    start = resample_uniform(v, f, n, spacing, seed=3, iterations=0)
    d0 = nearest_neighbour_distances(start.points)[interior_mask(start.points, 200.0, 2 * spacing)]
    assert d0.std() / d0.mean() > 0.4


def test_plane_areas(plane_result):
    v, f, n, s = plane_result
    total = mesh_area(v, f)
    assert abs(s.areas.sum() - total) <= 1e-9 * total
    assert np.all(s.areas > 0)
    inner = interior_mask(s.points, 200.0, 2 * 4.0)
    assert_area_band(s.areas[inner] / 16.0)


def test_points_slip_along_boundary(plane_result):
    v, f, n, s = plane_result
    # Points pushed outwards end on the boundary edges, never outside the square.
    assert s.points[:, :2].min() >= -1e-9 and s.points[:, :2].max() <= 200.0 + 1e-9
    on_boundary = np.min(np.concatenate([s.points[:, :2], 200.0 - s.points[:, :2]], axis=1), axis=1) < 1e-9
    # About one point per spacing along the 800 mm perimeter.
    assert 0.8 * 200 < on_boundary.sum() < 1.3 * 200


def test_cylinder_points_stay_on_surface():
    radius = 60.0
    v, f, n, dt = cylinder_patch(radius=radius)
    s = resample_uniform(v, f, n, 4.0, seed=1)
    assert len(s.points) == round(mesh_area(v, f) / 16.0)
    assert_on_mesh(s, v, f, n)
    r = np.hypot(s.points[:, 0], s.points[:, 2])
    # On the flat facets: no further from the axis than the radius, no closer than a chord's midpoint.
    assert r.max() <= radius + 1e-9
    assert r.min() >= radius * np.cos(dt / 2) - 1e-9
    # Normals are close to radial.
    radial = np.stack([s.points[:, 0], np.zeros(len(r)), s.points[:, 2]], axis=1) / r[:, None]
    assert np.min(np.abs(np.einsum("kd,kd->k", radial, s.normals))) > 0.999
    inner = (s.points[:, 1] > 8) & (s.points[:, 1] < 142) & (s.points[:, 2] > 8)
    d = nearest_neighbour_distances(s.points)[inner]
    assert abs(d.mean() / (HEX_NN_FACTOR * 4.0) - 1.0) < 0.15 and d.std() / d.mean() < 0.15
    assert abs(s.areas.sum() - mesh_area(v, f)) <= 1e-9 * mesh_area(v, f)


def test_die_part_fillets_and_steep_wall():
    v, f, n, face_labels = die_part()
    spacing = 4.0
    s = resample_uniform(v, f, n, spacing, seed=2)
    assert_on_mesh(s, v, f, n)
    # Every region (floor, fillet, wall, fillet, flange) holds points in proportion to its area.
    a, b, c = (v[f[:, i]] for i in range(3))
    face_area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    point_labels = face_labels[s.face_index]
    for label in (0, 2, 4):
        expected = face_area[face_labels == label].sum() / spacing**2
        assert abs((point_labels == label).sum() / expected - 1.0) < 0.1
    fillets = np.isin(point_labels, (1, 3)).sum()
    expected = face_area[np.isin(face_labels, (1, 3))].sum() / spacing**2
    assert abs(fillets / expected - 1.0) < 0.25
    # Uniform away from the two open ends in y and the two free edges of the profile.
    inner = (s.points[:, 1] > 8) & (s.points[:, 1] < 112) & (s.points[:, 0] > 8) & (s.points[:, 0] < s.points[:, 0].max() - 8)
    d = nearest_neighbour_distances(s.points)[inner]
    assert abs(d.mean() / (HEX_NN_FACTOR * spacing) - 1.0) < 0.15 and d.std() / d.mean() < 0.15
    assert abs(s.areas.sum() - face_area.sum()) <= 1e-9 * face_area.sum()
    assert_area_band(s.areas[inner] / spacing**2)


def test_hairpin_fin_sides_do_not_mix():
    """Walls 1 mm apart, spacing 4 mm: the walls do not share points, repulsion or area.

    The 180 degree crest (radius 0.5 mm, far below the spacing) acts like a boundary for both walls and
    collects a line of points (about 4x its area share); that is why the wall counts may be up to 20 %
    low while each wall's own area and its uniformity are right.
    """
    v, f, n, face_labels = hairpin_fin(gap=1.0)
    spacing = 4.0
    s = resample_uniform(v, f, n, spacing, seed=5)
    assert_on_mesh(s, v, f, n)
    a, b, c = (v[f[:, i]] for i in range(3))
    face_area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    point_labels = face_labels[s.face_index]
    for wall in (2, 4):
        expected = face_area[face_labels == wall].sum() / spacing**2
        on_wall = point_labels == wall
        assert abs(on_wall.sum() / expected - 1.0) < 0.2
        # The Voronoi area of a wall's points is that wall's area (not shared with the other wall).
        assert abs(s.areas[on_wall].sum() / face_area[face_labels == wall].sum() - 1.0) < 0.1
        # Uniform within the wall (neighbours searched on the same wall only).
        p = s.points[on_wall]
        keep = (p[:, 1] > 8) & (p[:, 1] < 72) & (p[:, 2] > 10) & (p[:, 2] < 28)
        d = nearest_neighbour_distances(p)[keep]
        assert abs(d.mean() / (HEX_NN_FACTOR * spacing) - 1.0) < 0.15 and d.std() / d.mean() < 0.15


def test_local_projection_does_not_jump_through_thin_wall():
    """A point pushed off its wall towards the wall 1 mm away stays on its own wall."""
    v, f, n, face_labels = hairpin_fin(gap=1.0)
    ring_ptr, ring_faces = face_rings(f, len(v))
    # A face in the middle of the rising wall (label 2, at x = 43); the falling wall is at x = 44.
    wall_faces = np.flatnonzero(face_labels == 2)
    centre = v[f[wall_faces]].mean(axis=1)
    start_face = wall_faces[np.argmin(np.abs(centre[:, 1] - 40.0) + np.abs(centre[:, 2] - 20.0))]
    start = v[f[start_face]].mean(axis=0)
    target = start + np.array([0.8, 1.0, 0.5])  # 0.8 mm into the gap, closer to the other wall
    face, bary = project_locally(target[None], np.array([start_face]), v, f, ring_ptr, ring_faces)
    assert face_labels[face[0]] == 2
    point = bary[0] @ v[f[face[0]]]
    np.testing.assert_allclose(point[[1, 2]], target[[1, 2]], atol=1e-9)
    assert abs(point[0] - start[0]) < 1e-9


def test_same_seed_same_output_and_progress():
    v, f, n = flat_square(size=60.0, edge=2.0)
    calls = []
    s1 = resample_uniform(v, f, n, 3.0, seed=7, iterations=12, progress=lambda i, k: calls.append((i, k)))
    s2 = resample_uniform(v, f, n, 3.0, seed=7, iterations=12)
    s3 = resample_uniform(v, f, n, 3.0, seed=8, iterations=12)
    for name in ("points", "face_index", "barycentric", "normals", "areas"):
        assert np.array_equal(getattr(s1, name), getattr(s2, name))
    assert not np.array_equal(s1.points, s3.points)
    assert calls == [(i, 12) for i in range(1, 13)]


@pytest.mark.parametrize("spacing", [0.0, -1.0, float("nan"), float("inf"), 1e6])
def test_bad_spacing_raises(spacing):
    v, f, n = flat_square(size=20.0, edge=2.0)
    with pytest.raises(MeshError) as err:
        resample_uniform(v, f, n, spacing)
    message = str(err.value)
    assert "spacing" in message and "400" in message  # names the spacing and the mesh area (400 mm^2)


def test_single_point_when_spacing_matches_area():
    v, f, n = flat_square(size=20.0, edge=2.0)
    s = resample_uniform(v, f, n, 20.0, iterations=5)
    assert len(s.points) == 1
    assert s.areas[0] == pytest.approx(400.0, rel=1e-12)


def test_bad_mesh_raises():
    v, f, n = flat_square(size=20.0, edge=2.0)
    bad = v.copy()
    bad[0, 0] = np.nan
    with pytest.raises(MeshError):
        resample_uniform(bad, f, n, 1.0)
    with pytest.raises(MeshError):
        resample_uniform(v, f + len(v), n, 1.0)
    with pytest.raises(MeshError):
        resample_uniform(v, f, n[:-1], 1.0)


def test_samples_at_vertices():
    v, f, n = flat_square(size=20.0, edge=2.0)
    areas = np.full(len(v), 400.0 / len(v))
    s = samples_at_vertices(v, f, n * 3.0, areas)
    assert np.array_equal(s.points, v)
    # The chosen face contains the vertex, and the one-hot barycentric picks it.
    corner = np.argmax(s.barycentric, axis=1)
    assert np.array_equal(f[s.face_index, corner], np.arange(len(v)))
    assert np.array_equal(np.sort(s.barycentric, axis=1), np.tile([0.0, 0.0, 1.0], (len(v), 1)))
    np.testing.assert_allclose(s.normals, n, atol=1e-12)
    assert np.array_equal(s.areas, areas)
    with pytest.raises(MeshError):
        samples_at_vertices(v, f, n, areas[:-1])
