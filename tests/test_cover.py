"""Gun configuration cover (issue 3): objective, Jacobian, LM, scene task, bad input."""

import json
import math
import time
import warnings

import numpy as np
import pytest

from spraytaichi.compute import deposition_kernels
from spraytaichi.cover import CoverError, CoverOptions, CoverProblem, CoverWarning, CoverWeights, plan_cover
from spraytaichi.cover.layout import gun_interpolation_matrix
from spraytaichi.deposition.gun import GunModel
from spraytaichi.deposition.targets import gaussian_target
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.resample import resample_uniform
from spraytaichi.surface.shapes import make_shape


def _surface(name="saddle", size=60.0, edge=4.0):
    shape = make_shape(name, edge_mm=edge, size_mm=(size, size))
    return Surface(shape.vertices, shape.faces, given_normals=shape.normals, name=name)


@pytest.fixture(scope="module")
def small_problem(taichi_cpu):
    surface = _surface("saddle", 60.0)
    gun = GunModel(sticking="cos_power", sticking_exponent=1.5)
    guns = resample_uniform(surface.vertices, surface.faces, surface.vertex_normals, 6.0, seed=3)
    ptr, ids = deposition_kernels.cone_pairs(guns.points + 130.0 * guns.normals, -guns.normals, surface.vertices,
                                             surface.vertex_normals, math.cos(gun.opening_angle))
    target = gaussian_target(surface.vertices, 0.1, 0.05, 20.0)
    weight = np.ones(len(target))
    weight[::7] = 0.0
    problem = CoverProblem(gun=gun, gun_base=guns.points, gun_axis=guns.normals, gun_area=guns.areas,
                           sample_pos=surface.vertices, sample_normal=surface.vertex_normals, target=target,
                           sample_weight=weight, sample_ptr=ptr, pair_gun=ids,
                           interpolation=gun_interpolation_matrix(guns.points, guns.normals),
                           weights=CoverWeights(1.0, 20.0, 20.0, 0.008), d_s=100.0, v_s=1500.0)
    rng = np.random.default_rng(1)
    n = problem.n
    x = np.concatenate([rng.uniform(70, 110, n), rng.uniform(5e-4, 1e-3, n)])
    return problem, x


def test_residual_matches_the_equations(small_problem):
    """Zhat of Eq. 2.13-2.22 against a direct numpy evaluation with the reference flux."""
    problem, x = small_problem
    n, m_all = problem.n, len(problem.target)
    d, t = x[:n], x[n:]
    gun = problem.gun
    q = problem.gun_base + problem.gun_axis * d[:, None]
    f = gun.flux(q[problem.pair_gun], -problem.gun_axis[problem.pair_gun], problem.sample_pos[problem.pair_sample],
                 problem.sample_normal[problem.pair_sample])
    h = np.bincount(problem.pair_sample, f * gun.flow * t[problem.pair_gun] / problem.rho[problem.pair_gun], minlength=m_all)
    w = problem.sample_weight
    m = w.sum()
    h_mean = np.sum(w * problem.target) / m
    W = problem.interpolation
    expected = np.concatenate([
        np.sqrt(1.0 / m) * w * (problem.target - h) / h_mean,
        np.sqrt(20.0 * problem.rho / n) * (d - W @ d) / 100.0,
        np.sqrt(20.0 * problem.rho / n) * (1 / t - W @ (1 / t)) / 1500.0,
        np.sqrt(0.008 / n) * (d - 100.0) / 100.0,
    ])
    r, _, _ = problem.residual(x)
    assert r.shape == (m_all + 3 * n,)
    np.testing.assert_allclose(r, expected, rtol=1e-5, atol=1e-6 * np.abs(expected).max())  # Theta is tabulated in the kernel
    assert abs(problem.objective(x) - expected @ expected) < 1e-6 * (expected @ expected)


def test_jacobian_matches_finite_differences(small_problem):
    problem, x = small_problem
    n = problem.n
    r, jac, _ = problem.residual(x)
    rng = np.random.default_rng(2)
    for block in ("d", "t", "both"):
        v = np.zeros(2 * n)
        if block in ("d", "both"):
            v[:n] = rng.normal(size=n)
        if block in ("t", "both"):
            v[n:] = rng.normal(size=n) * 1e-4
        h = 1e-4
        fd = (problem.residual(x + h * v, jacobian=False)[0] - problem.residual(x - h * v, jacobian=False)[0]) / (2 * h)
        analytic = jac @ v
        assert np.linalg.norm(analytic - fd) < 2e-4 * np.linalg.norm(fd), block
    # single columns, including a distance column
    for k in (0, n // 2, n + 3):
        e = np.zeros(2 * n)
        e[k] = 1e-3 if k < n else 1e-8
        fd = (problem.residual(x + e, jacobian=False)[0] - problem.residual(x - e, jacobian=False)[0]) / (2 * e[k])
        col = jac[:, k].toarray().ravel()
        assert np.linalg.norm(col - fd) < 1e-3 * np.linalg.norm(fd) + 1e-12


def test_interpolation_rows_are_normalised_and_linear_exact(taichi_cpu):
    surface = _surface("plane", 80.0)
    pts = resample_uniform(surface.vertices, surface.faces, surface.vertex_normals, 4.0, seed=0)
    W = gun_interpolation_matrix(pts.points, pts.normals)
    np.testing.assert_allclose(np.asarray(W.sum(axis=1)).ravel(), 1.0)
    assert (W.data > 0).all() and W.diagonal().max() == 0
    inner = np.abs(pts.points[:, :2]).max(axis=1) < 30
    linear = pts.points @ np.array([0.3, -0.7, 0.0]) + 2.0
    assert np.abs((W @ linear - linear)[inner]).max() < 1e-9 * 0 + 1e-6


def test_plan_cover_small_plane_converges(taichi_cpu):
    surface = _surface("plane", 80.0)
    target = gaussian_target(surface.vertices, 0.1, 0.05, 40.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverWarning)
        result = plan_cover(surface, GunModel(), target, CoverOptions(max_iterations=8))
    m = result.metrics
    assert m["initial_rmse_percent"] > 2.0
    assert m["rmse_percent"] < 0.4 and m["max_percent"] < 1.5
    assert all(b["cost"] <= a["cost"] for a, b in zip(result.history, result.history[1:]))
    assert (result.distance >= 50).all() and (result.distance <= 130).all() and (result.time_density > 0).all()
    assert m["n_guns_beyond_boundary"] > 0
    np.testing.assert_allclose(result.position, result.base + result.axis * result.distance[:, None])


TABLE_2_1 = {  # thesis Table 2.1: rmse %, max % for a Gaussian-plus-constant target
    "plane": (0.017, 0.068), "saddle": (0.021, 0.066), "cylinder": (0.017, 0.089), "sphere": (0.012, 0.049),
    "interior_cylinder": (0.015, 0.108), "interior_sphere": (0.017, 0.115),
}


@pytest.mark.slow
@pytest.mark.parametrize("shape", list(TABLE_2_1))
def test_table_2_1(taichi_cpu, shape):
    """Thesis Table 2.1 with its weights (1, 20, 20, 0.008), gamma 18.33 deg, V_T 300, the default Gaussian
    profile (sigma = gamma / 4) and the target 0.1 + 0.05 exp(-r^2 / (2 * 40^2)) mm on 200 x 200 mm
    patches (edge 4 mm). Measured on 2026-12-14: rmse 0.0109-0.0134 %, max 0.040-0.049 %."""
    make = make_shape(shape, edge_mm=4.0)
    surface = Surface(make.vertices, make.faces, given_normals=make.normals, name=shape)
    target = gaussian_target(surface.vertices, 0.1, 0.05, 40.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverWarning)
        result = plan_cover(surface, GunModel(), target, CoverOptions())
    m = result.metrics
    rmse_bar, max_bar = TABLE_2_1[shape]
    assert m["rmse_percent"] <= rmse_bar and m["max_percent"] <= max_bar, (m["rmse_percent"], m["max_percent"])
    assert m["initial_rmse_percent"] > 10.0  # the optimisation, not the start, reaches the bar


# ----- bad input -----

def test_bad_targets(taichi_cpu):
    surface = _surface("plane", 40.0)
    with pytest.raises(CoverError, match="zero everywhere"):
        plan_cover(surface, GunModel(), np.zeros(surface.n_vertices))
    with pytest.raises(CoverError, match="negative"):
        plan_cover(surface, GunModel(), np.full(surface.n_vertices, -0.1))
    with pytest.raises(CoverError, match="NaN"):
        plan_cover(surface, GunModel(), np.full(surface.n_vertices, np.nan))


def test_target_only_inside_the_excluded_band(taichi_cpu):
    """A target that is positive only where the error does not count leaves nothing to optimise."""
    surface = _surface("plane", 60.0)
    target = np.where(np.abs(surface.vertices[:, :2]).max(axis=1) > 25.0, 0.1, 0.0)
    with pytest.raises(CoverError, match="zero at every sample whose error counts"):
        plan_cover(surface, GunModel(), target, CoverOptions(boundary="exclude_band", boundary_width_mm=10.0))


def test_bad_distances_and_spacing(taichi_cpu):
    with pytest.raises(CoverError, match="larger than max"):
        CoverOptions(min_mm=140, max_mm=130)
    with pytest.raises(CoverError, match="outside"):
        CoverOptions(desired_mm=40)
    surface = _surface("plane", 40.0)
    with pytest.raises(CoverError, match="larger than the part"):
        plan_cover(surface, GunModel(), np.full(surface.n_vertices, 0.1), CoverOptions(spacing_mm=500))


def test_guns_that_see_nothing(taichi_cpu):
    """Two plates facing each other 20 mm apart: every gun (50-130 mm off its plate) is behind the other plate."""
    shape = make_shape("plane", edge_mm=4.0, size_mm=(40, 40))
    top = shape.vertices + np.array([0.0, 0.0, 20.0])
    vertices = np.vstack([shape.vertices, top])
    faces = np.vstack([shape.faces, shape.faces[:, ::-1] + len(shape.vertices)])
    normals = np.vstack([shape.normals, -shape.normals])
    plates = Surface(vertices, faces, given_normals=normals)
    with pytest.warns(CoverWarning) as caught:
        result = plan_cover(plates, GunModel(), np.full(plates.n_vertices, 0.1),
                            CoverOptions(max_iterations=1, boundary="none"))
    text = " ".join(str(w.message) for w in caught)
    assert "reach no sample" in text and "were dropped" in text and "reached by no gun" in text
    assert np.isfinite(result.heights).all() and result.metrics["n_guns"] < 200


def test_exclude_band_reported(taichi_cpu):
    surface = _surface("plane", 80.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverWarning)
        result = plan_cover(surface, GunModel(), np.full(surface.n_vertices, 0.1),
                            CoverOptions(boundary="exclude_band", boundary_width_mm=15, max_iterations=3))
    m = result.metrics
    assert m["boundary"] == "exclude_band" and m["n_guns_beyond_boundary"] == 0
    assert 0 < m["n_samples_in_error"] < m["n_samples"]


# ----- scene task -----

def test_scene_cover_task(tmp_path, taichi_cpu):
    from spraytaichi.errors import SceneError
    from spraytaichi.runner import run_scene
    from spraytaichi.scene import parse_scene

    base = {"name": "c", "workpiece": {"shape": "plane", "size_mm": [50, 50], "edge_mm": 4},
            "target": {"kind": "gaussian", "base_mm": 0.1, "peak_mm": 0.05, "sigma_mm": 30}}
    with pytest.raises(SceneError, match=r"tasks.0.cover.distance_mm: .*min \(140.0 mm\) must not exceed max"):
        parse_scene({**base, "tasks": [{"cover": {"distance_mm": {"min": 140, "max": 130}}}]})
    with pytest.raises(SceneError, match="tasks.0.cover.spacing: unknown key"):
        parse_scene({**base, "tasks": [{"cover": {"spacing": 4}}]})
    import yaml

    scene_file = tmp_path / "scene.yaml"
    scene_file.write_text(yaml.safe_dump({**base, "tasks": [{"cover": {"max_iterations": 3}}],
                                          "output": {"images": ["convergence"]}}))
    start = time.perf_counter()
    report = run_scene(scene_file, tmp_path / "out", quiet=True)
    wall = time.perf_counter() - start
    task = report["tasks"][0]
    m = task["metrics"]
    out = tmp_path / "out" / "01_cover"
    header = (out / "cover.csv").read_text().splitlines()[0]
    assert header.startswith("base_x_mm,base_y_mm,base_z_mm,dir_x,dir_y,dir_z,distance_mm,time_density_s_mm2,spray_time_s")
    guns = np.loadtxt(out / "cover.csv", delimiter=",", skiprows=1, ndmin=2)
    coating = np.loadtxt(out / "coating.csv", delimiter=",", skiprows=1, ndmin=2)  # x, y, z, target, coating, error, area
    # one CSV row per gun and per sample (the samples are the plate's vertices)
    assert m["n_guns"] == len(guns)
    assert m["n_samples"] == len(coating) == len(make_shape("plane", edge_mm=4, size_mm=(50, 50)).vertices)
    # the error statistics are those of the vertex errors written out (9 significant digits; the error
    # column, as the difference of the 9-digit heights loses about 5 digits at a 0.05 % error): every
    # sample counts, the error is relative to the mean target, and mean |e| <= rms e <= max |e|
    e = coating[:, 5]
    np.testing.assert_allclose(e, (coating[:, 4] - coating[:, 3]) / coating[:, 3].mean() * 100.0, rtol=0, atol=1e-5)
    assert m["rmse_percent"] == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-6)
    assert m["max_percent"] == pytest.approx(np.abs(e).max(), rel=1e-6)
    assert m["mean_percent"] == pytest.approx(np.abs(e).mean(), rel=1e-6)
    for prefix in ("", "initial_"):
        assert 0.0 < m[f"{prefix}mean_percent"] <= m[f"{prefix}rmse_percent"] <= m[f"{prefix}max_percent"]
    assert m["objective"] <= m["initial_objective"]  # LM accepts only steps that lower the objective
    assert 1 <= m["iterations"] <= 3 and len(task["history"]) == m["iterations"] + 1
    # volumes: deposited = sum of height x vertex area, sprayed = flow x total spray time, and no more
    # paint lands than leaves the guns
    assert m["deposited_volume_mm3"] == pytest.approx(np.dot(coating[:, 4], coating[:, 6]), rel=1e-6)
    assert m["target_volume_mm3"] == pytest.approx(np.dot(coating[:, 3], coating[:, 6]), rel=1e-6)
    assert m["sprayed_volume_mm3"] == pytest.approx(GunModel().flow * guns[:, 8].sum(), rel=1e-6)
    assert m["transfer_efficiency"] == pytest.approx(m["deposited_volume_mm3"] / m["sprayed_volume_mm3"], rel=1e-12)
    assert 0.0 < m["transfer_efficiency"] <= 1.0
    # the stage timings are disjoint parts of the run
    stages = task["timings_s"]
    assert {"placement", "cone_pairs", "visibility", "gun_graph", "optimisation"} <= set(stages)
    assert all(0.0 <= seconds for seconds in stages.values())
    assert sum(stages.values()) <= wall
    assert (out / "convergence.png").stat().st_size > 1000
    assert json.loads((tmp_path / "out" / "report.json").read_text())["tasks"][0]["kind"] == "cover"


def _inverted_sphere(radius=30.0, subdivisions=3):
    """A closed icosphere whose faces (and so normals) point inwards."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return Surface(np.asarray(sphere.vertices), np.asarray(sphere.faces)[:, ::-1].copy(), name="inverted_sphere")


def test_all_guns_occluded_is_a_clear_error(taichi_cpu):
    """Inward normals on a closed 30 mm sphere put every gun (50-130 mm along its normal) outside the
    sphere on the far side, aiming at its base point through the near wall: every in-cone pair is blocked.
    Without visibility the same cover runs (the pairs exist), so the error is about occlusion."""
    sphere = _inverted_sphere()
    assert np.all(np.einsum("kd,kd->k", sphere.vertex_normals, sphere.vertices) < 0)
    target = np.full(sphere.n_vertices, 0.1)
    with pytest.raises(CoverError, match=r"no gun reaches any sample \(every spray cone is empty or occluded\)"):
        plan_cover(sphere, GunModel(), target, CoverOptions(spacing_mm=6.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverWarning)
        free = plan_cover(sphere, GunModel(), target, CoverOptions(spacing_mm=6.0, visibility=False, max_iterations=1))
    assert free.metrics["n_visible_pairs"] > 0 and np.isfinite(free.heights).all()


# a generic rotation: no gun or vertex coordinate lies on an axis-aligned plane through mesh vertices
# (rays starting exactly on such a plane can be misjudged by the BVH; see the report of this change)
ROOF_FRAME = (np.array([[np.cos(0.3), -np.sin(0.3), 0.0], [np.sin(0.3), np.cos(0.3), 0.0], [0.0, 0.0, 1.0]])
              @ np.array([[1.0, 0.0, 0.0], [0.0, np.cos(0.23), -np.sin(0.23)], [0.0, np.sin(0.23), np.cos(0.23)]]))


def _plate_under_roof(roof_height=60.0):
    """A 60 x 60 mm floor plate at z = 0 and a 20 x 60 mm roof plate over its middle at z = roof_height, both
    facing +z, then rotated by ROOF_FRAME: floor guns under the roof see the floor only while they stay
    below the roof (an undercut)."""
    floor = make_shape("plane", edge_mm=4.0, size_mm=(60, 60))
    roof = make_shape("plane", edge_mm=4.0, size_mm=(20, 60))
    vertices = np.vstack([floor.vertices, roof.vertices + np.array([0.0, 0.0, roof_height])])
    faces = np.vstack([floor.faces, roof.faces + len(floor.vertices)])
    normals = np.vstack([floor.normals, roof.normals])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # two components
        return Surface(vertices @ ROOF_FRAME.T, faces, given_normals=normals @ ROOF_FRAME.T, name="plate_under_roof")


def _blocked_by_roof(gun_pos, sample_pos, roof_height=60.0, half_width=10.0, half_length=30.0):
    """Exact occlusion by the roof rectangle for (P, 3) segment end points (world frame): +1 blocked,
    -1 free, 0 within 1e-6 mm of the roof's edge (ambiguous)."""
    gun_pos, sample_pos = gun_pos @ ROOF_FRAME, sample_pos @ ROOF_FRAME  # back to the frame of the plates
    dz = gun_pos[:, 2] - sample_pos[:, 2]
    crosses = (gun_pos[:, 2] > roof_height) & (sample_pos[:, 2] < roof_height)
    s = np.divide(roof_height - sample_pos[:, 2], dz, out=np.zeros_like(dz), where=dz != 0)
    hit = sample_pos[:, :2] + s[:, None] * (gun_pos[:, :2] - sample_pos[:, :2])
    margin = np.minimum(half_width - np.abs(hit[:, 0]), half_length - np.abs(hit[:, 1]))
    return np.where(crosses & (margin > 1e-6), 1, np.where(~crosses | (margin < -1e-6), -1, 0))


def test_visibility_recompute_follows_the_distances(taichi_cpu):
    """visibility_every=1 on a part with an undercut: after every LM iteration the pair list is the cone list
    minus the pairs blocked at the current gun distances, and it differs from the list computed once at d_s.
    Checked against the occlusion kernel at the final distances (exactly) and against the analytic
    segment-rectangle test of the roof (an independent reference; the BVH's own bar is 99.997 % agreement
    with Embree, and it misses 1 of about 18,500 blocked pairs here, a ray from a gun above the roof's corner)."""
    surface = _plate_under_roof()
    target = np.full(surface.n_vertices, 0.1)
    options = CoverOptions(spacing_mm=4.0, desired_mm=58.0, min_mm=50.0, max_mm=130.0, boundary="none",
                           visibility_every=1, max_iterations=6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverWarning)
        result = plan_cover(surface, GunModel(), target, options)
    m = result.metrics
    assert m["visibility_recomputed"] == m["iterations"] >= 1
    # the cone pairs at d_max, from the planner's own guns, and their occlusion at the final positions
    ptr, ids = deposition_kernels.cone_pairs(result.base + result.axis * 130.0, -result.axis, surface.vertices,
                                             surface.vertex_normals, math.cos(GunModel().opening_angle))
    sample_of = np.repeat(np.arange(surface.n_vertices), np.diff(ptr))
    from spraytaichi.compute.bvh import TriangleBVH

    blocked = deposition_kernels.pairs_blocked(TriangleBVH(surface.vertices, surface.faces), ptr, ids, result.position,
                                               surface.vertices, surface.vertex_face)
    np.testing.assert_array_equal(result.pair_ptr, np.concatenate([[0], np.cumsum(
        np.bincount(sample_of[~blocked], minlength=surface.n_vertices))]))
    np.testing.assert_array_equal(result.pair_gun, ids[~blocked])
    verdict = _blocked_by_roof(result.position[ids], surface.vertices[sample_of])
    assert (verdict > 0).sum() > 10_000  # the roof blocks many pairs at the final distances
    assert not (blocked & (verdict < 0)).any()  # nothing the roof does not block is dropped
    assert (~blocked & (verdict > 0)).sum() <= 1e-4 * (verdict > 0).sum()
    # guns under the roof ended on both sides of it, so the list differs from the one computed at d_s
    local_base = result.base @ ROOF_FRAME
    under_roof = (np.abs(local_base[:, 0]) < 10.0) & (local_base[:, 2] < 1.0)
    assert (result.distance[under_roof] > 60.0).any() and (result.distance[under_roof] < 60.0).any()
    assert m["n_visible_pairs"] != m["n_visible_pairs_initial"]
