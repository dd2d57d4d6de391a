"""Slow reproductions of the relaxation (thesis Sec. 5.8.3 on the small hood) and a part beyond reach."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from spraytaichi.paths.tool_path import raster_tool_path
from spraytaichi.robot.kinematics import irb4600
from spraytaichi.robot.placement_evaluation import PlacementProblem
from spraytaichi.robot.reduction import max_reach
from spraytaichi.robot.relaxation import RelaxationSettings, solve_relaxation
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


@pytest.mark.slow
def test_relaxation_of_the_small_hood_reproduces_section_5_8_3():
    """3,714 tool poses, 371 control points, 1,238 / 371 quadrature points, the thesis's weights, 225
    constant configurations, then L-BFGS-B for the thesis's 138 evaluations, and the mean workpiece pose
    solves the rigid placement problem (pybullet-confirmed). The stage times (bar: 90 s each) are
    reported in the README, not asserted: the machine is shared."""
    shape = make_shape("hood_small", edge_mm=25)
    surface = Surface(shape.vertices, shape.faces)
    path = raster_tool_path(surface.vertices, n_poses=3714, standoff_mm=200, pitch_mm=50, speed_mm_s=500)
    robot = irb4600()
    placement = PlacementProblem(path.poses, path.times, surface, tool=robot.tool)
    outcome = solve_relaxation(robot, placement, RelaxationSettings(max_evaluations=138), say=lambda text: None)
    assert len(outcome.problem.index) == 1238 and len(outcome.problem.collision_index) == 371
    assert len(outcome.initialisation.objective) == 225
    assert outcome.optimisation.evaluations <= 139
    history = outcome.problem.history
    start = next(row for row in history if row["stage"] == "optimisation")
    end = history[-1]
    assert end["objective"] < 0.01 * start["objective"]  # the workpiece motion is relaxed away ...
    assert end["workpiece_translation"] < 0.01 * start["workpiece_translation"]
    assert end["acceleration"] > start["acceleration"]  # ... at the cost of acceleration, as in Fig. 5.11
    assert outcome.rigid.feasible and outcome.collision_free and outcome.within_limits
    assert outcome.deviation["deviation_max_mm"] < 1e-6  # the rigid IK path follows the tool path exactly
    assert outcome.relaxed_deviation["deviation_rms_mm"] < 20.0


@pytest.mark.slow
def test_relaxation_returns_a_collision_free_path_for_a_part_beyond_reach():
    """A 6 m plate: two of its tool poses are farther apart than twice the robot's reach, so no placement
    reaches the whole rigid path. The relaxation and its Sec. 5.9.2 fallback still return a collision-free
    joint path inside the limits, and report how far it leaves the tool path."""
    shape = make_shape("plane", edge_mm=100, size_mm=(6000.0, 600.0))
    surface = Surface(shape.vertices, shape.faces)
    path = raster_tool_path(surface.vertices, n_poses=200, standoff_mm=200, pitch_mm=200, speed_mm_s=500)
    robot = irb4600()
    assert pdist(path.poses[:, :3, 3]).max() > 2 * max_reach(robot.tool)
    placement = PlacementProblem(path.poses, path.times, surface, tool=robot.tool)
    settings = RelaxationSettings(n_control=30, n_quadrature=100, n_collision=100, wrist_counts=(3, 5, 3),
                                  max_evaluations=80, fallback_max_evaluations=120)
    outcome = solve_relaxation(robot, placement, settings, say=lambda text: None)
    assert not outcome.rigid.feasible
    assert outcome.fallback is not None
    assert outcome.collision_free and outcome.within_limits
    assert not robot.limits_violated(outcome.q).any()
    deviation = outcome.deviation
    assert np.isfinite(deviation["deviation_max_mm"]) and deviation["deviation_max_mm"] > 100.0
    assert deviation["deviation_rms_mm"] <= deviation["deviation_max_mm"]


@pytest.mark.slow
def test_relaxation_scene_task_path_following_writes_its_outputs(tmp_path):
    """The scene task in mode path_following at an explicit pose (a 600 mm plate 1.3 m in front of the
    robot, yawed 90 deg): every output and the metric names of the issue."""
    import json

    from scene_helpers import base_scene, run_cli, write_scene

    scene = base_scene(workpiece={"shape": "plane", "size_mm": [600, 400], "edge_mm": 50}, tasks=[{"relaxation": {
        "mode": "path_following", "workpiece_pose": {"xyz_m": [1.3, 0.0, 0.3], "rpy_deg": [0, 0, 90]},
        "tool_path": {"n_poses": 150, "standoff_mm": 200, "pitch_mm": 100, "speed_mm_s": 500},
        "control_points": 20, "quadrature_points": 75, "collision_points": 50, "wrist_grid": [3, 3, 3],
        "max_evaluations": 60, "images": False}}])
    out = tmp_path / "out"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    task = json.loads((out / "report.json").read_text())["tasks"][0]
    assert set(task["metrics"]) == {"rigid_feasible", "collision_free", "within_limits", "deviation_max_mm",
                                    "deviation_rms_mm", "deviation_max_deg", "fitness", "evaluations"}
    assert task["metrics"]["within_limits"] is True
    folder = out / "01_relaxation"
    for name in ("objective_history.csv", "trajectory.csv", "initialisation.csv", "SprayPath.mod",
                 "objective_history.png", "sub_objectives_history.png", "initialisation.png"):
        assert (folder / name).is_file(), name
    rows = (folder / "objective_history.csv").read_text().splitlines()
    assert len(rows) == 1 + task["metrics"]["evaluations"]
    assert "path_translation" in rows[0] and "weighted_collision" in rows[0]


@pytest.mark.slow
def test_combined_relaxation_of_the_small_hood_finds_a_placement_from_the_identity():
    """Sec. 5.9.1 at the thesis's size: the workpiece starts at the base frame's identity (inside the robot's
    base), the pose and the path are optimised together (variable scaling 80 mm and 0.5 rad; its time, bar 90 s, is reported, not asserted);
    (a 3 x 5 x 3 wrist grid and 120 evaluations to keep the test short) the distance to the tool path
    falls by orders of magnitude, and the optimised pose is a feasible rigid
    placement with a collision-free relaxed path inside the limits close to the tool path."""
    from spraytaichi.robot.relaxation import path_deviation

    shape = make_shape("hood_small", edge_mm=25)
    surface = Surface(shape.vertices, shape.faces)
    path = raster_tool_path(surface.vertices, n_poses=3714, standoff_mm=200, pitch_mm=50, speed_mm_s=500)
    robot = irb4600()
    placement = PlacementProblem(path.poses, path.times, surface, tool=robot.tool)
    settings = RelaxationSettings(mode="combined", wrist_counts=(3, 5, 3), max_evaluations=120)
    outcome = solve_relaxation(robot, placement, settings, say=lambda text: None)
    assert np.allclose(outcome.problem.workpiece_pose, np.eye(4))
    history = outcome.problem.history
    start = next(row for row in history if row["stage"] == "optimisation")
    end = history[-1]
    assert end["path_translation"] < 1e-3 * start["path_translation"]
    assert end["objective"] < 1e-3 * start["objective"]
    assert np.linalg.norm(outcome.final_pose[:3, 3]) > 1.0  # the part moved out of the base
    assert outcome.rigid.feasible and outcome.collision_free and outcome.within_limits
    assert outcome.deviation == path_deviation(robot, outcome.q, outcome.final_pose, path.poses)
    assert outcome.deviation["deviation_rms_mm"] < 20.0


@pytest.mark.slow
def test_relaxation_scene_task_coating_lowers_the_coating_error(tmp_path):
    """Mode coating on a 600 x 400 mm plate at an explicit pose: the path-following fit, then the time
    reparametrisation; the metrics coating_before / coating_after, and the rmse falls."""
    import json

    from scene_helpers import run_cli, write_scene

    scene = coating_plate_scene(coating_variables="rate")
    out = tmp_path / "out"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    task = json.loads((out / "report.json").read_text())["tasks"][0]
    metrics = task["metrics"]
    assert {"coating_before", "coating_after"} <= set(metrics)
    before, after = metrics["coating_before"], metrics["coating_after"]
    assert {"rmse_percent", "max_percent"} <= set(before) and {"rmse_percent", "max_percent"} <= set(after)
    assert after["rmse_percent"] < before["rmse_percent"]  # measured 30.2 -> 20.1 %
    coating = task["coating"]
    assert coating["sub_objectives_after"]["coating"] < coating["sub_objectives_before"]["coating"]
    rows = (out / "01_relaxation" / "trajectory.csv").read_text().splitlines()
    assert len(rows) == 1 + 400


@pytest.mark.slow
@pytest.mark.parametrize("pose_free", [False, True])
def test_relaxation_scene_task_coating_path_and_rate_beats_the_rate_alone(tmp_path, pose_free):
    """Sec. 5.9.3 in full on the plate of the test above: after the rate alone, the joint path and the rate
    (and the pose) together with F_coat's pose derivative; the coating (simulated afresh on the final path's
    pairs) must be better than the rate alone's, and the path handed on is the new one."""
    import json

    from scene_helpers import run_cli, write_scene

    scene = coating_plate_scene(coating_path_evaluations=90, coating_pose=pose_free)
    out = tmp_path / "out"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    task = json.loads((out / "report.json").read_text())["tasks"][0]
    coating = task["coating"]
    stage = coating["path_and_rate"]
    assert stage["pose_free"] is pose_free and stage["evaluations"] >= 90
    assert stage["sub_objectives"]["coating"] < 0.5 * stage["sub_objectives_start"]["coating"]
    after, rate_only = task["metrics"]["coating_after"], coating["rate_only"]["after"]
    assert after == stage["after"]
    assert after["rmse_percent"] < rate_only["rmse_percent"] < coating["before"]["rmse_percent"]
    assert task["source"].startswith("coating relaxation")
    assert task["metrics"]["within_limits"]


def coating_plate_scene(**relaxation_keys) -> dict:
    """The 600 x 400 mm plate of the coating-mode tests at an explicit pose, with a small relaxation budget
    and relaxation_keys added to the task."""
    from scene_helpers import base_scene

    task = {"mode": "coating", "workpiece_pose": {"xyz_m": [1.3, 0.0, 0.3], "rpy_deg": [0, 0, 90]},
            "tool_path": {"n_poses": 400, "standoff_mm": 200, "pitch_mm": 50, "speed_mm_s": 500},
            "control_points": 40, "quadrature_points": 200, "collision_points": 100, "wrist_grid": [3, 3, 3],
            "max_evaluations": 80, "coating_max_evaluations": 100, "images": False, "plots": False,
            **relaxation_keys}
    return base_scene(workpiece={"shape": "plane", "size_mm": [600, 400], "edge_mm": 25},
                      target={"kind": "constant", "thickness_mm": 0.015}, tasks=[{"relaxation": task}])
