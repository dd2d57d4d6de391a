"""Medial axes on meshes (thesis Sec. 4.3) against skeletons known in closed form.

Each shape on a regular and on an irregular (jittered) mesh: a disc (the axis is the centre), a
rectangle a x b (the segment |x| <= (a - b) / 2 plus four 45-degree branches into the corners), an
ellipse (the segment |x| <= a - b^2 / a between the centres of curvature of the major vertices), and
the rectangle bent on a cylinder (the rectangle's skeleton in the unrolled coordinates). Weighted
sources shift the bisector of two parallel sides by half the weight difference and turn the bisector of
two points into the hyperbola |p - s1| - |p - s2| = w1 - w2; slope pruning (Sec. 4.4.2) removes the
corner branches and the branches into small notches and keeps the main axis; the weighted distance of
the axis reproduces the boundary's distance (Eq. 4.2).
"""


import numpy as np
import pytest
from matplotlib.path import Path as PolygonPath
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import Delaunay

from spraytaichi.errors import GeodesicError
from spraytaichi.geodesic import MedialAxisPruning, medial_axis, medial_axis_distance
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.panels import cad_panel, wavy_panel
from spraytaichi.surface.shapes import make_shape, whole_sphere_mesh

EDGE = 2.0
MESHES = [pytest.param(0.0, id="regular"), pytest.param(0.3, id="irregular")]


@pytest.fixture(scope="module", autouse=True)
def cpu(taichi_cpu):
    return taichi_cpu


# --------------------------------------------------------------------------------------------------
# meshes and exact skeletons


def polygon_plate(outline: np.ndarray, edge: float, jitter: float = 0.0, seed: int = 0) -> Surface:
    """A flat plate z = 0 inside the counter-clockwise polygon outline (k, 2): the outline sampled at
    about `edge`, an offset-row lattice of spacing `edge` inside (points moved by up to jitter * edge,
    none closer than edge / 2 to the outline), Delaunay triangles with centroids inside."""
    ring = np.concatenate([p + np.arange(n)[:, None] / n * (q - p) for p, q in zip(outline, np.roll(outline, -1, 0))
                           for n in [max(1, int(round(np.linalg.norm(q - p) / edge)))]])
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    rows = [np.column_stack([np.arange(lo[0] + (i % 2) * edge / 2, hi[0] + edge, edge), np.full_like(
        np.arange(lo[0] + (i % 2) * edge / 2, hi[0] + edge, edge), y)])
        for i, y in enumerate(np.arange(lo[1], hi[1] + edge, edge * np.sqrt(3) / 2))]
    lattice = np.concatenate(rows)
    lattice += np.random.default_rng(seed).uniform(-jitter, jitter, lattice.shape) * edge
    outline_path = PolygonPath(np.vstack([outline, outline[:1]]))
    keep = outline_path.contains_points(lattice) & (outline_gap(lattice, ring) > 0.5 * edge)
    points = np.vstack([ring, lattice[keep]])
    faces = Delaunay(points).simplices
    faces = faces[outline_path.contains_points(points[faces].mean(axis=1))]
    a, b, c = (points[faces[:, k]] for k in range(3))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    faces[cross < 0] = faces[cross < 0][:, [0, 2, 1]]
    return Surface(np.column_stack([points, np.zeros(len(points))]), faces[np.abs(cross) > 1e-9 * edge * edge])


def outline_gap(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Distance (k,) of points (k, 2) to the closed polygon ring (r, 2)."""
    return np.min([segment_distance(points, p, q) for p, q in zip(ring, np.roll(ring, -1, 0))], axis=0)


def segment_distance(points: np.ndarray, p, q) -> np.ndarray:
    """Distance (k,) of points (k, 2) to the segment p -> q."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    pq = q - p
    t = np.clip((points - p) @ pq / max(pq @ pq, 1e-300), 0.0, 1.0)
    return np.linalg.norm(points - (p + t[:, None] * pq), axis=1)


def ellipse_outline(a: float, b: float, edge: float) -> np.ndarray:
    """Points (k, 2) on the ellipse with half axes a, b, about `edge` apart."""
    perimeter = np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))
    t = 2 * np.pi * np.arange(int(np.ceil(perimeter / edge))) / int(np.ceil(perimeter / edge))
    return np.column_stack([a * np.cos(t), b * np.sin(t)])


def rectangle_skeleton(a: float, b: float) -> list:
    """The exact skeleton of the rectangle |x| <= a/2, |y| <= b/2 (a > b) as segments ((x, y), (x, y))."""
    c = 0.5 * (a - b)
    return [((-c, 0.0), (c, 0.0))] + [((sx * c, 0.0), (sx * a / 2, sy * b / 2)) for sx in (-1, 1) for sy in (-1, 1)]


def skeleton_distance(points: np.ndarray, segments: list) -> np.ndarray:
    """Distance (k,) of points (k, 2) to the nearest of the segments."""
    return np.min([segment_distance(points, p, q) for p, q in segments], axis=0)


def coverage_gap(axis_points: np.ndarray, axis_edges: np.ndarray, segments: list, margin: float) -> float:
    """Largest distance from a sample of the segments (leaving `margin` mm at their outer ends) to the
    axis polyline: points (k, 2) joined by edges (e, 2)."""
    worst = 0.0
    for p, q in segments:
        p, q = np.asarray(p, float), np.asarray(q, float)
        length = np.linalg.norm(q - p)
        samples = p + np.linspace(0.0, max(length - margin, 0.0), 100)[:, None] / length * (q - p)
        nearest = np.min([segment_distance(samples, axis_points[i], axis_points[j]) for i, j in axis_edges], axis=0)
        worst = max(worst, float(nearest.max()))
    return worst


def check_rectangle(axis, uv: np.ndarray, a: float, b: float, edge: float) -> None:
    """The closed-form checks of a rectangle's axis given its points in plate coordinates uv (k, 2)."""
    skeleton = rectangle_skeleton(a, b)
    off = skeleton_distance(uv, skeleton)
    assert off.max() <= 0.25 * edge, f"axis point {off.max() / edge:.3f} edge lengths off the exact skeleton"
    # every part of the skeleton but the last 2.5 edge lengths into a corner is found
    assert coverage_gap(uv, axis.edges, skeleton, 2.5 * edge) <= 0.5 * edge
    exact = np.minimum(a / 2 - np.abs(uv[:, 0]), b / 2 - np.abs(uv[:, 1]))
    assert np.abs(axis.distance - exact).max() <= 0.3 * edge
    middle = np.argmin(np.linalg.norm(uv, axis=1))
    assert abs(axis.distance[middle] - b / 2) <= 0.02 * edge
    degree = axis.degree
    assert (degree == 1).sum() == 4 and (degree == 3).sum() == 2 and degree.max() == 3  # four leaves, two branchings


# --------------------------------------------------------------------------------------------------
# closed-form skeletons


@pytest.mark.parametrize("jitter", MESHES)
def test_disc_axis_is_its_centre(jitter):
    radius = 50.0
    surface = polygon_plate(ellipse_outline(radius, radius, EDGE), EDGE, jitter, seed=3)
    axis = medial_axis(surface)
    r = np.linalg.norm(axis.points[:, :2], axis=1)
    assert axis.count >= 1
    assert r.max() <= 1.5 * EDGE
    # the points of the centre cluster lie where thin Voronoi cells meet, so their two pieces are close
    # to, not exactly, the nearest ones
    ring = surface.vertices[surface.boundary_loops[0], :2]
    exact = outline_gap(axis.points[:, :2], ring)
    assert np.abs(axis.distance - exact).max() <= 0.2 * EDGE
    assert abs(axis.distance[np.argmin(r)] - radius) <= 0.02 * radius


@pytest.mark.parametrize("jitter", MESHES)
def test_rectangle_axis(jitter):
    a, b = 120.0, 60.0
    mesh = make_shape("plane", edge_mm=EDGE, size_mm=(a, b), jitter=jitter, seed=1)
    axis = medial_axis(Surface(mesh.vertices, mesh.faces))
    check_rectangle(axis, axis.points[:, :2], a, b, EDGE)
    assert np.isinf(axis.separation).sum() == 0 and (axis.separation > 0).all()  # one loop: finite gaps


@pytest.mark.parametrize("jitter", MESHES)
def test_ellipse_axis_joins_the_centres_of_curvature(jitter):
    a, b = 60.0, 30.0
    surface = polygon_plate(ellipse_outline(a, b, EDGE), EDGE, jitter, seed=4)
    axis = medial_axis(surface)
    p = axis.points[:, :2]
    end = a - b * b / a  # centre of curvature of the vertex (a, 0)
    assert np.abs(p[:, 1]).max() <= 0.25 * EDGE
    assert np.abs(p[:, 0]).max() <= end + 0.5 * EDGE
    assert coverage_gap(p, axis.edges, [((0.0, 0.0), (end, 0.0)), ((0.0, 0.0), (-end, 0.0))], 2.0 * EDGE) <= 0.5 * EDGE
    ring = surface.vertices[surface.boundary_loops[0], :2]
    assert np.abs(axis.distance - outline_gap(p, ring)).max() <= 0.15 * EDGE
    assert abs(axis.distance[np.argmin(np.abs(p[:, 0]))] - b) <= 0.02 * EDGE
    assert np.bincount(axis.degree, minlength=3)[[0, 1]].tolist() == [0, 2] and axis.degree.max() == 2


@pytest.mark.parametrize("jitter", MESHES)
def test_plate_bent_on_a_cylinder_has_the_unrolled_rectangle_axis(jitter):
    a, b, radius = 120.0, 60.0, 80.0
    mesh = make_shape("cylinder", edge_mm=EDGE, size_mm=(a, b), radius_mm=radius, jitter=jitter, seed=2)
    axis = medial_axis(Surface(mesh.vertices, mesh.faces))
    x, y, z = axis.points.T
    unrolled = np.column_stack([radius * np.arctan2(x, z + radius), y])  # arc length across, length along
    check_rectangle(axis, unrolled, a, b, EDGE)
    assert np.ptp(z) > 10.0  # the axis is on the curved surface, not a flat projection


def test_annulus_axis_is_the_middle_circle():
    # two boundary loops: pieces of different loops are never neighbours, and the axis is a cycle
    inner, outer = 20.0, 50.0
    disc = polygon_plate(ellipse_outline(outer, outer, EDGE), EDGE, 0.3, seed=12)
    xy = disc.vertices[:, :2]
    keep = np.linalg.norm(xy, axis=1) > inner + 0.5 * EDGE
    hole = ellipse_outline(inner, inner, EDGE)
    points = np.vstack([xy[keep], hole])
    faces = Delaunay(points).simplices
    centre = np.linalg.norm(points[faces].mean(axis=1), axis=1)
    faces = faces[(centre > inner) & (centre < outer)]
    a, b, c = (points[faces[:, k]] for k in range(3))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    faces[cross < 0] = faces[cross < 0][:, [0, 2, 1]]
    used = np.unique(faces)
    index = np.full(len(points), -1)
    index[used] = np.arange(len(used))
    surface = Surface(np.column_stack([points[used], np.zeros(len(used))]), index[faces])
    assert len(surface.boundary_loops) == 2
    axis = medial_axis(surface)
    r = np.linalg.norm(axis.points[:, :2], axis=1)
    assert np.abs(r - 0.5 * (inner + outer)).max() <= 0.25 * EDGE
    assert np.abs(axis.distance - 0.5 * (outer - inner)).max() <= 0.1 * EDGE
    assert (axis.degree == 2).all()  # a closed curve: no leaves, no branchings
    graph = coo_matrix((np.ones(len(axis.edges)), tuple(axis.edges.T)), shape=(axis.count, axis.count))
    assert connected_components(graph, directed=False)[0] == 1  # one closed curve
    assert abs(axis.length / (np.pi * (inner + outer)) - 1.0) <= 0.02
    assert np.isinf(axis.separation).all()
    # pruning leaves a cycle alone
    assert medial_axis(surface, pruning=MedialAxisPruning(threshold=0.0)).count == axis.count


# --------------------------------------------------------------------------------------------------
# weighted sources


def test_weights_shift_the_bisector_of_two_sides_by_half_their_difference():
    a, b = 120.0, 60.0
    mesh = make_shape("plane", edge_mm=EDGE, size_mm=(a, b), jitter=0.3, seed=5)
    surface = Surface(mesh.vertices, mesh.faces)
    lower = surface.vertices[mesh.boundary_sides["lower"]]
    upper = surface.vertices[mesh.boundary_sides["upper"]]
    for w_lower, w_upper in ((0.0, 0.0), (10.0, 0.0), (0.0, 6.0)):
        axis = medial_axis(surface, [lower, upper], weights=[w_lower, w_upper])
        shift = 0.5 * (w_lower - w_upper)  # d_lower - w_lower = d_upper - w_upper on y = shift
        assert np.abs(axis.points[:, 1] - shift).max() <= 0.1 * EDGE
        assert coverage_gap(axis.points[:, :2], axis.edges, [((-a / 2, shift), (a / 2, shift))], 0.0) <= 0.5 * EDGE
        assert np.abs(axis.distance - (b / 2 - axis.points[:, 1] - w_upper)).max() <= 0.05 * EDGE
        assert (axis.pieces[:, 0] != axis.pieces[:, 1]).all()


def test_weighted_points_give_the_hyperbola():
    mesh = make_shape("plane", edge_mm=EDGE, size_mm=(120.0, 120.0), jitter=0.3, seed=6)
    surface = Surface(mesh.vertices, mesh.faces)
    sources = np.array([np.argmin(np.linalg.norm(surface.vertices - p, axis=1)) for p in ([-20, 0, 0], [20, 0, 0])])
    s1, s2 = surface.vertices[sources, :2]
    for w1, w2 in ((0.0, 0.0), (8.0, 0.0), (3.0, 12.0)):
        axis = medial_axis(surface, sources, weights=[w1, w2])
        p = axis.points[:, :2]
        residual = np.linalg.norm(p - s1, axis=1) - np.linalg.norm(p - s2, axis=1) - (w1 - w2)
        assert np.abs(residual).max() <= 0.1 * EDGE
        # the vertex of the hyperbola, on the segment s1 s2, moves by half the weight difference
        on_line = p[np.argmin(np.abs(p[:, 1]))]
        assert abs(on_line[0] - (0.5 * (s1[0] + s2[0]) + 0.5 * (w1 - w2))) <= 0.25 * EDGE
        assert np.abs(axis.distance - (np.linalg.norm(p - s1, axis=1) - w1)).max() <= 0.1 * EDGE
        assert np.isinf(axis.separation).all()


def test_three_surface_points_branch_at_their_circumcentre():
    mesh = make_shape("plane", edge_mm=EDGE, size_mm=(120.0, 120.0), jitter=0.3, seed=13)
    surface = Surface(mesh.vertices, mesh.faces)
    targets = np.array([[-30.0, -20.0], [25.0, -25.0], [5.0, 30.0]])
    face = np.array([np.argmin(np.linalg.norm(surface.vertices[surface.faces].mean(axis=1)[:, :2] - t, axis=1))
                     for t in targets])
    bary = np.array([[0.2, 0.3, 0.5], [0.6, 0.2, 0.2], [1 / 3, 1 / 3, 1 / 3]])
    sources = np.einsum("ki,kij->kj", bary, surface.vertices[surface.faces[face]])[:, :2]
    axis = medial_axis(surface, (face, bary))
    branching = axis.points[axis.degree >= 3, :2]
    (ax, ay), (bx, by), (cx, cy) = sources
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    centre = np.array([((ax * ax + ay * ay) * (by - cy) + (bx * bx + by * by) * (cy - ay) + (cx * cx + cy * cy) * (ay - by)),
                       ((ax * ax + ay * ay) * (cx - bx) + (bx * bx + by * by) * (ax - cx) + (cx * cx + cy * cy) * (bx - ax))]) / d
    assert len(branching) == 1 and np.linalg.norm(branching[0] - centre) <= 0.25 * EDGE
    # every other point is on the bisector of its two points
    p = axis.points[:, :2]
    s1, s2 = sources[axis.pieces[:, 0]], sources[axis.pieces[:, 1]]
    assert np.abs(np.linalg.norm(p - s1, axis=1) - np.linalg.norm(p - s2, axis=1)).max() <= 0.1 * EDGE


def test_axis_of_a_closed_polyline_inside_a_plate_is_its_centre():
    mesh = make_shape("plane", edge_mm=EDGE, size_mm=(120.0, 120.0), jitter=0.3, seed=14)
    surface = Surface(mesh.vertices, mesh.faces)
    t = np.linspace(0.0, 2 * np.pi, 90)
    circle = np.column_stack([5.0 + 25.0 * np.cos(t), -4.0 + 25.0 * np.sin(t), np.zeros_like(t)])
    circle[-1] = circle[0]  # closed
    axis = medial_axis(surface, [circle])
    assert axis.count >= 1
    r = np.linalg.norm(axis.points[:, :2] - [5.0, -4.0], axis=1)
    assert r.max() <= 1.5 * EDGE
    assert np.abs(axis.distance - (25.0 - r)).max() <= 0.2 * EDGE  # the distance to the circle


# --------------------------------------------------------------------------------------------------
# pruning


def notched_rectangle(a: float, b: float, notches: list) -> np.ndarray:
    """Counter-clockwise outline (k, 2) of the rectangle |x| <= a/2, |y| <= b/2 with rectangular notches
    (x_centre, width, depth, side) cut into its lower (side -1) or upper (+1) edge."""
    lower = sorted([n for n in notches if n[3] < 0])
    upper = sorted([n for n in notches if n[3] > 0], reverse=True)
    points = [(-a / 2, -b / 2)]
    for x, width, depth, _ in lower:
        points += [(x - width / 2, -b / 2), (x - width / 2, -b / 2 + depth), (x + width / 2, -b / 2 + depth),
                   (x + width / 2, -b / 2)]
    points += [(a / 2, -b / 2), (a / 2, b / 2)]
    for x, width, depth, _ in upper:
        points += [(x + width / 2, b / 2), (x + width / 2, b / 2 - depth), (x - width / 2, b / 2 - depth),
                   (x - width / 2, b / 2)]
    points += [(-a / 2, b / 2)]
    return np.asarray(points, dtype=float)


@pytest.mark.parametrize("jitter", MESHES)
def test_slope_pruning_removes_corner_and_notch_branches_and_keeps_the_main_axis(jitter):
    a, b, depth = 160.0, 60.0, 4.0
    notches = [(-20.0, 6.0, depth, -1), (20.0, 6.0, depth, 1)]
    surface = polygon_plate(notched_rectangle(a, b, notches), EDGE, jitter, seed=7)
    full = medial_axis(surface)
    near_notch = [np.linalg.norm(full.points[:, :2] - [x, side * b / 2], axis=1) < 10.0 for x, _, _, side in notches]
    assert all(mask.any() for mask in near_notch)  # the notches have branches before pruning
    pruned = medial_axis(surface, pruning=MedialAxisPruning("slope", 0.5))
    c = 0.5 * (a - b)
    main = [((-c, 0.0), (c, 0.0))]
    kept = pruned.points[:, :2]
    # the main axis: y = 0, moved by up to half the depth towards a notch where the notch's far corners
    # are nearer than the side, |x - corner| < sqrt(depth (b - depth))
    reach = 3.0 + np.sqrt(depth * (b - depth))
    away = np.all([np.abs(kept[:, 0] - x) > reach for x, _, _, _ in notches], axis=0)
    assert away.sum() > 10
    assert np.abs(kept[away, 1]).max() <= 0.25 * EDGE
    assert np.abs(kept[:, 1]).max() <= 0.5 * depth + 0.25 * EDGE
    assert np.abs(kept[:, 0]).max() <= c + 1.0 * EDGE
    assert coverage_gap(kept, pruned.edges, main, 0.0) <= 0.5 * depth + 0.25 * EDGE
    removed = pruned.removed.points[:, :2]
    corners = np.array([(sx * a / 2, sy * b / 2) for sx in (-1, 1) for sy in (-1, 1)])
    assert all(np.linalg.norm(removed - corner, axis=1).min() < 4 * EDGE for corner in corners)
    assert all(np.linalg.norm(removed - [x, side * b / 2], axis=1).min() < 10.0 for x, _, _, side in notches)
    assert pruned.count + pruned.removed.count >= full.count  # the branch joints belong to both
    assert (pruned.degree <= 2).all() and (pruned.degree == 1).sum() == 2
    assert pruned.pruning == MedialAxisPruning("slope", 0.5)


def test_pruning_threshold_one_keeps_everything_but_the_steepest():
    mesh = make_shape("plane", edge_mm=EDGE, size_mm=(120.0, 60.0), jitter=0.0)
    surface = Surface(mesh.vertices, mesh.faces)
    full = medial_axis(surface)
    # the corner branches have slope cos(45 deg) = 0.71: kept above it, removed below
    assert medial_axis(surface, pruning=MedialAxisPruning(threshold=0.8)).count == full.count
    assert medial_axis(surface, pruning=MedialAxisPruning(threshold=0.6)).removed.count > 0


# --------------------------------------------------------------------------------------------------
# the weighted distance of the axis (Eq. 4.1, 4.2)


def test_axis_distance_reproduces_the_disc_distance():
    radius = 50.0
    surface = polygon_plate(ellipse_outline(radius, radius, EDGE), EDGE, 0.3, seed=8)
    axis = medial_axis(surface)
    values, nearest = medial_axis_distance(surface, axis)
    boundary, _ = surface.geodesic_solver.solve([surface.vertices[np.append(loop, loop[0])]
                                                 for loop in surface.boundary_loops])
    # limited by the weights d(m, s(m)) of the centre cluster's points, which are up to 0.17 edge
    # lengths too large (test_disc_axis_is_its_centre), not by the solver
    assert np.abs(values + boundary).max() <= 0.2 * EDGE
    assert np.abs(values + boundary).mean() <= 0.1 * EDGE
    assert ((nearest >= 0) & (nearest < axis.count)).all()


def test_axis_distance_reproduces_the_rectangle_distance_away_from_the_corners():
    a, b = 120.0, 60.0
    mesh = make_shape("plane", edge_mm=EDGE, size_mm=(a, b), jitter=0.3, seed=9)
    surface = Surface(mesh.vertices, mesh.faces)
    axis = medial_axis(surface)
    values, _ = medial_axis_distance(surface, axis)
    xy = surface.vertices[:, :2]
    exact = np.minimum(a / 2 - np.abs(xy[:, 0]), b / 2 - np.abs(xy[:, 1]))
    corner_gap = np.min([np.linalg.norm(xy - [sx * a / 2, sy * b / 2], axis=1) for sx in (-1, 1) for sy in (-1, 1)],
                        axis=0)
    away = corner_gap > 5 * EDGE
    assert np.abs(values[away] + exact[away]).max() <= 0.05 * EDGE
    # near a corner the axis stops short of it, so the represented distance is too small there only
    assert (values + exact >= -0.05 * EDGE).all()
    raised = medial_axis_distance(surface, axis, weights=axis.distance + 5.0)[0]
    assert np.allclose(raised, values - 5.0, atol=1e-9)


# --------------------------------------------------------------------------------------------------
# bad input


def test_bad_input_is_one_clear_error():
    mesh = make_shape("plane", edge_mm=10.0, size_mm=(60.0, 40.0))
    surface = Surface(mesh.vertices, mesh.faces)
    with pytest.raises(GeodesicError, match="'boundary'"):
        medial_axis(surface, "contour")
    with pytest.raises(GeodesicError, match="one per boundary loop"):
        medial_axis(surface, weights=[1.0, 2.0])
    with pytest.raises(GeodesicError, match="at least two source points"):
        medial_axis(surface, [3])
    with pytest.raises(GeodesicError, match="MedialAxisPruning"):
        medial_axis(surface, pruning="slope")
    with pytest.raises(GeodesicError, match="unknown medial axis pruning rule"):
        MedialAxisPruning("lambda", 1.0)
    with pytest.raises(GeodesicError, match="piece_length"):
        medial_axis(surface, piece_length=0.0)
    axis = medial_axis(surface)
    with pytest.raises(GeodesicError, match="one finite number per axis point"):
        medial_axis_distance(surface, axis, weights=np.zeros(axis.count + 1))
    vertices, faces = whole_sphere_mesh(n=500)
    with pytest.raises(GeodesicError, match="no boundary"):
        medial_axis(Surface(vertices, faces))
    with pytest.raises(GeodesicError, match="one finite number per axis point"):
        medial_axis_distance(surface, axis, weights=np.zeros(axis.count + 1))


# --------------------------------------------------------------------------------------------------
# a thesis-size mesh and a part nobody tuned for


@pytest.mark.slow
def test_rectangle_axis_on_a_thesis_size_mesh():
    # about the thesis's mesh size (16,641 vertices, 32,768 faces); irregular
    a, b, edge = 240.0, 120.0, 1.42
    mesh = make_shape("plane", edge_mm=edge, size_mm=(a, b), jitter=0.3, seed=11)
    surface = Surface(mesh.vertices, mesh.faces)
    assert 30_000 <= surface.n_faces <= 36_000
    axis = medial_axis(surface)
    check_rectangle(axis, axis.points[:, :2], a, b, surface.mean_edge_length)


@pytest.mark.slow
def test_die_part_axis_runs_over_the_plateau_between_the_corner_branches():
    # The flange edge is a rounded rectangle 340 x 140 mm; every shortest path from the plateau runs
    # over the flange and the wall, the same length on every side, so on the plateau the axis is the
    # plateau's: the segment |x| <= 170 - 70 along y = 0, and four branches into the rounded corners.
    mesh = make_shape("die_part", edge_mm=3.0)
    surface = Surface(mesh.vertices, mesh.faces)
    axis = medial_axis(surface)
    edge = surface.mean_edge_length
    main = np.abs(axis.points[:, 0]) <= 100.0 - 2 * edge
    assert np.abs(axis.points[main, 1]).max() <= 0.25 * edge
    assert (axis.points[:, 2] > surface.vertices[:, 2].max() - 0.1).all()  # all on the plateau
    assert (axis.degree >= 3).sum() == 2 and (axis.degree == 1).sum() == 4
    junctions = axis.points[axis.degree >= 3]
    assert np.abs(np.abs(junctions[:, 0]) - 100.0).max() <= edge and np.abs(junctions[:, 1]).max() <= edge
    # distance on the axis: the solver's distance of the flange edge at the plateau's centre
    loop = surface.boundary_loops[0]
    boundary, _ = surface.geodesic_solver.solve([surface.vertices[np.append(loop, loop[0])]])
    centre = np.argmin(np.linalg.norm(surface.vertices[:, :2], axis=1))
    nearest = np.argmin(np.linalg.norm(axis.points - surface.vertices[centre], axis=1))
    assert abs(axis.distance[nearest] - boundary[centre]) <= 0.05 * edge
    pruned = medial_axis(surface, pruning=MedialAxisPruning())
    assert (pruned.degree <= 2).all() and np.abs(pruned.points[:, 1]).max() <= 0.25 * edge


def polyline_distance(points: np.ndarray, axis) -> np.ndarray:
    """Distance (k,) of points (k, 3) to the segments of an axis."""
    a, b = axis.points[axis.edges[:, 0]], axis.points[axis.edges[:, 1]]
    out = np.full(len(points), np.inf)
    for start in range(0, len(a), 256):
        p, step = a[start:start + 256], b[start:start + 256] - a[start:start + 256]
        t = np.clip(np.einsum("kpj,pj->kp", points[:, None] - p[None], step) / np.maximum((step * step).sum(1), 1e-300),
                    0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(points[:, None] - (p[None] + t[..., None] * step[None]), axis=2).min(axis=1))
    return out


@pytest.mark.slow
def test_free_form_panel_axis_agrees_with_a_finer_mesh_and_a_cad_tessellation():
    # no closed form on the wavy panel: the reference is the axis on a 2.4 times finer mesh
    fine = medial_axis(Surface(*wavy_panel(n_vertices=60_000)))
    panel = Surface(*wavy_panel())
    axis = medial_axis(panel)
    assert polyline_distance(axis.points, fine).max() <= 0.25 * panel.mean_edge_length
    deep = fine.points[fine.distance > 3 * panel.mean_edge_length]
    assert polyline_distance(deep, axis).max() <= 0.25 * panel.mean_edge_length
    # the same surface tessellated as a CAD export (long thin triangles, density varying 8-fold): the
    # same topology, most points close, none further than a CAD edge
    cad = Surface(*cad_panel())
    coarse = medial_axis(cad)
    assert ((coarse.degree == 1).sum(), (coarse.degree >= 3).sum()) == ((fine.degree == 1).sum(), 2)
    off = polyline_distance(coarse.points, fine)
    assert np.median(off) <= 0.05 * cad.mean_edge_length and off.max() <= cad.mean_edge_length
