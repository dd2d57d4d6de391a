"""The exact cusp maxima between segments (paths.milling.cusp_report, exact=True): the swept-ball
simulation against its ball-sampled numpy reference, and the maxima between parallel passes over a
plane and along convex and concave cylinders against the two-ball closed forms, whatever the sampling.

The ridge between two passes is a sharp V: samples a quarter interval apart read it up to 44 % low
(exact=False); the exact statistic bisects for the apex where the winning pass changes."""

import numpy as np
import pytest

from spraytaichi.compute.milling_kernels import material_left_swept, material_left_swept_reference, tool_reach
from spraytaichi.paths import milling
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


def shape_surface(name, **params):
    mesh = make_shape(name, **params)
    return Surface(mesh.vertices, mesh.faces, given_normals=mesh.normals, name=name, boundary_sides=mesh.boundary_sides)


def two_ball_cusp(w, r, R=None, convex=True):
    """The cusp between two balls of radius r whose contact points are w apart (arc length) on a plane
    (R None) or across a cylinder of radius R (ball centres on the circle of radius R +- r at angles
    -+ w / (2 R); the tip lies on the bisector where the two spheres meet)."""
    if R is None:
        return r - np.sqrt(r * r - w * w / 4)
    half = w / (2 * R)
    rho = R + r if convex else R - r
    root = np.sqrt(r * r - (rho * np.sin(half)) ** 2)
    return rho * np.cos(half) - root - R if convex else R - (rho * np.cos(half) + root)


def test_swept_kernel_matches_dense_balls(taichi_cpu):
    # wavy centre polylines over a plane; the swept capsules leave at most what 50 balls per piece leave
    rng = np.random.default_rng(1)
    r, cap = 10.0, 1.0
    starts, ends = [], []
    for x0 in np.arange(-10.0, 11.0, 3.0):
        y = np.arange(-20.0, 20.0, 0.5)
        centres = np.column_stack([x0 + 0.3 * np.sin(y / 3), y, r + 0.1 * np.cos(y / 5)])
        starts.append(centres[:-1])
        ends.append(centres[1:])
    starts, ends = np.vstack(starts), np.vstack(ends)
    points = np.column_stack([rng.uniform(-12, 12, 800), rng.uniform(-15, 15, 800), rng.uniform(-0.05, 0.05, 800)])
    normals = np.tile([0.0, 0.0, 1.0], (800, 1))
    ours, winner = material_left_swept(points, normals, starts, ends, r, cap, tool_reach(r, cap))
    dense = material_left_swept_reference(points, normals, starts, ends, r, cap, steps=50)
    assert (dense >= ours - 1e-12).all()
    np.testing.assert_allclose(ours, dense, atol=2e-6)  # balls 0.01 mm apart: feed marks (0.005)^2 / 2r
    cut = ours < cap
    assert cut.mean() > 0.9 and (winner[cut] >= 0).all() and (winner[~cut] == -1).all()
    # the winner is the piece that leaves that material
    one, _ = material_left_swept(points[cut], normals[cut], starts[winner[cut]], ends[winner[cut]], r, cap,
                                 tool_reach(r, cap))
    np.testing.assert_allclose(one, ours[cut], atol=1e-12)


def test_exact_maxima_over_a_plane_at_any_sampling(taichi_cpu):
    """Parallel passes w apart over a plane: every maximum between segments is r - sqrt(r^2 - w^2 / 4)
    within 0.5 % at 4, 8 or 16 samples per interval; the sampled statistic reads the ridges low at 4."""
    surface = shape_surface("plane", edge_mm=1.0, size_mm=(40.0, 40.0), jitter=0.3)
    r, w = 10.0, 4.0
    h = two_ball_cusp(w, r)
    plan = milling.plan_milling_path(surface, tool_radius_mm=r, cusp_height_mm=h, metric="isotropic", spacing_mm=w,
                                     seed="boundary_lower")
    cusp = milling.cusp_heights(surface, plan.path, r, 0.5, 1.0, plan.curvature)
    for samples in (4, 8, 16):
        report, ridge = milling.cusp_report(surface, plan, cusp, r, h, 0.5, 1.0, samples_per_interval=samples)
        assert report["ridge_min_over_h0"] > 0.995 and report["ridge_max_over_h0"] < 1.005, (samples, report)
        assert report["n_ridge_apexes"] > 0
    sampled, _ = milling.cusp_report(surface, plan, cusp, r, h, 0.5, 1.0, level=1, exact=False, samples_per_interval=4)
    assert sampled["ridge_min_over_h0"] < 0.9


@pytest.mark.parametrize("name, R, convex", [("cylinder", 60.0, True), ("interior_cylinder", 40.0, False)])
def test_exact_maxima_along_cylinders(name, R, convex, taichi_cpu):
    """Passes along the axis of a convex and a concave cylinder, w apart (arc length): the two-ball cusp
    within 0.5 %. The residue is the mesh's: 0.4 mm chords lie up to e^2 / 8R = 0.0005 mm inside the
    cylinder (0.3 % of the cusp); with 1 mm edges the maxima read up to 2 % high."""
    surface = shape_surface(name, edge_mm=0.4, size_mm=(32.0, 32.0), radius_mm=R, jitter=0.3)
    r, w = 10.0, 4.0
    h = two_ball_cusp(w, r, R, convex)
    plan = milling.plan_milling_path(surface, tool_radius_mm=r, cusp_height_mm=h, metric="isotropic", spacing_mm=w,
                                     seed="boundary_left")
    cusp = milling.cusp_heights(surface, plan.path, r, 0.5, 1.0, plan.curvature)
    report, _ = milling.cusp_report(surface, plan, cusp, r, h, 0.5, 1.0)
    assert report["ridge_min_over_h0"] > 0.995 and report["ridge_max_over_h0"] < 1.005, report
