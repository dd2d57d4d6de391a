"""URDF of the IRB 4600 with simple collision solids and the spray gun, written from the RobotModel.

Link frames are the joint frames of `RobotModel.joint_frames` (link_i turns with joint i; link_6 is the
flange), so pybullet's forward kinematics of this file must equal `RobotModel.fk`. The solids are
boxes and cylinders sized to the real arm (ABB product data: base footprint about 0.68 x 0.51 m,
upper arm about 0.2 m thick, forearm tube about 0.2 m across, wrist about 0.18 m):

    link       solid                                   in the link frame (m)
    base_link  box 0.60 x 0.50 x 0.20                  centre (-0.05, 0, 0.10)   (floor to 0.20)
    link_1     box 0.50 x 0.50 x 0.45                  centre ( 0.05, 0, -0.05)  (turning base + shoulder)
    link_2     box 0.20 x 0.26 x 1.00                  centre ( 0, 0, 0.40)      (upper arm, joint 2 to 3)
    link_3     box 0.50 x 0.30 x 0.32                  centre (-0.05, 0, 0.12)   (elbow housing, motors)
    link_4     cylinder r 0.10, 0.62 long along x      centre ( 0.51, 0, 0)      (forearm tube)
    link_5     cylinder r 0.09, 0.24 long along y      centre ( 0, 0, 0)         (wrist around joint 5)
    link_6     cylinder r 0.07, 0.03 long along x      centre (-0.015, 0, 0)     (flange disk)
    gun        cylinder r 0.045 from the flange to 0.03 m short of the TCP, then a nozzle r 0.015 to the
               TCP, both along the flange -> TCP line (the default gun: 0.25 m along flange x)
    tcp        no solid; frame = flange * tool

Written by hand (plain XML text); the data also come as `collision_solids` for renderers and tests.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spraytaichi.errors import RobotError
from spraytaichi.robot.kinematics import RobotModel

LINKS = ("base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6", "gun", "tcp")
# parent -> child pairs joined by a joint (never checked for self-collision)
ADJACENT = tuple(zip(LINKS[:-2], LINKS[1:-1]))
GUN_RADIUS = 0.045
NOZZLE_RADIUS = 0.015
NOZZLE_LENGTH = 0.03


@dataclass
class Solid:
    """One collision solid: link name, 'box' (size (3,) m) or 'cylinder' (radius, length m, along its
    local z), and its pose (4, 4) in the link frame."""

    link: str
    shape: str
    pose: np.ndarray
    size: tuple = ()
    radius: float = 0.0
    length: float = 0.0


def _pose(centre, z_axis=(0.0, 0.0, 1.0)) -> np.ndarray:
    """A pose (4, 4) at `centre` whose z axis points along `z_axis`."""
    z = np.asarray(z_axis, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, centre
    return T


def collision_solids(robot: RobotModel) -> list[Solid]:
    """The collision solids of the arm and the gun (table in the module docstring)."""
    x_axis, y_axis = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    solids = [
        Solid("base_link", "box", _pose((-0.05, 0.0, 0.10)), size=(0.60, 0.50, 0.20)),
        Solid("link_1", "box", _pose((0.05, 0.0, -0.05)), size=(0.50, 0.50, 0.45)),
        Solid("link_2", "box", _pose((0.0, 0.0, 0.40)), size=(0.20, 0.26, 1.00)),
        Solid("link_3", "box", _pose((-0.05, 0.0, 0.12)), size=(0.50, 0.30, 0.32)),
        Solid("link_4", "cylinder", _pose((0.51, 0.0, 0.0), x_axis), radius=0.10, length=0.62),
        Solid("link_5", "cylinder", _pose((0.0, 0.0, 0.0), y_axis), radius=0.09, length=0.24),
        Solid("link_6", "cylinder", _pose((-0.015, 0.0, 0.0), x_axis), radius=0.07, length=0.03),
    ]
    tip = robot.tool[:3, 3]
    reach = float(np.linalg.norm(tip))
    if reach > 2 * NOZZLE_LENGTH:
        direction = tip / reach
        body = reach - NOZZLE_LENGTH
        solids.append(Solid("gun", "cylinder", _pose(direction * body / 2, direction), radius=GUN_RADIUS, length=body))
        solids.append(Solid("gun", "cylinder", _pose(direction * (body + NOZZLE_LENGTH / 2), direction),
                            radius=NOZZLE_RADIUS, length=NOZZLE_LENGTH))
    return solids


def _rpy(R: np.ndarray) -> tuple:
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put everything into roll
        return (float(np.arctan2(-R[1, 2], R[1, 1])), float(pitch), 0.0)
    return (float(np.arctan2(R[2, 1], R[2, 2])), float(pitch), float(np.arctan2(R[1, 0], R[0, 0])))


def _origin(T: np.ndarray) -> str:
    x, y, z = (f"{v:.12g}" for v in T[:3, 3])
    r, p, w = (f"{v:.12g}" for v in _rpy(T[:3, :3]))
    return f'<origin xyz="{x} {y} {z}" rpy="{r} {p} {w}"/>'


def _geometry(solid: Solid) -> str:
    if solid.shape == "box":
        return '<box size="{:.6g} {:.6g} {:.6g}"/>'.format(*solid.size)
    return f'<cylinder radius="{solid.radius:.6g}" length="{solid.length:.6g}"/>'


def urdf_text(robot: RobotModel) -> str:
    """The URDF document (str) of `robot` with its collision solids and tool."""
    solids = collision_solids(robot)
    name = "".join(c if c.isalnum() else "_" for c in robot.name).lower()
    lines = ['<?xml version="1.0"?>', f'<robot name="{name}">']
    for link in LINKS:
        lines.append(f'  <link name="{link}">')
        lines.append('    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.0"/>'
                     '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>')
        for solid in (s for s in solids if s.link == link):
            for tag in ("collision", "visual"):
                lines.append(f"    <{tag}>{_origin(solid.pose)}<geometry>{_geometry(solid)}</geometry></{tag}>")
        lines.append("  </link>")
    for i in range(6):
        T = np.eye(4)
        T[:3, 3] = robot.joint_origins[i]
        axis = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}[robot.joint_axes[i]]
        lines.append(f'  <joint name="joint_{i + 1}" type="revolute"><parent link="{LINKS[i]}"/>'
                     f'<child link="{LINKS[i + 1]}"/>{_origin(T)}<axis xyz="{axis}"/>'
                     f'<limit lower="{robot.lower[i]:.12g}" upper="{robot.upper[i]:.12g}" effort="1000" '
                     f'velocity="{robot.max_speed[i]:.12g}"/></joint>')
    lines.append(f'  <joint name="gun_mount" type="fixed"><parent link="link_6"/><child link="gun"/>{_origin(np.eye(4))}</joint>')
    lines.append(f'  <joint name="tcp_frame" type="fixed"><parent link="gun"/><child link="tcp"/>{_origin(robot.tool)}</joint>')
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def write_urdf(robot: RobotModel, path=None) -> Path:
    """Write the URDF to `path` (a file name; its folder must exist) or to a new temporary folder.
    Returns the file path."""
    if path is None:
        path = Path(tempfile.mkdtemp(prefix="spraytaichi_robot_")) / "irb4600.urdf"
    path = Path(path)
    if not path.parent.is_dir():
        raise RobotError(f"cannot write the URDF: folder {str(path.parent)!r} does not exist")
    path.write_text(urdf_text(robot))
    return path


def sphere_cover(robot: RobotModel, spacing: float = 0.1):
    """Spheres that together contain every collision solid (for clearance checks against a distance
    field of the workpiece, DESIGN.md's lead for optimisation loops).

    A box is cut into ceil(edge / spacing) cells per axis, each enclosed by the sphere through its
    corners; a cylinder into ceil(length / spacing) slices, each enclosed by the sphere through its rim.
    Returns frame (s,) int (0 = base frame, i = frame of joint i; the gun rides on frame 6), centres
    (s, 3) m in that frame, radii (s,) m."""
    if not spacing > 0:
        raise RobotError(f"sphere spacing must be positive, got {spacing}")
    frame_of = {"base_link": 0, "gun": 6, **{f"link_{i}": i for i in range(1, 7)}}
    frames, centres, radii = [], [], []
    for solid in collision_solids(robot):
        if solid.shape == "box":
            half = np.asarray(solid.size, dtype=float) / 2
            counts = np.maximum(1, np.ceil(2 * half / spacing - 1e-9)).astype(int)
            cell = 2 * half / counts
            axes = [(np.arange(k) + 0.5) * c - h for k, c, h in zip(counts, cell, half)]
            local = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            radius = float(np.linalg.norm(cell) / 2)
        else:
            k = max(1, int(np.ceil(solid.length / spacing - 1e-9)))
            local = np.zeros((k, 3))
            local[:, 2] = (np.arange(k) + 0.5) * solid.length / k - solid.length / 2
            radius = float(np.hypot(solid.radius, solid.length / (2 * k)))
        centres.append(local @ solid.pose[:3, :3].T + solid.pose[:3, 3])
        radii.append(np.full(len(local), radius))
        frames.append(np.full(len(local), frame_of[solid.link]))
    return np.concatenate(frames), np.concatenate(centres), np.concatenate(radii)


def sphere_cover_at_configuration(robot: RobotModel, q, spacing: float = 0.1):
    """The sphere cover of `sphere_cover` placed at configurations q (..., 6) rad: centres (..., s, 3) m
    in the base frame and radii (s,) m."""
    frame, local, radii = sphere_cover(robot, spacing)
    joints = robot.joint_frames(q)  # (..., 6, 4, 4)
    eye = np.broadcast_to(np.eye(4), joints.shape[:-3] + (1, 4, 4))
    chain = np.concatenate([eye, joints], axis=-3)[..., frame, :, :]  # (..., s, 4, 4)
    centres = np.einsum("...ij,...j->...i", chain[..., :3, :3], local) + chain[..., :3, 3]
    return centres, radii
