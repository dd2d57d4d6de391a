"""Sec. 5.9.3 with the pose derivative: df_ij / d(gun position, spray direction) against finite differences
of the numpy reference `GunModel.flux`, and the gradient of F_coat (and of the whole objective) w.r.t. the
joint control points, the pose variables and the rate against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from spraytaichi.compute.deposition_kernels import pair_flux, pair_flux_pose_gradient
from spraytaichi.deposition.gun import GunModel


def random_pairs(gun: GunModel, n: int = 60):
    """n (sample, gun) pairs, one gun per sample, with the sample well inside the cone and facing the gun."""
    rng = np.random.default_rng(3)
    cos_gamma = np.cos(gun.opening_angle)
    guns, dirs, points, normals = [], [], [], []
    while len(guns) < n:
        q = rng.uniform(-50, 50, 3) + [0, 0, 200]
        s = np.array([0.2, -0.1, -1.0]) + 0.2 * rng.standard_normal(3)
        s /= np.linalg.norm(s)
        p = np.r_[rng.uniform(-80, 80, 2), rng.uniform(-10, 10)]
        nrm = np.array([0.1, 0.2, 1.0]) + 0.3 * rng.standard_normal(3)
        nrm /= np.linalg.norm(nrm)
        ray = p - q
        c_t = ray @ s / np.linalg.norm(ray)
        c_i = -ray @ nrm / np.linalg.norm(ray)
        if c_t > cos_gamma + 0.02 * (1 - cos_gamma) + 1e-3 and c_i > 0.05:
            guns.append(q), dirs.append(s), points.append(p), normals.append(nrm)
    return np.array(guns), np.array(dirs), np.array(points), np.array(normals)


@pytest.mark.parametrize("sticking", ["constant", "cos_power"])
def test_flux_pose_gradient_matches_finite_differences_of_the_numpy_reference(taichi_cpu, sticking):
    gun = GunModel(sticking=sticking, sticking_exponent=1.5)
    q, s, p, nrm = random_pairs(gun)
    n = len(q)
    ptr, pair_gun = np.arange(n + 1, dtype=np.int32), np.arange(n, dtype=np.int32)
    params, sid, table = gun.kernel_params()
    f, d_pos, d_dir = pair_flux_pose_gradient(ptr, pair_gun, q, s, p, nrm, params, sid, table)
    assert np.allclose(f, pair_flux(ptr, pair_gun, q, s, p, nrm, params, sid, table), rtol=1e-13, atol=0)
    assert np.allclose(f, gun.flux(q, s, p, nrm), rtol=1e-6)
    # central differences of the numpy reference (exact profile; the kernel interpolates its table): 1e-3 mm,
    # and 1e-4 in the direction (the narrow Gaussian profile, sigma 4.6 deg, curves fast in s)
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        num_pos = (gun.flux(q + 1e-3 * e, s, p, nrm) - gun.flux(q - 1e-3 * e, s, p, nrm)) / 2e-3
        num_dir = (gun.flux(q, s + 1e-4 * e, p, nrm) - gun.flux(q, s - 1e-4 * e, p, nrm)) / 2e-4
        assert np.abs(d_pos[:, k] - num_pos).max() <= 2e-3 * np.abs(d_pos).max()
        assert np.abs(d_dir[:, k] - num_dir).max() <= 2e-3 * np.abs(d_dir).max()
    # the distance derivative along the spray axis of compute.cover_kernels is the projection on -s... on s
    from spraytaichi.compute.cover_kernels import flux_and_distance_derivative

    f_c, df_dd = flux_and_distance_derivative(ptr, pair_gun, q + 200.0 * s, -s, np.full(n, 200.0), p, nrm,
                                              params, sid, table)
    assert np.allclose(f_c, f, rtol=1e-12)
    assert np.allclose(df_dd, np.sum(d_pos * -s, axis=1), rtol=1e-8, atol=1e-12 * np.abs(df_dd).max())


def coating_problem(mode: str):
    """test_relaxation's small path over a 500 x 400 mm plate 0.25 m below it (the samples, 25 mm apart),
    target 0.01 mm; the joint path the 8-control-point fit of the rigid IK path."""
    from spraytaichi.deposition.coating import GunSet, SamplePoints, cone_pairs
    from spraytaichi.robot.bspline_path import JointSpline
    from spraytaichi.robot.coating_path import CoatingPathProblem
    from spraytaichi.robot.relaxation import RelaxationProblem
    from tests.test_relaxation import small_problem

    base, _ = small_problem("path_following")
    problem = RelaxationProblem(base.robot, base.tool_poses, base.times, None, mode=mode,
                                workpiece_pose=base.workpiece_pose, n_control=8, n_quadrature=40, n_collision=30)
    gun = GunModel(sticking="cos_power", sticking_exponent=1.5)
    x, y = np.meshgrid(np.linspace(-250, 250, 21), np.linspace(-150, 250, 17))
    positions = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    normals = np.tile([0.0, 0.0, 1.0], (len(positions), 1))
    areas = np.full(len(positions), 625.0)
    times = base.times
    branches = base.robot.tcp_ik(base.workpiece_pose @ base.tool_poses)  # (N, 8, 6), NaN where unreachable
    branch = next(b for b in range(8) if np.isfinite(branches[:, b]).all())
    q = branches[:, branch]  # the rigid path on one branch, fitted by 8 control points
    C = np.clip(JointSpline.fit(times, q, 8).control, problem.lower, problem.upper)
    spline = JointSpline(problem.knots, C)
    local = np.linalg.inv(problem.pose_at(None)) @ base.robot.tcp_fk(spline(times))
    guns = GunSet(1000.0 * local[:, :3, 3], local[:, :3, 0], np.ones(len(times)))
    samples = SamplePoints(positions, normals, np.zeros(len(positions), int), areas)
    pairs = cone_pairs(gun, guns, samples)
    coat = CoatingPathProblem(problem, gun, positions, normals, areas, np.full(len(positions), 0.01), times,
                              pairs.sample_ptr, pairs.gun, n_rate=6)
    return coat, C, pairs


def test_coating_path_problem_sees_the_plate():
    coat, C, pairs = coating_problem("path_following")
    assert len(pairs) > 500, len(pairs)


@pytest.mark.parametrize("mode", ["path_following", "combined"])
def test_f_coat_gradient_matches_finite_differences(taichi_cpu, mode):
    coat, C, _ = coating_problem(mode)
    sigma = np.linspace(0.7, 1.4, coat.n_rate)
    v = np.array([0.05, -0.03, 0.02, 0.02, -0.01, 0.03]) if mode == "combined" else None
    x = np.r_[C.ravel(), [] if v is None else v, sigma]

    def f_coat(y):
        Cy, vy, sy = coat.split(y)
        return coat.coating(Cy, vy, sy, gradient=False)[0]

    F, _, gC, g_pose, g_sigma = coat.coating(C, v, sigma)
    assert F > 0
    analytic = np.r_[gC.ravel(), [] if v is None else coat.path.pose_chain(v, g_pose), g_sigma]
    h = 1e-6
    picked = np.unique(np.r_[np.argsort(np.abs(analytic[:48]))[-10:], np.arange(48, len(x))])
    numeric = np.array([(f_coat(x + h * e) - f_coat(x - h * e)) / (2 * h) for e in np.eye(len(x))[picked]])
    scale = np.abs(numeric).max()
    assert scale > 0
    assert np.abs(numeric - analytic[picked]).max() <= 1e-4 * scale
    # the whole objective (path terms, F~_alpha, F_coat) on the same entries
    total_grad = coat.evaluate(x)[1]
    numeric = np.array([(coat.evaluate(x + h * e, False)[0] - coat.evaluate(x - h * e, False)[0]) / (2 * h)
                        for e in np.eye(len(x))[picked]])
    scale = np.abs(numeric).max()
    assert np.abs(numeric - total_grad[picked]).max() <= 1e-4 * scale


def test_a_reachable_coating_of_a_moved_path_is_recovered(taichi_cpu):
    """The target is the coating of the path with its control points moved (0.03 rad on joints 1 and 5) and
    a varied rate; from the unmoved path and s' = 1 the optimiser must cut F_coat by 10x."""
    from spraytaichi.robot.coating_path import optimise_coating_path

    coat, C, _ = coating_problem("path_following")
    moved = C.copy()
    moved[:, 0] += 0.03 * np.sin(np.arange(8))
    moved[:, 4] += 0.03 * np.cos(np.arange(8))
    sigma_true = np.linspace(0.8, 1.3, coat.n_rate)
    coat.target = coat.heights(np.r_[moved.ravel(), sigma_true])
    coat.path.weights = type(coat.path.weights)(path_rotation=0.0, path_translation=0.0, collision=0.0)
    x0 = np.r_[C.ravel(), np.ones(coat.n_rate)]
    before = coat.evaluate(x0, False)[2]["coating"]
    result = optimise_coating_path(coat, x0, max_evaluations=150)
    assert result.terms["coating"] < 0.1 * before, (before, result.terms["coating"])
    assert result.evaluations <= 151 and len(coat.history) == result.evaluations
