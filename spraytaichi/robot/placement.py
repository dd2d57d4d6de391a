"""Workpiece placement in the robot cell: the 5-D placement, the pose it gives, and its evaluation.

A placement is x = (o_x, o_y, o_z, a, b): the robot base origin o (m) in the workpiece frame P, and the
base z-axis u = R(a, b) e_z with R(a, b) = exp([a, b, 0]^) the rotation about the horizontal axis
(a, b, 0)/|(a, b)| by the angle |(a, b)| (rad). The rotation of the base about its own z-axis is left
out because joint 1 covers it (thesis Sec. 5.5). This chart is smooth at the upright base (a = b = 0),
where a latitude-longitude chart would have its pole, and |(a, b)| is exactly the tilt of u from the
workpiece's e_z, which makes the hemisphere constraint a clip of |(a, b)|.

The workpiece pose in the robot base frame M is  M_T_P = (P_T_M)^-1,  P_T_M = [R(a, b), o; 0, 1], and a
tool pose P_T_T becomes the TCP pose M_T_T = M_T_P P_T_T.

Evaluating a placement (Sec. 5.5): project it onto the placement constraints, then a pre-filter for a
whole batch of placements in one vectorised call (`precheck`: IK and joint limits at the first 32
tool poses of the van der Corput order, and the sphere test of every IK solution there), which
rejects only placements the full evaluation rejects too. A survivor gets IK at every pose, its
continuous in-limit tracks (`joint_path.continuous_tracks`), and, tracks in the order of a lower
bound of their fitness, the collision test and the Jacobian terms (Taichi kernels of
`compute.arm_kernels`): the fitness is the lowest over the collision-free tracks (the thesis's inner
problem).
A batch of placements runs in parallel over worker processes, each holding its own robot, pybullet
world and Taichi runtime (`evaluation_worker`).
"""

from __future__ import annotations

import math
import os
import pickle
import queue
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .joint_path import van_der_corput_order
from .objectives import (
    ObjectiveWeights,
    SubObjectives,
    jacobian_measures,
    lift_above_base_plane,
    limit_and_acceleration,
    placement_constraints_violated,
    rotate_axis_into_cone,
    time_weights,
    with_jacobian_terms,
)

# Fitness of an infeasible placement: above any feasible fitness; 1e3 plus up to 1e3 more for the share
# of pre-checked tool poses no IK branch reaches, so that "closer" infeasible placements rank first.
INFEASIBLE_FITNESS = 1e3
UP = np.array([0.0, 0.0, 1.0])


def rotation_from_tilt(a: float, b: float) -> np.ndarray:
    """R(a, b) = exp([a, b, 0]^) (3, 3) by Rodrigues' formula."""
    angle = math.hypot(a, b)
    if angle < 1e-15:
        return np.eye(3)
    k = np.array([a, b, 0.0]) / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def axis_from_tilt(a: float, b: float) -> np.ndarray:
    """Base z-axis u = R(a, b) e_z (3,)."""
    return rotation_from_tilt(a, b)[:, 2]


def tilt_from_axis(axis: np.ndarray) -> np.ndarray:
    """(a, b) of the unit axis u (inverse of axis_from_tilt for tilts below pi)."""
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    angle = math.acos(max(-1.0, min(1.0, u[2])))
    s = math.hypot(u[0], u[1])
    if s < 1e-15:
        return np.zeros(2) if u[2] > 0 else np.array([math.pi, 0.0])
    # u = (sin(angle) k_y, -sin(angle) k_x, cos(angle)) for k = (k_x, k_y, 0)
    return angle * np.array([-u[1], u[0]]) / s


def base_pose_in_workpiece(x: np.ndarray) -> np.ndarray:
    """P_T_M (4, 4): the robot base frame in the workpiece frame for the placement x (5,)."""
    x = np.asarray(x, float)
    T = np.eye(4)
    T[:3, :3] = rotation_from_tilt(x[3], x[4])
    T[:3, 3] = x[:3]
    return T


def workpiece_pose(x: np.ndarray) -> np.ndarray:
    """M_T_P (4, 4): the workpiece frame in the robot base frame (m) for the placement x (5,)."""
    T = base_pose_in_workpiece(x)
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inv


def placement_from_axis(origin: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Placement x (5,) from a base origin (3,) m and base z-axis (3,) in the workpiece frame."""
    return np.r_[np.asarray(origin, float), tilt_from_axis(axis)]


def tcp_poses_in_base(x: np.ndarray, tool_poses: np.ndarray) -> np.ndarray:
    """TCP poses M_T_T (n, 4, 4) m for tool poses P_T_T (n, 4, 4) m and the placement x (5,)."""
    return workpiece_pose(x) @ tool_poses


def self_free_elbow_range(vertices_mm: np.ndarray, faces: np.ndarray, tool, step_deg: float = 0.25) -> tuple:
    """The interval of q3 (rad) in which the forearm does not hit the upper arm (pybullet, exact solids).

    The upper arm (link 2) and the forearm cylinder (link 4, turning about its own axis) meet only by
    folding the elbow, so their clearance depends on q3 alone; it is swept once at the other joints'
    zero with the workpiece moved far away. The other self-collision pairs are left to the final check."""
    from .kinematics import irb4600
    from .world import RobotWorld

    robot = irb4600(tool=tool)
    far = np.eye(4)
    far[:3, 3] = 1000.0
    q3 = np.arange(robot.lower[2], robot.upper[2] + 1e-12, math.radians(step_deg))
    with RobotWorld(robot, vertices_mm, faces, far) as world:
        free = np.array([world.distances(np.array([0.0, 0.0, a, 0.0, 0.0, 0.0]), 0.05)["self"] > 0.0 for a in q3])
    zero = int(np.argmin(np.abs(q3)))
    if not free[zero]:
        return (0.0, 0.0)
    low = zero
    while low > 0 and free[low - 1]:
        low -= 1
    high = zero
    while high < len(q3) - 1 and free[high + 1]:
        high += 1
    return (float(q3[low]), float(q3[high]))


LINK_FRAME = {"base_link": -1, "link_1": 0, "link_2": 1, "link_3": 2, "link_4": 3, "link_5": 4, "link_6": 5, "gun": 5}


def arm_spheres(robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spheres covering the arm's collision solids (robot.urdf): (link frame index (s,), -1 = base;
    centres (s, 3) m in that link frame; radii (s,) m). A box is covered by spheres along its longest
    axis with the radius of its cross-section's half diagonal, a cylinder by spheres of its radius along
    its axis, spaced at most one radius apart (so the union contains the solid)."""
    from .urdf import collision_solids

    links, centres, radii = [], [], []
    for solid in collision_solids(robot):
        if solid.shape == "box":
            size = np.asarray(solid.size, float)
            axis = int(np.argmax(size))
            length = size[axis]
            radius = 0.5 * float(np.linalg.norm(np.delete(size, axis)))
            direction = solid.pose[:3, axis]
        else:
            length, radius, direction = solid.length, solid.radius, solid.pose[:3, 2]
        count = max(1, int(math.ceil(length / radius)) + 1)
        for s in np.linspace(-0.5 * length, 0.5 * length, count):
            links.append(LINK_FRAME[solid.link])
            centres.append(solid.pose[:3, 3] + s * direction)
            radii.append(radius)
    return np.array(links), np.array(centres), np.array(radii)


@dataclass
class SphereClearance:
    """Fast collision test inside the optimisation loop (DESIGN.md: arm as spheres against a precomputed
    distance grid of the workpiece, after the thesis's Sec. 5.11 suggestion).

    grid_origin (3,) m, spacing m, distance (nx, ny, nz) m: unsigned distance from the grid nodes to the
    workpiece surface (nearest of dense surface samples), in the workpiece frame; nearest-node lookup,
    points outside the grid are clear. A sphere collides when the looked-up distance is below its radius
    + margin + the grid's own error (half a cell diagonal + the sample spacing, added to the margin at
    build time). The floor z = 0 of the base frame is tested exactly, the elbow fold (forearm against
    upper arm) by the q3 interval of `self_free_elbow_range`; other self-collisions are left to the exact
    pybullet confirmation of the final placement."""

    grid_origin: np.ndarray
    spacing: float
    distance: np.ndarray
    links: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    margin: float
    q3_range: tuple = (-math.inf, math.inf)

    @classmethod
    def build(cls, vertices_mm: np.ndarray, faces: np.ndarray, tool: np.ndarray | None, margin: float,
              spacing: float = 0.03, extent: float = 0.5, sample: float = 0.005) -> SphereClearance:
        import trimesh
        from scipy.spatial import cKDTree

        from .kinematics import load_tool

        robot_like = type("ToolOnly", (), {"tool": load_tool(tool)})()
        links, centres, radii = arm_spheres(robot_like)
        mesh = trimesh.Trimesh(np.asarray(vertices_mm, float) * 1e-3, np.asarray(faces), process=False)
        # keep the grid under ~2 million nodes and the samples under 300,000 on very large parts
        volume = np.prod(mesh.bounds[1] - mesh.bounds[0] + 2 * extent)
        spacing = max(spacing, float((volume / 2e6) ** (1.0 / 3.0)))
        sample = max(sample, math.sqrt(mesh.area / 3e5))
        count = int(max(1000, mesh.area / sample ** 2))
        points, _ = trimesh.sample.sample_surface_even(mesh, count, radius=0.5 * sample, seed=0)
        points = np.concatenate([points, mesh.vertices])
        lo = mesh.bounds[0] - extent
        shape = tuple(int(n) for n in np.ceil((mesh.bounds[1] + extent - lo) / spacing) + 1)
        axes = [lo[a] + spacing * np.arange(shape[a]) for a in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        distance = cKDTree(points).query(nodes, workers=-1)[0].reshape(shape).astype(np.float32)
        grid_error = 0.5 * math.sqrt(3.0) * spacing + sample
        return cls(lo, spacing, distance, links, centres, radii, margin + grid_error,
                   self_free_elbow_range(vertices_mm, faces, tool))

    def __post_init__(self):
        # the grid padded by one node of +inf on every side: an index clipped into [-1, n] then reads inf
        # outside the grid, which is what `lookup` answers there, without a mask
        self._padded = np.pad(np.asarray(self.distance, np.float64), 1, constant_values=np.inf)
        self._strides = np.array(self._padded.strides) // self._padded.itemsize
        self._upper = np.array(self.distance.shape)
        self._groups = [(int(link), self.centres[self.links == link], self.radii[self.links == link])
                        for link in np.unique(self.links)]
        # bounding spheres of the moving links' spheres, for sphere_collisions' culling
        self._moving = [link for link, _, _ in self._groups if link >= 0]
        middles, bounds, largest = [], [], []
        for link, c, r in self._groups:
            if link >= 0:
                middles.append(0.5 * (c.min(axis=0) + c.max(axis=0)))
                bounds.append(float(np.linalg.norm(c - middles[-1], axis=1).max()))
                largest.append(float(r.max()))
        self._middles, self._bounds, largest = np.array(middles), np.array(bounds), np.array(largest)
        # no sphere of a link collides with the workpiece where the value at its bounding centre is at
        # least this (the 1e-6 m covers the float32 rounding of the stored distances) ...
        self._culls = self._bounds + math.sqrt(3.0) * self.spacing + largest + self.margin + 1e-6
        # ... nor with the floor where the centre is this high (links 0 and 1 are not tested against it)
        self._floor_clear = np.where(np.array(self._moving) >= 1, self._bounds + largest + 1e-9, -np.inf)
        self._kernel_arrays = self._arrays_for_kernel()

    def _arrays_for_kernel(self) -> dict:
        """The grid and spheres in the layout of `compute.arm_kernels.arm_sphere_collisions`: spheres
        sorted by group (0 = base, 1 + l = link l) with the group starts, and per group the bounding
        centre, bounding radius, cull value and floor clearance of `sphere_collisions`."""
        first, centres, radii = [0], [], []
        bounds = np.zeros((7, 6))
        for group, link in enumerate(range(-1, 6)):
            mask = self.links == link
            centres.append(self.centres[mask])
            radii.append(self.radii[mask])
            first.append(first[-1] + int(mask.sum()))
            if link >= 0 and link in self._moving:
                k = self._moving.index(link)
                bounds[group] = [*self._middles[k], self._bounds[k], self._culls[k], self._floor_clear[k]]
        grid = np.r_[self.grid_origin, self.spacing, self._upper]
        return {"padded_distance": self._padded, "grid": grid, "first": np.array(first), "centres": np.concatenate(centres),
                "radii": np.concatenate(radii), "link_bounds": bounds, "margin": self.margin}

    def lookup(self, points: np.ndarray) -> np.ndarray:
        """Distance (...) m at the grid node nearest to each point (..., 3) m in the workpiece frame (inf outside
        the grid). The distance is 1-Lipschitz, so the true value is at least this minus half a cell
        diagonal, which the margin holds."""
        i = np.rint((points - self.grid_origin) / self.spacing)
        i = np.clip(i, -1, self._upper).astype(np.int64) + 1
        return self._padded.ravel()[i @ self._strides]

    def first_hit(self, robot, q: np.ndarray, base_in_workpiece: np.ndarray, order: np.ndarray | None = None,
                  first_chunk: int = 64) -> int:
        """A pose index of the joint path q (n, 6) where the arm collides (elbow fold, floor, or a sphere
        touching the workpiece), -1 when none does; base_in_workpiece (4, 4) is P_T_M. The poses are
        tested in `order` (default: path order), the first `first_chunk` of them alone first, so a
        colliding path is usually rejected early."""
        order = np.arange(len(q)) if order is None else np.asarray(order)
        if first_chunk and len(q) > 4 * first_chunk:  # a colliding path often shows it early
            chunk = order[:first_chunk]
            hit = np.flatnonzero(self.collisions(robot, q[chunk], base_in_workpiece))
            if len(hit):
                return int(chunk[hit[0]])
        hits = self.collisions(robot, q, base_in_workpiece)[order]
        return int(order[np.argmax(hits)]) if hits.any() else -1

    def collisions(self, robot, q: np.ndarray, base_in_workpiece: np.ndarray) -> np.ndarray:
        """Per configuration q (m, 6) whether the arm collides (elbow fold, floor, workpiece spheres), (m,)
        bool; base_in_workpiece (4, 4) or (m, 4, 4). Invariant to whole turns of joints 4 and 6. The
        sphere test is the Taichi kernel `arm_sphere_collisions` (equal to `reference_collisions`)."""
        from ..compute.arm_kernels import arm_sphere_collisions

        q = np.asarray(q, float)
        B = np.asarray(base_in_workpiece, float)
        rows = np.zeros(len(q), np.int32) if B.ndim == 2 else np.arange(len(q), dtype=np.int32)
        folded = (q[:, 2] < self.q3_range[0]) | (q[:, 2] > self.q3_range[1])
        return folded | arm_sphere_collisions(q, robot.joint_origins, B.reshape(-1, 4, 4), rows, **self._kernel_arrays)

    def reference_collisions(self, robot, q: np.ndarray, base_in_workpiece: np.ndarray) -> np.ndarray:
        """`collisions` in numpy (joint frames, then `sphere_collisions`): the reference of the kernel."""
        R, o = robot.frame_rotations_origins(q)
        folded = (q[:, 2] < self.q3_range[0]) | (q[:, 2] > self.q3_range[1])
        return folded | self.sphere_collisions(R, o, base_in_workpiece)

    def sphere_collisions(self, R: np.ndarray, o: np.ndarray, base_in_workpiece: np.ndarray) -> np.ndarray:
        """(m,) bool: a sphere below the floor z = 0 of the base frame (links 2..6 and the gun; the base and
        link 1 stand on it) or closer to the workpiece than its radius + margin, for joint frames R
        (m, 6, 3, 3), o (m, 6, 3) and base_in_workpiece P_T_M (4, 4) or (m, 4, 4).

        The spheres of a link are first bounded together, for all poses at once: the grid values are
        distances to a point set, so they change by at most the distance between two nodes, and a node
        is at most half a cell diagonal from the point it is looked up for. Where the value at the
        link's bounding centre is at least (its bounding radius + sqrt(3) cells + the largest sphere
        radius + margin), and the centre is at least (bounding radius + largest radius) above the floor,
        no sphere of the link can collide; only the other (pose, link) pairs look up every sphere. This
        skips work, never a collision: the answer is the same as testing every sphere."""
        m = len(R)
        B = np.asarray(base_in_workpiece, float)
        B = B[None] if B.ndim == 2 else B  # (1 or m, 4, 4): broadcast in element-wise products only
        collides = np.zeros(m, bool)
        # bounding centres of the moving links, all poses at once: (m, L, 3) in the base frame
        middle = np.einsum("mlij,lj->mli", R[:, self._moving], self._middles) + o[:, self._moving]
        undecided = ~self._link_clear(self._to_workpiece(B, np.swapaxes(middle, 1, 2)), self._culls, self._bounds)
        undecided |= middle[:, :, 2] < self._floor_clear
        for link, c, r in self._groups:
            if link < 0:  # the base link does not move: one row per placement
                rows = np.arange(m) if len(B) > 1 else slice(None)
                base = c.T[None]
            else:
                rows = np.flatnonzero(undecided[:, self._moving.index(link)])
                if len(rows) == 0:
                    continue
                Rl = R[rows, link].reshape(3 * len(rows), 3)
                base = (Rl @ c.T).reshape(len(rows), 3, -1) + o[rows, link, :, None]  # (k, 3, s) in the base frame
                if link >= 1:
                    collides[rows] |= np.any(base[:, 2, :] < r, axis=1)
            Bl = B if len(B) == 1 else B[rows]
            d = self.lookup_axes(self._to_workpiece(Bl, base))
            collides[rows] |= np.any(d < r + self.margin, axis=1)
        return collides

    def _link_clear(self, middle: list, cull: np.ndarray, bound: np.ndarray) -> np.ndarray:
        """(k, L) bool: certainly no sphere of a link comes closer to the workpiece than radius + margin, from
        its bounding centres (coordinates [x, y, z], (k, L) each, workpiece frame): inside the grid by the
        value there (see sphere_collisions); outside it when the centre is more than bound + one cell
        from the grid box, so that every sphere centre lies outside too, where the lookup reads inf."""
        value = self.lookup_axes(middle)
        lo = self.grid_origin - 0.5 * self.spacing
        hi = self.grid_origin + (self._upper - 0.5) * self.spacing
        gap = [np.maximum(np.maximum(lo[a] - middle[a], middle[a] - hi[a]), 0.0) for a in range(3)]
        outside = np.sqrt(gap[0] ** 2 + gap[1] ** 2 + gap[2] ** 2)
        return np.where(np.isinf(value), outside > bound + self.spacing, value >= cull)

    @staticmethod
    def _to_workpiece(B: np.ndarray, base: np.ndarray) -> list:
        """Workpiece-frame coordinates [x, y, z] (k, s) each of base-frame points (k, 3, s) under P_T_M B
        (1 or k, 4, 4) (element-wise products, so a single B broadcasts without a stacked product)."""
        return [B[:, a, 0, None] * base[:, 0] + B[:, a, 1, None] * base[:, 1] + B[:, a, 2, None] * base[:, 2]
                + B[:, a, 3, None] for a in range(3)]

    def lookup_axes(self, coordinates: list) -> np.ndarray:
        """`lookup` for points given as their three coordinate arrays (...) -> distances (...)."""
        flat = 0
        for a in range(3):
            i = np.rint((coordinates[a] - self.grid_origin[a]) / self.spacing)
            flat = flat + (np.clip(i, -1, self._upper[a]).astype(np.int64) + 1) * self._strides[a]
        return self._padded.ravel()[flat]


@dataclass
class PlacementProblem:
    """Everything one placement evaluation needs, as plain (picklable) data.

    tool_poses (n, 4, 4) m: the tool path P_T_T in the workpiece frame; times (n,) s its time stamps;
    workpiece_vertices_mm (V, 3), workpiece_faces (F, 3): the workpiece mesh in P (mm, for pybullet);
    tool (4, 4) m: flange -> TCP of the gun (None: the robot module's default);
    min_height m and max_tilt rad: the placement constraints; collisions: check them with pybullet;
    precheck_poses: how many tool poses (van der Corput order) the vectorised reachability pre-check tests;
    clearance_margin m: inside the optimisation loop collisions are tested at every tool pose with the
    arm as spheres against a distance grid of the workpiece (`SphereClearance`), each sphere grown by
    this margin; the final placement is confirmed with pybullet's exact queries.
    """

    tool_poses: np.ndarray
    times: np.ndarray
    workpiece_vertices_mm: np.ndarray
    workpiece_faces: np.ndarray
    tool: np.ndarray | None = None
    weights: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    min_height: float = 0.0
    max_tilt: float = math.pi / 2
    collisions: bool = True
    precheck_poses: int = 32
    clearance_margin: float = 0.01

    def __post_init__(self):
        poses = np.asarray(self.tool_poses, float)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) < 2:
            raise ValueError(f"tool_poses must have shape (n >= 2, 4, 4), got {poses.shape}")
        if len(self.times) != len(poses):
            raise ValueError(f"times has {len(self.times)} entries for {len(poses)} tool poses")
        self.tool_poses = poses
        self.times = np.asarray(self.times, float)
        # points that must stay above the base plane: the workpiece vertices (m)
        self.constraint_points = np.asarray(self.workpiece_vertices_mm, float) * 1e-3
        self.precheck_order = van_der_corput_order(len(poses))
        self.precheck_index = self.precheck_order[: self.precheck_poses]
        self.clearance = SphereClearance.build(self.workpiece_vertices_mm, self.workpiece_faces, self.tool,
                                               self.clearance_margin) if self.collisions else None

    def project(self, x: np.ndarray) -> np.ndarray:
        """x (5,) projected onto the two placement constraints (Sec. 5.5): tilt first, then height."""
        x = np.asarray(x, float)
        axis = rotate_axis_into_cone(axis_from_tilt(x[3], x[4]), UP, self.max_tilt)
        origin = lift_above_base_plane(x[:3], axis, self.constraint_points, self.min_height)
        return placement_from_axis(origin, axis)

    def violated(self, x: np.ndarray) -> list[str]:
        """Placement constraints that x (5,) violates (no projection)."""
        x = np.asarray(x, float)
        return placement_constraints_violated(x[:3], axis_from_tilt(x[3], x[4]), self.constraint_points, UP,
                                              self.min_height, self.max_tilt)


@dataclass
class Evaluation:
    """Result of one placement: x as asked, x_used after projection, feasibility and fitness."""

    x: np.ndarray
    x_used: np.ndarray
    feasible: bool
    fitness: float
    sub: SubObjectives | None = None
    reason: str = ""
    reach_fraction: float = 1.0
    q: np.ndarray | None = None


def reachable_fractions(robot, problem: PlacementProblem, X: np.ndarray) -> np.ndarray:
    """For placements X (k, 5) (already projected), the share (k,) of the pre-check tool poses that at
    least one IK branch reaches within the joint limits, from one vectorised IK call."""
    return precheck(robot, problem, X)[0]


def precheck(robot, problem: PlacementProblem, X: np.ndarray, flange_path: np.ndarray | None = None) -> tuple:
    """The cheap pre-filter of a batch of placements X (k, 5) (already projected), vectorised over the batch.

    IK at the `precheck_poses` tool poses in van der Corput order: reach (k,) is the share of them that
    some branch reaches inside the limits. Where every one is reached and collisions are checked, the
    sphere model tests every IK solution at those poses; blocked (k,) is True where at some pre-check
    pose every solution collides. Both only reject what the full evaluation rejects too: a joint path
    takes one of these solutions at each pose (joints 4 and 6 shifted by whole turns, which moves no
    link), so a pose with no solution, or with only colliding ones, leaves no feasible path.
    flange_path (n, 4, 4): tool_poses @ tool^-1 (computed when not given)."""
    X = np.atleast_2d(np.asarray(X, float))
    if flange_path is None:
        flange_path = problem.tool_poses @ robot.tool_inverse
    index = problem.precheck_index
    poses = np.stack([workpiece_pose(x) for x in X])  # (k, 4, 4) M_T_P
    q = robot.ik(poses[:, None] @ flange_path[index][None])  # (k, K, 8, 6), NaN rows for missing branches
    valid = np.all(np.isfinite(q), axis=-1)  # (k, K, 8)
    reach = np.any(valid, axis=-1).mean(axis=1)
    blocked = np.zeros(len(X), bool)
    if problem.clearance is not None and np.any(reach == 1.0):
        candidate, pose, branch = np.nonzero(valid & (reach == 1.0)[:, None, None])
        base_in_workpiece = np.stack([base_pose_in_workpiece(x) for x in X])[candidate]  # P_T_M
        collides = problem.clearance.collisions(robot, q[candidate, pose, branch], base_in_workpiece)
        free = np.zeros(valid.shape[:2], bool)  # (k, K): some solution at that pose is collision free
        np.logical_or.at(free, (candidate, pose), ~collides)
        blocked = (reach == 1.0) & ~np.all(free | ~np.any(valid, axis=-1), axis=1)
    return reach, blocked


class _Worker:
    """Robot and pybullet world of one process (built once, reused for all its evaluations)."""

    def __init__(self, problem: PlacementProblem, robot=None):
        from .kinematics import irb4600

        self.problem = problem
        self.robot = robot if robot is not None else irb4600(tool=problem.tool)
        self.world = None
        self.flange_path = problem.tool_poses @ self.robot.tool_inverse  # P_T_flange (n, 4, 4)
        self.dt = time_weights(problem.times)

    def world_at(self, pose: np.ndarray):
        """The pybullet world with the workpiece at pose (4, 4) m, or None without collision checks."""
        if not self.problem.collisions:
            return None
        from .world import RobotWorld

        if self.world is not None and hasattr(self.world, "set_workpiece_pose"):
            self.world.set_workpiece_pose(pose)
            return self.world
        if self.world is not None:
            self.world.close()
        self.world = RobotWorld(self.robot, self.problem.workpiece_vertices_mm, self.problem.workpiece_faces, pose)
        return self.world

    def evaluate(self, X: np.ndarray, keep_path: bool = False, all_poses: bool = False) -> list[Evaluation]:
        """Evaluate placements X (k, 5); all_poses: check collisions with pybullet at every tool pose (the
        exact confirmation) instead of the sphere model."""
        problem = self.problem
        X = np.atleast_2d(np.asarray(X, float))
        used = np.stack([problem.project(x) for x in X])
        fractions, blocked = precheck(self.robot, problem, used, self.flange_path)
        results = []
        for x, x_used, fraction, block in zip(X, used, fractions, blocked):
            if fraction < 1.0:
                results.append(Evaluation(x, x_used, False, INFEASIBLE_FITNESS * (2.0 - fraction),
                                          reason="unreachable: a tool pose has no IK solution inside the joint limits",
                                          reach_fraction=float(fraction)))
            elif block and not all_poses:
                results.append(Evaluation(x, x_used, False, INFEASIBLE_FITNESS,
                                          reason="collision: every IK solution collides at a pre-check tool pose"))
            else:
                results.append(self._evaluate_reachable(x, x_used, keep_path, all_poses))
        return results

    def _evaluate_reachable(self, x, x_used, keep_path: bool, all_poses: bool) -> Evaluation:
        """The best collision-free joint path of one placement (the thesis's inner problem, Sec. 5.4).

        IK at every pose, the continuous in-limit tracks, then the tracks in the order of a lower bound
        of their fitness (L_l and L_alpha, which need no Jacobian; the other terms are >= 0): each is
        checked for collisions, and only a collision-free one gets its Jacobian terms, until no
        remaining bound can beat the best fitness found. The result is the lowest fitness over the
        collision-free tracks."""
        from .joint_path import continuous_tracks

        problem, robot = self.problem, self.robot
        pose = workpiece_pose(x_used)
        solutions = robot.ik(pose @ self.flange_path)
        missing = np.flatnonzero(~np.any(np.all(np.isfinite(solutions), axis=-1), axis=-1))
        if len(missing):
            return Evaluation(x, x_used, False, INFEASIBLE_FITNESS,
                              reason=f"unreachable: no IK solution inside the joint limits at pose {missing[0]}")
        tracks, failure = continuous_tracks(robot, solutions)
        if not tracks:
            index, reason = max(failure.values(), key=lambda item: item[0]) if failure else (0, "joint jump")
            return Evaluation(x, x_used, False, INFEASIBLE_FITNESS,
                              reason=f"{reason}: no continuous joint path inside the limits (at pose {index})")
        weights, dt = problem.weights, self.dt
        terms = {branch: limit_and_acceleration(robot, q, problem.times, dt) for branch, q in tracks.items()}
        bounds = sorted((weights.joint_limits * limit + weights.acceleration * accel, branch)
                        for branch, (limit, accel) in terms.items())  # = cheap_fitness
        world = self.world_at(pose) if all_poses else None
        base_in_workpiece = base_pose_in_workpiece(x_used)
        best, first_hit = None, None
        for bound, branch in bounds:
            if best is not None and bound >= best[0]:
                break
            q = tracks[branch]
            hit = -1
            if world is not None:  # exact: pybullet at every pose, in van der Corput order
                hit = next((int(i) for i in problem.precheck_order if world.collides(q[i])), -1)
            elif problem.clearance is not None:
                hit = problem.clearance.first_hit(robot, q, base_in_workpiece, problem.precheck_order)
            if hit >= 0:
                first_hit = first_hit if first_hit is not None else (hit, branch)
                continue
            sub = with_jacobian_terms(*terms[branch], *jacobian_measures(robot, q), dt)
            fitness = sub.fitness(weights)
            if best is None or fitness < best[0]:
                best = (fitness, sub, q)
        if best is None:
            return Evaluation(x, x_used, False, INFEASIBLE_FITNESS,
                              reason=f"collision: every joint-path branch collides (branch {first_hit[1]} at pose {first_hit[0]})")
        return Evaluation(x, x_used, True, best[0], sub=best[1], q=best[2] if keep_path else None)

    def close(self):
        if self.world is not None:
            self.world.close()
            self.world = None


class _WorkerProcess:
    """One `evaluation_worker` process: a fresh interpreter holding its own robot and Taichi runtime."""

    def __init__(self, problem: PlacementProblem):
        package_root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env = dict(os.environ, SPRAYTAICHI_ARCH="cpu", SPRAYTAICHI_CPU_THREADS="1", OMP_NUM_THREADS="1",
                   OPENBLAS_NUM_THREADS="1")
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [package_root, os.environ.get("PYTHONPATH")]))
        self.process = subprocess.Popen([sys.executable, "-m", "spraytaichi.robot.evaluation_worker"],
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        self._send(problem)

    def _send(self, message) -> None:
        try:
            pickle.dump(message, self.process.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self.process.stdin.flush()
        except BrokenPipeError:
            self._died()

    def _died(self):
        code = self.process.wait()
        raise RuntimeError(f"a placement worker process ended unexpectedly (exit code {code}); its error output is above")

    def evaluate(self, X: np.ndarray) -> list[Evaluation]:
        self._send(X)
        try:
            status, answer = pickle.load(self.process.stdout)
        except EOFError:
            self._died()
        if status != "ok":
            raise RuntimeError(f"a placement worker process failed:\n{answer}")
        return answer

    def close(self) -> None:
        if self.process.poll() is None:
            try:
                self._send(None)
                self.process.stdin.close()
                self.process.wait(timeout=30)
            except (RuntimeError, OSError, subprocess.TimeoutExpired):
                self.process.kill()
                self.process.wait()
        for stream in (self.process.stdin, self.process.stdout):
            if not stream.closed:
                stream.close()


class PlacementEvaluator:
    """Evaluates batches of placements, in parallel over `workers` processes (1: in this process).

        with PlacementEvaluator(problem, workers=2) as evaluator:
            results = evaluator.evaluate(X)          # X (k, 5) -> list of Evaluation
            fitness, feasible = evaluator(X)         # the plain arrays optimisers need

    Counts every evaluation in `n_evaluations`. The worker processes are fresh interpreters
    (`evaluation_worker`, started in about a second), each with its own robot, pybullet world and
    single-threaded Taichi runtime; a batch is cut into 4 chunks per worker, handed out as workers
    become free.
    """

    def __init__(self, problem: PlacementProblem, workers: int | None = None, robot=None):
        self.problem = problem
        self.workers = max(1, workers if workers is not None else (os.cpu_count() or 1))
        self.n_evaluations = 0
        self._robot = robot
        self._local: _Worker | None = None
        self._processes: list[_WorkerProcess] = []
        if self.workers > 1:
            try:
                for _ in range(self.workers):
                    self._processes.append(_WorkerProcess(problem))
            except BaseException:
                self.close()
                raise

    def __enter__(self) -> PlacementEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for process in self._processes:
            process.close()
        self._processes = []
        if self._local is not None:
            self._local.close()

    def evaluate(self, X: np.ndarray) -> list[Evaluation]:
        """Evaluations of placements X (k, 5), in order."""
        X = np.atleast_2d(np.asarray(X, float))
        self.n_evaluations += len(X)
        if not self._processes or len(X) == 1:
            return self.local_worker().evaluate(X)
        chunks = np.array_split(X, min(len(X), 4 * len(self._processes)))
        answers: list = [None] * len(chunks)
        pending = queue.SimpleQueue()
        for index in range(len(chunks)):
            pending.put(index)

        def serve(process: _WorkerProcess) -> None:
            while True:
                try:
                    index = pending.get_nowait()
                except queue.Empty:
                    return
                answers[index] = process.evaluate(chunks[index])

        with ThreadPoolExecutor(len(self._processes)) as threads:
            try:
                for done in [threads.submit(serve, process) for process in self._processes]:
                    done.result()  # re-raises a worker's failure here
            except BaseException as error:  # a failure or Ctrl-C: hand out no more chunks
                while not pending.empty():
                    pending.get_nowait()
                if isinstance(error, KeyboardInterrupt):  # and stop at once, not after the running chunks
                    for process in self._processes:
                        process.process.kill()
                raise
        return [evaluation for part in answers for evaluation in part]

    def __call__(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The batch objective the methods take: (fitness (k,), feasible (k,) bool, objectives (k, 3)) of
        placements X (k, 5); objectives are the weighted terms lambda_l F_l, lambda_alpha F_alpha,
        lambda_c F_c of Eq. 5.34 (INFEASIBLE_FITNESS each for an infeasible placement)."""
        results = self.evaluate(X)
        w = self.problem.weights
        objectives = np.array([[w.joint_limits * r.sub.joint_limits, w.acceleration * r.sub.acceleration,
                                w.condition * r.sub.condition] if r.feasible else [r.fitness] * 3 for r in results])
        return (np.array([r.fitness for r in results]), np.array([r.feasible for r in results]),
                objectives.reshape(len(results), 3))

    def local_worker(self) -> _Worker:
        """The worker of this process (robot and world built on first use)."""
        if self._local is None:
            self._local = _Worker(self.problem, self._robot)
        return self._local

    def evaluate_with_path(self, x: np.ndarray, all_poses: bool = True) -> Evaluation:
        """One placement evaluated in this process, keeping its joint path q; by default with the
        collision check at every tool pose (the exact confirmation of a final placement)."""
        return self.local_worker().evaluate(np.atleast_2d(x), keep_path=True, all_poses=all_poses)[0]
