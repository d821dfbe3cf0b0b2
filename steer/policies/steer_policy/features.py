"""Object-centric token features, computed the same way from dataset columns and from live observations.

All functions are vectorized numpy over a leading frame dimension ``N`` (no torch here).

Robot token (:data:`ROBOT_FEATURE_DIM` = 10): end-effector height (world z), end-effector orientation as the
first two columns of its rotation matrix (6), both finger positions (2) and the gripper opening (1).

Object token (:data:`OBJECT_FEATURE_DIM` = 17 per object): the object's position relative to the end
effector expressed in the end-effector frame (3) and in the world frame (3), its height (world z, 1), its
orientation relative to the end effector as a 6D rotation (6), its world up axis (3; upright vs lying), and
its distance to the end effector (1).

Optionally (:attr:`SteerPolicyConfig.midline_y`), one more object feature (18): which side of the robot's
midline the object stands on, ``tanh((y - midline_y) / 0.05)``. Which way a side grasp comes from depends on
it (the scripted operator approaches from the midline outwards), and nothing relative to the gripper tells
it reliably once the gripper has moved; saturating at +-1 a few centimetres off the midline, it says the side
without giving the network a position to memorize.

No feature holds a horizontal *world* position: what the demonstrator does depends on where things are
relative to the gripper, and absolute x/y let the network memorize training trajectories instead (measured:
validation loss rose while training loss fell, and rollouts drifted to where training objects had been). The object's *name* is not a feature here: the model adds the MiniLM
embedding of the name to each object token, so objects are identified by what they are called.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from steer.policies.steer_policy.errors import ObservationError
from steer_common.rotations import quat_to_matrix

ROBOT_FEATURE_DIM = 10
OBJECT_FEATURE_DIM = 17
#: Width (metres) over which the midline side feature turns from -1 to +1.
MIDLINE_WIDTH = 0.05


def object_feature_dim(midline_y: float | None) -> int:
    """Object feature width: 17, plus 1 with the midline side feature."""
    return OBJECT_FEATURE_DIM + (midline_y is not None)


def _rot6d(m: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotation matrices -> ``(..., 6)``: the first two columns, concatenated."""
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def robot_features(state: np.ndarray) -> np.ndarray:
    """``(N, 9)`` robot state (eef pos, eef quat xyzw, 2 finger positions) -> ``(N, 10)`` token features."""
    state = _checked_state(state)
    return _robot_features(state, quat_to_matrix(state[:, 3:7]))


def _checked_state(state: np.ndarray) -> np.ndarray:
    state = np.asarray(state, dtype=np.float64)
    if state.ndim != 2 or state.shape[1] != 9:
        raise ObservationError(
            f"robot state must be (N, 9) (eef pos, quat xyzw, 2 fingers), got {state.shape}"
        )
    return state


def _checked_objects(objects: np.ndarray, n: int) -> np.ndarray:
    objects = np.asarray(objects, dtype=np.float64)
    if objects.ndim != 3 or objects.shape[2] != 7 or objects.shape[0] != n:
        raise ObservationError(f"objects must be (N, K, 7) with N={n}, got {objects.shape}")
    return objects


def _robot_features(state: np.ndarray, r_eef: np.ndarray) -> np.ndarray:
    width = np.abs(state[:, 7:8]) + np.abs(state[:, 8:9])
    return np.concatenate([state[:, 2:3], _rot6d(r_eef), state[:, 7:9], width], axis=1).astype(np.float32)


def object_features(
    state: np.ndarray,
    objects: np.ndarray,
    midline_y: float | None = None,
) -> np.ndarray:
    """Per-object features relative to the end effector.

    Args:
        state: ``(N, 9)`` robot state (see :func:`robot_features`).
        objects: ``(N, K, 7)`` each object's world position and xyzw quaternion.
        midline_y: world y of the robot's midline, for the side feature; None leaves it out.

    Returns:
        ``(N, K, F)`` float32 features, ``F = object_feature_dim(midline_y)`` (module docstring).
    """
    state = _checked_state(state)
    objects = _checked_objects(objects, state.shape[0])
    r_eef = quat_to_matrix(state[:, 3:7])  # (N, 3, 3)
    r_obj = quat_to_matrix(objects[..., 3:7])  # (N, K, 3, 3)
    return _object_features(state, objects, r_eef, r_obj, midline_y)


def token_features(
    state: np.ndarray,
    objects: np.ndarray,
    midline_y: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(robot_features(state), object_features(state, objects, ...))``, the same values, with every
    rotation matrix computed in one call (what the policy runs at every step; see :func:`object_features`)."""
    state = _checked_state(state)
    objects = _checked_objects(objects, state.shape[0])
    rots = quat_to_matrix(np.concatenate([state[:, None, 3:7], objects[..., 3:7]], axis=1))
    r_eef, r_obj = rots[:, 0], rots[:, 1:]
    return _robot_features(state, r_eef), _object_features(state, objects, r_eef, r_obj, midline_y)


def _object_features(
    state: np.ndarray,
    objects: np.ndarray,
    r_eef: np.ndarray,
    r_obj: np.ndarray,
    midline_y: float | None,
) -> np.ndarray:
    eef_pos = state[:, None, :3]
    rel_world = objects[..., :3] - eef_pos
    rel_eef = np.einsum("nji,nkj->nki", r_eef, rel_world)  # R_eef^T (p_obj - p_eef)
    r_rel = np.einsum("nji,nkjl->nkil", r_eef, r_obj)  # R_eef^T R_obj
    up = r_obj[..., :, 2]
    dist = np.linalg.norm(rel_world, axis=-1, keepdims=True)
    parts = [rel_eef, rel_world, objects[..., 2:3], _rot6d(r_rel), up, dist]
    if midline_y is not None:
        parts.append(np.tanh((objects[..., 1:2] - midline_y) / MIDLINE_WIDTH))
    return np.concatenate(parts, axis=-1).astype(np.float32)


def split_environment_state(env_state: np.ndarray, n_objects: int) -> np.ndarray:
    """``(N, 7K)`` ``observation.environment_state`` -> ``(N, K, 7)``."""
    env_state = np.asarray(env_state)
    if env_state.shape[1] != 7 * n_objects:
        raise ObservationError(
            f"environment state has {env_state.shape[1]} values, expected 7 per object x {n_objects} objects"
        )
    return env_state.reshape(env_state.shape[0], n_objects, 7)


def object_names_from_features(names: list[str]) -> list[str]:
    """Object names from ``observation.environment_state`` dimension names (``pink_cup.pos.x`` -> ``pink cup``)."""
    out: list[str] = []
    for n in names:
        base = n.split(".")[0].replace("_", " ")
        if base not in out:
            out.append(base)
    return out


def observation_arrays(obs: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """A live :class:`sim_scenes.tabletop.TabletopEnv` observation -> ``(state (1, 9), objects (1, K, 7), names)``.

    Raises:
        ObservationError: a key the policy needs is missing (the message lists the keys present).
    """
    try:
        state = np.concatenate([obs["eef_pos"], obs["eef_quat"], obs["gripper_qpos"]])[None]
        objs = obs["objects"]
    except KeyError as exc:
        raise ObservationError(
            f"observation lacks {exc.args[0]!r}; it needs eef_pos, eef_quat, gripper_qpos and objects "
            f"(has {sorted(obs)})"
        ) from exc
    names = list(objs)
    if not names:
        raise ObservationError("observation has no objects; the policy needs at least one object pose")
    objects = np.stack([np.asarray(objs[n], dtype=np.float64) for n in names])[None]
    return state, objects, names
