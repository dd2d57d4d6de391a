"""Parametric workpiece shapes: triangle meshes with exact normals, all lengths in mm.

These are the test surfaces of the thesis: the basic 200 x 200 mm patches of Sec. 2.8 (plane, saddle,
cylinder, sphere) and their concave "interior" versions, the two car-hood-like panels of the robot
placement studies (Sec. 5.4), and the 340 x 140 x 60 mm deep-drawing die part (Sec. 2.8, 3.6, 4.5).
Every shape is meshed with nearly equilateral triangles of a requested edge length, so the same shape
can be built coarse for a quick test or fine for a thesis-size run.

Conventions shared by all shapes:

- The coated side faces +z: a gun above the part looking down (-z) sees it. Faces are counter-clockwise
  seen from the coated side and the supplied vertex normals (exact normals of the smooth surface, not
  estimates from the mesh) point to that side.
- Rectangular patches are the image of a rectangle in a 2-D parameter domain whose coordinates are
  (close to) arc lengths on the surface. The domain is filled with an offset-row equilateral lattice
  that includes points on the domain boundary. The lattice spacing is scaled by
  sqrt(domain area / surface area) so the mean 3-D edge matches the request where the map stretches.
  The plain lattice is triangulated row by row; a jittered one by Delaunay (scipy.spatial.Delaunay).
- The die part (`die_part`) is a height field of a plateau and a swept profile, meshed as a plateau
  lattice plus stitched offset contours.

Written by hand: no library builds these particular shapes; Delaunay comes from scipy.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from spraytaichi.errors import MeshError

from .die_part import die_part_mesh
from .meshing import (
    SQRT3_2,
    ShapeMesh,
    check_vertex_budget,
    delaunay_faces,
    jitter_points,
    positive_number,
    real_number,
    stitch_strip,
)

SHAPE_NAMES: tuple[str, ...] = (
    "plane",
    "saddle",
    "cylinder",
    "sphere",
    "interior_cylinder",
    "interior_sphere",
    "hood_small",
    "hood_large",
    "die_part",
)

_DEFAULTS: dict[str, dict] = {
    "plane": {"size_mm": (200.0, 200.0)},
    "saddle": {"size_mm": (200.0, 200.0), "radius_mm": 400.0},
    "cylinder": {"size_mm": (200.0, 200.0), "radius_mm": 100.0},
    "sphere": {"size_mm": (200.0, 200.0), "radius_mm": 150.0},
    "interior_cylinder": {"size_mm": (200.0, 200.0), "radius_mm": 100.0},
    "interior_sphere": {"size_mm": (200.0, 200.0), "radius_mm": 150.0},
    "hood_small": {"size_mm": (780.0, 850.0), "height_mm": 100.0, "crown_asymmetry": 0.25},
    "hood_large": {"size_mm": (1200.0, 1300.0), "height_mm": 154.0, "crown_asymmetry": 0.25},
    "die_part": {
        "size_mm": (340.0, 140.0),
        "height_mm": 60.0,
        "draft_deg": 10.0,
        "fillet_mm": 5.0,
        "flange_mm": 15.0,
        "corner_radius_mm": 20.0,
    },
}

# Jittered points are kept at least this fraction of the spacing inside the domain boundary.
_JITTER_MARGIN = 0.1


# ----------------------------------------------------------------------------------------------------
# public API


def shape_defaults(name: str) -> dict:
    """The default parameters of a shape (size_mm and its shape parameters), as a fresh dict."""
    _check_name(name)
    return dict(_DEFAULTS[name])


def make_shape(
    name: str,
    *,
    edge_mm: float,
    size_mm: tuple[float, float] | None = None,
    jitter: float = 0.0,
    seed: int = 0,
    **params,
) -> ShapeMesh:
    """Mesh the shape `name` with triangles of edge length about `edge_mm`.

    size_mm: (width along x, length along y) in mm; for the cylinder and sphere these are arc lengths
        through the patch centre. None takes the default of the shape (see shape_defaults).
    jitter: in [0, 0.4]; interior parameter points move by up to jitter * edge_mm before triangulation
        (numpy default_rng(seed)), which gives an irregular triangulation. Boundary points do not move.
        On the die part the plateau points move freely, the contour points on the walls along their
        contour only (so the contours stay ordered and the strips valid), and the plateau's edge
        contour stays put (so the plateau points stay inside it).
    params: the shape parameters listed by shape_defaults(name) other than size_mm.

    Raises MeshError for an unknown name or parameter, or a value out of range.
    """
    _check_name(name)
    defaults = _DEFAULTS[name]
    unknown = sorted(set(params) - set(defaults) - {"size_mm"})
    if unknown:
        allowed = ", ".join(sorted(k for k in defaults if k != "size_mm")) or "none"
        raise MeshError(
            f"shape {name!r}: unknown parameter {unknown[0]}={params[unknown[0]]!r}; allowed: {allowed}"
        )
    edge = positive_number("edge_mm", edge_mm)
    jitter = real_number("jitter", jitter)
    if not 0.0 <= jitter <= 0.4:
        raise MeshError(f"jitter={jitter!r} is not allowed: it must be in [0, 0.4]")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise MeshError(f"seed={seed!r} is not allowed: it must be an integer >= 0")
    size = _check_size(defaults["size_mm"] if size_mm is None else size_mm)
    values = {k: real_number(k, params.get(k, v)) for k, v in defaults.items() if k != "size_mm"}
    rng = np.random.default_rng(int(seed))
    if name == "die_part":
        return die_part_mesh(size, edge, jitter, rng, **values)
    return _patch_shape(name, size, edge, jitter, rng, values)


# ----------------------------------------------------------------------------------------------------
# validation


def _check_name(name: str) -> None:
    """Raise MeshError unless `name` is one of SHAPE_NAMES."""
    if name not in SHAPE_NAMES:
        raise MeshError(f"unknown shape {name!r}; allowed: {', '.join(SHAPE_NAMES)}")


def _check_size(size) -> tuple[float, float]:
    """size_mm as a pair of positive floats, or MeshError."""
    try:
        pair = tuple(size)
    except TypeError:
        pair = ()
    if len(pair) != 2:
        raise MeshError(f"size_mm={size!r} is not allowed: it must be two numbers (width, length) in mm")
    try:
        return (positive_number("size_mm[0]", pair[0]), positive_number("size_mm[1]", pair[1]))
    except MeshError as err:
        raise MeshError(
            f"size_mm={size!r} is not allowed: both sizes must be finite numbers > 0 ({err})"
        ) from None


# ----------------------------------------------------------------------------------------------------
# rectangular patches: parameter lattice -> triangles -> surface map


def _patch_shape(name: str, size, edge: float, jitter: float, rng, values: dict) -> ShapeMesh:
    """Build one of the rectangular-patch shapes (everything but the die part)."""
    if edge > min(size):
        raise MeshError(
            f"edge_mm={edge!r} is larger than the part: it must be <= the smaller size, {min(size)!r} mm"
        )
    surface = _patch_surface(name, size, values)
    half_u, half_v = 0.5 * size[0], 0.5 * size[1]
    area = _patch_area(surface, half_u, half_v)
    check_vertex_budget(area, edge)
    # Equal mean triangle area in 3-D means a parameter spacing of edge * sqrt(domain / surface area).
    spacing = edge * math.sqrt(4.0 * half_u * half_v / area)
    uv, on_boundary, sides, row_starts = _rect_lattice(half_u, half_v, spacing)
    if jitter > 0.0:
        lo = np.array([-half_u, -half_v])
        shift = jitter * min(spacing, edge)  # at most jitter * edge_mm in the parameter domain
        uv = jitter_points(uv, ~on_boundary, shift, rng, lo, -lo, _JITTER_MARGIN * spacing)
        faces = delaunay_faces(uv)
    else:
        # The plain lattice is triangulated row by row: the same triangles as Delaunay, about ten
        # times faster on the large hood.
        faces = _lattice_faces(uv, row_starts)
    vertices, normals = surface(uv)
    return ShapeMesh(vertices=vertices, faces=faces, normals=normals, boundary_sides=sides)


def _patch_surface(name: str, size, values: dict):
    """The map uv (n, 2) -> (points (n, 3), unit normals (n, 3)) of a patch shape, after checks."""
    if name == "plane":
        return _plane_map
    if name == "saddle":
        radius = positive_number("radius_mm", values["radius_mm"])
        if radius < 0.5 * max(size):
            raise MeshError(
                f"radius_mm={radius!r} is too small for the patch: it must be >= half the larger size, "
                f"{0.5 * max(size)!r} mm (slope at most 1 on the centre lines)"
            )
        return partial(_saddle_map, radius=radius)
    if name in ("hood_small", "hood_large"):
        height = positive_number("height_mm", values["height_mm"])
        asym = values["crown_asymmetry"]
        if not -0.5 <= asym <= 0.5:
            raise MeshError(f"crown_asymmetry={asym!r} is not allowed: it must be in [-0.5, 0.5]")
        return partial(_hood_map, size=size, height=height, asym=asym)
    radius = positive_number("radius_mm", values["radius_mm"])
    if name.endswith("cylinder"):
        if size[0] >= math.pi * radius:
            raise MeshError(
                f"radius_mm={radius!r} is too small for the patch: the arc size_mm[0]={size[0]!r} "
                f"must be < pi * radius_mm (less than a half cylinder), i.e. radius_mm > "
                f"{size[0] / math.pi:.6g}"
            )
        convex = partial(_cylinder_map, radius=radius)
    else:  # sphere, interior_sphere
        limit = 2.0 * math.pi / 3.0
        if max(size) > limit * radius:
            raise MeshError(
                f"radius_mm={radius!r} is too small for the patch: both arc sizes must be <= 2/3 pi * "
                f"radius_mm (+-60 deg), i.e. radius_mm >= {max(size) / limit:.6g}"
            )
        convex = partial(_sphere_map, radius=radius)
    if name.startswith("interior_"):
        return partial(_concave_map, convex=convex)
    return convex


def _rect_lattice(half_u: float, half_v: float, spacing: float):
    """Offset-row equilateral lattice on [-half_u, half_u] x [-half_v, half_v], boundary included.

    Rows are spaced spacing*sqrt(3)/2, points in a row spacing; odd rows are shifted by half a step and
    get the two end points on the left and right sides, so the boundary is sampled all around.
    Returns uv (n, 2), on_boundary (n,) bool, the sides dict of (k,) int64 index arrays and the start
    index of every row (n_rows + 1,) int64 (rows are stored one after the other, by increasing u).
    """
    n_cols = max(1, int(round(2.0 * half_u / spacing)))
    n_rows = max(1, int(round(2.0 * half_v / (spacing * SQRT3_2))))
    even = np.linspace(-half_u, half_u, n_cols + 1)
    mids = 0.5 * (even[:-1] + even[1:])
    odd = np.concatenate(([-half_u], mids, [half_u]))
    rows_v = np.linspace(-half_v, half_v, n_rows + 1)
    rows = [even if j % 2 == 0 else odd for j in range(n_rows + 1)]
    counts = np.array([len(r) for r in rows])
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    uv = np.column_stack((np.concatenate(rows), np.repeat(rows_v, counts)))
    first, last = starts, starts + counts - 1
    on_boundary = np.zeros(len(uv), dtype=bool)
    on_boundary[first] = True
    on_boundary[last] = True
    on_boundary[: counts[0]] = True
    on_boundary[starts[-1] :] = True
    sides = {
        "lower": np.arange(counts[0], dtype=np.int64),
        "upper": np.arange(starts[-1], len(uv), dtype=np.int64),
        "left": first.astype(np.int64),
        "right": last.astype(np.int64),
    }
    return uv, on_boundary, sides, starts.astype(np.int64)


def _lattice_faces(uv, row_starts) -> np.ndarray:
    """Triangles (m, 3) int64, counter-clockwise in uv (n, 2), joining consecutive lattice rows."""
    bounds = np.append(row_starts, len(uv))
    strips = []
    for j in range(len(row_starts) - 1):
        lower, upper = slice(bounds[j], bounds[j + 1]), slice(bounds[j + 1], bounds[j + 2])
        # The upper row lies to the left of the lower one seen along +u, so the strip comes out
        # clockwise; swapping two corners makes it counter-clockwise.
        strip = stitch_strip(uv[lower, 0], uv[upper, 0], bounds[j], bounds[j + 1])
        strips.append(strip[:, [0, 2, 1]])
    return np.concatenate(strips)


def _patch_area(surface, half_u: float, half_v: float, order: int = 40) -> float:
    """Area (mm^2) of the image of the parameter rectangle, by Gauss-Legendre quadrature.

    The area element |p_u x p_v| comes from central differences of the map.
    """
    nodes, weights = np.polynomial.legendre.leggauss(order)
    u, v = np.meshgrid(half_u * nodes, half_v * nodes, indexing="ij")
    w = np.outer(weights, weights).ravel() * half_u * half_v
    uv = np.column_stack((u.ravel(), v.ravel()))
    step = 1e-5 * max(half_u, half_v)
    du = (surface(uv + [step, 0.0])[0] - surface(uv - [step, 0.0])[0]) / (2.0 * step)
    dv = (surface(uv + [0.0, step])[0] - surface(uv - [0.0, step])[0]) / (2.0 * step)
    return float(np.sum(w * np.linalg.norm(np.cross(du, dv), axis=1)))


def _unit(vectors) -> np.ndarray:
    """Rows of vectors (n, 3) scaled to unit length."""
    return vectors / np.linalg.norm(vectors, axis=1, keepdims=True)


def _plane_map(uv):
    """z = 0; points (n, 3) and normals (n, 3) of uv (n, 2)."""
    points = np.column_stack((uv, np.zeros(len(uv))))
    normals = np.tile([0.0, 0.0, 1.0], (len(uv), 1))
    return points, normals


def _saddle_map(uv, radius: float):
    """z = (x^2 - y^2) / (2 R) over (x, y) = uv (n, 2); points and normals (n, 3)."""
    x, y = uv[:, 0], uv[:, 1]
    points = np.column_stack((x, y, (x * x - y * y) / (2.0 * radius)))
    # The normal of a height field z(x, y) is (-z_x, -z_y, 1) normalised.
    normals = _unit(np.column_stack((-x / radius, y / radius, np.ones(len(uv)))))
    return points, normals


def _cylinder_map(uv, radius: float):
    """Convex cylinder patch, axis along y, top at the origin; u is the arc length across x.

    Returns points (n, 3) and outward normals (n, 3).
    """
    angle = uv[:, 0] / radius
    normals = np.column_stack((np.sin(angle), np.zeros(len(uv)), np.cos(angle)))
    points = np.column_stack((radius * normals[:, 0], uv[:, 1], radius * (normals[:, 2] - 1.0)))
    return points, normals


def _sphere_map(uv, radius: float):
    """Convex sphere patch, top at the origin, centre at (0, 0, -R).

    Equi-angular gnomonic map: the direction from the centre is (tan(u/R), tan(v/R), 1) normalised, so u
    and v are exact arc lengths along the two centre lines and the four sides are great-circle arcs.
    Returns points (n, 3) and outward normals (n, 3).
    """
    direction = np.column_stack((np.tan(uv[:, 0] / radius), np.tan(uv[:, 1] / radius), np.ones(len(uv))))
    normals = _unit(direction)
    points = radius * normals - [0.0, 0.0, radius]
    return points, normals


def _concave_map(uv, convex):
    """Mirror the convex patch map `convex` into a concave one open to +z, at uv (n, 2).

    Points (n, 3) go to (x, y, -z) so the lowest point is the origin; the normals to the inner side,
    (-nx, -ny, nz), which is +z at the bottom. The mirror flips orientation and the normal flip flips it
    back, so the faces keep their order.
    """
    points, normals = convex(uv)
    return points * [1.0, 1.0, -1.0], normals * [-1.0, -1.0, 1.0]


def _hood_map(uv, size, height: float, asym: float):
    """Crowned hood panel z = H (1 - s^2) g(t), s = 2x/W, t = 2y/L, over (x, y) = uv (n, 2).

    g(t) = (1 - t^2)(1 + c t) / max, a crown whose top is shifted towards +y for c > 0 (the rear of the
    hood); z is 0 on the whole rim and H at the top. Returns points and normals (n, 3).
    """
    s, t = 2.0 * uv[:, 0] / size[0], 2.0 * uv[:, 1] / size[1]
    g_max = _crown_max(asym)
    g = (1.0 - t * t) * (1.0 + asym * t) / g_max
    g_t = (asym * (1.0 - t * t) - 2.0 * t * (1.0 + asym * t)) / g_max
    z = height * (1.0 - s * s) * g
    z_x = height * (-2.0 * s) * g * (2.0 / size[0])
    z_y = height * (1.0 - s * s) * g_t * (2.0 / size[1])
    points = np.column_stack((uv, z))
    normals = _unit(np.column_stack((-z_x, -z_y, np.ones(len(uv)))))
    return points, normals


def _crown_max(asym: float) -> float:
    """Maximum over t in [-1, 1] of (1 - t^2)(1 + c t): at the root of c - 2t - 3c t^2 = 0."""
    if asym == 0.0:
        return 1.0
    t = (-2.0 + math.sqrt(4.0 + 12.0 * asym * asym)) / (6.0 * asym)
    return (1.0 - t * t) * (1.0 + asym * t)


def whole_sphere_mesh(n: int = 20000, radius: float = 100.0, jitter: float = 0.3, seed: int = 0):
    """An irregular triangulation of a whole (closed) sphere, for tests and speed tests of distances.

    n jittered Fibonacci points (jitter in units of the mean point spacing), projected back onto the
    sphere and triangulated by their convex hull, faces turned to point outwards.
    Returns vertices (n, 3) mm and faces (m, 3) int64.
    """
    from scipy.spatial import ConvexHull

    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5.0 ** 0.5) * i
    r = np.sqrt(1.0 - z * z)
    points = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    points += jitter * np.sqrt(4.0 * np.pi / n) * np.random.default_rng(seed).standard_normal(points.shape)
    points /= np.linalg.norm(points, axis=1, keepdims=True)
    faces = ConvexHull(points).simplices.astype(np.int64)
    normal = np.cross(points[faces[:, 1]] - points[faces[:, 0]], points[faces[:, 2]] - points[faces[:, 0]])
    inward = (normal * points[faces].mean(axis=1)).sum(axis=1) < 0
    faces[inward] = faces[inward][:, [0, 2, 1]]
    return radius * points, faces
