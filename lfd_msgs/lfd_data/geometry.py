"""Poses and unit quaternions, in ROS conventions.

A pose is a length-7 array ``(x, y, z, qx, qy, qz, qw)``; quaternions are ``(qx, qy, qz, qw)``
(Hamilton product, as geometry_msgs/Quaternion and tf2). All functions broadcast over leading
dimensions.
"""
from __future__ import annotations

import numpy as np

IDENTITY_QUAT = np.array([0.0, 0.0, 0.0, 1.0])
IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError("zero-norm quaternion")
    return q / n


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vector(s) v by unit quaternion(s) q."""
    q, v = np.asarray(q, float), np.asarray(v, float)
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Rotation matrix (3x3) -> unit quaternion with w >= 0 (Shepperd's method)."""
    m = np.asarray(m, float)
    if m.ndim > 2:
        return np.stack([matrix_to_quat(x) for x in m.reshape(-1, 3, 3)]).reshape(m.shape[:-2] + (4,))
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    q = quat_normalize(np.array(q))
    return q if q[3] >= 0 else -q


def quat_log(q: np.ndarray) -> np.ndarray:
    """Logarithmic map of unit quaternion(s) to rotation vector / 2 (so that exp(log(q)) = q)."""
    q = quat_normalize(q)
    v, w = q[..., :3], np.clip(q[..., 3], -1.0, 1.0)
    nv = np.linalg.norm(v, axis=-1)
    angle = np.arctan2(nv, w)
    scale = np.where(nv > 1e-12, angle / np.maximum(nv, 1e-300), 1.0)
    return v * scale[..., None]


def quat_exp(r: np.ndarray) -> np.ndarray:
    """Exponential map: r (half rotation vector) -> unit quaternion."""
    r = np.asarray(r, float)
    n = np.linalg.norm(r, axis=-1)
    s = np.where(n > 1e-12, np.sin(n) / np.maximum(n, 1e-300), 1.0)
    return np.concatenate([r * s[..., None], np.cos(n)[..., None]], axis=-1)


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (radians, in [0, pi]) between orientations a and b (sign-invariant)."""
    d = np.abs(np.sum(quat_normalize(a) * quat_normalize(b), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def quat_make_continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs along a quaternion sequence (T, 4) so that consecutive samples never jump hemisphere."""
    q = np.array(q, float)
    for t in range(1, len(q)):
        if np.dot(q[t], q[t - 1]) < 0:
            q[t] = -q[t]
    return q


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """The representative with w >= 0 (for features and comparisons)."""
    q = np.asarray(q, float)
    return np.where(q[..., 3:4] < 0, -q, q)


def pose_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b: pose b expressed in a's parent frame, where b is given in frame a."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    p = a[..., :3] + quat_rotate(a[..., 3:], b[..., :3])
    q = quat_multiply(a[..., 3:], b[..., 3:])
    return np.concatenate([p, q], axis=-1)


def pose_inverse(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, float)
    qi = quat_conjugate(a[..., 3:])
    return np.concatenate([-quat_rotate(qi, a[..., :3]), qi], axis=-1)


def pose_relative(frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Pose expressed in ``frame``: frame^-1 * pose."""
    return pose_compose(pose_inverse(frame), pose)


def point_in_frame(frame: np.ndarray, point: np.ndarray) -> np.ndarray:
    """A point given in the parent frame, expressed in ``frame``."""
    frame = np.asarray(frame, float)
    return quat_rotate(quat_conjugate(frame[..., 3:]), np.asarray(point, float) - frame[..., :3])


def pose_to_matrix(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, float)
    m = np.zeros(a.shape[:-1] + (4, 4))
    m[..., :3, :3] = quat_to_matrix(a[..., 3:])
    m[..., :3, 3] = a[..., :3]
    m[..., 3, 3] = 1.0
    return m


def matrix_to_pose(m: np.ndarray) -> np.ndarray:
    m = np.asarray(m, float)
    return np.concatenate([m[..., :3, 3], matrix_to_quat(m[..., :3, :3])], axis=-1)
