"""Coating-error minimisation by time reparametrisation (thesis Sec. 5.9.3, first version: poses fixed):
the influence matrix against the deposition kernel, closed forms of a constant rate, the analytic
gradients against finite differences, and recovery of a reachable coating."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sparse

from spraytaichi.robot.objectives import time_weights
from spraytaichi.robot.time_reparametrisation import (
    TimeReparametrisation,
    influence_matrix,
    optimise_time,
    retimed,
)


def random_problem(n_control: int = 8, lambda_alpha: float = 0.1) -> TimeReparametrisation:
    rng = np.random.default_rng(0)
    G, S, m = 60, 40, 30
    A = sparse.random(S, G, density=0.2, random_state=1, format="csr") * 0.01
    return TimeReparametrisation(A, np.linspace(0.0, 3.0, G), np.full(S, 0.02), rng.uniform(0.5, 1.5, S),
                                 np.linspace(0.0, 3.0, m), rng.standard_normal((m, 6)), rng.standard_normal((m, 6)),
                                 n_control=n_control, lambda_alpha=lambda_alpha)


def test_influence_matrix_reproduces_the_deposition_kernel():
    from spraytaichi.deposition.coating import (
        GunSet,
        SamplePoints,
        coating_heights,
        coating_heights_numpy,
        cone_pairs,
        pair_fluxes,
    )
    from spraytaichi.deposition.gun import GunModel

    gun = GunModel()
    x, y = np.meshgrid(np.linspace(-150, 150, 13), np.linspace(-100, 100, 9))
    positions = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    samples = SamplePoints(positions, np.tile([0.0, 0.0, 1.0], (len(positions), 1)), np.zeros(len(positions), int),
                           np.full(len(positions), 625.0))
    s = np.linspace(-120, 120, 25)
    guns = GunSet(np.column_stack([s, 0.3 * s, np.full(25, 200.0)]), np.tile([0.0, 0.1, -1.0], (25, 1)),
                  np.full(25, 0.02))
    pairs = cone_pairs(gun, guns, samples)
    assert len(pairs) > 100
    A = influence_matrix(pairs.sample_ptr, pairs.gun, pair_fluxes(gun, guns, samples, pairs), gun.flow, guns.times)
    # the Taichi kernels work in float32: the same kernel's heights to round-off, numpy's to 1e-5
    assert np.allclose(A @ np.ones(25), coating_heights(gun, guns, samples, pairs), rtol=1e-6, atol=1e-12)
    assert np.allclose(A @ np.ones(25), coating_heights_numpy(gun, guns, samples, pairs), rtol=1e-5, atol=1e-12)
    rate = np.linspace(0.5, 2.0, 25)  # the coating is linear in the spray time: t_j -> rate_j t_j
    slower = GunSet(guns.positions, guns.directions, guns.times * rate)
    assert np.allclose(A @ rate, coating_heights(gun, slower, samples, pairs), rtol=1e-6, atol=1e-12)


def test_a_constant_rate_scales_coating_acceleration_and_time_by_the_closed_forms():
    problem = random_problem()
    ones = np.ones(problem.n_control)
    _, _, unit = problem.evaluate(ones, gradient=False)
    # s' = 1: the acceleration term is sum |alpha|^2 Delta t, the coating A @ 1
    assert unit["acceleration"] == pytest.approx(float(problem.dt @ np.sum(problem.alpha ** 2, axis=1)), rel=1e-12)
    assert np.allclose(problem.heights(ones), problem.A @ np.ones(len(problem.times)))
    c = 1.7
    _, _, scaled = problem.evaluate(c * ones, gradient=False)
    # alpha~ = alpha / c^2, ds = c dt: F~_alpha = F_alpha / c^3; coating c h; spray time c t_f
    assert scaled["acceleration"] == pytest.approx(unit["acceleration"] / c ** 3, rel=1e-12)
    assert np.allclose(problem.heights(c * ones), c * problem.heights(ones))
    assert problem.spray_time(c * ones) == pytest.approx(c * 3.0, rel=1e-12)
    assert np.allclose(retimed(problem.times, np.full(len(problem.times), c)), c * problem.times)


def test_gradients_match_finite_differences():
    problem = random_problem()
    sigma = np.random.default_rng(2).uniform(0.5, 2.0, problem.n_control)
    h = 1e-6
    for name, analytic in problem.sub_gradients(sigma).items():
        problem.lambda_coat, problem.lambda_alpha = (1.0, 0.0) if name == "coating" else (0.0, 1.0)
        numeric = np.array([(problem.evaluate(sigma + e, False)[0] - problem.evaluate(sigma - e, False)[0]) / (2 * h)
                            for e in np.eye(problem.n_control) * h])
        assert np.abs(numeric).max() > 0, name
        assert np.abs(numeric - analytic).max() <= 1e-6 * np.abs(numeric).max(), name


def test_a_reachable_coating_is_recovered():
    """Guns along a line over a row of samples (Gaussian influence); the target is the coating of a known
    smooth rate, so the optimum has F_coat = 0; L-BFGS-B from s' = 1 gets the error down by orders."""
    G, S = 200, 120
    times = np.linspace(0.0, 4.0, G)
    gun_x, sample_x = np.linspace(0.0, 1000.0, G), np.linspace(100.0, 900.0, S)
    influence = np.exp(-0.5 * ((sample_x[:, None] - gun_x[None, :]) / 60.0) ** 2) * time_weights(times)[None] * 0.05
    A = sparse.csr_matrix(np.where(influence > 1e-8, influence, 0.0))
    problem = TimeReparametrisation(A, times, np.zeros(S), np.ones(S), times[::4], np.zeros((50, 6)),
                                    np.zeros((50, 6)), n_control=20, lambda_coat=1e6, lambda_alpha=0.0)
    true_rate = 1.0 + 0.5 * np.sin(2.0 * np.pi * np.linspace(0.0, 1.0, 20))
    problem.target = problem.heights(true_rate)
    before = problem.evaluate(np.ones(20), False)[2]["coating"]
    result = optimise_time(problem, 300)
    assert result.terms["coating"] < 1e-4 * before
    assert len(problem.history) == result.evaluations
