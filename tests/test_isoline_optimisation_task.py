"""The isoline_optimisation scene task end to end, its schema, and `seed_curve: from_optimisation`."""

import json
import re

import numpy as np
import pytest
from scene_helpers import base_scene, run_cli, write_scene

from spraytaichi.errors import SceneError
from spraytaichi.scene import parse_scene

SMALL = {"sample_points": 2, "directions": 3, "refinement_directions": 1, "spacing_mm": 10}


@pytest.mark.slow
def test_optimised_seed_feeds_the_following_spray_path(tmp_path, taichi_cpu):
    scene = base_scene(workpiece={"shape": "plane", "size_mm": [100, 50], "edge_mm": 4},
                       tasks=[{"isoline_optimisation": {**SMALL, "weights": {"count": 1, "normal_curvature": 0,
                                                                             "geodesic_curvature": 0}}},
                              {"spray_path": {"seed_curve": "from_optimisation", "spacing_mm": 10,
                                              "edge_passes": 0, "visibility": False}}])
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    tasks = json.loads((out / "report.json").read_text())["tasks"]
    metrics = tasks[0]["metrics"]
    assert metrics["evaluations"] == 2 * (3 + 1)
    front = np.genfromtxt(out / "01_isoline_optimisation" / "front.csv", delimiter=",", names=True)
    assert len(front) == 8
    # the weighted sum with weights (1, 0, 0) is f_# (inf for a pair without a bisector, e.g. p in a
    # corner whose walks all leave the plate), and the chosen row has the least
    np.testing.assert_allclose(front["weighted_sum"], front["f_count"])
    assert np.isfinite(front["f_count"]).sum() >= 4
    assert metrics["chosen"]["f_count"] == np.nanmin(front["f_count"])
    # the spray path runs along the isolines of the chosen seed
    seed = np.genfromtxt(out / "01_isoline_optimisation" / "seed.csv", delimiter=",", names=True)
    assert len(seed) >= 2
    assert tasks[1]["path"]["segments"] >= 1


@pytest.mark.parametrize("task, pattern", [
    ({"isoline_optimisation": {"mode": "contour"}}, r"mode 'contour' .* is not built yet; use mode 'direction'"),
    ({"isoline_optimisation": {"pareto": True, "weights": {"count": 2}}}, r"either weights .* or pareto: true"),
    ({"isoline_optimisation": {"directions": 0}}, r"directions: Input should be greater than or equal to 1"),
    ({"spray_path": {"seed_curve": "from_optimisation"}}, r"'from_optimisation' needs an 'isoline_optimisation' task"),
])
def test_isoline_optimisation_schema_errors(task, pattern):
    with pytest.raises(SceneError) as caught:
        parse_scene(base_scene(tasks=[task]))
    message = str(caught.value)
    assert len(message.splitlines()) == 2, message  # the source line and one problem
    assert re.search(pattern, message), message


def test_defaults_are_the_thesis_grid():
    spec = parse_scene(base_scene(tasks=[{"isoline_optimisation": {}}])).tasks[0].spec
    assert (spec.mode, spec.sample_points, spec.directions, spec.refinement_directions) == ("direction", 33, 20, 20)
    assert spec.weights.as_array().tolist() == [1.0, 1.0, 1.0] and spec.pareto is False
