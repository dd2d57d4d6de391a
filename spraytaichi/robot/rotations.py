"""Rotation matrix -> unit quaternion, with the component order in the name.

pybullet takes (x, y, z, w) (`quaternion_xyzw`); the trajectory CSV writes (w, x, y, z)
(`quaternion_wxyz`). The two are computed by different (equally exact) formulas, kept as they were so
that the numbers pybullet and the CSV see do not change.
"""

from __future__ import annotations

import numpy as np


def quaternion_xyzw(R: np.ndarray) -> list:
    """Unit quaternion [x, y, z, w] (4,) of a rotation matrix R (3, 3), the order pybullet takes.

    From the trace; near a half turn (w below 1e-6) from the largest diagonal entry instead."""
    w = np.sqrt(max(0.0, 1.0 + np.trace(R))) / 2.0
    if w > 1e-6:
        return [(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w]
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    q = np.zeros(4)
    q[i] = np.sqrt(max(0.0, 1.0 + R[i, i] - R[j, j] - R[k, k])) / 2.0
    q[j] = (R[j, i] + R[i, j]) / (4 * q[i])
    q[k] = (R[k, i] + R[i, k]) / (4 * q[i])
    q[3] = (R[k, j] - R[j, k]) / (4 * q[i])
    return list(q)


def quaternion_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) (4,) of a rotation matrix R (3, 3) (scipy's Rotation)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])
