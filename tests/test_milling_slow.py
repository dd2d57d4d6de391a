"""Reproductions of thesis Fig. 3.10 and 3.11 (cusp-height milling, Sec. 3.5.3) through the scene files,
and the same comparison on a wavy panel nobody tuned for (a mesh file, Delaunay triangles).

Bars (issue 12): with the cusp-adapted metric the cusp maxima between neighbouring segments stay
within [0.7, 1.1] h_0 over the part (away from a boundary band of one or two path intervals), and the
adapted path is shorter than the isotropic path whose spacing meets h_0 at the most convex point. The
adapted tasks are measured by the exact statistic (exact_statistic: true, the ridges' apexes) and planned
with the default closed-loop correction (cusp_iterations, paths.milling_feedback); the isotropic ones by
the sampled statistic, as before.
"""

import json

import numpy as np
import pytest
import trimesh
import yaml
from scene_helpers import REPO, run_cli, write_scene
from scipy.spatial import Delaunay


def exact_for_adapted(scene: dict) -> dict:
    """The scene with exact_statistic on for its cusp_adapted milling tasks."""
    for task in scene["tasks"]:
        if task["milling"].get("metric", "cusp_adapted") == "cusp_adapted":
            task["milling"]["exact_statistic"] = True
    return scene


def run_scene(tmp_path, scene: dict) -> list[dict]:
    scene = exact_for_adapted(scene)
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    return json.loads((out / "report.json").read_text())["tasks"]


def check_pair(isotropic: dict, adapted: dict, h0: float, ridge_range=(0.7, 1.1)):
    iso, ada = isotropic["metrics"], adapted["metrics"]
    # the isotropic path meets h_0 (Eq. 3.3 at the most convex point; + feed marks and Eq. 3.3's order)
    assert iso["cusp_max_mm"] < 1.05 * h0
    low, high = ridge_range
    assert ada["ridge_min_mm"] >= low * h0 and ada["ridge_max_mm"] <= high * h0, ada
    assert ada["path_length_mm"] < iso["path_length_mm"]


@pytest.mark.slow
def test_fig_3_10_saddle_spiral(tmp_path, taichi_cpu):
    scene = yaml.safe_load((REPO / "scenes" / "milling_saddle.yaml").read_text())
    scene["output"] = {"images": []}
    isotropic, adapted = run_scene(tmp_path, scene)
    check_pair(isotropic, adapted, 0.1)
    # the isotropic spiral is uniform only where the radial curvature is the most convex: its maxima
    # between segments fall to about (kappa_t - 1/R) / (kappa_t + 1/R) = 0.88 h_0 across the concave axis
    assert isotropic["metrics"]["ridge_p5_mm"] < 0.93 * 0.1 < adapted["metrics"]["ridge_p5_mm"]


@pytest.mark.slow
def test_fig_3_11_die_part(tmp_path, taichi_cpu):
    """The die part scene (1 mm edges). The distance from the lower side has two seams, one at each end
    of the part on the far wall and flange, where the front that went round the end meets the front
    that came over the plateau: the isolines have right-angled corners there and leave holes (1.56
    h_0 adapted, 1.29 h_0 isotropic, without seam passes). A seam pass along each closes them."""
    scene = yaml.safe_load((REPO / "scenes" / "milling_die_part.yaml").read_text())
    scene["output"] = {"images": []}
    isotropic, adapted = run_scene(tmp_path, scene)
    iso, ada, h0 = isotropic["metrics"], adapted["metrics"], 0.1
    check_pair(isotropic, adapted, h0)
    assert iso["n_seam_passes"] == 2 and ada["n_seam_passes"] == 2
    # no hole inside a last loop of the Eq. 3.5 path (the corrected one may get short centre passes)
    assert iso["n_centre_passes"] == 0 and adapted["path"]["cusp_feedback"][0]["n_centre_passes"] == 0
    # the isotropic path meets h_0 on its seams too
    assert iso["ridge_max_mm"] < 1.05 * h0
    assert iso["ridge_p95_mm"] < 1.02 * h0
    assert ada["path_length_mm"] < 0.8 * iso["path_length_mm"]
    assert ada["ridge_min_mm"] >= 0.7 * h0
    assert ada["ridge_p95_mm"] <= 1.1 * h0
    assert ada["ridge_fraction_in_0.7_1.1_h0"] > 0.95
    # the isotropic path is finer than needed away from the convex fillet
    assert iso["ridge_p5_mm"] < 0.3 * h0


@pytest.mark.slow
def test_saddle_loops_with_seams(tmp_path, taichi_cpu):
    """A part and seed nobody tuned the seam passes on: loops round the boundary of the Fig. 3.10 saddle
    with the cusp-adapted metric. Their corners lie along the four half diagonals (1.57 h_0 there
    without seam passes); with them the maxima between segments stay within the bar, and the path
    (seam passes included) is shorter than the isotropic one with its seam passes. The isotropic loops
    leave a hole round the centre, where the last loop stops short of the distance maximum (2.2 h_0
    there without a centre pass); one short centre pass removes it. The adapted loops reach the centre
    closely enough: no centre pass, the path as before."""
    task = {"tool_radius_mm": 25, "cusp_height_mm": 0.1, "pattern": "contour_parallel", "seed_curve": "boundary"}
    scene = {"name": "milling-saddle-loops", "workpiece": {"shape": "saddle", "size_mm": [200, 200], "edge_mm": 1.25,
                                                           "jitter": 0.3},
             "target": {"kind": "constant", "thickness_mm": 0.02},
             "tasks": [{"milling": {**task, "metric": "isotropic"}},
                       {"milling": {**task, "metric": "cusp_adapted", "seam_passes": False,
                                   "centre_passes": False, "cusp_iterations": 0}},
                       {"milling": {**task, "metric": "cusp_adapted"}}],
             "output": {"images": []}}
    isotropic, bare, adapted = (entry["metrics"] for entry in run_scene(tmp_path, scene))
    h0 = 0.1
    assert bare["n_seam_passes"] == 0 and bare["ridge_max_mm"] > 1.3 * h0
    assert adapted["n_seam_passes"] == 4 and adapted["n_centre_passes"] == 0
    assert isotropic["n_centre_passes"] == 1 and isotropic["centre_pass_length_mm"] < 2 * 4.34
    assert isotropic["ridge_max_mm"] <= 1.1 * h0
    # the four half diagonals (100 sqrt(2) mm each, flat on this saddle) from the first loop's corner
    # (half an interval from the sides) to the last loop's (at most two intervals from the centre)
    interval = 4.62  # the largest adapted interval here, across the concave direction
    assert 4 * np.sqrt(2) * (100 - 2.5 * interval) < adapted["seam_length_mm"] < 4 * np.sqrt(2) * 100
    assert adapted["ridge_min_mm"] >= 0.7 * h0 and adapted["ridge_max_mm"] <= 1.1 * h0
    assert adapted["path_length_mm"] < isotropic["path_length_mm"]


def wavy_height(x, y):
    return 5 * np.sin(2 * np.pi * x / 130) * np.sin(2 * np.pi * y / 110) + 3 * np.cos(2 * np.pi * (x + y) / 170)


def wavy_panel(tmp_path, size=(200.0, 150.0), edge=1.1, seed=3):
    """The height field wavy_height over a jittered point set, Delaunay-triangulated and written as an
    STL (a part none of the parameters were tuned on)."""
    rng = np.random.default_rng(seed)
    nx, ny = int(size[0] / edge) + 1, int(size[1] / edge) + 1
    x, y = np.meshgrid(np.linspace(-size[0] / 2, size[0] / 2, nx), np.linspace(-size[1] / 2, size[1] / 2, ny))
    inner = (np.abs(x) < size[0] / 2 - 1e-6) & (np.abs(y) < size[1] / 2 - 1e-6)
    x = np.where(inner, x + rng.uniform(-0.35, 0.35, x.shape) * edge, x)
    y = np.where(inner, y + rng.uniform(-0.35, 0.35, y.shape) * edge, y)
    xy = np.column_stack([x.ravel(), y.ravel()])
    faces = Delaunay(xy).simplices
    vertices = np.column_stack([xy, wavy_height(xy[:, 0], xy[:, 1])])
    normal_z = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])[:, 2]
    faces = np.where((normal_z < 0)[:, None], faces[:, ::-1], faces)
    path = tmp_path / "wavy_panel.stl"
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    return path


@pytest.mark.slow
def test_wavy_panel_nobody_tuned_for(tmp_path, taichi_cpu):
    mesh = wavy_panel(tmp_path)
    x = np.linspace(-99.0, 99.0, 45)  # the lower edge, y = -75 mm
    seed = {"polyline": np.column_stack([x, np.full_like(x, -75.0), wavy_height(x, -75.0)]).tolist()}
    task = {"tool_radius_mm": 10, "cusp_height_mm": 0.1, "pattern": "direction_parallel", "seed_curve": seed}
    scene = {"name": "milling-wavy-panel", "workpiece": {"mesh": str(mesh)},
             "target": {"kind": "constant", "thickness_mm": 0.02},
             "tasks": [{"milling": {**task, "metric": "isotropic"}}, {"milling": {**task, "metric": "cusp_adapted"}}],
             "output": {"images": []}}
    isotropic, adapted = run_scene(tmp_path, scene)
    check_pair(isotropic, adapted, 0.1)


@pytest.mark.slow
def test_wavy_panel_loops_get_centre_passes(tmp_path, taichi_cpu):
    """Loops round the boundary of the wavy panel (nobody tuned the centre passes on it): the fronts of
    the long sides meet head on along a central ridge of the distance, and the last loops end in thin
    tongues along it, short of the distance maximum: 1.8 h_0 left there with the adapted metric (3.4
    h_0 isotropic) without centre passes. With them the adapted maxima between segments stay within
    the bar over the part."""
    mesh = wavy_panel(tmp_path)
    task = {"tool_radius_mm": 10, "cusp_height_mm": 0.1, "pattern": "contour_parallel", "seed_curve": "boundary"}
    scene = {"name": "milling-wavy-loops", "workpiece": {"mesh": str(mesh)},
             "target": {"kind": "constant", "thickness_mm": 0.02},
             "tasks": [{"milling": {**task, "metric": "isotropic"}},
                       {"milling": {**task, "metric": "cusp_adapted", "centre_passes": False, "cusp_iterations": 0}},
                       {"milling": {**task, "metric": "cusp_adapted"}}],
             "output": {"images": []}}
    isotropic, bare, adapted = (entry["metrics"] for entry in run_scene(tmp_path, scene))
    h0 = 0.1
    assert bare["n_centre_passes"] == 0 and bare["ridge_max_mm"] > 1.5 * h0
    assert adapted["n_centre_passes"] >= 1
    assert adapted["ridge_min_mm"] >= 0.7 * h0 and adapted["ridge_max_mm"] <= 1.1 * h0
    # the centre passes are short next to the path: the holes are tongues along the ridge
    assert adapted["centre_pass_length_mm"] < 0.01 * adapted["path_length_mm"]
    assert isotropic["n_centre_passes"] >= 1 and isotropic["ridge_max_mm"] <= 1.1 * h0
    assert adapted["path_length_mm"] < isotropic["path_length_mm"]
