"""Thesis Fig. 2.4-2.6 (cover analysis on flat plates): the quick study reproduces the trends of Sec. 2.8."""

import json

import numpy as np
import pytest

from spraytaichi.cli import main
from spraytaichi.studies.cover_figures import IMAGE_NAMES, linear_fit


def test_linear_fit_is_exact_on_a_line_and_r2_drops_with_noise():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    fit = linear_fit(x, 0.5 * x + 2.0)
    assert fit["slope"] == pytest.approx(0.5) and fit["intercept"] == pytest.approx(2.0) and fit["r2"] == pytest.approx(1.0)
    # y = (0, 1, 0, 1): slope 0.2, intercept 0.2, residuals (-0.2, 0.6, -0.6, 0.2): R^2 = 1 - 0.8 / 1 = 0.2
    assert linear_fit(x, np.array([0.0, 1.0, 0.0, 1.0]))["r2"] == pytest.approx(0.2)


def test_study_output_that_is_a_file_is_an_error(tmp_path, capsys):
    path = tmp_path / "taken"
    path.write_text("x")
    assert main(["study", "cover-figures", "--out", str(path), "--quick"]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory, taichi_cpu):
    out = tmp_path_factory.mktemp("cover_figures")
    assert main(["study", "cover-figures", "--out", str(out), "--quick"]) == 0
    return out, json.loads((out / "cover_figures.json").read_text())


@pytest.mark.slow
def test_quick_study_writes_the_figures(quick_study):
    out, numbers = quick_study
    assert numbers["images"] == list(IMAGE_NAMES)
    for name in IMAGE_NAMES:
        assert (out / name).stat().st_size > 10_000, name


@pytest.mark.slow
def test_fig_2_4a_error_grows_with_smoothness_weights_more_with_c_t(quick_study):
    """Sec. 2.8: the coating error increases with C_t and C_d; C_t has the larger influence."""
    w = quick_study[1]["weights"]
    by_time, by_distance = np.array(w["rmse_vs_time_weight"]), np.array(w["rmse_vs_distance_weight"])
    assert (np.diff(by_time) > 0).all(), by_time
    assert (np.diff(by_distance) > 0).all(), by_distance
    assert by_time[-1] / by_time[0] > by_distance[-1] / by_distance[0], (by_time, by_distance)


@pytest.mark.slow
def test_fig_2_4b_error_falls_with_gun_density_and_barely_depends_on_samples(quick_study):
    """Sec. 2.8: the error decreases with gun density, dramatically once the cones stop overlapping;
    the sample density has only a slight influence."""
    d = quick_study[1]["density"]
    order = np.argsort(d["gun_density_per_100mm2"])
    rmse = np.array(d["rmse_vs_gun_density"])[order]
    assert (np.diff(rmse) < 0).all(), rmse
    assert rmse[0] > 5.0 * rmse[-1], rmse
    vertex = np.array(d["vertex_rmse_vs_sample_density"])
    assert vertex.max() / vertex.min() < 1.25, vertex


@pytest.mark.slow
def test_fig_2_5_work_grows_linearly_with_area(quick_study):
    """Sec. 2.8 / Fig. 2.5: the time-area sweep does the same number of iterations on every plate, with
    guns and samples (hence LM work per iteration) in proportion to the area. The measured times are
    not asserted here: wall and CPU time on a shared machine are noisy, and timed figures belong to the
    kernel speed tests and the README (the study's JSON and plot hold the fitted time lines)."""
    t = quick_study[1]["time_area"]
    assert t["iterations"] == [t["iterations"][0]] * len(t["iterations"])  # same work per area
    area = np.array(t["area_mm2"]) / 1000.0
    for key in ("n_guns", "n_samples"):
        fit = linear_fit(area, np.array(t[key], dtype=float))
        # one gun and one sample per 16 mm^2: 62.5 per 1,000 mm^2, within the re-sampling's rounding
        assert fit["r2"] > 0.99 and fit["slope"] == pytest.approx(62.5, rel=0.15), (key, fit)
    from scipy.stats import linregress

    for key in ("wall_s", "cpu_s"):  # the stored time lines are the least-squares lines of the stored times
        reference = linregress(area, np.array(t[key], dtype=float))
        fit = t[f"fit_{key}"]
        assert fit["slope"] == pytest.approx(reference.slope, rel=1e-6), (key, fit, reference)
        assert fit["intercept"] == pytest.approx(reference.intercept, rel=1e-6, abs=1e-9), (key, fit, reference)
        assert fit["r2"] == pytest.approx(reference.rvalue ** 2, rel=1e-6, abs=1e-9), (key, fit, reference)
        assert min(t[key]) > 0.0


@pytest.mark.slow
def test_fig_2_6_objective_settles_after_five_iterations(quick_study):
    """Sec. 2.8: LM converges in few iterations; after five the objective improves only very slightly."""
    objective = np.array(quick_study[1]["objective"]["objective"])
    assert len(objective) > 5
    assert (np.diff(objective) <= 0).all(), objective
    assert objective[0] / objective[5] > 1000.0, objective
    assert objective[5] - objective[-1] < 0.01 * objective[5], objective
