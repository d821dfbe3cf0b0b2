"""Rotation conversions, vectorized over leading dimensions.

Conventions: quaternions are ``xyzw`` unless a function says otherwise (robosuite and RT-1 use xyzw; MuJoCo
uses wxyz). Rotation matrices act on column vectors (``v_world = R @ v_body``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: The sides a side grasp can come from, as the robot sees the table (:func:`approach_side`).
SIDES: tuple[str, ...] = ("left", "right")


def quat_xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """Reorder ``(..., 4)`` quaternions from xyzw to wxyz."""
    q = np.asarray(q)
    return np.concatenate([q[..., 3:4], q[..., :3]], axis=-1)


def quat_wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Reorder ``(..., 4)`` quaternions from wxyz to xyzw."""
    q = np.asarray(q)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def quat_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """Convert ``(..., 4)`` xyzw quaternions (normalized here) to ``(..., 3, 3)`` rotation matrices."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Convert ``(..., 3, 3)`` rotation matrices to ``(..., 4)`` xyzw quaternions with ``w >= 0``."""
    m = np.asarray(m, dtype=np.float64)
    batch = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    out = np.empty((m.shape[0], 4))
    tr = np.trace(m, axis1=1, axis2=2)
    # Pick the numerically largest of w, x, y, z per matrix (Shepperd's method).
    diag = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    k = np.argmax(diag, axis=1)
    for i in range(m.shape[0]):
        r = m[i]
        if k[i] == 0:
            s = np.sqrt(1.0 + tr[i]) * 2
            out[i] = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
        elif k[i] == 1:
            s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            out[i] = [0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
        elif k[i] == 2:
            s = np.sqrt(1.0 - r[0, 0] + r[1, 1] - r[2, 2]) * 2
            out[i] = [(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
        else:
            s = np.sqrt(1.0 - r[0, 0] - r[1, 1] + r[2, 2]) * 2
            out[i] = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s]
    out *= np.where(out[:, 3:4] < 0, -1.0, 1.0)
    return out.reshape(batch + (4,))


def axis_angle_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Convert ``(..., 3)`` rotation vectors (axis times angle, radians) to rotation matrices (Rodrigues)."""
    v = np.asarray(rotvec, dtype=np.float64)
    theta = np.linalg.norm(v, axis=-1, keepdims=True)
    axis = v / np.where(theta < 1e-12, 1.0, theta)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(v.shape[:-1] + (3, 3))
    t = theta[..., None]
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + np.sin(t) * k + (1 - np.cos(t)) * (k @ k)


def matrix_to_axis_angle(m: np.ndarray) -> np.ndarray:
    """Convert rotation matrices to ``(..., 3)`` rotation vectors."""
    return quat_to_axis_angle(matrix_to_quat(m))


def quat_to_axis_angle(q_xyzw: np.ndarray) -> np.ndarray:
    """Convert ``(..., 4)`` xyzw quaternions to rotation vectors with angle in ``[0, pi]``."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = q * np.where(q[..., 3:4] < 0, -1.0, 1.0)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    angle = 2 * np.arctan2(s, q[..., 3:4])
    return q[..., :3] / np.where(s < 1e-12, 1.0, s) * angle


_AXES = {"x": 0, "y": 1, "z": 2}


def _elementary(axis: str, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    if axis == "x":
        rows = [one, zero, zero, zero, c, -s, zero, s, c]
    elif axis == "y":
        rows = [c, zero, s, zero, one, zero, -s, zero, c]
    else:
        rows = [c, -s, zero, s, c, zero, zero, zero, one]
    return np.stack(rows, axis=-1).reshape(angle.shape + (3, 3))


def euler_to_matrix(angles: np.ndarray, order: str = "xyz") -> np.ndarray:
    """Convert ``(..., 3)`` Euler angles to rotation matrices.

    ``order`` is a scipy-style sequence: lowercase (``"xyz"``) means extrinsic rotations about the fixed
    world axes, applied first to last (roll-pitch-yaw as in DROID/Bridge is ``"xyz"``); uppercase (``"XYZ"``)
    means intrinsic rotations about the moving body axes.
    """
    a = np.asarray(angles, dtype=np.float64)
    if len(order) != 3 or order.lower().strip("xyz") != "" or not (order.islower() or order.isupper()):
        raise ValueError(f"Euler order must be three of x/y/z, all lower or all upper case; got {order!r}")
    mats = [_elementary(ax.lower(), a[..., i]) for i, ax in enumerate(order)]
    if order.islower():  # extrinsic: R = R3 @ R2 @ R1
        return mats[2] @ mats[1] @ mats[0]
    return mats[0] @ mats[1] @ mats[2]


def rot6d_to_matrix(r6: np.ndarray) -> np.ndarray:
    """Convert ``(..., 6)`` 6D rotations (first two matrix columns, Zhou et al.) to matrices by Gram-Schmidt."""
    r = np.asarray(r6, dtype=np.float64)
    a1, a2 = r[..., 0:3], r[..., 3:6]
    b1 = a1 / np.linalg.norm(a1, axis=-1, keepdims=True)
    a2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    b2 = a2 / np.linalg.norm(a2, axis=-1, keepdims=True)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def quat_multiply(a_xyzw: np.ndarray, b_xyzw: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of xyzw quaternions (rotation ``b`` first, then ``a``)."""
    a, b = np.asarray(a_xyzw, dtype=np.float64), np.asarray(b_xyzw, dtype=np.float64)
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def approach_side(
    approach: Sequence[float], left_axis: Sequence[float] = (0.0, 1.0, 0.0), min_cos: float = 0.5
) -> str | None:
    """The side a hand pointing along ``approach`` comes from: ``"left"``, ``"right"``, or None if neither.

    A hand travelling against ``left_axis`` (the robot's left, unit or not) comes from the left. The
    direction is judged in the horizontal plane the left axis lies in (its component along world z is
    dropped, so a side approach tilted down reads the same as a level one): None when the approach's
    horizontal part is within ``acos(min_cos)`` (60 degrees) of straight ahead or behind, or vanishes (a
    top-down approach).
    """
    ax, ay, _ = (float(v) for v in approach)
    lx, ly, _ = (float(v) for v in left_axis)
    h, ln = math.hypot(ax, ay), math.hypot(lx, ly)
    if h < 1e-6 or ln < 1e-9:
        return None
    c = (ax * lx + ay * ly) / (h * ln)
    if c <= -min_cos:
        return "left"
    if c >= min_cos:
        return "right"
    return None
