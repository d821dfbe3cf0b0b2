"""Column arrays -> the three signals events are detected from, vectorized over all frames at once.

* :func:`orientation_matrices`: wrist rotation matrices ``(N, 3, 3)`` from any profile format;
* :func:`approach_vectors`: unit approach vectors in the world frame (``R @ approach_axis``);
* :func:`gripper_closedness`: normalized closedness in ``[0, 1]`` (0 open, 1 closed);
* :func:`heights`: end-effector position projected on the profile's up axis.
"""

from __future__ import annotations

import numpy as np

from relabel.errors import ProfileError, SourceDatasetError
from relabel.profiles import GripperSpec, OrientationSpec, Profile
from steer_common import rotations as rot


def orientation_matrices(raw: np.ndarray, spec: OrientationSpec) -> np.ndarray:
    """Convert ``raw[:, spec.start:spec.stop]`` in ``spec.format`` to ``(N, 3, 3)`` rotation matrices.

    Quaternions are normalized; callers check norms first (:func:`orientation_problems`).
    """
    x = np.asarray(raw[:, spec.start : spec.stop], dtype=np.float64)
    fmt = spec.format
    if fmt == "quat_xyzw":
        return rot.quat_to_matrix(x)
    if fmt == "quat_wxyz":
        return rot.quat_to_matrix(rot.quat_wxyz_to_xyzw(x))
    if fmt == "axis_angle":
        return rot.axis_angle_to_matrix(x)
    if fmt == "euler":
        return rot.euler_to_matrix(x, spec.euler_order)
    if fmt == "matrix":
        return x.reshape(-1, 3, 3)
    if fmt == "rot6d":
        return rot.rot6d_to_matrix(x)
    raise ProfileError(f"unknown orientation format {fmt!r}")


def orientation_problems(raw: np.ndarray, spec: OrientationSpec) -> np.ndarray:
    """Per-frame boolean mask of unusable orientations: NaN/inf, or (quaternions) norm far from 1 or zero."""
    x = np.asarray(raw[:, spec.start : spec.stop], dtype=np.float64)
    bad = ~np.isfinite(x).all(axis=1)
    if spec.format.startswith("quat"):
        n = np.linalg.norm(np.nan_to_num(x), axis=1)
        bad |= np.abs(n - 1.0) > 0.05
    elif spec.format in ("matrix", "rot6d"):
        bad |= np.linalg.norm(np.nan_to_num(x), axis=1) < 1e-6
    return bad


def approach_vectors(matrices: np.ndarray, axis: tuple[float, float, float]) -> np.ndarray:
    """World-frame unit approach vectors ``R @ axis`` for ``(N, 3, 3)`` rotations."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    v = matrices @ a
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return v / np.where(n < 1e-12, 1.0, n)


def gripper_closedness(raw: np.ndarray, spec: GripperSpec) -> np.ndarray:
    """Normalized closedness ``(x - open) / (closed - open)`` clipped to ``[0, 1]`` (NaN stays NaN)."""
    x = np.asarray(raw, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    idx = list(spec.indices)
    if max(idx) >= x.shape[1]:
        raise ProfileError(f"gripper indices {idx} out of range for {spec.feature} (width {x.shape[1]})")
    sel = x[:, idx]
    if spec.reduce == "width":
        val = np.abs(sel).sum(axis=1)
    elif spec.reduce == "mean":
        val = sel.mean(axis=1)
    else:
        val = sel[:, 0]
    c = (val - spec.open_value) / (spec.closed_value - spec.open_value)
    return np.clip(c, 0.0, 1.0)


def heights(raw: np.ndarray | None, profile: Profile, n: int) -> np.ndarray:
    """End-effector height along ``profile.up_axis`` (zeros when the profile has no position)."""
    if raw is None or profile.position is None:
        return np.zeros(n)
    p = np.asarray(raw[:, profile.position.start : profile.position.stop], dtype=np.float64)
    if p.shape[1] != 3:
        raise ProfileError(f"position slice must have 3 values, got {p.shape[1]}")
    up = np.asarray(profile.up_axis, dtype=np.float64)
    return p @ (up / np.linalg.norm(up))


def require_finite(name: str, values: np.ndarray) -> None:
    """Raise :class:`SourceDatasetError` when a whole signal is NaN (the feature is empty or wrong)."""
    if values.size and not np.isfinite(values).any():
        raise SourceDatasetError(f"{name} is NaN everywhere: the profile points at an empty or wrong feature")
