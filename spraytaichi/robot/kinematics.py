"""Kinematics of a 6-axis ortho-parallel arm with a spherical wrist (ABB IRB 4600-60/2.05 class).

Everything is vectorised numpy over any leading shape; lengths in metres, angles in radians, poses
4x4 homogeneous matrices (rotation in the upper-left 3x3, translation in the last column).

Robot convention (from the joint table in shared/DESIGN.md). At all joints zero the arm stands with
the upper arm vertical and the forearm horizontal along base +x; every joint frame is parallel to the
base frame there. Joint i rotates about its local axis (right-hand rule) at an origin offset from the
previous joint:

    joint  origin (previous frame)  axis   limits (deg)   max speed (deg/s)
    1      z 0.495                   z      -180 / 180     175
    2      x 0.175                   y       -90 / 150     175
    3      z 0.900                   y      -180 /  75     175
    4      z 0.175                   x      -400 / 400     250
    5      x 0.960                   y      -125 / 120     250
    6      x 0.135                   x      -400 / 400     360

The flange frame is the joint-6 frame; at zero it sits at (1.270, 0, 1.570) with its axes parallel to
the base axes, so its x axis (the joint-6 axis) points out of the flange.

The closed-form inverse kinematics is the ortho-parallel / spherical-wrist solution in the spirit of
Brandstoetter, Angerer & Hofbaur (2014), re-derived here for the zero pose above. Its parameters come
straight from the joint table:
    c1 = 0.495  height of the joint-2 axis above the base plane (joint-1 z offset),
    a1 = 0.175  offset of the joint-2 axis from the joint-1 axis (joint-2 x offset),
    c2 = 0.900  upper arm, joint 2 to joint 3 (joint-3 z offset),
    a2 = 0.175  elbow offset: the joint-4 axis lies this far above the joint-3 axis (joint-4 z offset),
    c3 = 0.960  forearm, from the joint-3/joint-4 plane to the wrist centre (joint-5 x offset),
    c4 = 0.135  wrist centre (joint 5 = intersection of axes 4, 5, 6) to the flange (joint-6 x offset),
    b  = 0      no sideways offset (all origins lie in the arm plane y = 0).
(Brandstoetter et al. measure their zero with the forearm pointing up, so their a2 carries the opposite
sign and their q3 is shifted by pi/2; the geometry is the same.) Solution steps:
  1. wrist centre  w = p - c4 * x_flange (axis 6 passes through the flange along its x axis);
  2. q1 = atan2(w_y, w_x) ("front") or that + pi ("back");
  3. in the arm plane, with (dx, dz) the wrist centre relative to the joint-2 axis, the law of cosines
     |d|^2 = c2^2 + L^2 + 2 c2 L cos(q3 + phi), L = hypot(c3, a2), phi = atan2(c3, a2), gives two
     elbow solutions q3 = +-acos(.) - phi, and then q2 from the angle of d;
  4. the wrist rotation R36 = Rx(q4) Ry(q5) Rx(q6) = (Rz(q1) Ry(q2 + q3))^T R gives
     q5 = +-atan2(hypot(M01, M02), M00) and q4, q6 from atan2; q6 is recomputed from Rx(q6) =
     (Rx(q4) Ry(q5))^T M, which keeps ik -> fk exact even close to the wrist singularity q5 = 0.
That is 2 x 2 x 2 = 8 branches. Row b of `ik` is branch b = 4 * back + 2 * elbow + wrist_flip.

Joints 4 and 6 turn +-400 deg, so each of their angles has one or two 2 pi equivalents inside the
limits. `ik` returns, for every branch, the equivalent nearest to a reference configuration `q_ref`
(default zero, i.e. the principal value in [-pi, pi]); joint-path tracking passes the previous
configuration as `q_ref`, so the wrist can wind continuously past +-180 deg.

Tool (spray gun): `tool` is the flange -> TCP transform. The default gun puts the TCP 0.25 m out along
the flange x axis with the same orientation, so the TCP x axis is the spray direction (the gun nozzle
is at the TCP; the surface lies ahead of it at the stand-off). `spray_tcp_poses` builds such TCP poses
from gun positions and directions.

Written by hand: it is the point of this module (no maintained library gives this closed form).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from spraytaichi.errors import RobotError

# rigid-transform test: |R^T R - I| and |last row - (0,0,0,1)| below this, det(R) > 0
RIGID_TOLERANCE = 1e-6
# joint angles this far outside a limit still count as inside (round-off of fk -> ik at a limit)
LIMIT_TOLERANCE = 1e-9
DEFAULT_TOOL_LENGTH_M = 0.25

_AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}


def _rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotations about a coordinate axis: angle (...) rad -> (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(c), np.zeros_like(c)
    if axis == "x":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def _half_turn(angle: np.ndarray) -> np.ndarray:
    """angle + pi mapped back into [-pi, pi] for angles in [-pi, pi] (cheaper than _wrap)."""
    return np.where(angle > 0.0, angle - np.pi, angle + np.pi)


def check_poses(poses, name: str = "pose") -> np.ndarray:
    """Validate homogeneous rigid transforms (..., 4, 4); returns them as float64.

    Raises RobotError naming the first bad pose: wrong shape, non-finite entries, a last row other than
    (0, 0, 0, 1), a rotation part that is not orthonormal, or a reflection (det < 0)."""
    return _checked(poses, name)[0]


def _checked(poses, name: str):
    """check_poses, also returning the entries as contiguous rows e (16, n): e[4 i + j] = T[..., i, j]."""
    T = np.asarray(poses, dtype=float)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise RobotError(f"{name} must have shape (..., 4, 4), got {T.shape}")
    e = np.ascontiguousarray(T.reshape(-1, 16).T)
    if T.size == 0:
        return T, e
    if not np.isfinite(e).all():
        bad = ~np.isfinite(e).all(axis=0)
        raise RobotError(f"{name} {int(np.argmax(bad))} has NaN or infinite entries")
    row_error = np.maximum(np.maximum(np.abs(e[12]), np.abs(e[13])), np.maximum(np.abs(e[14]), np.abs(e[15] - 1.0)))
    col = [(e[j], e[4 + j], e[8 + j]) for j in range(3)]  # the rotation's columns, component-wise

    def dot(u, v):
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    # R^T R - I from the column dot products
    ortho_error = np.abs(dot(col[0], col[0]) - 1.0)
    for i, j in ((1, 1), (2, 2)):
        np.maximum(ortho_error, np.abs(dot(col[i], col[j]) - 1.0), out=ortho_error)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        np.maximum(ortho_error, np.abs(dot(col[i], col[j])), out=ortho_error)
    (x0, x1, x2), (y0, y1, y2), (z0, z1, z2) = col
    det = x0 * (y1 * z2 - y2 * z1) + x1 * (y2 * z0 - y0 * z2) + x2 * (y0 * z1 - y1 * z0)
    for error, what in ((row_error, "its last row is not (0, 0, 0, 1)"),
                        (ortho_error, "its rotation part is not orthonormal (R^T R != I)")):
        if (error > RIGID_TOLERANCE).any():
            index = int(np.argmax(error))
            raise RobotError(f"{name} {index} is not a rigid transform: {what}, deviation {error[index]:.3g}")
    if (det <= 0).any():
        index = int(np.argmin(det))
        raise RobotError(f"{name} {index} is not a rigid transform: its rotation is a reflection (det {det[index]:.3g})")
    return T, e


def check_joints(q, name: str = "q") -> np.ndarray:
    """Validate joint arrays (..., 6) rad (finite); returns float64."""
    q = np.asarray(q, dtype=float)
    if q.ndim < 1 or q.shape[-1] != 6:
        raise RobotError(f"{name} must have shape (..., 6) (six joint angles in radians), got {q.shape}")
    if not np.isfinite(q).all():
        raise RobotError(f"{name} has NaN or infinite joint angles")
    return q


def load_tool(tool) -> np.ndarray:
    """The flange -> TCP transform (4, 4) m from None (default spray gun), an array, or a file.

    A file holds the 4x4 matrix in metres: `.npy`, or text readable by numpy.loadtxt (4 rows of 4)."""
    if tool is None:
        T = np.eye(4)
        T[0, 3] = DEFAULT_TOOL_LENGTH_M
        return T
    if isinstance(tool, (str, Path)):
        path = Path(tool)
        if not path.is_file():
            raise RobotError(f"tool file {str(path)!r} does not exist")
        try:
            tool = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, delimiter=None, ndmin=2)
        except ValueError as error:
            raise RobotError(f"tool file {str(path)!r} is not a 4x4 matrix: {error}") from None
    T = check_poses(tool, "tool transform")
    if T.shape != (4, 4):
        raise RobotError(f"tool transform must be one 4x4 matrix, got shape {T.shape}")
    return T


def spray_tcp_poses(positions, directions, reference=(1.0, 0.0, 0.0)) -> np.ndarray:
    """TCP poses for the default tool convention (TCP x axis = spray direction).

    positions (..., 3) m (gun nozzle = TCP), directions (..., 3) spray directions (need not be unit),
    reference (3,) or (..., 3): the TCP z axis is the part of `reference` orthogonal to the direction,
    so the roll about the spray axis follows the reference smoothly. With the default (+x) a gun
    pointing straight down in front of the robot gets the zero-wrist orientation (flange z along +x,
    as at q = (0, *, *, 0, 90 deg - q2 - q3, 0)). Choose a reference that no spray direction is parallel
    to; where one is, +z (or +y) is used instead. Returns (..., 4, 4)."""
    p = np.asarray(positions, dtype=float)
    d = np.asarray(directions, dtype=float)
    if p.shape[-1:] != (3,) or d.shape[-1:] != (3,):
        raise RobotError(f"positions and directions must have shape (..., 3), got {p.shape} and {d.shape}")
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    if not np.isfinite(d).all() or (norm <= 0).any():
        raise RobotError("spray directions must be finite and non-zero")
    x = d / norm
    z = np.broadcast_to(np.asarray(reference, dtype=float), x.shape)
    for fallback in ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)):
        z = z - np.sum(z * x, axis=-1, keepdims=True) * x
        small = np.linalg.norm(z, axis=-1, keepdims=True) < 1e-9
        if not small.any():
            break
        z = np.where(small, np.array(fallback), z)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.cross(z, x)
    T = np.zeros(x.shape[:-1] + (4, 4))
    T[..., :3, 0], T[..., :3, 1], T[..., :3, 2], T[..., :3, 3] = x, y, z, p
    T[..., 3, 3] = 1.0
    return T


@dataclass
class RobotModel:
    """A serial 6R arm: joint table, limits, speeds, tool; fk / ik / Jacobian (see the module docstring).

    joint_origins (6, 3) m: origin of joint i in the frame of joint i-1 (the base frame for joint 1);
    joint_axes: 'x' | 'y' | 'z' per joint (local axis); lower, upper (6,) rad; max_speed (6,) rad/s;
    tool (4, 4) m: flange -> TCP. The closed-form ik assumes the ortho-parallel layout of the module
    docstring (a1, c1, c2, a2, c3, c4 are read from joint_origins)."""

    name: str
    joint_origins: np.ndarray
    joint_axes: tuple
    lower: np.ndarray
    upper: np.ndarray
    max_speed: np.ndarray
    tool: np.ndarray = field(default_factory=lambda: load_tool(None))

    def __post_init__(self):
        o = np.asarray(self.joint_origins, dtype=float)
        self.joint_origins = o
        self.lower = np.asarray(self.lower, dtype=float)
        self.upper = np.asarray(self.upper, dtype=float)
        self.max_speed = np.asarray(self.max_speed, dtype=float)
        self.tool = load_tool(self.tool)
        if tuple(self.joint_axes) != ("z", "y", "y", "x", "y", "x"):
            raise RobotError(f"closed-form ik needs joint axes z y y x y x, got {self.joint_axes}")
        self.c1, self.a1 = o[0, 2], o[1, 0]
        self.c2, self.a2 = o[2, 2], o[3, 2]
        self.c3, self.c4 = o[4, 0], o[5, 0]
        self.tool_inverse = np.linalg.inv(self.tool)

    # ---------------------------------------------------------------- forward kinematics
    def joint_frames(self, q) -> np.ndarray:
        """Frames of joints 1..6 after their rotation: q (..., 6) rad -> (..., 6, 4, 4) in the base frame."""
        q = check_joints(q)
        frames = np.empty(q.shape[:-1] + (6, 4, 4))
        T = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4))
        for i in range(6):
            local = np.zeros(q.shape[:-1] + (4, 4))
            local[..., :3, :3] = _rotation(self.joint_axes[i], q[..., i])
            local[..., :3, 3] = self.joint_origins[i]
            local[..., 3, 3] = 1.0
            T = T @ local
            frames[..., i, :, :] = T
        return frames

    def frame_rotations_origins(self, q) -> tuple[np.ndarray, np.ndarray]:
        """The frames of `joint_frames` split into rotations (..., 6, 3, 3) and origins (..., 6, 3) m.

        The same chain R_i = R_{i-1} Rot_i(q_i), o_i = o_{i-1} + R_{i-1} origin_i, but a rotation about a
        coordinate axis only mixes two columns of R, so each step is a few vector operations on the
        columns instead of a batched 4x4 product (several times faster for path-sized batches; equal to
        joint_frames up to round-off)."""
        q = check_joints(q)
        lead = q.shape[:-1]
        R = np.empty(lead + (6, 3, 3))
        o = np.empty(lead + (6, 3))
        columns = [np.broadcast_to(np.eye(3)[:, j], lead + (3,)) for j in range(3)]
        origin = np.zeros(lead + (3,))
        mixed = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}  # Rot_a: (u, v) -> (c u + s v, c v - s u)
        for i in range(6):
            offset = self.joint_origins[i]
            origin = origin + columns[0] * offset[0] + columns[1] * offset[1] + columns[2] * offset[2]
            c, s = np.cos(q[..., i])[..., None], np.sin(q[..., i])[..., None]
            a, b = mixed[self.joint_axes[i]]
            columns = list(columns)
            columns[a], columns[b] = c * columns[a] + s * columns[b], c * columns[b] - s * columns[a]
            for j in range(3):
                R[..., i, :, j] = columns[j]
            o[..., i, :] = origin
        return R, o

    def jacobian_from_frames(self, R: np.ndarray, o: np.ndarray) -> np.ndarray:
        """The flange Jacobian of `jacobian` (..., 6, 6) from frame_rotations_origins' R (..., 6, 3, 3) and
        o (..., 6, 3): joint axis i is the column of R_i named by its local axis (no product needed)."""
        column = {"x": 0, "y": 1, "z": 2}
        axes = np.stack([R[..., i, :, column[a]] for i, a in enumerate(self.joint_axes)], axis=-1)  # (..., 3, 6)
        lever = o[..., 5, :, None] - np.swapaxes(o, -1, -2)  # flange origin minus joint origins (..., 3, 6)
        return np.concatenate([np.cross(axes, lever, axis=-2), axes], axis=-2)

    def manipulability_from_frames(self, R: np.ndarray, o: np.ndarray) -> np.ndarray:
        """|det J| of the flange Jacobian (...) from frame_rotations_origins' R, o, in closed form.

        The wrist axes 4, 5, 6 meet at the wrist centre w (joint-5 origin), so J = S J_w with
        S = [[I, -[p - w]x], [0, I]] (det 1) and J_w, the Jacobian of the point w, block lower
        triangular: [[A, 0], [., C]] with A = [z_i x (w - o_i)] (i = 1..3) and C = [z_4 z_5 z_6].
        Hence det J = det A det C, two 3x3 triple products (equal to numpy's LU determinant to
        round-off, several times cheaper for path-sized batches)."""
        column = {"x": 0, "y": 1, "z": 2}
        z = [R[..., i, :, column[a]] for i, a in enumerate(self.joint_axes)]
        w = o[..., 4, :]
        A = [np.cross(z[i], w - o[..., i, :]) for i in range(3)]

        def triple(a, b, c):
            return np.sum(a * np.cross(b, c), axis=-1)

        return np.abs(triple(*A) * triple(z[3], z[4], z[5]))

    def fk(self, q) -> np.ndarray:
        """Flange poses: q (..., 6) rad -> (..., 4, 4) m in the base frame. Angles outside the limits are
        allowed (see `limits_violated`)."""
        return self.joint_frames(q)[..., 5, :, :]

    def tcp_fk(self, q) -> np.ndarray:
        """TCP poses: q (..., 6) rad -> (..., 4, 4) m (flange pose times the tool transform)."""
        return self.fk(q) @ self.tool

    def limits_violated(self, q, tolerance: float = LIMIT_TOLERANCE) -> np.ndarray:
        """True per leading index where any joint angle lies outside [lower, upper] (+- tolerance rad)."""
        q = check_joints(q)
        return ((q < self.lower - tolerance) | (q > self.upper + tolerance)).any(axis=-1)

    def reach_excess(self, poses) -> np.ndarray:
        """How far (m) the wrist centre of each flange pose (..., 4, 4) lies outside the shell that the
        upper arm and forearm can reach from joint 2 (turned towards it by joint 1), (...); 0 where the
        wrist centre is inside. Joint limits are not considered: it grades how far out of reach a pose is."""
        T = np.asarray(poses, dtype=float)
        wrist = T[..., :3, 3] - self.c4 * T[..., :3, 0]
        arm = float(np.hypot(self.c3, self.a2))
        to_wrist = np.hypot(np.hypot(wrist[..., 0], wrist[..., 1]) - self.a1, wrist[..., 2] - self.c1)
        return np.maximum(np.maximum(to_wrist - (self.c2 + arm), abs(self.c2 - arm) - to_wrist), 0.0)

    # ---------------------------------------------------------------- inverse kinematics
    def ik(self, poses, q_ref=None) -> np.ndarray:
        """All closed-form solutions: flange poses (..., 4, 4) m -> (..., 8, 6) rad.

        Row b is branch b = 4 * back + 2 * elbow + wrist_flip; a row is NaN where that branch does not
        reach the pose or breaks a joint limit. Joints 4 and 6 take the 2 pi equivalent nearest to
        q_ref (..., 6) or (6,) (default zero) that lies inside their limits."""
        # one contiguous row per matrix entry: e[4 * i + j] = T[..., i, j] over all poses, so that every
        # step below is a plain vector operation (the work is memory-bound; batched 3x3 products and
        # strided views cost several times more)
        T, e = _checked(poses, "pose")
        lead = T.shape[:-2]
        n = e.shape[1]
        r = lambda i, j: e[4 * i + j]  # noqa: E731
        wx, wy, wz = (e[4 * i + 3] - self.c4 * e[4 * i] for i in range(3))  # wrist centre

        # joint 1: front (facing the wrist centre, sign +1) and back (sign -1, q1 + pi)
        rho = np.hypot(wx, wy)
        q1f = np.arctan2(wy, wx)
        on_axis = rho == 0.0
        cf = np.where(on_axis, 1.0, wx / np.where(on_axis, 1.0, rho))
        sf = np.where(on_axis, 0.0, wy / np.where(on_axis, 1.0, rho))
        sign = np.array([1.0, -1.0])[:, None, None]  # (2 shoulder, 1, 1) against (n,) -> (2, 1, n)
        dx = sign * rho - self.a1  # (2, 1, n): wrist centre relative to joint 2 in the arm plane
        dz = wz - self.c1

        # joint 3 by the law of cosines, two elbows (axis 1)
        L2 = self.c3 ** 2 + self.a2 ** 2
        phi = np.arctan2(self.c3, self.a2)
        k = (dx ** 2 + dz ** 2 - self.c2 ** 2 - L2) / (2.0 * self.c2 * np.sqrt(L2))
        reach = np.abs(k) <= 1.0 + 1e-12  # (2, 1, n)
        k = np.clip(k, -1.0, 1.0)
        root = np.sqrt(1.0 - k * k)
        acos = np.arctan2(root, k)  # = arccos(k), consistent with root below
        q3 = np.concatenate([acos - phi, -acos - phi], axis=1)  # (2, 2, n)
        q3 = np.where(q3 < -np.pi, q3 + 2.0 * np.pi, q3)  # only -acos - phi can fall below -pi
        # cos, sin of q3 = +-acos(k) - phi without trigonometric calls
        elbow = np.array([1.0, -1.0])[None, :, None]
        c3 = k * np.cos(phi) + elbow * root * np.sin(phi)
        s3 = elbow * root * np.cos(phi) - k * np.sin(phi)
        # joint 2: the wrist centre d relative to joint 2 is Ry(q2) g(q3), so q2 = angle(g) - angle(d)
        gx = self.c3 * c3 + self.a2 * s3
        gz = self.c2 - self.c3 * s3 + self.a2 * c3
        g_norm, d_norm = np.sqrt(gx * gx + gz * gz), np.sqrt(dx * dx + dz * dz)
        gx, gz, ux, uz = gx / g_norm, gz / g_norm, dx / d_norm, dz / d_norm
        c2, s2 = gx * ux + gz * uz, gz * ux - gx * uz
        q2 = np.arctan2(s2, c2)

        # wrist: M = (Rz(q1) Ry(q2 + q3))^T R = Rx(q4) Ry(q5) Rx(q6); A = Rz(q1)^T R, rows A0, A1, A2
        a0 = [sign * (cf * r(0, j) + sf * r(1, j)) for j in range(3)]  # (2, 1, n) each
        a1 = [sign * (cf * r(1, j) - sf * r(0, j)) for j in range(2)]
        ct, st = c2 * c3 - s2 * s3, s2 * c3 + c2 * s3  # cos, sin of q2 + q3
        m00, m01, m02 = (ct * a0[j] - st * r(2, j) for j in range(3))
        m20, m21 = (st * a0[j] + ct * r(2, j) for j in range(2))
        m10, m11 = a1
        s5 = np.sqrt(m01 * m01 + m02 * m02)
        q5a = np.arctan2(s5, m00)
        q4a = np.arctan2(m10, -m20)
        # q6 from (Rx(q4) Ry(q5))^T M = Rx(q6): exact for the chosen q4, q5 even where s5 ~ 0
        h = np.sqrt(m10 * m10 + m20 * m20)
        flat = h == 0.0
        c4 = np.where(flat, 1.0, -m20 / np.where(flat, 1.0, h))
        s4 = np.where(flat, 0.0, m10 / np.where(flat, 1.0, h))
        n11 = c4 * m11 + s4 * m21
        n21 = s5 * m01 + m00 * (c4 * m21 - s4 * m11)
        q6a = np.arctan2(n21, n11)

        # (shoulder, elbow, wrist, joint, n); the flipped wrist (q4 + pi, -q5, q6 + pi) gives the same M
        out = np.empty((2, 2, 2, 6, n))
        out[:, :, :, 0] = np.stack([q1f, _half_turn(q1f)])[:, None, None]
        out[:, :, :, 1] = q2[:, :, None]
        out[:, :, :, 2] = q3[:, :, None]
        out[:, :, 0, 3], out[:, :, 1, 3] = q4a, _half_turn(q4a)
        out[:, :, 0, 4], out[:, :, 1, 4] = q5a, -q5a
        out[:, :, 0, 5], out[:, :, 1, 5] = q6a, _half_turn(q6a)
        if q_ref is not None:  # without one the principal values (nearest to zero) stand
            reference = np.ascontiguousarray(np.broadcast_to(check_joints(q_ref, "q_ref"), lead + (6,)).reshape(n, 6).T)
            for j in (3, 5):
                out[:, :, :, j] = self.nearest_equivalent(out[:, :, :, j], reference[j], j)
        valid = np.broadcast_to(reach[:, :, None], (2, 2, 2, n)).copy()
        for j in range(6):
            np.logical_and(valid, out[:, :, :, j] >= self.lower[j] - LIMIT_TOLERANCE, out=valid)
            np.logical_and(valid, out[:, :, :, j] <= self.upper[j] + LIMIT_TOLERANCE, out=valid)
        out += np.where(valid, 0.0, np.nan)[:, :, :, None]
        return np.moveaxis(out.reshape(8, 6, n), 2, 0).reshape(lead + (8, 6))

    def nearest_equivalent(self, angle: np.ndarray, reference: np.ndarray, joint: int) -> np.ndarray:
        """The 2 pi equivalents (...) rad of angles (...) nearest to reference (broadcast against angle)
        that lie inside joint `joint`'s limits (one turn back where the nearest lies outside)."""
        turn = 2.0 * np.pi
        best = angle + turn * np.round((reference - angle) / turn)
        low, high = self.lower[joint], self.upper[joint]
        best = np.where(best > high, best - turn, best)
        return np.where(best < low, best + turn, best)

    def tcp_ik(self, tcp_poses, q_ref=None) -> np.ndarray:
        """All solutions for TCP poses (..., 4, 4) m -> (..., 8, 6) rad (see `ik`)."""
        T = check_poses(tcp_poses, "TCP pose")
        return self.ik(T @ self.tool_inverse, q_ref)

    # ---------------------------------------------------------------- differential kinematics
    def jacobian(self, q, tcp: bool = False) -> np.ndarray:
        """Geometric Jacobian (..., 6, 6) in the base frame: rows vx, vy, vz (m/rad), wx, wy, wz; column i
        = (z_i x (p - o_i), z_i) with p the flange origin (or the TCP when tcp=True)."""
        frames = self.joint_frames(q)
        axes = np.stack([frames[..., i, :3, :3] @ _AXES[a] for i, a in enumerate(self.joint_axes)], axis=-1)
        origins = np.swapaxes(frames[..., :, :3, 3], -1, -2)  # (..., 3, 6)
        end = frames[..., 5, :, :] @ self.tool if tcp else frames[..., 5, :, :]
        lever = end[..., :3, 3, None] - origins
        linear = np.cross(axes, lever, axis=-2)
        return np.concatenate([linear, axes], axis=-2)

    def manipulability(self, q, tcp: bool = False) -> np.ndarray:
        """Yoshikawa's measure sqrt(det(J J^T)) = |det J| for this square Jacobian: (..., 6) -> (...)."""
        return np.abs(np.linalg.det(self.jacobian(q, tcp)))

    def condition(self, q, tcp: bool = False) -> np.ndarray:
        """Inverse condition number sigma_min / sigma_max of J in [0, 1]: (..., 6) -> (...)."""
        s = np.linalg.svd(self.jacobian(q, tcp), compute_uv=False)
        return s[..., -1] / s[..., 0]


def irb4600(tool=None) -> RobotModel:
    """The ABB IRB 4600-60/2.05 of shared/DESIGN.md with a spray-gun tool.

    tool: None (default gun, TCP 0.25 m along the flange x axis, same orientation), a (4, 4) flange -> TCP
    transform in metres, or a path to a file holding one (.npy or whitespace text). A missing file or a
    non-rigid matrix raises RobotError."""
    deg = np.pi / 180.0
    return RobotModel(
        name="ABB IRB 4600-60/2.05",
        joint_origins=np.array([[0.0, 0.0, 0.495], [0.175, 0.0, 0.0], [0.0, 0.0, 0.900],
                                [0.0, 0.0, 0.175], [0.960, 0.0, 0.0], [0.135, 0.0, 0.0]]),
        joint_axes=("z", "y", "y", "x", "y", "x"),
        lower=deg * np.array([-180.0, -90.0, -180.0, -400.0, -125.0, -400.0]),
        upper=deg * np.array([180.0, 150.0, 75.0, 400.0, 120.0, 400.0]),
        max_speed=deg * np.array([175.0, 175.0, 175.0, 250.0, 250.0, 360.0]),
        tool=load_tool(tool),
    )
