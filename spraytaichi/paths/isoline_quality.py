"""Quality of isolines as tool paths: discrete curvatures (thesis App. B) and the objectives of Sec. 4.4.4, 4.5.2.

Discrete curvature of a polyline on a surface (App. B). At an inner point p_j the polyline turns; the
turning angle is the curvature integrated over the point's share of the curve (radians), so sums over
a line do not depend on how densely it is sampled. It splits into
- the geodesic part kappa_gd: the turning angle measured in the surface. A point of an isoline lies on
  a mesh edge and its two segments lie in the two faces of that edge; unfolding one face into the plane
  of the other about the edge keeps the segments' angles to the edge, so kappa_gd is the difference of
  the two angles (each measured in its own face). Where the faces are not known (a general polyline,
  a point on a mesh vertex), the segments are projected onto the tangent plane of the point's normal.
  Positive means turning left seen from the side the normals point to.
- the normal part kappa_nd: the angle by which the surface normal turns along the polyline, measured in
  the plane spanned by the direction of travel and the normal (half of each neighbouring segment's turn
  goes to the point). Positive means the surface bends away from the normal (a sphere seen from outside).
Integrated over a curve these are int kappa_g ds and int kappa_n ds.

Direction-parallel objectives (Sec. 4.5.2), on the isolines of the seed's distance function:
f_# = the number of isolines, f_kn = sum |kappa_nd|, f_kg = sum |kappa_gd| over all isoline points,
where for noise reduction `group` consecutive values are summed before the absolute value is taken.

Contour-parallel objectives (Sec. 4.4.4) on a distance function d over the mesh:
- f_kg = sum_i A_i kbar_g(v_i)^2 / sum_i A_i, with kbar_g(v_i) the App. B cotangent formula for
  div(grad d / |grad d|), the geodesic curvature of the isoline through v_i (the mean over its Voronoi
  area; 1 / r for the distance from a point on a plane);
- f_top: here the number of peaks of d, interior vertices above all their one-ring neighbours (each peak
  makes a family of isolines split into nested islands); `weight_minima_penalty` is the thesis's smooth
  form of it on the weights of a medial axis graph;
- f_grad = sum_i A_i max(0, |grad d| - 2, 1 - |grad d|)^2 / sum_i A_i (App. A vertex gradients);
- f_iso: `axis_gradient_uniformity`, the uniformity of the weight slopes along the medial axis graph.
The thesis prints the interpolated weights of f_top as (w_j d(m_i, m_j) + d(m_i, m_k) w_k) / (d_ij + d_ik)
and w_j d_ij / (d_ij + |d(m_i)|), each weight multiplied by its own distance; its text asks for "the
interpolation of their additive weights at i", which is (w_j d_ik + w_k d_ij) / (d_ij + d_ik) and
w_j |d(m_i)| / (d_ij + |d(m_i)|) (the contour has weight 0). Both agree for equal distances; the linear
interpolation is used here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GeodesicError
from ..geodesic.fields import face_gradients, vertex_gradients
from ..geodesic.level_sets import PackedIsolines
from ..surface import operators


@dataclass
class PolylineCurvature:
    """Discrete curvatures of one polyline: geodesic (k,) and normal (k,) turning angles, rad, at its
    points (0 at the two end points of an open line, which do not turn)."""

    geodesic: np.ndarray
    normal: np.ndarray


def _norm3(vectors: np.ndarray) -> np.ndarray:
    """Lengths (k,) of vectors (k, 3), summed in the order np.linalg.norm sums them (the same bits, without its
    general-purpose overhead)."""
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    return np.sqrt(x * x + y * y + z * z)


def _unit(vectors: np.ndarray) -> np.ndarray:
    norm = _norm3(vectors)[:, None] if vectors.ndim == 2 and vectors.shape[1] == 3 else \
        np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors / np.where(norm > 0.0, norm, 1.0)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of rows (k, 3), component by component (the same products and differences)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Angle (k,) from a (k, 3) to b (k, 3) about the unit axis (k, 3), both measured in the plane normal to it."""
    return np.arctan2(np.einsum("ij,ij->i", _cross(a, b), axis), np.einsum("ij,ij->i", a, b))


def polyline_curvatures(points, normals, closed: bool, *, segment_normals=None,
                        edge_directions=None) -> PolylineCurvature:
    """Discrete geodesic and normal curvature (turning angles, rad) at the points of a surface polyline.

    points (k, 3) mm in travel order (a closed line does not repeat its first point); normals (k, 3) unit
    surface normals there. Optional, for the unfolding of App. B: segment_normals (s, 3) the normal of the
    face segment j -> j + 1 lies in (s = k for a closed line, k - 1 for an open one), and
    edge_directions (k, 3) the direction of the mesh edge each point lies on (a zero row where the point
    is not inside an edge); without them the segments are projected onto the tangent plane of the point.
    """
    points = np.asarray(points, dtype=np.float64)
    k = len(points)
    if segment_normals is not None and edge_directions is not None:
        segment_normals = np.asarray(segment_normals, dtype=np.float64)
        if len(segment_normals) == k - 1:
            segment_normals = np.vstack([segment_normals, segment_normals[-1:]])
    geodesic, normal, _ = line_curvatures(points, normals, np.array([k]), np.array([bool(closed)]),
                                          segment_normals=segment_normals, edge_directions=edge_directions)
    return PolylineCurvature(geodesic, normal)


def line_curvatures(points, normals, counts, closed, *, segment_normals=None, edge_directions=None):
    """The curvatures of polyline_curvatures for many polylines at once, stored one after another.

    points (N, 3) mm and normals (N, 3): line after line, counts (L,) points per line, closed (L,) bool;
    optional segment_normals (N, 3) (row j: the face of the segment j -> j + 1; any row at an open line's
    last point) and edge_directions (N, 3) as in polyline_curvatures. Returns geodesic (N,), normal (N,)
    and inner (N,) bool: the points that turn (all points of a closed line, all but the two ends of an
    open one; none of a line of fewer than 3 points).
    """
    edges = None
    if segment_normals is not None and edge_directions is not None:
        edge_directions = np.asarray(edge_directions, dtype=np.float64)
        rows = np.flatnonzero((edge_directions != 0.0).any(axis=1))  # a zero row is no edge
        edges = _unfolding(np.asarray(segment_normals, dtype=np.float64), rows, np.take(edge_directions, rows, axis=0))
    return _curvatures(points, normals, counts, closed, edges)


def _unfolding(segment_normals: np.ndarray, edge_rows: np.ndarray, edge_vectors: np.ndarray) -> tuple:
    """The unfolding data of _curvatures from segment_normals (N, 3), the rows (r,) of the points inside an edge
    and those edges' vectors (r, 3)."""
    edge = _unit(edge_vectors)
    return _unit(segment_normals), edge_rows, edge, _norm3(edge) > 0.5


def _curvatures(points, normals, counts, closed, edges):
    """line_curvatures with the unfolding data given as edges = (unit segment normals (N, 3), edge_rows (r,)
    the increasing rows of the points inside a mesh edge, the unit directions (r, 3) of those edges and
    usable (r,) bool: a direction of length > 0.5 (not a degenerate edge)), or None (see _unfolding).

    Every step is row by row, so working out a quantity for some rows only gives the same values there.
    """
    points = np.asarray(points, dtype=np.float64)
    normals = _unit(np.asarray(normals, dtype=np.float64))
    counts = np.asarray(counts, dtype=np.int64)
    closed = np.asarray(closed, dtype=bool)
    n = len(points)
    geodesic, normal = np.zeros(n), np.zeros(n)
    first = np.cumsum(counts) - counts                   # (L,) row of each line's first point
    last = first + counts - 1
    some = counts > 0
    # the following and preceding point in the line (a line's last point is followed by its first)
    following_row = np.arange(1, n + 1)
    following_row[last[some]] = first[some]
    preceding_row = np.arange(-1, n - 1)
    preceding_row[first[some]] = last[some]
    inner_mask = np.repeat(counts >= 3, counts)
    ends = (counts >= 3) & ~closed
    inner_mask[first[ends]] = False
    inner_mask[last[ends]] = False
    if n == 0 or not inner_mask.any():
        return geodesic, normal, inner_mask
    following = np.take(points, following_row, axis=0)
    following -= points  # segment j -> j + 1 (the last one closes the loop)
    lengths = _norm3(following)
    direction = following / np.where(lengths > 0.0, lengths, 1.0)[:, None]  # _unit(following)
    # normal turn of each segment, in the plane spanned by its direction and the mean of its end normals
    n_next = np.take(normals, following_row, axis=0)
    mean = _unit(normals + n_next)
    side = _unit(_cross(mean, direction))
    turn = _signed_angle(normals, n_next, side)  # positive when the normal tilts forwards (convex side)
    inner = np.flatnonzero(inner_mask)
    before = preceding_row[inner]
    valid = (lengths[before] > 0.0) & (lengths[inner] > 0.0)
    kappa_g = np.empty(len(inner))
    projected = np.ones(len(inner), dtype=bool)  # the points whose turn is measured in the tangent plane
    if edges is not None:
        face_normal, edge_rows, edge, usable = edges
        usable = usable & inner_mask[edge_rows]
        # the positions in `inner` of the points inside an edge
        on_edge = (np.cumsum(inner_mask) - 1)[edge_rows[usable]]
        edge = np.compress(usable, edge, axis=0)
        at, behind = inner[on_edge], before[on_edge]
        # the angle of each segment to the edge, measured in its own face; unfolding keeps both
        unfolded = (_signed_angle(edge, np.take(direction, at, axis=0), np.take(face_normal, at, axis=0))
                    - _signed_angle(edge, np.take(direction, behind, axis=0), np.take(face_normal, behind, axis=0)))
        kappa_g[on_edge] = (unfolded + np.pi) % (2.0 * np.pi) - np.pi
        projected[on_edge] = False
    # the others: projection onto the tangent plane at the point
    rows = np.flatnonzero(projected)
    normal_at = np.take(normals, inner[rows], axis=0)
    incoming, outgoing = np.take(direction, before[rows], axis=0), np.take(direction, inner[rows], axis=0)
    a = _unit(incoming - np.einsum("ij,ij->i", incoming, normal_at)[:, None] * normal_at)
    b = _unit(outgoing - np.einsum("ij,ij->i", outgoing, normal_at)[:, None] * normal_at)
    kappa_g[rows] = _signed_angle(a, b, normal_at)
    geodesic[inner] = np.where(valid, kappa_g, 0.0)
    normal[inner] = 0.5 * (turn[before] + turn[inner])
    return geodesic, normal, inner_mask


def isoline_curvatures(isoline, vertices: np.ndarray, faces: np.ndarray,
                       face_normals: np.ndarray | None = None) -> PolylineCurvature:
    """Curvatures of an Isoline (spraytaichi.geodesic.level_sets) with the face unfolding of App. B.

    vertices (n, 3), faces (m, 3): the mesh the isoline was extracted on; face_normals (m, 3) optional.
    """
    geodesic, normal, _ = isolines_curvatures([isoline], vertices, faces, face_normals)
    return PolylineCurvature(geodesic, normal)


def isolines_curvatures(lines, vertices: np.ndarray, faces: np.ndarray, face_normals: np.ndarray | None = None, *,
                        tables: CurvatureTables | None = None):
    """isoline_curvatures of a list of Isolines (or a PackedIsolines) at once: geodesic (N,), normal (N,) and
    inner (N,) bool (line_curvatures) for their points one line after another (N points in all). tables:
    curvature_tables of this mesh and these face normals, to reuse over many calls (the same values, less
    work per call)."""
    faces = np.asarray(faces, dtype=np.int64)
    if face_normals is None and tables is None:
        face_normals = operators.face_normals(vertices, faces)
    if not len(lines):
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool)
    if isinstance(lines, PackedIsolines):
        face, points, normals = lines.face, lines.points, lines.normals
        counts, closed = np.diff(lines.start), lines.closed
        # the point lies on half-edge k -> k + 1 and its third coordinate is 0: it is inside that edge when the
        # other two are not (the same test as below)
        k = lines.half_edge % 3
        flat, base = lines.bary.ravel(), 3 * np.arange(len(face))
        rows = np.flatnonzero(~(flat[base + k] < 1e-9) & ~(flat[base + np.where(k == 2, 0, k + 1)] < 1e-9))
        half_edge = lines.half_edge[rows]
    else:
        face = np.concatenate([line.face for line in lines]).astype(np.int64, copy=False)
        points = np.concatenate([line.points for line in lines])
        normals = np.concatenate([line.normals for line in lines])
        counts, closed = np.array([len(line.points) for line in lines]), np.array([line.closed for line in lines])
        bary = np.concatenate([line.bary for line in lines])
        # a point inside an edge has exactly one barycentric coordinate 0: the edge joins the other two
        # corners, half-edge (opposite + 1) % 3 of its face
        zero = bary < 1e-9
        z0, z1, z2 = zero[:, 0], zero[:, 1], zero[:, 2]
        rows = np.flatnonzero((z0 ^ z1 ^ z2) & ~(z0 & z1 & z2))
        opposite = np.where(z0[rows], 0, np.where(z1[rows], 1, 2))
        half_edge = 3 * face[rows] + (opposite + 1) % 3
    if tables is None:
        tables = curvature_tables(vertices, faces, face_normals, half_edges=half_edge, faces_of=face)
        edges = (tables.unit_normals, rows, tables.edge_unit, tables.edge_usable)
    else:
        edges = (np.take(tables.unit_normals, face, axis=0), rows, np.take(tables.edge_unit, half_edge, axis=0),
                 tables.edge_usable[half_edge])
    # segment j -> j + 1 lies in the face of point j (level_sets: the face of the piece that leaves it; an
    # open line's last row is never used)
    return _curvatures(points, normals, counts, closed, edges)


@dataclass(eq=False)
class CurvatureTables:
    """What isolines_curvatures works out per mesh (curvature_tables): edge_unit (h, 3) the unit direction of
    each half-edge (corner k -> k + 1 of face f is half-edge 3 f + k), edge_usable (h,) bool (a direction of
    length > 0.5: not a degenerate edge), unit_normals (m, 3) the unit face normals."""

    edge_unit: np.ndarray
    edge_usable: np.ndarray
    unit_normals: np.ndarray


def curvature_tables(vertices: np.ndarray, faces: np.ndarray, face_normals: np.ndarray | None = None, *,
                     half_edges: np.ndarray | None = None, faces_of: np.ndarray | None = None) -> CurvatureTables:
    """The CurvatureTables of a mesh (vertices (n, 3), faces (m, 3)) and its face normals (m, 3) (default: from
    the winding), for every half-edge and face; or, given half_edges (r,) and faces_of (N,), the rows of those
    half-edges and faces only (what one isolines_curvatures call needs)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if face_normals is None:
        face_normals = operators.face_normals(vertices, faces)
    corners = faces.ravel()
    if half_edges is None:
        half_edges = np.arange(len(corners))
    face, corner = half_edges // 3, half_edges % 3
    start = corners[half_edges]
    end = corners[3 * face + (corner + 1) % 3]
    edge = np.take(vertices, end, axis=0)
    edge -= np.take(vertices, start, axis=0)
    edge = _unit(edge)
    normals = np.asarray(face_normals, dtype=np.float64)
    normals = normals if faces_of is None else np.take(normals, faces_of, axis=0)
    return CurvatureTables(edge, _norm3(edge) > 0.5, _unit(normals))


def grouped_absolute_sum(values: np.ndarray, group: int, closed: bool) -> float:
    """sum_g |sum of the values of group g| over consecutive groups of `group` values (Sec. 4.5.2).

    values (k,): curvatures along one line (an open line's two end values are left out); group >= 1.
    """
    values = np.asarray(values, dtype=np.float64)
    if not closed:
        values = values[1:-1]
    return float(grouped_absolute_sums(values, np.array([len(values)]), np.array([bool(closed)]), group)[0])


def grouped_absolute_sums(values: np.ndarray, counts: np.ndarray, closed: np.ndarray, group: int) -> np.ndarray:
    """grouped_absolute_sum of many lines at once -> (L,): values (V,) the turning values of the lines one
    after another (counts (L,) each, an open line's ends already left out), closed (L,) bool. A closed
    line's last group wraps round to its first values, an open line's is filled up with zeros."""
    if group < 1:
        raise GeodesicError(f"the curvature group size must be >= 1, got {group}")
    values = np.asarray(values, dtype=np.float64)
    source, group_line = _group_layout(np.asarray(counts, dtype=np.int64), np.asarray(closed, dtype=bool), group,
                                       len(values))
    return _group_totals(values, source, group_line, group, len(counts))


def _group_layout(counts: np.ndarray, closed: np.ndarray, group: int, n_values: int) -> tuple[np.ndarray, np.ndarray]:
    """Where the groups of grouped_absolute_sums take their values: source (G * group,) rows of the values
    (n_values, one past the last row, for the zeros that fill up an open line) and the line of each group (G,)."""
    pad = (-counts) % group
    size = counts + pad                                      # values per line after padding
    line = np.repeat(np.arange(len(counts)), size)
    slot = np.arange(int(size.sum())) - np.repeat(np.cumsum(size) - size, size)  # 0..size - 1 within a line
    first = np.cumsum(counts) - counts
    m = counts[line]
    wrapped = first[line] + slot % np.maximum(m, 1)
    source = np.where((slot < m) | closed[line], wrapped, n_values)
    return source, line[::group]


def _group_totals(values: np.ndarray, source: np.ndarray, group_line: np.ndarray, group: int,
                  n_lines: int) -> np.ndarray:
    """(L,) the sums of |group sums| per line for values (V,) laid out by _group_layout."""
    padded = np.concatenate([values, [0.0]])                 # the last entry: the zero of an open line's fill
    groups = np.abs(padded[source].reshape(-1, group).sum(axis=1))
    # bincount adds each line's groups in order from 0, as np.add.at does
    return np.bincount(group_line, weights=groups, minlength=n_lines)


@dataclass
class DirectionObjectives:
    """The three objectives of Sec. 4.5.2: count f_# (isolines), f_kn and f_kg (rad, grouped sums)."""

    count: int
    normal: float
    geodesic: float

    def as_array(self) -> np.ndarray:
        """(3,) [f_#, f_kn, f_kg]."""
        return np.array([float(self.count), self.normal, self.geodesic])


def direction_objectives(lines, vertices: np.ndarray, faces: np.ndarray, *, group: int = 3,
                         face_normals: np.ndarray | None = None,
                         tables: CurvatureTables | None = None) -> DirectionObjectives:
    """f_#, f_kn, f_kg of a set of isolines (a list of Isoline, or a PackedIsolines) on the mesh (vertices (n, 3),
    faces (m, 3));
    tables: curvature_tables(vertices, faces, face_normals), to reuse over many calls on one mesh."""
    if not len(lines):
        return DirectionObjectives(count=0, normal=0.0, geodesic=0.0)
    if face_normals is None and tables is None:
        face_normals = operators.face_normals(vertices, faces)
    kappa_g, kappa_n, inner = isolines_curvatures(lines, vertices, faces, face_normals, tables=tables)
    if group < 1:
        raise GeodesicError(f"the curvature group size must be >= 1, got {group}")
    if isinstance(lines, PackedIsolines):
        closed, counts = lines.closed, np.diff(lines.start)
    else:
        closed = np.array([line.closed for line in lines])
        counts = np.array([len(line.points) for line in lines])
    # the values that enter the groups, line by line: every point of a closed line, all but the two ends of
    # an open one (a line of fewer than 3 points turns nowhere and adds nothing)
    kept = np.where(counts >= 3, np.where(closed, counts, counts - 2), 0)
    source, group_line = _group_layout(kept, closed, group, int(kept.sum()))
    normal = float(_group_totals(kappa_n[inner], source, group_line, group, len(lines)).sum())
    geodesic = float(_group_totals(kappa_g[inner], source, group_line, group, len(lines)).sum())
    return DirectionObjectives(count=len(lines), normal=normal, geodesic=geodesic)


def weighted_sum(objectives: np.ndarray, weights) -> np.ndarray:
    """F = c_# f_# + c_kn f_kn + c_kg f_kg (Eq. 4.10) for objectives (k, 3) and weights (3,) >= 0 -> (k,)."""
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape != (3,) or (weights < 0).any() or not np.isfinite(weights).all():
        raise GeodesicError(f"the weights of Eq. 4.10 must be three numbers >= 0, got {weights.tolist()}")
    return np.asarray(objectives, dtype=np.float64) @ weights


# ---------------------------------------------------------------------------------------------------
# Contour-parallel objectives (Sec. 4.4.4) on a vertex function
# ---------------------------------------------------------------------------------------------------


def vertex_isoline_curvature(vertices: np.ndarray, faces: np.ndarray, values: np.ndarray,
                             areas: np.ndarray | None = None) -> np.ndarray:
    """kbar_g(v_i) (n,) 1/mm: the geodesic curvature of the isoline of `values` through each vertex, by the
    App. B cotangent formula for div(grad phi / |grad phi|) averaged over the vertex's Voronoi area.

    vertices (n, 3), faces (m, 3), values (n,); areas (n,) mixed Voronoi areas (default computed). Faces
    where the function is flat contribute nothing. Positive where the isoline curves towards lower values
    (the distance from a point on a plane: 1 / r).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    if areas is None:
        areas = operators.mixed_voronoi_areas(vertices, faces)
    cot = operators.corner_cotangents(vertices, faces)  # (m, 3), at each corner
    gradient = np.linalg.norm(face_gradients(vertices, faces, values), axis=1)
    scale = np.where(gradient > 0.0, 1.0 / (2.0 * np.maximum(gradient, 1e-300)), 0.0)
    total = np.zeros(len(vertices))
    for c in range(3):
        i, j, k = faces[:, c], faces[:, (c + 1) % 3], faces[:, (c + 2) % 3]
        # (phi_j - phi_i) cot(angle at k) + (phi_k - phi_i) cot(angle at j)
        term = (values[j] - values[i]) * cot[:, (c + 2) % 3] + (values[k] - values[i]) * cot[:, (c + 1) % 3]
        np.add.at(total, i, term * scale)
    return total / np.maximum(areas, 1e-300)


def interior_mask(n_vertices: int, faces: np.ndarray) -> np.ndarray:
    """(n,) bool: vertices not on the mesh boundary."""
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    undirected, counts = np.unique(np.sort(half, axis=1), axis=0, return_counts=True)
    mask = np.ones(n_vertices, dtype=bool)
    mask[undirected[counts == 1].ravel()] = False
    return mask


def contour_curvature_objective(vertices, faces, values, region: np.ndarray | None = None,
                                areas: np.ndarray | None = None) -> float:
    """f_kg of Sec. 4.4.4: the area-weighted mean of kbar_g(v_i)^2 over the region (n,) bool (default:
    the interior vertices), 1/mm^2."""
    faces = np.asarray(faces, dtype=np.int64)
    if areas is None:
        areas = operators.mixed_voronoi_areas(vertices, faces)
    region = interior_mask(len(vertices), faces) if region is None else np.asarray(region, dtype=bool)
    kappa = vertex_isoline_curvature(vertices, faces, values, areas)
    weight = areas[region]
    return float((weight * kappa[region] ** 2).sum() / max(weight.sum(), 1e-300))


def count_peaks(faces: np.ndarray, values: np.ndarray, region: np.ndarray | None = None) -> int:
    """f_top as a count: interior vertices (or those of region (n,) bool) whose value is above the values
    of all their one-ring neighbours."""
    faces = np.asarray(faces, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    neighbour_max = np.full(len(values), -np.inf)
    np.maximum.at(neighbour_max, half[:, 0], values[half[:, 1]])
    np.maximum.at(neighbour_max, half[:, 1], values[half[:, 0]])
    region = interior_mask(len(values), faces) if region is None else np.asarray(region, dtype=bool)
    return int(np.count_nonzero(region & (values > neighbour_max)))


def gradient_objective(vertices, faces, values, region: np.ndarray | None = None,
                       areas: np.ndarray | None = None, vertex_normals: np.ndarray | None = None) -> float:
    """f_grad of Sec. 4.4.4: the area-weighted mean of max(0, |grad d| - 2, 1 - |grad d|)^2 over the region
    (n,) bool (default: interior vertices; leave out those of triangles touching the medial axis)."""
    faces = np.asarray(faces, dtype=np.int64)
    if areas is None:
        areas = operators.mixed_voronoi_areas(vertices, faces)
    region = interior_mask(len(vertices), faces) if region is None else np.asarray(region, dtype=bool)
    length = np.linalg.norm(vertex_gradients(vertices, faces, values, vertex_normals), axis=1)
    excess = np.maximum(0.0, np.maximum(length - 2.0, 1.0 - length))
    weight = areas[region]
    return float((weight * excess[region] ** 2).sum() / max(weight.sum(), 1e-300))


def _neighbours(n_nodes: int, edges: np.ndarray, lengths: np.ndarray) -> list[list[tuple[int, float]]]:
    adjacency: list[list[tuple[int, float]]] = [[] for _ in range(n_nodes)]
    for (a, b), length in zip(edges.tolist(), lengths.tolist()):
        adjacency[a].append((b, length))
        adjacency[b].append((a, length))
    return adjacency


def _check_graph(weights, edges, lengths, contour_distance):
    weights = np.asarray(weights, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    lengths = np.asarray(lengths, dtype=np.float64)
    contour_distance = np.asarray(contour_distance, dtype=np.float64)
    if len(lengths) != len(edges) or (lengths <= 0).any():
        raise GeodesicError("an axis graph needs one positive length per edge")
    if contour_distance.shape != weights.shape:
        raise GeodesicError("an axis graph needs one contour distance per node")
    if len(edges) and (edges.min() < 0 or edges.max() >= len(weights)):
        raise GeodesicError("an axis graph edge refers to a node that does not exist")
    return weights, edges, lengths, contour_distance


def weight_minima_penalty(weights, edges, lengths, contour_distance) -> float:
    """f_top of Sec. 4.4.4 on a medial axis graph: inner nodes below the interpolation of any two neighbours'
    weights, and leaves below the interpolation of their neighbour and the contour, squared.

    weights (N,) additive weights w_i of the nodes m_i; edges (e, 2) node pairs; lengths (e,) mm along the
    axis d(m_i, m_j); contour_distance (N,) |d(m_i)|, the distance of each node to the contour.
    """
    weights, edges, lengths, contour_distance = _check_graph(weights, edges, lengths, contour_distance)
    total = 0.0
    for i, near in enumerate(_neighbours(len(weights), edges, lengths)):
        if len(near) == 1:
            j, d_ij = near[0]
            # linear interpolation at m_i between the contour (0) and m_j
            interpolated = weights[j] * abs(contour_distance[i]) / (d_ij + abs(contour_distance[i]))
            total += min(0.0, weights[i] - interpolated) ** 2
        elif len(near) > 1:
            pairs = [(a, b) for x, a in enumerate(near) for b in near[x + 1:]]
            for (j, d_ij), (k, d_ik) in pairs:
                # linear interpolation at m_i between m_j and m_k (see the module docstring)
                interpolated = (weights[j] * d_ik + weights[k] * d_ij) / (d_ij + d_ik)
                # the thesis sums over ordered pairs j != k: each unordered pair twice
                total += 2.0 * min(0.0, weights[i] - interpolated) ** 2 / len(pairs)
    return total


def axis_gradient_uniformity(weights, edges, lengths, contour_distance) -> float:
    """f_iso of Sec. 4.4.4: for every node, the squared differences of the weight slopes |w_j - w_i| / d(m_j, m_i)
    towards its neighbours (each unordered pair once), and at a leaf the difference to the slope |w_i| / d(m_i, s(m_i))
    towards the contour. Arguments as weight_minima_penalty."""
    weights, edges, lengths, contour_distance = _check_graph(weights, edges, lengths, contour_distance)
    total = 0.0
    for i, near in enumerate(_neighbours(len(weights), edges, lengths)):
        slopes = [abs(weights[j] - weights[i]) / d for j, d in near]
        if len(near) == 1:
            total += (slopes[0] - abs(weights[i]) / max(abs(contour_distance[i]), 1e-300)) ** 2
        for x in range(len(slopes)):
            for y in range(x + 1, len(slopes)):
                total += 2.0 * (slopes[x] - slopes[y]) ** 2  # ordered pairs j != k, as in the thesis
    return total
