"""Off-screen image of the robot cell: the arm's meshes at a few poses and the workpiece.

The arm meshes come from the caller (e.g. `robot.arm_meshes.arm_meshes`, in the robot base frame, mm);
they are merged with the workpiece (moved into the robot base frame) and drawn by
`render.images.render_vertex_field`, coloured by pose index: 0 for the workpiece, 1.. for the arm at
each pose.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .images import render_vertex_field


def render_robot_cell(arm_meshes, workpiece_pose: np.ndarray, workpiece_vertices_mm: np.ndarray,
                      workpiece_faces: np.ndarray, out_png: str | Path, *, title: str, width_px: int = 1200,
                      height_px: int = 900) -> dict:
    """Render the arm meshes with the workpiece at workpiece_pose (4, 4) m (workpiece frame -> robot base frame).

    arm_meshes: list of k pairs (vertices (n_i, 3) mm, faces (m_i, 3) int), one per pose, in the robot
    base frame; workpiece_vertices_mm (n, 3) mm and workpiece_faces (m, 3) in the workpiece frame.
    Returns render_vertex_field's dict (range [0, k]).
    """
    R, t = workpiece_pose[:3, :3], workpiece_pose[:3, 3] * 1000.0
    vertices = [np.asarray(workpiece_vertices_mm, float) @ R.T + t]
    faces = [np.asarray(workpiece_faces)]
    values = [np.zeros(len(vertices[0]))]
    offset = len(vertices[0])
    for k, (v, f) in enumerate(arm_meshes):
        v, f = np.asarray(v, float), np.asarray(f)
        vertices.append(v)
        faces.append(f + offset)
        values.append(np.full(len(v), k + 1.0))
        offset += len(v)
    return render_vertex_field(np.concatenate(vertices), np.concatenate(faces), np.concatenate(values), out_png,
                               title=title, colorbar_label="0: workpiece, 1..: arm at the poses", cmap="viridis",
                               symmetric=False, view_direction=np.array([0.6, -1.0, 0.5]),
                               width_px=width_px, height_px=height_px)
