"""Scene validation and the command line, end to end, including bad input that must fail cleanly."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import grid_plane
from scene_helpers import REPO, assert_failed_cleanly, base_scene, run_cli, write_scene

from spraytaichi.errors import GunTableError, SceneError
from spraytaichi.io.guns_csv import read_guns_csv
from spraytaichi.scene import load_scene, parse_scene


def test_design_example_keys_validate():
    example = {
        "name": "saddle-gaussian",
        "workpiece": {"shape": "saddle", "size_mm": [200, 200], "edge_mm": 4},
        "target": {"kind": "gaussian", "base_mm": 0.1, "peak_mm": 0.05, "sigma_mm": 40},
        "gun": {"opening_angle_deg": 18.33, "flow_mm3_s": 300, "profile": "gaussian", "sticking": "constant"},
        "tasks": [{"simulate": {"raster": {"standoff_mm": 100, "pitch_mm": 20, "speed_mm_s": 500}}}],
    }
    scene = parse_scene(example)
    assert scene.tasks[0].kind == "simulate" and scene.workpiece.shape == "saddle"


@pytest.mark.parametrize("change, message", [
    ({"colour": "red"}, r"colour: unknown key; allowed keys here: arch, compute, description"),
    ({"gun": {"opening_angle_deg": "wide"}}, r"gun.opening_angle_deg: Input should be a valid number.*'wide'"),
    ({"gun": {"opening_angle_deg": -5}}, r"gun.opening_angle_deg: Input should be greater than 0 \(got -5\)"),
    ({"gun": {"nozzle": 1}}, r"gun.nozzle: unknown key; allowed keys here: beta, flow_mm3_s"),
    ({"target": {"kind": "constant"}}, r"target.thickness_mm: Field required"),
    ({"tasks": [{"paint": {}}]}, r"tasks.0.paint: unknown key; allowed keys here: cover"),
    ({"tasks": [{"simulate": {}}]}, r"tasks.0.simulate: give exactly one of 'guns_csv'"),
    ({"workpiece": {"shape": "teapot"}}, r"workpiece.shape: Input should be 'plane', 'saddle'"),
])
def test_bad_scenes_name_key_and_value(change, message):
    with pytest.raises(SceneError, match=message):
        parse_scene(base_scene(**change), "scene.yaml")


def test_missing_mesh_file_names_the_full_path(tmp_path):
    path = write_scene(tmp_path, base_scene(workpiece={"mesh": "parts/missing.stl", "units": "mm"}))
    with pytest.raises(SceneError, match=r"workpiece.mesh: file not found: .*parts/missing.stl"):
        load_scene(path)


def test_cli_runs_scene_and_writes_report(tmp_path, capsys):
    scene_path = write_scene(tmp_path, base_scene())
    out = tmp_path / "result"
    assert run_cli(["run", scene_path, "--out", out, "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    metrics = report["tasks"][0]["metrics"]
    for key in ("rmse_percent", "max_percent", "mean_percent", "deposited_volume_mm3"):
        assert np.isfinite(metrics[key])
    assert report["mesh"]["faces"] > 1000 and report["arch"] == "cpu"
    # the task's stage timings are positive and fit inside the run's wall time
    timings = report["tasks"][0]["timings_s"]
    assert {"visibility", "deposition"} <= set(timings) and min(timings.values()) > 0
    assert sum(timings.values()) <= report["wall_time_s"]
    table = np.loadtxt(out / "01_simulate" / "coating.csv", delimiter=",", skiprows=1)
    # the table's volume is the report's volume
    assert np.dot(table[:, 4], table[:, 6]) == pytest.approx(metrics["deposited_volume_mm3"], rel=1e-6)
    guns = read_guns_csv(out / "01_simulate" / "guns.csv")
    assert len(guns) == metrics["n_guns"]
    # deposited volume cannot exceed what was sprayed
    assert 0 < metrics["transfer_efficiency"] <= 1.0
    # re-running into an earlier result replaces it
    assert run_cli(["run", scene_path, "--out", out, "--quiet"]) == 0


def test_cli_guns_csv_roundtrip_gives_same_coating(tmp_path):
    scene_path = write_scene(tmp_path, base_scene())
    first = tmp_path / "first"
    assert run_cli(["run", scene_path, "--out", first, "--quiet"]) == 0
    scene = base_scene(tasks=[{"simulate": {"guns_csv": str(first / "01_simulate" / "guns.csv")}}])
    second = tmp_path / "second"
    assert run_cli(["run", write_scene(tmp_path, scene, "again.yaml"), "--out", second, "--quiet"]) == 0
    a = json.loads((first / "report.json").read_text())["tasks"][0]["metrics"]
    b = json.loads((second / "report.json").read_text())["tasks"][0]["metrics"]
    assert b["rmse_percent"] == pytest.approx(a["rmse_percent"], rel=1e-6)


@pytest.mark.parametrize("scene_change, pattern", [
    ({"gun": {"opening_angle_deg": -1}}, r"gun.opening_angle_deg"),
    ({"surprise": 1}, r"surprise: unknown key"),
    ({"gun": {"flow_mm3_s": [1, 2]}}, r"gun.flow_mm3_s: Input should be a valid number"),
])
def test_cli_bad_yaml_fails_cleanly(tmp_path, capsys, scene_change, pattern):
    scene_path = write_scene(tmp_path, base_scene(**scene_change))
    out = tmp_path / "result"
    assert run_cli(["run", scene_path, "--out", out]) == 2
    assert_failed_cleanly(tmp_path, out, capsys, pattern)


def write_mesh(tmp_path: Path, vertices, faces, name: str) -> Path:
    path = tmp_path / name
    lines = [f"v {x} {y} {z}" for x, y, z in vertices] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("kind, pattern", [
    ("missing", r"workpiece.mesh: file not found: .*nothing.obj"),
    ("empty", r"empty.obj: the file could not be parsed as OBJ, or it holds no triangles"),
    ("nan", r"non-finite \(NaN or infinite\) coordinates"),
    ("non_manifold", r"non-manifold edges"),
])
def test_cli_bad_mesh_fails_cleanly(tmp_path, capsys, kind, pattern):
    vertices, faces = grid_plane(size_mm=40.0, edge_mm=4.0)
    if kind == "missing":
        mesh_name = "nothing.obj"
    elif kind == "empty":
        (tmp_path / "empty.obj").write_text("# no geometry\n")
        mesh_name = "empty.obj"
    elif kind == "nan":
        vertices = vertices.copy()
        vertices[3, 2] = np.nan
        mesh_name = write_mesh(tmp_path, vertices, faces, "nan.obj").name
    else:
        vertices = np.vstack([vertices, [[1.0, 1.0, 5.0]]])
        faces = np.vstack([faces, [[faces[0, 0], faces[0, 2], len(vertices) - 1]]])
        mesh_name = write_mesh(tmp_path, vertices, faces, "fin.obj").name
    workpiece = {"mesh": mesh_name, "units": "mm"}
    if kind == "non_manifold":
        workpiece["repair"] = False  # repair (the default) would split the fin off; strict loading refuses it
    scene_path = write_scene(tmp_path, base_scene(workpiece=workpiece))
    out = tmp_path / "result"
    assert run_cli(["run", scene_path, "--out", out]) == 2
    assert_failed_cleanly(tmp_path, out, capsys, pattern)


@pytest.mark.parametrize("content, pattern", [
    ("x_mm,y_mm,z_mm,dir_x,dir_y,time_s\n0,0,100,0,0,1\n", r"missing column\(s\) dir_z"),
    ("x_mm,y_mm,z_mm,dir_x,dir_y,dir_z,time_s\n0,0,100,0,0,-1,1\n0,0,100,0,0,0,1\n", r"line 3: the direction .* zero length"),
    ("x_mm,y_mm,z_mm,dir_x,dir_y,dir_z,time_s\n0,0,abc,0,0,-1,1\n", r"line 2, column z_mm: not a number"),
])
def test_cli_bad_gun_table_fails_cleanly(tmp_path, capsys, content, pattern):
    (tmp_path / "guns.csv").write_text(content)
    scene_path = write_scene(tmp_path, base_scene(tasks=[{"simulate": {"guns_csv": "guns.csv"}}]))
    out = tmp_path / "result"
    assert run_cli(["run", scene_path, "--out", out]) == 2
    assert_failed_cleanly(tmp_path, out, capsys, pattern)
    with pytest.raises(GunTableError):
        read_guns_csv(tmp_path / "guns.csv")


def test_cli_output_path_that_is_a_file(tmp_path, capsys):
    scene_path = write_scene(tmp_path, base_scene())
    out = tmp_path / "taken"
    out.write_text("important")
    assert run_cli(["run", scene_path, "--out", out]) == 2
    assert out.read_text() == "important"
    assert "output path is an existing file" in capsys.readouterr().err


def test_cli_refuses_foreign_nonempty_folder(tmp_path, capsys):
    scene_path = write_scene(tmp_path, base_scene())
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep")
    assert run_cli(["run", scene_path, "--out", out]) == 2
    assert (out / "notes.txt").read_text() == "keep"


def test_console_script_validate(tmp_path):
    scene_path = write_scene(tmp_path, base_scene())
    done = subprocess.run([sys.executable, "-m", "spraytaichi", "validate", str(scene_path)], capture_output=True, text=True)
    assert done.returncode == 0 and "valid scene 'test-plate'" in done.stdout
    bad = write_scene(tmp_path, base_scene(gun={"opening_angle_deg": 95}), "bad.yaml")
    done = subprocess.run([sys.executable, "-m", "spraytaichi", "validate", str(bad)], capture_output=True, text=True)
    assert done.returncode == 2 and "gun.opening_angle_deg: Input should be less than 90 (got 95)" in done.stderr


def test_repository_scenes_validate():
    for path in sorted((REPO / "scenes").glob("*.yaml")):
        load_scene(path)


def test_target_file_per_vertex(tmp_path, capsys):
    vertices, faces = grid_plane(size_mm=100.0, edge_mm=4.0)
    write_mesh(tmp_path, vertices, faces, "plate.obj")
    thickness = 0.02 + 0.0001 * vertices[:, 0]
    np.save(tmp_path / "target.npy", thickness)
    scene = base_scene(workpiece={"mesh": "plate.obj", "units": "mm"}, target={"kind": "file", "path": "target.npy"})
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    table = np.loadtxt(out / "01_simulate" / "coating.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 3], thickness, rtol=1e-8)
    np.save(tmp_path / "short.npy", thickness[:-1])
    scene["target"]["path"] = "short.npy"
    out2 = tmp_path / "result2"
    assert run_cli(["run", write_scene(tmp_path, scene, "short.yaml"), "--out", out2]) == 2
    assert_failed_cleanly(tmp_path, out2, capsys, r"has \d+ values but the mesh has \d+ vertices")


def test_negative_target_is_refused(tmp_path, capsys):
    scene = base_scene(target={"kind": "gaussian", "base_mm": 0.01, "peak_mm": -0.05, "sigma_mm": 30})
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out]) == 2
    assert_failed_cleanly(tmp_path, out, capsys, r"target thickness is negative at \d+ vertices")


def test_cuda_without_device_is_a_clear_error(tmp_path, capsys):
    from spraytaichi.compute.device import cuda_device_count

    if cuda_device_count() > 0:
        pytest.skip("this machine has a CUDA device")
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, base_scene()), "--out", out, "--arch", "cuda"]) == 2
    assert_failed_cleanly(tmp_path, out, capsys, r"no CUDA device is available")


def test_console_prints_only_its_own_lines(tmp_path):
    """A run in a fresh interpreter: stdout holds the task line, stderr nothing (no Taichi banner, no
    "[Taichi] Starting on arch" line, no third-party DeprecationWarning); --version names the version."""
    scene_path = write_scene(tmp_path, base_scene())
    done = subprocess.run([sys.executable, "-m", "spraytaichi", "run", str(scene_path), "--out", str(tmp_path / "out"),
                           "--quiet"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() and all(line.startswith("task ") for line in done.stdout.splitlines()), done.stdout
    assert done.stderr == ""
    done = subprocess.run([sys.executable, "-m", "spraytaichi", "--version"], capture_output=True, text=True)
    from spraytaichi import __version__
    assert done.returncode == 0 and done.stdout.strip() == f"spraytaichi {__version__}"


def test_boundary_side_seed_on_a_mesh_file_fails_before_the_tasks(tmp_path, capsys):
    # A mesh file has no named boundary sides: a spray path seeded at 'boundary_lower' after a cover used to
    # fail only when its task came, after the cover had run (minutes on a real part); the run must refuse
    # it before the first task, naming the task's key, as validate does.
    vertices, faces = grid_plane(size_mm=40.0, edge_mm=4.0)
    mesh_name = write_mesh(tmp_path, vertices, faces, "plate.obj").name
    tasks = [{"cover": {"distance_mm": {"desired": 100, "min": 50, "max": 130}, "spacing_mm": 10}},
             {"spray_path": {"seed_curve": "boundary_lower", "spacing_mm": 8, "method": "velocity"}}]
    scene_path = write_scene(tmp_path, base_scene(workpiece={"mesh": mesh_name, "units": "mm"}, tasks=tasks))
    assert run_cli(["validate", scene_path]) == 2
    assert "tasks.1.spray_path.seed_curve: seed 'boundary_lower'" in capsys.readouterr().err
    out = tmp_path / "result"
    assert run_cli(["run", scene_path, "--out", out]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "task 1/2" not in err, err  # refused before the cover ran
    assert re.search(r"error: tasks.1.spray_path.seed_curve: .*a mesh file has no named sides", err), err
    # the same scene with the seed as a polyline along that side runs past the check
    tasks[1]["spray_path"]["seed_curve"] = {"polyline": [[-20, -20, 0], [20, -20, 0]]}
    assert run_cli(["validate", write_scene(tmp_path, base_scene(workpiece={"mesh": mesh_name, "units": "mm"},
                                                                  tasks=tasks))]) == 0
