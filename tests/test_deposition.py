"""Deposition model and kernels: closed-form single-gun coating, conservation of volume, kernels vs numpy."""

import math

import numpy as np
import pytest
from helpers import cylinder_patch, grid_plane
from scipy import integrate

from spraytaichi.compute.bvh import TriangleBVH
from spraytaichi.deposition.coating import (
    GunSet,
    coating_heights,
    coating_heights_numpy,
    cone_pairs,
    deposited_volume,
    influence_pairs,
    pair_fluxes,
    sample_points_at_vertices,
    visible_pairs,
)
from spraytaichi.deposition.gun import GunModel
from spraytaichi.errors import GunTableError
from spraytaichi.surface.mesh import Surface


@pytest.fixture(scope="module")
def fine_plane(taichi_cpu):
    vertices, faces = grid_plane(size_mm=200.0, edge_mm=1.0, jitter=0.2, seed=3)
    surface = Surface(vertices, faces)
    return surface, TriangleBVH(surface.vertices, surface.faces), sample_points_at_vertices(surface)


@pytest.mark.parametrize("profile", ["uniform", "gaussian", "beta"])
def test_profile_integrates_to_one_over_the_cone(profile):
    gun = GunModel(profile=profile, beta=3.0)
    solid, _ = integrate.quad(lambda t: gun.profile_density(t) * 2 * math.pi * math.sin(t), 0, gun.opening_angle)
    assert solid == pytest.approx(1.0, rel=1e-10)


@pytest.mark.parametrize("profile", ["uniform", "gaussian", "beta"])
@pytest.mark.parametrize("sticking", ["constant", "cos_power"])
def test_normal_gun_deposits_flow_times_time(fine_plane, profile, sticking):
    """A gun normal to a large plane deposits V_T * t * zeta (for cos^k sticking, V_T t int Theta zeta dOmega)."""
    surface, bvh, samples = fine_plane
    gun = GunModel(profile=profile, sticking=sticking, sticking_fraction=0.8, sticking_exponent=2.0, beta=2.5)
    guns = GunSet([[3.3, -2.1, 100.0]], [[0.0, 0.0, -1.0]], [2.0])
    pairs = influence_pairs(bvh, gun, guns, samples)
    volume = deposited_volume(coating_heights(gun, guns, samples, pairs), samples)
    expected = gun.flow * 2.0 * integrate.quad(
        lambda t: gun.profile_density(t) * gun.sticking_factor(math.cos(t)) * 2 * math.pi * math.sin(t), 0, gun.opening_angle)[0]
    if sticking == "constant":
        assert expected == pytest.approx(gun.flow * 2.0 * 0.8, rel=1e-9)
    assert volume == pytest.approx(expected, rel=0.005)


def test_single_gun_height_matches_closed_form(fine_plane):
    """Uniform cone normal to a plane at distance d: h = V_T t Theta0 cos^3(theta) / d^2 inside the cone."""
    surface, bvh, samples = fine_plane
    gun = GunModel(profile="uniform")
    d, t = 100.0, 1.5
    guns = GunSet([[0.0, 0.0, d]], [[0.0, 0.0, -1.0]], [t])
    heights = coating_heights(gun, guns, samples, influence_pairs(bvh, gun, guns, samples))
    rho = np.linalg.norm(surface.vertices[:, :2], axis=1)
    theta = np.arctan(rho / d)
    inside = theta < gun.opening_angle - 1e-3
    outside = theta > gun.opening_angle + 1e-3
    theta0 = 1.0 / (2 * math.pi * (1 - math.cos(gun.opening_angle)))
    expected = gun.flow * t * theta0 * np.cos(theta) ** 3 / d**2
    np.testing.assert_allclose(heights[inside], expected[inside], rtol=1e-6)
    assert np.all(heights[outside] == 0.0)


def test_tilted_gun_on_cylinder_kernel_matches_numpy(taichi_cpu):
    vertices, faces, normals = cylinder_patch()
    surface = Surface(vertices, faces, given_normals=normals)
    bvh = TriangleBVH(surface.vertices, surface.faces)
    samples = sample_points_at_vertices(surface)
    rng = np.random.default_rng(0)
    base = surface.vertices[rng.choice(surface.n_vertices, 40, replace=False)]
    directions = -surface.vertex_normals[rng.choice(surface.n_vertices, 40)]
    guns = GunSet(base - 80.0 * directions, directions, rng.uniform(0.1, 1.0, 40))
    for gun in (GunModel(profile="gaussian", sticking="cos_power", sticking_exponent=1.5), GunModel(profile="beta", beta=3)):
        pairs = influence_pairs(bvh, gun, guns, samples)
        taichi = coating_heights(gun, guns, samples, pairs)
        reference = coating_heights_numpy(gun, guns, samples, pairs)
        # the kernel tabulates Theta over cos(theta): relative 1e-6 where the profile is not near zero
        np.testing.assert_allclose(taichi, reference, rtol=1e-6, atol=1e-7 * reference.max())
        fluxes = pair_fluxes(gun, guns, samples, pairs)
        pair_sample = pairs.sample
        exact = gun.flux(guns.positions[pairs.gun], guns.directions[pairs.gun], samples.positions[pair_sample],
                         samples.normals[pair_sample])
        np.testing.assert_allclose(fluxes, exact, rtol=1e-6, atol=1e-7 * exact.max())


def test_pair_list_matches_dense_numpy_cone_test(fine_plane):
    surface, bvh, samples = fine_plane
    gun = GunModel()
    rng = np.random.default_rng(5)
    guns = GunSet(np.column_stack([rng.uniform(-60, 60, (30, 2)), rng.uniform(50, 120, 30)]),
                  np.column_stack([rng.normal(0, 0.2, (30, 2)), -np.ones(30)]), np.ones(30))
    pairs = influence_pairs(bvh, gun, guns, samples)
    ray = samples.positions[:, None, :] - guns.positions[None, :, :]
    r = np.linalg.norm(ray, axis=2)
    in_cone = (np.einsum("sgk,gk->sg", ray, guns.directions) >= math.cos(gun.opening_angle) * r)
    assert len(pairs) == in_cone.sum()
    assert np.array_equal(np.diff(pairs.sample_ptr), in_cone.sum(axis=1))


@pytest.mark.parametrize("opening_deg", [18.33, 60.0, 100.0])
def test_cell_prefilter_keeps_every_cone_pair_on_a_closed_part(taichi_cpu, opening_deg):
    # the grid-cell pre-filter of cone_pairs must give exactly the pairs of the test of every gun against
    # every sample, also for guns among the samples (inside a cell's ball), guns far away, cones wider than
    # a half-space, and samples on every side of a closed part
    from spraytaichi.compute import deposition_kernels as kernels
    from spraytaichi.surface.shapes import whole_sphere_mesh

    vertices, faces = whole_sphere_mesh(3000, 80.0, 0.3, 2)
    normals = Surface(vertices, faces).vertex_normals
    rng = np.random.default_rng(7)
    positions = np.concatenate([rng.normal(0.0, 60.0, (120, 3)), rng.normal(0.0, 400.0, (80, 3))])
    directions = rng.normal(0.0, 1.0, (200, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    cos_gamma = math.cos(math.radians(opening_deg))
    sample_ptr, pair_gun = kernels.cone_pairs(positions, directions, vertices, normals, cos_gamma)
    ray = vertices[:, None, :] - positions[None, :, :]
    inside = ((np.einsum("sgk,gk->sg", ray, directions) >= cos_gamma * np.linalg.norm(ray, axis=2))
              & (np.einsum("sgk,sk->sg", ray, normals) < 0.0))
    expected_sample, expected_gun = np.nonzero(inside)
    assert np.array_equal(np.diff(sample_ptr), inside.sum(axis=1))
    assert np.array_equal(pair_gun, expected_gun.astype(np.int32))
    assert len(expected_sample) > 1000


def test_occluder_blocks_deposition(taichi_cpu):
    """A plate between gun and plane casts a shadow: blocked samples get nothing, others as without it."""
    vertices, faces = grid_plane(size_mm=200.0, edge_mm=2.0)
    shield_v, shield_f = grid_plane(size_mm=20.0, edge_mm=5.0)
    shield_v = shield_v + [0.0, 0.0, 50.0]
    all_v = np.vstack([vertices, shield_v])
    all_f = np.vstack([faces, shield_f + len(vertices)])
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        surface = Surface(all_v, all_f)
    bvh = TriangleBVH(surface.vertices, surface.faces)
    samples = sample_points_at_vertices(surface)
    gun = GunModel(profile="uniform")
    guns = GunSet([[0.0, 0.0, 100.0]], [[0.0, 0.0, -1.0]], [1.0])
    with_vis = coating_heights(gun, guns, samples, influence_pairs(bvh, gun, guns, samples))
    without = coating_heights(gun, guns, samples, influence_pairs(bvh, gun, guns, samples, visibility=False))
    plane = np.arange(len(vertices))
    # the shadow of the 20 mm plate at half the distance is a 40 mm square on the plane
    shadow = (np.abs(vertices[:, 0]) < 19.0) & (np.abs(vertices[:, 1]) < 19.0)
    lit = (np.abs(vertices[:, 0]) > 21.0) | (np.abs(vertices[:, 1]) > 21.0)
    assert np.all(with_vis[plane][shadow] == 0.0)
    assert np.all(without[plane][shadow] > 0.0)
    np.testing.assert_array_equal(with_vis[plane][lit], without[plane][lit])


def test_gun_set_rejects_bad_input():
    with pytest.raises(GunTableError, match="zero length"):
        GunSet([[0, 0, 1]], [[0, 0, 0]], [1.0])
    with pytest.raises(GunTableError, match="non-finite positions"):
        GunSet([[0, np.nan, 1]], [[0, 0, -1]], [1.0])
    with pytest.raises(GunTableError, match="negative spray times"):
        GunSet([[0, 0, 1]], [[0, 0, -1]], [-1.0])


def test_gun_set_keeps_unit_directions_when_asked():
    """normalise_directions=False keeps directions bit for bit (dividing a unit vector by its computed
    length can move it by an ulp); the default scales them to unit length."""
    rng = np.random.default_rng(4)
    directions = rng.normal(size=(200, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    kept = GunSet(np.zeros((200, 3)), directions, np.ones(200), normalise_directions=False)
    np.testing.assert_array_equal(kept.directions, directions)
    scaled = GunSet(np.zeros((2, 3)), [[0.0, 0.0, -2.0], [3.0, 4.0, 0.0]], [1.0, 1.0])
    np.testing.assert_array_equal(scaled.directions, [[0.0, 0.0, -1.0], [0.6, 0.8, 0.0]])


def test_visible_pairs_of_the_cone_pairs_are_the_influence_pairs(taichi_cpu):
    """influence_pairs = cone culling, then the visibility test of those pairs (what plan_cover runs in two
    steps, culling once at the largest distance)."""
    import warnings

    plate_v, plate_f = grid_plane(size_mm=80.0, edge_mm=4.0)
    blocker_v, blocker_f = grid_plane(size_mm=20.0, edge_mm=5.0)
    vertices = np.vstack([plate_v, blocker_v + [0.0, 0.0, 40.0]])
    faces = np.vstack([plate_f, blocker_f + len(plate_v)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # two components
        surface = Surface(vertices, faces)
    samples = sample_points_at_vertices(surface)
    guns = GunSet([[0.0, 0.0, 100.0], [30.0, 0.0, 90.0]], [[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]], [1.0, 1.0])
    gun = GunModel()
    bvh = TriangleBVH(surface.vertices, surface.faces)
    cone = cone_pairs(gun, guns, samples)
    visible = visible_pairs(bvh, cone, guns, samples)
    direct = influence_pairs(bvh, gun, guns, samples)
    np.testing.assert_array_equal(visible.sample_ptr, direct.sample_ptr)
    np.testing.assert_array_equal(visible.gun, direct.gun)
    assert visible.n_cone_pairs == direct.n_cone_pairs == len(cone)
    assert 0 < len(visible) < len(cone)  # the blocker hides part of the plate


def test_gun_model_rejects_bad_parameters():
    with pytest.raises(ValueError, match="opening angle"):
        GunModel(opening_angle=-0.1)
    with pytest.raises(ValueError, match="profile"):
        GunModel(profile="cone")
