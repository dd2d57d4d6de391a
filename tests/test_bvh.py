"""BVH traversal kernels against brute-force numpy ray-triangle tests."""

import numpy as np
import pytest
import trimesh

from spraytaichi.compute.bvh import TriangleBVH, build_bvh


def brute_force_hits(vertices, faces, origins, directions):
    """(k, m) ray parameters of all ray-triangle hits (inf for misses), Moller-Trumbore in numpy."""
    v0 = vertices[faces[:, 0]][None]
    e1 = (vertices[faces[:, 1]] - vertices[faces[:, 0]])[None]
    e2 = (vertices[faces[:, 2]] - vertices[faces[:, 0]])[None]
    d = directions[:, None, :]
    p = np.cross(d, e2)
    det = np.sum(e1 * p, axis=2)
    s = origins[:, None, :] - v0
    u = np.sum(s * p, axis=2) / det
    q = np.cross(s, e1)
    v = np.sum(d * q, axis=2) / det
    t = np.sum(e2 * q, axis=2) / det
    hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return np.where(hit, t, np.inf)


@pytest.fixture(scope="module")
def sphere(taichi_cpu):
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=50.0)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def test_tree_covers_every_triangle_once(sphere):
    vertices, faces = sphere
    tree = build_bvh(vertices, faces, leaf_size=4)
    assert sorted(tree["tri_face"].tolist()) == list(range(len(faces)))
    leaves = np.flatnonzero(tree["node_child"] < 0)
    # leaf ranges partition the triangle list
    assert tree["node_count"][leaves].sum() == len(faces)
    assert tree["node_count"][leaves].max() <= 4 and tree["node_count"][leaves].min() >= 1
    corner = lambda tri: np.concatenate([tree["tri_v0"][tri], tree["tri_v0"][tri] + tree["tri_e1"][tri],
                                         tree["tri_v0"][tri] + tree["tri_e2"][tri]])
    for leaf in leaves:
        tri = slice(tree["node_start"][leaf], tree["node_start"][leaf] + tree["node_count"][leaf])
        assert np.all(corner(tri) >= tree["node_lo"][leaf] - 1e-12)
        assert np.all(corner(tri) <= tree["node_hi"][leaf] + 1e-12)
    # every inner box holds both children's boxes
    inner = np.flatnonzero(tree["node_child"] >= 0)
    for child in (tree["node_child"][inner], tree["node_child"][inner] + 1):
        assert np.all(tree["node_lo"][inner] <= tree["node_lo"][child])
        assert np.all(tree["node_hi"][inner] >= tree["node_hi"][child])


def test_first_hit_matches_brute_force(sphere):
    vertices, faces = sphere
    rng = np.random.default_rng(0)
    origins = rng.uniform(-90, 90, (3000, 3))
    directions = rng.normal(size=(3000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    bvh = TriangleBVH(vertices, faces)
    t, face = bvh.first_hit(origins, directions)
    reference = brute_force_hits(vertices, faces, origins, directions)
    expected_t = reference.min(axis=1)
    hit = np.isfinite(expected_t)
    assert np.array_equal(np.isfinite(t), hit)
    np.testing.assert_allclose(t[hit], expected_t[hit], rtol=1e-10)
    assert np.array_equal(face[hit], reference.argmin(axis=1)[hit])
    assert np.all(face[~hit] == -1)
    # t_max cuts hits beyond it
    t_cut, face_cut = bvh.first_hit(origins, directions, t_max=0.5 * np.where(hit, expected_t, 1.0))
    assert np.all(face_cut == -1)


def test_segments_blocked_matches_brute_force(sphere):
    vertices, faces = sphere
    rng = np.random.default_rng(1)
    origins = rng.uniform(-90, 90, (3000, 3))
    targets = rng.uniform(-90, 90, (3000, 3))
    bvh = TriangleBVH(vertices, faces)
    blocked = bvh.segments_blocked(origins, targets)
    reference = brute_force_hits(vertices, faces, origins, targets - origins)
    expected = (reference < 1.0).any(axis=1)
    assert 0.2 < expected.mean() < 0.8
    assert np.array_equal(blocked, expected)


def test_segment_ending_on_surface_is_not_blocked_by_its_own_face(sphere):
    vertices, faces = sphere
    bvh = TriangleBVH(vertices, faces)
    centroids = vertices[faces].mean(axis=1)
    outward = centroids / np.linalg.norm(centroids, axis=1, keepdims=True)
    origins = centroids + 30.0 * outward
    assert not bvh.segments_blocked(origins, centroids, np.arange(len(faces))).any()
    # from the far side the sphere itself blocks
    assert bvh.segments_blocked(-origins, centroids, np.arange(len(faces))).all()


def test_identical_triangles_fall_back_to_median_splits(taichi_cpu):
    # 50 copies of one triangle: every centroid in one bin, so SAH cannot split; the median fallback must
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    faces = np.tile([0, 1, 2], (50, 1))
    tree = build_bvh(vertices, faces, leaf_size=4)
    leaves = tree["node_child"] < 0
    assert tree["node_count"][leaves].max() <= 4
    bvh = TriangleBVH(vertices, faces)
    t, face = bvh.first_hit(np.array([[0.2, 0.2, 5.0]]), np.array([[0.0, 0.0, -1.0]]))
    assert t[0] == pytest.approx(5.0) and 0 <= face[0] < 50
