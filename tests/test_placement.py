"""Placement objectives, parameterisation, methods (thesis Sec. 5.3-5.7) and the placement task."""

import math

import numpy as np
import pytest

from spraytaichi.robot import designs, evolution_strategies, local_descent
from spraytaichi.robot.objectives import (
    ObjectiveWeights,
    joint_accelerations,
    joint_limit_barrier,
    lift_above_base_plane,
    path_sub_objectives,
    rotate_axis_into_cone,
    time_weights,
)
from spraytaichi.robot.pareto import pareto_mask
from spraytaichi.robot.placement_chart import (
    axis_from_tilt,
    base_pose_in_workpiece,
    tilt_from_axis,
    tilts_from_directions,
    workpiece_pose,
)

LOWER = np.radians([-180.0, -90.0, -180.0, -400.0, -125.0, -400.0])
UPPER = np.radians([180.0, 150.0, 75.0, 400.0, 120.0, 400.0])


# ---------------------------------------------------------------- objectives

def test_time_weights_are_half_the_neighbour_gaps():
    t = np.array([0.0, 1.0, 3.0, 6.0])
    np.testing.assert_allclose(time_weights(t), [0.5, 1.5, 2.5, 1.5])
    assert time_weights(t).sum() == pytest.approx(t[-1] - t[0])


def test_accelerations_of_a_parabola_on_an_uneven_grid_are_exact():
    t = np.cumsum(np.random.default_rng(0).uniform(0.01, 0.05, 40))
    a = np.array([1.0, -2.0, 0.5, 3.0, 0.0, -1.5])
    q = 0.5 * a * t[:, None] ** 2 + 0.3 * t[:, None]
    np.testing.assert_allclose(joint_accelerations(q, t), np.broadcast_to(a, q.shape), atol=1e-9)


def test_joint_limit_barrier_closed_form():
    middle = 0.5 * (LOWER + UPPER)
    eps = 1e-10  # inside the logs: at the desired angle each of joints 2..6 gives -2 log(1 + eps)
    assert joint_limit_barrier(middle[None], LOWER, UPPER)[0] == pytest.approx(-10 * math.log1p(eps), rel=1e-6)
    # joint 2 halfway from the middle to its upper limit: -log(1/2) - log(3/2), the others at the middle
    q = middle.copy()
    q[1] = middle[1] + 0.25 * (UPPER[1] - LOWER[1])
    assert joint_limit_barrier(q[None], LOWER, UPPER)[0] == pytest.approx(-math.log(0.5) - math.log(1.5), rel=1e-8)
    # joint 1 has c_0 = 0 (thesis): it never counts
    q = middle.copy()
    q[0] = UPPER[0] - 1e-6
    assert joint_limit_barrier(q[None], LOWER, UPPER)[0] == pytest.approx(-10 * math.log1p(eps), rel=1e-6)


def test_integrated_sub_objectives_closed_form():
    """q = a t^2 / 2 on every joint: F_alpha = sum_j |alpha|^2 dt = 6 a^2 t_f; w_c = 0.5 everywhere gives
    F_c = t_f / (0.5 + 1e-6); the Eq. 5.34 fitness is the weighted sum."""
    t = np.linspace(0.0, 2.0, 201)
    a = 0.3
    q = np.tile(0.5 * a * t[:, None] ** 2, (1, 6)) * 0.01
    sub = path_sub_objectives(q, t, LOWER, UPPER, np.full(len(t), 2.0), np.full(len(t), 0.5))
    assert sub.acceleration == pytest.approx(6 * (0.01 * a) ** 2 * 2.0, rel=1e-9)
    assert sub.condition == pytest.approx(2.0 / (0.5 + 1e-6), rel=1e-12)
    assert sub.manipulability == pytest.approx(2.0 / (2.0 + 1e-6), rel=1e-12)
    w = ObjectiveWeights()
    assert sub.fitness() == pytest.approx(0.0005 * sub.joint_limits + 0.002 * sub.acceleration
                                          + 5e-8 * sub.condition, rel=1e-12)
    assert (w.joint_limits, w.acceleration, w.condition) == (0.0005, 0.002, 5e-8)


def test_projection_onto_the_placement_constraints():
    up = np.array([0.0, 0.0, 1.0])
    axis = np.array([math.sin(2.0), 0.3, math.cos(2.0)])
    axis /= np.linalg.norm(axis)
    projected = rotate_axis_into_cone(axis, up, math.pi / 2)
    assert projected @ up == pytest.approx(0.0, abs=1e-12)  # onto the boundary of the hemisphere
    # shortest rotation: stays in the plane of axis and up
    assert np.linalg.det(np.stack([axis, up, projected])) == pytest.approx(0.0, abs=1e-12)
    inside = np.array([0.1, 0.0, 1.0]) / math.hypot(0.1, 1.0)
    np.testing.assert_array_equal(rotate_axis_into_cone(inside, up, math.pi / 2), inside)
    points = np.array([[0.0, 0.0, 0.2], [1.0, 0.0, -0.3]])
    origin = lift_above_base_plane(np.zeros(3), up, points, 0.05)
    assert np.min((points - origin) @ up) == pytest.approx(0.05)


# ---------------------------------------------------------------- parameterisation

def test_tilt_chart_round_trip_and_tilt_angle():
    rng = np.random.default_rng(3)
    for _ in range(200):
        ab = rng.uniform(-2.0, 2.0, 2)
        if np.hypot(*ab) >= math.pi - 1e-3:
            continue
        u = axis_from_tilt(*ab)
        assert math.acos(np.clip(u[2], -1, 1)) == pytest.approx(np.hypot(*ab), abs=1e-12)
        np.testing.assert_allclose(tilt_from_axis(u), ab, atol=1e-10)


def test_workpiece_pose_is_the_inverse_of_the_base_pose():
    x = np.array([0.4, -1.2, 0.3, 0.2, -0.7])
    np.testing.assert_allclose(workpiece_pose(x) @ base_pose_in_workpiece(x), np.eye(4), atol=1e-12)
    # the base origin seen from the base frame is at 0; the base z axis is u
    origin_in_base = workpiece_pose(x) @ np.r_[x[:3], 1.0]
    np.testing.assert_allclose(origin_in_base[:3], 0.0, atol=1e-12)
    np.testing.assert_allclose(base_pose_in_workpiece(x)[:3, 2], axis_from_tilt(x[3], x[4]), atol=1e-15)


def test_healpix_nside2_ring_centres():
    d = designs.healpix_directions(2)
    assert d.shape == (48, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-15)
    z, counts = np.unique(np.round(d[:, 2], 12), return_counts=True)
    np.testing.assert_allclose(z[::-1], [11 / 12, 2 / 3, 1 / 3, 0.0, -1 / 3, -2 / 3, -11 / 12], atol=1e-12)
    np.testing.assert_array_equal(counts[::-1], [4, 8, 8, 8, 8, 8, 4])
    # pixel 0 at phi = pi/4 on the first ring; pixel 4 (first of ring 2, shifted) at phi = pi/8
    assert math.atan2(d[0, 1], d[0, 0]) == pytest.approx(math.pi / 4)
    assert math.atan2(d[4, 1], d[4, 0]) == pytest.approx(math.pi / 8)
    np.testing.assert_allclose(d.sum(axis=0), 0.0, atol=1e-12)
    assert len(designs.healpix_directions(4)) == 192


# ---------------------------------------------------------------- methods on analytic functions

CENTRE = np.array([0.3, -0.2, 0.5, 0.1, -0.05])
SCALE = np.array([1.0, 1.0, 1.0, 0.5, 0.5])
STEPS = np.array([0.2, 0.2, 0.2, 0.4, 0.4])


def quadratic(X):
    """A scaled quadratic bowl with minimum 0 at CENTRE; infeasible (penalty 1e3) where z < 0."""
    X = np.atleast_2d(X)
    value = np.sum(((X - CENTRE) / SCALE) ** 2, axis=1)
    feasible = X[:, 2] > 0.0
    return np.where(feasible, value, 1e3), feasible, np.column_stack([value, (X[:, 0] - 1.0) ** 2])


X0 = np.array([0.0, 0.0, 0.3, 0.0, 0.0])


@pytest.mark.parametrize("run, tol", [
    (lambda: evolution_strategies.cma_es(quadratic, X0, STEPS, max_evaluations=3000), 1e-6),
    (lambda: local_descent.nelder_mead(quadratic, X0, STEPS, max_evaluations=3000), 1e-6),
    (lambda: local_descent.gradient_descent_fd(quadratic, X0, STEPS), 1e-6),
    (lambda: local_descent.gradient_descent_response_surface(quadratic, X0, STEPS), 1e-4),
    (lambda: evolution_strategies.mu_plus_lambda_es(quadratic, X0 + 0.1 * np.random.default_rng(0).standard_normal((25, 5)),
                                                    STEPS, generations=80), 1e-4),
])
def test_local_and_evolutionary_methods_find_the_minimum(run, tol):
    result = run()
    assert result.best_fitness < tol
    np.testing.assert_allclose(result.best_x, CENTRE, atol=math.sqrt(tol) * 3)
    assert result.n_evaluations == len(result.fitness) and result.n_feasible == int(result.feasible.sum())
    assert np.all(np.diff(result.history[:, 1]) <= 0)  # best so far never gets worse


def test_regular_sampling_evaluates_every_pair():
    positions = np.array([[0.3, -0.2, 0.5], [0.0, 0.0, -1.0]])
    directions = designs.healpix_directions(2)[:20]
    result = designs.regular_sampling(quadratic, positions, directions)
    assert result.n_evaluations == 40 and result.n_feasible == 20
    np.testing.assert_allclose(result.best_x[:3], positions[0])


def test_latin_hypercube_has_one_sample_per_stratum():
    result = designs.latin_hypercube(quadratic, np.zeros(3), np.ones(3), 50, max_tilt=0.5, seed=1)
    for axis in range(3):
        np.testing.assert_array_equal(np.sort(np.floor(result.X[:, axis] * 50)), np.arange(50))
    assert np.all(np.hypot(result.X[:, 3], result.X[:, 4]) <= 0.5 + 1e-12)


def test_pareto_mask_closed_form():
    F = np.array([[1, 5], [2, 2], [3, 1], [3, 3], [2, 2.5], [1, 5]])
    # equal rows do not dominate each other, so the repeated [1, 5] stays
    np.testing.assert_array_equal(pareto_mask(F), [True, True, True, False, False, True])


def test_mo_cma_es_returns_a_non_dominated_set():
    starts = X0 + 0.05 * np.random.default_rng(2).standard_normal((4, 5))
    result = evolution_strategies.mo_cma_es(quadratic, starts, STEPS, iterations=30)
    P = result.pareto_objectives
    assert len(P) >= 2
    assert np.all(pareto_mask(P))
    assert result.best_fitness < 0.1


def test_box_behnken_quadratic_fit_is_exact():
    design = designs.box_behnken_design(5)
    assert design.shape == (41, 5)
    rng = np.random.default_rng(4)
    A = rng.standard_normal((5, 5))
    H = A @ A.T
    g = rng.standard_normal(5)
    values = 3.0 + design @ g + 0.5 * np.einsum("ki,ij,kj->k", design, H, design)
    coefficients = np.linalg.lstsq(local_descent.quadratic_features(design), values, rcond=None)[0]
    g_fit, H_fit = local_descent.quadratic_gradient_hessian(coefficients, 5)
    np.testing.assert_allclose(g_fit, g, atol=1e-10)
    np.testing.assert_allclose(H_fit, H, atol=1e-10)


# ---------------------------------------------------------------- with the robot

@pytest.fixture(scope="module")
def hood_problem():
    from spraytaichi.paths.tool_path import raster_tool_path
    from spraytaichi.robot.placement_evaluation import PlacementProblem
    from spraytaichi.surface.mesh import Surface
    from spraytaichi.surface.shapes import make_shape

    shape = make_shape("hood_small", edge_mm=40)
    path = raster_tool_path(shape.vertices, n_poses=400, pitch_mm=100)
    return PlacementProblem(path.poses, path.times, Surface(shape.vertices, shape.faces)), path


def test_tool_path_has_the_requested_poses_and_timing():
    from spraytaichi.paths.tool_path import raster_tool_path
    from spraytaichi.surface.shapes import make_shape

    shape = make_shape("hood_small", edge_mm=40)
    path = raster_tool_path(shape.vertices, n_poses=3714, standoff_mm=200, pitch_mm=50, speed_mm_s=500)
    assert len(path.poses) == 3714
    steps = np.linalg.norm(np.diff(path.positions, axis=0), axis=1)
    # evenly spaced by arc length (shorter only where a sample step cuts a raster corner)
    assert steps.max() == pytest.approx(path.facts["pose_spacing_mm"], rel=1e-9)
    np.testing.assert_allclose(np.diff(path.times), path.facts["pose_spacing_mm"] / 500.0, rtol=1e-9)
    assert np.all(path.positions[:, 2] == pytest.approx(shape.vertices[:, 2].max() + 200))
    np.testing.assert_allclose(path.poses[:, :3, 0], np.tile([0, 0, -1.0], (3714, 1)))  # TCP x = spray axis
    np.testing.assert_allclose(path.poses[:, :3, 3], path.positions * 1e-3)


def test_a_reachable_placement_is_feasible_and_its_joint_path_follows_the_tool(hood_problem):
    from spraytaichi.robot import irb4600
    from spraytaichi.robot.evaluation_pool import PlacementEvaluator

    problem, path = hood_problem
    robot = irb4600()
    # the panel 1.3 m in front of an upright robot, 0.6 m above its base plane (base origin in P)
    x = np.array([-1.3, 0.0, -0.6, 0.0, 0.0])
    with PlacementEvaluator(problem, workers=1, robot=robot) as evaluator:
        result = evaluator.evaluate_with_path(x)
        far = evaluator.evaluate(np.array([[-6.0, 0.0, 0.0, 0.0, 0.0]]))[0]
    assert result.feasible, result.reason
    # independent check: forward kinematics of the joint path reproduces the placed tool path
    np.testing.assert_allclose(robot.tcp_fk(result.q), workpiece_pose(x) @ path.poses, atol=1e-9)
    assert result.fitness == pytest.approx(result.sub.fitness(), rel=1e-12)
    assert not far.feasible and far.reason.startswith("unreachable") and far.fitness >= 3 * problem.infeasible_floor


def test_dask_workers_evaluate_exactly_as_this_process(hood_problem):
    """Placements around a reachable one, evaluated on a 2-worker Dask LocalCluster (spawned processes,
    each with its own Taichi runtime) and in this process: the same feasibility, fitness and reasons,
    bit for bit. The problem reaches every worker once (each builds one PlacementWorker), a failure
    inside a worker comes back as one RuntimeError naming it, and the evaluator keeps working."""
    from spraytaichi.robot.evaluation_pool import PlacementEvaluator

    problem, _ = hood_problem
    rng = np.random.default_rng(3)
    X = np.array([-1.3, 0.0, -0.6, 0.0, 0.0]) + rng.normal(0.0, [0.2, 0.2, 0.2, 0.15, 0.15], (24, 5))
    with PlacementEvaluator(problem, workers=1) as local:
        expected = local.evaluate(X)
        assert local.describe() == {"backend": "in-process", "workers": 1}
    lines = []
    with PlacementEvaluator(problem, workers=2, progress=lines.append) as evaluator:
        got = evaluator.evaluate(X)
        with pytest.raises(RuntimeError, match="placement worker process failed"):
            evaluator.evaluate(np.zeros((4, 2)))
        again = evaluator.evaluate(X[:3])
        facts = evaluator.describe()
        built = evaluator.workers_built()
        copies = evaluator.problem_copies()
    assert 5 < sum(e.feasible for e in expected) < 20  # both outcomes are exercised
    assert [(e.feasible, e.fitness, e.reason) for e in got] == [(e.feasible, e.fitness, e.reason) for e in expected]
    assert [e.fitness for e in again] == [e.fitness for e in expected[:3]]
    assert evaluator.n_evaluations == 24 + 4 + 3
    # 24 placements in 8 chunks, 3 in 3; the failing batch's chunks are not counted as done
    assert facts["backend"] == "dask" and facts["workers"] == 2 and facts["local_cluster"] and facts["tasks"] == 8 + 3
    assert sorted(built.values()) == [1, 1]  # one PlacementWorker per worker process
    # the broadcast problem stays on both workers (dask's active memory manager would drop one copy within 2 s)
    assert copies == 2
    assert lines[0].startswith("dask: a local cluster at tcp://") and "dashboard http://" in lines[0]


def test_an_existing_scheduler_evaluates_exactly_as_this_process_and_stays_up(hood_problem, monkeypatch):
    """--scheduler / compute.scheduler: an evaluator on a cluster it did not start (here an in-process
    one) gives the same evaluations, releases its workers' state when it closes and leaves the cluster
    running; an address nobody listens on is one DeviceError naming it."""
    from distributed import Client, LocalCluster

    from spraytaichi.compute import cluster as cluster_module
    from spraytaichi.errors import DeviceError
    from spraytaichi.robot import evaluation_pool
    from spraytaichi.robot.evaluation_pool import PlacementEvaluator

    problem, _ = hood_problem
    rng = np.random.default_rng(5)
    X = np.array([-1.3, 0.0, -0.6, 0.0, 0.0]) + rng.normal(0.0, [0.2, 0.2, 0.2, 0.15, 0.15], (6, 5))
    with PlacementEvaluator(problem, workers=1) as local:
        expected = local.evaluate(X)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as existing:
        with PlacementEvaluator(problem, scheduler=existing.scheduler_address) as evaluator:
            got = evaluator.evaluate(X)
            facts = evaluator.describe()
            assert evaluation_pool.built_workers() == 1  # the in-process worker holds this evaluator's worker
        assert evaluation_pool.built_workers() == 0
        with Client(existing.scheduler_address) as client:  # still up
            assert len(client.scheduler_info()["workers"]) == 1
    assert [(e.feasible, e.fitness, e.reason) for e in got] == [(e.feasible, e.fitness, e.reason) for e in expected]
    # 6 placements in 4 chunks (4 per worker, one worker)
    assert facts["scheduler"] == existing.scheduler_address and not facts["local_cluster"] and facts["tasks"] == 4
    monkeypatch.setattr(cluster_module, "CONNECT_TIMEOUT_S", 1)
    with pytest.raises(DeviceError, match="cannot connect to the Dask scheduler at 'tcp://127.0.0.1:9'"):
        PlacementEvaluator(problem, scheduler="tcp://127.0.0.1:9")


def test_a_batch_is_cut_into_chunks_of_at_most_128_placements_and_4_per_worker():
    from spraytaichi.robot.evaluation_pool import chunk_count

    assert [chunk_count(n, 2) for n in (1, 3, 8, 24, 1024, 1025, 2504, 4096)] == [1, 3, 8, 8, 8, 9, 20, 32]
    assert chunk_count(4096, 16) == 64 and chunk_count(6, 1) == 4
    for workers in (1, 2, 3, 16):
        for n in range(1, 9000, 97):
            k = chunk_count(n, workers)
            assert 1 <= k <= n and -(-n // k) <= max(128, -(-n // (4 * workers)))
            assert k >= min(n, 4 * workers)


def test_evaluators_share_one_cluster_one_after_another(hood_problem):
    """Two evaluators on one EvaluationCluster (an existing in-process cluster here): both evaluate as this
    process does, the cluster is described once, each evaluator releases its worker state when it closes,
    and the cluster stays up for the next one (and after the EvaluationCluster closes)."""
    from distributed import Client, LocalCluster

    from spraytaichi.robot import evaluation_pool
    from spraytaichi.robot.evaluation_pool import EvaluationCluster, PlacementEvaluator, evaluation_cluster

    problem, _ = hood_problem
    rng = np.random.default_rng(7)
    X = np.array([-1.3, 0.0, -0.6, 0.0, 0.0]) + rng.normal(0.0, [0.2, 0.2, 0.2, 0.15, 0.15], (5, 5))
    with PlacementEvaluator(problem, workers=1) as local:
        expected = [(e.feasible, e.fitness, e.reason) for e in local.evaluate(X)]
    with evaluation_cluster(workers=1) as none:
        assert none is None  # one worker, no scheduler: in this process
    lines = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as existing:
        with EvaluationCluster(scheduler=existing.scheduler_address, progress=lines.append) as cluster:
            for _ in range(2):
                with PlacementEvaluator(problem, cluster=cluster, progress=lines.append) as evaluator:
                    got = [(e.feasible, e.fitness, e.reason) for e in evaluator.evaluate(X)]
                    assert evaluation_pool.built_workers() == 1 and evaluator.describe()["tasks"] == 4
                assert got == expected
                assert evaluation_pool.built_workers() == 0
        with Client(existing.scheduler_address) as client:  # still up
            assert len(client.scheduler_info()["workers"]) == 1
        address = existing.scheduler_address
    assert len(lines) == 1 and lines[0].startswith(f"dask: the cluster at {address} with 1 worker(s)")


def test_projection_is_applied_before_evaluation(hood_problem):
    problem, _ = hood_problem
    x = np.array([2.0, 0.0, 0.5, 0.0, 1.8])  # tilted past the hemisphere and the workpiece below the base
    assert len(problem.violated(x)) == 2
    used = problem.project(x)
    assert problem.violated(used) == []
    assert np.hypot(used[3], used[4]) == pytest.approx(math.pi / 2)


@pytest.mark.slow
def test_no_feasible_placement_is_a_result(tmp_path, capsys):
    """A part larger than the reach: the task reports the closest candidate, it does not raise; the
    command line ends normally and says so."""
    import json

    import yaml

    from spraytaichi.cli import main

    scene = {"name": "too-large", "workpiece": {"shape": "hood_large", "size_mm": [6000, 6000], "edge_mm": 300},
             "target": {"kind": "constant", "thickness_mm": 0.02},
             "tasks": [{"placement": {"grid": [6, 6, 5], "methods": ["lhs"], "budgets": {"lhs_samples": 40},
                                      "tool_path": {"n_poses": 200, "pitch_mm": 600}, "workers": 1,
                                      "images": False}}]}
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(scene))
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert "task 1 placement: no feasible placement" in capsys.readouterr().out
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    task = report["tasks"][0]
    assert task["result"] == "no feasible placement"
    assert task["closest_candidate"]["x"] is not None
    assert task["closest_candidate"]["violated"].startswith("unreachable")
    assert (tmp_path / "out" / "01_placement" / "methods.csv").is_file()


@pytest.mark.slow
def test_reduced_small_hood_table_run(tmp_path):
    """A reduced Table 5.1 run: coarse grid, small budgets. The best placement must be confirmed by the
    exact pybullet check at every tool pose, its joint trajectory must reproduce the tool path, and the
    local methods must not end worse than the sampling start they were given."""
    import csv

    import yaml

    from spraytaichi.robot import irb4600
    from spraytaichi.runner import run_scene

    scene = {"name": "hood-small-reduced", "workpiece": {"shape": "hood_small", "edge_mm": 40},
             "target": {"kind": "constant", "thickness_mm": 0.02},
             "tasks": [{"placement": {"grid": [8, 8, 6], "tool_path": {"n_poses": 600, "pitch_mm": 100},
                                      "methods": ["lhs", "cma_es", "nelder_mead"], "workers": 2, "images": False,
                                      "budgets": {"lhs_samples": 400, "cma_max_evaluations": 200,
                                                  "cma_design_samples": 0,  # CMA-ES from the LHS start
                                                  "nelder_mead_max_evaluations": 80}}}]}
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(scene))
    report = run_scene(path, tmp_path / "out", quiet=True)
    task = report["tasks"][0]
    assert task["result"] == "feasible"
    rows = {row["key"]: row for row in task["methods"]}
    assert rows["cma_es"]["fitness"] <= rows["lhs"]["fitness"]
    assert rows["nelder_mead"]["fitness"] <= rows["lhs"]["fitness"]
    assert task["best"]["fitness"] == pytest.approx(min(row["fitness"] for row in task["methods"]), rel=0.05)
    with open(tmp_path / "out" / "01_placement" / "trajectory.csv") as handle:
        table = np.array([[float(v) for v in row.values()] for row in csv.DictReader(handle)])
    q = table[:, 1:7]
    tcp = irb4600().tcp_fk(q)
    np.testing.assert_allclose(tcp[:, :3, 3], table[:, 7:10], atol=1e-8)
    assert (tmp_path / "out" / "01_placement" / "SprayPath.mod").is_file()


# ---------------------------------------------------------------- fast evaluator: exact equivalents

def _reference_nearest_walk(robot, solutions, max_step):
    """The pose-by-pose nearest-configuration walk (the loop `nearest_tracks` replaces), as reference."""
    from spraytaichi.robot.joint_path import fit_wrist_turns

    n, turn = len(solutions), 2.0 * np.pi
    start = np.flatnonzero(~np.isnan(solutions[0]).any(axis=1))
    current = solutions[0, start].copy()
    paths = np.full((n, len(start), 6), np.nan)
    paths[0] = current
    alive = np.ones(len(start), bool)
    jumped = {}
    for i in range(1, n):
        ok = ~np.isnan(solutions[i]).any(axis=1)
        cand = np.broadcast_to(solutions[i][ok], (len(start), ok.sum(), 6)).copy()
        for j in (3, 5):
            cand[..., j] += turn * np.round((current[:, None, j] - cand[..., j]) / turn)
        distance = np.abs(cand - current[:, None, :]).max(axis=2)
        best = np.argmin(distance, axis=1)
        jump = distance[np.arange(len(start)), best] > max_step
        for t in np.flatnonzero(alive & jump):
            jumped[int(start[t])] = i
        alive &= ~jump
        current = cand[np.arange(len(start)), best]
        paths[i] = current
    tracks = {int(start[t]): fit_wrist_turns(robot, paths[:, t], None) for t in np.flatnonzero(alive)}
    return {b: q for b, q in tracks.items() if q is not None}, jumped


def test_vectorised_nearest_tracks_equal_the_pose_by_pose_walk():
    """A path through the wrist singularity q5 = 0 (the IK labels swap there, so tracking is needed)
    winding joint 6 by more than a turn; also one with a jump. Same tracks to the bit, same failures."""
    from spraytaichi.robot import irb4600
    from spraytaichi.robot.joint_path import nearest_tracks

    robot = irb4600()
    s = np.linspace(0.0, 1.0, 300)
    q = np.column_stack([0.3 * s, 0.2 + 0.1 * s, -0.4 + 0.2 * s, 0.5 + 0.3 * s, -0.3 + 0.6 * s, -2.5 + 7.0 * s])
    solutions = robot.ik(robot.fk(q))
    tracks, failure = nearest_tracks(robot, solutions, np.pi / 2, None)
    reference, jumped = _reference_nearest_walk(robot, solutions, np.pi / 2)
    assert tracks.keys() == reference.keys() and len(tracks) >= 1
    for branch in tracks:
        np.testing.assert_array_equal(tracks[branch], reference[branch])
    # the original configuration is one of the tracks (up to whole turns of joints 4 and 6)
    assert any(np.allclose(np.cos(t - q), 1.0, atol=1e-12) for t in tracks.values())
    assert {b: i for b, (i, reason) in failure.items() if reason == "joint jump"} == jumped
    q_jump = q.copy()
    q_jump[150:, 1] += 2.0  # a jump no branch can follow
    solutions = robot.ik(robot.fk(q_jump))
    tracks, failure = nearest_tracks(robot, solutions, np.pi / 2, None)
    reference, jumped = _reference_nearest_walk(robot, solutions, np.pi / 2)
    assert tracks == reference == {}
    assert {b: i for b, (i, reason) in failure.items() if reason == "joint jump"} == jumped
    assert set(jumped.values()) == {150}


def test_frame_jacobian_and_manipulability_helpers_equal_the_public_api():
    """The batch helpers used in the loop agree with joint_frames / jacobian / det / eigvalsh to 1e-12."""
    from spraytaichi.robot import irb4600
    from spraytaichi.robot.objectives import jacobian_measures, jacobian_measures_numpy

    robot = irb4600()
    q = np.random.default_rng(5).uniform(robot.lower, robot.upper, (2000, 6))
    frames = robot.joint_frames(q)
    R, o = robot.frame_rotations_origins(q)
    np.testing.assert_allclose(R, frames[..., :3, :3], atol=1e-12)
    np.testing.assert_allclose(o, frames[..., :3, 3], atol=1e-12)
    J = robot.jacobian(q)
    np.testing.assert_allclose(robot.jacobian_from_frames(R, o), J, atol=1e-12)
    np.testing.assert_allclose(robot.manipulability_from_frames(R, o), np.abs(np.linalg.det(J)), atol=1e-12)
    for measures in (jacobian_measures, jacobian_measures_numpy):  # the Taichi kernel and its numpy reference
        w_m, w_c = measures(robot, q)
        np.testing.assert_allclose(w_m, robot.manipulability(q), atol=1e-12)
        np.testing.assert_allclose(w_c, robot.condition(q), rtol=1e-6, atol=1e-9)  # eigenvalues of J^T J vs SVD


def test_kernel_condition_number_near_singular_configurations():
    """The kernel's sigma_min / sigma_max (Householder + Newton on the extreme eigenvalues of J^T J) against
    numpy's SVD of J, near the wrist singularity (q5 -> 0), the elbow singularity (wrist centre in the
    plane of axes 2 and 3) and the shoulder singularity (wrist centre on the axis of joint 1): the error
    stays at the round-off of J^T J (about 1e-8 in sigma_min / sigma_max), and at the exact wrist
    singularity the measure is 0 to that round-off."""
    from spraytaichi.robot import irb4600
    from spraytaichi.robot.objectives import jacobian_measures

    robot = irb4600()
    rng = np.random.default_rng(11)
    q = rng.uniform(0.5 * robot.lower, 0.5 * robot.upper, (3000, 6))
    elbow = -math.atan2(robot.a2, robot.c3)  # q3 that stretches the arm (axis 3, joint 4 and wrist in line)
    for column, values in ((4, rng.normal(0.0, 1e-3, 3000)), (2, elbow + rng.normal(0.0, 1e-4, 3000))):
        near = q.copy()
        near[:, column] = values
        _, w_c = jacobian_measures(robot, near)
        expected = robot.condition(near)
        assert expected.min() < 1e-3  # the configurations are close to singular
        np.testing.assert_allclose(w_c, expected, rtol=1e-6, atol=1e-8)
    at_wrist_singularity = q[:10].copy()
    at_wrist_singularity[:, 4] = 0.0
    w_m, w_c = jacobian_measures(robot, at_wrist_singularity)
    assert np.all(w_c < 1e-7) and np.all(w_m < 1e-12)


def _brute_force_collisions(clearance, robot, q, base_in_workpiece):
    """Every sphere looked up at its nearest grid node (the plain definition of SphereClearance)."""
    frames = robot.joint_frames(q)
    collides = (q[:, 2] < clearance.q3_range[0]) | (q[:, 2] > clearance.q3_range[1])
    for k in range(len(q)):
        for link, c, r in zip(clearance.links, clearance.centres, clearance.radii):
            T = np.eye(4) if link < 0 else frames[k, link]
            p = T[:3, :3] @ c + T[:3, 3]
            if link >= 1 and p[2] < r:
                collides[k] = True
            w = base_in_workpiece[:3, :3] @ p + base_in_workpiece[:3, 3]
            i = np.rint((w - clearance.grid_origin) / clearance.spacing).astype(int)
            if np.all(i >= 0) and np.all(i < clearance.distance.shape) and clearance.distance[tuple(i)] < r + clearance.margin:
                collides[k] = True
    return collides


def test_culled_sphere_collisions_equal_testing_every_sphere(hood_problem):
    from spraytaichi.robot import irb4600

    problem, _ = hood_problem
    robot = irb4600()
    rng = np.random.default_rng(7)
    base = base_pose_in_workpiece(np.array([-1.3, 0.0, -0.6, 0.0, 0.0]))
    q = rng.uniform(robot.lower, robot.upper, (600, 6))
    q[:, 3:] *= 0.3
    got = problem.clearance.collisions(robot, q, base)  # the Taichi kernel
    expected = _brute_force_collisions(problem.clearance, robot, q, base)
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(problem.clearance.reference_collisions(robot, q, base), expected)
    assert 50 < expected.sum() < 550  # both outcomes are exercised
    # one placement per row (as the pre-filter asks): rows with the base far away never collide
    bases = np.stack([base, base_pose_in_workpiece(np.array([-9.0, 0.0, -0.6, 0.0, 0.0]))])[rng.integers(0, 2, len(q))]
    per_row = problem.clearance.collisions(robot, q, bases)
    np.testing.assert_array_equal(per_row, problem.clearance.reference_collisions(robot, q, bases))
    far = bases[:, 0, 3] < -5.0
    np.testing.assert_array_equal(per_row[~far], expected[~far])
    np.testing.assert_array_equal(per_row[far], _brute_force_collisions(problem.clearance, robot, q[far], bases[far][0]))


def test_prefilter_rejects_only_what_the_full_evaluation_rejects(hood_problem):
    """Regular sampling on a small grid: every candidate evaluated in full (pre-filter bypassed) and with
    the pre-filter. A rejected candidate must be infeasible in the full evaluation, the others identical."""
    from spraytaichi.robot.placement_evaluation import PlacementWorker

    problem, _ = hood_problem
    worker = PlacementWorker(problem)
    axes = [np.linspace(-1.9, -0.5, 5), np.linspace(-0.8, 0.8, 4), np.linspace(-1.2, 0.2, 4)]
    positions = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    directions = designs.healpix_directions(2)
    tilts = tilts_from_directions(directions[directions[:, 2] >= 0][::3])
    X = np.concatenate([np.column_stack([positions, np.repeat(t[None], len(positions), axis=0)]) for t in tilts])
    with_filter = worker.evaluate(X)
    full = [worker.evaluate_reachable(x, problem.project(x), False, False) for x in X]
    rejected = np.array([r.reason.startswith("unreachable: a tool pose") or "pre-check" in r.reason for r in with_filter])
    assert rejected.sum() > 20 and (~rejected).sum() > 20
    for fast, slow, was_rejected in zip(with_filter, full, rejected):
        if was_rejected:
            assert not slow.feasible and slow.fitness >= problem.infeasible_floor
        else:
            assert (fast.feasible, fast.fitness) == (slow.feasible, slow.fitness)
    assert sum(r.feasible for r in full) > 5


def test_distinct_starts_keep_their_distance():
    X = np.array([[0.0, 0, 0, 0, 0], [0.1, 0, 0, 0, 0], [1.0, 0, 0, 0, 0], [3.0, 0, 0, 0, 0], [1.05, 0, 0, 0, 0]])
    fitness = np.array([1.0, 0.5, 2.0, 0.1, 0.2])
    feasible = np.array([True, True, True, False, True])
    starts = evolution_strategies.distinct_starts(X, fitness, feasible, 3, np.ones(5), 0.5)
    # by fitness: 0.2 (x=1.05), 0.5 (x=0.1), 1.0 (x=0 is 0.1 from x=0.1: skipped), 2.0 (x=1, too close)
    np.testing.assert_array_equal(starts[:, 0], [1.05, 0.1])


def two_basins(X):
    """The global minimum 0 at CENTRE and a local one, 0.3, at CENTRE + 1.5 e_0 (infeasible where z < 0)."""
    X = np.atleast_2d(X)
    near = np.sum(((X - CENTRE) / (0.5 * SCALE)) ** 2, axis=1)
    far = 0.3 + np.sum(((X - CENTRE - np.r_[1.5, 0, 0, 0, 0]) / SCALE) ** 2, axis=1)
    value = np.minimum(near, far)
    feasible = X[:, 2] > 0.0
    return np.where(feasible, value, 1e3), feasible, value[:, None]


def test_cma_es_restarts_find_the_global_basin_and_count_the_design():
    """From the best design point alone CMA-ES ends in the local basin (for this seed); restarted from
    distinct good design points it finds the global minimum. The design's evaluations are counted."""
    lower, upper = CENTRE[:3] - np.r_[1.0, 1.0, 0.4], CENTRE[:3] + np.r_[2.2, 1.0, 1.0]
    steps = 0.25 * STEPS
    result = evolution_strategies.cma_es_restarts(two_basins, lower, upper, steps, design_samples=1000, starts=6,
                                                  separation=10.0, first_round=60, max_evaluations=3000,
                                                  max_tilt=0.6, seed=2)
    assert result.best_fitness < 1e-6
    np.testing.assert_allclose(result.best_x, CENTRE, atol=1e-3)
    assert result.n_evaluations == len(result.fitness) <= 3000
    assert np.all(np.diff(result.history[:, 1]) <= 0)
    design_best = result.X[np.argmin(result.fitness[:1000])]
    plain = evolution_strategies.cma_es(two_basins, design_best, steps, max_evaluations=3000, seed=2)
    assert plain.best_fitness == pytest.approx(0.3, abs=1e-6)


# ---------------------------------------------------------------- infeasible placements (issue 14, item 5)

def _brute_force_penetration(clearance, robot, q, base_in_workpiece):
    """The plain definition of SphereClearance.penetration_depths: every sphere at its nearest grid node."""
    frames = robot.joint_frames(q)
    depth = np.maximum(clearance.q3_range[0] - q[:, 2], q[:, 2] - clearance.q3_range[1]).clip(0.0, None)
    for k in range(len(q)):
        for link, c, r in zip(clearance.links, clearance.centres, clearance.radii):
            T = np.eye(4) if link < 0 else frames[k, link]
            p = T[:3, :3] @ c + T[:3, 3]
            if link >= 1:
                depth[k] = max(depth[k], r - p[2])
            w = base_in_workpiece[:3, :3] @ p + base_in_workpiece[:3, 3]
            i = np.rint((w - clearance.grid_origin) / clearance.spacing).astype(int)
            if np.all(i >= 0) and np.all(i < clearance.distance.shape):
                depth[k] = max(depth[k], r + clearance.margin - float(clearance.distance[tuple(i)]))
    return depth.clip(0.0, None)


def test_penetration_depth_is_positive_exactly_where_the_sphere_model_collides(hood_problem):
    from spraytaichi.robot import irb4600

    problem, _ = hood_problem
    robot = irb4600()
    rng = np.random.default_rng(11)
    base = base_pose_in_workpiece(np.array([-1.3, 0.0, -0.6, 0.0, 0.0]))
    q = rng.uniform(robot.lower, robot.upper, (300, 6))
    q[:, 3:] *= 0.3
    depth = problem.clearance.penetration_depths(robot, q, base)
    np.testing.assert_allclose(depth, _brute_force_penetration(problem.clearance, robot, q, base), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(depth > 0, problem.clearance.reference_collisions(robot, q, base))
    assert 30 < (depth > 0).sum() < 270 and depth.max() > 0.1


def test_feasible_fitness_bound_is_reached_by_the_worst_continuous_track():
    """The acceleration bound of feasible_fitness_bound is what a track stepping +-max_step on every joint
    at every sample gives (|alpha| = 2 max_step / (h0 h1)); any other continuous track stays below."""
    from spraytaichi.robot.objectives import (
        ObjectiveWeights,
        feasible_fitness_bound,
        joint_accelerations,
        joint_limit_barrier,
        time_weights,
    )

    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.005, 0.02, 200))
    step = np.pi / 2
    saw = np.where(np.arange(200) % 2 == 0, 0.0, step)[:, None] * np.ones(6)
    dt = time_weights(times)
    only_accel = ObjectiveWeights(joint_limits=0.0, acceleration=1.0, condition=0.0)
    worst = float(np.sum(joint_accelerations(saw, times) ** 2, axis=1) @ dt)
    assert worst == pytest.approx(feasible_fitness_bound(only_accel, times, step), rel=1e-12)
    smooth = np.cumsum(rng.uniform(-step, step, (200, 6)), axis=0)
    assert float(np.sum(joint_accelerations(smooth, times) ** 2, axis=1) @ dt) < worst
    # the barrier: joints at their limits stay below the bound
    lower, upper = -np.ones(6), np.ones(6)
    only_barrier = ObjectiveWeights(joint_limits=1.0, acceleration=0.0, condition=0.0)
    at_limits = np.tile(upper, (200, 1))
    assert float(joint_limit_barrier(at_limits, lower, upper) @ dt) <= feasible_fitness_bound(only_barrier, times, step)


def test_infeasible_placements_rank_after_every_feasible_one_and_slope_towards_reach(hood_problem):
    """Placements on a line from a reachable one out to 6 m: every feasible fitness lies below the floor,
    every infeasible one above it, and the unreachable ones get worse the farther out they are."""
    from spraytaichi.robot.placement_evaluation import PlacementWorker, violation

    problem, _ = hood_problem
    worker = PlacementWorker(problem)
    X = np.array([[x, 0.0, -0.6, 0.0, 0.0] for x in np.linspace(-1.3, -6.0, 12)])
    results = worker.evaluate(X)
    feasible = np.array([r.feasible for r in results])
    fitness = np.array([r.fitness for r in results])
    assert feasible[0] and not feasible[-1]
    assert fitness[feasible].max() < problem.infeasible_floor <= fitness[~feasible].min()
    unreachable = np.array([r.reason.startswith("unreachable") for r in results])
    assert unreachable.sum() >= 8
    assert np.all(np.diff(fitness[unreachable]) > 0)
    # the order of the kinds: any collision < any broken track < any unreachable placement
    assert violation("collision", 10.0) < violation("track", 0.0) < violation("track", 1.0) < violation("unreachable", 0.0)
    assert violation("unreachable", 1.0, 0.5) < violation("unreachable", 1.0, 2.0) <= 3.0
    with pytest.raises(ValueError, match="unknown infeasibility kind"):
        violation("beyond", 1.0)
