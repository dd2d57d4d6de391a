"""Mesh repair on load: turn a CAD export into a mesh that `Surface` accepts and every task can use.

`repair_mesh(vertices, faces)` merges duplicate vertices, drops zero-area faces (closing the zero-width
hole a sliver leaves) and duplicate faces, makes non-manifold edges manifold, splits non-manifold
(bow-tie) vertices, and drops vertices no face uses. It returns the repaired arrays and a report of what
it changed and how many. A mesh that needs none of this comes back unchanged (the same arrays, bit for
bit) with zero counts. Everything is deterministic: ties are broken by face and vertex order.

Non-manifold edges keep the sprayed surface, the outer shell: at an edge shared by more than two faces,
the faces that bound the outside of the bodies meeting there are glued in pairs, and the faces inside (a
wall between two bodies, a face inside another body) are cut loose there. A sheet of such faces that is
enclosed by these edges lies inside the part and is dropped. Then each vertex gets one copy per fan of
faces glued around it, which also splits bow-tie vertices, so boundary loops are simple.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from ..errors import MeshError
from . import operators

REPAIR_COUNTS = ("merged_vertices", "zero_area_faces", "closed_sliver_holes", "duplicate_faces", "non_manifold_edges",
                 "interior_faces", "edge_midpoints", "split_vertices", "unused_vertices")


def merge_duplicate_vertices(vertices: np.ndarray, faces: np.ndarray, decimals: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices that coincide after rounding to `decimals` relative to the part size; drop unused ones.

    vertices (n, 3), faces (m, 3) -> vertices (n', 3) (first occurrence of each position), faces (m, 3) int64.
    """
    scale = max(float(np.ptp(vertices, axis=0).max()), 1e-300)
    keys = np.round(vertices / scale, decimals)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    faces = inverse.ravel()[faces]
    used, remap = np.unique(faces, return_inverse=True)
    return vertices[first][used], remap.reshape(faces.shape).astype(np.int64)


def weld_identical_corners(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Give exactly identical positions one vertex, numbered in order of first appearance.

    For triangle soups (STL stores every triangle with its own three corners): this only decodes the
    format, so repair does not count these merges. vertices (n, 3), faces (m, 3) -> (n', 3), (m, 3).
    """
    _, first, inverse = np.unique(vertices + 0.0, axis=0, return_index=True, return_inverse=True)  # + 0.0: -0.0 is 0.0
    order = np.argsort(first, kind="stable")
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return vertices[first[order]], rank[inverse.ravel()][faces].astype(np.int64)


def zero_area_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) bool: faces whose area is zero relative to the part size (the test `validate_mesh` applies)."""
    areas = operators.face_areas(vertices, faces)
    scale = np.ptp(vertices, axis=0).max()
    return areas <= 1e-12 * max(scale, 1e-300) ** 2


def repeated_vertex_faces(faces: np.ndarray) -> np.ndarray:
    """(m,) bool: faces that name one vertex twice."""
    return (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])


def repair_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """Repair a triangle mesh; vertices (n, 3) float64, faces (m, 3) int64 with valid indices.

    Returns (vertices (n', 3), faces (m', 3), report) where report holds the counts in REPAIR_COUNTS
    (merged duplicate vertices, dropped zero-area faces and how many of their holes were closed, dropped
    duplicate faces, non-manifold edges made manifold, dropped faces inside the part, edge midpoints
    inserted, split non-manifold vertices, dropped unused vertices) and `components` of the result.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    report = dict.fromkeys(REPAIR_COUNTS, 0)
    n_used = len(np.unique(faces))
    report["unused_vertices"] = len(vertices) - n_used
    vertices, faces = merge_duplicate_vertices(vertices, faces)  # also drops the unused vertices
    report["merged_vertices"] = n_used - len(vertices)
    repeated = repeated_vertex_faces(faces)
    slivers = zero_area_faces(vertices, faces) & ~repeated
    report["zero_area_faces"] = int((repeated | slivers).sum())
    if report["zero_area_faces"]:
        faces, report["closed_sliver_holes"] = drop_slivers(vertices, faces[~repeated], slivers[~repeated])
    faces, weights, report["duplicate_faces"] = drop_duplicate_faces(faces)
    if len(faces) == 0:
        raise MeshError("no faces are left after dropping zero-area and duplicate faces")
    report["non_manifold_edges"] = count_non_manifold_edges(faces)
    faces, weights, report["interior_faces"] = drop_interior_faces(vertices, faces, weights)
    vertices, faces, orphans = drop_unused_vertices(vertices, faces)
    report["unused_vertices"] += orphans
    vertices, faces, _, report["split_vertices"] = split_non_manifold(vertices, faces, weights)
    while True:
        # Where the fans around both ends of a non-manifold edge are connected, splitting vertices cannot
        # separate its faces: they get midpoints of the edge (at most one per face and round).
        vertices, faces, weights, midpoints = split_edges_at_midpoints(vertices, faces, weights)
        if midpoints == 0:
            break
        report["edge_midpoints"] += midpoints
        vertices, faces, _, split = split_non_manifold(vertices, faces, weights)
        report["split_vertices"] += split
    report["components"] = count_face_components(len(vertices), faces)
    return vertices, faces, report


def drop_slivers(vertices: np.ndarray, faces: np.ndarray, slivers: np.ndarray) -> tuple[np.ndarray, int]:
    """Drop zero-area faces whose three vertices differ, closing the hole each one leaves where possible.

    A sliver (q0, q1, p) has p on its longest edge q0-q1. Dropping it alone would leave a hole of zero
    width, with boundary loops the cover would extend into the surface; instead the face across q0-q1
    is split at p into two faces, which closes the hole and keeps the surface. That is done when the
    face across is a single, not-sliver face, not already split here, and both halves have an area;
    else the sliver is only dropped. faces (m, 3), slivers (m,) bool -> faces (m', 3), number closed.
    """
    across = {}  # directed edge -> face
    for f, (a, b, c) in enumerate(faces.tolist()):
        for edge in ((a, b), (b, c), (c, a)):
            across[edge] = -1 if edge in across else f  # -1: an edge that several faces run the same way
    faces = faces.copy()
    keep = ~slivers
    touched = np.zeros(len(faces), dtype=bool)
    halves = []
    closed = 0
    for f in np.flatnonzero(slivers):
        corners = vertices[faces[f]]
        lengths = np.linalg.norm(corners[[1, 2, 0]] - corners[[2, 0, 1]], axis=1)  # edge opposite each corner
        k = int(np.argmax(lengths))
        p, q0, q1 = faces[f][k], faces[f][(k + 1) % 3], faces[f][(k + 2) % 3]
        n = across.get((q1, q0), -1)
        if n < 0 or slivers[n] or touched[n]:
            continue
        d = next(x for x in faces[n].tolist() if x not in (q0, q1))
        first, second = np.array([q1, p, d]), np.array([p, q0, d])
        if zero_area_faces(vertices, np.stack([first, second])).any():
            continue
        # keep the neighbour's winding: it runs q1 -> q0, so do its halves q1 -> p and p -> q0
        faces[n] = first
        halves.append(second)
        touched[n] = True
        closed += 1
    faces = faces[keep]
    if halves:
        faces = np.concatenate([faces, np.asarray(halves, dtype=np.int64)])
    return faces, closed


def drop_duplicate_faces(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Keep the first of each set of faces on the same three vertices, remembering how many there were.

    faces (m, 3) -> faces (m', 3) in their first order, weights (m',) int, m - m'. A weight is the number
    of copies wound like the kept face minus those wound the other way; when it is negative the kept
    face is turned to the majority's winding. Back-to-back copies (a wall between two bodies that touch)
    get weight 0: the outer shell does not run through them (`outer_shell_pairs`).
    """
    _, first, group = np.unique(np.sort(faces, axis=1), axis=0, return_index=True, return_inverse=True)
    if len(first) == len(faces):
        return faces, np.ones(len(faces), dtype=np.int64), 0
    group = group.ravel()
    # +1 for the windings (a, b, c) that are even permutations of the sorted vertices, -1 for the others
    lowest = np.argmin(faces, axis=1)
    rows = np.arange(len(faces))
    winding = np.where(faces[rows, (lowest + 1) % 3] < faces[rows, (lowest + 2) % 3], 1, -1)
    weight = np.zeros(len(first), dtype=np.int64)
    np.add.at(weight, group, winding * winding[first][group])
    keep = np.sort(first)
    kept, weights = faces[keep].copy(), weight[group[keep]]
    flip = weights < 0
    kept[flip] = kept[flip][:, [0, 2, 1]]
    return kept, np.abs(weights), len(faces) - len(first)


def count_non_manifold_edges(faces: np.ndarray) -> int:
    """Number of edges shared by more than two of the faces (m, 3)."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return int((np.unique(edges, axis=0, return_counts=True)[1] > 2).sum())


def corner_edges(faces: np.ndarray) -> tuple[np.ndarray, ...]:
    """The directed edge of each face corner and the undirected edge it lies on.

    faces (m, 3) -> start, end, apex, low, high (3m,) vertex ids of corner k = 3 f + i (edge v_i -> v_i+1
    of face f, the opposite vertex, the edge's smaller and larger vertex id), edge (3m,) id of its
    undirected edge, count (e,) faces on each edge.
    """
    start, end, apex = faces.ravel(), faces[:, [1, 2, 0]].ravel(), faces[:, [2, 0, 1]].ravel()
    low, high = np.minimum(start, end), np.maximum(start, end)
    _, edge, count = np.unique(np.stack([low, high], axis=1), axis=0, return_inverse=True, return_counts=True)
    return start, end, apex, low, high, edge.ravel(), count


def drop_interior_faces(vertices: np.ndarray, faces: np.ndarray,
                        weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Drop the sheets that lie inside the bodies: faces with a body on both sides at a non-manifold edge,
    with every face reached from them across edges of two faces, unless that reaches the outer shell.

    CAD exports of several bodies often keep the parts of one body that lie inside another; they are
    never sprayed, and cut loose they would add boundaries inside the part. vertices (n, 3), faces
    (m, 3), weights (m,) -> faces (m', 3), weights (m',), m - m'. Unchanged arrays when none is dropped.
    """
    m = len(faces)
    start, end, apex, low, high, edge, count = corner_edges(faces)
    if not (count > 2).any():
        return faces, weights, 0
    order = np.lexsort((np.arange(3 * m), edge))
    offsets = np.concatenate([[0], np.cumsum(count)])
    inside = np.zeros(m, dtype=bool)
    outer = np.zeros(m, dtype=bool)
    for e in np.flatnonzero(count > 2):
        group = order[offsets[e]:offsets[e + 1]]
        forward = start[group] == low[group[0]]
        pairs, inside_here = outer_shell_pairs(vertices, low[group[0]], high[group[0]], apex[group], forward, group,
                                               weights[group // 3])
        inside[group[inside_here] // 3] = True
        outer[pairs.ravel() // 3] = True
    if not inside.any():
        return faces, weights, 0
    two = offsets[:-1][count == 2]
    a, b = order[two] // 3, order[two + 1] // 3
    graph = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(m, m))
    _, sheet = csgraph.connected_components(graph, directed=False)
    reaches_outer = np.zeros(sheet.max() + 1, dtype=bool)
    reaches_outer[sheet[outer]] = True
    has_inside = np.zeros(sheet.max() + 1, dtype=bool)
    has_inside[sheet[inside]] = True
    drop = (has_inside & ~reaches_outer)[sheet]
    if not drop.any():
        return faces, weights, 0
    return faces[~drop], weights[~drop], int(drop.sum())


def drop_unused_vertices(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Remove vertices no face uses, keeping the order of the others.

    vertices (n, 3), faces (m, 3) -> vertices (n', 3), faces (m, 3), n - n'. Unchanged arrays if all are used.
    """
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    if used.all():
        return vertices, faces, 0
    new_index = np.cumsum(used) - 1
    return vertices[used], new_index[faces].astype(np.int64), int((~used).sum())


def glued_corner_pairs(vertices: np.ndarray, faces: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, int]:
    """Which face corners are the same vertex across the edges that stay glued.

    Corner c = 3 f + k is corner k of face f. An edge with two faces is glued. At an edge with more
    faces, the faces that bound the outside are glued in pairs (`outer_shell_pairs`, weights (m,) the
    face multiplicities); the other faces stay unglued there.
    Returns (pairs (p, 2) of corner indices to identify, number of edges with more than two faces).
    """
    m = len(faces)
    corner = np.arange(3 * m)
    start = faces.ravel()
    end = faces[:, [1, 2, 0]].ravel()
    apex = faces[:, [2, 0, 1]].ravel()
    next_corner = 3 * (corner // 3) + (corner % 3 + 1) % 3  # the corner at the half-edge's end
    low, high = np.minimum(start, end), np.maximum(start, end)
    _, edge, count = np.unique(np.stack([low, high], axis=1), axis=0, return_inverse=True, return_counts=True)
    edge = edge.ravel()
    order = np.lexsort((corner, edge))  # half-edges grouped by edge, in face order within an edge
    offsets = np.concatenate([[0], np.cumsum(count)])
    two = offsets[:-1][count == 2]
    glued = [np.stack([order[two], order[two + 1]], axis=1)]
    for e in np.flatnonzero(count > 2):
        group = order[offsets[e]:offsets[e + 1]]
        forward = start[group] == low[group[0]]
        glued.append(outer_shell_pairs(vertices, low[group[0]], high[group[0]], apex[group], forward, group,
                                       weights[group // 3])[0])
    h1, h2 = np.concatenate(glued).T
    # identify the corners at the same vertex: start with start if both run the same way, else with end
    same = start[h1] == start[h2]
    pairs = np.concatenate([np.stack([h1, np.where(same, h2, next_corner[h2])], axis=1),
                            np.stack([next_corner[h1], np.where(same, next_corner[h2], h2)], axis=1)])
    return pairs, int((count > 2).sum())


def outer_shell_pairs(vertices, low, high, apex, forward, group, weights) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of half-edges at one non-manifold edge low-high that keep the outer shell glued.

    apex (k,): the third vertex of each face; forward (k,) bool: the face runs low -> high; group (k,):
    the half-edge indices; weights (k,): the face multiplicities. Returns (p, 2) half-edge pairs and
    (k,) bool: the faces with bodies on both sides (inside), none where the depths do not close up.

    A face running low -> high has its normal towards increasing angle about the axis low -> high. Going
    round the edge, crossing a face into the side its normal points away from enters a body: the depth
    (how many bodies hold a sector between two faces) rises by the face's weight there and falls on the
    other crossings. The outer shell runs where a sector of depth 0 (outside) meets a deeper one: the
    face entering a run of deeper sectors is glued to the face leaving it, and faces inside (between
    two bodies, or inside one) stay unglued. Where the depths do not close up (open sheets), each face
    running high -> low is glued to its angular successor when that one runs low -> high (the two
    enclose a solid wedge).
    """
    axis = vertices[high] - vertices[low]
    axis = axis / np.linalg.norm(axis)
    wings = vertices[apex] - vertices[low]
    wings = wings - np.outer(wings @ axis, axis)
    reference = wings[0] / np.linalg.norm(wings[0])
    angles = np.arctan2(wings @ np.cross(axis, reference), wings @ reference)
    ring = np.lexsort((group, angles))  # ties in angle: face order
    depth = np.cumsum(np.where(forward[ring], -weights[ring], weights[ring]))  # of the sector after each face
    if depth[-1] == 0 and depth.max() > depth.min():
        depth = depth - depth.min()
        before = np.roll(depth, 1)
        enter = np.flatnonzero((before == 0) & (depth > 0))
        leave = np.flatnonzero((before > 0) & (depth == 0))
        if leave[0] < enter[0]:
            leave = np.roll(leave, -1)  # each run of deeper sectors ends after it starts, going round
        inside = np.zeros(len(group), dtype=bool)
        inside[ring] = (before > 0) & (depth > 0)
        return np.stack([group[ring[enter]], group[ring[leave]]], axis=1), inside
    successor = np.roll(ring, -1)
    solid = ~forward[ring] & forward[successor]
    return np.stack([group[ring[solid]], group[successor[solid]]], axis=1).reshape(-1, 2), np.zeros(len(group), bool)


def split_non_manifold(vertices: np.ndarray, faces: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Give each fan of faces glued around a vertex its own copy of the vertex.

    vertices (n, 3), faces (m, 3), weights (m,) face multiplicities -> vertices (n + a, 3) (the a copies appended), faces (m, 3), the number
    of non-manifold edges, the number of vertices split. The fan holding a vertex's first corner keeps
    its index; arrays come back unchanged when nothing is split.
    """
    m = len(faces)
    pairs, n_non_manifold = glued_corner_pairs(vertices, faces, weights)
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(3 * m, 3 * m))
    n_fans, fan = csgraph.connected_components(graph, directed=False)
    fan_vertex = np.empty(n_fans, dtype=np.int64)
    fan_vertex[fan] = faces.ravel()
    if n_fans == len(vertices):
        return vertices, faces, n_non_manifold, 0
    # The first fan of each vertex (by its first corner) keeps the vertex; the others become copies.
    first_corner = np.full(n_fans, 3 * m, dtype=np.int64)
    np.minimum.at(first_corner, fan, np.arange(3 * m))
    by_vertex = np.lexsort((first_corner, fan_vertex))
    keeps = np.ones(n_fans, dtype=bool)
    keeps[by_vertex[1:]] = fan_vertex[by_vertex[1:]] != fan_vertex[by_vertex[:-1]]
    new_index = np.empty(n_fans, dtype=np.int64)
    new_index[keeps] = fan_vertex[keeps]
    copies = np.flatnonzero(~keeps)
    copies = copies[np.lexsort((first_corner[copies], fan_vertex[copies]))]
    new_index[copies] = len(vertices) + np.arange(len(copies))
    vertices = np.concatenate([vertices, vertices[fan_vertex[copies]]])
    n_split = len(np.unique(fan_vertex[copies]))
    return vertices, new_index[fan].reshape(m, 3), n_non_manifold, n_split


def split_edges_at_midpoints(vertices: np.ndarray, faces: np.ndarray,
                             weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """At each edge still shared by more than two faces, keep one pair of faces on the edge (an outer-shell
    pair, else the first two faces) and split every other face in two at a midpoint of the edge: the
    faces of another pair share one midpoint, a face without a partner gets its own.

    The surface stays the same point set; midpoints of one edge coincide. A face is split at most once
    per call (call again until it returns 0). vertices (n, 3), faces (m, 3), weights (m,) -> vertices
    (n + p, 3), faces (m + s, 3) (each split face keeps its row for its first half, the second halves
    appended), weights (m + s,) (halves weigh as their face), p.
    """
    m = len(faces)
    start, end, apex, low, high, edge, count = corner_edges(faces)
    if not (count > 2).any():
        return vertices, faces, weights, 0
    order = np.lexsort((np.arange(3 * m), edge))
    offsets = np.concatenate([[0], np.cumsum(count)])
    midpoint_of = {}  # half-edge -> index of its midpoint vertex
    n_new = 0
    split_faces = set()
    for e in np.flatnonzero(count > 2):
        group = order[offsets[e]:offsets[e + 1]]
        forward = start[group] == low[group[0]]
        pairs = outer_shell_pairs(vertices, low[group[0]], high[group[0]], apex[group], forward, group,
                                  weights[group // 3])[0].tolist()
        keep = pairs.pop(0) if pairs else group[:2].tolist()
        partner = {h: g for pair in pairs for h, g in (pair, pair[::-1])}
        for h in group.tolist():
            if h in keep or h in midpoint_of or h // 3 in split_faces or partner.get(h, h) // 3 in split_faces:
                continue
            for member in {h, partner.get(h, h)}:
                midpoint_of[member] = len(vertices) + n_new
                split_faces.add(member // 3)
            n_new += 1
    if n_new == 0:
        return vertices, faces, weights, 0
    middles = np.zeros((n_new, 3))
    faces = faces.copy()
    halves, half_weights = [], []
    for h, index in sorted(midpoint_of.items()):
        middles[index - len(vertices)] = 0.5 * (vertices[start[h]] + vertices[end[h]])
        f = h // 3
        faces[f] = (start[h], index, apex[h])
        halves.append((index, end[h], apex[h]))
        half_weights.append(weights[f])
    return (np.concatenate([vertices, middles]), np.concatenate([faces, np.asarray(halves, dtype=np.int64)]),
            np.concatenate([weights, half_weights]).astype(np.int64), n_new)


def count_face_components(n_vertices: int, faces: np.ndarray) -> int:
    """Connected components of the mesh (faces sharing a vertex are connected)."""
    rows = np.repeat(faces[:, 0], 2)
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, faces[:, 1:].ravel())), shape=(n_vertices, n_vertices))
    _, labels = csgraph.connected_components(graph, directed=False)
    return len(np.unique(labels[np.unique(faces)]))


def describe_repair(report: dict) -> str:
    """One line for the progress output: what repair changed and how many."""
    words = {"merged_vertices": "merged {} duplicate vertices", "zero_area_faces": "dropped {} zero-area faces",
             "closed_sliver_holes": "closed the holes of {} of them",
             "duplicate_faces": "dropped {} duplicate faces", "non_manifold_edges": "split {} non-manifold edges",
             "interior_faces": "dropped {} faces inside the part",
             "edge_midpoints": "inserted {} edge midpoints",
             "split_vertices": "split {} non-manifold vertices", "unused_vertices": "dropped {} unused vertices"}
    done = [words[key].format(f"{report[key]:,}") for key in REPAIR_COUNTS if report[key]]
    if not done:
        return "mesh repair: nothing to repair"
    return "mesh repaired: " + ", ".join(done)
