"""The arm's sphere proxy: the collision test of a placement inside the optimisation loop.

Each collision solid of `urdf.collision_solids` is covered by spheres fixed in the frame of the joint
that moves it (`link_proxy_spheres`); `self_free_elbow_range` gives the interval of q3 in which the
forearm clears the upper arm, the one self-collision the spheres do not test. `SphereClearance` looks
the spheres up in a distance grid of the workpiece and tests them against the floor; its sphere test
runs as the Taichi kernel `compute.arm_kernels.arm_sphere_collisions`, with a numpy reference here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .kinematics import irb4600, load_tool
from .urdf import collision_solids

if TYPE_CHECKING:
    from ..surface.mesh import Surface

# link name of a collision solid -> index of the joint frame it rides on in `RobotModel.joint_frames`
# (-1: the base frame, which does not move; the gun rides on the flange, joint frame 5)
PROXY_LINK_JOINT_INDEX = {"base_link": -1, "link_1": 0, "link_2": 1, "link_3": 2, "link_4": 3, "link_5": 4,
                          "link_6": 5, "gun": 5}


def link_proxy_spheres(robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spheres covering the arm's collision solids (robot.urdf), each fixed in its link's joint frame:
    (joint frame index (s,) of `PROXY_LINK_JOINT_INDEX`, -1 = base; centres (s, 3) m in that frame;
    radii (s,) m). A box is covered by spheres along its longest axis with the radius of its
    cross-section's half diagonal, a cylinder by spheres of its radius along its axis, spaced at most
    one radius apart (so the union contains the solid). robot: anything with a `tool` (4, 4)."""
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
            links.append(PROXY_LINK_JOINT_INDEX[solid.link])
            centres.append(solid.pose[:3, 3] + s * direction)
            radii.append(radius)
    return np.array(links), np.array(centres), np.array(radii)


def self_free_elbow_range(workpiece: Surface, tool, step_deg: float = 0.25) -> tuple:
    """The interval of q3 (rad) in which the forearm does not hit the upper arm (pybullet, exact solids).

    The upper arm (link 2) and the forearm cylinder (link 4, turning about its own axis) meet only by
    folding the elbow, so their clearance depends on q3 alone; it is swept once at the other joints'
    zero with the workpiece moved far away. The other self-collision pairs are left to the final check."""
    from .world import RobotWorld  # pybullet only on first use

    robot = irb4600(tool=tool)
    far = np.eye(4)
    far[:3, 3] = 1000.0
    q3 = np.arange(robot.lower[2], robot.upper[2] + 1e-12, math.radians(step_deg))
    with RobotWorld(robot, workpiece, far) as world:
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
    def build(cls, workpiece: Surface, tool: np.ndarray | None, margin: float,
              spacing: float = 0.03, extent: float = 0.5, sample: float = 0.005) -> SphereClearance:
        import trimesh
        from scipy.spatial import cKDTree

        robot_like = type("ToolOnly", (), {"tool": load_tool(tool)})()
        links, centres, radii = link_proxy_spheres(robot_like)
        mesh = trimesh.Trimesh(workpiece.vertices * 1e-3, workpiece.faces, process=False)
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
                   self_free_elbow_range(workpiece, tool))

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

    def penetration_depths(self, robot, q: np.ndarray, base_in_workpiece: np.ndarray) -> np.ndarray:
        """How deep the arm reaches into what it must not touch, per configuration q (m, 6): (m,) m, 0
        where `collisions` finds nothing. The largest of: a sphere's depth below the floor (links 2..6
        and the gun), its depth into the workpiece (radius + margin minus the grid distance, the
        workpiece being a shell), and an elbow folded past the self-collision-free range (the excess
        angle in rad times 1 m). base_in_workpiece (4, 4) is P_T_M. Plain numpy, every sphere: this
        grades infeasible placements, it is not on the path of feasible ones."""
        q = np.atleast_2d(np.asarray(q, float))
        R, o = robot.frame_rotations_origins(q)
        B = np.asarray(base_in_workpiece, float)
        depth = np.maximum(self.q3_range[0] - q[:, 2], q[:, 2] - self.q3_range[1]).clip(0.0, None)
        for link, c, r in self._groups:
            if link < 0:
                base = np.broadcast_to(c.T[None], (len(q), 3, len(r)))
            else:
                base = np.einsum("mij,sj->mis", R[:, link], c) + o[:, link, :, None]  # (m, 3, s) base frame
                if link >= 1:
                    depth = np.maximum(depth, (r - base[:, 2, :]).max(axis=1))
            d = self.lookup_axes(self._to_workpiece(B[None], base))
            depth = np.maximum(depth, (r + self.margin - d).max(axis=1))
        return depth.clip(0.0, None)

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
