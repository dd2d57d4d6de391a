"""Cusp-height milling (thesis Sec. 3.5): Eq. 3.3 against the exact two-ball cusp over a plane and over
convex and concave cylinders, the Eq. 3.5 metric, the tool-fit check, and the milling simulation
kernel against closed forms and its numpy reference."""

import numpy as np
import pytest

from spraytaichi.compute.milling_kernels import material_left, material_left_reference, tool_reach
from spraytaichi.errors import PathError
from spraytaichi.paths import milling
from spraytaichi.paths.patterns import SurfacePath
from spraytaichi.surface.curvature import curvature_tensors
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


def exact_cusp(w, r, R=None, convex=True):
    """The cusp between two balls of radius r whose contact points are w apart (arc length) on a plane
    (R None) or on a cylinder of radius R: ball centres on the circle of radius R + r (convex) or R - r
    (concave) at angles -+ w / (2 R); the cusp tip lies on the bisector where the two spheres meet."""
    if R is None:
        return r - np.sqrt(r * r - w * w / 4)
    half = w / (2 * R)
    rho = R + r if convex else R - r
    root = np.sqrt(r * r - (rho * np.sin(half)) ** 2)
    if convex:
        return rho * np.cos(half) - root - R
    return R - (rho * np.cos(half) + root)


@pytest.mark.parametrize("R, convex", [(None, True), (60.0, True), (60.0, False), (20.0, False)])
def test_eq_3_3_agrees_with_the_exact_cusp_to_its_order(R, convex):
    r = 10.0
    k = 0.0 if R is None else (1 / R if convex else -1 / R)
    errors = []
    for h0 in (0.1, 0.05, 0.025):
        omega = float(milling.cusp_interval(h0, r, k))
        relative = exact_cusp(omega, r, R, convex) / h0 - 1
        # leading-order agreement: the relative error is O(omega^2 / r^2)
        assert abs(relative) < 0.3 * (omega / r) ** 2
        errors.append(relative)
    # second order: halving h_0 halves omega^2 and so the relative error
    assert errors[1] / errors[0] == pytest.approx(0.5, abs=0.05)
    assert errors[2] / errors[1] == pytest.approx(0.5, abs=0.05)


def test_eq_3_3_over_a_plane_in_closed_form():
    assert float(milling.cusp_interval(0.1, 25.0, 0.0)) == pytest.approx(np.sqrt(8 * 0.1 * 25.0))
    # convex surfaces need closer passes, concave ones allow wider
    assert milling.cusp_interval(0.1, 25.0, 0.01) < milling.cusp_interval(0.1, 25.0, 0.0) < milling.cusp_interval(0.1, 25.0, -0.01)
    with pytest.raises(PathError, match="concave"):
        milling.cusp_interval(0.1, 25.0, -0.05)


def shape_surface(name, **params):
    mesh = make_shape(name, **params)
    return Surface(mesh.vertices, mesh.faces, given_normals=mesh.normals, name=name, boundary_sides=mesh.boundary_sides)


def test_cusp_metric_unit_length_is_the_interval():
    surface = shape_surface("cylinder", edge_mm=6.0, radius_mm=100.0)
    curvature = curvature_tensors(surface)
    r, h0 = 12.0, 0.05
    tensors = milling.cusp_adapted_metric(surface, curvature, r, h0)
    centre = int(np.argmin(np.linalg.norm(surface.vertices[:, :2], axis=1)))
    around, axis = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    # metric length of a unit step = 1 / omega_0 of Eq. 3.3 with the curvature in that direction
    assert np.sqrt(around @ tensors[centre] @ around) == pytest.approx(
        1 / float(milling.cusp_interval(h0, r, 1 / 100)), rel=0.01)
    assert np.sqrt(axis @ tensors[centre] @ axis) == pytest.approx(1 / float(milling.cusp_interval(h0, r, 0.0)), rel=0.01)
    assert np.linalg.eigvalsh(tensors).min() > 0
    assert milling.isotropic_spacing(curvature, r, h0) == pytest.approx(float(milling.cusp_interval(h0, r, 1 / 100)),
                                                                         rel=0.01)


def test_a_surface_more_concave_than_the_tool_names_the_region():
    surface = shape_surface("interior_cylinder", edge_mm=6.0, radius_mm=20.0, size_mm=(60.0, 100.0))
    curvature = curvature_tensors(surface)
    with pytest.raises(PathError, match=r"more concave than the tool of radius 25 mm at (\d+) vertices \(x -19\.\d\.\.19"
                                        r"\.\d, y -50\.0\.\.50\.0.*tightest concave radius is (1[89]|2[01])\.\d mm") as caught:
        milling.cusp_adapted_metric(surface, curvature, 25.0, 0.1)
    assert int(str(caught.value).split(" at ")[1].split()[0]) == surface.n_vertices
    milling.check_tool_fits(surface, curvature, 15.0)  # a smaller ball fits


def straight_passes(xs, length=80.0, step=2.0):
    """Parallel passes along y at the given x over the plane z = 0, as a SurfacePath (one segment each)."""
    y = np.arange(-length / 2, length / 2 + 1e-9, step)
    points = np.vstack([np.column_stack([np.full(len(y), x), y, np.zeros(len(y))]) for x in xs])
    segment = np.repeat(np.arange(len(xs)), len(y))
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    return SurfacePath(points=points, face=np.zeros(len(points), dtype=np.int64), bary=np.zeros((len(points), 3)),
                       normals=normals, segment=segment, interval=np.ones(len(points)), iso_value=segment.astype(float))


def test_parallel_passes_over_a_plane_leave_the_exact_cusp():
    r, w = 10.0, 4.0
    path = straight_passes(w * np.arange(-5, 6))
    x = np.linspace(-2 * w, 2 * w, 801)  # across the passes, 0.02 mm apart
    query = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    normals = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    cusp = milling.cusp_at(query, normals, path, r, 0.25, 2.0, 0.0)
    exact = r - np.sqrt(r * r - w * w / 4)
    assert cusp.max() == pytest.approx(exact, abs=2e-3)
    # the profile between two passes is the ball's: r - sqrt(r^2 - s^2) at distance s from the nearer pass
    s = np.abs(x - w * np.round(x / w))
    np.testing.assert_allclose(cusp, r - np.sqrt(r * r - s * s), atol=1e-3)


def test_passes_along_a_cylinder_leave_the_exact_two_ball_cusp():
    r, w = 10.0, 4.0
    for R, convex in ((60.0, True), (40.0, False)):
        angles = (w / R) * np.arange(-4, 5)
        sign = 1.0 if convex else -1.0
        y = np.arange(-30.0, 30.0 + 1e-9, 1.0)
        points, normals, segment = [], [], []
        for k, a in enumerate(angles):
            radial = np.array([np.sin(a), 0.0, np.cos(a)])
            points.append(R * radial + np.outer(y, [0.0, 1.0, 0.0]))
            normals.append(np.tile(sign * radial, (len(y), 1)))
            segment.append(np.full(len(y), k))
        points, normals, segment = np.vstack(points), np.vstack(normals), np.concatenate(segment)
        path = SurfacePath(points=points, face=np.zeros(len(points), dtype=np.int64), bary=np.zeros((len(points), 3)),
                           normals=normals, segment=segment, interval=np.ones(len(points)),
                           iso_value=segment.astype(float))
        phi = np.linspace(-1.5 * w / R, 1.5 * w / R, 601)
        radial = np.column_stack([np.sin(phi), np.zeros_like(phi), np.cos(phi)])
        cusp = milling.cusp_at(R * radial, sign * radial, path, r, 0.5, 2.0, 1 / R if convex else 0.0)
        assert cusp.max() == pytest.approx(exact_cusp(w, r, R, convex), rel=0.01)


def test_kernel_matches_the_numpy_reference_on_a_mesh():
    surface = shape_surface("sphere", edge_mm=4.0, radius_mm=80.0, size_mm=(80.0, 80.0), jitter=0.3)
    r, h0 = 8.0, 0.1
    plan = milling.plan_milling_path(surface, tool_radius_mm=r, cusp_height_mm=h0, metric="isotropic",
                                     seed="boundary_lower")
    contact, normals = milling.path_samples(plan.path, 0.5)
    centres = contact + r * normals
    cap = 1.0
    ours = material_left(surface.vertices, surface.vertex_normals, centres, r, cap, tool_reach(r, cap, 1 / 80))
    reference = material_left_reference(surface.vertices, surface.vertex_normals, centres, r, cap)
    np.testing.assert_allclose(ours, reference, atol=1e-12)
    assert (ours < cap).mean() > 0.95


def test_seam_passes_close_the_holes_at_the_corners_of_square_loops(taichi_cpu):
    """Loops round a square's boundary have corners along its diagonals (the seams: the medial axis of
    the boundary). Between two corners the diagonal is up to w / (1 + cos 45 deg) from the passes
    instead of w / 2, a cusp of about 1.38 h_0 (exactly: the two-ball cusp over a plane at that gap).
    With the seam passes (one along each half diagonal, from the first loop's corner to the last's)
    the maxima between segments keep the regular cusp."""
    surface = shape_surface("plane", edge_mm=1.0, size_mm=(60.0, 60.0), jitter=0.3)
    r, w = 10.0, 3.0  # loops at 1.5, 4.5, ..., 28.5 mm from the boundary: the last one w / 2 from the centre
    h0 = r - np.sqrt(r * r - w * w / 4)  # the spacing meets h_0 exactly over a plane
    reports = {}
    for seams in (False, True):
        plan = milling.plan_milling_path(surface, tool_radius_mm=r, cusp_height_mm=h0, metric="isotropic", spacing_mm=w,
                                         pattern="contour_parallel", seed="boundary", seam_passes=seams,
                                         centre_passes=seams)  # the bare path: neither kind of pass
        cusp = milling.cusp_heights(surface, plan.path, r, 0.25, 1.0, plan.curvature)
        reports[seams] = (plan, milling.cusp_report(surface, plan, cusp, r, h0, 0.25, 1.0)[0])
    gap = w / (1 + np.cos(np.pi / 4))
    hole = (r - np.sqrt(r * r - gap * gap)) / h0  # 1.38
    plan, report = reports[False]
    assert plan.n_seam_passes == 0 and report["ridge_max_over_h0"] > 0.97 * hole
    plan, report = reports[True]
    assert plan.n_seam_passes == 4
    assert plan.seam_length_mm == pytest.approx(4 * np.sqrt(2) * (28.5 - 1.5), rel=0.02)
    assert report["ridge_min_over_h0"] >= 0.7 and report["ridge_max_over_h0"] <= 1.1
    assert plan.path.impact_length == pytest.approx(reports[False][0].path.impact_length + plan.seam_length_mm)


def test_parallel_isolines_get_no_seam_pass():
    """Straight passes over a plane have no corners: the path is left as it is."""
    surface = shape_surface("plane", edge_mm=2.0, size_mm=(40.0, 40.0), jitter=0.3)
    plan = milling.plan_milling_path(surface, tool_radius_mm=10.0, cusp_height_mm=0.1, metric="isotropic",
                                     seed="boundary_lower")
    bare = milling.plan_milling_path(surface, tool_radius_mm=10.0, cusp_height_mm=0.1, metric="isotropic",
                                     seed="boundary_lower", seam_passes=False)
    assert plan.n_seam_passes == 0 and plan.seam_length_mm == 0.0
    np.testing.assert_array_equal(plan.path.points, bare.path.points)


def test_turning_angles_in_closed_form():
    from spraytaichi.paths.milling_seams import turning_angles

    # an L: 90 deg at the corner, straight (0 deg) a window away from it, NaN within a window of the ends
    s = np.linspace(0.0, 10.0, 101)
    points = np.vstack([np.column_stack([s - 10.0, np.zeros_like(s), np.zeros_like(s)])[:-1],
                        np.column_stack([np.zeros_like(s), s, np.zeros_like(s)])])
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    turn = turning_angles(points, normals, np.full(len(points), 1.0))
    assert turn[100] == pytest.approx(90.0)
    assert np.nanmax(np.abs(turn[np.r_[11:89, 112:189]])) < 1e-3
    assert np.isnan(turn[:10]).all() and np.isnan(turn[-10:]).all()
    # a circle of radius R: chords of arc length L either side turn by L / R (rad), round the closed loop
    R, L = 20.0, 1.5
    angle = np.linspace(0.0, 2 * np.pi, 2000, endpoint=False)
    circle = R * np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
    turn = turning_angles(circle, np.tile([0.0, 0.0, 1.0], (2000, 1)), np.full(2000, L), closed=True)
    np.testing.assert_allclose(turn, np.degrees(L / R), rtol=2e-3)
    # the turning is measured in the tangent plane: a line over a cylinder across its axis turns in 3-D only
    cylinder = 30.0 * np.column_stack([np.sin(angle / 4), np.zeros_like(angle), np.cos(angle / 4)])
    radial = cylinder / 30.0
    assert np.nanmax(turning_angles(cylinder, radial, np.full(2000, L))) < 1e-3
