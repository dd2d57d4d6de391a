"""Issue 12 part 4: a cover carried to spray paths on free-form parts nobody tuned for, a wavy panel with
an irregular triangulation and a CAD-style tessellation of it (long thin triangles, varying density),
read as mesh files, seed polyline along the lower edge, constant target 0.05 mm, the thesis's gun.

Bars: interior (>= one footprint radius from the rim) rmse within 0.5 % and whole-part max within 10 %
for the velocity-adapted and the constant-speed path, and velocity adaptation not worse than the
constant-speed path on the same isolines."""

import numpy as np
import pytest
import yaml

from spraytaichi.surface.panels import cad_panel, lower_edge_polyline, wavy_panel


def write_obj(path, vertices, faces):
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def panel_scene(tmp_path, vertices, faces, cover_spacing_mm: float):
    """Cover, then velocity and constant-speed paths on the same isolines; returns the three task metrics."""
    from spraytaichi.runner import run_scene

    write_obj(tmp_path / "panel.obj", vertices, faces)
    seed = {"polyline": lower_edge_polyline().tolist()}
    path = {"pattern": "direction_parallel", "seed_curve": seed, "spacing_mm": 8}
    scene = {"name": "panel", "workpiece": {"mesh": "panel.obj", "units": "mm"},
             "target": {"kind": "constant", "thickness_mm": 0.05},
             "gun": {"opening_angle_deg": 18.33, "flow_mm3_s": 300, "profile": "gaussian", "sticking": "constant"},
             "tasks": [{"cover": {"distance_mm": {"desired": 100, "min": 50, "max": 130},
                                  "weights": {"error": 1, "distance": 20, "time": 20, "regular": 0.008},
                                  "spacing_mm": cover_spacing_mm}},
                       {"spray_path": {**path, "method": "velocity"}},
                       {"spray_path": {**path, "method": "constant", "standoff_mm": 100}}],
             "output": {"images": [], "csv": False}}
    (tmp_path / "panel.yaml").write_text(yaml.safe_dump(scene))
    report = run_scene(tmp_path / "panel.yaml", tmp_path / "out", quiet=True)
    return [task["metrics"] for task in report["tasks"]]


def assert_bars(cover, velocity, constant):
    assert cover["rmse_percent"] < 0.05
    for metrics in (velocity, constant):
        assert metrics["interior"]["rmse_percent"] <= 0.5
        assert metrics["max_percent"] <= 10.0
    assert velocity["interior"]["rmse_percent"] <= constant["interior"]["rmse_percent"]
    assert velocity["interior"]["max_percent"] <= constant["interior"]["max_percent"]
    # volume: the path sprays what the cover sprays, to within the edge passes' overspray
    assert velocity["deposited_volume_mm3"] == pytest.approx(cover["deposited_volume_mm3"], rel=0.01)


@pytest.mark.slow
def test_wavy_panel_velocity_path_keeps_the_cover_quality(tmp_path, taichi_cpu):
    """6,000 vertices, guns every 6 mm. Before the path interval came from the neighbouring lines, the
    velocity path gave 0.354 % / 1.61 % inside against 0.320 % / 0.853 % at constant speed (measured
    2026-12-18); now 0.136 % / 0.515 %."""
    vertices, faces = wavy_panel(6000)
    cover, velocity, constant = panel_scene(tmp_path, vertices, faces, 6.0)
    assert_bars(cover, velocity, constant)
    assert velocity["interior"]["rmse_percent"] <= 0.2


@pytest.mark.slow
def test_cad_style_panel_velocity_path_keeps_the_cover_quality(tmp_path, taichi_cpu):
    """2,223 vertices in strips of long thin triangles (aspect up to 13), guns every 4 mm."""
    vertices, faces = cad_panel()
    edges = np.linalg.norm(vertices[faces] - vertices[np.roll(faces, 1, axis=1)], axis=2)
    assert (edges.max(axis=1) / edges.min(axis=1)).max() > 10
    cover, velocity, constant = panel_scene(tmp_path, vertices, faces, 4.0)
    assert_bars(cover, velocity, constant)
    assert velocity["interior"]["rmse_percent"] <= 0.15
