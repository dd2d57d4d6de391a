"""Intrinsic refinement of long edges in the default geodesic mode (issue 10, bar 1 on unseen CAD meshes).

The default mode keeps at most 3 windows per half-edge; a long half-edge of a CAD fan of thin faces cannot keep
the windows it needs, and distances beyond it come out too long. GeodesicSolver (metric None, exact=False)
therefore halves every edge longer than LONG_EDGE_RATIO times the median edge (metric.split_long_edges): the
same polyhedral surface, so the exact distances are unchanged. References: libigl's `exact_geodesic` (MMP) and
the exact mode. Bars as in tests/test_geodesic_saddle_meshes.py (beyond 2 mean edges from the source: mean
relative error <= 0.3 %, 99th percentile <= 1.5 %, no vertex below the chord).
"""

import numpy as np
import pytest
import trimesh
from geodesic_helpers import MEAN_BAR, P99_BAR, error_figures, exact_distance, loaded_mesh, mean_edge

from spraytaichi.errors import GeodesicError
from spraytaichi.geodesic.distance import LONG_EDGE_RATIO, SPLIT_VERTICES_EMIT, GeodesicSolver
from spraytaichi.geodesic.metric import split_long_edges, unique_edges
from spraytaichi.surface.panels import cad_panel, wavy_panel
from spraytaichi.surface.saddle_rich import noisy_plate, noisy_sphere, torus
from spraytaichi.surface.shapes import SHAPE_NAMES, make_shape


def fan_cylinder():
    """trimesh's cylinder r 30 h 80 mm, 96 sections, subdivided twice: caps meshed as fans from the centre,
    sides as strips of faces 0.5 mm wide and 20 mm long (6,144 faces)."""
    mesh = trimesh.creation.cylinder(30.0, 80.0, sections=96).subdivide().subdivide()
    mesh.merge_vertices()
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def edge_lengths(vertices, faces):
    edges, _ = unique_edges(faces)
    return np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1)


def test_split_long_edges_keeps_the_surface():
    """Every working face lies in its parent face (barycentric coordinates >= 0, on its plane), the children
    of a face tile it (areas sum to its area, same orientation), the input vertices come first, and no edge
    is longer than the limit when the growth allows."""
    vertices, faces = fan_cylinder()
    limit = float(np.median(edge_lengths(vertices, faces)))
    refined = split_long_edges(vertices, faces, limit, max_vertices=100 * len(vertices))
    assert np.array_equal(refined.vertices[: len(vertices)], vertices) and refined.rounds > 0
    assert edge_lengths(refined.vertices, refined.faces).max() <= limit
    parent = faces[refined.parent_face]
    p0, p1, p2 = (vertices[parent[:, i]] for i in range(3))
    normal = np.cross(p1 - p0, p2 - p0)
    area2 = np.linalg.norm(normal, axis=1)
    for corner in range(3):
        q = refined.vertices[refined.faces[:, corner]]
        # barycentric coordinates of q in the parent face, from sub-triangle areas
        b = [np.einsum("ij,ij->i", np.cross(b_ - q, c_ - q), normal) / area2 ** 2
             for b_, c_ in ((p1, p2), (p2, p0), (p0, p1))]
        assert min(x.min() for x in b) > -1e-12
        assert np.abs(sum(b) - 1.0).max() < 1e-12
        height = np.abs(np.einsum("ij,ij->i", q - p0, normal)) / area2
        assert height.max() < 1e-12 * np.abs(vertices).max()
    w = refined.vertices[refined.faces]
    child_normal = np.cross(w[:, 1] - w[:, 0], w[:, 2] - w[:, 0])
    assert (np.einsum("ij,ij->i", child_normal, normal) > 0).all()
    child_area = np.bincount(refined.parent_face, weights=np.linalg.norm(child_normal, axis=1), minlength=len(faces))
    t = vertices[faces]
    input_area = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    assert np.allclose(child_area, input_area, rtol=1e-12, atol=0.0)


def test_split_long_edges_stops_at_the_growth_limit():
    vertices, faces = fan_cylinder()
    refined = split_long_edges(vertices, faces, 0.1, max_vertices=2 * len(vertices))
    assert len(refined.vertices) == 2 * len(vertices)


def test_project_shapes_are_not_refined():
    """No project shape has an edge beyond LONG_EDGE_RATIO times its median, so the default solver works on
    the input mesh (distances unchanged bit for bit); the spread of their edges is at most 2.5."""
    meshes = [make_shape(name, edge_mm=20.0 if name.startswith("hood") else 5.0, jitter=0.3) for name in SHAPE_NAMES]
    meshes += [wavy_panel(), cad_panel(), noisy_plate(), noisy_sphere(), torus(60, 20)]
    for mesh in meshes:
        vertices, faces = (mesh.vertices, mesh.faces) if hasattr(mesh, "vertices") else mesh[:2]
        lengths = edge_lengths(np.asarray(vertices, dtype=np.float64), np.asarray(faces))
        assert lengths.max() <= 2.5 * np.median(lengths) < LONG_EDGE_RATIO * np.median(lengths)


def test_new_vertices_are_flat_and_start_windows_only_when_asked(taichi_cpu):
    """The vertices added lie inside input edges of a closed mesh: angle sum 2 pi. They start windows of their
    own exactly where SPLIT_VERTICES_EMIT (whatever their angle sum rounds to), the input vertices as before
    (saddle and boundary vertices)."""
    vertices, faces = loaded_mesh("quadruped/microtaur/channel_4inch.stl")
    solver = GeodesicSolver(vertices, faces)
    n = len(vertices)
    assert solver.split_rounds > 0 and len(solver.vertices) > 1.5 * n
    assert edge_lengths(solver.vertices, solver.faces).max() <= LONG_EDGE_RATIO * np.median(edge_lengths(vertices, faces))
    # the angle sum of every new interior vertex is 2 pi (it lies inside an input edge of a closed mesh)
    theta = np.bincount(solver.faces.ravel(), weights=solver.angles.ravel(), minlength=len(solver.vertices))
    assert np.abs(theta[n:] - 2.0 * np.pi).max() < 1e-9
    assert (solver._mesh.pseudo_sources[n:] == int(SPLIT_VERTICES_EMIT)).all()
    plain = GeodesicSolver(vertices, faces, long_edge_ratio=None)
    assert np.array_equal(solver._mesh.pseudo_sources[:n], plain._mesh.pseudo_sources)
    assert GeodesicSolver(vertices, faces, long_edge_ratio=None).split_rounds == 0
    assert GeodesicSolver(vertices, faces, exact=True).split_rounds == 0


def test_bad_refinement_settings_are_refused():
    vertices, faces = fan_cylinder()
    with pytest.raises(GeodesicError, match="long_edge_ratio"):
        GeodesicSolver(vertices, faces, long_edge_ratio=0.0)
    with pytest.raises(GeodesicError, match="max_growth"):
        GeodesicSolver(vertices, faces, max_growth=0.5)


# ------------------------------------------------------------------------------------------------------------
# Meshes of pybullet's data package that failed bar 1 in the default mode before (docs/reproductions.md, unseen
# meshes): the microtaur's 4-inch channel (fans of faces up to 41 median edges long: 0.49 % mean, 6.6 % p99)
# and the lego brick (22 pieces, 5 boundary loops: 0.56 % mean, 11 % p99).
UNSEEN_CAD = ["quadruped/microtaur/channel_4inch.stl", "lego/lego.obj"]


@pytest.mark.parametrize("relative_path", UNSEEN_CAD)
def test_default_mode_meets_the_bars_on_cad_fans(relative_path, taichi_cpu):
    vertices, faces = loaded_mesh(relative_path)
    solver = GeodesicSolver(vertices, faces)
    assert solver.split_rounds > 0
    for source in (len(vertices) // 3, (2 * len(vertices)) // 3):
        d, _ = solver.solve([source])
        mean, p99, worst, below = error_figures(d, exact_distance(vertices, faces, source), vertices, faces,
                                                vertices[source])
        assert mean <= MEAN_BAR and p99 <= P99_BAR and below == 0, (relative_path, source, mean, p99, worst, below)


def test_fan_cylinder_meets_the_bars_refined_to_the_median(taichi_cpu):
    """trimesh's cylinder has no edge beyond 2.7 median edges, so the default leaves it alone (1.25 % mean,
    10 % p99); halving every edge above the median (5.4 times the vertices) meets the bars."""
    vertices, faces = fan_cylinder()
    assert GeodesicSolver(vertices, faces).split_rounds == 0
    solver = GeodesicSolver(vertices, faces, long_edge_ratio=1.0, max_growth=8.0)
    assert 5 * len(vertices) < len(solver.vertices) < 6 * len(vertices)
    for source in (len(vertices) // 3, (2 * len(vertices)) // 3):
        d, _ = solver.solve([source])
        mean, p99, worst, below = error_figures(d, exact_distance(vertices, faces, source), vertices, faces,
                                                vertices[source])
        assert mean <= MEAN_BAR and p99 <= P99_BAR and below == 0, (source, mean, p99, worst, below)


# ------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def refined_channel(taichi_cpu):
    """The 4-inch channel, with the default (refined) and the exact-mode solver."""
    vertices, faces = loaded_mesh("quadruped/microtaur/channel_4inch.stl")
    return vertices, faces, GeodesicSolver(vertices, faces), GeodesicSolver(vertices, faces, exact=True)


def relative_errors(d, exact, vertices, faces):
    far = exact > 2.0 * mean_edge(vertices, faces)
    return (d[far] - exact[far]) / np.abs(exact[far])


def test_face_point_source_on_a_refined_mesh(refined_channel):
    """A point in the longest input face (split by the refinement) against the exact mode."""
    vertices, faces, solver, exact_solver = refined_channel
    face = int(np.argmax(edge_lengths(vertices, faces)[unique_edges(faces)[1]].max(axis=1)))
    assert (solver._seed_mesh.parent_face == face).sum() > 2
    source = (np.array([face]), np.array([[0.6, 0.3, 0.1]]))
    d, sid = solver.solve(source)
    exact, _ = exact_solver.solve(source)
    rel = relative_errors(d, exact, vertices, faces)
    assert rel.mean() <= MEAN_BAR and np.percentile(rel, 99) <= P99_BAR and rel.min() > -1e-9, (
        rel.mean(), np.percentile(rel, 99), rel.min())
    assert (sid == 0).all()


def test_polyline_source_on_a_refined_mesh(refined_channel):
    """A polyline through 4 vertices at increasing distance from vertex 0 (its pieces are laid onto the
    surface), against the exact mode's distances from the same polyline."""
    vertices, faces, solver, exact_solver = refined_channel
    d0, _ = exact_solver.solve([0])
    near = np.flatnonzero(d0 < 20.0 * mean_edge(vertices, faces))
    path = vertices[near[np.argsort(d0[near])][:: max(1, len(near) // 8)]][:4]
    d, _ = solver.solve([path])
    exact, _ = exact_solver.solve([path])
    rel = relative_errors(d, exact, vertices, faces)
    assert rel.mean() <= MEAN_BAR and np.percentile(rel, 99) <= P99_BAR, (rel.mean(), np.percentile(rel, 99))


def test_weights_and_max_distance_on_a_refined_mesh(refined_channel):
    vertices, faces, solver, exact_solver = refined_channel
    sources, weights = [len(vertices) // 3, (2 * len(vertices)) // 3], np.array([3.0, -2.0])
    d, sid = solver.solve(sources, weights=weights)
    each = np.column_stack([exact_distance(vertices, faces, s) for s in sources]) - weights
    exact = each.min(axis=1)
    rel = relative_errors(d, exact, vertices, faces)
    assert np.abs(rel).mean() <= MEAN_BAR and np.percentile(np.abs(rel), 99) <= P99_BAR
    clear = np.abs(each[:, 0] - each[:, 1]) > 0.05 * np.abs(exact).max()  # away from the weighted bisector
    assert (sid[clear] == np.argmin(each, axis=1)[clear]).all()
    limit = float(np.median(d))
    local, local_id = solver.solve(sources, weights=weights, max_distance=limit)
    inside = np.isfinite(local)
    assert np.abs(local[inside] - d[inside]).max() < 1e-9 and (local[inside] <= limit).all()
    assert (d[~inside] > limit - 1e-9).all() and (local_id[~inside] == -1).all()
