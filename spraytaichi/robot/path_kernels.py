"""Kernels of the relaxed path objectives and their derivatives w.r.t. the joint angles (thesis Sec. 5.8).

Every function works on m configurations q (m, 6) at once and returns per-sample values with their
derivatives (m, 6) (or (m, 4) for quaternions), which `bspline_path.SplineSamples.pull_back` spreads onto
the control points (the chain-rule separation of Sec. 5.8.2).

Differential kinematics used throughout: joint i turns about its axis z_i through its origin o_i (base
frame), so a point p carried by joint i moves with dp/dq_i = z_i x (p - o_i) and a frame carried by it
turns with angular velocity z_i; a unit quaternion phi of that frame changes by dphi/dq_i = 1/2 (0, z_i) phi.

- `arm_frames`: joint rotations, origins and axes of `RobotModel.frame_rotations_origins`;
- `condition_gradient`: w_c = sigma_min / sigma_max of the flange Jacobian and dw_c/dq from
  d sigma_k = u_k^T dJ v_k with the analytic derivative of the geometric Jacobian;
- `carried_frames`: frames X_j = F(q_j) G_j rigidly carried by the flange (the TCP, G = tool; the
  workpiece of Eq. 5.39, G = tool (P_T_T)^-1), with their position Jacobians;
- `quaternion_log_distance`: |log(a^-1 b)|^2 (Eq. 5.40) and its gradients w.r.t. a and b;
- `sign_consistent_mean`: the mean rotation of Eq. 5.43 and the signs chosen;
- `spray_direction_distance`: the rotational distance of the spray directions only (a symmetric spray
  cone, Sec. 5.9.1 / Fig. 5.21), with its gradient as a torque;
- `rotation_exp`, `left_jacobian`: the workpiece-pose chart of the combined mode (Sec. 5.9.1);
- `ArmClearance`: the clearance between the arm's proxy spheres and the workpiece (trilinear
  interpolation of the sphere proxy's distance grid) and the floor, with its analytic gradient.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

AXIS_COLUMN = {"x": 0, "y": 1, "z": 2}


def arm_frames(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R (m, 6, 3, 3), o (m, 6, 3), z (m, 6, 3)): joint frames after rotation, joint origins and joint
    axes in the base frame for q (m, 6)."""
    R, o = robot.frame_rotations_origins(q)
    z = np.stack([R[:, i, :, AXIS_COLUMN[a]] for i, a in enumerate(robot.joint_axes)], axis=1)
    return R, o, z


def jacobian_derivative(o: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The flange Jacobian J (m, 6, 6) (rows v, w; column j = (z_j x (p - o_j), z_j), p the flange
    origin) and dJ/dq_i (m, 6 (i), 6, 6). For i < j: d z_j = z_i x z_j, d(p - o_j) = z_i x (p - o_j); for
    i >= j: d z_j = 0, d(p - o_j) = z_i x (p - o_i)."""
    p = o[:, 5]
    lever = p[:, None, :] - o  # (m, 6, 3): p - o_j
    J = np.concatenate([np.cross(z, lever), z], axis=2).transpose(0, 2, 1)  # (m, 6 rows, 6 cols)
    zi, zj = z[:, :, None, :], z[:, None, :, :]  # (m, i, 1, 3), (m, 1, j, 3)
    dz = np.cross(zi, zj)  # (m, i, j, 3)
    lever_j = lever[:, None, :, :]
    dv_after = np.cross(dz, lever_j) + np.cross(zj, np.cross(zi, lever_j))
    dp = np.cross(z, lever)[:, :, None, :]  # (m, i, 1, 3): z_i x (p - o_i)
    dv_before = np.cross(zj, dp)
    after = (np.arange(6)[None, :] > np.arange(6)[:, None])[None, :, :, None]  # j > i
    dv = np.where(after, dv_after, dv_before)
    dw = np.where(after, dz, 0.0)
    dJ = np.concatenate([dv, dw], axis=3).transpose(0, 1, 3, 2)  # (m, i, rows, cols j)
    return J, dJ


def condition_gradient(robot, q: np.ndarray, gradient: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """w_c = sigma_min / sigma_max (m,) of the flange Jacobian at q (m, 6) and dw_c/dq (m, 6) (None without
    gradient)."""
    R, o, z = arm_frames(robot, q)
    if not gradient:
        S = np.linalg.svd(robot.jacobian_from_frames(R, o), compute_uv=False)
        return S[:, -1] / S[:, 0], None
    J, dJ = jacobian_derivative(o, z)
    U, S, Vt = np.linalg.svd(J)
    u_max, v_max = U[:, :, 0], Vt[:, 0, :]
    u_min, v_min = U[:, :, -1], Vt[:, -1, :]
    d_max = np.einsum("mr,mirc,mc->mi", u_max, dJ, v_max)
    d_min = np.einsum("mr,mirc,mc->mi", u_min, dJ, v_min)
    s_max, s_min = S[:, 0], S[:, -1]
    w = s_min / s_max
    dw = (d_min * s_max[:, None] - s_min[:, None] * d_max) / (s_max ** 2)[:, None]
    return w, dw


def carried_frames(R: np.ndarray, o: np.ndarray, z: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frames X (m, 4, 4) = F(q) G carried by the flange F = (R[:, 5], o[:, 5]) with constant offsets G
    (m, 4, 4) or (4, 4), and the Jacobian of their origins dX_o/dq (m, 3, 6) = z_i x (X_o - o_i)."""
    F = np.zeros((len(R), 4, 4))
    F[:, :3, :3], F[:, :3, 3], F[:, 3, 3] = R[:, 5], o[:, 5], 1.0
    X = F @ G
    Jp = np.cross(z, X[:, None, :3, 3] - o).transpose(0, 2, 1)
    return X, Jp


def quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (m, 4) (w, x, y, z) of rotation matrices R (m, 3, 3) (Shepperd's method, w >= 0
    where the trace branch is taken; the sign is arbitrary elsewhere)."""
    R = np.asarray(R, float)
    m = len(R)
    q = np.empty((m, 4))
    trace = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    diag = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    pick = np.where(trace > diag.max(axis=1), -1, diag.argmax(axis=1))
    t = pick == -1
    s = 2.0 * np.sqrt(np.maximum(1.0 + trace[t], 1e-300))
    q[t] = np.stack([0.25 * s, (R[t, 2, 1] - R[t, 1, 2]) / s, (R[t, 0, 2] - R[t, 2, 0]) / s,
                     (R[t, 1, 0] - R[t, 0, 1]) / s], axis=1)
    for i in range(3):
        sel = pick == i
        if not sel.any():
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        Rs = R[sel]
        s = 2.0 * np.sqrt(np.maximum(1.0 + Rs[:, i, i] - Rs[:, j, j] - Rs[:, k, k], 1e-300))
        row = np.empty((sel.sum(), 4))
        row[:, 0] = (Rs[:, k, j] - Rs[:, j, k]) / s
        row[:, 1 + i] = 0.25 * s
        row[:, 1 + j] = (Rs[:, j, i] + Rs[:, i, j]) / s
        row[:, 1 + k] = (Rs[:, k, i] + Rs[:, i, k]) / s
        q[sel] = row
    return q


def quaternion_rates(phi: np.ndarray, z: np.ndarray) -> np.ndarray:
    """dphi/dq_i (m, 6, 4) = 1/2 (0, z_i) phi for frames turning with the joint axes z (m, 6, 3)."""
    w, v = phi[:, None, 0], phi[:, None, 1:]
    dw = -0.5 * np.sum(z * v, axis=2)
    dv = 0.5 * (w[..., None] * z + np.cross(z, v))
    return np.concatenate([dw[..., None], dv], axis=2)


def quaternion_log_distance(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """f = |log(a^-1 b)|^2 (m,) for unit quaternions a, b (m, 4) (Eq. 5.40: the square of half the angle
    of the shortest rotation between them, sign invariant), with df/da, df/db (m, 4).

    psi = conj(a) b = (w, v); f = h^2 with h = atan2(|v|, |w|)."""
    a0, av, b0, bv = a[:, 0], a[:, 1:], b[:, 0], b[:, 1:]
    w = a0 * b0 + np.sum(av * bv, axis=1)
    v = a0[:, None] * bv - b0[:, None] * av - np.cross(av, bv)
    nu = np.linalg.norm(v, axis=1)
    aw = np.abs(w)
    h = np.arctan2(nu, aw)
    n2 = nu ** 2 + aw ** 2
    sign = np.where(w >= 0, 1.0, -1.0)
    ratio = np.where(nu > 1e-12, h / np.where(nu > 1e-12, nu, 1.0), 1.0 / np.maximum(aw, 1e-300))
    g0 = -2.0 * h * nu * sign / n2
    gv = (2.0 * ratio * aw / n2)[:, None] * v
    da = np.concatenate([(g0 * b0 + np.sum(gv * bv, axis=1))[:, None],
                         g0[:, None] * bv - b0[:, None] * gv - np.cross(bv, gv)], axis=1)
    db = np.concatenate([(g0 * a0 - np.sum(gv * av, axis=1))[:, None],
                         g0[:, None] * av + a0[:, None] * gv - np.cross(gv, av)], axis=1)
    return h ** 2, da, db


def spray_direction_distance(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """f = (gamma / 2)^2 (m,) with gamma the angle between unit spray directions a and b (m, 3) (the scale of
    |log(phi_E^-1 phi_T)|^2 for a pure tilt, the turn about the spray axis left free), and the torque
    tau (m, 3) = -(gamma / (2 sin gamma)) (a x b): turning a with angular velocity w_a changes f by
    tau . w_a, turning b with w_b by -tau . w_b."""
    cross = np.cross(a, b)
    s = np.linalg.norm(cross, axis=1)
    gamma = np.arctan2(s, np.sum(a * b, axis=1))
    ratio = np.where(s > 1e-12, gamma / np.where(s > 1e-12, s, 1.0), 1.0)  # gamma / sin gamma, 1 at 0
    return 0.25 * gamma ** 2, -0.5 * ratio[:, None] * cross


def skew(r: np.ndarray) -> np.ndarray:
    """[r]_x (3, 3): skew(r) @ p = r x p."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def rotation_exp(r: np.ndarray) -> np.ndarray:
    """Exp(r) (3, 3): the rotation by |r| rad about r (3,) (Rodrigues)."""
    theta = float(np.linalg.norm(r))
    K = skew(r)
    if theta < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + math.sin(theta) / theta * K + (1.0 - math.cos(theta)) / theta ** 2 * K @ K


def left_jacobian(r: np.ndarray) -> np.ndarray:
    """J_l(r) (3, 3) of SO(3): d Exp(r) Exp(r)^T = [J_l(r) dr]_x, so a change dr of the rotation vector turns
    Exp(r) R0 with angular velocity J_l(r) dr (base frame)."""
    theta = float(np.linalg.norm(r))
    K = skew(r)
    if theta < 1e-6:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return (np.eye(3) + (1.0 - math.cos(theta)) / theta ** 2 * K
            + (theta - math.sin(theta)) / theta ** 3 * K @ K)


def sign_consistent_mean(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mean rotation of Eq. 5.43: (mean (4,), signs (m,) of +-1, partial sum s (4,)). Each quaternion
    joins the running sum with the sign that makes its inner product with the sum non-negative."""
    signs = np.ones(len(phi))
    total = phi[0].copy()
    for j in range(1, len(phi)):
        if float(total @ phi[j]) < 0.0:
            signs[j] = -1.0
        total += signs[j] * phi[j]
    return total / np.linalg.norm(total), signs, total


def rotation_spread(phi: np.ndarray, weights: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """F_a,wr = sum_j |log(phi_j^-1 phi_bar)|^2 Delta t_j (Eq. 5.40, phi_bar of Eq. 5.43) and dF/dphi_j (m, 4),
    the mean's own dependence on every phi_j included; also returns phi_bar (4,)."""
    mean, signs, total = sign_consistent_mean(phi)
    f, da, db = quaternion_log_distance(phi, np.broadcast_to(mean, phi.shape))
    g_mean = (weights[:, None] * db).sum(axis=0)
    projected = (g_mean - mean * (mean @ g_mean)) / np.linalg.norm(total)
    grad = weights[:, None] * da + signs[:, None] * projected[None]
    return float(weights @ f), grad, mean


def translation_spread(points: np.ndarray, weights: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """F_a,wt = sum_j |o_j - o_bar|^2 Delta t_j (Eq. 5.41) with o_bar the Delta t-weighted mean of Eq. 5.42;
    dF/do_j (m, 3) (the mean's derivative drops out: the weighted deviations sum to zero); o_bar (3,)."""
    mean = weights @ points / weights.sum()
    dev = points - mean
    return float(weights @ np.sum(dev ** 2, axis=1)), 2.0 * weights[:, None] * dev, mean


@dataclass
class ArmClearance:
    """Clearance d(q) (m) of the arm's proxy spheres (`sphere_proxy.SphereClearance`: spheres fixed in the
    joint frames, a distance grid of the workpiece) to the workpiece and, for links 2..6 and the gun, to
    the floor z = 0 of the base frame; the smallest over all spheres, minus the proxy's margin.

    The workpiece distance is the trilinear interpolation of the grid (differentiable inside a cell);
    each sphere's clearance is capped at `cap` m, and outside the grid it is the cap (the grid extends
    0.5 m beyond the part, so a sphere of radius r + margin < 0.5 m - cap has more than the cap at the
    grid's border, and the cap is continuous there);
    `min` picks one sphere, whose gradient is the gradient of d (the min is differentiable almost
    everywhere, which is what L-BFGS-B needs)."""

    links: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    grid_origin: np.ndarray
    spacing: float
    distance: np.ndarray
    margin: float
    cap: float = 0.1

    @classmethod
    def from_proxy(cls, proxy, cap: float = 0.1) -> ArmClearance:
        return cls(np.asarray(proxy.links), np.asarray(proxy.centres, float), np.asarray(proxy.radii, float),
                   np.asarray(proxy.grid_origin, float), float(proxy.spacing), np.asarray(proxy.distance, float),
                   float(proxy.margin), cap)

    def grid_distance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Trilinear distance (...) m and its gradient (..., 3) at points (..., 3) in the workpiece frame;
        outside the grid inf with zero gradient."""
        shape = np.array(self.distance.shape)
        u = (points - self.grid_origin) / self.spacing
        inside = np.all((u >= 0) & (u <= shape - 1), axis=-1)
        i0 = np.clip(np.floor(u), 0, shape - 2).astype(np.int64)
        f = np.clip(u - i0, 0.0, 1.0)
        value = np.zeros(points.shape[:-1])
        grad = np.zeros(points.shape)
        D = self.distance
        for corner in range(8):
            bits = np.array([(corner >> 2) & 1, (corner >> 1) & 1, corner & 1])
            idx = i0 + bits
            d = D[idx[..., 0], idx[..., 1], idx[..., 2]]
            factors = np.where(bits == 1, f, 1.0 - f)
            value += d * factors.prod(axis=-1)
            for a in range(3):
                others = np.prod(np.delete(factors, a, axis=-1), axis=-1)
                grad[..., a] += d * others * (1.0 if bits[a] else -1.0) / self.spacing
        value = np.where(inside, value, np.inf)
        grad[~inside] = 0.0
        return value, grad

    def clearance(self, robot, q: np.ndarray, workpiece: np.ndarray, moving: bool,
                  gradient: bool = True, pose_gradient: bool = False) -> tuple:
        """d (m,) m and dd/dq (m, 6) for configurations q (m, 6) with the workpiece at poses (m, 4, 4) or (4, 4)
        in the base frame. moving: the workpiece is carried by the flange (Eq. 5.39), so a sphere point p
        seen from the workpiece moves with dp_P/dq_i = R_P^T (z_i x (p - o_i)) ([joint i moves the sphere]
        - 1); a fixed workpiece leaves only the first part.

        pose_gradient (fixed workpiece): also dd/d(pose) (m, 6), the derivative w.r.t. a translation dt (m)
        of the workpiece and a turn with angular velocity w (base frame) about its origin
        (dR_P = [w]_x R_P): the local point R_P^T (p - o_P) gives dd/dt = -g and dd/dw = g x (p - o_P),
        g the distance gradient in the base frame (the floor term does not depend on the workpiece)."""
        R, o, z = arm_frames(robot, q)
        m = len(q)
        W = np.broadcast_to(np.asarray(workpiece, float), (m, 4, 4))
        links = self.links
        # sphere centres in the base frame (m, s, 3)
        p = np.empty((m, len(links), 3))
        base = links < 0
        p[:, base] = self.centres[base]
        moved = ~base
        Rl = R[:, links[moved]]  # (m, s', 3, 3)
        p[:, moved] = np.einsum("msij,sj->msi", Rl, self.centres[moved]) + o[:, links[moved]]
        RP, oP = W[:, :3, :3], W[:, :3, 3]
        local = np.einsum("mji,msj->msi", RP, p - oP[:, None])  # R_P^T (p - o_P)
        dist, dgrad = self.grid_distance(local)
        work = dist - self.radii - self.margin  # (m, s)
        capped = work >= self.cap
        work = np.where(capped, self.cap, work)
        dgrad[capped] = 0.0
        floor = np.where(links >= 1, p[:, :, 2] - self.radii, np.inf)
        use_floor = floor < work
        both = np.minimum(work, floor)
        pick = np.argmin(both, axis=1)
        rows = np.arange(m)
        d = both[rows, pick]
        if not gradient:
            return (d, None, None) if pose_gradient else (d, None)
        ps = p[rows, pick]  # (m, 3)
        link = links[pick]
        carried = np.arange(6)[None, :] <= link[:, None]  # (m, 6): joint i moves the sphere
        lever = np.cross(z, ps[:, None, :] - o)  # (m, 6, 3): z_i x (p - o_i)
        floor_pick = use_floor[rows, pick]
        g_world = np.einsum("mij,mj->mi", RP, dgrad[rows, pick])  # R_P grad, base frame
        factor = carried.astype(float) - (1.0 if moving else 0.0)
        d_work = factor * np.einsum("mij,mj->mi", lever, g_world)
        d_floor = carried * lever[:, :, 2]
        dq = np.where(floor_pick[:, None], d_floor, d_work)
        if not pose_gradient:
            return d, dq
        d_pose = np.concatenate([-g_world, np.cross(g_world, ps - oP)], axis=1)
        d_pose[floor_pick] = 0.0
        return d, dq, d_pose


def collision_kernel(d: np.ndarray, d0: float, eps: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """L_col of Eq. 5.21, -log(d + eps), for clearances d >= d0 (m), continued below d0 by its second-order
    Taylor polynomial at d0 (a smooth, convex penalty of the penetration depth that keeps a slope back to
    the free space where the barrier itself is undefined). Returns (value, derivative) (m,)."""
    d = np.asarray(d, float)
    a = d0 + eps
    x = d - d0
    low = d < d0
    value = np.where(low, -np.log(a) - x / a + 0.5 * x * x / a ** 2, -np.log(np.where(low, 1.0, d) + eps))
    slope = np.where(low, -1.0 / a + x / a ** 2, -1.0 / (np.where(low, 1.0, d) + eps))
    return value, slope
