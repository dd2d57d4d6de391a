"""The exact cusp maxima between segments (paths.milling.cusp_report, exact=True): the swept-ball
simulation against its ball-sampled numpy reference, and the maxima between parallel passes over a
plane and along convex and concave cylinders against the two-ball closed forms, whatever the sampling.

The ridge between two passes is a sharp V: samples a quarter interval apart read it up to 44 % low
(exact=False); the exact statistic bisects for the apex where the winning pass changes."""

import dataclasses

import numpy as np
import pytest

from spraytaichi.compute.milling_kernels import material_left_swept, material_left_swept_reference, tool_reach
from spraytaichi.paths import milling
from spraytaichi.paths.patterns import SurfacePath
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
        report, ridge = milling.cusp_report(surface, plan, cusp, r, h, 0.5, 1.0, exact=True, samples_per_interval=samples)
        assert report["ridge_min_over_h0"] > 0.995 and report["ridge_max_over_h0"] < 1.005, (samples, report)
        assert report["n_ridge_apexes"] > 0
    sampled, _ = milling.cusp_report(surface, plan, cusp, r, h, 0.5, 1.0, level=1, exact=False, samples_per_interval=4)
    assert sampled["ridge_min_over_h0"] < 0.9


def passes_along_a_cylinder(R, convex, w, count, half_length):
    """Passes along the axis (y) of the shapes' cylinder of radius R (convex: axis at z = -R, concave:
    the mirror image, axis at z = R), w apart in arc length, as contact points on the exact cylinder
    (face 0, barycentric 0: no lift) every 0.5 mm with the normals away from the material."""
    y = np.arange(-half_length, half_length + 1e-9, 0.5)
    points, normals, segment = [], [], []
    for k, a in enumerate((w / R) * (np.arange(count) - (count - 1) / 2)):
        if convex:
            point, normal = np.array([R * np.sin(a), 0.0, R * (np.cos(a) - 1)]), np.array([np.sin(a), 0.0, np.cos(a)])
        else:
            point, normal = np.array([R * np.sin(a), 0.0, R * (1 - np.cos(a))]), np.array([-np.sin(a), 0.0, np.cos(a)])
        points.append(point + np.outer(y, [0.0, 1.0, 0.0]))
        normals.append(np.tile(normal, (len(y), 1)))
        segment.append(np.full(len(y), k))
    points, normals, segment = np.vstack(points), np.vstack(normals), np.concatenate(segment)
    return SurfacePath(points=points, face=np.zeros(len(points), dtype=np.int64), bary=np.zeros((len(points), 3)),
                       normals=normals, segment=segment, interval=np.full(len(points), w),
                       iso_value=segment.astype(float))


@pytest.mark.parametrize("name, R, convex", [("cylinder", 60.0, True), ("interior_cylinder", 40.0, False)])
def test_exact_maxima_along_cylinders(name, R, convex, taichi_cpu):
    """Passes along the axis of a convex and a concave cylinder, w apart (arc length): the two-ball cusp
    within 0.5 % on a 1 mm mesh at 4 and 16 samples per interval. The samples are lifted from the flat
    faces onto the smooth surface through the vertex normals (milling.chord_lift): on the faces
    themselves, 1 mm chords lie up to e^2 / 8R = 0.003 mm inside the cylinder and the maxima read up to
    2.4 % high. (The passes are put on the exact cylinder here: the isolines of the mesh's distance
    wiggle by their own discretisation, up to 0.8 % in the cusp at 1 mm edges.)"""
    surface = shape_surface(name, edge_mm=1.0, size_mm=(40.0, 40.0), radius_mm=R, jitter=0.3)
    r, w = 10.0, 4.0
    h = two_ball_cusp(w, r, R, convex)
    plan = milling.plan_milling_path(surface, tool_radius_mm=r, cusp_height_mm=h, metric="isotropic", spacing_mm=w,
                                     seed="boundary_left", seam_passes=False, centre_passes=False)
    plan = dataclasses.replace(plan, path=passes_along_a_cylinder(R, convex, w, 10, 20.0))
    cusp = milling.cusp_heights(surface, plan.path, r, 0.5, 1.0, plan.curvature)
    for samples in (4, 16):
        report, _ = milling.cusp_report(surface, plan, cusp, r, h, 0.5, 1.0, exact=True, samples_per_interval=samples)
        assert report["ridge_min_over_h0"] > 0.995 and report["ridge_max_over_h0"] < 1.005, (samples, report)
