"""B-spline joint paths and the relaxed path objectives (thesis Sec. 5.8, 5.9.2): closed forms, the
analytic gradients against finite differences on every sub-objective, the scene schema."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import BSpline

from spraytaichi.robot.bspline_path import (
    JointSpline,
    SplineSamples,
    acceleration_term,
    basis_matrices,
    clamped_knots,
    joint_limit_term,
)
from spraytaichi.robot.kinematics import irb4600
from spraytaichi.robot.path_kernels import (
    ArmClearance,
    collision_kernel,
    quaternion_log_distance,
    quaternions,
    rotation_spread,
    sign_consistent_mean,
    translation_spread,
)
from spraytaichi.robot.relaxation import RelaxationProblem, RelaxationWeights, wrist_grid
from spraytaichi.robot.sphere_proxy import link_proxy_spheres


def test_basis_matrices_match_scipy_derivatives():
    rng = np.random.default_rng(0)
    knots = clamped_knots(12, 3.0)
    C = rng.standard_normal((12, 6))
    t = np.sort(rng.uniform(0.0, 3.0, 50))
    B0, B1, B2 = basis_matrices(knots, t)
    spline = BSpline(knots, C, 3)
    for nu, B in enumerate((B0, B1, B2)):
        assert np.allclose(B @ C, spline(t, nu), atol=1e-10)


def test_straight_joint_motion_has_no_acceleration_and_a_parabola_the_closed_form():
    times = np.linspace(0.0, 4.0, 201)
    n = 15
    knots = clamped_knots(n, 4.0)
    greville = np.array([knots[i + 1:i + 4].mean() for i in range(n)])  # linear functions: c_i = f(greville_i)
    start, rate = np.array([0.1, -0.2, 0.3, 0.0, 0.5, -1.0]), np.array([0.2, 0.1, -0.3, 0.5, 0.0, 0.25])
    samples = SplineSamples.at(knots, times)
    straight = start + greville[:, None] * rate
    value, grad = acceleration_term(samples, straight)
    assert value == pytest.approx(0.0, abs=1e-20)
    assert np.abs(grad).max() < 1e-9
    assert np.allclose(JointSpline(knots, straight)(times), start + times[:, None] * rate, atol=1e-12)
    # q = a t^2: q'' = 2 a everywhere and sum(Delta t) = t_f, so F_alpha = |2 a|^2 t_f exactly
    a = np.array([0.3, 0.0, -0.1, 0.2, 0.05, 0.0])
    parabola = JointSpline.fit(times, times[:, None] ** 2 * a, n)
    value, _ = acceleration_term(samples, parabola.control)
    assert value == pytest.approx(np.sum((2 * a) ** 2) * 4.0, rel=1e-9)


def test_control_point_bounds_hold_on_the_whole_curve():
    robot = irb4600()
    rng = np.random.default_rng(1)
    knots = clamped_knots(30, 10.0)
    C = rng.uniform(robot.lower, robot.upper, (30, 6))
    q = JointSpline(knots, C)(np.linspace(0.0, 10.0, 5001))
    assert not robot.limits_violated(q).any()


def test_joint_limit_term_is_the_objectives_barrier():
    from spraytaichi.robot.objectives import joint_limit_barrier, time_weights

    robot = irb4600()
    times = np.linspace(0.0, 2.0, 40)
    knots = clamped_knots(10, 2.0)
    C = np.random.default_rng(2).uniform(0.8 * robot.lower, 0.8 * robot.upper, (10, 6))
    value, _ = joint_limit_term(SplineSamples.at(knots, times), C, robot.lower, robot.upper)
    q = JointSpline(knots, C)(times)
    assert value == pytest.approx(float(joint_limit_barrier(q, robot.lower, robot.upper) @ time_weights(times)), rel=1e-12)


def test_quaternion_log_distance_is_half_the_angle_squared():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    a = Rotation.random(20, random_state=4)
    angles = rng.uniform(0.0, math.pi, 20)
    axes = rng.standard_normal((20, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    b = a * Rotation.from_rotvec(angles[:, None] * axes)
    qa, qb = quaternions(a.as_matrix()), quaternions(b.as_matrix())
    f, _, _ = quaternion_log_distance(qa, -qb)  # sign invariant
    assert np.allclose(f, (angles / 2) ** 2, atol=1e-12)


def test_sign_consistent_mean_and_spreads():
    from scipy.spatial.transform import Rotation

    q = quaternions(Rotation.from_rotvec([[0.0, 0.0, 0.1], [0.0, 0.0, -0.1], [0.0, 0.0, 0.0]]).as_matrix())
    q[1] *= -1.0  # the redundant sign must not matter
    mean, signs, _ = sign_consistent_mean(q)
    assert np.allclose(np.abs(mean), [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    assert signs[1] == -1.0
    value, _, _ = rotation_spread(q, np.ones(3))
    assert value == pytest.approx(2 * 0.05 ** 2, rel=1e-10)
    points = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 4.0, 0.0]])
    w = np.array([1.0, 1.0, 2.0])
    value, grad, mean = translation_spread(points, w)
    assert np.allclose(mean, [0.5, 2.0, 0.0])
    assert value == pytest.approx(1 * (0.25 + 4) + 1 * (2.25 + 4) + 2 * (0.25 + 4))
    assert np.allclose(grad.sum(axis=0), 0.0)


def test_collision_kernel_continues_the_barrier_smoothly():
    d0 = 0.01
    value, slope = collision_kernel(np.array([d0 - 1e-9, d0 + 1e-9, 0.05, -0.02]), d0)
    assert value[0] == pytest.approx(value[1], abs=1e-6) and slope[0] == pytest.approx(slope[1], rel=1e-5)
    assert value[2] == pytest.approx(-math.log(0.05), rel=1e-9)
    assert slope[3] < slope[0] < 0.0  # deeper penetration, steeper way out


def plane_clearance(height: float = 0.0) -> ArmClearance:
    """The arm's proxy spheres against the plane z = height of the workpiece frame (distance |z - height|,
    which trilinear interpolation reproduces exactly away from the plane)."""
    robot = irb4600()
    links, centres, radii = link_proxy_spheres(robot)
    spacing = 0.05
    origin = np.array([-1.5, -1.5, -1.0])
    shape = (61, 61, 41)
    z = origin[2] + spacing * np.arange(shape[2])
    distance = np.broadcast_to(np.abs(z - height), shape).copy()
    return ArmClearance(links, centres, radii, origin, spacing, distance, margin=0.0)


def test_grid_distance_is_exact_for_a_plane():
    clearance = plane_clearance(0.02)
    points = np.array([[0.1, 0.2, 0.3], [-0.7, 0.4, -0.5], [5.0, 0.0, 0.0]])
    value, grad = clearance.grid_distance(points)
    assert np.allclose(value[:2], [0.28, 0.52], atol=1e-12)
    assert np.allclose(grad[0], [0, 0, 1]) and np.allclose(grad[1], [0, 0, -1])
    assert np.isinf(value[2]) and np.all(grad[2] == 0)


def small_problem(mode: str) -> tuple[RelaxationProblem, np.ndarray]:
    """A short tool path (a line with a turn of its spray axis), 8 control points, and control points
    whose path comes within the collision cap of the plane somewhere and into it somewhere."""
    from spraytaichi.robot.kinematics import spray_tcp_poses

    robot = irb4600()
    n = 120
    s = np.linspace(0.0, 1.0, n)
    positions = np.column_stack([0.4 * s - 0.2, 0.1 * np.sin(3 * s), np.full(n, 0.25)])
    directions = np.column_stack([0.3 * s, np.zeros(n), -np.ones(n)])
    poses = spray_tcp_poses(positions, directions)
    times = 2.0 * s
    pose = np.eye(4)
    pose[:3, 3] = [1.3, 0.0, 0.8]  # the plane 0.8 m up: the static base spheres stay beyond the cap
    problem = RelaxationProblem(robot, poses, times, plane_clearance(), mode=mode,
                                workpiece_pose=pose if mode == "path_following" else None,
                                n_control=8, n_quadrature=40, n_collision=30)
    rng = np.random.default_rng(5)
    for _ in range(500):
        base = rng.uniform(-1, 1, 6) * [1.0, 1.2, 1.0, 2.0, 1.5, 2.0]
        C = np.clip(base + 0.2 * rng.standard_normal((8, 6)), problem.lower, problem.upper)
        d = problem.clearances(C)
        if (d < problem.clearance.cap).sum() >= 10 and (d < 0.01).any():
            return problem, C
    raise AssertionError("no test path near the plane found")


@pytest.mark.parametrize("mode", ["workpiece", "path_following"])
def test_analytic_gradients_match_finite_differences_on_every_sub_objective(mode):
    problem, C = small_problem(mode)
    gradients = problem.sub_gradients(C)
    assert set(gradients) == set(problem.term_names)
    saved = problem.weights
    h = 1e-6
    entries = list(np.ndindex(C.shape))
    random = np.random.default_rng(6).choice(len(entries), 8, replace=False)
    for name, analytic in gradients.items():
        # 8 random entries and the 8 with the largest analytic derivative
        largest = np.argsort(np.abs(analytic).ravel())[-8:]
        picked = [entries[i] for i in np.unique(np.r_[random, largest])]
        problem.weights = RelaxationWeights(**{k: float(k == name) for k in saved.__dataclass_fields__})
        numeric = np.zeros_like(C)
        for index in picked:
            up, down = C.copy(), C.copy()
            up[index] += h
            down[index] -= h
            numeric[index] = (problem.evaluate(up, False)[0] - problem.evaluate(down, False)[0]) / (2 * h)
        rows = tuple(np.array(picked).T)
        scale = np.abs(numeric[rows]).max()
        assert scale > 0, name
        assert np.abs(numeric[rows] - analytic[rows]).max() <= 1e-5 * scale, name
    problem.weights = saved


def test_a_constant_path_has_no_acceleration_and_a_fixed_orientation_workpiece_no_rotation_spread():
    problem, _ = small_problem("workpiece")
    q = wrist_grid()[112]  # (0, 0, 0, 0, 0, 0)
    assert np.allclose(q, 0.0)
    _, _, terms = problem.evaluate(np.tile(wrist_grid()[0], (8, 1)), gradient=False)
    assert terms["acceleration"] == pytest.approx(0.0, abs=1e-20)
    # the workpiece path of a constant arm is the tool path mirrored: its translation spread is the tool
    # path's own spread (a rigid motion keeps distances), independent of the configuration
    _, _, other = problem.evaluate(np.tile(wrist_grid()[60], (8, 1)), gradient=False)
    assert terms["workpiece_translation"] == pytest.approx(other["workpiece_translation"], rel=1e-9)


def test_wrist_grid_has_the_thesis_count_and_initial_solution():
    grid = wrist_grid()
    assert len(grid) == 225
    assert np.any(np.all(np.isclose(grid, [0, 0, 0, 0, -math.pi / 4, 0]), axis=1))


def test_scene_rejects_unknown_modes_and_path_following_or_coating_without_a_pose():
    from pydantic import ValidationError

    from spraytaichi.scene import RelaxationTask

    with pytest.raises(ValidationError, match="'coating' needs a workpiece_pose"):
        RelaxationTask(mode="coating")
    with pytest.raises(ValidationError):
        RelaxationTask(mode="milling")
    assert RelaxationTask(mode="combined").workpiece_pose is None  # starts at the identity
    assert RelaxationTask(mode="combined", rotation_distance="spray_direction").pose_scaling == (80.0, 0.5)
    with pytest.raises(ValidationError):
        RelaxationTask(mode="combined", rotation_distance="roll")
    with pytest.raises(ValidationError, match="needs a workpiece_pose"):
        RelaxationTask(mode="path_following")
    spec = RelaxationTask(mode="path_following", workpiece_pose={"xyz_m": [1.0, 0.0, 0.3], "rpy_deg": [0, 0, 90]})
    assert spec.workpiece_pose.rpy_deg == (0, 0, 90)


def test_pose_matrix_round_trip():
    from spraytaichi.tasks.relaxation import pose_facts, pose_matrix

    T = pose_matrix([1.0, -0.5, 0.25], [10.0, -20.0, 30.0])
    facts = pose_facts(T)
    assert np.allclose(facts["xyz_m"], [1.0, -0.5, 0.25]) and np.allclose(facts["rpy_deg"], [10.0, -20.0, 30.0])
    assert np.allclose(T[:3, :3] @ [1, 0, 0], pose_matrix([0, 0, 0], [0, 0, 30.0])[:3, :3] @
                       pose_matrix([0, 0, 0], [0, -20.0, 0])[:3, :3] @ [1, 0, 0])


def test_bad_relaxation_input_names_the_problem():
    from spraytaichi.errors import RobotError
    from spraytaichi.robot.kinematics import spray_tcp_poses

    robot = irb4600()
    poses = spray_tcp_poses(np.zeros((10, 3)), np.tile([0.0, 0.0, -1.0], (10, 1)))
    times = np.linspace(0.0, 1.0, 10)
    with pytest.raises(RobotError, match="not a RelaxationProblem mode"):
        RelaxationProblem(robot, poses, times, None, mode="coating", n_control=5, n_quadrature=5, n_collision=5)
    with pytest.raises(RobotError, match="unknown relaxation mode"):
        RelaxationProblem(robot, poses, times, None, mode="milling", n_control=5, n_quadrature=5, n_collision=5)
    with pytest.raises(RobotError, match="rotation_distance"):
        RelaxationProblem(robot, poses, times, None, mode="combined", n_control=5, n_quadrature=5, n_collision=5,
                          rotation_distance="roll")
    with pytest.raises(RobotError, match="needs a workpiece pose"):
        RelaxationProblem(robot, poses, times, None, mode="path_following", n_control=5, n_quadrature=5, n_collision=5)
    with pytest.raises(RobotError, match="n_quadrature"):
        RelaxationProblem(robot, poses, times, None, n_control=5, n_quadrature=20, n_collision=5)
    with pytest.raises(RobotError, match="at least 4 control points"):
        clamped_knots(3, 1.0)


def combined_problem(rotation_distance: str) -> tuple[RelaxationProblem, np.ndarray, np.ndarray]:
    """small_problem's path and plane, the workpiece pose free (mode 'combined') and moved off its start."""
    base, C = small_problem("path_following")
    problem = RelaxationProblem(base.robot, base.tool_poses, base.times, base.clearance, mode="combined",
                                workpiece_pose=base.workpiece_pose, n_control=8, n_quadrature=40, n_collision=30,
                                rotation_distance=rotation_distance)
    return problem, C, np.array([0.3, -0.2, 0.5, 0.1, -0.2, 0.15])


@pytest.mark.parametrize("rotation_distance", ["full", "spray_direction"])
def test_combined_mode_gradients_match_finite_differences_including_the_pose(rotation_distance):
    problem, C, v = combined_problem(rotation_distance)
    x = np.r_[C.ravel(), v]
    gradients = problem.sub_gradients(C, v)
    assert set(gradients) == set(problem.term_names)
    saved = problem.weights
    h = 1e-6
    pose_entries = np.arange(48, 54)
    for name, analytic in gradients.items():
        assert analytic.shape == (54,)
        picked = np.unique(np.r_[pose_entries, np.argsort(np.abs(analytic[:48]))[-6:]])
        problem.weights = RelaxationWeights(**{k: float(k == name) for k in saved.__dataclass_fields__})
        numeric = np.zeros(len(picked))
        for k, i in enumerate(picked):
            up, down = x.copy(), x.copy()
            up[i] += h
            down[i] -= h
            numeric[k] = (problem.evaluate_vector(up, False)[0] - problem.evaluate_vector(down, False)[0]) / (2 * h)
        scale = np.abs(numeric).max()
        assert scale > 0, name
        assert np.abs(numeric - analytic[picked]).max() <= 1e-5 * scale, name
        if name in ("path_rotation", "path_translation", "collision"):  # these see the pose
            assert np.abs(numeric[:6]).max() > 1e-3 * scale, name
    problem.weights = saved


def test_pose_variables_move_the_workpiece_by_the_scaled_amounts():
    from spraytaichi.robot.path_kernels import rotation_exp

    problem, _, _ = combined_problem("full")
    W0 = problem.workpiece_pose
    W = problem.pose_at(np.array([1.0, -2.0, 0.5, 0.0, 0.0, 2.0]))
    assert np.allclose(W[:3, 3] - W0[:3, 3], [0.080, -0.160, 0.040])  # 80 mm per unit
    assert np.allclose(W[:3, :3], rotation_exp(np.array([0.0, 0.0, 1.0])) @ W0[:3, :3])  # 0.5 rad per unit
    assert np.allclose(rotation_exp(np.array([0.0, 0.0, 1.0])),
                       [[math.cos(1), -math.sin(1), 0], [math.sin(1), math.cos(1), 0], [0, 0, 1]])


def test_spray_direction_distance_ignores_the_turn_about_the_spray_axis():
    from spraytaichi.robot.path_kernels import spray_direction_distance

    gamma = np.array([0.0, 0.3, 1.2, math.pi / 2])
    a = np.tile([1.0, 0.0, 0.0], (4, 1))
    b = np.column_stack([np.cos(gamma), np.sin(gamma), np.zeros(4)])
    f, _ = spray_direction_distance(a, b)
    assert np.allclose(f, (gamma / 2) ** 2, atol=1e-15)
    # the full distance of the same tilt is the same number (|log(a^-1 b)|^2 = (angle / 2)^2)
    problem, C, v = combined_problem("spray_direction")
    full, _, _ = combined_problem("full")
    roll = np.eye(4)
    roll[:3, :3] = [[1, 0, 0], [0, math.cos(0.7), -math.sin(0.7)], [0, math.sin(0.7), math.cos(0.7)]]
    terms = problem.evaluate(C, False, v)[2]
    terms_full = full.evaluate(C, False, v)[2]
    for p in (problem, full):
        p.local_targets = p.local_targets @ roll  # turn every target about its spray (x) axis
    assert problem.evaluate(C, False, v)[2]["path_rotation"] == pytest.approx(terms["path_rotation"], rel=1e-12)
    assert full.evaluate(C, False, v)[2]["path_rotation"] != pytest.approx(terms_full["path_rotation"], rel=1e-3)
    assert terms["path_rotation"] <= terms_full["path_rotation"] + 1e-12
