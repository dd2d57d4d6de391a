"""Centre passes (spraytaichi.paths.milling_centres): loops round a boundary leave a hole round the
distance maximum inside the last loop; a pass along the hole's skeleton removes it. Closed forms on a
disc (the maximum is the centre) and a rectangle (the maximum is the middle segment of the medial
axis, length a - b), with ball-end passes over a plane: two passes g apart leave r - sqrt(r^2 - g^2 / 4),
a point g from the only pass round it keeps r - sqrt(r^2 - g^2)."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.spatial import Delaunay

from spraytaichi.paths import milling
from spraytaichi.paths.milling_centres import hole_regions, smooth_polyline, tree_branches
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape

R_TOOL, W = 10.0, 3.0
H0 = R_TOOL - np.sqrt(R_TOOL ** 2 - W ** 2 / 4)  # the spacing meets h_0 exactly over a plane


def disc_surface(radius: float, edge: float, seed: int = 1) -> Surface:
    """A flat disc: rings of points about edge apart (the rim exactly at radius, the inner rings jittered),
    Delaunay-triangulated, normals +z."""
    rng = np.random.default_rng(seed)
    rings = [np.zeros((1, 2))]
    for rho in np.linspace(0.0, radius, int(np.ceil(radius / edge)) + 1)[1:]:
        count = max(6, int(round(2 * np.pi * rho / edge)))
        angle = 2 * np.pi * (np.arange(count) + rng.uniform(0, 1)) / count
        ring = rho * np.column_stack([np.cos(angle), np.sin(angle)])
        if rho < radius - 1e-9:
            ring += rng.uniform(-0.2, 0.2, ring.shape) * edge
        rings.append(ring)
    xy = np.vstack(rings)
    faces = Delaunay(xy).simplices
    vertices = np.column_stack([xy, np.zeros(len(xy))])
    normal_z = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])[:, 2]
    return Surface(vertices, np.where((normal_z < 0)[:, None], faces[:, ::-1], faces), name="disc")


def loops(surface, centre_passes=True):
    plan = milling.plan_milling_path(surface, tool_radius_mm=R_TOOL, cusp_height_mm=H0, metric="isotropic",
                                     spacing_mm=W, pattern="contour_parallel", seed="boundary",
                                     centre_passes=centre_passes, sample_mm=0.25)
    cusp = milling.cusp_heights(surface, plan.path, R_TOOL, 0.25, 1.0, plan.curvature)
    return plan, cusp, milling.cusp_report(surface, plan, cusp, R_TOOL, H0, 0.25, 1.0)[0]


def two_ball(gap):
    return R_TOOL - np.sqrt(R_TOOL ** 2 - gap ** 2)


def test_a_disc_s_centre_gets_a_pass_that_bounds_its_cusp(taichi_cpu):
    """Loops at 1.5, 4.5, ..., 19.5 mm from the rim of a disc of radius 22.2 mm: the centre is g = 2.7 mm
    = 0.9 w from the last loop, a cusp of r - sqrt(r^2 - g^2) = 3.28 h_0. With the centre pass the
    island keeps at most the two-ball cusp of passes g apart, 0.81 h_0, and the part the regular one."""
    g = 0.9 * W
    surface = disc_surface(W * 6.5 + g, 0.75)
    rho = np.linalg.norm(surface.vertices[:, :2], axis=1)
    bare, bare_cusp, bare_report = loops(surface, centre_passes=False)
    assert bare.n_centre_passes == 0
    # the marched loop's chords lie a little inside the circle, so the hole is slightly smaller
    assert 0.95 * two_ball(g) < bare_cusp[np.argmin(rho)] < 1.01 * two_ball(g)
    assert bare_report["ridge_max_mm"] > 0.95 * two_ball(g)
    plan, cusp, report = loops(surface)
    assert plan.n_centre_passes == 1
    centre_pass = plan.path.points[plan.path.segment == plan.path.segment.max()]
    # a short pass at the centre (the discrete medial axis is a band about two edges wide there)
    assert np.linalg.norm(centre_pass[:, :2], axis=1).max() < 2 * 0.75
    assert plan.centre_pass_length_mm < g
    island = rho < g
    assert cusp[island].max() <= R_TOOL - np.sqrt(R_TOOL ** 2 - g ** 2 / 4) + 0.005
    assert report["ridge_max_mm"] < 1.05 * H0  # the regular cusp + the feed marks of 0.25 mm samples
    # the path is the old one with the centre pass after it
    rows = len(bare.path)
    np.testing.assert_array_equal(plan.path.points[:rows], bare.path.points)
    assert plan.path.impact_length == pytest.approx(bare.path.impact_length + plan.centre_pass_length_mm)


def test_a_disc_without_a_hole_is_left_as_it_is(taichi_cpu):
    """The centre 0.45 w from the last loop: 0.81 h_0 there, below the bar: no pass, the same path."""
    surface = disc_surface(W * 6.5 + 0.45 * W, 0.75)
    plan, _, report = loops(surface)
    bare, _, _ = loops(surface, centre_passes=False)
    assert plan.n_centre_passes == 0 and plan.centre_pass_length_mm == 0.0
    np.testing.assert_array_equal(plan.path.points, bare.path.points)
    assert report["ridge_max_mm"] < 1.05 * H0


def test_a_rectangle_s_middle_segment_gets_a_pass(taichi_cpu):
    """Loops round a 63.6 x 33.6 mm rectangle: the distance maximum is the middle piece of the medial
    axis, the segment y = 0, |x| <= (a - b) / 2 = 15 mm, g = 2.7 mm beyond the last loop's long sides
    (3.28 h_0 without a pass). The centre pass runs along it (plus the starts of the diagonal branches
    where they are still more than about w / 2 from the loop)."""
    g = 0.9 * W
    b = 2 * (W * 5.5 + g)
    a = b + 30.0
    mesh = make_shape("plane", edge_mm=0.75, size_mm=(a, b), jitter=0.3)
    surface = Surface(mesh.vertices, mesh.faces, given_normals=mesh.normals, name="plane")
    bare, _, bare_report = loops(surface, centre_passes=False)
    assert bare_report["ridge_max_mm"] > 0.95 * two_ball(g)
    plan, _, report = loops(surface)
    assert plan.n_seam_passes == 4  # the diagonals, as before
    assert plan.n_centre_passes >= 1
    assert a - b < plan.centre_pass_length_mm < a - b + 2 * g
    centre = plan.path.points[plan.path.segment > plan.path.segment.max() - plan.n_centre_passes]
    on_axis = np.abs(centre[:, 1]) < 0.5
    assert on_axis.mean() > 0.8
    assert centre[on_axis, 0].min() < -(a - b) / 2 + 0.5 and centre[on_axis, 0].max() > (a - b) / 2 - 0.5
    assert report["ridge_max_mm"] <= 1.1 * H0


def test_tree_branches_cut_a_tree_into_its_longest_paths():
    """A T: a 10-vertex bar 1 mm apart with a 4-vertex stem from its middle and a 1-vertex spur; the bar
    comes first, then the stem joined to the bar's vertex it hangs from; the spur is too short."""
    edges = [(i, i + 1) for i in range(9)] + [(4, 10), (10, 11), (11, 12), (12, 13)] + [(6, 14)]
    rows, cols = np.array(edges).T
    tree = coo_matrix((np.ones(len(edges)), (rows, cols)), shape=(15, 15))
    tree = (tree + tree.T).tocsr()
    branches = tree_branches(tree, np.full(15, 2.5))
    assert len(branches) == 2
    first = list(branches[0])
    # the longest path: from the stem's tip (4 + 4 mm) or the bar's ends (9 mm); the bar wins
    assert sorted(first) == list(range(10)) or len(first) == 10
    second = list(branches[1])
    assert second[0] in first and len(second) in (5, 6)


def test_smooth_polyline_keeps_the_ends_and_straight_lines():
    line = np.column_stack([np.arange(8.0), np.zeros(8), np.zeros(8)])
    np.testing.assert_allclose(smooth_polyline(line), line)
    zigzag = line + np.column_stack([np.zeros(8), 0.2 * (-1.0) ** np.arange(8), np.zeros(8)])
    smoothed = smooth_polyline(zigzag)
    np.testing.assert_allclose(smoothed[[0, -1]], zigzag[[0, -1]])
    assert np.abs(smoothed[2:-2, 1]).max() < 0.05


def test_hole_regions_need_a_cusp_above_the_limit():
    """On a strip of vertices: two hot runs (above the extent), only one holds a value above the limit."""
    surface = Surface(*strip_mesh(12))
    cusp = np.zeros(surface.n_vertices)
    top = np.arange(12)  # the strip's upper row; the lower row is 12..23
    cusp[top[1:4]] = [1.06, 1.2, 1.07]
    cusp[top[7:10]] = 1.08
    holes = hole_regions(surface, cusp, np.ones(surface.n_vertices, dtype=bool), 1.1, 1.05)
    assert len(holes) == 1 and sorted(holes[0]) == [1, 2, 3]


def strip_mesh(count):
    x = np.arange(count, dtype=float)
    vertices = np.vstack([np.column_stack([x, np.ones(count), np.zeros(count)]),
                          np.column_stack([x, np.zeros(count), np.zeros(count)])])
    faces = []
    for i in range(count - 1):
        faces += [(count + i, count + i + 1, i + 1), (count + i, i + 1, i)]
    return vertices, np.asarray(faces)
