"""Taichi geodesic distances on triangle meshes by propagating windows across edges.

Written by hand: no library propagates geodesic windows on the devices Taichi targets. The scheme is
an approximate form of the exact window propagation of Mitchell, Mount and Papadimitriou (MMP;
Surazhsky et al. 2005), with at most three windows kept on each half-edge:

- A window on the half-edge h (edge j of face g, seen from g) holds a virtual source S unfolded into
  g's plane (a point, or a straight segment for polyline sources), an offset sigma and the part
  [t0, t1] of the edge (measured from its first vertex A) through which S is seen: a point Q of g
  whose straight segment to its nearest point N of S crosses the edge inside [t0, t1] is at distance
  sigma + |N Q|. A point outside that cone is reached by bending at the nearer end P of the interval
  (sigma + |S P| + |P Q|; the sum is convex along the edge, so this is the best path through it). Every value the solver assigns is the length of a real path
  on the surface, so no distance can fall below the geodesic one (nor below the straight chord).
- Processing a window evaluates the three vertices of g and passes the cone on to the two other edges
  of g, clipped to what is seen through [t0, t1], into the faces beyond (unfolded by the rigid motion
  that maps the shared edge onto itself).
- Every vertex whose distance d_v is settled is a pseudo-source (sigma = d_v, S = v) for the edges
  opposite it: shortest paths bend only at vertices, and this is where a saddle or boundary vertex
  starts the windows that go round it.
- A window is dropped, when it arrives and again when it is taken from the queue, where bending at an end
  vertex of its edge is at least as short on all of its interval (Xin and Wang 2009: the test at the
  interval's two ends decides it, since |S P| - |A P| is monotone along the edge).
- Windows arriving on a half-edge with the same source position and offset (within `MERGE` edge
  lengths) are merged into one interval; otherwise the half-edge keeps the `SLOTS` windows whose
  pointwise minimum, sampled at `SAMPLES` points of the edge, is smallest.
- Windows and vertices are processed in the order of their smallest distance (a binary heap in one
  serial Taichi kernel; Dijkstra order keeps late corrections rare).
- A solve empties a half-edge's slots when its first window arrives (each half-edge keeps the number of the
  solve that last emptied them), so a local solve (max_distance) costs what it touches, not the 3 slots of
  every half-edge of the mesh.

Cost: about 530 ns of CPU time per processed window on a quiet machine (3.5-4 windows per face on
saddle-rich meshes), the same from 2,400 to 86,400 faces: chains of dependent arithmetic and branches, not
memory. The heap's sift-down is about 16 % of it and the edge samples about 10 %; the rest is spread over the
offer and the processing of a window (profile and what was tried: docs/reproductions.md, issue 10). Changes
here must keep the arithmetic as LLVM compiles it with fast math (it reassociates sums and sinks divisions
depending on how often a value is used), or the distances change in the last bits.

The error left (about 0.03 % mean on saddle-rich meshes, too long, never too short) comes from the
windows a half-edge cannot keep, not from the edge length: it stays flat under refinement at SLOTS = 3
and falls about 5-fold with SLOTS = 5 and 20-fold with SLOTS = 8 (1.7x and 2.6x the windows processed);
SAMPLES = 17 lowers it by a fifth, MERGE has no effect.

The exact mode (`exact=True`, compiled from the same kernel by a compile-time switch) is MMP without the
slot limit: windows live in a pool (grown by restarting the solve with twice the room on overflow, as the
heap) with a singly linked list per half-edge. An arriving window is merged with a copy of its own source
(within MERGE_EXACT edge lengths), else trimmed against every window of the list where they overlap and
they against it (_trim_pair): two point sources split exactly where sigma_a + |S_a - x(t)| = sigma_b +
|S_b - x(t)| (at most two points), a pair with a segment source gives up only the pieces of the overlap
(TRIM_PIECES) where the other is provably no worse; a window whose kept part would be two pieces keeps
their hull, so no point of an edge ever loses the window that is smallest there, and a window trimmed to
nothing is unlinked (its heap entry goes stale through the version counter). Against libigl's exact MMP
distances it agrees to round-off (at most 6e-11 relative, 1e-14 mean) on the torus at 5,400 to 86,400
faces, the noisy sphere and plate, the die part and the xarm6 link 6 shell; on the xarm6 base shell (sliver
faces) it is up to 2.9e-8 below libigl's values (every value here is the length of a real path). It costs
1.4-2.2x the default's time on the noisy and CAD meshes and 7-42x on the torus, where the windows per face
grow with refinement (18 / 33 / 67 at 5,400 / 21,600 / 86,400 faces: the pseudo-source windows of its many
nearly flat saddle vertices each win a thin wedge).

The mesh is given intrinsically (face layouts from edge lengths), so an edge-scaled anisotropic metric
(Sec. 3.4.2) runs through the same code. Measured error against exact MMP distances on saddle-rich
meshes: see kernels/bench_geodesic.py and the README.
"""

import math

import numpy as np
import taichi as ti

from .device import ensure_init

F64_1D = ti.types.ndarray(dtype=ti.f64, ndim=1)
F64_2D = ti.types.ndarray(dtype=ti.f64, ndim=2)
I32_1D = ti.types.ndarray(dtype=ti.i32, ndim=1)
A = ti.template()
# The kernel's arrays in three groups, each one kernel argument (Taichi argument packs):
# the seeds of one solve (counts, vertex seeds, window seeds, and which vertices start windows),
SeedPack = ti.types.argpack(n_vertex=ti.i32, vertex=I32_1D, vertex_value=F64_1D, vertex_id=I32_1D, n_window=ti.i32,
                            halfedge=I32_1D, window=F64_2D, window_id=I32_1D, emits=I32_1D)
# the intrinsic mesh, fixed between solves (layout (3m, 2), edge lengths (3m,), twins (3m,), unfoldings
# (3m, 4), corner vertices (3m,), and the corners around every vertex as CSR: vc_start (n + 1,), vc_corner (3m,)),
MeshPack = ti.types.argpack(lay=F64_2D, elen=F64_1D, twin=I32_1D, unfold=F64_2D, corner_vertex=I32_1D,
                            vc_start=I32_1D, vc_corner=I32_1D)
# and the solve's state: window slots, their ids, versions, edge samples (and whether computed); touched: in the default
# mode (3m + 1,) the solve that last emptied each half-edge's slots, and in its last element the current solve's
# number; in the exact mode the half-edges whose lists were started (n_touched (1,) of them); vertex distances and ids,
# the pending windows of one step, the heap, the counters; in the exact mode also the window pool's links: the
# half-edge of each pooled window (win_edge), the next window of its half-edge's list (win_next, -1 at the end) and
# the first window of each half-edge (edge_head (3m,), -1: none); one-element placeholders in the default mode.
StatePack = ti.types.argpack(win=F64_2D, win_id=I32_1D, win_ver=I32_1D, samples=F64_2D, sampled=I32_1D,
                             touched=I32_1D, n_touched=I32_1D, dist=F64_1D, dist_id=I32_1D,
                             pending=F64_2D, pending_edge=I32_1D, pending_id=I32_1D, heap_key=F64_1D,
                             heap_item=I32_1D, heap_ver=I32_1D, counters=I32_1D, win_edge=I32_1D, win_next=I32_1D,
                             edge_head=I32_1D)

SLOTS = 3          # windows kept per half-edge
SAMPLES = 9        # points of an edge at which competing windows are compared
MERGE = 1e-6       # point-source windows whose sources agree within this many edge lengths are merged
COLLINEAR = 1e-6   # segment sources merge when on one line within this many edge lengths
MERGE_EXACT = 1e-11  # the exact mode merges only copies of one source (a merge moves a source by up to this)
TRIM_PIECES = 8      # the exact mode compares windows with a segment source on this many pieces of their overlap
WINDOW_WIDTH = 8   # sigma, source segment s0x, s0y, s1x, s1y, interval t0, t1, seeded (1) or not (0)
INF = math.inf
COUNTER_NAMES = ("heap_size", "heap_overflow", "windows_processed", "vertices_processed", "windows_offered",
                 "windows_stored", "windows_dropped_at_pop", "heap_pushes", "vertex_pushes", "stale_vertex_pops",
                 "stale_window_pops", "pool_used", "pool_overflow", "windows_trimmed", "windows_unlinked")
COUNTERS = len(COUNTER_NAMES)  # what one solve did (WindowMesh.last_counters), for profiling
POOL_USED, POOL_OVERFLOW, TRIMMED, UNLINKED = 11, 12, 13, 14  # the exact mode's counters


@ti.func
def _edge_frame(h: ti.i32, lay: A, elen: A):
    """First vertex A (ax, ay), unit direction (ux, uy) and length of half-edge h in its face's layout."""
    g = h // 3
    j = h - 3 * g
    nxt = 3 * g + (j + 1) % 3
    length = elen[h]
    ax = lay[h, 0]
    ay = lay[h, 1]
    return ax, ay, (lay[nxt, 0] - ax) / length, (lay[nxt, 1] - ay) / length, length


@ti.func
def _nearest_on_source(win: A, s: ti.i32, qx: ti.f64, qy: ti.f64):
    """Nearest point (nx, ny) to (qx, qy) on the source segment of window slot s (a point: both ends equal)."""
    ax = win[s, 1]
    ay = win[s, 2]
    dx = win[s, 3] - ax
    dy = win[s, 4] - ay
    length2 = dx * dx + dy * dy
    t = 0.0
    if length2 > 0.0:
        t = ti.min(ti.max(((qx - ax) * dx + (qy - ay) * dy) / length2, 0.0), 1.0)
    return ax + t * dx, ay + t * dy


@ti.func
def _inside_face(g: ti.i32, px: ti.f64, py: ti.f64, lay: A, elen: A, eps: ti.f64) -> ti.i32:
    """Is the point (px, py) of face g's layout inside the face (within eps edge lengths)?"""
    inside = 1
    for q in range(3):
        ax, ay, ux, uy, length = _edge_frame(3 * g + q, lay, elen)
        if ux * (py - ay) - uy * (px - ax) < -eps * length:
            inside = 0
    return inside


@ti.func
def _window_distance(h: ti.i32, win: A, s: ti.i32, qx: ti.f64, qy: ti.f64, d0: ti.f64, d1: ti.f64, lay: A, elen: A,
                     eps: ti.f64):
    """Length of the path from window slot s on half-edge h to the point (qx, qy) of the face's layout:
    straight where the segment to the nearest source point crosses the window's interval, else bent at
    its nearer end (d0, d1: the window's distances at its interval's ends). Returns (length, straight: 1 where
    the path is straight, sigma + |N Q|)."""
    ax, ay, ux, uy, length = _edge_frame(h, lay, elen)
    sig = win[s, 0]
    t0 = win[s, 5]
    t1 = win[s, 6]
    nx, ny = _nearest_on_source(win, s, qx, qy)
    dx = qx - nx
    dy = qy - ny
    den = dx * uy - dy * ux
    value = INF
    straight = False
    if win[s, 7] != 0.0:
        # a seeded source (a polyline piece) reaching into this face: straight inside it. Only for seeds:
        # a source unfolded from far away may overlap the face in the plane without being there.
        if _inside_face(h // 3, nx, ny, lay, elen, eps):
            value = sig + ti.sqrt(dx * dx + dy * dy)
            straight = True
    if value == INF and ti.abs(den) > 1e-300:
        bx = ax - nx
        by = ay - ny
        t = (bx * dy - by * dx) / den
        frac = (bx * uy - by * ux) / den
        if t >= t0 - eps * length and t <= t1 + eps * length and frac >= -eps and frac <= 1.0 + eps:
            value = sig + ti.sqrt(dx * dx + dy * dy)
            straight = True
    if value == INF:
        for e in range(2):
            t = t0 if e == 0 else t1
            px = ax + t * ux
            py = ay + t * uy
            value = ti.min(value, (d0 if e == 0 else d1) + ti.sqrt((qx - px) ** 2 + (qy - py) ** 2))
    return value, ti.select(straight, 1, 0)


@ti.func
def _window_key(h: ti.i32, win: A, s: ti.i32, d0: ti.f64, d1: ti.f64, lay: A, elen: A) -> ti.f64:
    """Smallest distance on the window's interval: sigma + distance between the source and the interval
    (two segments in the plane that do not cross: the smallest of the four end-to-segment distances).
    d0, d1: the window's distances at its interval's ends (_interval_end_values)."""
    ax, ay, ux, uy, _length = _edge_frame(h, lay, elen)
    best = ti.min(d0, d1)
    for e in range(2):  # the source's ends to the interval
        sx = win[s, 1 + 2 * e]
        sy = win[s, 2 + 2 * e]
        t = ti.min(ti.max((sx - ax) * ux + (sy - ay) * uy, win[s, 5]), win[s, 6])
        best = ti.min(best, win[s, 0] + ti.sqrt((ax + t * ux - sx) ** 2 + (ay + t * uy - sy) ** 2))
    return best


@ti.func
def _interval_end_values(h: ti.i32, win: A, s: ti.i32, lay: A, elen: A):
    """Distances (d0, d1) of window slot s at the ends P(t0), P(t1) of its interval."""
    ax, ay, ux, uy, _length = _edge_frame(h, lay, elen)
    sig = win[s, 0]
    ends = ti.Vector([0.0, 0.0])
    for e in ti.static(range(2)):
        t = win[s, 5 + e]
        px = ax + t * ux
        py = ay + t * uy
        mx, my = _nearest_on_source(win, s, px, py)
        ends[e] = sig + ti.sqrt((px - mx) ** 2 + (py - my) ** 2)
    return ends[0], ends[1]


@ti.func
def _edge_value(h: ti.i32, win: A, s: ti.i32, t: ti.f64, d0: ti.f64, d1: ti.f64, lay: A, elen: A,
                eps: ti.f64) -> ti.f64:
    """Distance of window slot s at the point t of its own edge: straight where t lies inside the interval,
    elsewhere bent at the nearer interval end (d0, d1: the distances there)."""
    ax, ay, ux, uy, length = _edge_frame(h, lay, elen)
    t0 = win[s, 5]
    t1 = win[s, 6]
    value = 0.0
    if t < t0 - eps * length:
        value = d0 + (t0 - t)
    elif t > t1 + eps * length:
        value = d1 + (t - t1)
    else:
        value = _straight_value(h, win, s, t, lay, elen)
    return value


@ti.func
def _straight_value(h: ti.i32, win: A, s: ti.i32, t: ti.f64, lay: A, elen: A) -> ti.f64:
    """sigma + the distance from the point t of edge h to the source of window slot s: the window's distance
    inside its interval."""
    ax, ay, ux, uy, _length = _edge_frame(h, lay, elen)
    qx = ax + t * ux
    qy = ay + t * uy
    nx, ny = _nearest_on_source(win, s, qx, qy)
    return win[s, 0] + ti.sqrt((qx - nx) ** 2 + (qy - ny) ** 2)


@ti.func
def _store_samples(h: ti.i32, win: A, s: ti.i32, samples: A, lay: A, elen: A, eps: ti.f64):
    """Distances of window slot s at SAMPLES evenly spaced points of its own edge, kept in samples[s, :]."""
    length = elen[h]
    d0, d1 = _interval_end_values(h, win, s, lay, elen)
    for k in range(SAMPLES):
        samples[s, k] = _edge_value(h, win, s, length * k / (SAMPLES - 1), d0, d1, lay, elen, eps)


@ti.func
def _sample_slots(h: ti.i32, win: A, samples: A, sampled: A, lay: A, elen: A, eps: ti.f64):
    """Make sure the edge samples of every slot of half-edge h are computed (they are computed only when
    slots must be compared: most windows land in a free slot)."""
    for r in range(SLOTS):
        if sampled[h * SLOTS + r] == 0:
            _store_samples(h, win, h * SLOTS + r, samples, lay, elen, eps)
            sampled[h * SLOTS + r] = 1


@ti.func
def _ceiling(samples: A, base: ti.i32) -> ti.f64:
    """The largest, over the edge samples, of the smallest distance among the half-edge's slots."""
    top = -INF
    for k in range(SAMPLES):
        value = INF
        for r in range(SLOTS):
            value = ti.min(value, samples[base + r, k])
        top = ti.max(top, value)
    return top


@ti.func
def _replaced_sample_sum(samples: A, base: ti.i32, replaced: ti.i32, candidate: ti.i32) -> ti.f64:
    """Sum over the edge samples of the smallest distance among the half-edge's slots (base ..
    base + SLOTS - 1) when slot `replaced` gives way to the candidate row (replaced = -1: as they are)."""
    total = 0.0
    for k in range(SAMPLES):
        value = INF
        if replaced >= 0:
            value = samples[candidate, k]
        for r in range(SLOTS):
            if r != replaced:
                value = ti.min(value, samples[base + r, k])
        total += value
    return total


@ti.func
def _heap_push(key: ti.f64, item: ti.i32, version: ti.i32, heap_key: A, heap_item: A, heap_ver: A, counters: A):
    size = counters[0]
    if size >= heap_key.shape[0]:
        counters[1] = 1  # overflow: the caller runs again with a larger heap
    else:
        counters[7] = counters[7] + 1
        i = size
        counters[0] = size + 1
        while i > 0:
            parent = (i - 1) // 2
            if heap_key[parent] <= key:
                break
            heap_key[i] = heap_key[parent]
            heap_item[i] = heap_item[parent]
            heap_ver[i] = heap_ver[parent]
            i = parent
        heap_key[i] = key
        heap_item[i] = item
        heap_ver[i] = version


@ti.func
def _heap_pop(heap_key: A, heap_item: A, heap_ver: A, counters: A):
    """Remove the smallest entry; returns (key, item, version)."""
    key = heap_key[0]
    item = heap_item[0]
    version = heap_ver[0]
    size = counters[0] - 1
    counters[0] = size
    if size > 0:
        last_key = heap_key[size]
        last_item = heap_item[size]
        last_ver = heap_ver[size]
        heap_key[size] = INF  # past the end: a missing right child is never the smaller one (no bounds test)
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            left = heap_key[child]
            right = heap_key[child + 1]
            smaller = ti.select(right < left, right, left)  # the value, not loaded again at the chosen index
            child += ti.select(right < left, 1, 0)
            if smaller >= last_key:
                break
            heap_key[i] = smaller
            heap_item[i] = heap_item[child]
            heap_ver[i] = heap_ver[child]
            i = child
        heap_key[i] = last_key
        heap_item[i] = last_item
        heap_ver[i] = last_ver
    return key, item, version


@ti.func
def _set_vertex(v: ti.i32, value: ti.f64, sid: ti.i32, dist: A, dist_id: A, heap_key: A, heap_item: A,
                heap_ver: A, counters: A, max_distance: ti.f64, tol: ti.f64):
    if value < dist[v] - tol and value <= max_distance:
        dist[v] = value
        dist_id[v] = sid
        counters[8] = counters[8] + 1
        _heap_push(value, -(v + 1), 0, heap_key, heap_item, heap_ver, counters)


@ti.func
def _merge_sources(win: A, s: ti.i32, c: ti.i32, gap: ti.f64, line_gap: ti.f64) -> ti.i32:
    """Can the source of slot c join that of slot s? Points: when they coincide within `gap`; segments
    (pieces of one polyline): when they lie on one line within `line_gap` and touch or overlap, and then slot s
    gets their union. Returns 0 (no), 1 (joined, s's source unchanged) or 2 (s's source grown)."""
    ox = win[s, 1]
    oy = win[s, 2]
    ux = win[s, 3] - ox
    uy = win[s, 4] - oy
    vx = win[c, 3] - win[c, 1]
    vy = win[c, 4] - win[c, 2]
    short = ti.sqrt(ti.min(ux * ux + uy * uy, vx * vx + vy * vy))
    if vx * vx + vy * vy > ux * ux + uy * uy:  # measure along the longer of the two
        ox = win[c, 1]
        oy = win[c, 2]
        ux = vx
        uy = vy
    size = ti.sqrt(ux * ux + uy * uy)
    result = 0
    if short <= gap and size > gap:
        result = 0  # a point lies on every line through it: never joined to a segment
    elif size <= gap:
        if ti.sqrt((win[s, 1] - win[c, 1]) ** 2 + (win[s, 2] - win[c, 2]) ** 2) <= gap and \
                ti.sqrt((win[s, 3] - win[c, 3]) ** 2 + (win[s, 4] - win[c, 4]) ** 2) <= gap:
            result = 1
    else:
        ux /= size
        uy /= size
        off = 0.0
        lo_s = INF
        hi_s = -INF
        lo_c = INF
        hi_c = -INF
        for k in range(2):
            for r in range(2):
                slot = s if r == 0 else c
                px = win[slot, 1 + 2 * k] - ox
                py = win[slot, 2 + 2 * k] - oy
                off = ti.max(off, ti.abs(px * uy - py * ux))
                along = px * ux + py * uy
                if r == 0:
                    lo_s = ti.min(lo_s, along)
                    hi_s = ti.max(hi_s, along)
                else:
                    lo_c = ti.min(lo_c, along)
                    hi_c = ti.max(hi_c, along)
        if off <= line_gap and lo_c <= hi_s + line_gap and lo_s <= hi_c + line_gap:
            result = 1
            if lo_c < lo_s - line_gap or hi_c > hi_s + line_gap:
                lo = ti.min(lo_s, lo_c)
                hi = ti.max(hi_s, hi_c)
                win[s, 1] = ox + lo * ux
                win[s, 2] = oy + lo * uy
                win[s, 3] = ox + hi * ux
                win[s, 4] = oy + hi * uy
                result = 2
    return result


@ti.func
def _merge_into(s: ti.i32, scratch: ti.i32, sid: ti.i32, win: A, win_id: A, length: ti.f64, merge: ti.f64,
                line_gap: ti.f64, eps: ti.f64):
    """Join the candidate (row scratch) to window slot s where they share a source (same id, offset and source
    position within merge edge lengths, or segments on one line within line_gap) and their intervals touch (a
    gap between them is the shadow of a vertex). Returns (joined, grown): grown when slot s's interval or
    source became larger."""
    sig = win[scratch, 0]
    t0 = win[scratch, 5]
    t1 = win[scratch, 6]
    joined = 0
    grown = 0
    if win[s, 0] < INF and win_id[s] == sid and ti.abs(win[s, 0] - sig) <= merge * length and \
            t0 <= win[s, 6] + eps * length and win[s, 5] <= t1 + eps * length:
        merged = _merge_sources(win, s, scratch, merge * length, line_gap * length)
        if merged != 0:
            joined = 1
            if merged == 2 or t0 < win[s, 5] - eps * length or t1 > win[s, 6] + eps * length:
                win[s, 5] = ti.min(win[s, 5], t0)
                win[s, 6] = ti.max(win[s, 6], t1)
                grown = 1
    return joined, grown


@ti.func
def _lower_bound_on(h: ti.i32, win: A, s: ti.i32, p: ti.f64, q: ti.f64, lay: A, elen: A) -> ti.f64:
    """A lower bound of window slot s's straight distance on the part [p, q] of edge h: sigma + the distance
    between the source segment and that part (the smallest of the four end-to-segment distances) where the
    source lies strictly on one side of the edge's line, else sigma."""
    ax, ay, ux, uy, _length = _edge_frame(h, lay, elen)
    side0 = ux * (win[s, 2] - ay) - uy * (win[s, 1] - ax)
    side1 = ux * (win[s, 4] - ay) - uy * (win[s, 3] - ax)
    best = win[s, 0]
    if side0 * side1 > 0.0:
        best = ti.min(_straight_value(h, win, s, p, lay, elen), _straight_value(h, win, s, q, lay, elen))
        for e in range(2):  # the source's ends to the part
            sx = win[s, 1 + 2 * e]
            sy = win[s, 2 + 2 * e]
            t = ti.min(ti.max((sx - ax) * ux + (sy - ay) * uy, p), q)
            best = ti.min(best, win[s, 0] + ti.sqrt((ax + t * ux - sx) ** 2 + (ay + t * uy - sy) ** 2))
    return best


@ti.func
def _point_gap(t: ti.f64, sa: ti.f64, pa: ti.f64, qa2: ti.f64, sb: ti.f64, pb: ti.f64, qb2: ti.f64):
    """f(t) = sa + |(t - pa, qa)| - sb - |(t - pb, qb)| and f'(t) (qa2, qb2: the squared offsets from the line)."""
    da = ti.sqrt((t - pa) ** 2 + qa2)
    db = ti.sqrt((t - pb) ** 2 + qb2)
    slope = 0.0
    if da > 0.0 and db > 0.0:
        slope = (t - pa) / da - (t - pb) / db
    return sa + da - sb - db, slope


@ti.func
def _point_crossings(h: ti.i32, win: A, a: ti.i32, b: ti.i32, lo: ti.f64, hi: ti.f64, lay: A, elen: A):
    """Where on (lo, hi) of edge h the straight distances of the point-source windows a and b are equal: at most
    two points (sigma_a + |S_a - x(t)| = sigma_b + |S_b - x(t)| is a line cut with a hyperbola branch). Solved
    from the squared equation in coordinates centred on the part, each root then polished by Newton steps on
    the equation itself; a spurious root of the squared form only splits a piece needlessly (the caller
    decides each piece by the sign at its middle). The root of the unsquared linear part (alpha t + beta = 0)
    is always tried as well: for equal offsets (a pseudo-source reaching the edge by two unfoldings) the
    squared form has a double root that round-off may turn into none. Returns (count, r1, r2, r3) sorted."""
    ax, ay, ux, uy, _length = _edge_frame(h, lay, elen)
    mid = 0.5 * (lo + hi)
    ox = ax + mid * ux
    oy = ay + mid * uy
    pa = (win[a, 1] - ox) * ux + (win[a, 2] - oy) * uy
    qa2 = ((win[a, 1] - ox) * uy - (win[a, 2] - oy) * ux) ** 2
    pb = (win[b, 1] - ox) * ux + (win[b, 2] - oy) * uy
    qb2 = ((win[b, 1] - ox) * uy - (win[b, 2] - oy) * ux) ** 2
    c = win[b, 0] - win[a, 0]
    alpha = 2.0 * (pb - pa)
    beta = pa * pa - pb * pb + qa2 - qb2 - c * c
    qa_ = alpha * alpha - 4.0 * c * c
    qb_ = 2.0 * alpha * beta + 8.0 * c * c * pb
    qc_ = beta * beta - 4.0 * c * c * (pb * pb + qb2)
    roots = ti.Vector([INF, INF, INF])
    if alpha != 0.0:
        roots[2] = -beta / alpha
    half = 0.5 * (hi - lo)
    if ti.abs(qa_) * half <= 1e-12 * (ti.abs(qb_) + ti.abs(qc_) / ti.max(half, 1e-300)):
        if qb_ != 0.0:
            roots[0] = -qc_ / qb_
    else:
        disc = qb_ * qb_ - 4.0 * qa_ * qc_
        if disc >= 0.0:
            w = -0.5 * (qb_ + ti.sqrt(disc) * (1.0 if qb_ >= 0.0 else -1.0))
            roots[0] = w / qa_
            if w != 0.0:
                roots[1] = qc_ / w
    count = 0
    out = ti.Vector([INF, INF, INF])
    for k in ti.static(range(3)):
        t = roots[k]
        if t < INF:
            for _step in range(3):
                value, slope = _point_gap(t, win[a, 0], pa, qa2, win[b, 0], pb, qb2)
                if slope != 0.0:
                    t -= value / slope
            if t > -half and t < half:  # NaN fails too
                if count == 0:
                    out[0] = t + mid
                elif count == 1:
                    out[1] = t + mid
                else:
                    out[2] = t + mid
                count += 1
    for _pass in ti.static(range(2)):  # sort the (at most three) roots; INF fills the unused places
        for k in ti.static(range(2)):
            if out[k + 1] < out[k]:
                low = out[k + 1]
                out[k + 1] = out[k]
                out[k] = low
    return count, out[0], out[1], out[2]


@ti.func
def _keep_pieces(win: A, s: ti.i32, keep, n_pieces: ti.i32, bounds, lo: ti.f64, hi: ti.f64, margin: ti.f64):
    """Shrink window slot s's interval to the hull of what it keeps: its parts outside the overlap [lo, hi] and
    the pieces [bounds[k], bounds[k + 1]] of the overlap with keep[k] != 0 (k < n_pieces), each widened by
    margin. Returns (changed, empty); an emptied window's interval is left as it was."""
    start = win[s, 5]
    stop = win[s, 6]
    new_lo = INF
    new_hi = -INF
    if start < lo:
        new_lo = start
        new_hi = lo
    for k in ti.static(range(TRIM_PIECES)):
        if k < n_pieces and keep[k] != 0:
            new_lo = ti.min(new_lo, bounds[k] - margin)
            new_hi = ti.max(new_hi, bounds[k + 1] + margin)
    if stop > hi:
        new_lo = ti.min(new_lo, hi)
        new_hi = stop
    new_lo = ti.max(new_lo, start)
    new_hi = ti.min(new_hi, stop)
    changed = 0
    empty = 0
    if new_lo > start or new_hi < stop:
        changed = 1
        if new_hi <= new_lo:
            empty = 1
        else:
            win[s, 5] = new_lo
            win[s, 6] = new_hi
    return changed, empty


@ti.func
def _trim_pair(h: ti.i32, win: A, a: ti.i32, b: ti.i32, lay: A, elen: A, eps: ti.f64):
    """MMP's trimming of two windows of half-edge h (slots a and b) where their intervals overlap: each keeps the
    part of its interval where it is not worse than the other (seeded windows keep theirs whole). Where what a
    window keeps would be two pieces it keeps their hull, so no window ever gives up a point of the edge where
    it is the smallest: the pointwise minimum of the half-edge's windows is unchanged. Two point sources are
    split exactly at the crossings of their distances (_point_crossings), each kept part reaching eps edge
    lengths past them; a pair with a segment source is compared on TRIM_PIECES pieces of the overlap, and one
    gives up a piece only where the other's largest value there (at its ends: both distances are convex along
    the edge) is at most its own smallest (_lower_bound_on). Returns (changed, a_empty, b_empty)."""
    length = elen[h]
    lo = ti.max(win[a, 5], win[b, 5])
    hi = ti.min(win[a, 6], win[b, 6])
    changed = 0
    a_empty = 0
    b_empty = 0
    if hi - lo > eps * length:
        bounds = ti.Vector([0.0] * (TRIM_PIECES + 1))
        keep_a = ti.Vector([1] * TRIM_PIECES)
        keep_b = ti.Vector([1] * TRIM_PIECES)
        trim_a = win[a, 7] == 0.0
        trim_b = win[b, 7] == 0.0
        n_pieces = 0
        is_point = win[a, 1] == win[a, 3] and win[a, 2] == win[a, 4] and win[b, 1] == win[b, 3] and \
            win[b, 2] == win[b, 4]
        if is_point:
            count, r1, r2, r3 = _point_crossings(h, win, a, b, lo, hi, lay, elen)
            n_pieces = count + 1
            bounds[0] = lo
            bounds[1] = r1 if count >= 1 else hi
            bounds[2] = r2 if count >= 2 else hi
            bounds[3] = r3 if count == 3 else hi
            bounds[4] = hi
            for k in ti.static(range(4)):
                if k < n_pieces:
                    t = 0.5 * (bounds[k] + bounds[k + 1])
                    if _straight_value(h, win, a, t, lay, elen) < _straight_value(h, win, b, t, lay, elen):
                        if trim_b:
                            keep_b[k] = 0
                    elif trim_a:
                        keep_a[k] = 0
        else:
            n_pieces = TRIM_PIECES
            for k in ti.static(range(TRIM_PIECES + 1)):
                bounds[k] = lo + (hi - lo) * k / TRIM_PIECES
            for k in ti.static(range(TRIM_PIECES)):
                p = bounds[k]
                q = bounds[k + 1]
                a_top = ti.max(_straight_value(h, win, a, p, lay, elen), _straight_value(h, win, a, q, lay, elen))
                b_top = ti.max(_straight_value(h, win, b, p, lay, elen), _straight_value(h, win, b, q, lay, elen))
                if trim_a and b_top <= _lower_bound_on(h, win, a, p, q, lay, elen):
                    keep_a[k] = 0
                elif trim_b and a_top <= _lower_bound_on(h, win, b, p, q, lay, elen):
                    keep_b[k] = 0
        changed_a, a_empty = _keep_pieces(win, a, keep_a, n_pieces, bounds, lo, hi, eps * length)
        changed_b, b_empty = _keep_pieces(win, b, keep_b, n_pieces, bounds, lo, hi, eps * length)
        changed = changed_a | changed_b
    return changed, a_empty, b_empty


@ti.func
def _offer(h: ti.i32, row: ti.i32, pending: A, sid: ti.i32, win: A, win_id: A, win_ver: A, samples: A, sampled: A,
           touched: A, n_touched: A, lay: A,
           elen: A, dist: A, corner_vertex: A, heap_key: A, heap_item: A, heap_ver: A, counters: A,
           max_distance: ti.f64, tol: ti.f64, eps: ti.f64, win_edge: A, win_next: A, edge_head: A, exact: A):
    """A window arrives on half-edge h: drop it where an end vertex of the edge already does at least as well
    on all of it, merge it, store it in a free slot, or let it replace the slot whose loss costs least
    (compared on SAMPLES points of the edge); then queue it. In the exact mode: drop or merge it as well,
    else trim it and every window of h's list against each other (_trim_pair), unlink the windows trimmed to
    nothing and store what is left of it in the pool."""
    length = elen[h]
    base = h * SLOTS
    done = 0
    target = -1
    scratch = win.shape[0] - 1  # the candidate sits in the last row for the comparisons
    for k in ti.static(range(WINDOW_WIDTH)):
        win[scratch, k] = pending[row, k]
    counters[4] = counters[4] + 1
    d0, d1 = _interval_end_values(h, win, scratch, lay, elen)
    key = _window_key(h, win, scratch, d0, d1, lay, elen)
    if key > max_distance:
        done = 1
    elif pending[row, 7] == 0.0 and _dominated_by_ends(h, win, scratch, d0, d1, dist, elen, corner_vertex, tol) != 0:
        done = 1
    if ti.static(exact):
        s = edge_head[h]
        while done == 0 and s >= 0:
            joined, grown = _merge_into(s, scratch, sid, win, win_id, length, MERGE_EXACT, MERGE_EXACT, eps)
            if joined != 0:
                done = 1
                if grown != 0:
                    target = s
            s = win_next[s]
        prev = -1
        s = edge_head[h]
        while done == 0 and s >= 0:
            after = win_next[s]
            changed, gone, gone_s = _trim_pair(h, win, scratch, s, lay, elen, eps)
            counters[TRIMMED] = counters[TRIMMED] + changed
            if gone_s != 0:  # unlinked: its heap entry goes stale
                counters[UNLINKED] = counters[UNLINKED] + 1
                win_ver[s] = win_ver[s] + 1
                if prev < 0:
                    edge_head[h] = after
                else:
                    win_next[prev] = after
            else:
                prev = s
            if gone != 0:
                done = 1
            s = after
        if done == 0:
            if counters[POOL_USED] >= scratch:
                counters[POOL_OVERFLOW] = 1  # the caller runs again with a larger pool
            else:
                target = counters[POOL_USED]
                counters[POOL_USED] = counters[POOL_USED] + 1
                for k in ti.static(range(WINDOW_WIDTH)):
                    win[target, k] = win[scratch, k]
                win_id[target] = sid
                win_edge[target] = h
                win_next[target] = edge_head[h]
                if edge_head[h] < 0:  # a list started: emptied again before the next solve
                    touched[n_touched[0]] = h
                    n_touched[0] = n_touched[0] + 1
                edge_head[h] = target
        if target >= 0:  # trimmed or grown: its key anew
            e0, e1 = _interval_end_values(h, win, target, lay, elen)
            key = _window_key(h, win, target, e0, e1, lay, elen)
    else:
        current = touched[touched.shape[0] - 1]  # this solve's number
        if done == 0 and touched[h] != current:  # h's first window in this solve: its slots are emptied now
            touched[h] = current
            for q in ti.static(range(SLOTS)):
                win[base + q, 0] = INF
        for q in range(SLOTS):
            if done == 0:
                joined, grown = _merge_into(base + q, scratch, sid, win, win_id, length, MERGE, COLLINEAR, eps)
                if joined != 0:
                    done = 1
                    if grown != 0:
                        target = base + q
        if done == 0:
            for q in range(SLOTS):
                if target < 0 and win[base + q, 0] == INF:
                    target = base + q
            if target < 0:
                _sample_slots(h, win, samples, sampled, lay, elen, eps)
                if key >= _ceiling(samples, base) - tol:
                    done = 1  # the candidate is nowhere below the largest sampled value of the edge: it cannot win
        if done == 0:
            if target < 0:  # every slot taken: the candidate replaces the one whose loss costs least, if any
                _store_samples(h, win, scratch, samples, lay, elen, eps)
                best = _replaced_sample_sum(samples, base, -1, scratch) - tol
                for q in range(SLOTS):
                    total = _replaced_sample_sum(samples, base, q, scratch)
                    if total < best:
                        best = total
                        target = base + q
                if target >= 0:
                    for k in range(SAMPLES):
                        samples[target, k] = samples[scratch, k]
                    sampled[target] = 1
            else:
                sampled[target] = 0
            if target >= 0:
                for k in ti.static(range(WINDOW_WIDTH)):
                    win[target, k] = win[scratch, k]
                win_id[target] = sid
        elif target >= 0:  # a slot grown by merging: its samples and key anew
            sampled[target] = 0
            e0, e1 = _interval_end_values(h, win, target, lay, elen)
            key = _window_key(h, win, target, e0, e1, lay, elen)
    if target >= 0:
        counters[5] = counters[5] + 1
        win_ver[target] = win_ver[target] + 1
        _heap_push(key, target, win_ver[target], heap_key, heap_item, heap_ver, counters)


@ti.func
def _dominated_by_ends(h: ti.i32, win: A, s: ti.i32, d0: ti.f64, d1: ti.f64, dist: A, elen: A, corner_vertex: A,
                       tol: ti.f64) -> ti.i32:
    """Is every point of the window's interval reached at least as short by bending at one end vertex of its
    edge (Xin and Wang 2009)? Along the edge A -> B, |S P(t)| - t never grows and |S P(t)| - (L - t) never
    falls, so it is enough to compare the interval's far end from A with A, and its far end from B with B
    (d0, d1: the window's distances at P(t0), P(t1)). The vertex values are lengths of real paths, so what
    passes through the window is no shorter than a path through that vertex; shortest paths bend at a
    vertex only where it is a saddle or boundary vertex, which starts windows of its own, and go round it
    on one side otherwise."""
    g = h // 3
    va = corner_vertex[h]
    vb = corner_vertex[3 * g + (h - 3 * g + 1) % 3]
    result = 0
    if d1 > dist[va] + win[s, 6] + tol or d0 > dist[vb] + (elen[h] - win[s, 5]) + tol:
        result = 1
    return result


@ti.func
def _cones(h: ti.i32, win: A, s: ti.i32, cx: ti.f64, cy: ti.f64, value_c: ti.f64, straight_c: ti.i32, lay: A, elen: A,
           eps: ti.f64):
    """Parts [lo, hi] of the two other edges of h's face (B -> C, then C -> A, for h = A -> B) seen through
    window slot s, as a vector (lo1, hi1, lo2, hi2); lo > hi where none. value_c: the window's distance at
    the third vertex C = (cx, cy). A part's ends are the edge's ends where they are seen straight (B and A,
    shared with h, exactly when they lie in the interval; C when value_c is its straight distance), and
    where the rays from the source's nearest points to the interval's ends, continued past them, cross
    the edge. straight_c: 1 where value_c is the straight distance (then C is seen: sigma + |N C| <= sigma + |N C|
    (1 + 1e-12) holds in floating point too, so it is not computed again)."""
    ax, ay, ux, uy, length = _edge_frame(h, lay, elen)
    g = h // 3
    j = h - 3 * g
    c_seen = straight_c
    if straight_c == 0:
        nx, ny = _nearest_on_source(win, s, cx, cy)
        c_seen = ti.select(value_c <= win[s, 0] + ti.sqrt((cx - nx) ** 2 + (cy - ny) ** 2) * (1.0 + 1e-12), 1, 0)
    out = ti.Vector([INF, -INF, INF, -INF])
    le1 = elen[3 * g + (j + 1) % 3]
    le2 = elen[3 * g + (j + 2) % 3]
    if win[s, 6] >= length * (1.0 - eps):  # B, the first end of B -> C
        out[0] = 0.0
        out[1] = 0.0
    if c_seen != 0:
        out[0] = ti.min(out[0], le1)
        out[1] = ti.max(out[1], le1)
        out[2] = 0.0
        out[3] = 0.0
    if win[s, 5] <= eps * length:  # A, the second end of C -> A
        out[2] = ti.min(out[2], le2)
        out[3] = ti.max(out[3], le2)
    for k in range(2):  # the cone's two rays N(P) -> P at the interval's ends P = P(t0), P(t1)
        t = win[s, 5 + k]
        px = ax + t * ux
        py = ay + t * uy
        mx, my = _nearest_on_source(win, s, px, py)
        dx = px - mx
        dy = py - my
        for q in ti.static(range(2)):
            ex, ey, vx, vy, le = _edge_frame(3 * g + (j + 1 + q) % 3, lay, elen)
            den = dx * vy - dy * vx
            if ti.abs(den) > 1e-300:
                bx = ex - mx
                by = ey - my
                tau = (bx * dy - by * dx) / den
                frac = (bx * vy - by * vx) / den
                if frac >= 1.0 - eps and tau >= -eps * le and tau <= le * (1.0 + eps):
                    tau = ti.min(ti.max(tau, 0.0), le)
                    out[2 * q] = ti.min(out[2 * q], tau)
                    out[2 * q + 1] = ti.max(out[2 * q + 1], tau)
    return out


@ti.kernel
def _propagate(seeds: SeedPack, mesh: MeshPack, state: StatePack, max_distance: ti.f64, tol: ti.f64, eps: ti.f64,
               exact: A):
    """The whole solve on one thread: seed, then process the heap until it is empty. Windows produced by
    one step wait in `pending` and are offered in one loop (one copy of the offer code in the kernel).
    exact (compile-time): the slot-limited default, or the exact mode's pool of windows with a list per
    half-edge."""
    for _one in range(1):
        # a new solve number (a half-edge's slots are emptied when its first window arrives, _offer: only sigma
        # marks a slot as used; the other columns, the samples, ids and versions are written before they are
        # read); in the exact mode empty the lists the last solve started (the pool is refilled from its start);
        # every vertex and the counters
        if ti.static(exact):
            for i in range(state.n_touched[0]):
                state.edge_head[state.touched[i]] = -1
            state.n_touched[0] = 0
        else:
            state.touched[state.touched.shape[0] - 1] = state.touched[state.touched.shape[0] - 1] + 1
        for v in range(state.dist.shape[0]):
            state.dist[v] = INF
            state.dist_id[v] = -1
        for q in range(COUNTERS):
            state.counters[q] = 0
        for i in range(seeds.n_vertex):
            _set_vertex(seeds.vertex[i], seeds.vertex_value[i], seeds.vertex_id[i], state.dist, state.dist_id,
                        state.heap_key, state.heap_item, state.heap_ver, state.counters, max_distance, tol)
        n_pending = seeds.n_window
        for i in range(seeds.n_window):
            state.pending_edge[i] = seeds.halfedge[i]
            state.pending_id[i] = seeds.window_id[i]
            for k in ti.static(range(WINDOW_WIDTH)):
                state.pending[i, k] = seeds.window[i, k]
        while n_pending > 0 or state.counters[0] > 0:
            if ti.static(exact):
                if state.counters[1] != 0 or state.counters[POOL_OVERFLOW] != 0:
                    break  # the caller runs again with more room
            if n_pending > 0:
                for i in range(n_pending):
                    _offer(state.pending_edge[i], i, state.pending, state.pending_id[i], state.win, state.win_id,
                           state.win_ver, state.samples, state.sampled, state.touched, state.n_touched, mesh.lay, mesh.elen, state.dist, mesh.corner_vertex,
                           state.heap_key, state.heap_item,
                           state.heap_ver, state.counters, max_distance, tol, eps, state.win_edge, state.win_next,
                           state.edge_head, exact)
                n_pending = 0
            else:
                key, item, version = _heap_pop(state.heap_key, state.heap_item, state.heap_ver, state.counters)
                if item < 0:  # a vertex: its edges, and a pseudo-source for the edges opposite it
                    v = -item - 1
                    if key > state.dist[v]:
                        state.counters[9] = state.counters[9] + 1  # the vertex was improved after this entry was pushed
                    if key <= state.dist[v]:
                        state.counters[3] = state.counters[3] + 1
                        for c in range(mesh.vc_start[v], mesh.vc_start[v + 1]):
                            k = mesh.vc_corner[c]
                            g = k // 3
                            i = k - 3 * g
                            k_next = 3 * g + (i + 1) % 3
                            k_prev = 3 * g + (i + 2) % 3
                            for q in range(2):
                                u = mesh.corner_vertex[k_next] if q == 0 else mesh.corner_vertex[k_prev]
                                _set_vertex(u, key + (mesh.elen[k] if q == 0 else mesh.elen[k_prev]), state.dist_id[v],
                                            state.dist, state.dist_id, state.heap_key, state.heap_item, state.heap_ver,
                                            state.counters, max_distance, tol)
                            across = mesh.twin[k_next]  # the opposite edge, seen from the face beyond
                            if seeds.emits[v] != 0 and across >= 0:
                                px = mesh.lay[k, 0]
                                py = mesh.lay[k, 1]
                                state.pending_edge[n_pending] = across
                                state.pending_id[n_pending] = state.dist_id[v]
                                state.pending[n_pending, 0] = key
                                for r in range(2):  # a point source: both ends of the segment
                                    state.pending[n_pending, 1 + 2 * r] = mesh.unfold[k_next, 0] * px \
                                        - mesh.unfold[k_next, 1] * py + mesh.unfold[k_next, 2]
                                    state.pending[n_pending, 2 + 2 * r] = mesh.unfold[k_next, 1] * px \
                                        + mesh.unfold[k_next, 0] * py + mesh.unfold[k_next, 3]
                                state.pending[n_pending, 5] = 0.0
                                state.pending[n_pending, 6] = mesh.elen[across]
                                state.pending[n_pending, 7] = 0.0
                                n_pending += 1
                elif version != state.win_ver[item]:
                    state.counters[10] = state.counters[10] + 1  # the slot was given to another window after this entry was pushed
                else:
                    s = item
                    h = state.win_edge[s] if ti.static(exact) else s // SLOTS
                    d0, d1 = _interval_end_values(h, state.win, s, mesh.lay, mesh.elen)
                    if state.win[s, 7] == 0.0 and _dominated_by_ends(h, state.win, s, d0, d1, state.dist, mesh.elen,
                                                                     mesh.corner_vertex, tol) != 0:
                        state.counters[6] = state.counters[6] + 1  # an end vertex of the edge now does at least as well
                    else:
                        state.counters[2] = state.counters[2] + 1
                        g = h // 3
                        j = h - 3 * g
                        sid = state.win_id[s]
                        c = 3 * g + (j + 2) % 3  # the face's third vertex
                        cx = mesh.lay[c, 0]
                        cy = mesh.lay[c, 1]
                        value_c, straight_c = _window_distance(h, state.win, s, cx, cy, d0, d1, mesh.lay, mesh.elen, eps)
                        for q in range(3):  # the face's vertices
                            k = 3 * g + (j + q) % 3
                            value = value_c
                            if q == 0:
                                if state.win[s, 5] == 0.0:  # the interval starts at A: d0 is its value there
                                    value = d0  # (the same expression at the same point A: the same bits)
                                else:
                                    value = _edge_value(h, state.win, s, 0.0, d0, d1, mesh.lay, mesh.elen, eps)
                            elif q == 1:
                                value = _edge_value(h, state.win, s, mesh.elen[h], d0, d1, mesh.lay, mesh.elen, eps)
                            _set_vertex(mesh.corner_vertex[k], value, sid, state.dist, state.dist_id, state.heap_key,
                                        state.heap_item, state.heap_ver, state.counters, max_distance, tol)
                        ax, ay, ux, uy, length = _edge_frame(h, mesh.lay, mesh.elen)
                        # the cone goes on only where some of the source lies beyond the edge (not on this face's side)
                        side = ti.min(ux * (state.win[s, 2] - ay) - uy * (state.win[s, 1] - ax),
                                      ux * (state.win[s, 4] - ay) - uy * (state.win[s, 3] - ax))
                        if side <= eps * length:
                            cones = _cones(h, state.win, s, cx, cy, value_c, straight_c, mesh.lay, mesh.elen, eps)
                            for q in range(1, 3):  # the cone on to the two other edges
                                e = 3 * g + (j + q) % 3
                                across = mesh.twin[e]
                                lo = cones[2 * q - 2]
                                hi = cones[2 * q - 1]
                                if across >= 0 and hi - lo > eps * mesh.elen[e]:
                                    le = mesh.elen[e]
                                    state.pending_edge[n_pending] = across
                                    state.pending_id[n_pending] = sid
                                    state.pending[n_pending, 0] = state.win[s, 0]
                                    for r in range(2):
                                        x = state.win[s, 1 + 2 * r]
                                        y = state.win[s, 2 + 2 * r]
                                        state.pending[n_pending, 1 + 2 * r] = mesh.unfold[e, 0] * x \
                                            - mesh.unfold[e, 1] * y + mesh.unfold[e, 2]
                                        state.pending[n_pending, 2 + 2 * r] = mesh.unfold[e, 1] * x \
                                            + mesh.unfold[e, 0] * y + mesh.unfold[e, 3]
                                    state.pending[n_pending, 5] = le - hi
                                    state.pending[n_pending, 6] = le - lo
                                    state.pending[n_pending, 7] = 0.0
                                    n_pending += 1

@ti.kernel
def _empty_slots(win: F64_2D):
    """Mark every window slot empty (once, for a new mesh; each solve then empties only the slots it filled)."""
    for s in range(win.shape[0]):
        win[s, 0] = INF


@ti.kernel
def _read_out(dist: F64_1D, dist_id: I32_1D, counters: I32_1D, out_dist: F64_1D, out_id: I32_1D,
              out_counters: I32_1D):
    """Copy a solve's distances (n,), source ids (n,) and counters into host arrays in one launch (three
    to_numpy calls cost three launches and three allocations)."""
    ti.loop_config(serialize=True)  # a plain copy: not worth waking the thread pool
    for v in range(out_dist.shape[0]):
        out_dist[v] = dist[v]
        out_id[v] = dist_id[v]
    for q in range(COUNTERS):
        out_counters[q] = counters[q]


def _device(values: np.ndarray, dtype) -> ti.Ndarray:
    values = np.ascontiguousarray(values)
    array = ti.ndarray(dtype, shape=values.shape)
    array.from_numpy(values)
    return array


class WindowMesh:
    """The intrinsic mesh on the compute device, kept between solves.

    layout (m, 3, 2): corner positions of every face in its own plane (v0 at the origin, v1 on +x,
    counter-clockwise); len_next (m, 3): length of edge v_i -> v_i+1; faces (m, 3) consistently
    oriented; n_vertices. Half-edge h = 3 f + i is edge v_i -> v_i+1 of face f. exact: MMP without the slot
    limit (a pool of windows, a list per half-edge, overlapping windows trimmed exactly) instead of SLOTS
    windows per half-edge; pool_capacity: the exact mode's first pool size (default 12 windows per face + 1024;
    doubled whenever a solve overflows it).
    """

    def __init__(self, layout: np.ndarray, len_next: np.ndarray, faces: np.ndarray, n_vertices: int,
                 pseudo_sources: np.ndarray | None = None, *, exact: bool = False, pool_capacity: int | None = None):
        ensure_init()
        m = len(faces)
        self.n = int(n_vertices)
        self.m = m
        self.exact = bool(exact)
        twin, unfold = half_edge_unfolding(faces, layout)
        corners = faces.ravel()
        order = np.argsort(corners, kind="stable")
        vc_start = np.concatenate([[0], np.cumsum(np.bincount(corners, minlength=self.n))])
        self.twin = twin
        self.unfold = unfold
        degree = np.diff(vc_start)
        self.max_degree = int(degree.max()) if self.n else 0
        # vertices that may start windows of their own (all, unless the caller names the saddle and
        # boundary vertices, where shortest paths can bend); seeded vertices do when no window is seeded
        self.pseudo_sources = (np.ones(self.n, dtype=np.int32) if pseudo_sources is None
                               else np.asarray(pseudo_sources, dtype=np.int32))
        self.mean_edge = float(np.mean(len_next)) if m else 1.0
        self.mesh_pack = MeshPack(lay=_device(layout.reshape(-1, 2), ti.f64), elen=_device(len_next.ravel(), ti.f64),
                                  twin=_device(twin.astype(np.int32), ti.i32), unfold=_device(unfold, ti.f64),
                                  corner_vertex=_device(corners.astype(np.int32), ti.i32),
                                  vc_start=_device(vc_start.astype(np.int32), ti.i32),
                                  vc_corner=_device(order.astype(np.int32), ti.i32))
        self.pool_capacity = 12 * m + 1024 if pool_capacity is None else int(pool_capacity)
        self._allocate_windows()
        self.dist = ti.ndarray(ti.f64, shape=max(self.n, 1))
        self.dist_id = ti.ndarray(ti.i32, shape=max(self.n, 1))
        self.counters = ti.ndarray(ti.i32, shape=COUNTERS)
        self.heap_capacity = 16 * 3 * m + 1024
        self._heap = None
        self._pending = None
        self._state = None  # the StatePack, rebuilt only when the heap or the pending rows are replaced
        self.last_windows = 0   # windows processed in the last solve (work measure)
        self.last_vertices = 0  # vertices processed
        self.last_counters = {}  # COUNTER_NAMES -> what the last solve did

    def _allocate_windows(self):
        """The window rows and their bookkeeping: SLOTS per half-edge, or in the exact mode a pool of
        pool_capacity windows with their list links; + one scratch row for the candidate being compared."""
        n_slots = (self.pool_capacity if self.exact else 3 * self.m * SLOTS) + 1
        n_samples = 1 if self.exact else n_slots
        self.win = ti.ndarray(ti.f64, shape=(n_slots, WINDOW_WIDTH))
        self.win_id = ti.ndarray(ti.i32, shape=n_slots)
        self.win_ver = ti.ndarray(ti.i32, shape=n_slots)
        self.samples = ti.ndarray(ti.f64, shape=(n_samples, SAMPLES))
        self.sampled = ti.ndarray(ti.i32, shape=n_samples)  # are a slot's samples computed?
        self.touched = _device(np.zeros(n_slots if self.exact else 3 * self.m + 1, dtype=np.int32), ti.i32)
        self.n_touched = ti.ndarray(ti.i32, shape=1)
        self.n_touched.from_numpy(np.zeros(1, dtype=np.int32))
        n_links = n_slots if self.exact else 1
        self.win_edge = ti.ndarray(ti.i32, shape=n_links)
        self.win_next = ti.ndarray(ti.i32, shape=n_links)
        self.edge_head = _device(np.full(3 * self.m if self.exact else 1, -1, dtype=np.int32), ti.i32)
        _empty_slots(self.win)
        self._state = None

    def _state_pack(self):
        """The solve's state as one argument pack, built again only when the heap has grown or the pending rows
        were replaced (building a pack costs about a millisecond)."""
        if self._heap is None or self._heap[0].shape[0] != self.heap_capacity:
            self._heap = (ti.ndarray(ti.f64, shape=self.heap_capacity), ti.ndarray(ti.i32, shape=self.heap_capacity),
                          ti.ndarray(ti.i32, shape=self.heap_capacity))
            self._state = None
        if self._state is None:
            heap_key, heap_item, heap_ver = self._heap
            pending, pending_edge, pending_id = self._pending
            self._state = StatePack(win=self.win, win_id=self.win_id, win_ver=self.win_ver, samples=self.samples,
                                    sampled=self.sampled, touched=self.touched, n_touched=self.n_touched,
                                    dist=self.dist, dist_id=self.dist_id, pending=pending, pending_edge=pending_edge,
                                    pending_id=pending_id, heap_key=heap_key, heap_item=heap_item, heap_ver=heap_ver,
                                    counters=self.counters, win_edge=self.win_edge, win_next=self.win_next,
                                    edge_head=self.edge_head)
        return self._state

    def solve(self, vertex_seeds, window_seeds, max_distance: float = INF, on_source=None):
        """Distances (n,) and source ids (n,) (-1 where unreached) from the seeds.

        vertex_seeds: (vertex (a,) int, value (a,) float, source id (a,) int): initial vertex values;
        window_seeds: (half-edge (b,) int, window (b, 7) float: sigma, source segment ends (s0x, s0y, s1x,
        s1y; equal for a point) in the layout of the half-edge's face, interval t0, t1 along the edge,
        source id (b,) int). Either may be empty. on_source: vertices (c,) that lie on a seeded source;
        they start no windows of their own (the source's windows already leave from there).
        """
        v_index, v_value, v_id = (np.ascontiguousarray(a) for a in vertex_seeds)
        w_edge, w_value, w_id = (np.ascontiguousarray(a) for a in window_seeds)
        w_value = np.column_stack([np.asarray(w_value, dtype=np.float64).reshape(-1, WINDOW_WIDTH - 1),
                                   np.ones(len(w_edge))])  # seeded
        tol = 1e-9 * self.mean_edge
        emits = self.pseudo_sources.copy()
        if not len(w_edge):  # vertex sources: the seeds start the windows
            emits[v_index.astype(np.int64)] = 1
        if on_source is not None:
            emits[np.asarray(on_source, dtype=np.int64)] = 0
        seeds = SeedPack(n_vertex=len(v_index), vertex=_pad(v_index, np.int32), vertex_value=_pad(v_value, np.float64),
                         vertex_id=_pad(v_id, np.int32), n_window=len(w_edge), halfedge=_pad(w_edge, np.int32),
                         window=_pad(w_value.reshape(-1, WINDOW_WIDTH), np.float64, 2), window_id=_pad(w_id, np.int32),
                         emits=emits)
        n_pending = max(self.max_degree, 2, len(w_edge))
        if self._pending is None or self._pending[1].shape[0] < n_pending:
            self._pending = (ti.ndarray(ti.f64, shape=(n_pending, WINDOW_WIDTH)), ti.ndarray(ti.i32, shape=n_pending),
                             ti.ndarray(ti.i32, shape=n_pending))
            self._state = None
        dist = np.empty(max(self.n, 1))
        dist_id = np.empty(max(self.n, 1), dtype=np.int32)
        counters = np.empty(COUNTERS, dtype=np.int32)
        while True:
            _propagate(seeds, self.mesh_pack, self._state_pack(), float(max_distance), tol, 1e-9, self.exact)
            _read_out(self.dist, self.dist_id, self.counters, dist, dist_id, counters)
            if counters[1] == 0 and counters[POOL_OVERFLOW] == 0:
                break
            if counters[1] != 0:
                self.heap_capacity *= 2  # rare: a heap overflow restarts the solve with twice the room
            if counters[POOL_OVERFLOW] != 0:  # the same for the exact mode's window pool
                self.pool_capacity *= 2
                self._allocate_windows()
        self.last_windows = int(counters[2])
        self.last_vertices = int(counters[3])
        self.last_counters = {name: int(value) for name, value in zip(COUNTER_NAMES, counters)}
        return dist[: self.n], dist_id[: self.n]


def _pad(values: np.ndarray, dtype, ndim: int = 1) -> np.ndarray:
    """A contiguous array of dtype with at least one row (Taichi rejects empty ndarrays)."""
    values = np.asarray(values, dtype=dtype)
    if len(values) == 0:
        values = np.zeros((1,) + ((WINDOW_WIDTH,) if ndim == 2 else ()), dtype=dtype)
    return np.ascontiguousarray(values)


def half_edge_unfolding(faces: np.ndarray, layout: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Twin half-edges and the unfolding across each edge.

    faces (m, 3) consistently oriented, layout (m, 3, 2). Returns twin (3m,) int (the half-edge of the
    same edge in the face beyond, -1 on the boundary) and unfold (3m, 4) float (cos, sin, tx, ty): the
    rigid motion taking face f's layout to the layout of the face beyond edge i, so that the edge's
    ends land on their own positions there.
    """
    m = len(faces)
    n = int(faces.max()) + 1 if m else 0
    tail = faces.ravel().astype(np.int64)
    head = np.roll(faces, -1, axis=1).ravel().astype(np.int64)
    key = tail * n + head
    order = np.argsort(key)
    sorted_key = key[order]
    query = head * n + tail
    pos = np.minimum(np.searchsorted(sorted_key, query), len(sorted_key) - 1)
    twin = np.where(sorted_key[pos] == query, order[pos], -1)
    flat = layout.reshape(-1, 2)
    nxt = (np.arange(3 * m) // 3) * 3 + (np.arange(3 * m) % 3 + 1) % 3
    unfold = np.zeros((3 * m, 4))
    unfold[:, 0] = 1.0
    h = np.flatnonzero(twin >= 0)
    o = twin[h]
    o_next = (o // 3) * 3 + (o % 3 + 1) % 3
    p0, p1 = flat[h], flat[nxt[h]]        # edge tail -> head in this face
    q0, q1 = flat[o_next], flat[o]        # the same points in the face beyond
    angle = np.arctan2(*(q1 - q0).T[::-1]) - np.arctan2(*(p1 - p0).T[::-1])
    c, s = np.cos(angle), np.sin(angle)
    unfold[h, 0] = c
    unfold[h, 1] = s
    unfold[h, 2] = q0[:, 0] - (c * p0[:, 0] - s * p0[:, 1])
    unfold[h, 3] = q0[:, 1] - (s * p0[:, 0] + c * p0[:, 1])
    return twin, unfold
