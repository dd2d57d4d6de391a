"""Issue 15 part 1, the fast parts of the cell chain: the spray path as a tool path, the time law under
the joint speed limits, the executed TCP path, the RAPID spray program (parsed back), the scene keys."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from spraytaichi.errors import SceneError
from spraytaichi.paths.spray_path import SprayPath
from spraytaichi.paths.tool_path import roll_about_spray_axis, spray_tool_path, switch_indices
from spraytaichi.robot.execution import executed_path, gun_on_time
from spraytaichi.robot.kinematics import irb4600
from spraytaichi.robot.placement_chart import base_pose_in_workpiece, workpiece_pose
from spraytaichi.robot.rapid import confdata, configuration_numbers, spray_program_text, switch_values
from spraytaichi.robot.time_law import stretch_time_law, stretched_spans


def two_line_spray(speed=500.0, standoff=100.0):
    """Two 100 mm lines along x at y = 0 and y = 20 (z = 0, normals +z), joined by a non-impact move."""
    x = np.linspace(0.0, 100.0, 11)
    first = np.column_stack([x, np.zeros(11), np.zeros(11)])
    second = np.column_stack([x[::-1], np.full(11, 20.0), np.zeros(11)])
    points = np.vstack([first, second])
    k = len(points)
    impact = np.ones(k - 1, bool)
    impact[10] = False  # the jump between the lines
    normals = np.tile([0.0, 0.0, 1.0], (k, 1))
    return SprayPath(points=points, gun_position=points + standoff * normals, gun_direction=-normals,
                     distance=np.full(k, standoff), speed=np.full(k, speed), impact_move=impact,
                     segment=np.r_[np.zeros(11, int), np.ones(11, int)], interval=np.full(k, 20.0),
                     time_density=np.full(k, 1.0 / (speed * 20.0)))


# ---------------------------------------------------------------- tool path from a spray path

def test_spray_tool_path_keeps_switch_points_times_and_the_gun_convention():
    spray = two_line_spray()
    tp = spray_tool_path(spray, n_poses=50)
    # 220 mm of gun path: the switch points at arc 100 and 120 mm are poses, the gun is on exactly
    # on the two lines
    assert tp.arc_mm[-1] == pytest.approx(220.0)
    for s in (0.0, 100.0, 120.0, 220.0):
        assert np.min(np.abs(tp.arc_mm - s)) < 1e-9
    on_length = np.diff(tp.arc_mm)[tp.impact_move].sum()
    assert on_length == pytest.approx(200.0)
    assert tp.facts["impact_length_mm"] == pytest.approx(200.0)
    # time = surface arc length / speed (the surface and the gun path are parallel here)
    np.testing.assert_allclose(tp.times, tp.arc_mm / 500.0, atol=1e-12)
    # gun 100 mm above the plane, TCP x axis = spray direction (-z), TCP z = world +x (raster convention)
    np.testing.assert_allclose(tp.positions[:, 2], 100.0)
    np.testing.assert_allclose(tp.poses[:, :3, 0], np.tile([0.0, 0.0, -1.0], (len(tp.times), 1)), atol=1e-12)
    np.testing.assert_allclose(tp.poses[:, :3, 2], np.tile([1.0, 0.0, 0.0], (len(tp.times), 1)), atol=1e-12)
    np.testing.assert_allclose(tp.poses[:, :3, 3], tp.positions * 1e-3)
    assert 48 <= len(tp.times) <= 52


def test_roll_about_the_spray_axis_keeps_position_and_spray_direction():
    tp = spray_tool_path(two_line_spray(), n_poses=20)
    rolled = roll_about_spray_axis(tp.poses, math.radians(90.0))
    np.testing.assert_allclose(rolled[:, :3, 0], tp.poses[:, :3, 0], atol=1e-15)
    np.testing.assert_allclose(rolled[:, :3, 3], tp.poses[:, :3, 3])
    # Rx(90 deg): the new z axis is the old -y axis
    np.testing.assert_allclose(rolled[:, :3, 2], -tp.poses[:, :3, 1], atol=1e-15)


def test_switch_indices_are_the_ends_of_the_impact_runs():
    impact = np.array([True, True, False, False, True, False])
    np.testing.assert_array_equal(switch_indices(impact), [0, 2, 4, 5, 6])
    np.testing.assert_array_equal(switch_values(impact), [1, 0, -1, 0, 1, -1, 0])


# ---------------------------------------------------------------- time law

def test_time_law_stretches_only_the_moves_above_a_joint_speed_limit():
    robot = irb4600()
    times = np.arange(5) * 0.1
    q = np.zeros((5, 6))
    q[2:, 0] = 1.0  # joint 1 turns 1 rad on move 1 -> 2 in 0.1 s: 10 rad/s against 175 deg/s
    q[4, 5] = 0.5  # joint 6 turns 0.5 rad in 0.1 s: 5 rad/s, below its 360 deg/s
    law = stretch_time_law(q, times, robot.max_speed)
    needed = 1.0 / math.radians(175.0)
    np.testing.assert_allclose(np.diff(law.times), [0.1, needed, 0.1, 0.1])
    assert law.added_s == pytest.approx(needed - 0.1)
    assert law.ratio_planned.max() == pytest.approx(0.1 * needed / 0.01)
    assert law.ratio.max() == pytest.approx(1.0)
    assert law.ratio[3] == pytest.approx(5.0 / math.radians(360.0))
    spans = stretched_spans(law, arc_mm=np.arange(5) * 10.0)
    assert len(spans) == 1
    assert spans[0]["poses"] == [1, 2] and spans[0]["joint"] == 1
    assert spans[0]["planned_time_s"] == pytest.approx([0.1, 0.2])
    assert spans[0]["arc_mm"] == [10.0, 20.0]
    assert spans[0]["added_s"] == pytest.approx(needed - 0.1)


def test_time_law_keeps_a_feasible_trajectory_as_planned():
    robot = irb4600()
    times = np.linspace(0.0, 2.0, 21)
    q = np.outer(np.linspace(0.0, 1.0, 21), [0.5, 0.4, 0.3, 0.2, 0.1, 0.05])
    law = stretch_time_law(q, times, robot.max_speed)
    np.testing.assert_array_equal(law.times, times)
    assert law.added_s == 0.0 and not stretched_spans(law)


# ---------------------------------------------------------------- executed path

def test_gun_on_time_integrates_the_impact_moves():
    times = np.array([0.0, 1.0, 2.0, 4.0])
    impact = np.array([True, False, True])
    np.testing.assert_allclose(gun_on_time(times, impact, np.array([0.5, 1.0, 1.5, 3.0, 4.0])),
                               [0.5, 1.0, 1.0, 2.0, 3.0])


def test_executed_path_samples_the_joint_trajectory_in_the_workpiece_frame():
    robot = irb4600()
    q0 = np.array([0.1, 0.3, -0.2, 0.05, 1.2, -0.1])
    q = q0 + np.outer(np.linspace(0.0, 1.0, 6), [0.2, 0.1, 0.0, 0.0, -0.1, 0.3])
    times = np.array([0.0, 0.1, 0.2, 0.25, 0.3, 0.41])
    impact = np.array([True, True, False, True, True])
    x = np.array([-1.2, 0.3, -0.4, 0.05, -0.02])
    executed = executed_path(robot, q, times, impact, base_pose_in_workpiece(x), rate_hz=100.0)
    assert len(executed.times) == 41  # 0.41 s in 10 ms slices
    # the gun sprays for the impact moves' time: 0.41 - 0.05 s
    assert executed.on_time.sum() == pytest.approx(0.36)
    # a slice middle at 0.105 s lies on move 1 -> 2: joint-linear there
    k = int(np.argmin(np.abs(executed.times - 0.105)))
    np.testing.assert_allclose(executed.q[k], q[1] + 0.05 * (q[2] - q[1]))
    # TCP back in the workpiece frame (mm), the spray direction is the TCP x axis
    tcp = np.linalg.inv(workpiece_pose(x)) @ robot.tcp_fk(executed.q[k])
    np.testing.assert_allclose(executed.positions[k], 1e3 * tcp[:3, 3], atol=1e-9)
    np.testing.assert_allclose(executed.directions[k], tcp[:3, 0], atol=1e-12)
    guns = executed.guns()
    assert len(guns) == int((executed.on_time > 0).sum()) and guns.total_time == pytest.approx(0.36)


# ---------------------------------------------------------------- RAPID spray program

def test_configuration_numbers_tell_the_eight_ik_branches_apart():
    robot = irb4600()
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(robot.lower * 0.6, robot.upper * 0.6)
        q[4] = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 1.5)
        solutions = robot.ik(robot.fk(q))
        solutions = solutions[np.all(np.isfinite(solutions), axis=1)]
        numbers = configuration_numbers(robot, solutions)
        assert len(set(numbers.tolist())) == len(solutions)  # one branch per configuration number
        assert configuration_numbers(robot, q[None])[0] in numbers


ROBTARGET = re.compile(r"\[\[\[([^\]]+)\],\[([^\]]+)\]\],?|\[\[([^\]]+)\],\[([^\]]+)\],\[([^\]]+)\],\[[^\]]+\]\]")


def parse_program(text):
    """Targets (positions mm, quaternions wxyz, confdata), segment times and switch values of a program."""
    body = re.search(r"CONST robtarget target\{(\d+)\} := \[(.*?)\];", text, re.S)
    n = int(body.group(1))
    entries = re.findall(r"\[\[([-\d.eE,]+)\],\[([-\d.eE,]+)\],\[([-\d,]+)\],\[9E9(?:,9E9){5}\]\]", body.group(2))
    assert len(entries) == n
    position = np.array([[float(v) for v in e[0].split(",")] for e in entries])
    quaternion = np.array([[float(v) for v in e[1].split(",")] for e in entries])
    conf = np.array([[int(v) for v in e[2].split(",")] for e in entries])
    segment = np.array([float(v) for v in re.search(r"CONST num segment_time\{\d+\} := \[([^\]]*)\];", text).group(1).split(",")])
    switch = np.array([int(v) for v in re.search(r"CONST num switch\{\d+\} := \[([^\]]*)\];", text).group(1).split(",")])
    return position, quaternion, conf, segment, switch


def quaternion_matrix(w, x, y, z):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def joints_from_target(robot, uframe, position_mm, quaternion, conf):
    """What the controller does with a robtarget: the IK solution with the target's confdata (cfx picks
    the branch, cf1 / cf4 / cf6 the quadrants of axes 1, 4, 6)."""
    T = np.eye(4)
    T[:3, :3] = quaternion_matrix(*quaternion)
    T[:3, 3] = position_mm * 1e-3
    solutions = robot.tcp_ik(uframe @ T)
    solutions = solutions[np.all(np.isfinite(solutions), axis=1)]
    solution = solutions[configuration_numbers(robot, solutions) == conf[3]][0]
    for joint, quadrant in ((0, conf[0]), (3, conf[1]), (5, conf[2])):
        turns = np.round((quadrant * np.pi / 2 + np.pi / 4 - solution[joint]) / (2 * np.pi))
        solution[joint] += 2 * np.pi * turns
    return solution


def test_spray_program_parses_back_to_the_checked_trajectory():
    robot = irb4600()
    n = 40
    s = np.linspace(0.0, 1.0, n)
    q = np.column_stack([0.2 + 0.3 * s, 0.4 - 0.2 * s, -0.3 + 0.1 * s, 3.5 * s, 0.9 + 0.3 * np.sin(6 * s),
                         -4.0 + 5.0 * s])  # joints 4 and 6 turn past +-180 deg
    times = np.cumsum(np.r_[0.0, np.full(n - 1, 0.02)])
    impact = np.ones(n - 1, bool)
    impact[12:15] = False
    impact[30:] = False
    x = np.array([-1.4, 0.2, -0.6, 0.03, 0.0])
    text = spray_program_text(q, times, impact, robot=robot, workpiece_pose=workpiece_pose(x), scene_name="unit_scene",
                              gun_signal="doSpray")
    assert "! scene unit_scene" in text.splitlines()[1]
    position, quaternion, conf, segment, switch = parse_program(text)
    np.testing.assert_array_equal(conf, confdata(robot, q))
    uframe_text = re.search(r'PERS wobjdata wobjPart := \[FALSE,TRUE,"",\[\[([^\]]+)\],\[([^\]]+)\]\]', text)
    uframe = np.eye(4)
    uframe[:3, 3] = np.array([float(v) for v in uframe_text.group(1).split(",")]) * 1e-3
    uframe[:3, :3] = quaternion_matrix(*[float(v) for v in uframe_text.group(2).split(",")])
    np.testing.assert_allclose(uframe, workpiece_pose(x), atol=1e-6)
    tool_text = re.search(r"PERS tooldata tSprayGun := \[TRUE,\[\[([^\]]+)\],\[([^\]]+)\]\]", text)
    np.testing.assert_allclose([float(v) for v in tool_text.group(1).split(",")], 1e3 * robot.tool[:3, 3])
    for i in range(n):  # every target drives the controller to the checked joint angles
        np.testing.assert_allclose(joints_from_target(robot, uframe, position[i], quaternion[i], conf[i]), q[i],
                                   atol=2e-5)
    np.testing.assert_allclose(segment[1:], np.diff(times), atol=1e-6)
    # the gun goes on at the start, off where the non-impact runs begin, on again after them
    np.testing.assert_array_equal(np.flatnonzero(switch == 1), [0, 15])
    np.testing.assert_array_equal(np.flatnonzero(switch == -1), [12, 30])
    # triggers ride on the moves: TriggJ with the triggdata, declared once through TriggIO on doSpray
    assert "TriggIO gunOn, 0 \\DOp:=doSpray, 1;" in text and "TriggIO gunOff, 0 \\DOp:=doSpray, 0;" in text
    assert re.search(r"TriggJ target\{i\}, vmax \\T:=segment_time\{i\}, gunOn, z1, tSprayGun \\WObj:=wobjPart;", text)
    assert "SetDO doSpray, 1;" in text  # the path starts spraying on the first (fine) target


# ---------------------------------------------------------------- scene keys

def test_placement_tool_path_shorthand_and_its_checks():
    from spraytaichi.scene import PlacementTask

    task = PlacementTask.model_validate({"tool_path": "from_spray_path"})
    assert task.tool_path.source == "from_spray_path" and task.tool_path.roll_deg == [0.0]
    assert task.execution.gun_signal == "doSpray" and task.execution.controller_rate_hz == 250.0
    with pytest.raises(ValueError, match="only apply to source 'raster'"):
        PlacementTask.model_validate({"tool_path": {"source": "from_spray_path", "standoff_mm": 150}})
    with pytest.raises(ValueError, match="gun_signal"):
        PlacementTask.model_validate({"execution": {"gun_signal": "do spray"}})


def test_from_spray_path_needs_an_earlier_spray_path_task(tmp_path):
    from scene_helpers import base_scene, write_scene

    from spraytaichi.runner import run_scene

    scene = base_scene(tasks=[{"placement": {"tool_path": "from_spray_path", "methods": ["lhs"]}}])
    path = write_scene(tmp_path, scene)
    with pytest.raises(SceneError, match="put a 'spray_path' task before this one"):
        run_scene(path, tmp_path / "out", quiet=True)


def test_with_the_straight_gun_a_roll_about_the_spray_axis_is_a_joint_6_turn():
    """The default gun sprays along the joint-6 axis (TCP = flange + 0.25 m along flange x), so turning it
    about its spray axis by gamma changes only q6, by gamma: for that gun the roll search cannot change
    the placement fitness beyond joint 6's limit term, for a bent gun it can (see docs/robot_chain.md)."""
    straight, bent = irb4600(), irb4600(tool=Path(__file__).parents[1] / "scenes" / "data" / "bent_gun.txt")
    q = np.array([0.3, 0.2, -0.4, 0.6, 1.0, -0.5])
    gamma = math.radians(90.0)
    for robot, only_q6 in ((straight, True), (bent, False)):
        rolled = roll_about_spray_axis(robot.tcp_fk(q)[None], gamma)[0]
        solutions = robot.tcp_ik(rolled, q_ref=q)
        gap = np.abs(solutions - q).sum(axis=1)
        nearest = solutions[np.argmin(np.where(np.isfinite(gap), gap, np.inf))]
        if only_q6:
            np.testing.assert_allclose(nearest[:5], q[:5], atol=1e-9)
            assert nearest[5] - q[5] == pytest.approx(gamma)
        else:
            assert np.abs(nearest[:5] - q[:5]).max() > 0.05
