"""What a new user meets first (issue 16): result folders never lose a file the user put there, validate
checks everything a run checks before its tasks, and errors and Ctrl-C end with one clear line."""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest
from scene_helpers import REPO, base_scene, run_cli, write_scene

from spraytaichi.errors import GunTableError, MeshError
from spraytaichi.io.guns_csv import read_guns_csv
from spraytaichi.io.output import MANIFEST_NAME
from spraytaichi.surface.mesh import load_surface

GUNS_HEADER = "x_mm,y_mm,z_mm,dir_x,dir_y,dir_z,time_s\n"


def result_files(folder) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


@pytest.fixture(scope="module")
def earlier_result(tmp_path_factory):
    """A finished result folder of the small plate scene, and its scene file."""
    folder = tmp_path_factory.mktemp("earlier")
    scene_path = write_scene(folder, base_scene())
    assert run_cli(["run", scene_path, "--out", folder / "result", "--quiet"]) == 0
    return scene_path, folder / "result"


def test_the_result_folder_lists_every_file_it_holds(earlier_result):
    _, out = earlier_result
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert manifest["files"] == result_files(out)
    assert {"report.json", "01_simulate/coating.csv", "01_simulate/guns.csv", MANIFEST_NAME} <= set(manifest["files"])


def test_a_user_file_in_an_earlier_result_is_never_deleted(earlier_result, tmp_path, capsys):
    scene_path, first = earlier_result
    out = tmp_path / "result"
    assert run_cli(["run", scene_path, "--out", out, "--quiet"]) == 0
    (out / "01_simulate" / "my notes.txt").write_text("keep me")
    report_before = (out / "report.json").read_bytes()
    capsys.readouterr()
    assert run_cli(["run", scene_path, "--out", out, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "01_simulate/my notes.txt" in err and "spraytaichi did not write" in err, err
    assert (out / "01_simulate" / "my notes.txt").read_text() == "keep me"
    assert (out / "report.json").read_bytes() == report_before
    assert [p.name for p in tmp_path.iterdir()] == ["result"]  # no partial or old folder left beside it


def test_an_own_result_is_replaced(earlier_result, tmp_path):
    scene_path, _ = earlier_result
    out = tmp_path / "result"
    assert run_cli(["run", scene_path, "--out", out, "--quiet", "--seed", "1"]) == 0
    assert run_cli(["run", scene_path, "--out", out, "--quiet", "--seed", "2"]) == 0
    assert json.loads((out / "report.json").read_text())["seed"] == 2
    assert json.loads((out / MANIFEST_NAME).read_text())["files"] == result_files(out)


def test_a_result_without_manifest_is_replaced_only_if_it_holds_only_its_listed_files(earlier_result, tmp_path, capsys):
    scene_path, _ = earlier_result
    out = tmp_path / "result"
    assert run_cli(["run", scene_path, "--out", out, "--quiet"]) == 0
    (out / MANIFEST_NAME).unlink()  # as written by a version before the manifest (and the results page)
    (out / "index.html").unlink()
    assert run_cli(["run", scene_path, "--out", out, "--quiet"]) == 0
    (out / MANIFEST_NAME).unlink()
    (out / "index.html").unlink()
    (out / "extra.png").write_bytes(b"x")
    capsys.readouterr()
    assert run_cli(["run", scene_path, "--out", out, "--quiet"]) == 2
    assert "extra.png" in capsys.readouterr().err and (out / "extra.png").exists()


def write_corrupt_stl(folder):
    path = folder / "part.stl"
    path.write_text("solid part\n  facet normal 0 0 1\n    outer loop\n      vertex 0 0\n")
    return path


def test_a_corrupt_stl_says_it_could_not_be_parsed(tmp_path):
    with pytest.raises(MeshError, match=r"part.stl: the file could not be parsed as STL"):
        load_surface(write_corrupt_stl(tmp_path))


def test_validate_opens_the_mesh(tmp_path, capsys):
    write_corrupt_stl(tmp_path)
    scene_path = write_scene(tmp_path, base_scene(workpiece={"mesh": "part.stl", "units": "mm"}))
    assert run_cli(["validate", scene_path]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "could not be parsed as STL" in err, err


@pytest.mark.parametrize("table, message", [
    (GUNS_HEADER.replace(",time_s", "") + "0,0,100,0,0,-1\n", r"missing column\(s\) time_s"),
    (GUNS_HEADER + "0,0,100,0,0,-1,0.5\n0,0,100,0,nan,-1,0.5\n", r"line 3, column dir_y: not a finite number \(nan\)"),
])
def test_validate_opens_the_gun_table_and_names_the_column(tmp_path, capsys, table, message):
    (tmp_path / "guns.csv").write_text(table)
    scene_path = write_scene(tmp_path, base_scene(tasks=[{"simulate": {"guns_csv": "guns.csv"}}]))
    assert run_cli(["validate", scene_path]) == 2
    assert pytest.importorskip("re").search(message, capsys.readouterr().err)
    with pytest.raises(GunTableError, match=message):
        read_guns_csv(tmp_path / "guns.csv")


def test_run_checks_the_gun_table_before_building_the_workpiece(tmp_path, capsys):
    (tmp_path / "guns.csv").write_text(GUNS_HEADER + "0,0,100,0,0,-1,inf\n")
    scene_path = write_scene(tmp_path, base_scene(tasks=[{"simulate": {"guns_csv": "guns.csv"}}]))
    assert run_cli(["run", scene_path, "--out", tmp_path / "out"]) == 2
    err = capsys.readouterr().err
    assert "column time_s: not a finite number (inf)" in err
    assert "workpiece" not in err and "compute device" not in err and "bvh" not in err, err
    assert not (tmp_path / "out").exists()


def test_validate_reports_the_workpiece_it_checked(tmp_path, capsys):
    assert run_cli(["validate", write_scene(tmp_path, base_scene())]) == 0
    out = capsys.readouterr().out
    assert "valid scene 'test-plate' with 1 task(s): simulate; workpiece " in out
    faces = int(out.rsplit("vertices, ", 1)[1].split(" faces")[0].replace(",", ""))
    assert 1500 < faces < 3000  # a 120 mm plate at 4 mm edges: about (120 / 4)^2 * 2 / (sqrt(3) / 2) faces


def test_ctrl_c_prints_one_line_leaves_no_folder_and_exits_130(tmp_path):
    scene_path = write_scene(tmp_path, base_scene(workpiece={"shape": "plane", "size_mm": [300, 300], "edge_mm": 2}))
    out = tmp_path / "out"
    # the child starts with the default SIGINT action whatever the test runner's is (a CI job in the
    # background ignores SIGINT), so Python turns it into KeyboardInterrupt as at a terminal
    child = subprocess.Popen([sys.executable, "-m", "spraytaichi", "run", str(scene_path), "--out", str(out)],
                             cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines = []
    for line in child.stderr:
        lines.append(line)
        if "task 1/1" in line:
            break
    child.send_signal(signal.SIGINT)
    stdout, rest = child.communicate(timeout=300)
    assert child.returncode == 130, (lines, rest)
    assert rest.strip().splitlines()[-1] == "interrupted: no result was written" and "Traceback" not in rest, rest
    assert stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.yaml"]


def test_the_spray_path_line_shows_the_inside_figures_the_readme_quotes():
    from spraytaichi.cli import task_summary

    metrics = {"rmse_percent": 3.1, "max_percent": 12.0, "mean_percent": 2.0, "deposited_volume_mm3": 10.0,
               "interior": {"band_mm": 32.4, "rmse_percent": 0.25, "max_percent": 0.61}}
    line = task_summary({"kind": "spray_path", "metrics": metrics})
    assert line == ("rmse 3.1000 %  max 12.0000 %  mean |error| 2.0000 %  deposited 10.0 mm^3; "
                    "at least 32.4 mm inside the boundary: rmse 0.2500 %  max 0.6100 %")
