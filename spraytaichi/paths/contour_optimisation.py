"""Contour-parallel isoline optimisation by weighted medial axes (thesis Sec. 4.4, Eq. 4.1-4.9).

Pieces (one function or class each):
- `control_nodes(axis, tolerance=...)`: the finitely controllable weight function of Sec. 4.4.2. The
  nodes of the pruned axis (points of degree != 2) are control points; then, on each chain of axis
  points between two control points, the point where the boundary distance d(m, s(m)) deviates most
  from the linear interpolation between them is inserted, until no deviation exceeds `tolerance` (mm)
  or `max_nodes` is reached. A weight per control point, interpolated linearly in arc length along the
  chains, gives a weight w(m) to every axis point.
- `contour_problem(surface, axis, nodes)` -> `ContourProblem`: what every evaluation needs, computed once:
  the boundary distance d_S (n,) (Eq. 4.2: d_{A_S,d} = -d_S, the equivalent representation of 4.4.1),
  m(p) (n,), the axis point nearest to each vertex under the axis's own weights d(m, s(m)) (Eq. 4.7,
  one solve of `medial_axis_distance`), the axis-graph distances between axis points, and sparse
  operators for the curvature and the gradients.
- The contour-parallelism constraint (Sec. 4.4.3) is built into the function evaluated, not imposed
  as bounds or a penalty: with alpha_S(p) = d_{A_S,d}(p) / d_{A^_S,d}(m(p)) (Eq. 4.8, relative to the
  original contour S) the optimised function is d^(p) = alpha_S(p) d_{A^_S,w}(m(p)) (Eq. 4.5), whose
  zero isoline is S for every weighting. Since d_{A^,d}(m) = -d(m, s(m)) on the axis,
      depth(p) := -d^(p) = d_S(p) * v(m(p)) / d(m(p), s(m(p))),   v(m) := -d_{A^_S,w}(m).
  Only v on the axis is needed. v(m) = max_m' (w(m') - d(m, m')) (Eq. 4.4 at an axis point) equals
  w(m) unless the weights rise faster than 1 per mm somewhere; it is computed with d(m, m') the
  distance along the axis graph (`axis_values`, exact on a straight axis, an upper bound of the
  geodesic distance elsewhere), or, as a check, from one geodesic solve of Eq. 4.4
  (`ContourProblem.depth(weights, exact=True)`).
- The objectives of Sec. 4.4.4 on depth (the positive form of d^; same isolines, same curvature
  magnitudes and gradient lengths): f_kg, the area-weighted mean square of the App. B vertex curvature
  kbar_g over the region; f_grad, the area-weighted mean square distance of |grad d^| to [1, 2] over
  the region without the vertices of faces holding an axis point; f_top and f_iso on the control-node
  graph (lengths along the axis). These are engineer B's `paths/isoline_quality.py` functions:
  `weight_minima_penalty`, `axis_gradient_uniformity` are called as they are; f_kg and f_grad are the
  same formulas as `contour_curvature_objective`, `gradient_objective` with their operators built
  once as sparse matrices (an evaluation is two sparse products instead of rebuilding the cotangents,
  normals and 3 x 3 solves; tests check both agree to round-off).
- `combined_objective` (Eq. 4.9, default c = 100 / 30 / 300 / 1), `optimise_contour` (CMA-ES, `cma`),
  `pareto_contour` (the MO-CMA-ES of `paths.mo_cma_es`).
- `persistent_peaks(faces, values, min_prominence)`: the number of peaks of a function, counting only
  maxima that rise more than min_prominence (mm) above the saddle where they join a higher one; a
  distance function's flat ridges make many one-vertex maxima of round-off size, which the plain count
  (`count_peaks`) reports as peaks.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import shortest_path

from ..errors import GeodesicError
from ..geodesic.fields import tangent_edge_system
from ..geodesic.medial_axis import MedialAxis, medial_axis_distance
from ..surface import operators
from .isoline_quality import axis_gradient_uniformity, interior_mask, weight_minima_penalty


@dataclass(frozen=True)
class ObjectiveWeights:
    """The weights c of Eq. 4.9 (the thesis's Sec. 4.4.6 values by default)."""

    kg: float = 100.0
    top: float = 30.0
    grad: float = 300.0
    iso: float = 1.0

    def as_array(self) -> np.ndarray:
        return np.array([self.kg, self.top, self.grad, self.iso])


@dataclass
class ContourObjectives:
    """f_kg (1/mm^2), f_top, f_grad, f_iso of Sec. 4.4.4 for one weighting."""

    kg: float
    top: float
    grad: float
    iso: float

    def as_array(self) -> np.ndarray:
        """(4,) [f_kg, f_top, f_grad, f_iso]."""
        return np.array([self.kg, self.top, self.grad, self.iso])


def combined_objective(objectives: ContourObjectives, weights: ObjectiveWeights = ObjectiveWeights()) -> float:
    """f = c_kg f_kg + c_top f_top + c_grad f_grad + c_iso f_iso (Eq. 4.9)."""
    return float(objectives.as_array() @ weights.as_array())


@dataclass(eq=False)
class ControlNodes:
    """The control points of the weight function (Sec. 4.4.2).

    point (N,): the axis point of each node; edges (c, 2): nodes joined by a chain of axis points;
    lengths (c,) mm along the axis; point_nodes (k, 2) and point_mix (k, 2): for every axis point the two
    nodes and the linear weights that interpolate it; deviation: the largest |d(m, s(m)) - interpolated|
    left, mm.
    """

    point: np.ndarray
    edges: np.ndarray
    lengths: np.ndarray
    point_nodes: np.ndarray
    point_mix: np.ndarray
    deviation: float

    @property
    def count(self) -> int:
        return len(self.point)

    def interpolate(self, weights: np.ndarray) -> np.ndarray:
        """Weights (k,) at the axis points from node weights (N,)."""
        return (np.asarray(weights, dtype=np.float64)[self.point_nodes] * self.point_mix).sum(axis=1)

    @property
    def degree(self) -> np.ndarray:
        """(N,) number of node-graph edges at each node (1: a leaf)."""
        return np.bincount(self.edges.ravel(), minlength=self.count)


def axis_chains(axis: MedialAxis) -> list[np.ndarray]:
    """The axis as chains of point indices (each (c,), at least two points) between points of degree
    != 2; a component that is a closed curve is cut at its first point (the chain starts and ends there)."""
    degree = axis.degree
    neighbours: list[list[tuple[int, int]]] = [[] for _ in range(axis.count)]
    for e, (p, q) in enumerate(axis.edges.tolist()):
        neighbours[p].append((q, e))
        neighbours[q].append((p, e))
    used = np.zeros(len(axis.edges), dtype=bool)
    chains = []

    def walk(start: int, q: int, e: int) -> np.ndarray:
        chain, previous, current = [start], e, q
        used[e] = True
        chain.append(current)
        while degree[current] == 2 and current != start:
            q, e = next((q, e) for q, e in neighbours[current] if e != previous)
            if used[e]:
                break
            used[e] = True
            chain.append(q)
            previous, current = e, q
        return np.asarray(chain, dtype=np.int64)

    for start in np.flatnonzero(degree != 2).tolist():
        for q, e in neighbours[start]:
            if not used[e]:
                chains.append(walk(start, q, e))
    for e in range(len(axis.edges)):  # closed curves: no point of degree != 2
        if not used[e]:
            start, q = int(axis.edges[e, 0]), int(axis.edges[e, 1])
            chains.append(walk(start, q, e))
    return chains


def control_nodes(axis: MedialAxis, *, tolerance: float = 1.0, max_nodes: int = 64) -> ControlNodes:
    """Control points of a piecewise-linear weight function on the axis (Sec. 4.4.2; module docstring).

    tolerance: mm, the largest deviation of the interpolated boundary distance allowed; max_nodes: the
    most nodes to insert. A closed curve gets at least three nodes, a chain joining two nodes at least
    one inner one when it is long (so the node graph has no double edges).
    """
    if axis.count == 0 or len(axis.edges) == 0:
        raise GeodesicError("the medial axis has no edges, so it has no weight function to control")
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise GeodesicError(f"tolerance must be a number > 0, got {tolerance!r}")
    chains = axis_chains(axis)
    arcs = [np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(axis.points[c], axis=0), axis=1))]) for c in chains]
    # the control positions (indices into each chain), ends first
    cuts = [[0, len(c) - 1] for c in chains]
    for j, c in enumerate(chains):
        if c[0] == c[-1]:  # a closed curve: two more nodes at a third and two thirds of its length
            cuts[j] = sorted({0, len(c) - 1, *np.searchsorted(arcs[j], arcs[j][-1] * np.array([1, 2]) / 3).tolist()})
    seen_pairs: set[tuple[int, int]] = set()
    for j, c in enumerate(chains):  # two chains between the same two nodes: a middle node on the second
        pair = (min(c[0], c[-1]), max(c[0], c[-1]))
        if pair in seen_pairs and len(cuts[j]) == 2 and len(c) > 2:
            cuts[j] = [0, len(c) // 2, len(c) - 1]
        seen_pairs.add(pair)

    def worst(j: int) -> tuple[float, int]:
        c, s, cut = chains[j], arcs[j], cuts[j]
        d = axis.distance[c]
        interpolated = np.interp(s, s[cut], d[cut])
        deviation = np.abs(d - interpolated)
        deviation[cut] = 0.0
        i = int(np.argmax(deviation))
        return float(deviation[i]), i

    count = len({int(c[i]) for j, c in enumerate(chains) for i in cuts[j]})
    while count < max_nodes:
        candidates = [worst(j) for j in range(len(chains))]
        j = int(np.argmax([value for value, _ in candidates]))
        if candidates[j][0] <= tolerance:
            break
        cuts[j] = sorted(cuts[j] + [candidates[j][1]])
        count += 1
    deviation = max(worst(j)[0] for j in range(len(chains)))
    node_of_point: dict[int, int] = {}
    for j, c in enumerate(chains):
        for i in cuts[j]:
            node_of_point.setdefault(int(c[i]), len(node_of_point))
    point = np.array(sorted(node_of_point, key=node_of_point.get), dtype=np.int64)
    edges, lengths = [], []
    point_nodes = np.zeros((axis.count, 2), dtype=np.int64)
    point_mix = np.zeros((axis.count, 2))
    for j, c in enumerate(chains):
        s = arcs[j]
        for lo, hi in zip(cuts[j][:-1], cuts[j][1:]):
            a, b = node_of_point[int(c[lo])], node_of_point[int(c[hi])]
            edges.append((a, b))
            lengths.append(s[hi] - s[lo])
            t = (s[lo:hi + 1] - s[lo]) / max(s[hi] - s[lo], 1e-300)
            point_nodes[c[lo:hi + 1]] = (a, b)
            point_mix[c[lo:hi + 1]] = np.column_stack([1.0 - t, t])
    # a point on no chain (an isolated one) takes the weight of the node nearest in space
    alone = np.flatnonzero(point_mix.sum(axis=1) == 0)
    if len(alone):
        nearest = np.argmin(np.linalg.norm(axis.points[alone, None] - axis.points[point][None], axis=2), axis=1)
        point_nodes[alone] = nearest[:, None]
        point_mix[alone] = (1.0, 0.0)
    return ControlNodes(point, np.asarray(edges, dtype=np.int64), np.asarray(lengths), point_nodes, point_mix,
                        deviation)


@dataclass(eq=False)
class ContourProblem:
    """Everything an evaluation of a node weighting needs (module docstring).

    surface; axis (the pruned MedialAxis, k points); nodes (ControlNodes, N); boundary_distance (n,) d_S,
    mm; nearest (n,) m(p) of Eq. 4.7 (-1 where no axis point is reached); axis_distance (k, k) mm along
    the axis graph; region (n,) bool, the vertices of f_kg; gradient_region (n,) bool, those of f_grad;
    areas (n,) mixed Voronoi areas; fixed (N,) bool, the nodes held at their initial weight.
    """

    surface: object
    axis: MedialAxis
    nodes: ControlNodes
    boundary_distance: np.ndarray
    nearest: np.ndarray
    axis_distance: np.ndarray
    region: np.ndarray
    gradient_region: np.ndarray
    areas: np.ndarray
    fixed: np.ndarray
    curvature_terms: sparse.csr_matrix = field(repr=False)
    face_gradient: sparse.csr_matrix = field(repr=False)
    corner_sum: sparse.csr_matrix = field(repr=False)
    vertex_gradient: sparse.csr_matrix = field(repr=False)

    @property
    def initial_weights(self) -> np.ndarray:
        """(N,) the boundary distance at the nodes: the weighting for which depth = d_S (Eq. 4.2)."""
        return self.axis.distance[self.nodes.point].copy()

    def axis_values(self, weights: np.ndarray) -> np.ndarray:
        """v(m) = -d_{A^,w}(m) = max_m' (w(m') - d(m, m')) (k,) at the axis points for node weights (N,),
        with d along the axis graph."""
        w = self.nodes.interpolate(weights)
        return (w[None, :] - self.axis_distance).max(axis=1)

    def depth(self, weights, *, exact: bool = False) -> np.ndarray:
        """-d^ (n,) mm, the contour-parallel function of Eq. 4.5 / 4.8 for node weights (N,); exact=True
        takes v from one geodesic solve of Eq. 4.4 instead of the axis graph."""
        weights = self.check_weights(weights)
        v = self.exact_axis_values(weights) if exact else self.axis_values(weights)
        m = np.maximum(self.nearest, 0)
        ratio = np.where(self.nearest >= 0, v[m] / np.maximum(self.axis.distance[m], 1e-300), 1.0)
        return self.boundary_distance * ratio

    def exact_axis_values(self, weights: np.ndarray) -> np.ndarray:
        """v(m) (k,) from the geodesic solve of Eq. 4.4 (medial_axis_distance): the larger of w(m) and
        -value(c) - |c - m| over the corners c of m's face (value(m) <= value(c) + |c - m|)."""
        w = self.nodes.interpolate(weights)
        values, _ = medial_axis_distance(self.surface, self.axis, w)
        corners = self.surface.faces[self.axis.face]  # (k, 3)
        reach = -values[corners] - np.linalg.norm(self.surface.vertices[corners] - self.axis.points[:, None], axis=2)
        return np.maximum(w, reach.max(axis=1))

    def check_weights(self, weights) -> np.ndarray:
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != (self.nodes.count,) or not np.isfinite(weights).all():
            raise GeodesicError(f"node weights must be {self.nodes.count} finite numbers, got shape {weights.shape}")
        return weights

    def curvature(self, depth: np.ndarray) -> np.ndarray:
        """kbar_g (n,) 1/mm of App. B for a vertex function (n,) (as isoline_quality.vertex_isoline_curvature)."""
        gradient = np.linalg.norm((self.face_gradient @ depth).reshape(-1, 3), axis=1)
        scale = np.where(gradient > 0.0, 1.0 / (2.0 * np.maximum(gradient, 1e-300)), 0.0)
        terms = (self.curvature_terms @ depth).reshape(-1, 3) * scale[:, None]
        return (self.corner_sum @ terms.ravel()) / np.maximum(self.areas, 1e-300)

    def gradient_length(self, depth: np.ndarray) -> np.ndarray:
        """|grad| (n,) at the vertices by the App. A least squares (as geodesic.fields.vertex_gradients)."""
        return np.linalg.norm((self.vertex_gradient @ depth).reshape(-1, 3), axis=1)

    def objectives(self, weights, depth: np.ndarray | None = None, *, exact: bool = False) -> ContourObjectives:
        """The four objectives of Sec. 4.4.4 for node weights (N,) (depth (n,) when already computed;
        exact: see depth)."""
        weights = self.check_weights(weights)
        depth = self.depth(weights, exact=exact) if depth is None else depth
        kappa = self.curvature(depth)
        a = self.areas[self.region]
        kg = float((a * kappa[self.region] ** 2).sum() / max(a.sum(), 1e-300))
        length = self.gradient_length(depth)[self.gradient_region]
        excess = np.maximum(0.0, np.maximum(length - 2.0, 1.0 - length))
        a = self.areas[self.gradient_region]
        grad = float((a * excess ** 2).sum() / max(a.sum(), 1e-300))
        contour = self.axis.distance[self.nodes.point]
        top = weight_minima_penalty(weights, self.nodes.edges, self.nodes.lengths, contour)
        iso = axis_gradient_uniformity(weights, self.nodes.edges, self.nodes.lengths, contour)
        return ContourObjectives(kg=kg, top=float(top), grad=grad, iso=float(iso))

    def objectives_batch(self, weights, chunk: int = 16) -> np.ndarray:
        """(b, 4) [f_kg, f_top, f_grad, f_iso] for node weightings (b, N): objectives() row by row (the same
        numbers up to round-off), with the sparse operators applied to `chunk` depths at a time (one sparse
        times dense product each: about twice as fast per weighting; larger chunks fall out of cache)."""
        W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        if W.ndim != 2 or W.shape[1] != self.nodes.count or not np.isfinite(W).all():
            raise GeodesicError(f"node weights must be (b, {self.nodes.count}) finite numbers, got shape {W.shape}")
        if len(W) > chunk:
            return np.vstack([self.objectives_batch(W[s:s + chunk], chunk) for s in range(0, len(W), chunk)])
        depth = self.depth_batch(W)  # (n, b)
        b, n = len(W), len(self.boundary_distance)
        g = (self.face_gradient @ depth).reshape(-1, 3, b)
        gradient = np.sqrt(np.einsum("mab,mab->mb", g, g))  # (m, b)
        scale = np.where(gradient > 0.0, 1.0 / (2.0 * np.maximum(gradient, 1e-300)), 0.0)
        terms = (self.curvature_terms @ depth).reshape(-1, 3, b) * scale[:, None, :]
        kappa = (self.corner_sum @ terms.reshape(-1, b)) / np.maximum(self.areas, 1e-300)[:, None]
        a = self.areas[self.region]
        kg = (a[:, None] * kappa[self.region] ** 2).sum(axis=0) / max(a.sum(), 1e-300)
        g = (self.vertex_gradient @ depth).reshape(n, 3, b)[self.gradient_region]
        length = np.sqrt(np.einsum("mab,mab->mb", g, g))
        excess = np.maximum(0.0, np.maximum(length - 2.0, 1.0 - length))
        a = self.areas[self.gradient_region]
        grad = (a[:, None] * excess ** 2).sum(axis=0) / max(a.sum(), 1e-300)
        contour = self.axis.distance[self.nodes.point]
        top = [weight_minima_penalty(w, self.nodes.edges, self.nodes.lengths, contour) for w in W]
        iso = [axis_gradient_uniformity(w, self.nodes.edges, self.nodes.lengths, contour) for w in W]
        return np.column_stack([kg, top, grad, iso])

    def depth_batch(self, W: np.ndarray, chunk: int = 16) -> np.ndarray:
        """depth (n, b) for node weightings W (b, N), as depth() column by column (axis-graph Eq. 4.4);
        `chunk` weightings at a time keep the (chunk, k, k) maximum small."""
        v = np.empty((len(W), self.axis.count))
        for start in range(0, len(W), chunk):
            w = (W[start:start + chunk, self.nodes.point_nodes] * self.nodes.point_mix).sum(axis=2)  # (c, k)
            v[start:start + chunk] = (w[:, None, :] - self.axis_distance[None]).max(axis=2)
        m = np.maximum(self.nearest, 0)
        ratio = np.where((self.nearest >= 0)[:, None], v[:, m].T / np.maximum(self.axis.distance[m], 1e-300)[:, None],
                         1.0)
        return self.boundary_distance[:, None] * ratio

    def full_weights(self, free: np.ndarray) -> np.ndarray:
        """Node weights (N,) from the free ones (the nodes not fixed, in order)."""
        weights = self.initial_weights
        weights[~self.fixed] = free
        return weights


def contour_problem(surface, axis: MedialAxis, nodes: ControlNodes | None = None, *, region=None,
                    fixed=None) -> ContourProblem:
    """Set up the optimisation over the node weights of `axis` (a pruned MedialAxis of the boundary).

    nodes: default control_nodes(axis); region (n,) bool: the vertices of f_kg and f_grad (default the
    interior vertices; f_grad also leaves out those of faces holding an axis point); fixed: node indices
    held at their boundary distance (the thesis fixes the leaves at two sharp corners).
    """
    if not isinstance(axis, MedialAxis) or axis.source is None:
        raise GeodesicError("contour_problem needs a MedialAxis computed by medial_axis on this surface")
    if len(axis.edges) == 0:
        raise GeodesicError("the medial axis has no edges")
    if axis.distance.min() <= 0:
        raise GeodesicError("the pruned medial axis must keep a positive distance to the contour (Sec. 4.4.3)")
    nodes = control_nodes(axis) if nodes is None else nodes
    vertices, faces = surface.vertices, surface.faces
    loops = surface.boundary_loops
    if not loops:
        raise GeodesicError(f"{surface.name}: the surface has no boundary, so no contour-parallel isolines")
    d_s, _ = surface.geodesic_solver.solve([vertices[np.append(loop, loop[0])] for loop in loops])
    _, nearest = medial_axis_distance(surface, axis)  # m(p) of Eq. 4.7
    length = np.linalg.norm(axis.points[axis.edges[:, 1]] - axis.points[axis.edges[:, 0]], axis=1)
    graph = sparse.coo_matrix((np.maximum(length, 1e-12), (axis.edges[:, 0], axis.edges[:, 1])),
                              shape=(axis.count, axis.count)).tocsr()
    along = shortest_path(graph, directed=False)
    inside = interior_mask(len(vertices), faces) if region is None else np.asarray(region, dtype=bool)
    if inside.shape != (len(vertices),):
        raise GeodesicError(f"region must be one bool per vertex ({len(vertices)}), got shape {inside.shape}")
    near_axis = np.zeros(len(vertices), dtype=bool)
    near_axis[faces[np.concatenate([axis.face, axis.edge_face])].ravel()] = True
    fixed_mask = np.zeros(nodes.count, dtype=bool)
    if fixed is not None:
        fixed = np.asarray(fixed, dtype=np.int64).reshape(-1)
        if (fixed < 0).any() or (fixed >= nodes.count).any():
            raise GeodesicError(f"fixed nodes must be in 0..{nodes.count - 1}")
        fixed_mask[fixed] = True
    terms, face_grad, corner_sum = curvature_operators(vertices, faces)
    return ContourProblem(surface, axis, nodes, d_s, nearest, along, inside, inside & ~near_axis,
                          operators.mixed_voronoi_areas(vertices, faces), fixed_mask, terms, face_grad, corner_sum,
                          vertex_gradient_operator(vertices, faces))


def curvature_operators(vertices: np.ndarray, faces: np.ndarray):
    """Sparse operators of App. B: terms (3m x n), per face corner i of (j, k),
    (phi_j - phi_i) cot(k) + (phi_k - phi_i) cot(j); face gradient (3m x n) (Eq. A.1, as
    fields.face_gradients); corner sum (n x 3m) adding each corner's term to its vertex."""
    m = len(faces)
    cot = operators.corner_cotangents(vertices, faces)
    rows, cols, vals = [], [], []
    for c in range(3):
        i, j, k = faces[:, c], faces[:, (c + 1) % 3], faces[:, (c + 2) % 3]
        row = 3 * np.arange(m) + c
        cj, ck = cot[:, (c + 1) % 3], cot[:, (c + 2) % 3]
        rows += [row, row, row]
        cols += [j, k, i]
        vals += [ck, cj, -(cj + ck)]
    terms = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * m, len(vertices)))
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    doubled = np.cross(v1 - v0, v2 - v0)
    twice_area = np.linalg.norm(doubled, axis=1)
    unit = doubled / twice_area[:, None]
    g1 = np.cross(unit, v0 - v2) / twice_area[:, None]  # gradient of the hat function of corner 1
    g2 = np.cross(unit, v1 - v0) / twice_area[:, None]
    g0 = -(g1 + g2)
    rows, cols, vals = [], [], []
    for axis in range(3):
        row = 3 * np.arange(m) + axis
        for corner, g in enumerate((g0, g1, g2)):
            rows.append(row)
            cols.append(faces[:, corner])
            vals.append(g[:, axis])
    face_grad = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                  shape=(3 * m, len(vertices)))
    corner_sum = sparse.csr_matrix((np.ones(3 * m), (faces.ravel(), np.arange(3 * m))), shape=(len(vertices), 3 * m))
    return terms, face_grad, corner_sum


def vertex_gradient_operator(vertices: np.ndarray, faces: np.ndarray) -> sparse.csr_matrix:
    """(3n x n) sparse: the App. A least-squares vertex gradient (as geodesic.fields.vertex_gradients with
    the angle-weighted normals), g_i = S_i^-1 sum_j t_ij (phi_j - phi_i)."""
    normals = operators.vertex_normals(vertices, faces)
    i, j, tangent, system = tangent_edge_system(vertices, faces, normals)
    coefficient = np.einsum("pab,pb->pa", np.linalg.inv(system)[i], tangent)  # (E, 3): S_i^-1 t_ij
    count = len(vertices)
    rows = np.concatenate([3 * i + a for a in range(3)] * 2)
    cols = np.concatenate([j] * 3 + [i] * 3)
    vals = np.concatenate([coefficient[:, a] for a in range(3)] + [-coefficient[:, a] for a in range(3)])
    return sparse.csr_matrix((vals, (rows, cols)), shape=(3 * count, count))


def persistent_peaks(faces: np.ndarray, values: np.ndarray, min_prominence: float) -> int:
    """Number of local maxima of values (n,) over the mesh's vertex graph whose prominence (height above
    the highest saddle joining them to a higher maximum) exceeds min_prominence; the global maximum counts."""
    faces = np.asarray(faces, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    half = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    graph = sparse.coo_matrix((np.ones(2 * len(half)), (np.concatenate([half[:, 0], half[:, 1]]),
                                                        np.concatenate([half[:, 1], half[:, 0]]))),
                              shape=(len(values), len(values))).tocsr()
    parent = np.full(len(values), -1, dtype=np.int64)
    peak_value: dict[int, float] = {}

    def root(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    count = 0
    for v in np.argsort(-values, kind="stable").tolist():
        parent[v] = v
        peak_value[v] = values[v]
        for u in graph.indices[graph.indptr[v]:graph.indptr[v + 1]].tolist():
            if parent[u] < 0:
                continue
            a, b = root(u), root(v)
            if a == b:
                continue
            low, high = (a, b) if peak_value[a] < peak_value[b] else (b, a)
            if peak_value[low] - values[v] > min_prominence:
                count += 1  # the lower peak dies at this saddle, prominent enough to count
            parent[low] = high
    return count + len({root(v) for v in range(len(values)) if parent[v] >= 0})


@dataclass
class ContourOptimisation:
    """Result of optimise_contour: weights (N,) best node weights; objectives and fitness (Eq. 4.9) at
    them; start_weights, start_objectives, start_fitness the same for the start; evaluations; seconds;
    history (g, 2): evaluations done and best fitness after each generation."""

    weights: np.ndarray
    objectives: ContourObjectives
    fitness: float
    start_weights: np.ndarray
    start_objectives: ContourObjectives
    start_fitness: float
    evaluations: int
    seconds: float
    history: np.ndarray


def start_weights(problem: ContourProblem, start="distance") -> np.ndarray:
    """The initial individual (Sec. 4.4.6): "distance" (the boundary distance at the nodes, the
    piecewise-linear approximation of d(m, s(m))), "constant" (the maximum of it at every free node), or
    an array (N,)."""
    if isinstance(start, str):
        weights = problem.initial_weights
        if start == "constant":
            weights[~problem.fixed] = weights.max()
        elif start != "distance":
            raise GeodesicError(f"start must be 'distance', 'constant' or node weights, got {start!r}")
        return weights
    return problem.check_weights(start).copy()


def optimise_contour(problem: ContourProblem, *, weights: ObjectiveWeights = ObjectiveWeights(), start="distance",
                     sigma: float = 2.0, max_evaluations: int = 2000, popsize: int | None = None, seed: int = 0,
                     exact: bool = False, timer=None) -> ContourOptimisation:
    """Minimise Eq. 4.9 over the free node weights by CMA-ES (cma), from `start` (see start_weights) with
    initial deviation sigma (mm; the thesis: 2), at most max_evaluations evaluations. exact: evaluate
    Eq. 4.4 by a geodesic solve each time (ContourProblem.depth). timer: a progress.StageTimer for
    progress lines (one per 10 generations). The result's objectives are re-evaluated the same way."""
    import cma

    if max_evaluations < 1:
        raise GeodesicError(f"max_evaluations must be >= 1, got {max_evaluations}")
    begin = time.perf_counter()
    x0 = start_weights(problem, start)
    free = ~problem.fixed
    if not free.any():
        raise GeodesicError("every node is fixed: nothing to optimise")

    def fitness(x) -> float:
        return combined_objective(problem.objectives(problem_weights(x), exact=exact), weights)

    def problem_weights(x) -> np.ndarray:
        full = x0.copy()
        full[free] = x
        return full

    start_obj = problem.objectives(x0, exact=exact)
    options = {"seed": seed + 1, "maxfevals": max_evaluations, "verbose": -9, "tolfun": 1e-11, "tolx": 1e-9}
    if popsize:
        options["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(list(x0[free]), sigma, options)
    evaluations, history = 1, []
    best_x, best_f = x0[free].copy(), combined_objective(start_obj, weights)
    generation = 0
    while not es.stop() and evaluations < max_evaluations:
        X = es.ask()
        X = X[:max(1, max_evaluations - evaluations)] if len(X) > max_evaluations - evaluations else X
        values = [fitness(np.asarray(x)) for x in X]
        evaluations += len(X)
        if len(X) < es.popsize:
            i = int(np.argmin(values))
            if values[i] < best_f:
                best_x, best_f = np.asarray(X[i]).copy(), values[i]
            break
        es.tell(X, values)
        i = int(np.argmin(values))
        if values[i] < best_f:
            best_x, best_f = np.asarray(X[i]).copy(), values[i]
        history.append((evaluations, best_f))
        generation += 1
        if timer is not None and generation % 10 == 0:
            timer.say(f"contour optimisation: {evaluations}/{max_evaluations} evaluations, best f {best_f:.6g}")
    best = problem_weights(best_x)
    objectives = problem.objectives(best, exact=exact)
    if timer is not None:
        timer.say(f"contour optimisation: {evaluations} evaluations, f {combined_objective(start_obj, weights):.6g} -> "
                  f"{combined_objective(objectives, weights):.6g}")
    return ContourOptimisation(best, objectives, combined_objective(objectives, weights), x0, start_obj,
                               combined_objective(start_obj, weights), evaluations, time.perf_counter() - begin,
                               np.asarray(history).reshape(-1, 2))


@dataclass
class ContourPareto:
    """Result of pareto_contour: weights (p, N) and objectives (p, 4) [f_kg, f_top, f_grad, f_iso] of the
    non-dominated evaluations; start_objectives (4,); evaluations; seconds; population (mu);
    population_weights (mu, N) and population_objectives (mu, 4): the final generation (the thesis's
    Fig. 4.6 front); generations; selection_seconds: the optimiser's own time (sorting, selection, the
    archive), without the evaluations."""

    weights: np.ndarray
    objectives: np.ndarray
    start_objectives: np.ndarray
    evaluations: int
    seconds: float
    population: int
    population_weights: np.ndarray | None = None
    population_objectives: np.ndarray | None = None
    generations: int = 0
    selection_seconds: float = 0.0

    def extremal(self, objective: int) -> int:
        """Row of the Pareto set with the lowest objective `objective` (0..3; ties: the lowest sum)."""
        order = np.lexsort((self.objectives.sum(axis=1), self.objectives[:, objective]))
        return int(order[0])

    def balanced(self) -> int:
        """Row with the lowest sum of the objectives, each scaled to [0, 1] over the set."""
        low, high = self.objectives.min(axis=0), self.objectives.max(axis=0)
        scaled = (self.objectives - low) / np.where(high > low, high - low, 1.0)
        return int(np.argmin(scaled.sum(axis=1)))


def pareto_contour(problem: ContourProblem, *, population: int = 250, max_evaluations: int = 50_000,
                   sigma: float = 1.0, start="distance", seed: int = 0, selection: str = "hypervolume",
                   timer=None) -> ContourPareto:
    """Pareto set of (f_kg, f_top, f_grad, f_iso) over the free node weights by the (mu + mu) MO-CMA-ES of
    Igel, Hansen and Roth (paths.mo_cma_es; the thesis: Shark's MO-CMA-ES, population 250, 50,000
    evaluations). The population starts at `start` (see start_weights) moved by N(0, sigma^2) (the
    thesis: sigma 1), every individual with step size sigma; the hypervolume's reference point is 1.1
    times the starts' worst objectives, plus 1e-9; selection: "hypervolume" (least contributor, Monte
    Carlo estimate in four objectives) or "crowding". Each generation's offspring are evaluated in one
    ContourProblem.objectives_batch call. The result's set is every non-dominated evaluation."""
    from .mo_cma_es import mo_cma_es

    if population < 2 or max_evaluations < population:
        raise GeodesicError(f"pareto_contour needs population >= 2 and max_evaluations >= population, got "
                            f"{population}, {max_evaluations}")
    begin = time.perf_counter()
    x0 = start_weights(problem, start)
    free = ~problem.fixed
    if not free.any():
        raise GeodesicError("every node is fixed: nothing to optimise")
    rng = np.random.default_rng(seed)
    starts = x0[free] + rng.normal(0.0, sigma, (population, int(free.sum())))

    def full(X: np.ndarray) -> np.ndarray:
        W = np.repeat(x0[None], len(X), axis=0)
        W[:, free] = X
        return W

    def progress(evaluations: int, archived: int) -> None:
        if timer is not None and (evaluations // population) % 10 == 0:
            timer.say(f"contour Pareto: {evaluations}/{max_evaluations} evaluations, {archived} non-dominated")

    result = mo_cma_es(lambda X: problem.objectives_batch(full(X)), starts, sigma, max_evaluations=max_evaluations,
                       selection=selection, seed=seed + 1, progress=progress)
    if timer is not None:
        timer.say(f"contour Pareto: {result.evaluations} evaluations in {result.generations} generations, "
                  f"{len(result.archive_F)} non-dominated; selection and archive {result.selection_seconds:.1f} s "
                  f"of {result.seconds:.1f} s")
    return ContourPareto(full(result.archive_X), result.archive_F, problem.objectives(x0).as_array(),
                         result.evaluations, time.perf_counter() - begin, population, full(result.X), result.F,
                         result.generations, result.selection_seconds)
