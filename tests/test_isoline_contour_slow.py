"""The scene scenes/isoline_contour_lobed_plate.yaml against issue 13's bar: on the thesis-size plate
(16,641 vertices, 32,768 faces) CMA-ES on Eq. 4.9 with 2,000 evaluations takes the three peaks of the
boundary distance to one (the time, bar 60 s, thesis 12 minutes on one core, is reported in the README, not
asserted: the machine is shared)."""

import json

import pytest
import yaml
from scene_helpers import REPO, run_cli


@pytest.mark.slow
def test_lobed_plate_scene_three_peaks_to_one(tmp_path, taichi_cpu):
    scene = yaml.safe_load((REPO / "scenes" / "isoline_contour_lobed_plate.yaml").read_text())
    scene["tasks"] = scene["tasks"][:1]  # the optimisation; the spray path after it is not part of the bar
    scene["output"] = {"images": []}
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(scene))
    out = tmp_path / "result"
    assert run_cli(["run", path, "--out", out, "--quiet"]) == 0
    task = json.loads((out / "report.json").read_text())["tasks"][0]
    metrics = task["metrics"]
    assert task["search"]["nodes"] >= 3
    assert (metrics["peaks_start"], metrics["peaks_chosen"]) == (3, 1)
    assert metrics["evaluations"] == 2000
    assert metrics["combined_chosen"] < 0.1 * metrics["combined_start"]
