"""The task contract: every scene task kind has a module with KIND and run, the schema accepts only
kinds with a module, renamed scene keys keep working for one release, and the runner writes exactly
the outputs a task describes."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from spraytaichi.errors import RenderError, SceneError
from spraytaichi.io.output import ResultFolder
from spraytaichi.progress import StageTimer
from spraytaichi.runner import write_outputs
from spraytaichi.scene import TaskEntry, parse_scene
from spraytaichi.tasks import TASK_MODULES, task_module
from spraytaichi.tasks.context import Image, Records, Table, Text


def scene_data(**changes) -> dict:
    data = {"name": "contract", "workpiece": {"shape": "plane", "size_mm": [100, 100], "edge_mm": 5},
            "target": {"kind": "constant", "thickness_mm": 0.02},
            "tasks": [{"simulate": {"raster": {"standoff_mm": 100, "pitch_mm": 20, "speed_mm_s": 750}}}]}
    data.update(changes)
    return data


def test_every_task_kind_has_a_module_with_the_same_contract():
    assert set(TaskEntry.model_fields) == set(TASK_MODULES)
    for kind in TASK_MODULES:
        module = task_module(kind)
        assert module.KIND == kind
        assert list(inspect.signature(module.run).parameters) == ["spec", "context"]


def test_a_kind_without_a_module_cannot_pass_the_schema(monkeypatch):
    monkeypatch.delitem(TASK_MODULES, "simulate")
    with pytest.raises(SceneError, match="task kind 'simulate' has no task module"):
        parse_scene(scene_data())


def test_renamed_keys_work_for_one_release_with_a_note():
    data = scene_data(seed=7)
    data["tasks"].append({"spray_path": {"seed": "boundary_left", "spacing_mm": 10}})
    scene = parse_scene(data)
    assert scene.random_seed == 7 and scene.tasks[1].spray_path.seed_curve == "boundary_left"
    assert len(scene.deprecations) == 2
    assert "seed: this key is now called 'random_seed'" in scene.deprecations[0]
    assert scene.deprecations[1].startswith("tasks.1.spray_path.seed: this key is now called 'seed_curve'")
    assert data["tasks"][1]["spray_path"] == {"seed": "boundary_left", "spacing_mm": 10}  # the caller's data is kept
    assert parse_scene(scene_data(random_seed=3)).deprecations == []


def test_old_and_new_key_together_are_refused():
    with pytest.raises(SceneError, match=r"seed: unknown key"):
        parse_scene(scene_data(seed=1, random_seed=2))


def test_runner_writes_the_outputs_a_task_describes(tmp_path):
    rows = np.array([[1.0, 2.5], [3.0, 1.0 / 3.0]])

    def failing_draw(path):
        raise RenderError("no renderer")

    outputs = [Table("01_x/table.csv", "a,b", rows), Records("01_x/records.csv", ["k", "v"], [{"k": "m", "v": 2}]),
               Text("01_x/note.txt", "hello\n"), Image("01_x/optional.png", failing_draw, optional=True),
               Image("01_x/drawn.txt", lambda path: path.write_text("drawn"))]
    with ResultFolder(tmp_path / "out") as folder:
        written = write_outputs(folder, outputs, StageTimer(quiet=True))
    out = tmp_path / "out"
    assert written == ["01_x/table.csv", "01_x/records.csv", "01_x/note.txt", "01_x/drawn.txt"]
    np.testing.assert_allclose(np.loadtxt(out / "01_x/table.csv", delimiter=",", skiprows=1), rows, rtol=1e-9)
    assert (out / "01_x/records.csv").read_text().splitlines() == ["k,v", "m,2"]
    assert (out / "01_x/note.txt").read_text() == "hello\n" and (out / "01_x/drawn.txt").read_text() == "drawn"
    assert not (out / "01_x/optional.png").exists()


def test_a_required_image_that_fails_fails_the_run_and_leaves_no_folder(tmp_path):
    def failing_draw(path):
        raise RenderError("no renderer")

    with pytest.raises(RenderError, match="no renderer"):
        with ResultFolder(tmp_path / "out") as folder:
            write_outputs(folder, [Image("01_x/map.png", failing_draw)], StageTimer(quiet=True))
    assert not (tmp_path / "out").exists() and list(tmp_path.iterdir()) == []
