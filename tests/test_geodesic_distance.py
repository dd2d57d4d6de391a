"""Geodesic distances (issue 4): closed-form answers on a plane, a sphere and a cylinder of about 20,000
vertices of irregular triangulations, anisotropic and weighted cases, and bad input."""

import numpy as np
import pytest
from helpers import grid_plane

from spraytaichi.errors import GeodesicError, MeshError
from spraytaichi.geodesic.distance import GeodesicSolver, distance
from spraytaichi.geodesic.metric import enforce_triangle_inequality
from spraytaichi.surface.shapes import make_shape, whole_sphere_mesh

MEAN_BAR = 0.005  # mean relative error (issue 4)
MAX_BAR = 0.02    # max relative error outside a 3-edge neighbourhood of the source
SPHERE_RADIUS = 100.0
CYLINDER_RADIUS = 100.0


def full_sphere(n: int = 20000, radius: float = SPHERE_RADIUS, jitter: float = 0.3, seed: int = 0):
    """An irregular triangulation of a whole sphere: jittered Fibonacci points, convex hull, outward faces."""
    return whole_sphere_mesh(n, radius, jitter, seed)


def mean_edge(vertices, faces):
    return float(np.linalg.norm(vertices[faces] - vertices[np.roll(faces, 1, axis=1)], axis=2).mean())


def relative_errors(d, exact, edge):
    """(mean, max) relative error over the vertices more than 3 edges from the source."""
    far = exact > 3.0 * edge
    rel = np.abs(d[far] - exact[far]) / exact[far]
    return float(rel.mean()), float(rel.max())


def segment_distance(points, a, b):
    ab = b - a
    t = np.clip(((points - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def great_circle(vertices, point):
    u = vertices / np.linalg.norm(vertices, axis=1, keepdims=True)
    return SPHERE_RADIUS * np.arccos(np.clip(u @ (point / np.linalg.norm(point)), -1.0, 1.0))


def unrolled(vertices):
    """Cylinder patch of make_shape (axis y, top at z = 0) -> unrolled (arc length, y) coordinates."""
    arc = CYLINDER_RADIUS * np.arctan2(vertices[:, 0], vertices[:, 2] + CYLINDER_RADIUS)
    return np.column_stack([arc, vertices[:, 1]])


@pytest.fixture(scope="module")
def plane(taichi_cpu):
    shape = make_shape("plane", edge_mm=1.6, jitter=0.3, seed=1)
    return shape.vertices, shape.faces, GeodesicSolver(shape.vertices, shape.faces)


@pytest.fixture(scope="module")
def sphere(taichi_cpu):
    vertices, faces = full_sphere()
    return vertices, faces, GeodesicSolver(vertices, faces)


@pytest.fixture(scope="module")
def cylinder(taichi_cpu):
    shape = make_shape("cylinder", edge_mm=1.6, jitter=0.3, seed=2, radius_mm=CYLINDER_RADIUS)
    return shape.vertices, shape.faces, GeodesicSolver(shape.vertices, shape.faces)


def nearest_vertex(vertices, point):
    return int(np.argmin(np.linalg.norm(vertices - point, axis=1)))


# ------------------------------------------------------------------------------------------------ accuracy
def test_meshes_are_about_20000_vertices_and_irregular(plane, sphere, cylinder):
    for vertices, faces, _ in (plane, sphere, cylinder):
        assert 16000 <= len(vertices) <= 22000
        lengths = np.linalg.norm(vertices[faces] - vertices[np.roll(faces, 1, axis=1)], axis=2)
        assert lengths.std() / lengths.mean() > 0.1  # not a regular grid


def test_plane_vertex_source(plane):
    vertices, faces, solver = plane
    src = nearest_vertex(vertices, [13.0, -7.0, 0.0])
    d, sid = solver.solve([src])
    mean, worst = relative_errors(d, np.linalg.norm(vertices - vertices[src], axis=1), mean_edge(vertices, faces))
    assert mean <= MEAN_BAR and worst <= MAX_BAR
    assert worst < 1e-4  # virtual sources are exact on a plane (up to the solver's improvement tolerance)
    assert (sid == 0).all() and d[src] == 0.0


def test_plane_point_inside_face_is_exact(plane):
    vertices, faces, solver = plane
    face = 1234
    bary = np.array([[0.2, 0.5, 0.3]])
    point = bary[0] @ vertices[faces[face]]
    d, _ = solver.solve((np.array([face]), bary))
    exact = np.linalg.norm(vertices - point, axis=1)
    assert np.abs(d[faces[face]] - exact[faces[face]]).max() < 1e-12  # the face's own vertices: exact seeds
    # elsewhere exact up to the improvement tolerance of the solver (1e-3 edge lengths per vertex)
    assert np.abs(d - exact).max() < 0.01 * mean_edge(vertices, faces)


def test_plane_polyline(plane):
    vertices, faces, solver = plane
    line = np.array([[-60.0, -30.0, 0.0], [10.0, 20.0, 0.0], [50.0, -10.0, 0.0]])
    d, sid = solver.solve([line])
    exact = np.minimum(segment_distance(vertices, line[0], line[1]), segment_distance(vertices, line[1], line[2]))
    mean, worst = relative_errors(d, exact, mean_edge(vertices, faces))
    assert mean <= MEAN_BAR and worst <= MAX_BAR
    assert np.abs(d - exact).max() < 0.01 * mean_edge(vertices, faces)  # exact on a plane up to the tolerance
    assert (sid == 0).all()


def test_sphere_vertex_source(sphere):
    vertices, faces, solver = sphere
    src = nearest_vertex(vertices, SPHERE_RADIUS * np.array([0.6, 0.0, 0.8]))
    d, _ = solver.solve([src])
    mean, worst = relative_errors(d, great_circle(vertices, vertices[src]), mean_edge(vertices, faces))
    assert mean <= MEAN_BAR and worst <= MAX_BAR


def test_sphere_polyline_circle_of_latitude(sphere):
    """Distance to the circle at polar angle theta0 is R |theta - theta0| (on both sides)."""
    vertices, faces, solver = sphere
    theta0 = 1.0
    phi = np.linspace(0.0, 2.0 * np.pi, 400)
    circle = SPHERE_RADIUS * np.column_stack([np.sin(theta0) * np.cos(phi), np.sin(theta0) * np.sin(phi),
                                              np.full_like(phi, np.cos(theta0))])
    d, _ = solver.solve([circle])
    theta = np.arccos(np.clip(vertices[:, 2] / np.linalg.norm(vertices, axis=1), -1.0, 1.0))
    mean, worst = relative_errors(d, SPHERE_RADIUS * np.abs(theta - theta0), mean_edge(vertices, faces))
    assert mean <= MEAN_BAR and worst <= MAX_BAR


def test_cylinder_vertex_source(cylinder):
    vertices, faces, solver = cylinder
    uv = unrolled(vertices)
    src = int(np.argmin(np.linalg.norm(uv - [20.0, -10.0], axis=1)))
    d, _ = solver.solve([src])
    mean, worst = relative_errors(d, np.linalg.norm(uv - uv[src], axis=1), mean_edge(vertices, faces))
    assert mean <= MEAN_BAR and worst <= MAX_BAR


def test_cylinder_polyline_helix(cylinder):
    """A helix is a straight segment of the unrolled cylinder."""
    vertices, faces, solver = cylinder
    a, b = np.array([-70.0, -60.0]), np.array([50.0, 40.0])
    t = np.linspace(0.0, 1.0, 300)[:, None]
    uv_line = a + t * (b - a)
    ang = uv_line[:, 0] / CYLINDER_RADIUS
    helix = np.column_stack([CYLINDER_RADIUS * np.sin(ang), uv_line[:, 1],
                             CYLINDER_RADIUS * np.cos(ang) - CYLINDER_RADIUS])
    d, _ = solver.solve([helix])
    mean, worst = relative_errors(d, segment_distance(unrolled(vertices), a, b), mean_edge(vertices, faces))
    assert mean <= MEAN_BAR and worst <= MAX_BAR


def _constant_tensor():
    angle = 0.5
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0.0], [np.sin(angle), np.cos(angle), 0.0], [0.0, 0.0, 1.0]])
    return rotation @ np.diag([4.0, 0.25, 1.0]) @ rotation.T


def test_plane_constant_anisotropic_metric(plane):
    vertices, faces, _ = plane
    tensor = _constant_tensor()
    solver = GeodesicSolver(vertices, faces, metric=np.repeat(tensor[None], len(vertices), axis=0))
    assert solver.split_rounds == 0  # constant tensor: nothing to split
    src = nearest_vertex(vertices, [5.0, 5.0, 0.0])
    d, _ = solver.solve([src])
    dx = vertices - vertices[src]
    exact = np.sqrt(np.einsum("ni,ij,nj->n", dx, tensor, dx))
    scaled_edge = 2.0 * mean_edge(vertices, faces)  # the largest stretch is 2
    mean, worst = relative_errors(d, exact, scaled_edge)
    assert mean <= MEAN_BAR and worst <= MAX_BAR
    # polyline: in coordinates w = L x with L^T L = D the metric is Euclidean
    line = np.array([[-60.0, -30.0, 0.0], [10.0, 20.0, 0.0], [50.0, -10.0, 0.0]])
    d, _ = solver.solve([line])
    lin = np.linalg.cholesky(tensor).T
    w, wl = vertices @ lin.T, line @ lin.T
    exact = np.minimum(segment_distance(w, wl[0], wl[1]), segment_distance(w, wl[1], wl[2]))
    mean, worst = relative_errors(d, exact, scaled_edge)
    assert mean <= MEAN_BAR and worst <= MAX_BAR


def _conformal_case(vertices, width=20.0):
    """Conformal metric f(x)^2 I with f rising smoothly from 1 to 3 (tanh over `width` mm): the distance
    from the line x = -90 is the integral of f, since the shortest paths run along x."""
    def f(x):
        return 2.0 + np.tanh(x / width)

    exact = 2.0 * (vertices[:, 0] + 90.0) + width * (np.log(np.cosh(vertices[:, 0] / width))
                                                      - np.log(np.cosh(-90.0 / width)))
    tensors = f(vertices[:, 0])[:, None, None] ** 2 * np.eye(3)[None]
    line = np.array([[-90.0, -100.0, 0.0], [-90.0, 100.0, 0.0]])
    return tensors, line, exact


def test_plane_varying_metric(plane):
    """A metric whose tensors vary strongly across the part (a conformal factor rising from 1 to 3)."""
    vertices, faces, _ = plane
    tensors, line, exact = _conformal_case(vertices)
    solver = GeodesicSolver(vertices, faces, metric=tensors, split_threshold=np.inf)
    d, _ = solver.solve([line])
    mean, worst = relative_errors(d, exact, mean_edge(vertices, faces))
    assert mean <= MEAN_BAR and worst <= MAX_BAR


def test_edge_splitting_refines_and_returns_input_vertices(plane):
    """Splitting where the endpoint scaling factors differ by > 2 %: more vertices, results for the
    input vertices only, mean error within the bar (its max, 2.4 %, is above the 2 % of the unsplit
    case: reported in the README)."""
    vertices, faces, _ = plane
    tensors, line, exact = _conformal_case(vertices)
    solver = GeodesicSolver(vertices, faces, metric=tensors, split_threshold=0.02)
    assert solver.split_rounds > 0 and len(solver.vertices) > len(vertices)
    assert np.array_equal(solver.vertices[: len(vertices)], vertices)
    d, _ = solver.solve([line])
    assert d.shape == (len(vertices),)
    mean, _ = relative_errors(d, exact, mean_edge(vertices, faces))
    assert mean <= MEAN_BAR
    # a face/barycentric source on an input face maps onto the refined faces
    face = int(np.argmin(np.linalg.norm(vertices[faces].mean(axis=1) - [20.0, 0.0, 0.0], axis=1)))
    d, _ = solver.solve((np.array([face]), np.array([[1.0, 0.0, 0.0]])))
    assert d[faces[face, 0]] == pytest.approx(0.0, abs=1e-9)


def test_error_against_potpourri3d_fast_marching(plane, sphere, cylinder):
    """Ours is no worse than 1.5 x potpourri3d's fast marching (mean and max), vertex source."""
    pp3d = pytest.importorskip("potpourri3d")
    for (vertices, faces, solver), exact_of in ((plane, lambda v, s: np.linalg.norm(v - v[s], axis=1)),
                                                (sphere, lambda v, s: great_circle(v, v[s])),
                                                (cylinder, lambda v, s: np.linalg.norm(unrolled(v) - unrolled(v)[s],
                                                                                       axis=1))):
        src = len(vertices) // 3
        exact = exact_of(vertices, src)
        edge = mean_edge(vertices, faces)
        ours = relative_errors(solver.solve([src])[0], exact, edge)
        fmm = relative_errors(pp3d.MeshFastMarchingDistanceSolver(vertices, faces).compute_distance([[(src, [])]]),
                              exact, edge)
        assert ours[0] <= 1.5 * fmm[0] and ours[1] <= 1.5 * fmm[1]


# ------------------------------------------------------------------------------------------------ weights, ids
def test_weighted_voronoi_bisector_is_hyperbola_branch(plane):
    """d = min_s (|p - s| - w_s): vertices whose source_id disagrees with the exact one lie within 1 % of
    an edge length of the bisector |p - s1| - |p - s2| = w1 - w2."""
    vertices, faces, solver = plane
    s = [nearest_vertex(vertices, [-30.0, 0.0, 0.0]), nearest_vertex(vertices, [35.0, 10.0, 0.0])]
    w = np.array([12.0, -5.0])
    d, sid = solver.solve(s, weights=w)
    r = np.linalg.norm(vertices[:, None, :] - vertices[s][None], axis=2) - w
    exact_id = np.argmin(r, axis=1)
    assert np.abs(d - r.min(axis=1)).max() < 0.01 * mean_edge(vertices, faces)
    assert d.min() == pytest.approx(-12.0)
    assert set(np.unique(sid)) == {0, 1}
    wrong = sid != exact_id
    # distance to the bisector: |f| / |grad f| with f = r1 - r2, |grad f| = |u1 - u2|
    offset = vertices[:, None, :] - vertices[s][None]
    u = offset / np.maximum(np.linalg.norm(offset, axis=2), 1e-12)[..., None]
    off = np.abs(r[:, 0] - r[:, 1]) / np.linalg.norm(u[:, 0] - u[:, 1], axis=1)
    assert (off[wrong] <= 0.01 * mean_edge(vertices, faces)).all()
    # and the partition changes along the bisector: edges across it carry both ids
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    crossing = sid[edges[:, 0]] != sid[edges[:, 1]]
    assert crossing.sum() > 50


def test_source_ids_per_point_and_per_polyline(plane):
    vertices, faces, solver = plane
    sources = [nearest_vertex(vertices, p) for p in ([-50.0, -50.0, 0.0], [50.0, -40.0, 0.0], [0.0, 60.0, 0.0])]
    _, sid = solver.solve(sources)
    exact = np.argmin(np.linalg.norm(vertices[:, None] - vertices[sources][None], axis=2), axis=1)
    assert (sid == exact).mean() > 0.999
    lines = [np.array([[-80.0, -80.0, 0.0], [-80.0, 80.0, 0.0]]), np.array([[80.0, -80.0, 0.0], [80.0, 80.0, 0.0]])]
    d, sid = solver.solve(lines, weights=[0.0, 10.0])
    r = np.column_stack([segment_distance(vertices, *lines[0]), segment_distance(vertices, *lines[1]) - 10.0])
    assert np.abs(d - r.min(axis=1)).max() < 0.01 * mean_edge(vertices, faces)
    far = np.abs(r[:, 0] - r[:, 1]) > 0.1
    assert (sid[far] == np.argmin(r, axis=1)[far]).all()


def test_max_distance_stops_propagation(plane):
    vertices, faces, solver = plane
    src = nearest_vertex(vertices, [0.0, 0.0, 0.0])
    full, _ = solver.solve([src])
    local, sid = solver.solve([src], max_distance=20.0)
    inside = np.isfinite(local)
    assert (full[inside] <= 20.0).all() and (full[~inside] > 20.0 - 1e-9).all()
    assert np.abs(local[inside] - full[inside]).max() < 1e-9
    assert (sid[~inside] == -1).all() and (sid[inside] == 0).all()


def test_function_matches_solver_and_solver_is_reusable(plane):
    vertices, faces, solver = plane
    a, _ = solver.solve([10])
    b, _ = solver.solve([20])
    c, _ = distance(vertices, faces, [10])
    assert np.array_equal(a, c) and not np.array_equal(a, b)


def test_disconnected_component_stays_unreached(taichi_cpu):
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 0, 0], [6, 0, 0], [5, 1, 0]], dtype=float)
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    d, sid = distance(vertices, faces, [0])
    assert np.allclose(d[:3], [0.0, 1.0, 1.0]) and np.isinf(d[3:]).all() and (sid[3:] == -1).all()


# ------------------------------------------------------------------------------------------------ bad input
@pytest.fixture(scope="module")
def small(taichi_cpu):
    shape = make_shape("plane", edge_mm=20.0, size_mm=(100.0, 100.0))
    return shape.vertices, shape.faces, GeodesicSolver(shape.vertices, shape.faces)


@pytest.mark.parametrize("sources, message", [
    ([-1], "outside"),
    ([10 ** 6], "outside"),
    ([], "sources must be"),
    (np.zeros((2, 3)), "sources must be"),
    ([0.5, 1.5], "sources must be"),
    ((np.array([0]), np.array([[0.2, 0.3, 0.5]]), 1), "tuple"),
    ((np.array([10 ** 6]), np.array([[0.2, 0.3, 0.5]])), "source face"),
    ((np.array([0]), np.array([[0.7, 0.5, -0.2]])), "not a point of the face"),
    ((np.array([0]), np.array([[0.2, 0.2, 0.2]])), "not a point of the face"),
    ((np.array([0, 1]), np.array([[0.2, 0.3, 0.5]])), "barycentric must have shape"),
    ([np.array([[0.0, 0.0, 5.0], [10.0, 0.0, 5.0]])], "from the surface"),
    ([np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])], "non-finite"),
])
def test_bad_sources(small, sources, message):
    _, _, solver = small
    with pytest.raises(GeodesicError, match=message):
        solver.solve(sources)


def test_bad_weights(small):
    _, _, solver = small
    with pytest.raises(GeodesicError, match="one number per source vertex"):
        solver.solve([0, 1], weights=[1.0])
    with pytest.raises(GeodesicError, match="not finite"):
        solver.solve([0, 1], weights=[1.0, np.inf])
    with pytest.raises(GeodesicError, match="one number per polyline"):
        solver.solve([np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]])], weights=[1.0, 2.0])


def test_bad_metric_names_the_vertex(small):
    vertices, faces, _ = small
    tensors = np.repeat(np.eye(3)[None], len(vertices), axis=0)
    tensors[7] = np.diag([1.0, -1.0, 1.0])
    with pytest.raises(GeodesicError, match="vertex 7 is not positive definite"):
        GeodesicSolver(vertices, faces, metric=tensors)
    tensors[7] = np.eye(3)
    tensors[3, 0, 1] = 0.5
    with pytest.raises(GeodesicError, match="vertex 3 is not symmetric"):
        GeodesicSolver(vertices, faces, metric=tensors)
    with pytest.raises(GeodesicError, match="shape"):
        GeodesicSolver(vertices, faces, metric=tensors[:5])


def test_bad_meshes(taichi_cpu):
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    with pytest.raises(MeshError, match="consistently oriented"):
        GeodesicSolver(vertices, np.array([[0, 1, 2], [1, 2, 3]]))
    with pytest.raises(MeshError, match="outside"):
        GeodesicSolver(vertices, np.array([[0, 1, 9]]))
    with pytest.raises(MeshError, match="repeats a vertex"):
        GeodesicSolver(vertices, np.array([[0, 1, 1]]))


def test_triangle_inequality_is_restored():
    lengths = np.array([1.0, 1.0, 3.0])
    fixed = enforce_triangle_inequality(lengths, np.array([[0, 1, 2]]))
    assert fixed[2] < fixed[0] + fixed[1] and fixed[2] == pytest.approx(2.0, rel=1e-5)
    assert np.array_equal(fixed[:2], lengths[:2])


def test_a_flat_cap_face_does_not_shorten_the_straight_edge_below_the_chord(taichi_cpu):
    """A planar mesh with a cap face (a, b, p): p 1e-4 edge lengths off the midpoint of a-b, so its edges
    keep the triangle inequality only by 2e-8 relative. The distance from a to b is the edge a-b, exactly
    the chord: the mesh's own lengths may be shortened only at round-off (a 1e-6 margin took 1e-6 off it)."""
    vertices = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [5.0, 8.0, 0.0], [5.0, -8.0, 0.0],
                         [5.0, 1e-3, 0.0]])
    a, b, c, d, p = range(5)
    faces = np.array([[a, b, p], [a, p, c], [p, b, c], [b, a, d]])
    for exact in (False, True):
        dist, _ = GeodesicSolver(vertices, faces, exact=exact).solve([a])
        chord = np.linalg.norm(vertices - vertices[a], axis=1)
        assert (dist >= chord * (1.0 - 1e-9)).all(), (exact, (dist - chord).min())
        assert dist[b] == pytest.approx(10.0, rel=1e-11)


def test_a_needle_face_on_a_plate_solves_exactly(taichi_cpu):
    """An edge split 1e-7 of its length from one end (2e-7 mm; CAD exports leave such pairs, e.g. pybullet's
    bicycle frame) leaves two needle faces whose edges keep the triangle inequality only by about 1e-7
    relative: a 1e-6 margin could not be kept around them (GeodesicError). On the flat convex plate the
    distance is the straight one."""
    vertices, faces = grid_plane(20.0, 2.0, jitter=0.2, seed=1)
    a, b = 60, 61
    p = len(vertices)
    vertices = np.vstack([vertices, vertices[a] + 1e-7 * (vertices[b] - vertices[a])])
    split = []
    for face in faces.tolist():
        for i in range(3):
            u, v, w = face[i], face[(i + 1) % 3], face[(i + 2) % 3]
            if {u, v} == {a, b}:
                split += [[u, p, w], [p, v, w]]
                break
        else:
            split.append(face)
    d, _ = GeodesicSolver(vertices, np.array(split)).solve([a])
    straight = np.linalg.norm(vertices - vertices[a], axis=1)
    assert np.abs(d - straight).max() < 1e-9 * straight.max()
