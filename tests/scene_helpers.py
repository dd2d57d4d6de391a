"""Scene-file helpers shared by the scene and CLI tests: a small valid scene, writing it, running the CLI,
and the check that a failed run leaves nothing behind."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from spraytaichi.cli import main

REPO = Path(__file__).resolve().parents[1]


def base_scene(**changes) -> dict:
    """A valid scene: a 120 mm plate under a raster simulate task, no images; keys in changes replace it."""
    scene = {
        "name": "test-plate",
        "workpiece": {"shape": "plane", "size_mm": [120, 120], "edge_mm": 4},
        "target": {"kind": "constant", "thickness_mm": 0.02},
        "gun": {"opening_angle_deg": 18.33, "flow_mm3_s": 300, "profile": "gaussian", "sticking": "constant"},
        "tasks": [{"simulate": {"raster": {"standoff_mm": 100, "pitch_mm": 20, "speed_mm_s": 750}}}],
        "output": {"images": []},
    }
    scene.update(changes)
    return scene


def write_scene(folder: Path, scene: dict, name: str = "scene.yaml") -> Path:
    """Write the scene as YAML into folder; returns its path."""
    path = folder / name
    path.write_text(yaml.safe_dump(scene))
    return path


def run_cli(args) -> int:
    """The CLI's exit status for these arguments (converted to strings)."""
    return main([str(a) for a in args])


def assert_failed_cleanly(tmp_path: Path, out: Path, capsys, pattern: str):
    """The run failed with one error line matching pattern, and left no result or partial folder."""
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if ".partial-" in p.name]
    err = capsys.readouterr().err
    assert "error:" in err and re.search(pattern, err), err
