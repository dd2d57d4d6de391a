"""Triangle meshes of the arm's collision solids at given configurations (for pictures of the cell).

The solids of `urdf.collision_solids` (boxes, and cylinders meshed with CYLINDER_SECTIONS sides) are
meshed with trimesh and placed by the link frames of `RobotModel.joint_frames`: link_i turns with joint
i, the gun is fixed to the flange (link_6) and the base link is the robot base frame itself.
"""

from __future__ import annotations

import numpy as np

from spraytaichi.robot.kinematics import RobotModel
from spraytaichi.robot.urdf import collision_solids

# link name of a solid -> index into RobotModel.joint_frames(q) (6 frames); None: the base frame
SOLID_LINK_JOINT_FRAME = {"base_link": None, "link_1": 0, "link_2": 1, "link_3": 2, "link_4": 3, "link_5": 4,
                          "link_6": 5, "gun": 5}
CYLINDER_SECTIONS = 24


def arm_mesh(robot: RobotModel, q) -> tuple[np.ndarray, np.ndarray]:
    """One triangle mesh of all collision solids at q (6,) rad: vertices (n, 3) mm, faces (m, 3) int.

    The solids are concatenated in `collision_solids` order (they overlap; the mesh is not a union)."""
    import trimesh

    frames = robot.joint_frames(np.asarray(q, float))
    parts = []
    for solid in collision_solids(robot):
        index = SOLID_LINK_JOINT_FRAME[solid.link]
        link = np.eye(4) if index is None else frames[index]
        pose = link @ solid.pose
        if solid.shape == "box":
            mesh = trimesh.creation.box(extents=solid.size, transform=pose)
        else:
            mesh = trimesh.creation.cylinder(radius=solid.radius, height=solid.length, sections=CYLINDER_SECTIONS,
                                             transform=pose)
        parts.append(mesh)
    merged = trimesh.util.concatenate(parts)
    return np.asarray(merged.vertices) * 1000.0, np.asarray(merged.faces)


def arm_meshes(robot: RobotModel, qs) -> list[tuple[np.ndarray, np.ndarray]]:
    """arm_mesh at every configuration of qs (k, 6) rad (or one (6,)): k pairs (vertices (n, 3) mm, faces (m, 3))."""
    return [arm_mesh(robot, q) for q in np.atleast_2d(qs)]
