"""Curvature tensors (thesis Sec. 3.5.1) against closed forms: sphere and cylinder 1/R, the saddle's
shape operator, and the signs of concave regions against the vertex normals."""

import numpy as np
import pytest

from spraytaichi.errors import MeshError
from spraytaichi.surface.curvature import curvature_tensors
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


def shape_surface(name, **params):
    mesh = make_shape(name, **params)
    return Surface(mesh.vertices, mesh.faces, given_normals=mesh.normals, name=name)


def interior(surface, margin_mm=10.0):
    """Vertices at least margin_mm (Euclidean) from every boundary vertex."""
    boundary = surface.vertices[surface.boundary_vertices]
    gap = np.min(np.linalg.norm(surface.vertices[:, None, :2] - boundary[None, :, :2], axis=2), axis=1)
    return gap >= margin_mm


@pytest.mark.parametrize("name, expected", [("sphere", (1 / 150, 1 / 150)), ("interior_sphere", (-1 / 150, -1 / 150)),
                                            ("cylinder", (1 / 100, 0.0)), ("interior_cylinder", (0.0, -1 / 100))])
def test_sphere_and_cylinder_principal_curvatures(name, expected):
    radius = 150.0 if "sphere" in name else 100.0
    surface = shape_surface(name, edge_mm=5.0, jitter=0.3, radius_mm=radius)
    tensors = curvature_tensors(surface)
    inside = interior(surface)
    # within 2 % of 1/R on a jittered mesh; convex towards the normals is positive, concave negative
    assert np.abs(tensors.k1[inside] - expected[0]).max() < 0.02 / radius
    assert np.abs(tensors.k2[inside] - expected[1]).max() < 0.02 / radius
    assert (tensors.k1 >= tensors.k2).all()


def test_cylinder_directions_and_tensor():
    surface = shape_surface("cylinder", edge_mm=5.0, jitter=0.3, radius_mm=100.0)
    tensors = curvature_tensors(surface)
    inside = interior(surface)
    # the axis (y) has curvature 0, the direction round the cylinder 1/R
    assert np.abs(tensors.d2[inside, 1]).min() > 0.99
    assert np.abs(np.einsum("ni,ni->n", tensors.d1, tensors.normals)).max() < 1e-12
    assert np.abs(np.einsum("ni,ni->n", tensors.d1, tensors.d2)).max() < 1e-12
    axis = np.tile([0.0, 1.0, 0.0], (surface.n_vertices, 1))
    assert np.abs(tensors.normal_curvature(axis)[inside]).max() < 2e-4
    around = np.cross(axis, tensors.normals)
    assert np.abs(tensors.normal_curvature(around)[inside] - 0.01).max() < 2e-4
    # the 3x3 tensor: zero along the normal, t^T K t is the normal curvature
    K = tensors.tensor
    assert np.abs(np.einsum("nij,nj->ni", K, tensors.normals)).max() < 1e-12
    t = around / np.linalg.norm(around, axis=1, keepdims=True)
    np.testing.assert_allclose(np.einsum("ni,nij,nj->n", t, K, t), tensors.normal_curvature(around), atol=1e-12)


def saddle_shape_operator_eigenvalues(x, y, radius):
    """Principal curvatures k1 >= k2 of z = (x^2 - y^2) / (2R) with the upward normal, in the module's
    sign convention (convex seen from the normal side positive): minus the eigenvalues of I^-1 II, since
    II = (f_xx, f_xy; f_xy, f_yy) / W is positive where the height field bends up towards the normal."""
    fx, fy = x / radius, -y / radius
    w = np.sqrt(1 + fx * fx + fy * fy)
    first = np.array([[1 + fx * fx, fx * fy], [fx * fy, 1 + fy * fy]])
    second = np.array([[1 / radius, 0.0], [0.0, -1 / radius]]) / w
    values = np.linalg.eigvals(np.linalg.solve(first, second)).real
    return -values.min(), -values.max()


def test_saddle_against_closed_form():
    radius = 400.0
    surface = shape_surface("saddle", edge_mm=4.0, jitter=0.3, radius_mm=radius)
    tensors = curvature_tensors(surface)
    centre = int(np.argmin(np.linalg.norm(surface.vertices[:, :2], axis=1)))
    assert tensors.k1[centre] == pytest.approx(1 / radius, rel=0.01)
    assert tensors.k2[centre] == pytest.approx(-1 / radius, rel=0.01)
    # y is the convex direction at the centre (z falls as -y^2, away from the upward normal), x concave
    assert abs(tensors.d1[centre, 1]) > 0.99
    assert abs(tensors.d2[centre, 0]) > 0.99
    for point in ([60.0, 30.0], [-50.0, 70.0], [80.0, -80.0]):
        v = int(np.argmin(np.linalg.norm(surface.vertices[:, :2] - point, axis=1)))
        k1, k2 = saddle_shape_operator_eigenvalues(*surface.vertices[v, :2], radius)
        assert tensors.k1[v] == pytest.approx(k1, rel=0.02)
        assert tensors.k2[v] == pytest.approx(k2, rel=0.02)


def test_sign_follows_the_project_normals():
    """A mesh whose winding disagrees with the given normals gets its signs from the given normals."""
    mesh = make_shape("sphere", edge_mm=6.0, radius_mm=150.0)
    flipped = Surface(mesh.vertices, mesh.faces[:, ::-1], given_normals=mesh.normals)
    tensors = curvature_tensors(flipped)
    inside = interior(flipped)
    assert np.abs(tensors.k1[inside] - 1 / 150).max() < 0.02 / 150
    assert (tensors.k2[inside] > 0).all()


def test_bad_ring():
    surface = shape_surface("plane", edge_mm=20.0)
    with pytest.raises(MeshError, match="ring"):
        curvature_tensors(surface, ring=1)
