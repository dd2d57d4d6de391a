"""Geodesic distance fields on triangle meshes (thesis Sec. 3.3, 3.4.2-3.4.3, 4.3.1).

`distance(vertices, faces, sources, *, metric=None, weights=None, exact=False) -> (dist, source_id)` and the
reusable `GeodesicSolver`, which keeps its set-up (adjacency, intrinsic triangle geometry, device arrays)
between calls. exact=True: the exact polyhedral distance (MMP without the default's 3-window limit per
half-edge; see GeodesicSolver).

Sources, in exactly one of three forms:
(a) vertex indices: a 1-D integer list or array (k,);
(b) points on the surface: a tuple `(face_index (k,), barycentric (k, 3))` (barycentric coordinates >= 0
    summing to 1 within 1e-6) into the faces passed in;
(c) polylines on the surface: a list of (k_j, 3) float arrays of 3-D points (mm), each point within
    `surface_tolerance_mm` of the surface (default a tenth of the mean edge length). Each polyline is
    re-sampled at half the mean edge length and the samples are moved to their nearest surface points.
    Every piece between consecutive samples is laid into each face it may run through (the faces
    around its end faces) and clipped to it; the clipped part gives the face's vertices their exact
    in-face distance and is propagated as a straight segment source. Pieces on one line merge, so a
    straight polyline on a plane is exact.
Anything else (a tuple that is not a pair, a bare 2-D array, a list mixing forms) is a GeodesicError.
The seeding of each form (the seed values of vertices and the seed windows) is spraytaichi.geodesic.sources.

weights: one additive weight per source point ((a), (b)) or per polyline ((c)); the distance is
d(p) = min_s (d(p, s) - w_s) and may be negative. source_id: index of the nearest weighted source
(per point for (a)/(b), per polyline for (c)); -1 where no source reaches (another component, or
beyond max_distance).

metric: None, or (n, 3, 3) symmetric positive-definite tensors per vertex, turned into edge lengths by
edge scaling with adaptive edge splitting (see metric.py); distances are returned for the input
vertices. The solver works only on the intrinsic edge lengths, so the isotropic and the anisotropic
case share one code path (spraytaichi.compute.geodesic_windows: windows of virtual sources propagated
across edges, every value the length of a real path on the mesh, so never below the geodesic distance
nor the straight chord).

Without a metric, the default mode (exact=False) first halves every edge longer than LONG_EDGE_RATIO (3) times
the median edge, longest edges first, until none is or the working mesh has MAX_GROWTH (4) times the input's
vertices (GeodesicSolver's long_edge_ratio and max_growth; metric.split_long_edges). The new vertices lie on the
input edges, so the surface and its exact distances are unchanged, but every half-edge keeps its own windows:
the default's 3-window limit loses fewer paths across the long edges of CAD fans of thin faces. The new vertices
are flat but start windows of their own, as saddle vertices do (SPLIT_VERTICES_EMIT); distances are returned for
the input vertices.

Requirements on the mesh: consistently oriented, edge-manifold and vertex-manifold (boundaries
allowed); otherwise MeshError.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from ..errors import GeodesicError, MeshError
from ..surface.mesh import mesh_arrays
from . import metric as metric_module
from .sources import SeedMesh, face_segment_seeds, seeds


def corner_angles(len_next: np.ndarray) -> np.ndarray:
    """Interior angles (m, 3) rad from the edge lengths len_next (m, 3) (edge v_i -> v_i+1), law of cosines."""
    a = len_next                      # edge to the next vertex
    b = np.roll(len_next, 1, axis=1)  # edge from the previous vertex (v_i-1 -> v_i)
    o = np.roll(len_next, -1, axis=1)  # opposite edge (v_i+1 -> v_i+2)
    cosine = (a * a + b * b - o * o) / (2.0 * a * b)
    return np.arccos(np.clip(cosine, -1.0, 1.0))


def corner_angles_3d(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angles (m, 3) rad of the faces (m, 3) from the 3-D corners (n, 3), as atan2(|cross|, dot): full
    precision also at corners near 0 or pi, where the law of cosines keeps only half the digits."""
    corner = vertices[faces]
    angles = np.empty(faces.shape)
    for i in range(3):
        a = corner[:, (i + 1) % 3] - corner[:, i]
        b = corner[:, (i + 2) % 3] - corner[:, i]
        angles[:, i] = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
    return angles


def fan_coordinates(faces: np.ndarray, n_vertices: int, angles: np.ndarray):
    """Angle coordinate of every face corner around its vertex.

    faces (m, 3) consistently oriented; angles (m, 3) rad. Counter-clockwise around vertex v, corner
    (f, i) spans [start, start + angle] where start is the sum of the angles of the corners before it
    (a boundary vertex starts at its first boundary edge, an interior vertex at its lowest corner).
    Returns ang_next (3m,) (direction v_i -> v_i+1), ang_prev (3m,) (direction v_i -> v_i-1),
    theta_sum (n,), boundary (n,) bool. MeshError for inconsistent orientation or non-manifold parts.
    """
    m = len(faces)
    v = faces.ravel()
    nxt = np.roll(faces, -1, axis=1).ravel()
    prv = np.roll(faces, 1, axis=1).ravel()
    key = v * n_vertices + nxt  # half-edge v -> next at each corner
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    dup = np.flatnonzero(sorted_key[1:] == sorted_key[:-1])
    if len(dup):
        c = order[dup[0]]
        raise MeshError(f"edge ({int(v[c])}, {int(nxt[c])}) is used twice in the same direction (faces {c // 3} and "
                        f"{order[dup[0] + 1] // 3}): the mesh is not consistently oriented or not edge-manifold")
    # the counter-clockwise next corner around v is in the face holding half-edge v -> prev
    query = v * n_vertices + prv
    pos = np.minimum(np.searchsorted(sorted_key, query), len(sorted_key) - 1)
    next_corner = np.where(sorted_key[pos] == query, order[pos], -1)
    prev_corner = np.full(3 * m, -1, dtype=np.int64)
    has_next = next_corner >= 0
    prev_corner[next_corner[has_next]] = np.flatnonzero(has_next)
    is_head = prev_corner < 0
    heads_per_vertex = np.bincount(v[is_head], minlength=n_vertices)
    if (heads_per_vertex > 1).any():
        bad = int(np.flatnonzero(heads_per_vertex > 1)[0])
        raise MeshError(f"vertex {bad} is not manifold (several face fans meet there)")
    boundary = heads_per_vertex > 0
    # interior vertices: cut the cycle at the lowest corner
    lowest = np.full(n_vertices, 3 * m, dtype=np.int64)
    np.minimum.at(lowest, v, np.arange(3 * m))
    interior_heads = lowest[(~boundary) & (lowest < 3 * m)]
    prev_corner[interior_heads] = -1
    theta = angles.ravel()
    # pointer jumping along the prev chains: start[c] = sum of the angles of all corners before c
    start = np.where(prev_corner >= 0, theta[np.maximum(prev_corner, 0)], 0.0)
    pointer = prev_corner.copy()
    for _ in range(64):
        live = pointer >= 0
        if not live.any():
            break
        start = start + np.where(live, start[np.maximum(pointer, 0)], 0.0)
        pointer = np.where(live, pointer[np.maximum(pointer, 0)], -1)
    if (pointer >= 0).any():
        bad = int(v[np.flatnonzero(pointer >= 0)[0]])
        raise MeshError(f"vertex {bad} is not manifold (several face fans meet there)")
    theta_sum = np.bincount(v, weights=theta, minlength=n_vertices)
    return start, start + theta, theta_sum, boundary


def face_layouts(len_next: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Planar positions (m, 3, 2) of the corners: v0 at the origin, v1 on the +x axis, v2 above (ccw)."""
    m = len(len_next)
    layout = np.zeros((m, 3, 2))
    layout[:, 1, 0] = len_next[:, 0]
    layout[:, 2, 0] = len_next[:, 2] * np.cos(angles[:, 0])
    layout[:, 2, 1] = len_next[:, 2] * np.sin(angles[:, 0])
    return layout


# The triangle-inequality margin (relative) for the mesh's own edge lengths (metric None). They violate the
# inequality only by round-off, and every edge the margin shortens shortens the distances along it: with
# the metric case's 1e-6, rows of collinear CAD vertices (fans of flat faces) carried paths up to 1e-6
# relative below the straight chord, and the exact mode was 0.06 % off libigl on laikago's chassis
# (docs/reproductions.md, geodesics on unseen meshes).
ISOTROPIC_MARGIN = 1e-12


def flat_face_message(faces: np.ndarray, len_next: np.ndarray) -> str:
    """The error for an isotropic mesh whose edge lengths (m, 3) cannot keep the triangle inequality: name the
    flattest face and what makes it so."""
    excess = (len_next.sum(axis=1) - len_next.max(axis=1)) / len_next.max(axis=1) - 1.0
    f = int(np.argmin(excess))
    ratio = len_next[f].min() / len_next[f].max()
    return (f"face {f} {faces[f].tolist()} is flat to round-off (its two shorter edges exceed the longest by "
            f"{excess[f]:.1e} relative; shortest/longest edge {ratio:.1e}): two of its vertices nearly coincide or "
            "its corners are collinear, and the faces around it cannot keep the triangle inequality even by a "
            "round-off margin: merge the nearly coincident vertices or drop the face")


# Intrinsic refinement of the default mode (metric None): every edge longer than LONG_EDGE_RATIO times the median
# edge is halved (longest-edge bisection, metric.split_long_edges) until none is or the mesh has MAX_GROWTH times
# the input's vertices. A halved edge lies in the input surface, so the exact distances stay the same, but each
# half keeps its own 3 windows, and the vertex added starts windows of its own (SPLIT_VERTICES_EMIT), as a saddle
# vertex does: the end-vertex test drops windows that such a vertex dominates, so without its own windows the
# paths through it would be lost (the differential's motor cover went 0.29 -> 2.15 % mean so). Of the 179 unseen
# meshes of issue 10's survey (pybullet's data, trimesh primitives) 173 meet bar 1 so (151 unrefined) and none
# gets worse, for a median 1.8x the CPU time per solve on the 158 that are refined (up to 11x: the microtaur
# channel, 92 -> 1,051 ms, where the exact mode takes 254 ms). The exact mode is not refined: it is exact already,
# and splitting made it slower (differential ring 47 -> 86 s). No project shape has an edge beyond 2.5 times its
# median, so none is refined.
LONG_EDGE_RATIO = 3.0
MAX_GROWTH = 4.0
SPLIT_VERTICES_EMIT = True


def input_mean_edge(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Mean 3-D edge length (mm) of the mesh (each undirected edge once)."""
    edges, _ = metric_module.unique_edges(faces)
    return float(np.mean(np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1)))


def split_long_isotropic_edges(vertices: np.ndarray, faces: np.ndarray, long_edge_ratio: float | None,
                               max_growth: float) -> metric_module.RefinedMesh:
    """The working mesh of an isotropic solve: the input (vertices (n, 3), faces (m, 3)) with every edge longer
    than long_edge_ratio times the median edge halved, up to max_growth * n vertices (metric.split_long_edges);
    the input itself (as a RefinedMesh of 0 rounds) for long_edge_ratio None or where no edge is that long."""
    def is_number(x):
        return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))

    if long_edge_ratio is not None and not (is_number(long_edge_ratio) and long_edge_ratio > 0):
        raise GeodesicError(f"long_edge_ratio must be a positive number or None, got {long_edge_ratio!r}")
    if not (is_number(max_growth) and max_growth >= 1.0):
        raise GeodesicError(f"max_growth must be a number >= 1, got {max_growth!r}")
    edges, _ = metric_module.unique_edges(faces)
    lengths = np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1)
    limit = np.inf if long_edge_ratio is None else float(long_edge_ratio) * float(np.median(lengths))
    if not (lengths > limit).any():
        return metric_module.RefinedMesh(vertices, faces, np.zeros((len(vertices), 0)), np.arange(len(faces)),
                                         len(vertices), 0)
    return metric_module.split_long_edges(vertices, faces, limit, max_vertices=int(max_growth * len(vertices)))


class GeodesicSolver:
    """Geodesic distances on one mesh, set up once and solved for many source sets.

    vertices (n, 3) mm, faces (m, 3) int (consistently oriented, manifold). metric: None or (n, 3, 3)
    SPD tensors per vertex (Sec. 3.4.2, edge scaling with adaptive splitting; split_threshold is the
    relative difference of the endpoint scaling factors above which an edge is split, see metric.py).
    Distances are lengths of real paths on the (metric-scaled) mesh, found by window propagation
    (spraytaichi.compute.geodesic_windows); against exact MMP distances on saddle-rich meshes (torus,
    noisy sphere, noisy plate) the mean error is below 0.1 % (see the README's geodesic table).

    exact: False (default) keeps at most 3 windows per half-edge (fast, about 0.03 % mean error, flat under
    refinement); True runs MMP without that limit (overlapping windows trimmed exactly, as many per half-edge
    as needed): the exact polyhedral distance up to round-off, for 1.4-2.2x the time on noisy and CAD meshes
    and more (7-42x on a torus of 5,400-86,400 faces) where many vertices are nearly flat saddles (see
    spraytaichi.compute.geodesic_windows and docs/reproductions.md, issue 10).

    long_edge_ratio, max_growth (default mode without a metric only; see the module docstring): edges longer
    than long_edge_ratio times the median edge are halved until none is or the working mesh has max_growth
    times the input's vertices; long_edge_ratio None keeps the input mesh. The exact mode never splits: its
    distances are exact on the input already. split_rounds: the rounds of splitting done (metric or length).
    """

    def __init__(self, vertices, faces, metric=None, *, split_threshold: float = 0.25, max_split_rounds: int = 6,
                 exact: bool = False, long_edge_ratio: float | None = LONG_EDGE_RATIO,
                 max_growth: float = MAX_GROWTH):
        from ..compute.geodesic_windows import WindowMesh

        if not isinstance(exact, (bool, np.bool_)):
            raise GeodesicError(f"exact must be True or False, got {exact!r}")
        self.exact = bool(exact)

        vertices, faces = mesh_arrays(vertices, faces, error=MeshError)
        self.n_vertices = len(vertices)
        self.n_faces = len(faces)
        self.input_faces = faces
        self.input_vertices = vertices
        if metric is None:
            ratio = None if self.exact else long_edge_ratio
            refined = split_long_isotropic_edges(vertices, faces, ratio, max_growth)
            work_vertices, work_faces, self.parent_face = refined.vertices, refined.faces, refined.parent_face
            self.split_rounds = refined.rounds
            flat = np.arange(len(work_vertices)) >= len(vertices)  # added inside input edges: flat by construction
            edges, face_edges = metric_module.unique_edges(work_faces)
            lengths = np.linalg.norm(work_vertices[edges[:, 1]] - work_vertices[edges[:, 0]], axis=1)
            mean_edge_3d = input_mean_edge(vertices, faces)
        else:
            tensors = metric_module.check_metric(metric, len(vertices))
            refined = metric_module.split_edges(vertices, faces, tensors, threshold=split_threshold,
                                                max_rounds=max_split_rounds)
            work_vertices, work_faces, self.parent_face = refined.vertices, refined.faces, refined.parent_face
            edges, face_edges = metric_module.unique_edges(work_faces)
            lengths = metric_module.scaled_edge_lengths(work_vertices, edges, refined.tensors)
            mean_edge_3d = float(np.mean(np.linalg.norm(work_vertices[edges[:, 1]] - work_vertices[edges[:, 0]],
                                                        axis=1)))
            self.split_rounds = refined.rounds
            flat = np.zeros(len(work_vertices), dtype=bool)  # a split vertex's angle sum follows the metric
        if (lengths <= 0).any():
            e = edges[np.flatnonzero(lengths <= 0)[0]]
            raise MeshError(f"edge ({int(e[0])}, {int(e[1])}) has zero length")
        margin = 1e-6 if metric is not None else ISOTROPIC_MARGIN
        try:
            lengths = metric_module.enforce_triangle_inequality(lengths, face_edges, relative_margin=margin)
        except GeodesicError:
            if metric is not None:
                raise
            raise MeshError(flat_face_message(work_faces, lengths[face_edges])) from None
        self.vertices = work_vertices
        self.faces = work_faces
        self.len_next = lengths[face_edges]  # (M, 3) metric length of edge v_i -> v_i+1
        # split faces: corners near pi (a thin face's long edge halved), where only the 3-D angles are exact enough
        # (with the law of cosines paths fell up to 5e-9 relative below the chord on laikago's chassis)
        refined_isotropic = metric is None and len(work_faces) > len(faces)
        self.angles = corner_angles_3d(work_vertices, work_faces) if refined_isotropic else corner_angles(self.len_next)
        _, _, theta_sum, boundary = fan_coordinates(work_faces, len(work_vertices), self.angles)
        self.layout = face_layouts(self.len_next, self.angles)
        self.mean_edge_3d = mean_edge_3d
        # shortest paths bend only at saddle and boundary vertices: those start windows of their own. A vertex
        # added inside an input edge is flat (its angle sum may round above 2 pi next to a sliver face), but starts
        # windows where SPLIT_VERTICES_EMIT: the end-vertex test drops what it dominates
        saddle = theta_sum > 2.0 * np.pi * (1.0 + 1e-9)
        bends = boundary | saddle | flat if SPLIT_VERTICES_EMIT else boundary | (saddle & ~flat)
        counted = ~boundary & ~flat
        self.saddle_fraction = float(np.mean(theta_sum[counted] > 2.0 * np.pi)) if counted.any() else 0.0
        self._mesh = WindowMesh(self.layout, self.len_next, work_faces, len(work_vertices), pseudo_sources=bends,
                                exact=self.exact)
        self._seed_mesh = SeedMesh(work_vertices, work_faces, self.layout, self.len_next, self._mesh.twin,
                                   self._mesh.unfold, self.mean_edge_3d, vertices, faces, self.parent_face)

    @property
    def windows_processed(self) -> int:
        """Windows processed in the last solve (a work measure)."""
        return self._mesh.last_windows

    @property
    def work_counters(self) -> dict:
        """What the last solve did (spraytaichi.compute.geodesic_windows.COUNTER_NAMES -> count): windows
        offered, stored, processed, heap pushes, stale pops, ... (for profiling)."""
        return dict(self._mesh.last_counters)

    # ----------------------------------------------------------------------------------------------
    def solve(self, sources, weights=None, *, max_distance: float | None = None,
              surface_tolerance_mm: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Distances (n,) float64 and nearest-source ids (n,) int64 for the input vertices.

        sources, weights: see the module docstring. max_distance: stop propagating beyond this
        (weighted) distance; vertices beyond it get inf and source id -1.
        """
        return self._solve_seeds(seeds(self._seed_mesh, sources, weights, surface_tolerance_mm), max_distance)

    def solve_face_segments(self, faces, start, end, *, max_distance: float | None = None
                            ) -> tuple[np.ndarray, np.ndarray]:
        """Distances (n,) float64 and source ids (n,) int64 (0, or -1 where not reached) from one source made
        of segments start -> end (k, 3) mm, each lying in the input face faces (k,): the polyline source
        form for polylines whose faces are known (the pieces of an isoline), without locating its points
        (spraytaichi.geodesic.sources.face_segment_seeds). max_distance: as in solve."""
        return self._solve_seeds(face_segment_seeds(self._seed_mesh, faces, start, end), max_distance)

    def _solve_seeds(self, seeded, max_distance: float | None) -> tuple[np.ndarray, np.ndarray]:
        """One window solve from seeded = (vertex seeds, window seeds, on_source) as the seeding functions
        return them: distances (n,) and source ids (n,) for the input vertices, inf and -1 beyond
        max_distance."""
        limit = math.inf if max_distance is None else float(max_distance)
        if math.isnan(limit):
            raise GeodesicError("max_distance must be a number, got nan")
        vertex_seeds, window_seeds, on_source = seeded
        dist, sid = self._mesh.solve(vertex_seeds, window_seeds, max_distance=limit, on_source=on_source)
        dist = dist[: self.n_vertices].copy()
        sid = sid[: self.n_vertices].astype(np.int64)
        dist[dist > limit] = np.inf
        sid[~np.isfinite(dist)] = -1
        return dist, sid


def distance(vertices, faces, sources, *, metric=None, weights=None, exact: bool = False
             ) -> tuple[np.ndarray, np.ndarray]:
    """Geodesic distance (n,) float64 from the sources and the nearest-source id (n,) int64.

    vertices (n, 3) mm, faces (m, 3); sources, weights, metric: see the module docstring; exact: see
    GeodesicSolver. For many solves on one mesh, build a GeodesicSolver once instead.
    """
    return GeodesicSolver(vertices, faces, metric=metric, exact=exact).solve(sources, weights=weights)
