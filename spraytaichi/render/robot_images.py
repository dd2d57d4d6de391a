"""Off-screen image of the robot cell: the arm's meshes at a few poses and the workpiece.

The arm meshes come from the caller (e.g. `robot.arm_meshes.arm_meshes`, in the robot base frame, mm);
they are merged with the workpiece (moved into the robot base frame) and drawn by
`render.images.render_vertex_field`, coloured by category: 0 for the workpiece, 1.. for the arm at
each pose, with one legend entry per category (no colour bar, no value subtitle).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spraytaichi.errors import RenderError

from .images import render_vertex_field


def render_robot_cell(arm_meshes, workpiece_pose: np.ndarray, workpiece_vertices_mm: np.ndarray,
                      workpiece_faces: np.ndarray, out_png: str | Path, *, title: str, pose_labels: list[str] | None = None,
                      width_px: int = 1200, height_px: int = 900) -> dict:
    """Render the arm meshes with the workpiece at workpiece_pose (4, 4) m (workpiece frame -> robot base frame).

    arm_meshes: list of k pairs (vertices (n_i, 3) mm, faces (m_i, 3) int), one per pose, in the robot
    base frame; workpiece_vertices_mm (n, 3) mm and workpiece_faces (m, 3) in the workpiece frame.
    pose_labels: k legend names of the poses (default "arm at pose 1" .. "arm at pose k"). The scale bar
    holds at the workpiece's centre. Returns render_vertex_field's dict (range [0, k]).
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
    if pose_labels is None:
        pose_labels = [f"arm at pose {k + 1}" for k in range(len(arm_meshes))]
    if len(pose_labels) != len(arm_meshes):
        raise RenderError(f"pose_labels: {len(pose_labels)} names for {len(arm_meshes)} arm meshes")
    workpiece_center = 0.5 * (vertices[0].min(axis=0) + vertices[0].max(axis=0))
    return render_vertex_field(np.concatenate(vertices), np.concatenate(faces), np.concatenate(values), out_png,
                               title=title, colorbar_label="part of the cell", subtitle="",
                               categories=["workpiece", *pose_labels], cmap="viridis", symmetric=False,
                               view_direction=np.array([0.6, -1.0, 0.5]), scale_center=workpiece_center,
                               width_px=width_px, height_px=height_px)
