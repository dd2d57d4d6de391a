"""IRB 4600 kinematics, joint paths and RAPID export against closed-form answers (no pybullet needed)."""

import re

import numpy as np
import pytest

from spraytaichi.errors import RobotError
from spraytaichi.robot.joint_path import solve_joint_path, van_der_corput_order
from spraytaichi.robot.kinematics import RobotModel, irb4600, spray_tcp_poses
from spraytaichi.robot.rapid import rapid_module_text

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def robot():
    return irb4600()


def rotation_angle(A, B):
    """Angle (rad) of the rotation A^T B for (..., 3, 3) rotations, accurate for tiny angles."""
    return 2.0 * np.arcsin(np.clip(np.linalg.norm(A - B, axis=(-2, -1)) / (2.0 * np.sqrt(2.0)), 0.0, 1.0))


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


# ------------------------------------------------------------------ forward kinematics
def test_zero_pose_flange_and_tcp(robot):
    T = robot.fk(np.zeros(6))
    assert np.allclose(T[:3, 3], [1.270, 0.0, 1.570], atol=1e-12)
    assert np.allclose(T[:3, :3], np.eye(3), atol=1e-15)
    assert np.allclose(robot.tcp_fk(np.zeros(6))[:3, 3], [1.520, 0.0, 1.570], atol=1e-12)


def test_fk_hand_computed_poses(robot):
    # joint 1 at 90 deg turns the stretched arm onto +y
    assert np.allclose(robot.fk([np.pi / 2, 0, 0, 0, 0, 0])[:3, 3], [0.0, 1.270, 1.570], atol=1e-12)
    # joint 3 at -90 deg points the forearm up: elbow (0.175, 0, 1.395) + (-0.175, 0, 0.960 + 0.135)
    assert np.allclose(robot.fk([0, 0, -np.pi / 2, 0, 0, 0])[:3, 3], [0.0, 0.0, 2.490], atol=1e-12)
    # joint 2 at 90 deg lays the upper arm forward: the forearm points down from (1.075 + 0.175, 0.495)
    assert np.allclose(robot.fk([0, np.pi / 2, 0, 0, 0, 0])[:3, 3], [1.250, 0.0, 0.495 - 1.095], atol=1e-12)
    # joint 5 at 90 deg turns the flange x axis down; joint 6 turns about it and keeps the position
    # (flange x axis = Rx(q4) Ry(90 deg) e_x = (0, sin q4, -cos q4), from the wrist centre (1.135, 0, 1.570))
    T = robot.fk([0, 0, 0, 0.3, np.pi / 2, 1.1])
    assert np.allclose(T[:3, 3], [1.135, 0.135 * np.sin(0.3), 1.570 - 0.135 * np.cos(0.3)], atol=1e-12)
    assert np.allclose(T[:3, 0], [0.0, np.sin(0.3), -np.cos(0.3)], atol=1e-12)


def test_fk_vectorised_over_leading_shape(robot):
    q = np.random.default_rng(1).uniform(robot.lower, robot.upper, (3, 4, 6))
    T = robot.fk(q)
    assert T.shape == (3, 4, 4, 4)
    assert np.allclose(T[2, 1], robot.fk(q[2, 1]), atol=0)


def test_limits_violated_flags_but_fk_still_answers(robot):
    q = np.zeros((3, 6))
    q[1, 1] = 151 * DEG  # joint 2 upper limit is 150 deg
    q[2, 3] = -401 * DEG  # joint 4 lower limit is -400 deg
    assert robot.limits_violated(q).tolist() == [False, True, True]
    assert np.isfinite(robot.fk(q)).all()
    assert not robot.limits_violated(np.concatenate([robot.lower[None], robot.upper[None]])).any()


# ------------------------------------------------------------------ inverse kinematics
def test_ik_then_fk_returns_every_pose_10000(robot):
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.lower, robot.upper, (10_000, 6))
    T = robot.fk(q)
    S = robot.ik(T)
    assert S.shape == (10_000, 8, 6)
    valid = ~np.isnan(S).any(axis=2)
    assert valid.any(axis=1).all()  # the pose came from an in-limit q, so at least one branch exists
    assert not robot.limits_violated(S[valid]).any()
    F = robot.fk(np.where(valid[..., None], S, 0.0))
    target = np.broadcast_to(T[:, None], F.shape)
    position = np.abs(F[..., :3, 3] - target[..., :3, 3]).max(axis=-1)[valid]
    angle = rotation_angle(F[..., :3, :3], target[..., :3, :3])[valid]
    assert position.max() < 1e-9
    assert angle.max() < 1e-9
    # the generating configuration is one of the branches (joints 4 and 6 modulo 2 pi)
    diff = np.nan_to_num(S, nan=1e3) - q[:, None]
    diff[..., [3, 5]] = wrap(diff[..., [3, 5]])
    assert (np.abs(diff).max(axis=2).min(axis=1) < 1e-7).all()


def test_ik_gives_eight_distinct_branches_without_limits():
    wide = irb4600()
    model = RobotModel("wide", wide.joint_origins, wide.joint_axes, np.full(6, -2 * np.pi), np.full(6, 2 * np.pi),
                       wide.max_speed, wide.tool)
    T = model.fk([0.3, -0.3, -1.2, 0.5, 0.7, -0.2])  # wrist centre near axis 1: the back branches reach too
    S = model.ik(T)
    assert not np.isnan(S).any()
    assert np.allclose(model.fk(S), T, atol=1e-12)
    # branch bits: 4 = back (q1 differs by pi), 1 = wrist flip (q4 + pi, -q5, q6 + pi)
    assert np.allclose(wrap(S[4:, 0] - S[:4, 0]), -np.pi) or np.allclose(np.abs(wrap(S[4:, 0] - S[:4, 0])), np.pi)
    assert np.allclose(S[1::2, 4], -S[0::2, 4])
    assert np.allclose(np.abs(wrap(S[1::2, 3] - S[0::2, 3])), np.pi)
    distinct = {tuple(np.round(row, 6)) for row in S}
    assert len(distinct) == 8


def test_ik_unreachable_pose_is_all_nan(robot):
    T = np.eye(4)
    T[:3, 3] = [3.0, 0.0, 1.0]  # the wrist centre reaches about 2.05 m from the shoulder
    assert np.isnan(robot.ik(T)).all()


def test_ik_wrist_equivalents_follow_the_reference(robot):
    q = np.array([0.2, 0.1, -0.3, 300 * DEG, 0.6, -350 * DEG])
    T = robot.fk(q)
    default = robot.ik(T)
    near = robot.ik(T, q_ref=q)
    # default: principal values in [-pi, pi); with the reference, the equivalent near it
    assert np.nanmax(np.abs(default[:, [3, 5]])) <= np.pi + 1e-12
    diff = np.abs(np.nan_to_num(near, nan=1e3) - q).max(axis=1)
    assert diff.min() < 1e-9
    assert np.allclose(robot.fk(near[np.argmin(diff)]), T, atol=1e-12)


def test_ik_at_the_wrist_singularity(robot):
    q = np.array([0.4, 0.3, -0.2, 0.7, 0.0, 0.5])  # q5 = 0: only q4 + q6 is defined
    T = robot.fk(q)
    S = robot.ik(T)
    valid = ~np.isnan(S).any(axis=1)
    assert valid.any()
    assert np.allclose(robot.fk(S[valid]), T, atol=1e-12)


def test_tcp_ik_round_trip_and_tool_convention(robot):
    q = np.array([-0.5, 0.4, -0.1, 1.0, -0.8, 2.0])
    T_tcp = robot.tcp_fk(q)
    flange = robot.fk(q)
    # the default TCP lies 0.25 m along the flange x axis with the flange's orientation
    assert np.allclose(T_tcp[:3, 3], flange[:3, 3] + 0.25 * flange[:3, 0], atol=1e-12)
    assert np.allclose(T_tcp[:3, :3], flange[:3, :3], atol=1e-15)
    S = robot.tcp_ik(T_tcp)
    valid = ~np.isnan(S).any(axis=1)
    assert np.allclose(robot.tcp_fk(S[valid]), T_tcp, atol=1e-12)


# ------------------------------------------------------------------ Jacobian and measures
def test_jacobian_matches_finite_differences(robot):
    q = np.array([0.3, -0.2, 0.4, 1.0, 0.8, -0.5])
    J = robot.jacobian(q)
    h = 1e-6
    T0 = robot.fk(q)
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        Tp, Tm = robot.fk(q + dq), robot.fk(q - dq)
        linear = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T0[:3, :3].T  # skew matrix of the angular velocity
        angular = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
        assert np.allclose(J[:3, i], linear, atol=1e-8)
        assert np.allclose(J[3:, i], angular, atol=1e-8)
    # at the TCP the linear rows pick up w x (tcp - flange)
    Jt = robot.jacobian(q, tcp=True)
    lever = robot.tcp_fk(q)[:3, 3] - T0[:3, 3]
    assert np.allclose(Jt[:3], J[:3] + np.cross(J[3:].T, lever).T, atol=1e-12)


def test_manipulability_and_condition(robot):
    q = np.random.default_rng(3).uniform(robot.lower, robot.upper, (50, 6))
    J = robot.jacobian(q)
    assert np.allclose(robot.manipulability(q), np.sqrt(np.abs(np.linalg.det(J @ np.swapaxes(J, 1, 2)))), rtol=1e-9)
    assert np.allclose(robot.condition(q), 1.0 / np.linalg.cond(J), rtol=1e-9)
    # singular: wrist (q5 = 0 aligns axes 4 and 6) and stretched elbow (q3 = -atan2(c3, a2))
    assert robot.manipulability([0.1, 0.2, 0.3, 0.4, 0.0, 0.5]) < 1e-12
    assert robot.condition([0.1, 0.2, -np.arctan2(0.960, 0.175), 0.4, 0.6, 0.5]) < 1e-12
    assert robot.manipulability([0.1, 0.2, 0.3, 0.4, 0.6, 0.5]) > 1e-3


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("mutate, message", [
    (lambda T: T * np.array([[2.0], [1.0], [1.0], [1.0]]), "not orthonormal"),
    (lambda T: np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
    (lambda T: np.vstack([T[:3], [[0.0, 0.0, 0.1, 1.0]]]), "last row"),
    (lambda T: np.full((4, 4), np.nan), "NaN"),
    (lambda T: T[:3], "shape"),
])
def test_ik_rejects_non_rigid_poses(robot, mutate, message):
    T = robot.fk([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    with pytest.raises(RobotError, match=message):
        robot.ik(mutate(T))


def test_bad_joint_arrays_and_tool_files(robot, tmp_path):
    with pytest.raises(RobotError, match="shape"):
        robot.fk(np.zeros(5))
    with pytest.raises(RobotError, match="NaN"):
        robot.fk([np.nan] * 6)
    with pytest.raises(RobotError, match="does not exist"):
        irb4600(tool=tmp_path / "missing_tool.txt")
    tool = np.eye(4)
    tool[:3, 3] = [0.3, 0.0, 0.05]
    path = tmp_path / "gun.txt"
    np.savetxt(path, tool)
    assert np.allclose(irb4600(tool=path).tool, tool)
    with pytest.raises(RobotError, match="rigid"):
        irb4600(tool=np.diag([1.0, 2.0, 1.0, 1.0]))


def test_spray_tcp_poses_are_rigid_with_x_along_the_direction():
    rng = np.random.default_rng(4)
    d = rng.normal(size=(100, 3))
    d[0] = [-2.0, 0.0, 0.0]  # parallel to the reference (+x): falls back to +z
    d[1] = [0.0, 0.0, -1.0]  # straight down: TCP z along +x, y along +y
    T = spray_tcp_poses(rng.normal(size=(100, 3)), d)
    R = T[:, :3, :3]
    assert np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, :, 0], d / np.linalg.norm(d, axis=1, keepdims=True))
    assert np.allclose(R[0, :, 2], [0.0, 0.0, 1.0]) and np.allclose(R[1], [[0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    # the TCP z axis stays in the plane of the reference and the direction
    normal = np.cross(R[2:, :, 0], [1.0, 0.0, 0.0])
    assert np.allclose(np.einsum("ij,ij->i", normal, R[2:, :, 2]), 0.0, atol=1e-12)
    assert (R[2:, 0, 2] > 0).all()  # and points along +x, not against it


# ------------------------------------------------------------------ joint paths
def raster_poses(z=0.7, centre=(1.4, 0.0), nx=40, ny=30):
    xs = centre[0] + np.linspace(-0.4, 0.4, nx)
    ys = centre[1] + np.linspace(-0.4, 0.4, ny)
    points = np.array([(x, y, z) for i, y in enumerate(ys) for x in (xs if i % 2 == 0 else xs[::-1])])
    return spray_tcp_poses(points, np.tile([0.0, 0.0, -1.0], (len(points), 1)))


def test_van_der_corput_order():
    assert van_der_corput_order(8).tolist() == [0, 4, 2, 6, 1, 5, 3, 7]
    assert van_der_corput_order(5).tolist()[:3] == [0, 2, 1]  # floor(n * (0, 1/2, 1/4)) for n = 5
    for n in range(1, 130):
        assert sorted(van_der_corput_order(n).tolist()) == list(range(n))


def test_joint_path_follows_a_raster(robot):
    T = raster_poses()
    path = solve_joint_path(robot, T)
    assert path.feasible and path.reason == "" and path.failed_index == -1
    assert np.abs(robot.tcp_fk(path.q) - T).max() < 1e-9
    assert not robot.limits_violated(path.q).any()
    assert path.step.max() < 0.2  # neighbouring poses 2-3 cm apart: small, continuous joint steps
    assert path.branch in path.alternatives and (path.n_solutions >= 1).all()


def test_joint_path_winds_joint_6_past_180_degrees(robot):
    # turn the gun about its own axis (the joint-6 axis) by 700 deg: needs the +-400 deg range
    base = raster_poses(nx=2, ny=1)[0]
    angles = np.linspace(-350, 350, 300) * DEG
    roll = np.zeros((len(angles), 4, 4))
    roll[:, 0, 0] = 1.0
    roll[:, 1, 1], roll[:, 1, 2] = np.cos(angles), -np.sin(angles)
    roll[:, 2, 1], roll[:, 2, 2] = np.sin(angles), np.cos(angles)
    roll[:, 3, 3] = 1.0
    path = solve_joint_path(robot, base @ roll)
    assert path.feasible
    assert np.isclose(np.ptp(path.q[:, 5]), 700 * DEG, atol=1e-6)
    assert np.abs(robot.tcp_fk(path.q) - base @ roll).max() < 1e-9
    # 820 deg cannot fit into the 800 deg range of joint 6
    angles = np.linspace(-410, 410, 300) * DEG
    roll[:, 1, 1], roll[:, 1, 2] = np.cos(angles), -np.sin(angles)
    roll[:, 2, 1], roll[:, 2, 2] = np.sin(angles), np.cos(angles)
    path = solve_joint_path(robot, base @ roll)
    assert not path.feasible and "joint limit" in path.reason


def test_joint_path_unreachable_pose_is_named(robot):
    T = raster_poses(nx=10, ny=10).copy()
    T[37, :3, 3] = [3.0, 0.0, 0.7]
    path = solve_joint_path(robot, T)
    assert not path.feasible and path.q is None
    assert path.failed_index == 37 and path.reason.startswith("unreachable")


def test_joint_path_collision_checks_fail_fast_in_van_der_corput_order(robot):
    T = raster_poses(nx=16, ny=8)  # 128 poses
    reference = solve_joint_path(robot, T)
    assert reference.feasible and len(reference.alternatives) >= 2

    def best_branch_hits_96(q):
        return bool(np.allclose(q, reference.q[96]))

    # van der Corput visits 0, 64, 32, 96: the best branch fails on its 4th check, the next one is free
    path = solve_joint_path(robot, T, collision=best_branch_hits_96)
    assert path.feasible and path.branch != reference.branch
    assert path.collision_checks == 4 + 128
    sequential = solve_joint_path(robot, T, order="sequential", collision=best_branch_hits_96)
    assert sequential.feasible and sequential.collision_checks == 97 + 128

    def every_branch_hits_96(q):
        return bool(np.allclose(robot.tcp_fk(q)[:3, 3], T[96, :3, 3]))

    path = solve_joint_path(robot, T, collision=every_branch_hits_96)
    assert not path.feasible and path.failed_index == 96 and path.reason.startswith("collision")
    assert path.collision_checks == 4 * len(reference.alternatives)


def test_joint_path_recovers_a_smooth_joint_trajectory(robot):
    # a smooth trajectory away from the singularities (q5 stays in 0.4..1.2, the elbow bent), joint 6
    # sweeping 600 deg: from its TCP poses and its first configuration the tracker gives it back
    t = np.linspace(0.0, 1.0, 500)
    q = np.column_stack([0.6 * np.sin(3 * t), 0.3 + 0.2 * np.sin(5 * t), -0.5 + 0.3 * np.cos(4 * t),
                         1.5 * np.sin(2 * t), 0.8 + 0.4 * np.sin(7 * t), np.deg2rad(-300 + 600 * t)])
    assert not robot.limits_violated(q).any()
    path = solve_joint_path(robot, robot.tcp_fk(q), q_start=q[0])
    assert path.feasible
    assert np.abs(path.q - q).max() < 1e-9


def test_joint_path_reports_a_joint_jump(robot):
    T = raster_poses(nx=4, ny=1).copy()
    flip = np.diag([-1.0, -1.0, 1.0, 1.0])  # half a turn about the TCP z axis between poses 1 and 2
    T[2:] = T[2:] @ flip
    path = solve_joint_path(robot, T)
    assert not path.feasible and path.failed_index == 2 and path.reason.startswith("joint jump")
    assert solve_joint_path(robot, T, max_step=4.0).feasible


def test_joint_path_q_start_picks_the_nearest_branch(robot):
    T = raster_poses(nx=10, ny=5)
    free = solve_joint_path(robot, T)
    for branch, q in free.alternatives.items():
        started = solve_joint_path(robot, T, q_start=q[0] + 0.01)
        assert started.feasible and np.allclose(started.q[0], q[0])


def test_joint_path_bad_input(robot):
    with pytest.raises(RobotError, match="order"):
        solve_joint_path(robot, raster_poses(nx=2, ny=2), order="random")
    with pytest.raises(RobotError, match="rigid"):
        solve_joint_path(robot, raster_poses(nx=2, ny=2) * 2.0)
    with pytest.raises(RobotError, match="collision"):
        solve_joint_path(robot, raster_poses(nx=2, ny=2), collision=3)


# ------------------------------------------------------------------ RAPID
def test_rapid_module_text_round_trips_angles_and_times():
    rng = np.random.default_rng(5)
    q = rng.uniform(-1.0, 1.0, (7, 6))
    times = np.cumsum(rng.uniform(0.01, 0.2, 7))
    text = rapid_module_text(q, times, module_name="HoodPath", zone="z5")
    assert text.startswith("MODULE HoodPath") and text.rstrip().endswith("ENDMODULE")
    targets = re.findall(r"\[\[([-0-9.,]+)\],\[9E9", text)
    assert np.allclose(np.array([[float(v) for v in t.split(",")] for t in targets]), np.rad2deg(q), atol=1e-6)
    segment = re.search(r"CONST num segment_time\{7\} := \[([-0-9.,]+)\];", text).group(1)
    assert np.allclose([float(v) for v in segment.split(",")], np.concatenate([[0], np.diff(times)]), atol=1e-6)
    assert "FOR i FROM 2 TO 6 DO" in text
    assert "MoveAbsJ path{i}, vmax \\T:=segment_time{i}, z5, tool0;" in text
    assert "MoveAbsJ path{7}, vmax \\T:=segment_time{7}, fine, tool0;" in text


@pytest.mark.parametrize("kwargs, message", [
    ({"times": [0.0, 0.1, 0.1]}, "increase"),
    ({"times": [0.0, 0.1]}, "shape"),
    ({"module_name": "1abc"}, "identifier"),
    ({"zone": "z7"}, "zone"),
    ({"q": np.full((3, 6), 3.5), "robot": irb4600()}, "limits"),
])
def test_rapid_bad_input(kwargs, message):
    args = {"q": np.zeros((3, 6)), "times": [0.0, 0.1, 0.2]}
    args.update(kwargs)
    q, times = args.pop("q"), args.pop("times")
    with pytest.raises(RobotError, match=message):
        rapid_module_text(q, times, **args)
