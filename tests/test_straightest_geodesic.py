"""Straightest geodesics on meshes: straight lines on a plane, helices on a cylinder, great circles on a sphere."""

import math

import numpy as np
import pytest
from helpers import grid_plane

from spraytaichi.errors import GeodesicError
from spraytaichi.geodesic import straightest_geodesic
from spraytaichi.geodesic.straightest import face_neighbours
from spraytaichi.surface.locate import surface_locator
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


def shape_surface(name, **kw):
    shape = make_shape(name, **kw)
    return Surface(shape.vertices, shape.faces, given_normals=shape.normals, name=name)


def start_at(surface, point):
    face, bary, _ = surface_locator(surface).locate(np.asarray(point, dtype=float)[None])
    return int(face[0]), bary[0]


def test_face_neighbours_are_mutual():
    vertices, faces = grid_plane(size_mm=20.0, edge_mm=2.0)
    neighbours = face_neighbours(faces)
    for f, row in enumerate(neighbours):
        for k, g in enumerate(row):
            if g >= 0:
                a, b = faces[f, k], faces[f, (k + 1) % 3]
                assert {a, b} <= set(faces[g].tolist()) and f in neighbours[g]
    assert (neighbours < 0).sum() == 4 * 10  # the boundary edges of a 10 x 10 grid


def test_a_walk_on_a_jittered_plane_is_a_straight_line():
    vertices, faces = grid_plane(size_mm=100.0, edge_mm=2.0, jitter=0.25, seed=1)
    s = Surface(vertices, faces)
    face, bary = start_at(s, [-20.0, -10.0, 0.0])
    direction = np.array([math.cos(0.7), math.sin(0.7), 0.0])
    walk = straightest_geodesic(s, face, bary, direction, 50.0)
    assert not walk.reached_boundary and walk.length == 50.0
    assert walk.points[-1] == pytest.approx(np.array([-20.0, -10.0, 0.0]) + 50.0 * direction, abs=1e-9)
    assert len(walk.points) > 20  # it crossed many faces
    # the end is located in its face
    end = walk.bary @ s.vertices[s.faces[walk.face]]
    assert end == pytest.approx(walk.points[-1], abs=1e-9)


def test_a_walk_stops_at_the_boundary():
    vertices, faces = grid_plane(size_mm=100.0, edge_mm=2.0, jitter=0.2, seed=2)
    s = Surface(vertices, faces)
    face, bary = start_at(s, [30.0, 0.0, 0.0])
    walk = straightest_geodesic(s, face, bary, [1.0, 0.0, 0.0], 50.0)
    assert walk.reached_boundary and walk.length == pytest.approx(20.0, abs=1e-9)
    assert walk.points[-1][0] == pytest.approx(50.0, abs=1e-9)


def test_walks_on_a_cylinder_are_helices():
    radius = 100.0
    s = shape_surface("cylinder", edge_mm=1.5, radius_mm=radius, size_mm=(200.0, 200.0), jitter=0.2)
    face, bary = start_at(s, [0.0, 0.0, 0.0])
    for psi in (0.0, 0.6, math.pi / 2):
        # psi from the circumferential direction (x at the top) towards the axis (y)
        walk = straightest_geodesic(s, face, bary, [math.cos(psi), math.sin(psi), 0.0], 80.0)
        arc, along = 80.0 * math.cos(psi), 80.0 * math.sin(psi)
        expected = np.array([radius * math.sin(arc / radius), along, radius * (math.cos(arc / radius) - 1.0)])
        # the polyhedral cylinder is within edge^2 / (8 R) of the smooth one; the ends agree to 0.3 mm
        assert np.linalg.norm(walk.points[-1] - expected) < 0.3


def test_walks_on_a_sphere_stay_on_great_circles():
    radius = 150.0
    s = shape_surface("sphere", edge_mm=1.5, radius_mm=radius, size_mm=(240.0, 240.0), jitter=0.2)
    centre = np.array([0.0, 0.0, -radius])
    face, bary = start_at(s, [0.0, 0.0, 0.0])
    for angle in (0.3, 1.2, 2.5):
        direction = np.array([math.cos(angle), math.sin(angle), 0.0])
        walk = straightest_geodesic(s, face, bary, direction, 100.0)
        plane_normal = np.cross(direction, [0.0, 0.0, 1.0])  # the great circle through the top along direction
        offsets = (walk.points - centre) @ plane_normal
        assert np.abs(offsets).max() < 0.5
        # and it has gone 100 mm along it: the angle at the centre is 100 / R
        end = walk.points[-1] - centre
        assert math.acos(np.clip(end @ [0, 0, 1.0] / np.linalg.norm(end), -1, 1)) == pytest.approx(100.0 / radius,
                                                                                                   rel=0.01)


def test_bad_walks_are_refused():
    vertices, faces = grid_plane(size_mm=20.0, edge_mm=2.0)
    s = Surface(vertices, faces)
    with pytest.raises(GeodesicError, match="does not exist"):
        straightest_geodesic(s, 10_000, [1, 0, 0], [1, 0, 0], 1.0)
    with pytest.raises(GeodesicError, match="barycentric"):
        straightest_geodesic(s, 0, [0.5, 0.6, 0.0], [1, 0, 0], 1.0)
    with pytest.raises(GeodesicError, match="plane"):
        straightest_geodesic(s, 0, [1 / 3, 1 / 3, 1 / 3], [0, 0, 1], 1.0)


def test_walks_stepped_together_match_single_walks_and_the_closed_forms():
    from spraytaichi.geodesic.straightest import straightest_geodesics

    radius = 100.0
    s = shape_surface("cylinder", edge_mm=3.0, radius_mm=radius, size_mm=(200.0, 200.0), jitter=0.2)
    face, bary = start_at(s, [0.0, 0.0, 0.0])
    psis = np.linspace(0.0, 2.0 * math.pi, 13)[:-1]
    directions = np.column_stack([np.cos(psis), np.sin(psis), np.zeros_like(psis)])
    ends = straightest_geodesics(s, np.full(len(psis), face), np.repeat(bary[None], len(psis), 0), directions, 80.0)
    for k, psi in enumerate(psis):
        single = straightest_geodesic(s, face, bary, directions[k], 80.0)
        assert ends.face[k] == single.face and ends.length[k] == pytest.approx(single.length, abs=1e-9)
        assert np.abs(ends.points[k] - single.points[-1]).max() < 1e-9
        assert np.abs(ends.bary[k] - single.bary).max() < 1e-9
        arc, along = 80.0 * math.cos(psi), 80.0 * math.sin(psi)
        expected = np.array([radius * math.sin(arc / radius), along, radius * (math.cos(arc / radius) - 1.0)])
        assert np.linalg.norm(ends.points[k] - expected) < 0.3  # as test_walks_on_a_cylinder_are_helices
    # on a plate: the walks that meet the rim stop there, the others go the whole length
    vertices, faces = grid_plane(size_mm=100.0, edge_mm=2.0, jitter=0.2, seed=2)
    plate = Surface(vertices, faces)
    face, bary = start_at(plate, [30.0, 0.0, 0.0])
    directions = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    ends = straightest_geodesics(plate, np.full(3, face), np.repeat(bary[None], 3, 0), directions, 60.0)
    assert ends.reached_boundary.tolist() == [True, False, True]
    assert ends.length == pytest.approx([20.0, 60.0, 50.0], abs=1e-9)
    assert ends.points[:, :2] == pytest.approx(np.array([[50.0, 0.0], [-30.0, 0.0], [30.0, 50.0]]), abs=1e-9)
    with pytest.raises(GeodesicError, match="plane"):
        straightest_geodesics(plate, [0], [[1 / 3, 1 / 3, 1 / 3]], [[0.0, 0.0, 1.0]], 1.0)
