"""Success and state checks on a :class:`~sim_scenes.tabletop.TabletopEnv` (from simulator state, not learned).

Each task kind has one checker; they read the live simulation, so call them right after the last step.
"""

from __future__ import annotations

import numpy as np

from sim_scenes.tabletop import TABLE_TOP_Z, TabletopEnv
from steer_common.rotations import quat_to_matrix

UPRIGHT_COS = np.cos(np.deg2rad(25))
LYING_COS = np.cos(np.deg2rad(60))


def up_axis(env: TabletopEnv, name: str) -> np.ndarray:
    return quat_to_matrix(env.object_pose(name)[3:])[:, 2]


def is_upright(env: TabletopEnv, name: str) -> bool:
    """The object's up axis is within 25 degrees of vertical."""
    return bool(up_axis(env, name)[2] > UPRIGHT_COS)


def is_lying(env: TabletopEnv, name: str) -> bool:
    """The object's up axis is within 30 degrees of horizontal."""
    return bool(abs(up_axis(env, name)[2]) < LYING_COS)


def on_table(env: TabletopEnv, name: str, tol: float = 0.02) -> bool:
    """Resting on the table: its centre is at its resting height (upright or lying) and it is not held."""
    geom = env.geometry[name]
    z = env.object_pose(name)[2]
    rest = TABLE_TOP_Z + (geom.height / 2 if is_upright(env, name) else geom.radius)
    return bool(abs(z - rest) < tol and not env.is_grasped(name))


def lifted(env: TabletopEnv, name: str, min_height: float = 0.05) -> bool:
    """Held in the gripper at least ``min_height`` above where it started."""
    z0 = env.initial_poses[name][2]
    return bool(env.is_grasped(name) and env.object_pose(name)[2] - z0 > min_height)


def near(env: TabletopEnv, name: str, other: str, max_gap: float = 0.10) -> bool:
    """The gap between the two objects' footprints is at most ``max_gap`` metres."""
    d = np.linalg.norm(env.object_pose(name)[:2] - env.object_pose(other)[:2])
    return bool(d - env.geometry[name].radius - env.geometry[other].radius < max_gap)


def balls_in_cup(env: TabletopEnv, cup: str) -> int:
    """How many balls are inside the cup's cylinder."""
    pose = env.object_pose(cup)
    rot = quat_to_matrix(pose[3:])
    geom = env.geometry[cup]
    local = (env.ball_positions() - pose[:3]) @ rot  # ball positions in the cup frame
    inside = (np.linalg.norm(local[:, :2], axis=1) < geom.radius) & (np.abs(local[:, 2]) < geom.height / 2)
    return int(inside.sum())


def poured(env: TabletopEnv, cup: str) -> bool:
    """The pouring goal: no ball left in the cup and the cup upright on the table."""
    return balls_in_cup(env, cup) == 0 and is_upright(env, cup) and on_table(env, cup)


def moved(env: TabletopEnv, name: str) -> float:
    """How far (metres) the object has moved since reset."""
    return float(np.linalg.norm(env.object_pose(name)[:3] - env.initial_poses[name][:3]))


def task_success(env: TabletopEnv, kind: str, obj: str, obj2: str | None = None) -> bool:
    """Success of an original task kind (``pick``, ``knock_over``, ``place_upright``, ``move_near``, ``pour``)."""
    if kind == "pick":
        return lifted(env, obj)
    if kind == "knock_over":
        return is_lying(env, obj) and on_table(env, obj)
    if kind == "place_upright":
        return is_upright(env, obj) and on_table(env, obj)
    if kind == "move_near":
        return near(env, obj, obj2) and on_table(env, obj) and moved(env, obj) > 0.03
    if kind == "pour":
        return poured(env, obj)
    raise ValueError(f"no checker for task kind {kind!r}")
