"""Centre passes: a pass along the middle of every hole the isolines leave inside their last loops.

Isolines at iso-values L_0 + k w of a distance d leave no point more than w / 2 from a pass where the
distance is regular. Beyond the last level below a local maximum of d, though, the material is up to
g = d_max - L (anything between 0 and one increment w) from the last loop: loops round a boundary
leave a hole round the distance maximum (a point for a disc, the middle segment of a rectangle's
medial axis, a ridge where two fronts meet head on). The same happens where a ridge of d rises along
its length: each loop ends in a thin tongue along the ridge, and the ridge just short of the next
loop's tip is up to w from the tongue's two arms. The thesis (Sec. 3.3-3.5) does not treat it. The
rule here only uses the path and the milling simulation (the caller's `cusp_of`):

1. Holes (`hole_regions`): the simulated cusp at the vertices and at points inside the faces
   (`face_samples`, FACE_LEVEL times finer than the mesh), away from the boundary band; a hole is a
   connected set of vertices whose cusp (or a face sample's next to them) exceeds HOLE_EXTENT h_0,
   holding a cusp above the limit (CENTRE_CUSP_LIMIT h_0, the bar of the maxima between segments).
   A path without such a cusp is unchanged point for point.
2. Skeleton (`hole_skeleton`): the medial axis of the passes inside the hole. Every hole vertex takes
   its nearest point on the path; an edge between two hole vertices whose nearest path points lie
   farther apart than the vertices' mean distance to the path (the passes seen under more than 60
   degrees) and than twice the edge's own length crosses the medial axis. The vertices of those edges
   form a band about one edge wide along the axis; its minimum spanning tree is cut into branches (the
   longest path first, then the longest path of what is left while it is at least MIN_BRANCH local
   intervals long), each smoothed and put on the surface as a pass. A hole without such edges gets a
   short pass from its deepest vertex to its deepest neighbour.
3. Joins (`bridge_passes`): a ridge whose cusp dips below the extent here and there gives holes in a
   row; passes whose ends lie within BRIDGE path intervals are joined where the chord between the
   ends stays BRIDGE_CLEARANCE intervals from the path. The holes are looked for again after the
   passes (MAX_ROUNDS rounds in all).

With the skeleton as a pass, every point of the hole lies between the passes round it and the new
one, at most g / 2 from one of them (g the gap between them, at most w): the cusp is at most
r - sqrt(r^2 - g^2 / 4) over a flat part, the cusp of two passes g apart.

Planner layer: the SurfacePath and plain arrays in, a SurfacePath out.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree
from scipy.spatial import cKDTree

from . import patterns
from .milling_seams import STEP_FRACTION, join_passes

CENTRE_CUSP_LIMIT = 1.1  # a hole holds a cusp above this many h_0 (the bar for the maxima between segments)
HOLE_EXTENT = 1.05  # a hole reaches as far as the cusp exceeds this many h_0
RIDGE_SPREAD = 1.0  # nearest path points this many mean depths apart: the passes are seen under > 60 degrees
MIN_BRANCH = 0.5  # branches after the first are kept from this many local intervals long
SMOOTHING = 2  # a branch's points are averaged over this many neighbours on each side
FACE_LEVEL = 4  # the hole check samples the faces on this barycentric grid (as paths.milling.cusp_report)
MAX_ROUNDS = 2  # holes are looked for again once after the first centre passes
BRIDGE = 2.0  # passes whose ends are this many path intervals apart are joined, where the chord is clear
BRIDGE_CLEARANCE = 0.5  # ... and its points are at least this many path intervals from the path


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """The unique edges (e, 2) of a triangle mesh, smaller vertex first."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    count = int(faces.max()) + 1 if len(faces) else 1
    key = np.unique(edges[:, 0] * count + edges[:, 1])  # one int64 per edge: much faster than unique rows
    return np.column_stack([key // count, key % count])


def face_samples(surface, level: int = FACE_LEVEL, faces: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Points inside every face (or the faces (m',) given) on the barycentric grid (i, j, level - i - j)
    / level with all three indices >= 1, and their normals interpolated from the vertex normals:
    (m g, 3), (m g, 3), face by face (g points per face). Together with the vertices they sample the
    surface level times finer than the mesh, so the narrow tips of the cusp ridges are found between
    vertices."""
    grid = [(i, j, level - i - j) for i in range(1, level) for j in range(1, level) if level - i - j >= 1]
    if not grid:
        return np.zeros((0, 3)), np.zeros((0, 3))
    corners = surface.faces if faces is None else surface.faces[faces]
    weights = np.asarray(grid, dtype=np.float64) / level  # (g, 3)
    points = np.einsum("gc,mcd->mgd", weights, surface.vertices[corners]).reshape(-1, 3)
    n = np.einsum("gc,mcd->mgd", weights, surface.vertex_normals[corners]).reshape(-1, 3)
    return points, n / np.linalg.norm(n, axis=1, keepdims=True)


def vertex_cusp_maxima(surface, cusp_vertices: np.ndarray, face_cusp: np.ndarray) -> np.ndarray:
    """The largest cusp (n,) at each vertex and over its faces (face_cusp (m,): the largest at each
    face's samples)."""
    out = cusp_vertices.copy()
    for k in range(3):
        np.maximum.at(out, surface.faces[:, k], face_cusp)
    return out


def hole_regions(surface, cusp: np.ndarray, inside: np.ndarray, limit_mm: float, extent_mm: float) -> list[np.ndarray]:
    """The holes (see module docstring, step 1): vertex index arrays of the connected sets of interior
    vertices (inside (n,) bool) with cusp (n,) above extent_mm that hold a cusp above limit_mm."""
    hot = inside & (cusp > extent_mm)
    edges = mesh_edges(surface.faces)
    a, b = edges[:, 0], edges[:, 1]
    both = hot[a] & hot[b]
    n = surface.n_vertices
    _, label = connected_components(coo_matrix((np.ones(int(both.sum())), (a[both], b[both])), shape=(n, n)),
                                    directed=False)
    holes = []
    for number in np.unique(label[hot & (cusp > limit_mm)]):
        holes.append(np.flatnonzero(hot & (label == number)))
    return holes


def tree_branches(tree, keep_from: np.ndarray) -> list[np.ndarray]:
    """Cut a tree (sparse symmetric (q, q) with edge lengths) into branches: its longest path, then the
    longest path of what is left (each joined to the vertex it hangs from), as long as that is at least
    keep_from (q,) mm at its first vertex. Returns index arrays (k_i,) into the tree's vertices."""
    tree = tree.tocsr()
    alive = np.ones(tree.shape[0], dtype=bool)
    branches = []
    while alive.any():
        sub = tree[alive][:, alive]
        index = np.flatnonzero(alive)
        count, label = connected_components(sub, directed=False)
        best = None
        for number in range(count):
            members = np.flatnonzero(label == number)
            start = members[0]
            far = dijkstra(sub, indices=start, limit=np.inf)
            first = members[np.argmax(np.where(np.isfinite(far[members]), far[members], -1))]
            gap, previous = dijkstra(sub, indices=first, return_predecessors=True)
            last = members[np.argmax(np.where(np.isfinite(gap[members]), gap[members], -1))]
            chain = [last]
            while chain[-1] != first:
                chain.append(previous[chain[-1]])
            if best is None or gap[last] > best[0]:
                best = (gap[last], index[np.asarray(chain)])
        length, chain = best
        if branches and length < keep_from[chain[0]]:
            break
        # a branch hanging off an earlier one starts at the vertex it hangs from
        ends = [chain[0], chain[-1]]
        joined = []
        for end in ends:
            neighbours = tree[end].indices
            taken = neighbours[~alive[neighbours]]
            joined.append(taken[0] if len(taken) else None)
        if joined[0] is not None:
            chain = np.concatenate([[joined[0]], chain])
        if joined[1] is not None:
            chain = np.concatenate([chain, [joined[1]]])
        branches.append(chain)
        alive[chain] = False
    return branches


def smooth_polyline(points: np.ndarray, half: int = SMOOTHING) -> np.ndarray:
    """Points (k, 3) averaged over up to half neighbours on each side (the window shrinks at the ends,
    which stay where they are)."""
    if len(points) < 3 or half < 1:
        return points.copy()
    out = points.copy()
    for i in range(1, len(points) - 1):
        reach = min(half, i, len(points) - 1 - i)
        out[i] = points[i - reach:i + reach + 1].mean(axis=0)
    return out


def hole_skeleton(surface, hole: np.ndarray, depth_of: Callable, intervals: np.ndarray) -> list[np.ndarray]:
    """The skeleton of a hole (see module docstring, step 2) as polylines (k_i, 3) of vertex positions
    (not yet on the surface), the longest first. depth_of(points (k, 3)) -> (distance (k,) mm to the
    path, the nearest path point (k, 3))."""
    points = surface.vertices[hole]
    depth, feature = depth_of(points)
    position = np.full(surface.n_vertices, -1, dtype=np.int64)
    position[hole] = np.arange(len(hole))
    edges = mesh_edges(surface.faces)
    edges = edges[(position[edges[:, 0]] >= 0) & (position[edges[:, 1]] >= 0)]
    a, b = position[edges[:, 0]], position[edges[:, 1]]
    spread = np.linalg.norm(feature[a] - feature[b], axis=1)
    length = np.linalg.norm(points[a] - points[b], axis=1)
    ridge = (spread > RIDGE_SPREAD * 0.5 * (depth[a] + depth[b])) & (spread > 2.0 * length)
    band = np.unique(np.concatenate([a[ridge], b[ridge]]))
    if len(band) < 2:
        deepest = int(np.argmax(depth))
        neighbours = np.concatenate([b[a == deepest], a[b == deepest]])
        if not len(neighbours):
            return [np.vstack([points[deepest], points[deepest]])]
        return [points[[deepest, int(neighbours[np.argmax(depth[neighbours])])]]]
    # the band's own mesh edges, as a graph on the band's vertices
    where = np.full(len(hole), -1, dtype=np.int64)
    where[band] = np.arange(len(band))
    inner = (where[a] >= 0) & (where[b] >= 0)
    graph = coo_matrix((length[inner], (where[a[inner]], where[b[inner]])), shape=(len(band), len(band)))
    tree = minimum_spanning_tree(graph)
    tree = tree + tree.T
    branches = tree_branches(tree, MIN_BRANCH * intervals[hole[band]])
    return [smooth_polyline(points[band[chain]]) for chain in branches if len(chain) >= 2]


def path_depth(path: patterns.SurfacePath, step_mm: float) -> Callable:
    """depth_of(points (k, 3)) -> (distance (k,) mm to the nearest of the path's impact moves sampled
    every step_mm, that nearest sample (k, 3))."""
    impact = np.flatnonzero(path.impact_move)
    a, b = path.points[impact], path.points[impact + 1]
    pieces = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / step_mm).astype(np.int64), 1)
    move = np.repeat(np.arange(len(impact)), pieces)
    fraction = ((np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)) / np.repeat(pieces, pieces))
    samples = np.vstack([a[move] + fraction[:, None] * (b - a)[move], path.points[impact + 1]])
    tree = cKDTree(samples)

    def depth_of(points):
        gap, nearest = tree.query(points)
        return gap, samples[nearest]

    return depth_of


def far_cusps(surface, path: patterns.SurfacePath, cusp_of: Callable, depth_of: Callable,
              near_mm: np.ndarray) -> np.ndarray:
    """The largest simulated cusp (n,) mm at each vertex and at the face samples of its faces, simulated
    only where the path is farther than near_mm (n,) (0 elsewhere: no cusp there reaches the limit).
    The distance to the path changes by at most the distance moved, so a face whose vertices are all
    nearer than near_mm minus its longest edge has no sample that far and is not sampled."""
    depth = depth_of(surface.vertices)[0]
    far = depth > near_mm
    cusp = np.zeros(surface.n_vertices)
    if far.any():
        cusp[far] = cusp_of(surface.vertices[far], surface.vertex_normals[far], path)
    corners = surface.vertices[surface.faces]
    longest = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2).max(axis=1)
    candidate = np.flatnonzero(depth[surface.faces].max(axis=1) + longest > near_mm[surface.faces].min(axis=1))
    face_cusp = np.zeros(surface.n_faces)
    if len(candidate):
        points, normals = face_samples(surface, FACE_LEVEL, candidate)
        per_face = len(points) // len(candidate)
        near = np.repeat(near_mm[surface.faces[candidate]].min(axis=1), per_face)
        keep = depth_of(points)[0] > near
        values = np.zeros(len(points))
        if keep.any():
            values[keep] = cusp_of(points[keep], normals[keep], path)
        face_cusp[candidate] = values.reshape(len(candidate), per_face).max(axis=1)
    return vertex_cusp_maxima(surface, cusp, face_cusp)


def centre_passes(surface, path: patterns.SurfacePath, intervals: np.ndarray,
                  cusp_of: Callable[[np.ndarray, np.ndarray, patterns.SurfacePath], np.ndarray],
                  inside: np.ndarray, cusp_height_mm: float, near_mm: np.ndarray) -> tuple[list[np.ndarray], float]:
    """The centre passes of a path (see module docstring): polylines (k_i, 3) along the skeletons of the
    holes, and the largest cusp (mm) found inside. cusp_of(points (k, 3), normals (k, 3), path) -> (k,)
    mm: the milling simulation of the path; inside (n,) bool: the vertices away from the boundary band;
    near_mm (n,): a point nearer the path than this has less than the limit's cusp (`far_cusps`)."""
    depth_of = path_depth(path, 0.5 * surface.mean_edge_length)
    cusp = far_cusps(surface, path, cusp_of, depth_of, near_mm)
    worst = float(np.max(cusp[inside])) if inside.any() else 0.0
    limit = CENTRE_CUSP_LIMIT * cusp_height_mm
    holes = hole_regions(surface, cusp, inside, limit, HOLE_EXTENT * cusp_height_mm) if worst > limit else []
    if not holes:
        return [], worst
    polylines = []
    for hole in holes:
        polylines += hole_skeleton(surface, hole, depth_of, intervals)
    interval = float(np.median(path.interval))
    return bridge_passes(polylines, BRIDGE * interval, BRIDGE_CLEARANCE * interval, depth_of), worst


def bridge_passes(polylines: list[np.ndarray], reach_mm: float, clearance_mm: float,
                  depth_of: Callable) -> list[np.ndarray]:
    """Join passes end to end where two ends are at most reach_mm apart and the chord between them stays
    at least clearance_mm from the path (depth_of as in hole_skeleton): a ridge whose cusp dips below
    the hole's extent here and there gives several holes in a row, and one pass along all of them
    leaves no stretch between them half covered. The nearest pair of ends is joined first."""
    lines = [np.asarray(line, dtype=np.float64) for line in polylines]
    fraction = np.linspace(0.0, 1.0, 7)[1:-1]
    blocked = set()
    while len(lines) > 1:
        best = None
        for i in range(len(lines)):
            for j in range(i + 1, len(lines)):
                for tail in (0, 1):  # lines[i]'s end: 0 its first point, 1 its last
                    for head in (0, 1):  # lines[j]'s end
                        a = lines[i][-1] if tail else lines[i][0]
                        b = lines[j][-1] if head else lines[j][0]
                        gap = float(np.linalg.norm(b - a))
                        key = (a.tobytes(), b.tobytes())
                        if gap <= reach_mm and key not in blocked and (best is None or gap < best[0]):
                            best = (gap, i, j, tail, head, a, b, key)
        if best is None:
            break
        gap, i, j, tail, head, a, b, key = best
        if gap > 0 and depth_of(a + fraction[:, None] * (b - a))[0].min() < clearance_mm:
            blocked.add(key)  # the chord crosses the path: these two ends stay apart
            continue
        first = lines[i] if tail else lines[i][::-1]
        second = lines[j][::-1] if head else lines[j]
        lines = [line for k, line in enumerate(lines) if k not in (i, j)] + [np.vstack([first, second])]
    return lines


def add_centre_passes(surface, path: patterns.SurfacePath, distances: np.ndarray, intervals: np.ndarray,
                      cusp_of: Callable[[np.ndarray, np.ndarray, patterns.SurfacePath], np.ndarray],
                      inside: np.ndarray, cusp_height_mm: float, near_mm: np.ndarray) -> tuple[patterns.SurfacePath, int]:
    """The path with its centre passes appended (visited in a short tour from the path's end; holes are
    looked for again after them, MAX_ROUNDS rounds in all), and their number. distances (n,): the field
    whose isolines the path follows; intervals (n,) mm: the local path interval per vertex; cusp_of,
    inside, cusp_height_mm and near_mm as in centre_passes."""
    count = 0
    step_mm = STEP_FRACTION * float(np.median(path.interval))
    for _ in range(MAX_ROUNDS):
        polylines, _ = centre_passes(surface, path, intervals, cusp_of, inside, cusp_height_mm, near_mm)
        if not polylines:
            break
        path = join_passes(surface, path, polylines, step_mm, distances, intervals)
        count += len(polylines)
    return path, count


__all__ = ["hole_regions", "hole_skeleton", "path_depth", "tree_branches", "smooth_polyline", "centre_passes",
           "add_centre_passes", "far_cusps", "bridge_passes", "mesh_edges", "face_samples", "vertex_cusp_maxima", "CENTRE_CUSP_LIMIT", "HOLE_EXTENT",
           "RIDGE_SPREAD", "MIN_BRANCH"]
