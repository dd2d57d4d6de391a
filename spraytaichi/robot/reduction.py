"""Search-space reduction for the base position by reachability (thesis Sec. 5.5.1).

All in the workpiece frame P (m), on a regular grid of candidate robot base origins. A node is kept
when every selected tool point is within the robot's maximum extension R of it, measured as
- `distance ball`: straight distance to one tool point near the centre of the path;
- `ball intersection`: straight distance to each of k tool points spread evenly over the path;
- `obstacle-aware`: the length of the shortest path around the workpiece (the arm is itself such a
  path from base to tool, though seldom the shortest), from the grid solve of compute.grid_eikonal.

R bounds |base origin -> TCP| by the triangle inequality over the arm's links: base -> shoulder
(0.175, 0.495), upper arm 0.900, forearm to wrist centre |(0.960, 0.175)|, wrist centre -> flange
0.135 (DESIGN.md's joint table), plus |flange -> TCP| of the tool.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..surface.mesh import Surface

SHOULDER = math.hypot(0.175, 0.495)
UPPER_ARM = 0.900
FOREARM = math.hypot(0.960, 0.175)
WRIST_TO_FLANGE = 0.135


def max_reach(tool: np.ndarray | None = None) -> float:
    """Upper bound (m) of the distance from the robot base origin to the TCP for a tool (4, 4) m."""
    offset = 0.0 if tool is None else float(np.linalg.norm(np.asarray(tool, float)[:3, 3]))
    return SHOULDER + UPPER_ARM + FOREARM + WRIST_TO_FLANGE + offset


@dataclass(frozen=True)
class SearchGrid:
    """Regular grid of candidate base origins: origin (3,) m + spacing m * (i, j, k), shape (nx, ny, nz)."""

    origin: np.ndarray
    spacing: float
    shape: tuple

    def nodes(self) -> np.ndarray:
        """(nx, ny, nz, 3) node coordinates."""
        axes = [self.origin[a] + self.spacing * np.arange(self.shape[a]) for a in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def grid_around(points: np.ndarray, margin: float, shape: tuple = (36, 36, 30)) -> SearchGrid:
    """The grid of `shape` nodes with one spacing on all axes that covers the box of points (k, 3)
    grown by margin on every side, centred on it (the thesis's 36 x 36 x 30)."""
    lo = np.min(points, axis=0) - margin
    hi = np.max(points, axis=0) + margin
    shape = tuple(int(n) for n in shape)
    if len(shape) != 3 or min(shape) < 2:
        raise ValueError(f"grid shape must be three counts >= 2, got {shape}")
    spacing = float(np.max((hi - lo) / (np.array(shape) - 1)))
    centre = 0.5 * (lo + hi)
    origin = centre - 0.5 * spacing * (np.array(shape) - 1)
    return SearchGrid(origin, spacing, shape)


def spread_indices(n: int, k: int) -> np.ndarray:
    """k indices (or all n, if fewer) spread evenly over range(n)."""
    return np.unique(np.round(np.linspace(0, n - 1, min(k, n))).astype(int))


def ball_mask(nodes: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Nodes (..., 3) within radius of centre (3,): (...) bool."""
    return np.linalg.norm(nodes - centre, axis=-1) <= radius


def farthest_distance(nodes: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Largest straight distance (...) from each node (..., 3) to the centres (k, 3)."""
    flat = nodes.reshape(-1, 3)
    farthest = np.zeros(len(flat))
    for c in centres:
        np.maximum(farthest, np.linalg.norm(flat - c, axis=1), out=farthest)
    return farthest.reshape(nodes.shape[:-1])


def ball_intersection_mask(nodes: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Nodes (..., 3) within radius of every centre (k, 3): (...) bool."""
    return farthest_distance(nodes, centres) <= radius


def obstacle_aware_mask(grid: SearchGrid, centres: np.ndarray, radius: float,
                        workpiece: Surface) -> tuple[np.ndarray, np.ndarray]:
    """Nodes whose longest obstacle-aware distance to the centres (k, 3) m is at most radius; the
    workpiece (a Surface, mm) is the obstacle, through its cached BVH.

    Returns (mask (nx, ny, nz) bool, that longest distance (nx, ny, nz) m)."""
    from ..compute.grid_eikonal import grid_distances

    distances = grid_distances(grid.origin, grid.spacing, grid.shape, centres, bvh=workpiece.bvh, to_mesh=1000.0)
    farthest = distances.max(axis=0)
    return farthest <= radius, farthest


@dataclass
class Reduction:
    """Feasible base-origin grid nodes by each heuristic; `mask` is the one used (method)."""

    grid: SearchGrid
    radius: float
    method: str
    masks: dict
    timings_s: dict = field(default_factory=dict)
    farthest: np.ndarray | None = None

    def closest_node(self) -> tuple[np.ndarray, float]:
        """The base origin (3,) m whose farthest tool point (by the chosen heuristic) is nearest, and that
        distance (m): the best candidate when no node is feasible."""
        i = np.unravel_index(int(np.argmin(self.farthest)), self.farthest.shape)
        return self.grid.nodes()[i], float(self.farthest[i])

    @property
    def mask(self) -> np.ndarray:
        return self.masks[self.method]

    def positions(self) -> np.ndarray:
        """Feasible base origins (p, 3) m of the chosen heuristic."""
        return self.grid.nodes()[self.mask]

    def counts(self) -> dict:
        return {name: int(m.sum()) for name, m in self.masks.items()}


REDUCTION_METHODS = ("distance_ball", "ball_intersection", "obstacle_aware")


def reduce_search_space(tool_positions: np.ndarray, workpiece: Surface, radius: float, *, shape: tuple = (36, 36, 30), n_centres: int = 100,
                        method: str = "obstacle_aware") -> Reduction:
    """All three heuristics on the grid around the tool positions (n, 3) m grown by radius; workpiece:
    the Surface (mm) in the same frame.

    The distance ball sits at the tool point nearest the centroid of all tool points; the ball
    intersection and the obstacle-aware distances use n_centres tool points spread over the path.
    """
    if method not in REDUCTION_METHODS:
        raise ValueError(f"unknown reduction method {method!r}; allowed: {', '.join(REDUCTION_METHODS)}")
    tool_positions = np.asarray(tool_positions, float)
    grid = grid_around(tool_positions, radius, shape)
    nodes = grid.nodes()
    timings = {}
    start = time.perf_counter()
    central = tool_positions[np.argmin(np.linalg.norm(tool_positions - tool_positions.mean(axis=0), axis=1))]
    masks = {"distance_ball": ball_mask(nodes, central, radius)}
    centres = tool_positions[spread_indices(len(tool_positions), n_centres)]
    farthest = farthest_distance(nodes, centres)
    masks["ball_intersection"] = farthest <= radius
    timings["balls"] = time.perf_counter() - start
    if method == "distance_ball":
        farthest = np.linalg.norm(nodes - central, axis=-1)
    if method == "obstacle_aware":
        start = time.perf_counter()
        masks["obstacle_aware"], farthest = obstacle_aware_mask(grid, centres, radius, workpiece)
        timings["obstacle_aware"] = time.perf_counter() - start
    return Reduction(grid, radius, method, masks, timings, farthest)
