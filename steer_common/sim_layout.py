"""Feature layout of the datasets our tabletop collector writes (the ``steer-sim`` relabel profile reads it).

- ``observation.state`` (9): end-effector position, end-effector quaternion (xyzw), two finger positions.
- ``observation.environment_state`` (7 per object): each object's position and xyzw quaternion, named
  ``<slug>.pos.x`` ... ``<slug>.quat.w`` with ``slug`` the object name with spaces as underscores
  (:func:`steer_common.files.slug`).
- ``action`` (7): OSC_POSE delta (translation, axis-angle rotation) and the gripper command (-1 open, +1 close).
"""

from __future__ import annotations

from typing import Any

from steer_common.files import slug

FPS = 20
ROBOT_TYPE = "panda"
GROUNDTRUTH_FILE = "groundtruth.jsonl"

STATE_NAMES: list[str] = [
    "eef_pos.x",
    "eef_pos.y",
    "eef_pos.z",
    "eef_quat.x",
    "eef_quat.y",
    "eef_quat.z",
    "eef_quat.w",
    "gripper_qpos.left",
    "gripper_qpos.right",
]
ACTION_NAMES: list[str] = ["dx", "dy", "dz", "drx", "dry", "drz", "gripper"]


def object_state_names(objects: list[str]) -> list[str]:
    """Names of the ``observation.environment_state`` dimensions for ``objects``, in order."""
    names = []
    for o in objects:
        names += [f"{slug(o)}.pos.{a}" for a in "xyz"] + [f"{slug(o)}.quat.{a}" for a in "xyzw"]
    return names


def sim_features(
    objects: list[str], cameras: dict[str, tuple[int, int, int]] | None = None, video: bool = True
) -> dict[str, Any]:
    """LeRobot feature spec for a dataset over ``objects`` with optional camera images ``{name: (h, w, 3)}``."""
    feats: dict[str, Any] = {
        "observation.state": {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": STATE_NAMES},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (7 * len(objects),),
            "names": object_state_names(objects),
        },
        "action": {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
    }
    for cam, shape in (cameras or {}).items():
        feats[f"observation.images.{cam}"] = {
            "dtype": "video" if video else "image",
            "shape": tuple(shape),
            "names": ["height", "width", "channels"],
        }
    return feats
