"""Search-space reduction (thesis Sec. 5.5.1) and the obstacle-aware grid distances behind it."""

import math

import numpy as np
import pytest

from spraytaichi.compute.bvh import TriangleBVH
from spraytaichi.compute.grid_eikonal import blocked_edge_masks, grid_distances, grid_nodes
from spraytaichi.robot.reduction import ball_intersection_mask, ball_mask, grid_around, max_reach, reduce_search_space
from spraytaichi.surface.mesh import Surface

H = 0.1
ORIGIN = np.array([-1.5, -1.5, -1.5])
SHAPE = (31, 31, 31)


def plate_bvh(half_width_m: float, z_m: float = 0.0) -> TriangleBVH:
    """A square plate |x|, |y| <= half_width at height z (mesh in mm)."""
    a = half_width_m * 1000.0
    V = np.array([[-a, -a, 0], [a, -a, 0], [a, a, 0], [-a, a, 0]], float)
    V[:, 2] = z_m * 1000.0
    return TriangleBVH(V, np.array([[0, 1, 2], [0, 2, 3]]))


def around_plate(points: np.ndarray, source: np.ndarray, edge: float) -> np.ndarray:
    """Closed-form shortest path length from a source above the plate centre (0, 0, h) to points below it
    in the plane y = 0: over the nearer plate edge at x = +-edge, z = 0."""
    over = math.hypot(edge, source[2])
    return over + np.hypot(edge - np.abs(points[:, 0]), points[:, 2])


def test_free_space_distances_are_euclidean():
    source = np.array([[0.03, 0.02, 0.51]])
    far_triangle = plate_bvh(0.05, z_m=-1.45)  # a tiny plate that blocks nothing near the source
    d = grid_distances(ORIGIN, H, SHAPE, source, bvh=far_triangle, to_mesh=1000.0)[0]
    exact = np.linalg.norm(grid_nodes(ORIGIN, H, SHAPE) - source[0], axis=-1)
    above = grid_nodes(ORIGIN, H, SHAPE)[..., 2] > -1.3
    assert np.max(np.abs(d - exact)[above]) < 1e-12


def test_blocked_edges_are_the_edges_through_the_plate():
    # plate between the node layers z = 0.0 and z = 0.1 (index 15, 16), |x|, |y| <= 0.65: 13 x 13 nodes inside
    masks = blocked_edge_masks(ORIGIN, H, SHAPE, plate_bvh(0.65, z_m=0.05), to_mesh=1000.0)
    up = (masks & 32) != 0
    down = (masks & 16) != 0
    assert up.sum() == 13 * 13 and np.all(up[:, :, 15][9:22, 9:22])
    assert down.sum() == 13 * 13 and np.all(down[:, :, 16][9:22, 9:22])
    assert np.all((masks & 15) == 0)  # no x or y edge crosses a horizontal plate


def test_shadow_of_a_plate_is_exact_around_the_grid_edge():
    """Behind a plate of half width 0.65 (between node columns 0.6 and 0.7) the path bends at the lit
    nodes x = +-0.7 next to the edge: the result equals the closed form around an edge at 0.7 to
    round-off, and exceeds the true path around the real edge by less than the detour of one cell."""
    source = np.array([0.0, 0.0, 0.5])
    d = grid_distances(ORIGIN, H, SHAPE, source[None], bvh=plate_bvh(0.65), to_mesh=1000.0)[0]
    nodes = grid_nodes(ORIGIN, H, SHAPE)
    below = nodes[:, 15, :10][np.abs(nodes[:, 15, :10, 0]) < 0.65]  # y = 0, z <= -0.6, under the plate
    values = d[:, 15, :10][np.abs(nodes[:, 15, :10, 0]) < 0.65]
    np.testing.assert_allclose(values, around_plate(below, source, 0.7), rtol=1e-12)
    true = around_plate(below, source, 0.65)
    assert np.all(values >= true - 1e-12)
    assert np.max(values / true - 1.0) < 0.05


def test_max_reach_bounds_every_tcp():
    from spraytaichi.robot import irb4600

    robot = irb4600()
    expected = math.hypot(0.175, 0.495) + 0.9 + math.hypot(0.96, 0.175) + 0.135 + 0.25
    assert max_reach(robot.tool) == pytest.approx(expected, abs=1e-12)
    q = np.random.default_rng(1).uniform(robot.lower, robot.upper, (20000, 6))
    reach = np.linalg.norm(robot.tcp_fk(q)[:, :3, 3], axis=1)
    assert reach.max() <= expected
    assert reach.max() > 0.95 * expected  # and the bound is not loose


def test_balls_and_their_intersection():
    nodes = grid_nodes(ORIGIN, H, SHAPE)
    centres = np.array([[-0.2, 0.0, 0.0], [0.2, 0.0, 0.0]])
    inside_one = ball_mask(nodes, centres[0], 0.5)
    both = ball_intersection_mask(nodes, centres, 0.5)
    np.testing.assert_array_equal(both, inside_one & ball_mask(nodes, centres[1], 0.5))
    # the lens of two balls radius 0.5 at distance 0.4: its widest point on x = 0 has radius sqrt(0.21)
    lens = nodes[both]
    assert np.max(np.hypot(lens[:, 1], lens[:, 2])) <= math.sqrt(0.21)


def test_grid_covers_the_points_with_equal_spacing():
    points = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.5]])
    grid = grid_around(points, 0.3, (36, 36, 30))
    nodes = grid.nodes()
    assert nodes.shape == (36, 36, 30, 3)
    assert np.all(nodes[0, 0, 0] <= points.min(axis=0) - 0.3 + 1e-12)
    assert np.all(nodes[-1, -1, -1] >= points.max(axis=0) + 0.3 - 1e-12)
    assert grid.spacing == pytest.approx((2.0 + 0.6) / 35)


def test_obstacle_aware_reduction_is_inside_the_ball_intersection():
    """Around-the-obstacle distances are never shorter than straight ones, so the obstacle-aware set is a
    subset of the ball intersection, and a plate removes the nodes right under it from the set."""
    a = 800.0
    V = np.array([[-a, -a, 0], [a, -a, 0], [a, a, 0], [-a, a, 0]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    tool = np.column_stack([np.linspace(-0.3, 0.3, 50), np.zeros(50), np.full(50, 0.2)])
    reduction = reduce_search_space(tool, Surface(V, F), 1.0, shape=(20, 20, 20), n_centres=10)
    counts = reduction.counts()
    assert np.all(reduction.masks["obstacle_aware"] <= reduction.masks["ball_intersection"])
    assert counts["obstacle_aware"] < counts["ball_intersection"]
    nodes = reduction.grid.nodes()
    under = (np.abs(nodes[..., 0]) < 0.2) & (np.abs(nodes[..., 1]) < 0.2) & (nodes[..., 2] > -0.7) \
        & (nodes[..., 2] < -0.3)
    assert np.any(reduction.masks["ball_intersection"] & under)
    assert not np.any(reduction.masks["obstacle_aware"] & under)
