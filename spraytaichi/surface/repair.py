"""Mesh repair on load: turn a CAD export into a mesh that `Surface` accepts and every task can use.

`repair_mesh(vertices, faces)` merges duplicate vertices, drops zero-area and duplicate faces, splits
non-manifold edges and non-manifold (bow-tie) vertices, and drops vertices no face uses. It returns the
repaired arrays and a report of what it changed and how many. A mesh that needs none of this comes back
unchanged (the same arrays, bit for bit) with zero counts. Everything is deterministic: ties are broken
by face and vertex order.

Splitting keeps every face (so the sprayed surface is kept): at an edge shared by more than two faces,
faces are paired in their angular order around the edge so that each pair encloses a solid wedge (two
bodies touching along an edge stay two closed bodies); a face left without a partner is cut loose
there. Then each vertex gets one copy per fan of faces glued around it, which also splits bow-tie
vertices, so boundary loops are simple.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from ..errors import MeshError
from . import operators

REPAIR_COUNTS = ("merged_vertices", "zero_area_faces", "closed_sliver_holes", "duplicate_faces", "non_manifold_edges", "edge_midpoints",
                 "split_vertices", "unused_vertices")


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
    (merged duplicate vertices, dropped zero-area faces, dropped duplicate faces, split non-manifold
    edges, split non-manifold vertices, dropped unused vertices) and `components` of the result.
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
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    report["duplicate_faces"] = len(faces) - len(first)
    if report["duplicate_faces"]:
        faces = faces[np.sort(first)]  # the first of each set of faces on the same three vertices stays
    if len(faces) == 0:
        raise MeshError("no faces are left after dropping zero-area and duplicate faces")
    vertices, faces, orphans = drop_unused_vertices(vertices, faces)
    report["unused_vertices"] += orphans
    vertices, faces, report["non_manifold_edges"], report["split_vertices"] = split_non_manifold(vertices, faces)
    while True:
        # Where the fans around both ends of a non-manifold edge are connected, splitting vertices cannot
        # separate its faces: they get midpoints of the edge (at most one per face and round).
        vertices, faces, midpoints = split_edges_at_midpoints(vertices, faces)
        if midpoints == 0:
            break
        report["edge_midpoints"] += midpoints
        vertices, faces, _, split = split_non_manifold(vertices, faces)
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


def glued_corner_pairs(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, int]:
    """Which face corners are the same vertex across the edges that stay glued.

    Corner c = 3 f + k is corner k of face f. An edge with two faces is glued. At an edge with more
    faces, the faces are sorted by angle around it and a face is glued to its successor when the two
    enclose a solid wedge (their normals point away from the wedge); other faces stay unglued there.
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
        glued.append(solid_wedge_pairs(vertices, low[group[0]], high[group[0]], apex[group], forward, group))
    h1, h2 = np.concatenate(glued).T
    # identify the corners at the same vertex: start with start if both run the same way, else with end
    same = start[h1] == start[h2]
    pairs = np.concatenate([np.stack([h1, np.where(same, h2, next_corner[h2])], axis=1),
                            np.stack([next_corner[h1], np.where(same, next_corner[h2], h2)], axis=1)])
    return pairs, int((count > 2).sum())


def solid_wedge_pairs(vertices, low, high, apex, forward, group) -> np.ndarray:
    """Pairs of half-edges at one non-manifold edge low-high that enclose a solid wedge.

    apex (k,): the third vertex of each face; forward (k,) bool: the face runs low -> high; group (k,):
    the half-edge indices; returns (p, 2) half-edge pairs. A face running low -> high has its normal towards increasing angle about the
    axis low -> high, so face i and its angular successor j enclose a solid wedge when i runs high -> low
    and j runs low -> high. Such pairs never share a face.
    """
    axis = vertices[high] - vertices[low]
    axis = axis / np.linalg.norm(axis)
    wings = vertices[apex] - vertices[low]
    wings = wings - np.outer(wings @ axis, axis)
    reference = wings[0] / np.linalg.norm(wings[0])
    angles = np.arctan2(wings @ np.cross(axis, reference), wings @ reference)
    ring = np.lexsort((group, angles))  # ties in angle: face order
    successor = np.roll(ring, -1)
    solid = ~forward[ring] & forward[successor]
    return np.stack([group[ring[solid]], group[successor[solid]]], axis=1).reshape(-1, 2)


def split_non_manifold(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Give each fan of faces glued around a vertex its own copy of the vertex.

    vertices (n, 3), faces (m, 3) -> vertices (n + a, 3) (the a copies appended), faces (m, 3), the number
    of non-manifold edges, the number of vertices split. The fan holding a vertex's first corner keeps
    its index; arrays come back unchanged when nothing is split.
    """
    m = len(faces)
    pairs, n_non_manifold = glued_corner_pairs(vertices, faces)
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


def split_edges_at_midpoints(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """At each edge still shared by more than two faces, keep one pair of faces on the edge (a solid-wedge
    pair, else the first two faces) and split every other face in two at a midpoint of the edge: the
    faces of another solid-wedge pair share one midpoint, a face without a partner gets its own.

    The surface stays the same point set; midpoints of one edge coincide. A face is split at most once
    per call (call again until it returns 0). vertices (n, 3), faces (m, 3) -> vertices (n + p, 3),
    faces (m + s, 3) (each split face keeps its row for its first half, the second halves appended), p.
    """
    m = len(faces)
    start, end, apex = faces.ravel(), faces[:, [1, 2, 0]].ravel(), faces[:, [2, 0, 1]].ravel()
    low, high = np.minimum(start, end), np.maximum(start, end)
    _, edge, count = np.unique(np.stack([low, high], axis=1), axis=0, return_inverse=True, return_counts=True)
    edge = edge.ravel()
    if not (count > 2).any():
        return vertices, faces, 0
    order = np.lexsort((np.arange(3 * m), edge))
    offsets = np.concatenate([[0], np.cumsum(count)])
    midpoint_of = {}  # half-edge -> index of its midpoint vertex
    n_new = 0
    split_faces = set()
    for e in np.flatnonzero(count > 2):
        group = order[offsets[e]:offsets[e + 1]]
        forward = start[group] == low[group[0]]
        pairs = solid_wedge_pairs(vertices, low[group[0]], high[group[0]], apex[group], forward, group).tolist()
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
        return vertices, faces, 0
    middles = np.zeros((n_new, 3))
    faces = faces.copy()
    halves = []
    for h, index in sorted(midpoint_of.items()):
        middles[index - len(vertices)] = 0.5 * (vertices[start[h]] + vertices[end[h]])
        f = h // 3
        faces[f] = (start[h], index, apex[h])
        halves.append((index, end[h], apex[h]))
    return np.concatenate([vertices, middles]), np.concatenate([faces, np.asarray(halves, dtype=np.int64)]), n_new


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
             "edge_midpoints": "inserted {} edge midpoints",
             "split_vertices": "split {} non-manifold vertices", "unused_vertices": "dropped {} unused vertices"}
    done = [words[key].format(f"{report[key]:,}") for key in REPAIR_COUNTS if report[key]]
    if not done:
        return "mesh repair: nothing to repair"
    return "mesh repaired: " + ", ".join(done)
