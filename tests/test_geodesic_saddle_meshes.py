"""Geodesic distances on saddle-rich meshes against exact polyhedral distances (issue 10).

Most vertices of scanned, noisy or CAD-exported parts are saddle vertices (angle sum above 2 pi); a
shortest path may bend there, and a solver that unfolds a source straight across such a vertex returns
distances below the geodesic one, even below the straight chord. The reference is libigl's
`exact_geodesic` (the MMP algorithm, Kirsanov's implementation), a test-only dependency. Bars (measured
more than 2 mean edge lengths from the source): mean relative error <= 0.3 %, 99th percentile <= 1.5 %,
no vertex below the chord. (The issue's further bar, an error that falls under refinement, is not met by
the default: see the torus test; the exact mode meets it, tests/test_geodesic_exact_mode.py.)
"""

import igl
import numpy as np
import pybullet_data
import pytest
import trimesh
from geodesic_helpers import MEAN_BAR, P99_BAR, error_figures, exact_distance, loaded_mesh, mean_edge

from spraytaichi.geodesic.distance import GeodesicSolver
from spraytaichi.surface.saddle_rich import noisy_plate, noisy_sphere, torus
from spraytaichi.surface.shapes import make_shape


def cad_mesh(relative_path: str):
    """A CAD mesh shipped by pybullet's data package, in mm, duplicate STL vertices merged."""
    mesh = trimesh.load(f"{pybullet_data.getDataPath()}/{relative_path}", force="mesh", process=True)
    return np.asarray(mesh.vertices, dtype=np.float64) * 1000.0, np.asarray(mesh.faces)


SADDLE_MESHES = {
    "torus": lambda: torus(180, 60),
    "noisy sphere": noisy_sphere,
    "noisy plate": noisy_plate,
    "die part": lambda: (lambda s: (s.vertices, s.faces))(make_shape("die_part", edge_mm=4.0)),
    "CAD: xarm6 base shell": lambda: cad_mesh("xarm/xarm_description/meshes/xarm6/visual/base.stl"),
    "CAD: xarm6 link 6 shell": lambda: cad_mesh("xarm/xarm_description/meshes/xarm6/visual/link6.stl"),
    # unseen meshes of the 2026-12-18 survey (docs/reproductions.md), loaded with repair as scenes load them:
    # the Stanford bunny (a scan), the bicycle wheel (CAD, 71 % saddles, 372 faces with an angle below 1
    # degree) and kuka's link 3 (CAD, open: 3 boundary loops)
    "scan: bunny": lambda: loaded_mesh("bunny.obj"),
    "CAD: bicycle wheel": lambda: loaded_mesh("bicycle/files/wheel_scaled.stl"),
    "CAD: kuka iiwa link 3 (open)": lambda: loaded_mesh("kuka_iiwa/meshes/link_3.stl"),
}

# Unseen meshes where only the exact mode meets the bars: the default's 3 windows per half-edge lose paths
# along CAD fans of long thin faces (differential arm: 0.6 % mean, 7.4 % p99 at the second source; laikago
# chassis: 0.19-0.31 % mean, 3.3-4.9 % p99), all of them too long, none below the chord.
EXACT_ONLY_MESHES = {
    "CAD: differential arm": lambda: loaded_mesh("differential/diff_arm.stl"),
}


@pytest.fixture(scope="module", params=list(SADDLE_MESHES))
def saddle_case(request, taichi_cpu):
    vertices, faces = SADDLE_MESHES[request.param]()
    return request.param, vertices, faces, GeodesicSolver(vertices, faces)


def assert_meets_the_bars(name, solver, vertices, faces, source: int) -> float:
    """Issue 10's bars for one vertex source against libigl's exact distances; returns the max relative error."""
    d, sid = solver.solve([source])
    mean, p99, worst, below = error_figures(d, exact_distance(vertices, faces, source), vertices, faces,
                                            vertices[source])
    assert mean <= MEAN_BAR and p99 <= P99_BAR, f"{name}: mean {mean:.3%}, p99 {p99:.3%}, max {worst:.3%}"
    assert below == 0, f"{name}: {below} vertices below the straight chord"
    assert (sid == 0).all()
    return worst


def test_vertex_source_meets_the_exact_distances(saddle_case):
    name, vertices, faces, solver = saddle_case
    assert solver.saddle_fraction > 0.25, f"{name} is not saddle-rich ({solver.saddle_fraction:.0%} saddles)"
    for source in (len(vertices) // 3, (2 * len(vertices)) // 3):
        assert_meets_the_bars(name, solver, vertices, faces, source)


@pytest.mark.parametrize("name", list(EXACT_ONLY_MESHES))
def test_exact_mode_meets_the_bars_where_the_default_does_not(name, taichi_cpu):
    vertices, faces = EXACT_ONLY_MESHES[name]()
    solver = GeodesicSolver(vertices, faces, exact=True)
    for source in (len(vertices) // 3, (2 * len(vertices)) // 3):
        worst = assert_meets_the_bars(name, solver, vertices, faces, source)
        # at round-off: 3e-11 here; 7e-5 while the mesh's own edge lengths were shortened by a 1e-6 margin
        assert worst < 1e-8, f"{name}: max {worst:.1e}"


def test_torus_at_three_refinements_stays_within_the_bars(taichi_cpu):
    """The same torus with edges of 6.3, 4.2 and 2.1 mm. The error does not fall with refinement (it
    stays near 0.03 % mean: it comes from the windows a half-edge cannot keep, not from the edge
    length; see the README), but it must stay within the bars and never undershoot the chord."""
    for nu, nv in ((60, 20), (90, 30), (180, 60)):
        vertices, faces = torus(nu, nv)
        d, _ = GeodesicSolver(vertices, faces).solve([0])
        mean, p99, worst, below = error_figures(d, exact_distance(vertices, faces, 0), vertices, faces, vertices[0])
        assert mean <= MEAN_BAR and p99 <= P99_BAR and below == 0, (nu, nv, mean, p99, worst, below)


def test_face_point_source_on_the_noisy_sphere(taichi_cpu):
    """A point inside a face: the exact reference gets it as a new vertex (the face split into three)."""
    vertices, faces = noisy_sphere(subdivisions=4)
    face, bary = 100, np.array([0.2, 0.5, 0.3])
    point = bary @ vertices[faces[face]]
    a, b, c = faces[face]
    split_vertices = np.vstack([vertices, point])
    p = len(vertices)
    split_faces = np.vstack([np.delete(faces, face, axis=0), [[a, b, p], [b, c, p], [c, a, p]]])
    exact = exact_distance(split_vertices, split_faces, p)[: len(vertices)]
    d, _ = GeodesicSolver(vertices, faces).solve((np.array([face]), bary[None]))
    mean, p99, worst, below = error_figures(d, exact, vertices, faces, point)
    assert mean <= MEAN_BAR and p99 <= P99_BAR and below == 0, (mean, p99, worst, below)


def test_weighted_sources_and_max_distance_on_the_torus(taichi_cpu):
    vertices, faces = torus(180, 60)
    solver = GeodesicSolver(vertices, faces)
    sources, weights = [0, 5000], np.array([3.0, -2.0])
    d, sid = solver.solve(sources, weights=weights)
    each = np.column_stack([exact_distance(vertices, faces, s) for s in sources]) - weights
    exact = each.min(axis=1)
    far = exact > 2.0 * mean_edge(vertices, faces)
    rel = np.abs(d[far] - exact[far]) / np.abs(exact[far])
    assert rel.mean() <= MEAN_BAR and np.percentile(rel, 99) <= P99_BAR
    clear = np.abs(each[:, 0] - each[:, 1]) > 0.5  # away from the weighted bisector
    assert (sid[clear] == np.argmin(each, axis=1)[clear]).all()
    local, local_id = solver.solve(sources, weights=weights, max_distance=30.0)
    inside = np.isfinite(local)
    assert np.abs(local[inside] - d[inside]).max() < 1e-9 and (local[inside] <= 30.0).all()
    assert (d[~inside] > 30.0 - 1e-9).all() and (local_id[~inside] == -1).all()


def test_polyline_source_on_the_noisy_plate(taichi_cpu):
    """A polyline along mesh edges; the exact reference is the distance to those edges cut into 16 pieces
    each (new vertices on the edges: the same surface), which is within 1e-4 edge lengths of the
    distance to the polyline two edges away. Within the bars, and nowhere more than 1e-3 edge lengths
    below the reference."""
    vertices, faces = noisy_plate(n=60)
    path = np.arange(10, 50) * 60 + 30  # vertices along one grid column
    split_vertices, split_faces, on_path = _split_edge_path(vertices, faces, path, 16)
    none = np.array([], dtype=np.int64)
    exact = igl.exact_geodesic(split_vertices, split_faces.astype(np.int64), on_path, none,
                               np.arange(len(vertices)), none)
    d, _ = GeodesicSolver(vertices, faces).solve([vertices[path]])
    edge = mean_edge(vertices, faces)
    far = exact > 2.0 * edge
    rel = np.abs(d[far] - exact[far]) / exact[far]
    assert rel.mean() <= MEAN_BAR and np.percentile(rel, 99) <= P99_BAR, (rel.mean(), np.percentile(rel, 99))
    assert (d[far] >= exact[far] - 1e-3 * edge).all(), float((d[far] - exact[far]).min())


def test_constant_anisotropic_metric_on_the_noisy_plate(taichi_cpu):
    """A constant tensor D = L^T L measures edges as |L e|: the exact reference runs on L x."""
    vertices, faces = noisy_plate(n=80)
    lin = np.array([[2.0, 0.3, 0.0], [0.0, 0.7, 0.0], [0.0, 0.0, 1.0]])
    tensor = lin.T @ lin
    solver = GeodesicSolver(vertices, faces, metric=np.repeat(tensor[None], len(vertices), axis=0))
    source = 3200
    d, _ = solver.solve([source])
    mapped = vertices @ lin.T
    exact = exact_distance(mapped, faces, source)
    mean, p99, worst, below = error_figures(d, exact, mapped, faces, mapped[source])
    assert mean <= MEAN_BAR and p99 <= P99_BAR and below == 0, (mean, p99, worst, below)


def _split_edge_path(vertices, faces, path, pieces: int):
    """Cut each edge (path[i], path[i+1]) into `pieces` equal parts by new vertices, re-triangulating the
    two faces beside it as fans. Returns (vertices, faces, indices of all vertices on the path)."""
    vertices = [np.asarray(vertices, dtype=np.float64)]
    faces = np.asarray(faces).copy()
    count = len(vertices[0])
    on_path = list(path)
    for a, b in zip(path[:-1], path[1:]):
        t = np.arange(1, pieces)[:, None] / pieces
        new = np.arange(count, count + pieces - 1)
        vertices.append(vertices[0][a] + t * (vertices[0][b] - vertices[0][a]))
        count += pieces - 1
        on_path.extend(new.tolist())
        chain = np.concatenate([[a], new, [b]])
        keep = np.ones(len(faces), dtype=bool)
        added = []
        for f, face in enumerate(faces):
            for i in range(3):
                u, v, w = face[i], face[(i + 1) % 3], face[(i + 2) % 3]
                if (u, v) == (a, b):
                    added += [[chain[k], chain[k + 1], w] for k in range(pieces)]
                    keep[f] = False
                elif (u, v) == (b, a):
                    added += [[chain[k + 1], chain[k], w] for k in range(pieces)]
                    keep[f] = False
        faces = np.vstack([faces[keep], np.array(added)])
    return np.vstack(vertices), faces, np.array(on_path)


def test_a_heap_overflow_restarts_the_solve_with_more_room(taichi_cpu):
    """The window heap starts small here: the solve overflows, doubles it and gives the same distances."""
    from spraytaichi.compute.geodesic_windows import WindowMesh
    from spraytaichi.geodesic.distance import corner_angles, face_layouts

    vertices, faces = noisy_sphere(subdivisions=3)
    len_next = np.linalg.norm(vertices[np.roll(faces, -1, axis=1)] - vertices[faces], axis=2)
    layout = face_layouts(len_next, corner_angles(len_next))
    seeds = (np.array([7]), np.array([0.0]), np.array([0]))
    no_windows = (np.zeros(0, dtype=np.int64), np.zeros((0, 7)), np.zeros(0, dtype=np.int64))
    roomy = WindowMesh(layout, len_next, faces, len(vertices))
    expected, _ = roomy.solve(seeds, no_windows)
    tight = WindowMesh(layout, len_next, faces, len(vertices))
    tight.heap_capacity = 16
    d, sid = tight.solve(seeds, no_windows)
    assert tight.heap_capacity > 16
    np.testing.assert_array_equal(d, expected)
    assert (sid == 0).all()


def test_end_vertex_test_keeps_the_work_near_one_window_per_half_edge(saddle_case):
    """Windows that an end vertex of their edge dominates (Xin and Wang's test) are dropped, so about one
    window per half-edge is processed (7 to 9 per face, 2.3 to 3 per half-edge, without the test). Measured on
    the input mesh (long_edge_ratio None): the default mode halves the long edges of the CAD shells and the
    bicycle wheel, and the vertices it adds start windows of their own, work that is not this test's."""
    name, vertices, faces, _ = saddle_case
    solver = GeodesicSolver(vertices, faces, long_edge_ratio=None)
    solver.solve([len(vertices) // 3])
    per_half_edge = solver.windows_processed / (3 * len(solver.faces))
    assert per_half_edge < 1.6, f"{name}: {per_half_edge:.2f} windows per half-edge"
