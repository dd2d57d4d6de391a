"""The milling scene task end to end through the command line, its schema and its bad input."""

import json
import re

import numpy as np
import pytest
from scene_helpers import assert_failed_cleanly, base_scene, run_cli, write_scene

from spraytaichi.errors import SceneError
from spraytaichi.paths.milling import SAMPLES_PER_INTERVAL
from spraytaichi.scene import parse_scene

MILLING = {"tool_radius_mm": 10, "cusp_height_mm": 0.2, "pattern": "direction_parallel", "seed_curve": "boundary_lower",
           "metric": "isotropic", "spacing_mm": 4.0}


def test_milling_task_over_a_plane_leaves_the_exact_cusp(tmp_path, taichi_cpu):
    scene = base_scene(workpiece={"shape": "plane", "size_mm": [40, 40], "edge_mm": 1.0, "jitter": 0.3},
                       tasks=[{"milling": MILLING}])
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    task = json.loads((out / "report.json").read_text())["tasks"][0]
    metrics = task["metrics"]
    r, w = 10.0, 4.0
    exact = r - np.sqrt(r * r - w * w / 4)  # two balls w apart over a plane
    assert metrics["cusp_max_mm"] == pytest.approx(exact, rel=0.02)  # + the feed marks of 0.5 mm samples
    # the maxima between segments are found on the finer face samples
    assert metrics["ridge_min_mm"] > 0.93 * exact and metrics["ridge_max_mm"] < 1.02 * exact
    assert metrics["band_mm"] == pytest.approx(w)
    # 40 mm / 4 mm: 10 lines of 40 mm
    assert metrics["n_segments"] == 10
    assert metrics["path_length_mm"] == pytest.approx(10 * 40, rel=0.01)
    table = np.genfromtxt(out / "01_milling" / "path.csv", delimiter=",", names=True)
    np.testing.assert_allclose(table["interval_mm"], w, rtol=1e-6)
    cusp = np.genfromtxt(out / "01_milling" / "cusp.csv", delimiter=",", names=True)
    inside = cusp["interior"] == 1
    assert np.isfinite(cusp["ridge_max_mm"][inside]).all() and np.isnan(cusp["ridge_max_mm"][~inside]).all()


def test_milling_task_with_the_exact_statistic_reads_the_closed_form_ridge(tmp_path, taichi_cpu):
    """exact_statistic: true gives the maxima between segments as the two-ball closed form over a plane (the
    default face samples read them up to a few % low), and the report says which statistic it used."""
    scene = base_scene(workpiece={"shape": "plane", "size_mm": [40, 40], "edge_mm": 1.0, "jitter": 0.3},
                       tasks=[{"milling": {**MILLING, "exact_statistic": True}}])
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    task = json.loads((out / "report.json").read_text())["tasks"][0]
    r, w = 10.0, 4.0
    exact = r - np.sqrt(r * r - w * w / 4)
    assert task["metrics"]["ridge_min_mm"] == pytest.approx(exact, rel=0.005)
    assert task["metrics"]["ridge_max_mm"] == pytest.approx(exact, rel=0.005)
    assert task["metrics"]["n_ridge_apexes"] > 0
    assert task["path"]["ridge_statistic"] == "exact"


@pytest.mark.parametrize("change, pattern", [
    ({"cusp_mm": 0.1}, r"tasks\.0\.milling\.cusp_mm: unknown key; allowed keys here: .*cusp_height_mm"),
    ({"metric": "cusp_adapted"}, r"spacing_mm applies to metric 'isotropic' only"),
    ({"pattern": "zigzag"}, r"tasks\.0\.milling\.pattern: Input should be 'direction_parallel' or 'contour_parallel'"),
    ({"cusp_height_mm": -0.1}, r"tasks\.0\.milling\.cusp_height_mm: Input should be greater than 0"),
    ({"cusp_iterations": 2}, r"cusp_iterations \(2\) applies to metric 'cusp_adapted' only"),
    ({"metric": "cusp_adapted", "spacing_mm": None, "cusp_iterations": -1},
     r"tasks\.0\.milling\.cusp_iterations: Input should be greater than or equal to 0"),
])
def test_milling_schema_errors(change, pattern):
    task = {**MILLING, **change}
    with pytest.raises(SceneError) as caught:
        parse_scene(base_scene(tasks=[{"milling": task}]))
    message = str(caught.value)
    assert len(message.splitlines()) == 2, message  # the source line and one problem
    assert re.search(pattern, message), message


def test_milling_a_part_more_concave_than_the_tool_fails_cleanly(tmp_path, capsys, taichi_cpu):
    scene = base_scene(workpiece={"shape": "interior_cylinder", "size_mm": [60, 60], "radius_mm": 20, "edge_mm": 4},
                       tasks=[{"milling": {**MILLING, "tool_radius_mm": 25, "spacing_mm": None}}])
    del scene["tasks"][0]["milling"]["spacing_mm"]
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out]) == 2
    assert_failed_cleanly(tmp_path, out, capsys, r"tasks\.0\.milling: the surface is more concave than the tool of "
                                                 r"radius 25 mm at \d+ vertices")


def test_maxima_between_segments_on_long_cad_triangles(tmp_path, taichi_cpu):
    # A CAD-style mesh file (issue 12): a 40 mm plate of strips 2 mm wide and 22 / 18 mm long across the
    # passes, the middle row of vertices under a pass. The cusp statistics sampled each face 4 times finer
    # than its edges, 4.5-5.5 mm apart across 4 mm passes, and read the maxima between segments as ~0
    # (a CAD door: "0.00..1.03 h_0"); long faces are now sampled SAMPLES_PER_INTERVAL times finer than the
    # path interval.
    xs = np.linspace(-20.0, 20.0, 21)
    ys = np.array([-20.0, 2.0, 20.0])  # passes at y = -18 + 4 k: the middle row lies under one
    vertices = np.array([[x, y, 0.0] for y in ys for x in xs])
    n = len(xs)
    faces = []
    for row in range(len(ys) - 1):
        for col in range(n - 1):
            a, b, c, d = row * n + col, row * n + col + 1, (row + 1) * n + col + 1, (row + 1) * n + col
            faces += [[a, b, c], [a, c, d]]
    lines = [f"v {x} {y} {z}" for x, y, z in vertices] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    (tmp_path / "strips.obj").write_text("\n".join(lines) + "\n")
    milling = dict(MILLING, seed_curve={"polyline": [[-20.0, -20.0, 0.0], [20.0, -20.0, 0.0]]})
    scene = base_scene(workpiece={"mesh": "strips.obj", "units": "mm"}, tasks=[{"milling": milling}])
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    metrics = json.loads((out / "report.json").read_text())["tasks"][0]["metrics"]
    r, w = 10.0, 4.0
    exact = r - np.sqrt(r * r - w * w / 4)  # two balls w apart over a plane
    # samples at most w / S apart (S = SAMPLES_PER_INTERVAL) come within w / 2S of the ridge, where the ball
    # w / 2 - w / 2S from the pass leaves (1 - 1 / S)^2 of the cusp (h ~ d^2 / 2r; old sampling: 0 here)
    bound = (1.0 - 1.0 / SAMPLES_PER_INTERVAL) ** 2
    assert metrics["ridge_min_mm"] > bound * exact and metrics["ridge_max_mm"] < 1.02 * exact, metrics


def test_milling_task_corrects_a_cusp_adapted_path_in_closed_loop(tmp_path, taichi_cpu):
    """cusp_iterations: one record per measured plan. Over a plane Eq. 3.5 already leaves the two-ball
    cusp (1.005 h_0 at w = 2.83 mm, r 10, h_0 0.1), below the design height 1.05 h_0: the factor is 1
    everywhere, so the path is not planned again, the one measurement finds nothing for a closing pass
    and the path is the Eq. 3.5 path (the same length as with cusp_iterations 0)."""
    task = {"tool_radius_mm": 10, "cusp_height_mm": 0.1, "pattern": "direction_parallel",
            "seed_curve": "boundary_lower", "metric": "cusp_adapted", "cusp_iterations": 2, "exact_statistic": True}
    scene = base_scene(workpiece={"shape": "plane", "size_mm": [30, 30], "edge_mm": 1.0, "jitter": 0.3},
                       tasks=[{"milling": task}, {"milling": {**task, "cusp_iterations": 0}}])
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    corrected, plain = json.loads((out / "report.json").read_text())["tasks"]
    records = corrected["path"]["cusp_feedback"]
    assert len(records) == 1 and "cusp_feedback" not in plain["path"]
    w = np.sqrt(8 * 0.1 * 10)
    exact = (10 - np.sqrt(100 - w * w / 4)) / 0.1
    record = records[0]
    assert abs(record["ridge_min_over_h0"] - exact) < 0.01 and abs(record["ridge_max_over_h0"] - exact) < 0.01
    assert record["factor_min"] == record["factor_max"] == 1.0 and record["n_closing_passes"] == 0
    metrics = corrected["metrics"]
    assert metrics["n_closing_passes"] == 0 and abs(metrics["ridge_max_over_h0"] - exact) < 0.01
    assert metrics["path_length_mm"] == plain["metrics"]["path_length_mm"]
