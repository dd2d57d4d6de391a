"""`spraytaichi study sweep`: the key path is checked against the scene schema, every variant is a
valid scene, and each variant's metrics are those of a plain run of the scene with that value."""

from __future__ import annotations

import csv
import json

import pytest
import yaml

TINY = {"name": "tiny-plane", "workpiece": {"shape": "plane", "size_mm": [80, 80], "edge_mm": 5},
        "target": {"kind": "constant", "thickness_mm": 0.02},
        "tasks": [{"simulate": {"raster": {"standoff_mm": 100, "pitch_mm": 20, "speed_mm_s": 750}, "visibility": False}}],
        "output": {"images": []}}


@pytest.fixture
def tiny_scene(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


def test_vary_values_are_yaml_scalars():
    from spraytaichi.errors import SceneError
    from spraytaichi.sweep import parse_vary

    assert parse_vary("workpiece.fillet_mm=5,8,12.5") == ("workpiece.fillet_mm", [5, 8, 12.5])
    assert parse_vary("gun.profile=uniform,beta") == ("gun.profile", ["uniform", "beta"])
    for bad in ("workpiece.fillet_mm", "=1,2", "gun.flow_mm3_s=", "gun.flow_mm3_s=1,1", "gun.flow_mm3_s=1,,2"):
        with pytest.raises(SceneError, match="--vary"):
            parse_vary(bad)


@pytest.mark.parametrize("key, message", [
    ("workpiece.filet_mm", r"'filet_mm' is not a key of 'workpiece' \(keys there: .*fillet_mm"),
    ("gunn.flow_mm3_s", "'gunn' is not a key of the scene"),
    ("tasks.1.simulate.visibility", r"'tasks' is a list of 1; '1' is not an index of it \(0..0\)"),
    ("tasks.0.cover.weights.distance", r"'cover' is not set in 'tasks.0' \(that task is a simulate task\)"),
    ("gun.flow_mm3_s.x", "'gun.flow_mm3_s' is a value, it has no key 'x'"),
    ("gun", "'gun' is a section of the scene"),
])
def test_a_wrong_key_path_is_one_error_naming_it(tiny_scene, key, message):
    from spraytaichi.errors import SceneError
    from spraytaichi.sweep import scene_variants

    with pytest.raises(SceneError, match=message):
        scene_variants(tiny_scene, key, [1, 2])


def test_variants_set_the_key_and_are_validated(tiny_scene):
    from spraytaichi.errors import SceneError
    from spraytaichi.sweep import scene_variants

    # a key the file does not give (the schema's default applies) and one inside the task list
    variants = scene_variants(tiny_scene, "gun.opening_angle_deg", [15, 25])
    assert [v["gun"]["opening_angle_deg"] for v in variants] == [15, 25]
    variants = scene_variants(tiny_scene, "tasks.0.simulate.raster.pitch_mm", [10, 30])
    assert [v["tasks"][0]["simulate"]["raster"]["pitch_mm"] for v in variants] == [10, 30]
    assert variants[0]["tasks"][0]["simulate"]["raster"]["standoff_mm"] == 100  # the rest is kept
    with pytest.raises(SceneError, match=r"with gun.opening_angle_deg=95: invalid scene:\n  gun.opening_angle_deg"):
        scene_variants(tiny_scene, "gun.opening_angle_deg", [20, 95])


def test_in_process_sweep_gives_the_metrics_of_plain_runs(tiny_scene, tmp_path, taichi_cpu):
    """One worker: the variants run one after another here; each row of sweep.csv holds exactly the
    metrics of `run_scene` on a scene file that sets the value, and sweep.png is drawn."""
    from spraytaichi.runner import run_scene
    from spraytaichi.sweep import run_sweep

    summary = run_sweep(tiny_scene, "gun.opening_angle_deg=15,25", tmp_path / "sweep", workers=1, say=lambda _: None)
    with open(tmp_path / "sweep" / "sweep.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [row["value"] for row in rows] == ["15", "25"] and all(row["status"] == "ok" for row in rows)
    for row, angle in zip(rows, (15, 25)):
        scene = dict(TINY, gun={"opening_angle_deg": angle})
        path = tmp_path / f"plain{angle}.yaml"
        path.write_text(yaml.safe_dump(scene))
        plain = run_scene(path, tmp_path / f"plain{angle}", quiet=True)["tasks"][0]["metrics"]
        assert float(row["01_simulate.rmse_percent"]) == pytest.approx(plain["rmse_percent"], rel=1e-8)
        assert float(row["01_simulate.max_percent"]) == pytest.approx(plain["max_percent"], rel=1e-8)
        assert int(row["01_simulate.n_guns"]) == plain["n_guns"]
        assert (tmp_path / "sweep" / f"opening_angle_deg={angle}" / "report.json").is_file()
    assert (tmp_path / "sweep" / "sweep.png").stat().st_size > 10_000
    assert json.loads((tmp_path / "sweep" / "sweep.json").read_text())["key"] == "gun.opening_angle_deg"
    assert summary["cluster"] is None


def test_cli_names_a_wrong_key(tiny_scene, tmp_path, capsys):
    from spraytaichi.cli import main

    assert main(["study", "sweep", str(tiny_scene), "--vary", "workpiece.filet_mm=2,3", "--out", str(tmp_path / "o")]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("error: --vary workpiece.filet_mm: 'filet_mm' is not a key")
    assert not (tmp_path / "o").exists()
    assert main(["run", str(tiny_scene), "--workers", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--workers" in capsys.readouterr().err


@pytest.mark.slow
def test_sweep_on_a_two_worker_cluster_equals_the_in_process_sweep(tiny_scene, tmp_path, capsys, taichi_cpu):
    """The same sweep as cluster tasks on a 2-worker LocalCluster (spawned processes, one Taichi thread
    each): the same CSV of metrics, a progress line per finished variant and the dashboard address."""
    from spraytaichi.cli import main

    vary = "tasks.0.simulate.raster.pitch_mm=15,20,30"
    assert main(["study", "sweep", str(tiny_scene), "--vary", vary, "--workers", "1", "--out", str(tmp_path / "a")]) == 0
    assert main(["study", "sweep", str(tiny_scene), "--vary", vary, "--workers", "2", "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "dask: a local cluster at tcp://" in err and "dashboard http://" in err
    assert "sweep tasks.0.simulate.raster.pitch_mm: 3/3 tasks done" in err

    def metrics(folder):
        with open(tmp_path / folder / "sweep.csv") as handle:
            return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(handle)]

    assert metrics("b") == metrics("a")
    summary = json.loads((tmp_path / "b" / "sweep.json").read_text())
    assert summary["cluster"]["workers"] == 2 and summary["cluster"]["local_cluster"]
