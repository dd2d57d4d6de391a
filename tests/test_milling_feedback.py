"""The closed-loop interval correction of cusp-adapted milling paths (paths.milling_feedback): the update
rule against its closed form, and over a plane a deliberately wrong interval corrected to h_0 by one
update, measured by the exact ridge heights (the two-ball cusp r - sqrt(r^2 - w^2 / 4))."""

import numpy as np
import pytest

from spraytaichi.errors import PathError
from spraytaichi.paths import milling, milling_feedback
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


def plane(size=40.0, edge=1.0, jitter=0.3):
    mesh = make_shape("plane", edge_mm=edge, size_mm=(size, size), jitter=jitter)
    return Surface(mesh.vertices, mesh.faces, given_normals=mesh.normals, name="plane",
                   boundary_sides=mesh.boundary_sides)


def test_interval_factors_follow_the_square_law():
    h0 = 0.1
    ridge = np.array([0.121, 0.1, 0.105, 0.09, 0.0729, 0.2, 0.01, -np.inf, np.nan])
    factor = milling_feedback.interval_factors(ridge, h0, design=1.0, widen_below=0.8, max_change=0.15,
                                               hole_above=3.0)
    # cusp ~ interval^2: sqrt(h_0 / h) above h_0 and below 0.8 h_0, 1 between, clipped to 1 -+ 0.15
    # (0.0729: sqrt(1 / 0.729) = 1.1712 -> 1.15; 0.2: 0.7071 -> 0.85; 0.01: 3.16 -> 1.15)
    expected = [1 / 1.1, 1.0, np.sqrt(1 / 1.05), 1.0, 1.15, 0.85, 1.15, 1.0, 1.0]
    np.testing.assert_allclose(factor, expected, rtol=1e-12)
    # the design height 1.05 h_0: narrowed towards it from above only
    design = milling_feedback.interval_factors(ridge, h0, design=1.05, widen_below=0.8, max_change=0.15,
                                               hole_above=3.0)
    np.testing.assert_allclose(design, [np.sqrt(1.05 / 1.21), 1.0, 1.0, 1.0, 1.15, 0.85, 1.15, 1.0, 1.0], rtol=1e-12)
    # above hole_above h_0 a ridge is a hole: the interval stays
    holes = milling_feedback.interval_factors(ridge, h0, design=1.0, widen_below=0.8, max_change=0.15,
                                              hole_above=1.3)
    np.testing.assert_allclose(holes, [*expected[:5], 1.0, *expected[6:]], rtol=1e-12)
    with pytest.raises(PathError, match="max_change"):
        milling_feedback.interval_factors(ridge, h0, max_change=1.5)


def test_local_means_average_over_the_disc():
    surface = plane(20.0, 1.0, jitter=0.0)
    values = 2.0 * surface.vertices[:, 0] - surface.vertices[:, 1]  # linear: over a grid the mean over a disc
    mean = milling_feedback.local_means(surface, 2.2, values)       # inside the part is the centre's value
    inside = np.abs(surface.vertices[:, :2]).max(axis=1) < 7.0
    np.testing.assert_allclose(mean[inside], values[inside], atol=1e-9)
    edge = np.abs(surface.vertices[:, 0] - surface.vertices[:, 0].min()) < 1e-9  # a side: the disc is cut
    assert (mean[edge] > values[edge] + 0.5).all()
    constant = milling_feedback.local_means(surface, 2.0, np.full(surface.n_vertices, 0.9))
    np.testing.assert_allclose(constant, 0.9, rtol=1e-12)


def test_a_wrong_interval_over_a_plane_is_corrected_to_h0_in_one_update(taichi_cpu):
    """Eq. 3.5's interval times 1.12 leaves 1.12^2 = 1.25 h_0 between the passes (below the hole limit
    1.3); one update with the design height h_0 narrows it by sqrt(h_0 / h) and the exact maxima between segments come back to the
    two-ball cusp at Eq. 3.3's interval (1.0025 h_0 for r 10, h_0 0.05: w = 2 mm) within 1.5 % (measured
    0.997..1.012); nothing is left above the closing limit, so no closing pass is added."""
    surface = plane(30.0)
    r, h0 = 10.0, 0.05
    w = np.sqrt(8 * h0 * r)
    exact = (r - np.sqrt(r * r - w * w / 4)) / h0  # 1.0025
    # no seam or centre passes: with the wrong interval the centre-pass search would find holes everywhere
    options = dict(tool_radius_mm=r, cusp_height_mm=h0, metric="cusp_adapted", seed="boundary_lower",
                   seam_passes=False, centre_passes=False)
    plan, records, scale = milling_feedback.plan_with_feedback(
        surface, iterations=1, design=1.0, initial_scale=np.full(surface.n_vertices, 1.12), **options)
    first, second = records
    assert 1.24 < first["ridge_min_over_h0"] and first["ridge_max_over_h0"] < 1.27  # (1.12 w)^2 / 8 r
    deep = milling.interior_vertices(surface, 2 * w)  # where the ridges were measured on both sides
    np.testing.assert_allclose(scale[deep], 1.12 / np.sqrt(first["ridge_max_over_h0"]), rtol=0.02)
    assert abs(second["ridge_min_over_h0"] - exact) < 0.015 and abs(second["ridge_max_over_h0"] - exact) < 0.015
    assert second["n_closing_passes"] == 0 and plan.n_closing_passes == 0
    # the corrected path is the Eq. 3.5 path's length within 2 %
    plain = milling.plan_milling_path(surface, **options)
    assert abs(plan.path.impact_length / plain.path.impact_length - 1) < 0.02
    # the default design height 1.05 h_0: narrowed to it, not to h_0
    _, records, _ = milling_feedback.plan_with_feedback(
        surface, iterations=1, initial_scale=np.full(surface.n_vertices, 1.12), **options)
    assert abs(records[1]["ridge_min_over_h0"] - 1.05 * exact) < 0.015
    assert abs(records[1]["ridge_max_over_h0"] - 1.05 * exact) < 0.015


def test_feedback_refuses_the_isotropic_metric():
    with pytest.raises(PathError, match="cusp_adapted"):
        milling_feedback.plan_with_feedback(plane(20.0), tool_radius_mm=10, cusp_height_mm=0.1, metric="isotropic")
