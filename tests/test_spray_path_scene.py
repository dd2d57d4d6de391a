"""The spray_path scene task end to end through the command line, and its bad input."""

import json

import numpy as np
import pytest
from scene_helpers import REPO, assert_failed_cleanly, base_scene, run_cli, write_scene

PATH_TASK = {"pattern": "direction_parallel", "seed_curve": "boundary_lower", "spacing_mm": 10, "method": "constant",
             "standoff_mm": 100}


def test_spray_path_task_writes_path_and_meets_the_planned_height(tmp_path, taichi_cpu):
    scene = base_scene(tasks=[{"spray_path": PATH_TASK}])
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    task = report["tasks"][0]
    assert task["kind"] == "spray_path"
    # an endless path 10 mm apart at V_T / (h omega) lays h; away from the rim the coat is within 0.5 %
    assert task["metrics"]["interior"]["rmse_percent"] < 0.5
    assert task["metrics"]["interior"]["band_mm"] == pytest.approx(100 * np.tan(np.radians(18.33)), rel=1e-6)
    # one speed over the part; the rim blend (auto: on) sets the speeds of the pieces beside it
    assert task["path"]["rim_blend"] == "auto: on"
    assert task["path"]["rim_blend_speed_on_part_mm_s"] == pytest.approx([1500.0, 1500.0])
    table = np.genfromtxt(out / "01_spray_path" / "path.csv", delimiter=",", names=True)
    np.testing.assert_allclose(table["speed_mm_s"][table["on_surface"] == 1], 1500.0, rtol=1e-8)  # CSV: 9 digits
    assert len(table) == task["path"]["points"]
    assert np.all(np.diff(table["time_s"]) >= 0)
    # the spray times per point add up to the time the gun spends on impact moves
    assert table["spray_time_s"].sum() == pytest.approx(task["path"]["spray_time_s"], rel=1e-7)  # CSV: 9 digits
    np.testing.assert_allclose(table["gun_z_mm"], 100.0, atol=1e-9)  # along the plate's normal at the stand-off
    np.testing.assert_allclose(table["dir_z"], -1.0)
    impact = table["impact_to_next"][:-1] == 1
    step = np.linalg.norm(np.diff(np.column_stack([table["surface_x_mm"], table["surface_y_mm"]]), axis=0), axis=1)
    assert step[impact].sum() == pytest.approx(task["path"]["impact_length_mm"], rel=1e-7)
    coating = np.loadtxt(out / "01_spray_path" / "coating.csv", delimiter=",", skiprows=1)
    assert np.dot(coating[:, 4], coating[:, 6]) == pytest.approx(task["metrics"]["deposited_volume_mm3"], rel=1e-6)


@pytest.mark.parametrize("change, pattern", [
    ({"method": "velocity"}, r"method 'velocity' takes gun poses .* put a 'cover' task before this one"),
    ({"seed_curve": "boundary_top"}, r"no boundary side 'top'; named sides: boundary_left"),
    ({"spacing_mm": 1000}, r"spacing 1000 mm is larger than the part"),
    ({"speed_corrections": 1}, r"key 'speed_corrections' only applies to method 'velocity', not 'constant'"),
    ({"seed_curve": {"polyline": [[0, 0, 50], [10, 0, 50]]}}, r"polyline 0 is 50 mm from the surface"),
])
def test_spray_path_bad_input_fails_cleanly(tmp_path, capsys, taichi_cpu, change, pattern):
    scene = base_scene(tasks=[{"spray_path": {**PATH_TASK, **change}}])
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out]) == 2
    assert_failed_cleanly(tmp_path, out, capsys, pattern)


@pytest.mark.slow
def test_saddle_cover_to_path_by_velocity_adaptation(tmp_path, taichi_cpu):
    """Sec. 3.6.1 on the saddle of Table 2.1: the cover turned into a path by velocity adaptation, next to
    the constant-speed baseline of Fig. 3.14. The thesis reports, for its transfer of the cover to a path
    (by interval adaptation), rmse 0.25 % and max 1.3 % outside a boundary band of one footprint radius."""
    import yaml

    from spraytaichi.runner import run_scene

    scene = yaml.safe_load((REPO / "scenes" / "spray_path_saddle_velocity.yaml").read_text())
    scene["output"] = {"images": [], "csv": False}
    path = tmp_path / "saddle.yaml"
    path.write_text(yaml.safe_dump(scene))
    report = run_scene(path, tmp_path / "out", quiet=True)
    cover, velocity, constant = (task["metrics"] for task in report["tasks"])
    assert cover["rmse_percent"] <= 0.021  # Table 2.1, saddle row
    assert velocity["interior"]["rmse_percent"] <= 0.25 and velocity["interior"]["max_percent"] <= 1.3
    assert constant["interior"]["rmse_percent"] > 10 * velocity["interior"]["rmse_percent"]
    # volume: the path sprays what the cover sprays, to within the edge passes' overspray
    assert velocity["deposited_volume_mm3"] == pytest.approx(cover["deposited_volume_mm3"], rel=0.01)
