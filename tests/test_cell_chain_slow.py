"""Issue 15 part 1 end to end: scenes/cell_cad_panel.yaml (a CAD-style mesh file, a bent gun) reduced to
fit a slow test: cover -> velocity spray path -> placement on that gun path -> joint speed limits ->
RAPID spray program -> executed coating, in one run; the program parsed back against trajectory.csv."""

import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_cell_chain import parse_program

REPO = Path(__file__).resolve().parents[1]


def reduced_scene(tmp_path):
    """The cell scene with a coarser cover (16 mm) and isolines (12 mm), 8,000 poses, one gun roll, small budgets,
    no images; the mesh and tool files of scenes/data."""
    scene = yaml.safe_load((REPO / "scenes" / "cell_cad_panel.yaml").read_text())
    scene["workpiece"]["mesh"] = str(REPO / "scenes" / "data" / "cad_panel.obj")
    cover, spray, placement = (task[kind] for task, kind in zip(scene["tasks"], ("cover", "spray_path", "placement")))
    cover["spacing_mm"] = 16
    spray["spacing_mm"] = 12
    placement["tool"] = str(REPO / "scenes" / "data" / "bent_gun.txt")
    placement["tool_path"].update({"n_poses": 8000, "roll_deg": [180]})
    placement.update({"grid": [8, 8, 6], "plots": False, "images": False})
    placement["budgets"].update({"lhs_samples": 40, "cma_max_evaluations": 40, "cma_first_round": 20})
    scene["output"] = {"images": [], "csv": True}
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(scene))
    return path


@pytest.mark.slow
def test_cell_chain_program_sprays_what_the_path_plans(tmp_path, taichi_cpu):
    """Bars: joint speeds within their limits after the time law; the executed coating within 0.1
    percentage points of the planned rmse, whole part and interior, and inside the boundary band
    nowhere more than 0.5 % of the mean off the planned coating (measured 2026-12-18: rmse 4.112 against
    4.106 %, interior 0.980 against 0.983 %, interior difference at most 0.25 %; at the rim, where the
    planned error reaches 73 %, up to 1.3 %). The executed path differs from the planned one only by
    the pose spacing (2.9 mm here; the difference grows about with its square: at 3,714 poses on the
    full scene, 9.7 mm apart, it was 4.3 %), the joint-linear moves between poses and the 4 ms
    controller slices. The spray time is as planned plus what the time law added; the program's
    targets, times and switch points are those of the trajectory."""
    from spraytaichi.robot.kinematics import irb4600
    from spraytaichi.runner import run_scene

    report = run_scene(reduced_scene(tmp_path), tmp_path / "out", quiet=True)
    task = report["tasks"][2]
    assert task["result"] == "feasible"
    metrics = task["metrics"]
    assert metrics["joint_speed_ratio_max"] <= 1.0 + 1e-9
    planned, executed = metrics["planned"], metrics["executed"]
    assert planned["rmse_percent"] == pytest.approx(report["tasks"][1]["metrics"]["rmse_percent"], rel=1e-9)
    assert abs(executed["rmse_percent"] - planned["rmse_percent"]) <= 0.1
    assert abs(executed["interior"]["rmse_percent"] - planned["interior"]["rmse_percent"]) <= 0.1
    assert metrics["executed_minus_planned_interior_max_percent"] <= 0.5
    execution = task["execution"]
    # the planned simulation times its 1 mm pieces by the interpolated speed, the time stamps by the mean
    # inverse speed of each move (SprayPath.move_times): the two differ at second order, ~6e-5 relative
    slack = 1e-4 * execution["planned_spray_time_s"]
    assert execution["planned_spray_time_s"] - slack <= execution["spray_time_s"]
    assert execution["spray_time_s"] <= execution["planned_spray_time_s"] + metrics["time_stretch_s"] + slack

    # the program parsed back: targets = the trajectory's TCP in the work object, times, switch points
    folder = tmp_path / "out"
    text = (folder / metrics["program_file"]).read_text()
    assert "! scene cell_cad_panel" in text and "\\DOp:=doSpray" in text
    position, quaternion, conf, segment, switch = parse_program(text)
    trajectory = np.genfromtxt(folder / "03_placement" / "trajectory.csv", delimiter=",", names=True)
    q = np.column_stack([trajectory[f"q{i}_rad"] for i in range(1, 7)])
    pose = np.array(task["best"]["workpiece_pose"])
    tcp = np.linalg.inv(pose) @ irb4600(tool=REPO / "scenes" / "data" / "bent_gun.txt").tcp_fk(q)
    np.testing.assert_allclose(position, 1e3 * tcp[:, :3, 3], atol=2e-3)
    np.testing.assert_allclose(np.cumsum(segment), trajectory["time_s"] - trajectory["time_s"][0], atol=1e-5 * len(q))
    assert abs(np.cumsum(segment)[-1] - (trajectory["time_s"][-1] - trajectory["time_s"][0])) < 1e-3
    # one switch on and one off per impact run of the tool path (its switch points are poses)
    on, off = np.flatnonzero(switch == 1), np.flatnonzero(switch == -1)
    assert len(on) == len(off) >= 10 and np.all(on < off) and np.all(off[:-1] < on[1:])
    # the tool path's switch points (both ends included) are where these lie
    assert task["tool_path"]["switch_points"] - 2 <= len(on) + len(off) <= task["tool_path"]["switch_points"]
    header = re.search(r"executed coating .*?rmse ([\d.]+) %", text)
    assert float(header.group(1)) == pytest.approx(executed["rmse_percent"], abs=1e-3)
