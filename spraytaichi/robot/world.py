"""The robot cell in pybullet (DIRECT mode): arm + gun from urdf.py, the workpiece, the floor z = 0.

Collision and distance queries use pybullet's closest-point queries (GJK/EPA on convex solids):
- arm/gun vs workpiece (every robot link, the base included),
- arm/gun vs the floor plane z = 0 (every link but the base, which stands on it),
- self-collision between links that are not joined by a joint (see urdf.ADJACENT).
The workpiece mesh is split into convex parts (k-means of the face centroids, the convex hull of each
chunk's triangles, thickened by `thickness_m` behind the surface so a flat chunk has volume); each part
is one link of a static multibody, so one query covers them all. Where the surface is concave towards
the gun a hull stands proud of it by the chunk's sagitta, about w^2 / (8 R) for a chunk w wide on a
radius R (1.5 mm for the ~0.1 m chunks of the hoods at R = 1 m); use more parts (n_parts) for tighter
hulls.

Speed: `collides` asks pybullet about every pair; `first_collision` and `min_distances` take many
configurations at once and first rule out, with capsules around the solids (placed by the vectorised
forward kinematics) and spheres around the parts, the pairs that cannot be close; they give the same
answers. Each world has its own pybullet client (physicsClientId), so several worlds live side by side
in one process.

Units: metres and radians; the workpiece vertices come in mm (the rest of spraytaichi) and are scaled.
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pybullet
from scipy.cluster.vq import kmeans2
from scipy.spatial import ConvexHull, QhullError

from spraytaichi.errors import MeshError, RobotError
from spraytaichi.robot.kinematics import RobotModel, check_joints, check_poses
from spraytaichi.robot.rotations import quaternion_xyzw
from spraytaichi.robot.urdf import ADJACENT, LINKS, collision_solids, urdf_text, write_urdf

if TYPE_CHECKING:
    from spraytaichi.surface.mesh import Surface

FACES_PER_PART = 300
MAX_PARTS = 64


def convex_parts(vertices_m, faces, n_parts: int | None = None, thickness_m: float = 0.005,
                 seed: int = 0) -> list[np.ndarray]:
    """Split a triangle mesh into convex pieces: vertices_m (n, 3) m, faces (m, 3) -> list of (k, 3) hull
    vertices (m, same frame). n_parts defaults to m / 300 (1..64). Each piece is the convex hull of its
    faces' corners and of the same corners moved thickness_m against the face normal."""
    V = np.asarray(vertices_m, dtype=float)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        raise MeshError(f"workpiece needs vertices (n, 3) and faces (m, 3), got {V.shape} and {F.shape}")
    if not np.isfinite(V).all():
        raise MeshError("workpiece vertices have NaN or infinite coordinates")
    if F.min() < 0 or F.max() >= len(V):
        raise MeshError(f"workpiece faces index vertices outside 0..{len(V) - 1}")
    corners = V[F]  # (m, 3, 3)
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    if n_parts is None:
        n_parts = int(np.clip(round(len(F) / FACES_PER_PART), 1, MAX_PARTS))
    centroids = corners.mean(axis=1)
    if n_parts > 1:
        with warnings.catch_warnings():  # an empty cluster is harmless here (it gives no part)
            warnings.simplefilter("ignore")
            _, label = kmeans2(centroids, n_parts, minit="++", seed=seed)
    else:
        label = np.zeros(len(F), dtype=int)
    parts = []
    for part in np.unique(label):
        chosen = label == part
        points = np.concatenate([corners[chosen].reshape(-1, 3),
                                 (corners[chosen] - thickness_m * normal[chosen, None, :]).reshape(-1, 3)])
        try:
            parts.append(points[ConvexHull(points).vertices])
        except QhullError:  # a degenerate chunk (e.g. collinear points): keep its points as they are
            parts.append(np.unique(points, axis=0))
    return parts


def _bounding_spheres(parts: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """A bounding sphere per point set: centres (p, 3) (the box centre) and radii (p,)."""
    centres = np.array([(part.min(axis=0) + part.max(axis=0)) / 2 for part in parts])
    radii = np.array([np.linalg.norm(part - centre, axis=1).max() for part, centre in zip(parts, centres)])
    return centres, radii * (1 + 1e-9) + 1e-9


def _dot(u, v) -> np.ndarray:
    """Row-wise dot product of (..., 3) arrays (written out: numpy's reductions over a length-3 axis are slow)."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def _point_segment_distance(p, a, b) -> np.ndarray:
    """Distance from points p to segments a-b (broadcast (..., 3) arrays) -> (...)."""
    ab = b - a
    t = np.clip(_dot(p - a, ab) / np.maximum(_dot(ab, ab), 1e-300), 0.0, 1.0)
    gap = p - (a + t[..., None] * ab)
    return np.sqrt(_dot(gap, gap))


def _segment_distance(p1, q1, p2, q2) -> np.ndarray:
    """Distance between segments p1-q1 and p2-q2 (broadcast (..., 3) arrays) -> (...): the closest
    parameters of the two infinite lines clamped to [0, 1] in turn (Ericson, Real-Time Collision
    Detection, Sec. 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = _dot(d1, d1), _dot(d2, d2)
    b, c, f = _dot(d1, d2), _dot(d1, r), _dot(d2, r)
    denominator = a * e - b * b
    tiny = 1e-300
    parallel = denominator <= 1e-12 * np.maximum(a * e, tiny)
    s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denominator), 0.0, 1.0))
    t = (b * s + f) / np.maximum(e, tiny)
    # t outside [0, 1]: clamp it and recompute s for the clamped t
    t_clamped = np.clip(t, 0.0, 1.0)
    s = np.where(t != t_clamped, np.clip((b * t_clamped - c) / np.maximum(a, tiny), 0.0, 1.0), s)
    gap = (p1 + s[..., None] * d1) - (p2 + t_clamped[..., None] * d2)
    return np.sqrt(_dot(gap, gap))


def _matrix(position, quaternion) -> np.ndarray:
    """A pybullet position + quaternion (x, y, z, w) as a (4, 4) pose."""
    T = np.eye(4)
    T[:3, :3] = np.array(pybullet.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    T[:3, 3] = position
    return T


class RobotWorld:
    """Arm, gun, workpiece and floor in one pybullet DIRECT client.

    robot: RobotModel; workpiece: the Surface (mm) in the workpiece frame;
    workpiece_pose (4, 4), metres: workpiece frame -> robot base frame; urdf_path: an existing URDF to
    load instead of writing one (missing file -> RobotError); n_parts, thickness_m: see convex_parts.
    Use as a context manager or call close()."""

    def __init__(self, robot: RobotModel, workpiece: Surface, workpiece_pose=None, *,
                 urdf_path=None, n_parts: int | None = None, thickness_m: float = 0.005, seed: int = 0):
        self.robot = robot
        pose = np.eye(4) if workpiece_pose is None else check_poses(workpiece_pose, "workpiece pose")
        if pose.shape != (4, 4):
            raise RobotError(f"workpiece pose must be one 4x4 matrix, got shape {pose.shape}")
        self._temp_dir = None
        if urdf_path is None:
            urdf_path = write_urdf(robot)
            self._temp_dir = urdf_path.parent
        elif not Path(urdf_path).is_file():
            raise RobotError(f"URDF file {str(urdf_path)!r} does not exist")
        parts = convex_parts(workpiece.vertices / 1000.0, workpiece.faces,
                             n_parts, thickness_m, seed)
        self.n_parts = len(parts)
        self.client = pybullet.connect(pybullet.DIRECT)
        try:
            # implicit cylinders: exact solids instead of the default polygonal hulls
            self.body = pybullet.loadURDF(str(urdf_path), useFixedBase=True, flags=pybullet.URDF_USE_IMPLICIT_CYLINDER,
                                          physicsClientId=self.client)
            self._joint_index = self._find_joints()
            self.workpiece = self._add_workpiece(parts, pose)
            plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=self.client)
            self.floor = pybullet.createMultiBody(0.0, plane, physicsClientId=self.client)
        except Exception:
            self.close()
            raise
        index = self._link_indices()
        adjacent = {frozenset(pair) for pair in ADJACENT}
        solid_links = [name for name in LINKS if name != "tcp" and name in index]
        self._self_pairs = [(index[a], index[b]) for i, a in enumerate(solid_links) for b in solid_links[i + 1:]
                            if frozenset((a, b)) not in adjacent]
        # capsules around the solids and spheres around the parts cull pairs in first_collision and
        # min_distances; only valid for the URDF urdf.py writes for this robot
        self._cull = self._temp_dir is not None or Path(urdf_path).read_text() == urdf_text(robot)
        self._part_centre, self._part_radius = _bounding_spheres(parts)
        whole_centre, whole_radius = _bounding_spheres([np.concatenate(parts)])
        self._whole_centre, self._whole_radius = whole_centre[0], float(whole_radius[0])
        self._set_part_spheres(pose)
        if not self._cull:
            return
        self._capsule_link, self._capsule_ends, self._capsule_radius = self._link_capsules(index)
        pairs = {frozenset(pair) for pair in self._self_pairs}
        a, b = np.triu_indices(len(self._capsule_link), 1)
        keep = np.array([frozenset((self._capsule_link[i], self._capsule_link[j])) in pairs for i, j in zip(a, b)], bool)
        self._capsule_pairs = (a[keep], b[keep])
        self._capsule_half_length = np.linalg.norm(self._capsule_ends[:, 1] - self._capsule_ends[:, 0], axis=1) / 2

    # ---------------------------------------------------------------- set-up
    def _link_indices(self) -> dict:
        """pybullet link index by link name (-1 = the base link)."""
        count = pybullet.getNumJoints(self.body, physicsClientId=self.client)
        index = {pybullet.getJointInfo(self.body, j, physicsClientId=self.client)[12].decode(): j for j in range(count)}
        index[pybullet.getBodyInfo(self.body, physicsClientId=self.client)[0].decode()] = -1
        return index

    def _find_joints(self) -> list[int]:
        by_name = {pybullet.getJointInfo(self.body, j, physicsClientId=self.client)[1].decode(): j
                   for j in range(pybullet.getNumJoints(self.body, physicsClientId=self.client))}
        missing = [f"joint_{i}" for i in range(1, 7) if f"joint_{i}" not in by_name]
        if missing:
            raise RobotError(f"the URDF has no joints named {missing}")
        self._flange_index = by_name["joint_6"]
        return [by_name[f"joint_{i}"] for i in range(1, 7)]

    def _add_workpiece(self, parts, pose) -> int:
        shapes = [pybullet.createCollisionShape(pybullet.GEOM_MESH, vertices=part.tolist(), physicsClientId=self.client)
                  for part in parts]
        rest = len(shapes) - 1
        body = pybullet.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=shapes[0], basePosition=pose[:3, 3].tolist(),
            baseOrientation=quaternion_xyzw(pose[:3, :3]), linkMasses=[0.0] * rest, linkCollisionShapeIndices=shapes[1:],
            linkVisualShapeIndices=[-1] * rest, linkPositions=[[0.0, 0.0, 0.0]] * rest,
            linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * rest, linkInertialFramePositions=[[0.0, 0.0, 0.0]] * rest,
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * rest, linkParentIndices=[0] * rest,
            linkJointTypes=[pybullet.JOINT_FIXED] * rest, linkJointAxis=[[0.0, 0.0, 1.0]] * rest,
            physicsClientId=self.client)
        # convex meshes get a 1 mm collision margin by default, which would shift every distance
        for link in range(-1, rest):
            pybullet.changeDynamics(body, link, collisionMargin=0.0, physicsClientId=self.client)
        return body

    def _link_capsules(self, index: dict):
        """Capsules enclosing the collision solids: pybullet link index (s,), segment end points in the
        link frame (s, 2, 3) m, radius (s,) m. A cylinder gets its axis and radius. A box is cut along its
        middle axis into k slabs (k = ceil(middle / smallest half extent)), each enclosed by a capsule
        along the longest axis with the half-diagonal of the slab's cross-section as radius."""
        links, ends, radii = [], [], []
        for solid in collision_solids(self.robot):
            centre = solid.pose[:3, 3]
            if solid.shape == "cylinder":
                direction, length = solid.pose[:3, 2], solid.length / 2
                links.append(index[solid.link])
                ends.append([centre - length * direction, centre + length * direction])
                radii.append(solid.radius)
                continue
            half = np.asarray(solid.size, dtype=float) / 2
            small, middle, long = np.argsort(half)
            k = int(np.ceil(half[middle] / half[small] - 1e-9))
            slab = half[middle] / k
            for offset in (np.arange(k) * 2 + 1 - k) * slab:
                mid = centre + offset * solid.pose[:3, middle]
                links.append(index[solid.link])
                ends.append([mid - half[long] * solid.pose[:3, long], mid + half[long] * solid.pose[:3, long]])
                radii.append(float(np.hypot(slab, half[small])))
        return np.array(links), np.array(ends), np.array(radii)

    def _set_part_spheres(self, pose: np.ndarray) -> None:
        self._part_centre_base = self._part_centre @ pose[:3, :3].T + pose[:3, 3]
        self._whole_centre_base = pose[:3, :3] @ self._whole_centre + pose[:3, 3]

    def set_workpiece_pose(self, workpiece_pose) -> None:
        """Move the workpiece: workpiece_pose (4, 4) m, workpiece frame -> robot base frame."""
        pose = check_poses(workpiece_pose, "workpiece pose")
        if pose.shape != (4, 4):
            raise RobotError(f"workpiece pose must be one 4x4 matrix, got shape {pose.shape}")
        pybullet.resetBasePositionAndOrientation(self.workpiece, pose[:3, 3].tolist(), quaternion_xyzw(pose[:3, :3]),
                                                 physicsClientId=self.client)
        self._set_part_spheres(pose)

    # ---------------------------------------------------------------- queries
    def set_joints(self, q) -> None:
        """Put the arm at q (6,) rad."""
        q = check_joints(q).reshape(6)
        pybullet.resetJointStatesMultiDof(self.body, self._joint_index, [[float(v)] for v in q],
                                          physicsClientId=self.client)

    def _closest(self, other: int, distance: float, link_a=None, link_b=None) -> list:
        kwargs = {} if link_a is None else {"linkIndexA": link_a, "linkIndexB": link_b}
        return pybullet.getClosestPoints(self.body, other, distance, physicsClientId=self.client, **kwargs)

    def distances(self, q, max_distance: float = 1.0) -> dict:
        """Smallest signed distances (m, negative = penetration, capped at max_distance) at q (6,):
        {'workpiece', 'floor', 'self'}."""
        self.set_joints(q)
        result = {}
        points = self._closest(self.workpiece, max_distance)
        result["workpiece"] = min([p[8] for p in points], default=max_distance)
        points = [p for p in self._closest(self.floor, max_distance) if p[3] != -1]
        result["floor"] = min([p[8] for p in points], default=max_distance)
        best = max_distance
        for a, b in self._self_pairs:
            for p in self._closest(self.body, best, a, b):
                best = min(best, p[8])
        result["self"] = best
        return {key: float(min(value, max_distance)) for key, value in result.items()}

    def min_distance(self, q, max_distance: float = 1.0) -> float:
        """Smallest distance (m) between the arm/gun and the workpiece, the floor or another link at q
        (6,); negative = penetration depth; max_distance when nothing is closer."""
        return min(self.distances(q, max_distance).values())

    def collides(self, q) -> bool:
        """True when the arm or gun at q (6,) penetrates the workpiece, the floor z = 0 or a non-adjacent link."""
        self.set_joints(q)
        if any(p[8] < 0.0 for p in self._closest(self.workpiece, 0.0)):
            return True
        if any(p[8] < 0.0 and p[3] != -1 for p in self._closest(self.floor, 0.0)):
            return True
        return any(p[8] < 0.0 for a, b in self._self_pairs for p in self._closest(self.body, 0.0, a, b))

    def first_collision(self, Q, order=None) -> tuple[int, int]:
        """The first configuration of Q (n, 6) rad, visited in `order` (a permutation of range(n); default
        0..n-1), at which `collides` would be True; returns (index or -1, configurations visited).

        Same answer as calling `collides` on each, but faster: capsules enclosing the solids (placed by
        the vectorised forward kinematics of all configurations) and spheres enclosing the workpiece parts
        rule out the link/part, link/floor and link/link pairs that cannot touch; pybullet is asked only
        about the rest."""
        Q = check_joints(Q).reshape(-1, 6)
        order = np.arange(len(Q)) if order is None else np.asarray(order)
        if not self._cull:
            for visited, i in enumerate(order, start=1):
                if self.collides(Q[i]):
                    return int(i), visited
            return -1, len(order)
        near_part, near_floor, near_self = self._near_pairs(Q, 0.0)
        suspect = near_part.any(axis=(1, 2)) | near_floor.any(axis=1) | near_self.any(axis=1)
        for visited, i in enumerate(order, start=1):
            if suspect[i] and self._collides_culled(Q[i], near_part[i], near_floor[i], near_self[i]):
                return int(i), visited
        return -1, len(order)

    def min_distances(self, Q, max_distance: float = 0.2) -> np.ndarray:
        """`min_distance` for every configuration of Q (n, 6) rad -> (n,) m, capped at max_distance.

        Pairs whose enclosing capsules / spheres are at least max_distance apart are skipped (their solids
        are farther still); pybullet measures the rest."""
        Q = check_joints(Q).reshape(-1, 6)
        if not self._cull:
            return np.array([self.min_distance(q, max_distance) for q in Q])
        near_part, near_floor, near_self = self._near_pairs(Q, max_distance)
        pa, pb = self._capsule_pairs
        result = np.full(len(Q), float(max_distance))
        for i in np.flatnonzero(near_part.any(axis=(1, 2)) | near_floor.any(axis=1) | near_self.any(axis=1)):
            pybullet.resetJointStatesMultiDof(self.body, self._joint_index, [[v] for v in Q[i].tolist()],
                                              physicsClientId=self.client)
            best = float(max_distance)
            for k, part in zip(*np.nonzero(near_part[i])):
                for point in self._closest(self.workpiece, best, int(self._capsule_link[k]), int(part) - 1):
                    best = min(best, point[8])
            for k in np.flatnonzero(near_floor[i]):
                for point in pybullet.getClosestPoints(self.body, self.floor, best, linkIndexA=int(self._capsule_link[k]),
                                                       physicsClientId=self.client):
                    best = min(best, point[8])
            for k in np.flatnonzero(near_self[i]):
                for point in self._closest(self.body, best, int(self._capsule_link[pa[k]]), int(self._capsule_link[pb[k]])):
                    best = min(best, point[8])
            result[i] = best
        return result

    def _near_pairs(self, Q: np.ndarray, margin: float):
        """Which pairs may come closer than `margin` m at each configuration of Q (n, 6), judged by the
        capsules around the solids and the spheres around the workpiece parts: near_part (n, s, parts),
        near_floor (n, s), near_self (n, capsule pairs) booleans (s = capsules)."""
        ends = self._capsule_ends_base(Q)  # (n, s, 2, 3)
        radius = self._capsule_radius + margin
        # workpiece: first its bounding sphere, then the parts' spheres for the capsules that pass
        near_whole = _point_segment_distance(self._whole_centre_base, ends[:, :, 0], ends[:, :, 1]) < radius + self._whole_radius
        near_part = np.zeros(near_whole.shape + (len(self._part_radius),), dtype=bool)
        pose_i, capsule_i = np.nonzero(near_whole)
        if len(pose_i):
            gap = _point_segment_distance(self._part_centre_base[None], ends[pose_i, capsule_i, None, 0],
                                          ends[pose_i, capsule_i, None, 1])
            near_part[pose_i, capsule_i] = gap < radius[capsule_i, None] + self._part_radius[None]
        near_floor = (ends[..., 2].min(axis=2) < radius[None, :]) & (self._capsule_link != -1)[None, :]
        # self: capsule pairs whose enclosing spheres overlap, then the exact capsule distance of those
        pa, pb = self._capsule_pairs
        own = self._capsule_radius
        centre = ends.mean(axis=2)  # (n, s, 3)
        reach = own + self._capsule_half_length
        gap = centre[:, pa] - centre[:, pb]
        near_self = _dot(gap, gap) < (reach[pa] + reach[pb] + margin) ** 2
        pose_i, pair_i = np.nonzero(near_self)
        if len(pose_i):
            a, b = pa[pair_i], pb[pair_i]
            distance = _segment_distance(ends[pose_i, a, 0], ends[pose_i, a, 1], ends[pose_i, b, 0], ends[pose_i, b, 1])
            near_self[pose_i, pair_i] = distance < own[a] + own[b] + margin
        return near_part, near_floor, near_self

    def _capsule_ends_base(self, Q: np.ndarray) -> np.ndarray:
        """Capsule end points (n, s, 2, 3) in the base frame for configurations Q (n, 6)."""
        frames = self.robot.joint_frames(Q)  # (n, 6, 4, 4): link_1 .. link_6
        ends = np.empty((len(Q),) + self._capsule_ends.shape)
        for k, (link, local) in enumerate(zip(self._capsule_link, self._capsule_ends)):
            if link == -1:  # the base link is the base frame
                ends[:, k] = local
            else:  # pybullet link 0..5 = link_1..6; the gun (6) is fixed to link_6
                F = frames[:, min(int(link), 5)]
                ends[:, k] = local @ np.swapaxes(F[:, :3, :3], 1, 2) + F[:, None, :3, 3]
        return ends

    def _collides_culled(self, q, near_part, near_floor, near_self) -> bool:
        """Exact pybullet check at q (6,) (already validated) of only the pairs the capsule test could not
        rule out."""
        pybullet.resetJointStatesMultiDof(self.body, self._joint_index, [[v] for v in q.tolist()],
                                          physicsClientId=self.client)
        for k, part in zip(*np.nonzero(near_part)):
            # part 0 is the workpiece's base (pybullet link -1), part j its link j - 1
            if any(p[8] < 0.0 for p in self._closest(self.workpiece, 0.0, int(self._capsule_link[k]), int(part) - 1)):
                return True
        for k in np.flatnonzero(near_floor):
            points = pybullet.getClosestPoints(self.body, self.floor, 0.0, linkIndexA=int(self._capsule_link[k]),
                                               physicsClientId=self.client)
            if any(p[8] < 0.0 for p in points):
                return True
        pa, pb = self._capsule_pairs
        for k in np.flatnonzero(near_self):
            a, b = int(self._capsule_link[pa[k]]), int(self._capsule_link[pb[k]])
            if any(p[8] < 0.0 for p in self._closest(self.body, 0.0, a, b)):
                return True
        return False

    def pybullet_fk(self, q) -> np.ndarray:
        """Flange pose (4, 4) m at q (6,) from pybullet's forward kinematics of the URDF (cross-check)."""
        self.set_joints(q)
        state = pybullet.getLinkState(self.body, self._flange_index, computeForwardKinematics=True,
                                      physicsClientId=self.client)
        return _matrix(state[4], state[5])

    # ---------------------------------------------------------------- life cycle
    def close(self) -> None:
        """Disconnect the pybullet client and delete a URDF written to a temporary folder."""
        if getattr(self, "client", None) is not None and self.client >= 0:
            try:
                pybullet.disconnect(physicsClientId=self.client)
            except pybullet.error:
                pass
            self.client = None
        if self._temp_dir is not None:
            shutil.rmtree(self._temp_dir, ignore_errors=True)
            self._temp_dir = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
