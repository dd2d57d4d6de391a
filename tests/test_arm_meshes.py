"""Meshes of the arm's collision solids (robot.arm_meshes): volume, reach at q = 0, one mesh per pose."""

import numpy as np
import pytest

from spraytaichi.robot import collision_solids, irb4600
from spraytaichi.robot.arm_meshes import CYLINDER_SECTIONS, arm_mesh, arm_meshes

POSE = np.array([0.3, 0.2, -0.1, 0.5, 0.4, 0.2])


def signed_volume(vertices, faces):
    """Volume (mm^3) enclosed by a closed, outward-oriented mesh: vertices (n, 3) mm, faces (m, 3)."""
    a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def solid_volume_mm3(solid):
    """Volume of one collision solid as meshed: a box, or a prism on a regular CYLINDER_SECTIONS-gon."""
    if solid.shape == "box":
        return float(np.prod(solid.size)) * 1e9
    polygon_area = 0.5 * CYLINDER_SECTIONS * solid.radius**2 * np.sin(2.0 * np.pi / CYLINDER_SECTIONS)
    return polygon_area * solid.length * 1e9


@pytest.mark.parametrize("q", [np.zeros(6), POSE])
def test_volume_is_the_sum_of_the_solids(q):
    robot = irb4600()
    vertices, faces = arm_mesh(robot, q)
    expected = sum(solid_volume_mm3(solid) for solid in collision_solids(robot))
    assert signed_volume(vertices, faces) == pytest.approx(expected, rel=1e-12)


def test_stretched_arm_reaches_the_tcp_and_stands_on_the_floor():
    """At q = 0 the arm points along +x: the nozzle ends at a1 + c3 + c4 + tool length, the base on z = 0."""
    robot = irb4600()
    vertices, _ = arm_mesh(robot, np.zeros(6))
    o = robot.joint_origins
    reach_mm = 1000.0 * (o[1, 0] + o[4, 0] + o[5, 0] + robot.tool[0, 3])
    assert vertices[:, 0].max() == pytest.approx(reach_mm, abs=1e-9)
    assert vertices[:, 0].max() == pytest.approx(1000.0 * robot.tcp_fk(np.zeros(6))[0, 3], abs=1e-9)
    assert vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    # the mesh is symmetric about the x-z plane at q = 0
    assert vertices[:, 1].min() == pytest.approx(-vertices[:, 1].max(), abs=1e-9)


def test_one_mesh_per_configuration():
    robot = irb4600()
    qs = np.stack([np.zeros(6), POSE])
    meshes = arm_meshes(robot, qs)
    assert len(meshes) == 2
    for (vertices, faces), q in zip(meshes, qs):
        expected_vertices, expected_faces = arm_mesh(robot, q)
        np.testing.assert_array_equal(vertices, expected_vertices)
        np.testing.assert_array_equal(faces, expected_faces)
    assert not np.allclose(meshes[0][0], meshes[1][0])
    assert len(arm_meshes(robot, POSE)) == 1
