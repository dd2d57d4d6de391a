"""Mesh repair on load (issue 16 item 9): exact counts on a hand-built mesh, the strict refusal with
`repair: false`, real CAD meshes of pybullet's data package, and a repaired mesh through a scene run."""

import json
from pathlib import Path

import numpy as np
import pybullet_data
import pytest
import trimesh
from helpers import grid_plane
from scene_helpers import base_scene, write_scene

from spraytaichi.errors import MeshError, SceneError
from spraytaichi.runner import run_scene
from spraytaichi.scene import load_scene
from spraytaichi.surface.mesh import Surface, load_surface
from spraytaichi.surface.repair import describe_repair, repair_mesh

PYBULLET_DATA = Path(pybullet_data.getDataPath())


def cad_mesh(relative: str) -> Path:
    """A mesh file of pybullet's data package; the test is skipped if the package lacks it."""
    path = PYBULLET_DATA / relative
    if not path.is_file():
        pytest.skip(f"{relative} is not in pybullet_data")
    return path


def edge_face_counts(faces: np.ndarray) -> np.ndarray:
    """(e,) number of faces at each undirected edge."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(edges, axis=0, return_counts=True)[1]


def broken_mesh() -> tuple[np.ndarray, np.ndarray]:
    """A small mesh with one of each defect repair handles.

    - a book of three pages on the edge 0-1 (three faces on one edge: non-manifold);
    - two fans that touch at vertex 5 only (a bow-tie vertex);
    - vertex 10, a copy of vertex 6 (a duplicate vertex), used by face (7, 10, 11);
    - face (6, 7, 5), the same three vertices as (5, 6, 7) (a duplicate face);
    - face (11, 6, 12) with 12 the midpoint of 6-11 (zero area, across the edge 6-11 of (7, 10, 11)).
    """
    vertices = np.array([
        [0, 0, 0], [10, 0, 0], [5, 8, 0], [5, 0, 8], [5, -8, 0],       # the book
        [30, 0, 0], [40, 0, 0], [35, 8, 0], [20, 0, 0], [25, -8, 0],   # fan 5-6-7 and fan 5-8-9
        [40, 0, 0], [45, 8, 0], [42.5, 4, 0],                          # copy of 6, 11, midpoint of 6-11
    ], dtype=np.float64)
    faces = np.array([
        [0, 1, 2], [1, 0, 3], [0, 1, 4],
        [5, 6, 7], [5, 8, 9],
        [7, 10, 11], [6, 7, 5], [11, 6, 12],
    ], dtype=np.int64)
    return vertices, faces


@pytest.mark.filterwarnings("ignore:.*connected components")
def test_repair_counts_on_a_hand_built_mesh():
    vertices, faces = broken_mesh()
    with pytest.raises(MeshError):
        Surface(vertices, faces)
    repaired_vertices, repaired_faces, report = repair_mesh(vertices, faces)
    assert report == {"merged_vertices": 1, "zero_area_faces": 1, "closed_sliver_holes": 1, "duplicate_faces": 1,
                      "non_manifold_edges": 1, "interior_faces": 0, "edge_midpoints": 0, "split_vertices": 3, "unused_vertices": 0,
                      "components": 4}
    # 8 faces - the duplicate - the sliver + the second half of the face the sliver was across
    assert len(repaired_faces) == 7
    assert edge_face_counts(repaired_faces).max() == 2
    surface = Surface(repaired_vertices, repaired_faces)
    assert len(surface.boundary_loops) == 4  # the loose page, the two glued pages, the two fans
    assert surface.area == pytest.approx(3 * 40.0 + 40.0 + 40.0 + 40.0)
    assert describe_repair(report) == (
        "mesh repaired: merged 1 duplicate vertices, dropped 1 zero-area faces, closed the holes of 1 of them, "
        "dropped 1 duplicate faces, split 1 non-manifold edges, split 3 non-manifold vertices")
    again = repair_mesh(vertices, faces)
    assert np.array_equal(again[0], repaired_vertices) and np.array_equal(again[1], repaired_faces)


def test_a_clean_mesh_is_not_changed(tmp_path):
    vertices, faces = grid_plane(size_mm=40.0, edge_mm=4.0, jitter=0.2)
    path = tmp_path / "plate.stl"
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    repaired = load_surface(path)
    strict = load_surface(path, repair=False)
    assert repaired.repair == {"merged_vertices": 0, "zero_area_faces": 0, "closed_sliver_holes": 0,
                               "duplicate_faces": 0, "non_manifold_edges": 0, "interior_faces": 0, "edge_midpoints": 0,
                               "split_vertices": 0, "unused_vertices": 0, "components": 1}
    assert describe_repair(repaired.repair) == "mesh repair: nothing to repair"
    assert np.array_equal(repaired.vertices, strict.vertices) and np.array_equal(repaired.faces, strict.faces)
    assert strict.repair is None and "repair" not in strict.summary()


def test_repair_false_keeps_the_strict_refusal():
    with pytest.raises(MeshError, match=r"diff_ring: 11 faces have zero area"):
        load_surface(cad_mesh("differential/diff_ring.stl"), repair=False)
    with pytest.raises(MeshError, match=r"link2: 2716 non-manifold edges"):
        load_surface(cad_mesh("xarm/xarm_description/meshes/xarm6/visual/link2.stl"), units="m", repair=False)


def test_cad_ring_slivers_are_dropped_and_their_holes_closed():
    surface = load_surface(cad_mesh("differential/diff_ring.stl"))
    assert surface.repair["zero_area_faces"] == 11 and surface.repair["closed_sliver_holes"] == 11
    assert sum(surface.repair[key] for key in ("merged_vertices", "duplicate_faces", "non_manifold_edges",
                                               "interior_faces", "split_vertices", "unused_vertices")) == 0
    assert surface.n_faces == 57_640 and surface.boundary_loops == []  # still closed


@pytest.mark.filterwarnings("ignore:.*connected components")
def test_cad_link_with_non_manifold_edges_is_split():
    surface = load_surface(cad_mesh("xarm/xarm_description/meshes/xarm6/visual/link2.stl"), units="m")
    assert surface.repair == {"merged_vertices": 0, "zero_area_faces": 0, "closed_sliver_holes": 0,
                              "duplicate_faces": 1057, "non_manifold_edges": 1494, "interior_faces": 137,
                              "edge_midpoints": 91, "split_vertices": 1425, "unused_vertices": 0, "components": 2}
    assert edge_face_counts(surface.faces).max() == 2
    assert len(surface.boundary_loops) > 0  # ordered without error


def test_boundary_that_touches_itself_is_split():
    """kuka link 2 loads today, but its boundary touches itself at 19 vertices: the cover could not
    order its boundary loops."""
    path = cad_mesh("kuka_iiwa/meshes/link_2.stl")
    with pytest.raises(MeshError, match="cannot order boundary loops"):
        _ = load_surface(path, units="m", repair=False).boundary_loops
    surface = load_surface(path, units="m")
    assert surface.repair["split_vertices"] == 19
    assert len(surface.boundary_loops) == 2


def test_repair_key_is_for_mesh_files_only(tmp_path):
    scene = base_scene(workpiece={"shape": "plane", "size_mm": [120, 120], "repair": False})
    with pytest.raises(SceneError, match="'repair' only applies to a 'mesh' file"):
        load_scene(write_scene(tmp_path, scene))


def test_repaired_cad_mesh_runs_through_simulate(tmp_path, capsys, taichi_cpu):
    mesh = cad_mesh("differential/diff_arm.stl")  # one zero-area face: refused without repair
    scene = base_scene(workpiece={"mesh": str(mesh), "units": "mm"})
    scene["tasks"] = [{"simulate": {"raster": {"standoff_mm": 100, "pitch_mm": 10, "speed_mm_s": 500}}}]
    out = tmp_path / "result"
    report = run_scene(write_scene(tmp_path, scene), out, arch="cpu")
    assert "mesh repaired: dropped 1 zero-area faces, closed the holes of 1 of them" in capsys.readouterr().err
    written = json.loads((out / "report.json").read_text())
    assert written["mesh"]["repair"]["zero_area_faces"] == 1
    assert written["mesh"]["repair"] == report["mesh"]["repair"]
    metrics = report["tasks"][0]["metrics"]
    assert np.isfinite(metrics["rmse_percent"]) and metrics["deposited_volume_mm3"] > 0


def test_repaired_cad_mesh_runs_through_cover(tmp_path, taichi_cpu):
    """kuka link 2's boundary touches itself at 19 vertices: without repair the cover stops with
    "cannot order boundary loops"."""
    mesh = cad_mesh("kuka_iiwa/meshes/link_2.stl")
    scene = base_scene(workpiece={"mesh": str(mesh), "units": "m"})
    scene["tasks"] = [{"cover": {"spacing_mm": 8, "max_iterations": 3,
                                 "distance_mm": {"desired": 100, "min": 50, "max": 130}}}]
    report = run_scene(write_scene(tmp_path, scene), tmp_path / "result", arch="cpu", quiet=True)
    assert report["mesh"]["repair"]["split_vertices"] == 19 and report["mesh"]["boundary_loops"] == 2
    metrics = report["tasks"][0]["metrics"]
    assert metrics["n_guns_beyond_boundary"] > 0
    assert np.isfinite(metrics["rmse_percent"]) and metrics["rmse_percent"] < metrics["initial_rmse_percent"]


def test_the_command_line_prints_what_repair_changed(tmp_path, capsys):
    from scene_helpers import run_cli

    mesh = cad_mesh("differential/diff_arm.stl")
    scene = base_scene(workpiece={"mesh": str(mesh), "units": "mm"})
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", tmp_path / "out", "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "mesh repaired: dropped 1 zero-area faces, closed the holes of 1 of them"
    assert len(lines) == 2 and lines[1].startswith("task 1 simulate: rmse ")
