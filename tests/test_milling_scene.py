"""The milling scene task end to end through the command line, its schema and its bad input."""

import json
import re

import numpy as np
import pytest
from scene_helpers import assert_failed_cleanly, base_scene, run_cli, write_scene

from spraytaichi.errors import SceneError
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


@pytest.mark.parametrize("change, pattern", [
    ({"cusp_mm": 0.1}, r"tasks\.0\.milling\.cusp_mm: unknown key; allowed keys here: .*cusp_height_mm"),
    ({"metric": "cusp_adapted"}, r"spacing_mm applies to metric 'isotropic' only"),
    ({"pattern": "zigzag"}, r"tasks\.0\.milling\.pattern: Input should be 'direction_parallel' or 'contour_parallel'"),
    ({"cusp_height_mm": -0.1}, r"tasks\.0\.milling\.cusp_height_mm: Input should be greater than 0"),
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
