"""Tests of the parametric workpiece shapes (spraytaichi.surface.shapes).

Every shape is checked against closed-form (or independently integrated) answers: points on the
analytic surface, exact normals, area, bounding box, plus the mesh rules: one disk-like manifold,
consistent winding towards the coated side, near-equilateral triangles of the requested edge length,
seeded jitter, determinism, errors that name the bad parameter, and mesh size (no Delaunay where a
lattice is triangulated row by row; build times are in kernels/bench_shapes.py).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import trimesh
from scipy import integrate, optimize
from scipy.spatial import Delaunay, cKDTree

from spraytaichi.errors import MeshError
from spraytaichi.surface.meshing import ShapeMesh
from spraytaichi.surface.shapes import SHAPE_NAMES, make_shape, shape_defaults

PATCHES = tuple(n for n in SHAPE_NAMES if n != "die_part")
DEFAULT_EDGE = {name: (2.9 if name == "die_part" else 4.0) for name in SHAPE_NAMES}
# A coarser edge for the jitter tests of the big hoods keeps the file fast.
JITTER_EDGE = {**DEFAULT_EDGE, "hood_small": 12.0, "hood_large": 16.0}


@functools.cache
def built(name: str, edge: float | None = None, jitter: float = 0.0, seed: int = 0):
    """(ShapeMesh, trimesh.Trimesh) for a shape at default parameters, cached."""
    edge = DEFAULT_EDGE[name] if edge is None else edge
    mesh = make_shape(name, edge_mm=edge, jitter=jitter, seed=seed)
    return mesh, trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)


# ----------------------------------------------------------------------------------------------------
# independent closed forms


def hood_height(x, y, name):
    """The hood height field written out here, crown maximum found numerically (tests the scaling)."""
    d = shape_defaults(name)
    (w, l), h, c = d["size_mm"], d["height_mm"], d["crown_asymmetry"]
    best = optimize.minimize_scalar(
        lambda t: -(1.0 - t**2) * (1.0 + c * t), bounds=(-1.0, 1.0), method="bounded",
        options={"xatol": 1e-12},
    )
    g_max = -best.fun
    s, t = 2.0 * x / w, 2.0 * y / l
    return h * (1.0 - s**2) * (1.0 - t**2) * (1.0 + c * t) / g_max


def exact_normals(name, p):
    """Unit normals (n, 3) of the smooth surface at points p (n, 3), towards the coated side."""
    x, y, z = p.T
    if name == "plane":
        n = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    elif name == "saddle":
        r = shape_defaults(name)["radius_mm"]
        n = np.column_stack((-x / r, y / r, np.ones(len(p))))
    elif name == "cylinder":  # axis (0, y, -R), outward
        n = np.column_stack((x, np.zeros(len(p)), z + shape_defaults(name)["radius_mm"]))
    elif name == "interior_cylinder":  # axis (0, y, R), towards the axis
        n = np.column_stack((-x, np.zeros(len(p)), shape_defaults(name)["radius_mm"] - z))
    elif name == "sphere":  # centre (0, 0, -R), outward
        n = p + [0.0, 0.0, shape_defaults(name)["radius_mm"]]
    elif name == "interior_sphere":  # centre (0, 0, R), towards the centre
        n = [0.0, 0.0, shape_defaults(name)["radius_mm"]] - p
    else:  # hoods: central differences of the height field
        e = 1e-4
        zx = (hood_height(x + e, y, name) - hood_height(x - e, y, name)) / (2 * e)
        zy = (hood_height(x, y + e, name) - hood_height(x, y - e, name)) / (2 * e)
        n = np.column_stack((-zx, -zy, np.ones(len(p))))
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def surface_residual(name, p):
    """Distance-like residual (n,) of points p (n, 3) from the analytic surface."""
    x, y, z = p.T
    d = shape_defaults(name)
    if name == "plane":
        return z
    if name == "saddle":
        return z - (x**2 - y**2) / (2.0 * d["radius_mm"])
    if name in ("cylinder", "interior_cylinder"):
        sign = 1.0 if name == "cylinder" else -1.0
        return np.hypot(x, z + sign * d["radius_mm"]) - d["radius_mm"]
    if name in ("sphere", "interior_sphere"):
        sign = 1.0 if name == "sphere" else -1.0
        return np.linalg.norm(p + [0.0, 0.0, sign * d["radius_mm"]], axis=1) - d["radius_mm"]
    return z - hood_height(x, y, name)


def die_profile_reference(n=400001):
    """Die profile by integrating its tangent angle: arc length s, offset o(s), height z(s) arrays."""
    d = shape_defaults("die_part")
    h, r, flange = d["height_mm"], d["fillet_mm"], d["flange_mm"]
    turn = math.radians(90.0 - d["draft_deg"])
    wall = (h - 2.0 * r * (1.0 - math.cos(turn))) / math.sin(turn)
    breaks = np.cumsum([r * turn, wall, r * turn, flange])
    s = np.linspace(0.0, breaks[-1], n)
    theta = np.piecewise(
        s,
        [s < breaks[0], (s >= breaks[0]) & (s < breaks[1]), (s >= breaks[1]) & (s < breaks[2])],
        [lambda t: -t / r, -turn, lambda t: -turn + (t - breaks[1]) / r, 0.0],
    )
    o = integrate.cumulative_trapezoid(np.cos(theta), s, initial=0.0)
    z = h + integrate.cumulative_trapezoid(np.sin(theta), s, initial=0.0)
    return s, o, z


def expected_area(name):
    """Analytic area (mm^2) of a default shape; saddle, hoods and die part by numerical integration."""
    d = shape_defaults(name)
    w, l = d["size_mm"]
    if name in ("plane", "cylinder", "interior_cylinder"):
        return w * l  # the cylinder's size is the arc length times the length
    if name in ("sphere", "interior_sphere"):
        r = d["radius_mm"]  # solid angle of the gnomonic rectangle: 4 asin(sin A sin B)
        return 4.0 * r * r * math.asin(math.sin(w / (2 * r)) * math.sin(l / (2 * r)))
    if name == "saddle":
        r = d["radius_mm"]
        f = lambda y, x: math.sqrt(1.0 + (x / r) ** 2 + (y / r) ** 2)  # noqa: E731
        return integrate.dblquad(f, -w / 2, w / 2, -l / 2, l / 2, epsabs=1e-6)[0]
    if name.startswith("hood"):
        nodes, weights = np.polynomial.legendre.leggauss(200)
        x, y = np.meshgrid(w / 2 * nodes, l / 2 * nodes, indexing="ij")
        e = 1e-4
        zx = (hood_height(x + e, y, name) - hood_height(x - e, y, name)) / (2 * e)
        zy = (hood_height(x, y + e, name) - hood_height(x, y - e, name)) / (2 * e)
        return float(np.sum(np.outer(weights, weights) * np.sqrt(1 + zx**2 + zy**2)) * w * l / 4)
    # die part: plateau rounded rectangle plus the profile swept along its offsets (length L0 + 2 pi o)
    s, o, _ = die_profile_reference()
    a, b, rc = w / 2 - o[-1], l / 2 - o[-1], d["corner_radius_mm"]
    plateau = 4 * a * b - (4 - math.pi) * rc**2
    perimeter0 = 4 * (a - rc) + 4 * (b - rc) + 2 * math.pi * rc
    return plateau + integrate.trapezoid(perimeter0 + 2 * math.pi * o, s)


def expected_extent(name):
    """Bounding-box size (3,) of a default shape."""
    d = shape_defaults(name)
    w, l = d["size_mm"]
    if name == "plane":
        return np.array([w, l, 0.0])
    if name == "saddle":
        r = d["radius_mm"]  # z from -(l/2)^2 / 2R on the y axis to (w/2)^2 / 2R on the x axis
        return np.array([w, l, ((w / 2) ** 2 + (l / 2) ** 2) / (2 * r)])
    if name in ("cylinder", "interior_cylinder"):
        r, half = d["radius_mm"], w / (2 * d["radius_mm"])
        return np.array([2 * r * math.sin(half), l, r * (1 - math.cos(half))])
    if name in ("sphere", "interior_sphere"):
        r, a, b = d["radius_mm"], w / (2 * d["radius_mm"]), l / (2 * d["radius_mm"])
        corner_z = 1.0 / math.sqrt(1 + math.tan(a) ** 2 + math.tan(b) ** 2)
        return np.array([2 * r * math.sin(a), 2 * r * math.sin(b), r * (1 - corner_z)])
    return np.array([w, l, d["height_mm"]])


# ----------------------------------------------------------------------------------------------------
# mesh helpers


def triangle_angles(v, f):
    """Interior angles (m, 3) in degrees."""
    t = v[f]
    out = []
    for k in range(3):
        a, b = t[:, (k + 1) % 3] - t[:, k], t[:, (k + 2) % 3] - t[:, k]
        cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        out.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.column_stack(out)


def boundary_edges(tm):
    """Edges (k, 2) that belong to exactly one face."""
    return tm.edges_sorted[trimesh.grouping.group_rows(tm.edges_sorted, require_count=1)]


# ----------------------------------------------------------------------------------------------------
# API


def test_names_and_defaults():
    assert SHAPE_NAMES == (
        "plane", "saddle", "cylinder", "sphere", "interior_cylinder", "interior_sphere",
        "hood_small", "hood_large", "die_part",
    )
    assert shape_defaults("hood_small")["size_mm"] == (780.0, 850.0)
    assert shape_defaults("hood_small")["height_mm"] == 100.0
    assert shape_defaults("hood_large")["size_mm"] == (1200.0, 1300.0)
    assert shape_defaults("hood_large")["height_mm"] == 154.0
    assert shape_defaults("die_part") == {
        "size_mm": (340.0, 140.0), "height_mm": 60.0, "draft_deg": 10.0, "fillet_mm": 5.0,
        "flange_mm": 15.0, "corner_radius_mm": 20.0,
    }
    d = shape_defaults("saddle")
    d["radius_mm"] = 1.0  # a copy: changing it changes nothing
    assert shape_defaults("saddle")["radius_mm"] == 400.0


def test_arguments_are_used():
    m = make_shape("plane", edge_mm=10.0, size_mm=(100, 50))
    assert isinstance(m, ShapeMesh)
    assert np.allclose(np.ptp(m.vertices, axis=0), [100, 50, 0])
    c = make_shape("cylinder", edge_mm=5.0, radius_mm=200.0)
    assert np.allclose(np.linalg.norm(c.vertices[:, [0, 2]] + [0, 200], axis=1), 200.0)
    h = make_shape("hood_small", edge_mm=20.0, height_mm=50.0, size_mm=(400, 300))
    assert np.allclose(np.ptp(h.vertices, axis=0), [400, 300, 50], rtol=0.01)


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_array_types(name):
    m, _ = built(name)
    assert m.vertices.dtype == np.float64 and m.vertices.shape[1] == 3
    assert m.normals.dtype == np.float64 and m.normals.shape == m.vertices.shape
    assert m.faces.dtype == np.int64 and m.faces.shape[1] == 3
    assert m.faces.min() == 0 and m.faces.max() == len(m.vertices) - 1
    for side in m.boundary_sides.values():
        assert side.dtype == np.int64 and side.ndim == 1


# ----------------------------------------------------------------------------------------------------
# mesh rules


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_single_consistently_oriented_disk(name):
    m, tm = built(name)
    # every edge in one or two faces
    _, per_edge = np.unique(tm.edges_sorted, axis=0, return_counts=True)
    assert set(np.unique(per_edge)) == {1, 2}
    assert tm.is_winding_consistent
    # V - E + F = 1: one open disk (one boundary loop, no handles, no extra components)
    assert tm.euler_number == 1
    components = trimesh.graph.connected_components(tm.face_adjacency, nodes=np.arange(len(m.faces)))
    assert len(components) == 1
    # every vertex is used, none is duplicated
    assert len(np.unique(m.faces)) == len(m.vertices)
    assert len(cKDTree(m.vertices).query_pairs(1e-3 * DEFAULT_EDGE[name])) == 0
    # no zero-area faces: each at least 20 % of an equilateral triangle of the requested edge
    assert tm.area_faces.min() > 0.2 * math.sqrt(3) / 4 * DEFAULT_EDGE[name] ** 2


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_triangle_quality(name):
    m, tm = built(name)
    edge = DEFAULT_EDGE[name]
    assert triangle_angles(m.vertices, m.faces).min() >= 20.0
    lengths = tm.edges_unique_length
    assert abs(lengths.mean() / edge - 1.0) < 0.15
    assert lengths.std() / lengths.mean() < 0.1  # close to equilateral everywhere, not just on average


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_normals_face_the_coated_side(name):
    m, tm = built(name)
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-12)
    mean = m.normals[m.faces].mean(axis=1)
    mean /= np.linalg.norm(mean, axis=1, keepdims=True)
    assert np.min(np.sum(tm.face_normals * mean, axis=1)) > 0.9
    # the supplied normals agree with the mesh's own area-weighted estimate
    assert np.min(np.sum(tm.vertex_normals * m.normals, axis=1)) > 0.98
    # a gun above the part looking down sees every face
    assert tm.face_normals[:, 2].min() > 0.1


@pytest.mark.parametrize("name", PATCHES)
def test_points_and_normals_are_exact(name):
    m, _ = built(name)
    assert np.abs(surface_residual(name, m.vertices)).max() < 1e-11 * np.abs(m.vertices).max()
    assert np.abs(m.normals - exact_normals(name, m.vertices)).max() < 1e-6


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_area_matches_analytic(name):
    _, tm = built(name)
    assert tm.area == pytest.approx(expected_area(name), rel=0.01)


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_bounding_box(name):
    m, _ = built(name)
    extent = np.ptp(m.vertices, axis=0)
    assert extent == pytest.approx(expected_extent(name), rel=0.01, abs=1e-9)


@pytest.mark.parametrize("name", ["plane", "saddle", "cylinder", "sphere", "hood_small"])
def test_top_or_bottom_at_origin(name):
    m, _ = built(name)
    # x, y symmetric about the origin, which is the patch centre
    assert np.allclose(m.vertices[:, :2].min(axis=0), -m.vertices[:, :2].max(axis=0))
    if name in ("cylinder", "sphere"):
        assert m.vertices[:, 2].max() <= 1e-12
    if name == "hood_small":  # z = 0 on the whole rim, the crown above it
        rim = np.concatenate(list(m.boundary_sides.values()))
        assert np.all(m.vertices[rim, 2] == 0) and m.vertices[:, 2].min() == 0
        return
    centre = np.argmin(np.linalg.norm(m.vertices[:, :2], axis=1))
    assert abs(m.vertices[centre, 2]) < 0.05


@pytest.mark.parametrize("name", ["interior_cylinder", "interior_sphere"])
def test_interior_shapes_are_concave_and_open_upwards(name):
    m, _ = built(name)
    convex, _ = built(name.replace("interior_", ""))
    assert np.allclose(m.vertices, convex.vertices * [1, 1, -1])
    assert m.vertices[:, 2].min() >= 0.0
    lowest = np.argmin(m.vertices[:, 2])
    # the trough's bottom is the line x = 0, the bowl's the point (0, 0)
    across = m.vertices[lowest, :1] if name == "interior_cylinder" else m.vertices[lowest, :2]
    assert np.linalg.norm(across) < DEFAULT_EDGE[name]
    assert m.normals[lowest, 2] > 0.999
    # concave: every vertex normal points towards the axis / centre (inwards) at height R
    r = shape_defaults(name)["radius_mm"]
    to_centre = np.array([0, 0, r]) - m.vertices
    if name == "interior_cylinder":
        to_centre[:, 1] = 0.0
    assert np.allclose(np.sum(to_centre * m.normals, axis=1), r)


@pytest.mark.parametrize("name", PATCHES)
def test_patch_sides(name):
    m, tm = built(name)
    sides = m.boundary_sides
    assert set(sides) == {"lower", "upper", "left", "right"}
    boundary = boundary_edges(tm)
    assert set(np.concatenate(list(sides.values()))) == set(boundary.ravel())
    edge_set = {tuple(e) for e in boundary}
    for side in sides.values():
        for a, b in zip(side[:-1], side[1:]):
            assert (min(a, b), max(a, b)) in edge_set  # consecutive along the side
    assert sides["lower"][0] == sides["left"][0] and sides["lower"][-1] == sides["right"][0]
    assert sides["upper"][0] == sides["left"][-1] and sides["upper"][-1] == sides["right"][-1]
    v = m.vertices
    # lower = min y, left = min x: ordered by increasing x (lower/upper) and y (left/right)
    assert np.all(np.diff(v[sides["lower"], 0]) > 0) and np.all(np.diff(v[sides["left"], 1]) > 0)
    assert v[sides["lower"], 1].max() < v[sides["upper"], 1].min()
    assert v[sides["left"], 0].max() < v[sides["right"], 0].min()


def test_patch_sides_lie_on_the_domain_edges():
    plane, _ = built("plane")
    s, v = plane.boundary_sides, plane.vertices
    assert np.all(v[s["lower"], 1] == -100) and np.all(v[s["upper"], 1] == 100)
    assert np.all(v[s["left"], 0] == -100) and np.all(v[s["right"], 0] == 100)
    sphere, _ = built("sphere")
    v, r = sphere.vertices, 150.0
    # the sides are great-circle arcs: planes through the centre at +-(size / 2R) from the z axis
    half = 100.0 / r
    upper, left = v[sphere.boundary_sides["upper"]], v[sphere.boundary_sides["left"]]
    assert np.allclose(upper[:, 1], (upper[:, 2] + r) * math.tan(half))
    assert np.allclose(left[:, 0], -(left[:, 2] + r) * math.tan(half))


def test_plane_lattice_counts():
    m, tm = built("plane")
    # 50 columns of 4 mm, round(200 / (4 sqrt(3)/2)) = 58 rows: 30 rows of 51 points, 29 rows of 52
    assert len(m.vertices) == 30 * 51 + 29 * 52
    b = len(np.unique(boundary_edges(tm)))
    assert len(m.faces) == 2 * len(m.vertices) - b - 2  # a triangulated disk
    assert b == 2 * 51 + 2 * 57  # the first and last rows plus both ends of the 57 rows between


# ----------------------------------------------------------------------------------------------------
# die part


def test_die_part_profile_and_normals():
    m, tm = built("die_part")
    v, n = m.vertices, m.normals
    d = shape_defaults("die_part")
    s, o, z = die_profile_reference()
    assert z[-1] == pytest.approx(0.0, abs=1e-6)
    run = o[-1]
    top = v[:, 2] == d["height_mm"]
    assert top.sum() > 1000 and np.all(n[top] == [0, 0, 1])
    # the plateau is the rounded rectangle (170 - run) x (70 - run)
    assert np.abs(v[top, 0]).max() == pytest.approx(170 - run, abs=1e-9)
    assert np.abs(v[top, 1]).max() == pytest.approx(70 - run, abs=1e-9)
    # straight wall of the +x side: x linear in z with slope -tan(draft), normal (cos, 0, sin) draft
    draft = math.radians(d["draft_deg"])
    # (|y| < 10: the straight part of the side, which ends at |y| = 70 - run - 20)
    wall = (np.abs(v[:, 1]) < 10) & (v[:, 0] > 0) & (v[:, 2] > 12) & (v[:, 2] < 48)
    assert wall.sum() > 50
    slope = np.polyfit(v[wall, 2], v[wall, 0], 1)[0]
    assert slope == pytest.approx(-math.tan(draft), rel=1e-9)
    assert np.allclose(n[wall], [math.cos(draft), 0, math.sin(draft)])
    # the walls' points lie on the profile: offset from the plateau edge versus height
    expected_x = np.interp(v[wall, 2], z[::-1], o[::-1]) + 170 - run
    assert np.allclose(v[wall, 0], expected_x, atol=1e-4)
    # flange: horizontal, outer edge on the 340 x 140 footprint
    outer = m.boundary_sides["outer"]
    assert np.all(v[outer, 2] == 0) and np.all(n[outer] == [0, 0, 1])
    assert np.ptp(v[outer, :2], axis=0) == pytest.approx([340, 140], abs=1e-9)
    # about the thesis's 24,680 triangles at this edge length
    assert 20_000 < len(m.faces) < 26_000


def test_die_part_outer_loop():
    m, tm = built("die_part")
    outer = m.boundary_sides["outer"]
    assert list(m.boundary_sides) == ["outer"]
    boundary = boundary_edges(tm)
    assert set(outer) == set(boundary.ravel()) and len(outer) == len(boundary)
    edge_set = {tuple(e) for e in boundary}
    for a, b in zip(outer, np.roll(outer, -1)):  # closed loop, last joins first
        assert (min(a, b), max(a, b)) in edge_set
    xy = m.vertices[outer, :2]
    signed_area = 0.5 * np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])
    assert signed_area > 0  # counter-clockwise seen from +z


def test_die_part_other_parameters():
    m = make_shape("die_part", edge_mm=4.0, draft_deg=0.0, fillet_mm=3.0, corner_radius_mm=10.0)
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_winding_consistent and tm.euler_number == 1
    assert triangle_angles(m.vertices, m.faces).min() >= 20.0
    vertical = np.abs(m.normals[:, 2]) < 1e-12
    assert vertical.sum() > 100  # a draft of 0 gives vertical walls


# ----------------------------------------------------------------------------------------------------
# jitter and determinism


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_jitter_gives_an_irregular_valid_mesh(name):
    edge = JITTER_EDGE[name]
    m, tm = built(name, edge, 0.3, 7)
    regular, regular_tm = built(name, edge)
    assert tm.is_winding_consistent and tm.euler_number == 1
    _, per_edge = np.unique(tm.edges_sorted, axis=0, return_counts=True)
    assert per_edge.max() == 2
    assert tm.area_faces.min() > 0
    assert m.vertices.shape == regular.vertices.shape
    # boundary points stay where they were; interior points move, by at most jitter * edge
    # (in the parameter domain; the surface maps stretch by at most a few per cent)
    boundary = np.unique(boundary_edges(regular_tm))
    assert np.array_equal(m.vertices[boundary], regular.vertices[boundary])
    moved = np.linalg.norm(m.vertices - regular.vertices, axis=1)
    interior = np.setdiff1d(np.arange(len(moved)), boundary)
    assert np.mean(moved[interior] > 1e-3 * edge) > 0.9
    assert moved.max() <= 0.3 * edge * 1.2
    # the connectivity changes too: some interior vertices lose valence 6 (an equilateral lattice is
    # Delaunay-stable, so only a few per cent of edges flip at jitter 0.3; about 40 % at 0.4)
    valence = np.bincount(tm.edges_unique.ravel())
    assert np.all(np.bincount(regular_tm.edges_unique.ravel())[interior] == 6) or name == "die_part"
    assert np.mean(valence[interior] != 6) > 0.03
    mean = m.normals[m.faces].mean(axis=1)
    assert np.min(np.sum(tm.face_normals * mean, axis=1) / np.linalg.norm(mean, axis=1)) > 0.9
    assert tm.area == pytest.approx(regular_tm.area, rel=0.01)


def test_plane_jitter_is_bounded_in_the_plane():
    regular, _ = built("plane")
    for jitter in (0.1, 0.4):
        m = make_shape("plane", edge_mm=4.0, jitter=jitter, seed=3)
        shift = np.linalg.norm(m.vertices - regular.vertices, axis=1)
        assert shift.max() <= jitter * 4.0 + 1e-12
        assert shift.max() > 0.8 * jitter * 4.0
        assert np.all(m.vertices[:, 2] == 0)


def test_plane_jitter_breaks_the_grid_directions():
    def near_lattice_directions(mesh):
        tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
        d = np.diff(mesh.vertices[tm.edges_unique], axis=1)[:, 0]
        angle = np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 60.0
        return np.mean(np.minimum(angle, 60.0 - angle) < 2.0)

    assert near_lattice_directions(built("plane")[0]) > 0.95
    assert near_lattice_directions(make_shape("plane", edge_mm=4.0, jitter=0.3, seed=7)) < 0.25


@pytest.mark.parametrize("name", ["saddle", "sphere", "die_part"])
def test_same_inputs_same_arrays(name):
    for jitter in (0.0, 0.25):
        a = make_shape(name, edge_mm=6.0, jitter=jitter, seed=11)
        b = make_shape(name, edge_mm=6.0, jitter=jitter, seed=11)
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
        assert np.array_equal(a.normals, b.normals)
        assert all(np.array_equal(a.boundary_sides[k], b.boundary_sides[k]) for k in a.boundary_sides)
    c = make_shape(name, edge_mm=6.0, jitter=0.25, seed=12)
    assert not np.array_equal(a.vertices, c.vertices)


# ----------------------------------------------------------------------------------------------------
# errors


@pytest.mark.parametrize(
    "name, kwargs, words",
    [
        ("cube", {}, ["'cube'", "plane", "die_part"]),
        ("plane", {"radius_mm": 3.0}, ["radius_mm=3.0", "allowed"]),
        ("hood_small", {"radius_mm": 3.0}, ["radius_mm", "height_mm"]),
        ("plane", {"edge_mm": 0.0}, ["edge_mm=0.0", "> 0"]),
        ("plane", {"edge_mm": -1}, ["edge_mm=-1.0"]),
        ("plane", {"edge_mm": float("nan")}, ["edge_mm=nan", "finite"]),
        ("plane", {"edge_mm": "4"}, ["edge_mm='4'", "number"]),
        ("plane", {"edge_mm": 300.0}, ["edge_mm=300.0", "larger than the part", "200.0"]),
        ("plane", {"edge_mm": 0.01}, ["edge_mm=0.01", "vertices"]),
        ("plane", {"size_mm": (200, -5)}, ["size_mm=(200, -5)", "> 0"]),
        ("plane", {"size_mm": (200,)}, ["size_mm=(200,)", "two numbers"]),
        ("plane", {"jitter": 0.5}, ["jitter=0.5", "[0, 0.4]"]),
        ("plane", {"seed": -1}, ["seed=-1", ">= 0"]),
        ("saddle", {"radius_mm": 50.0}, ["radius_mm=50.0", "too small", "half the larger size, 100.0"]),
        ("saddle", {"radius_mm": -5.0}, ["radius_mm=-5.0", "> 0"]),
        ("cylinder", {"radius_mm": 60.0}, ["radius_mm=60.0", "too small", "63.66"]),
        ("interior_cylinder", {"radius_mm": 60.0}, ["radius_mm=60.0"]),
        ("sphere", {"radius_mm": 90.0}, ["radius_mm=90.0", "too small", "95.49"]),
        ("interior_sphere", {"radius_mm": 0.0}, ["radius_mm=0.0"]),
        ("hood_small", {"height_mm": 0.0}, ["height_mm=0.0", "> 0"]),
        ("hood_large", {"crown_asymmetry": 0.9}, ["crown_asymmetry=0.9", "[-0.5, 0.5]"]),
        ("die_part", {"fillet_mm": 40.0}, ["fillet_mm=40.0", "height_mm=60.0"]),
        ("die_part", {"fillet_mm": 0.0}, ["fillet_mm=0.0", "> 0"]),
        ("die_part", {"flange_mm": 60.0}, ["size_mm=(340.0, 140.0)", "too small"]),
        ("die_part", {"flange_mm": -1.0}, ["flange_mm=-1.0", ">= 0"]),
        ("die_part", {"corner_radius_mm": 50.0}, ["corner_radius_mm=50.0", "too large"]),
        ("die_part", {"draft_deg": 90.0}, ["draft_deg=90.0", "[0, 90)"]),
        ("die_part", {"edge_mm": 100.0}, ["edge_mm=100.0", "larger than the part", "72.0588"]),
        ("die_part", {"edge_mm": 8.0}, ["edge_mm=8.0", "too coarse", "6.98"]),
        ("die_part", {"corner_radius_mm": 1.0, "fillet_mm": 2.0}, ["edge_mm=4.0", "<= 2.79253 mm"]),
        ("die_part", {"edge_mm": 6.0, "corner_radius_mm": 0.5}, ["edge_mm=6.0", "<= 5.5 mm"]),
        ("die_part", {"height_mm": -60.0}, ["height_mm=-60.0"]),
    ],
)
def test_bad_input_names_parameter_and_value(name, kwargs, words):
    kwargs = {"edge_mm": 4.0, **kwargs}
    with pytest.raises(MeshError) as err:
        make_shape(name, **kwargs)
    for word in words:
        assert word in str(err.value)


def test_shape_defaults_rejects_unknown_name():
    with pytest.raises(MeshError, match="unknown shape 'torus'"):
        shape_defaults("torus")


# ----------------------------------------------------------------------------------------------------
# size of the meshes (what keeps them quick to build; the build times are in kernels/bench_shapes.py)


@pytest.fixture
def delaunay_calls(monkeypatch):
    """Counts the scipy Delaunay triangulations the shape builders run."""
    from spraytaichi.surface import meshing

    calls = []

    def counting(points, *args, **kwargs):
        calls.append(len(points))
        return Delaunay(points, *args, **kwargs)

    monkeypatch.setattr(meshing, "Delaunay", counting)
    return calls


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_default_build_has_the_requested_size(name, delaunay_calls):
    """At the requested edge e the mesh has about one face per equilateral triangle of area sqrt(3)/4 e^2
    (a few percent more on the small patches: the boundary rows), so no shape is refined beyond the
    request. The plain lattices are triangulated row by row, without a Delaunay; the die part runs one,
    for its plateau."""
    edge = DEFAULT_EDGE[name]
    m = make_shape(name, edge_mm=edge)
    area = trimesh.Trimesh(m.vertices, m.faces, process=False).area
    equilateral = area / (math.sqrt(3.0) / 4.0 * edge * edge)
    assert 0.99 < len(m.faces) / equilateral < 1.02
    assert len(delaunay_calls) == (1 if name == "die_part" else 0)


def test_fine_plane_is_triangulated_row_by_row(delaunay_calls):
    m = make_shape("plane", edge_mm=1.0)
    assert 85_000 < len(m.faces) < 95_000
    assert delaunay_calls == []
