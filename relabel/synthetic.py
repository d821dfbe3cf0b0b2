"""Synthetic demonstrations with known events, written as real LeRobot datasets (for tests and the bench).

Trajectories follow the layout of our sim collector (``steer-sim`` profile): fps 20, ``observation.state`` =
eef_pos(3) + eef_quat xyzw(4) + finger qpos(2), ``observation.environment_state`` = object pos(3) + quat(4),
``action`` = (dx, dy, dz, drx, dry, drz, gripper) with the gripper ``-1`` open / ``+1`` close. The approach axis
is the eef ``+z``; reorientation rotates about the finger axis while held (side <-> top-down), as our
demonstrators do. Each episode's ground truth is returned (and written to ``groundtruth.jsonl``) in the
collector's sidecar format, so the scorer can be checked end to end.

Episode recipe (frames at 20 fps): approach 25, close 6, lift 16, [reorient 24], [transport 16], lower 14,
open 4, retreat 10; ``pick`` holds 10 frames after the lift and ends held.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from relabel import templates
from steer_common import rotations as rot
from steer_common import sim_layout as layout

__all__ = ["Cycle", "default_episode_mix", "make_episode", "sim_features", "write_dataset"]

APPROACH_THETA = {"side": 0.0, "diagonal": 45.0, "top-down": 90.0}  # degrees below the horizon
A, C, L, R, M, D, O, E, H = 25, 6, 16, 24, 16, 14, 4, 10, 10  # noqa: E741  (phase lengths, see the docstring)


def sim_features(objects: list[str], image_shape: tuple[int, int, int] | None = None) -> dict[str, Any]:
    """LeRobot feature spec of our sim layout for ``objects`` (optionally with one video camera)."""
    return layout.sim_features(objects, {"agentview": image_shape} if image_shape is not None else None)


def _matrix(theta_deg: np.ndarray, yaw: float) -> np.ndarray:
    """Wrist rotations whose +z (approach) is ``(cos t, 0, -sin t)`` rotated by ``yaw`` about world z."""
    t = np.radians(theta_deg)
    a = np.stack([np.cos(t), np.zeros_like(t), -np.sin(t)], axis=-1)
    f = np.broadcast_to(np.array([0.0, 1.0, 0.0]), a.shape)
    x = np.cross(f, a)
    m = np.stack([x, f, a], axis=-1)
    cz, sz = np.cos(yaw), np.sin(yaw)
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    return rz @ m


@dataclass
class Cycle:
    """One grasp-release cycle of a synthetic episode."""

    kind: str  # pick | knock_over | place_upright | move_near
    approach: str = "side"


Z_TABLE, Z_UP = 0.85, 0.95  # end-effector heights at the object and lifted


@dataclass
class _Track:
    """The per-frame targets of an episode being built, phase by phase, and its ground-truth events."""

    theta: list[float] = field(default_factory=list)  # approach angle below the horizon, degrees
    z: list[float] = field(default_factory=list)
    grip: list[float] = field(default_factory=list)  # the gripper action, -1 open / +1 close
    width: list[float] = field(default_factory=list)  # finger opening
    held: list[bool] = field(default_factory=list)
    segments: list[dict[str, Any]] = field(default_factory=list)
    grasps: list[int] = field(default_factory=list)
    releases: list[int] = field(default_factory=list)

    def add(
        self,
        n: int,
        theta: float | Callable[[int], float],
        z: float | Callable[[int], float],
        grip: float,
        width: float | Callable[[int], float],
        held: bool,
    ) -> None:
        """Append ``n`` frames; a callable value is called with the frame's index ``j`` in the phase."""
        for j in range(n):
            self.theta.append(theta(j) if callable(theta) else theta)
            self.z.append(z(j) if callable(z) else z)
            self.grip.append(grip)
            self.width.append(width(j) if callable(width) else width)
            self.held.append(held)

    def segment(self, label: str, start: int, instruction: str, **extra: Any) -> None:
        """Record the ground-truth segment ``[start, now)``."""
        self.segments.append(
            {"label": label, "start": start, "end": len(self.theta), "instruction": instruction, **extra}
        )


def _add_cycle(
    track: _Track, cyc: Cycle, last: bool, seg_start: int, obj: str, place_near: str | None
) -> int:
    """Append one cycle's frames (see the module docstring's recipe) and ground truth; returns where the next
    cycle's grasp segment starts."""
    if cyc.kind == "knock_over":
        th0, th1 = APPROACH_THETA["side"], APPROACH_THETA["top-down"]
    elif cyc.kind == "place_upright":
        th0, th1 = APPROACH_THETA["top-down"], APPROACH_THETA["side"]
    else:
        th0 = th1 = APPROACH_THETA[cyc.approach]
    name = {90.0: "top-down", 45.0: "diagonal", 0.0: "side"}[th0]
    z_start = track.z[-1] if track.z else Z_UP
    track.add(A, th0, lambda j: z_start + (Z_TABLE - z_start) * (j + 1) / A, -1.0, 0.08, False)  # approach
    track.grasps.append(len(track.theta))
    track.add(C, th0, Z_TABLE, 1.0, lambda j: 0.08 - 0.03 * (j + 1) / C, True)  # close
    track.segment("grasp", seg_start, templates.grasp_instruction(obj, name), approach=name)
    t = len(track.theta)
    track.add(L, th0, lambda j: Z_TABLE + (Z_UP - Z_TABLE) * (j + 1) / L, 1.0, 0.05, True)
    track.segment("lift", t, templates.lift_instruction(obj))
    t = len(track.theta)
    if cyc.kind == "pick":
        track.add(H, th0, Z_UP, 1.0, 0.05, True)  # hold, still the lift
        track.segments[-1]["end"] = len(track.theta)
        return len(track.theta)
    if th0 != th1:
        track.add(
            R, lambda j: th0 + (th1 - th0) * (0.5 - 0.5 * np.cos(np.pi * (j + 1) / R)), Z_UP, 1.0, 0.05, True
        )
        direction = "horizontal" if th1 > th0 else "vertical"
        track.segment("reorient", t, templates.reorient_instruction(obj, direction), direction=direction)
        t = len(track.theta)
    if cyc.kind == "move_near":
        track.add(M, th1, Z_UP, 1.0, 0.05, True)  # transport
    track.add(D, th1, lambda j: Z_UP + (Z_TABLE - Z_UP) * (j + 1) / D, 1.0, 0.05, True)  # lower
    track.releases.append(len(track.theta))
    track.add(O, th1, Z_TABLE, -1.0, lambda j: 0.05 + 0.03 * (j + 1) / O, False)  # open
    if last:
        track.add(E, th1, lambda j: Z_TABLE + (Z_UP - Z_TABLE) * (j + 1) / E, -1.0, 0.08, False)  # retreat
    track.segment("place", t, templates.place_instruction(obj, place_near))
    return len(track.theta)


def _arrays(
    track: _Track, yaw: float, rng: np.random.Generator, flicker: bool
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The episode's ``state``, ``env`` and ``action`` arrays (with sensor noise) and its wrist rotations."""
    T = len(track.theta)
    mats = _matrix(np.asarray(track.theta) + rng.normal(0, 0.3, T), yaw)
    quat = rot.matrix_to_quat(mats)
    pos = np.stack(
        [0.1 * np.cos(yaw) * np.ones(T), 0.1 * np.sin(yaw) * np.ones(T), np.asarray(track.z)], axis=-1
    ) + rng.normal(0, 0.0005, (T, 3))
    w = np.asarray(track.width)
    state = np.concatenate([pos, quat, w[:, None] / 2, -w[:, None] / 2], axis=1)
    g = np.asarray(track.grip)
    if flicker:
        g[A // 2] = 1.0
    action = np.zeros((T, 7))
    action[1:, :3] = np.diff(pos, axis=0)
    action[:, 6] = g
    env = np.zeros((T, 7))
    env[:, :3] = np.where(np.asarray(track.held)[:, None], pos - [0, 0, 0.02], [0.1, 0.0, 0.83])
    env[:, 6] = 1.0
    arrays = {"state": state, "env": env, "action": action}
    return {k: v.astype(np.float32) for k, v in arrays.items()}, mats


def make_episode(
    cycles: list[Cycle],
    obj: str = "pink cup",
    obj2: str | None = None,
    *,
    rng: np.random.Generator | None = None,
    flicker: bool = False,
    yaw: float | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Build one episode: arrays ``state (T, 9)``, ``env (T, 7)``, ``action (T, 7)`` and its ground truth.

    ``knock_over`` reorients side -> top-down ("to be horizontal"), ``place_upright`` top-down -> side ("to be
    vertical"); their ``approach`` is implied. ``flicker`` adds a 1-frame close blip during the first approach.
    ``yaw``: the heading of the approaches about world z (radians); None draws one in ``[-0.3, 0.3]``.
    """
    rng = rng or np.random.default_rng(0)
    kind = cycles[0].kind
    if kind == "move_near" and obj2 is None:
        obj2 = "blue bowl"
    # the relabeler names the target in every place of a "move X near Y" episode (the task is cycle 0's)
    place_near = obj2 if kind == "move_near" else None
    yaw = float(rng.uniform(-0.3, 0.3)) if yaw is None else yaw
    track = _Track()
    seg_start = 0
    for ci, cyc in enumerate(cycles):
        seg_start = _add_cycle(track, cyc, ci + 1 == len(cycles), seg_start, obj, place_near)
    T = len(track.theta)
    if track.segments and track.segments[-1]["end"] != T:
        track.segments[-1]["end"] = T
    arrays, mats = _arrays(track, yaw, rng, flicker)
    approach_vec = mats[track.grasps[0]] @ np.array([0.0, 0.0, 1.0])
    first = cycles[0]
    first_approach = {"knock_over": "side", "place_upright": "top-down"}.get(first.kind, first.approach)
    gt = {
        "task": templates.original_task(kind, obj, obj2 if kind == "move_near" else None),
        "kind": kind,
        "object": obj,
        "object2": obj2 if kind == "move_near" else None,
        "approach": first_approach,
        "approach_vector": [round(float(v), 5) for v in approach_vec],
        "length": T,
        "segments": track.segments,
        "grasp_frames": track.grasps,
        "release_frames": track.releases,
    }
    return arrays, gt


def default_episode_mix(n: int, seed: int = 0) -> list[list[Cycle]]:
    """A repeatable mix of the four task kinds, approaches and a few two-cycle episodes."""
    rng = np.random.default_rng(seed)
    kinds: list[list[Cycle]] = []
    for i in range(n):
        r = i % 6
        if r == 0:
            kinds.append([Cycle("pick", str(rng.choice(["top-down", "side", "diagonal"])))])
        elif r == 1:
            kinds.append([Cycle("knock_over")])
        elif r == 2:
            kinds.append([Cycle("place_upright")])
        elif r == 3:
            kinds.append([Cycle("move_near", str(rng.choice(["top-down", "side", "diagonal"])))])
        elif r == 4:
            kinds.append([Cycle("move_near", "side"), Cycle("pick", "top-down")])
        else:
            kinds.append([Cycle("knock_over"), Cycle("place_upright")])
    return kinds


def write_dataset(
    root: str | Path,
    episodes: list[list[Cycle]] | None = None,
    *,
    n_episodes: int = 6,
    obj: str = "pink cup",
    seed: int = 0,
    image_shape: tuple[int, int, int] | None = None,
    flicker: bool = False,
    repo_id: str = "local/steer_synthetic",
    yaws: list[float] | None = None,
) -> list[dict[str, Any]]:
    """Write a real LeRobot v3 dataset through ``LeRobotDataset.create``/``add_frame``/``save_episode``.

    ``yaws``: per episode, the heading of its approaches about world z (:func:`make_episode`; radians, 0 =
    along +x); None draws a small one per episode.

    Returns the ground truth per episode (also written to ``<root>/groundtruth.jsonl``).
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    episodes = episodes or default_episode_mix(n_episodes, seed)
    rng = np.random.default_rng(seed)
    ds = LeRobotDataset.create(
        repo_id,
        root=str(root),
        fps=20,
        features=sim_features([obj], image_shape),
        robot_type="panda",
        use_videos=image_shape is not None,
    )
    truths: list[dict[str, Any]] = []
    for ei, cycles in enumerate(episodes):
        yaw = yaws[ei] if yaws is not None else None
        arrays, gt = make_episode(cycles, obj, rng=rng, flicker=flicker, yaw=yaw)
        T = arrays["state"].shape[0]
        for i in range(T):
            frame: dict[str, Any] = {
                "observation.state": arrays["state"][i],
                "observation.environment_state": arrays["env"][i],
                "action": arrays["action"][i],
                "task": gt["task"],
            }
            if image_shape is not None:
                img = np.zeros(image_shape, dtype=np.uint8)
                img[..., 0] = (i * 7) % 255
                img[..., 1] = int(arrays["state"][i, 2] * 200) % 255
                frame["observation.images.agentview"] = img
            ds.add_frame(frame)
        ds.save_episode()
        truths.append({"episode_index": ei, **gt})
    ds.finalize()
    with open(Path(root) / "groundtruth.jsonl", "w") as f:
        for t in truths:
            f.write(json.dumps(t) + "\n")
    return truths
