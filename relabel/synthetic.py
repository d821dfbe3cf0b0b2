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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from relabel import templates
from steer_common import rotations as rot
from steer_common import sim_layout as layout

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


def _quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Vectorized rotation matrix -> xyzw quaternion (valid away from 180-degree rotations is not assumed)."""
    m = np.asarray(m, dtype=np.float64)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    q = np.empty(m.shape[:-2] + (4,))
    # choose the largest of w, x, y, z per matrix
    cand = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    k = np.argmax(cand, axis=-1)
    for case in range(4):
        sel = k == case
        if not sel.any():
            continue
        r = m[sel]
        if case == 0:
            s = np.sqrt(1.0 + tr[sel]) * 2
            q[sel] = np.stack(
                [
                    (r[:, 2, 1] - r[:, 1, 2]) / s,
                    (r[:, 0, 2] - r[:, 2, 0]) / s,
                    (r[:, 1, 0] - r[:, 0, 1]) / s,
                    s / 4,
                ],
                axis=-1,
            )
        elif case == 1:
            s = np.sqrt(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2]) * 2
            q[sel] = np.stack(
                [
                    s / 4,
                    (r[:, 0, 1] + r[:, 1, 0]) / s,
                    (r[:, 0, 2] + r[:, 2, 0]) / s,
                    (r[:, 2, 1] - r[:, 1, 2]) / s,
                ],
                axis=-1,
            )
        elif case == 2:
            s = np.sqrt(1.0 - r[:, 0, 0] + r[:, 1, 1] - r[:, 2, 2]) * 2
            q[sel] = np.stack(
                [
                    (r[:, 0, 1] + r[:, 1, 0]) / s,
                    s / 4,
                    (r[:, 1, 2] + r[:, 2, 1]) / s,
                    (r[:, 0, 2] - r[:, 2, 0]) / s,
                ],
                axis=-1,
            )
        else:
            s = np.sqrt(1.0 - r[:, 0, 0] - r[:, 1, 1] + r[:, 2, 2]) * 2
            q[sel] = np.stack(
                [
                    (r[:, 0, 2] + r[:, 2, 0]) / s,
                    (r[:, 1, 2] + r[:, 2, 1]) / s,
                    s / 4,
                    (r[:, 1, 0] - r[:, 0, 1]) / s,
                ],
                axis=-1,
            )
    return q * np.where(q[..., 3:4] < 0, -1.0, 1.0)


@dataclass
class Cycle:
    """One grasp-release cycle of a synthetic episode."""

    kind: str  # pick | knock_over | place_upright | move_near
    approach: str = "side"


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
    """
    rng = rng or np.random.default_rng(0)
    if cycles[0].kind == "move_near" and obj2 is None:
        obj2 = "blue bowl"
    # the relabeler names the target in every place of a "move X near Y" episode (the task is cycle 0's)
    place_near = obj2 if cycles[0].kind == "move_near" else None
    yaw = float(rng.uniform(-0.3, 0.3)) if yaw is None else yaw
    theta: list[float] = []
    z: list[float] = []
    grip: list[float] = []
    width: list[float] = []
    held: list[bool] = []
    segments: list[dict[str, Any]] = []
    grasps: list[int] = []
    releases: list[int] = []
    t = 0
    z_table, z_up = 0.85, 0.95
    seg_start = 0
    first_approach = None
    for ci, cyc in enumerate(cycles):
        last = ci + 1 == len(cycles)
        if cyc.kind == "knock_over":
            th0, th1 = APPROACH_THETA["side"], APPROACH_THETA["top-down"]
        elif cyc.kind == "place_upright":
            th0, th1 = APPROACH_THETA["top-down"], APPROACH_THETA["side"]
        else:
            th0 = th1 = APPROACH_THETA[cyc.approach]
        name = {90.0: "top-down", 45.0: "diagonal", 0.0: "side"}[th0]
        first_approach = first_approach or name
        z_start = z[-1] if z else z_up
        # approach: descend to the table
        for j in range(A):
            theta.append(th0)
            z.append(z_start + (z_table - z_start) * (j + 1) / A)
            grip.append(-1.0)
            width.append(0.08)
            held.append(False)
        grasps.append(len(theta))
        for j in range(C):
            theta.append(th0)
            z.append(z_table)
            grip.append(1.0)
            width.append(0.08 - 0.03 * (j + 1) / C)
            held.append(True)
        t = len(theta)
        segments.append(
            {
                "label": "grasp",
                "start": seg_start,
                "end": t,
                "instruction": templates.grasp_instruction(obj, name),
                "approach": name,
            }
        )
        for j in range(L):
            theta.append(th0)
            z.append(z_table + (z_up - z_table) * (j + 1) / L)
            grip.append(1.0)
            width.append(0.05)
            held.append(True)
        segments.append(
            {"label": "lift", "start": t, "end": len(theta), "instruction": templates.lift_instruction(obj)}
        )
        t = len(theta)
        if cyc.kind == "pick":
            for _ in range(H):
                theta.append(th0)
                z.append(z_up)
                grip.append(1.0)
                width.append(0.05)
                held.append(True)
            segments[-1]["end"] = len(theta)
            seg_start = len(theta)
            continue
        if th0 != th1:
            for j in range(R):
                s = 0.5 - 0.5 * np.cos(np.pi * (j + 1) / R)
                theta.append(th0 + (th1 - th0) * s)
                z.append(z_up)
                grip.append(1.0)
                width.append(0.05)
                held.append(True)
            direction = "horizontal" if th1 > th0 else "vertical"
            segments.append(
                {
                    "label": "reorient",
                    "start": t,
                    "end": len(theta),
                    "instruction": templates.reorient_instruction(obj, direction),
                    "direction": direction,
                }
            )
            t = len(theta)
        if cyc.kind == "move_near":
            for _ in range(M):
                theta.append(th1)
                z.append(z_up)
                grip.append(1.0)
                width.append(0.05)
                held.append(True)
        for j in range(D):
            theta.append(th1)
            z.append(z_up + (z_table - z_up) * (j + 1) / D)
            grip.append(1.0)
            width.append(0.05)
            held.append(True)
        releases.append(len(theta))
        for j in range(O):
            theta.append(th1)
            z.append(z_table)
            grip.append(-1.0)
            width.append(0.05 + 0.03 * (j + 1) / O)
            held.append(False)
        place_end = len(theta) if not last else None
        if last:
            for j in range(E):
                theta.append(th1)
                z.append(z_table + (z_up - z_table) * (j + 1) / E)
                grip.append(-1.0)
                width.append(0.08)
                held.append(False)
        end = len(theta) if last else place_end
        segments.append(
            {
                "label": "place",
                "start": t,
                "end": end,
                "instruction": templates.place_instruction(obj, place_near),
            }
        )
        seg_start = end
    T = len(theta)
    if segments and segments[-1]["end"] != T:
        segments[-1]["end"] = T
    th = np.asarray(theta) + rng.normal(0, 0.3, T)
    mats = _matrix(th, yaw)
    quat = _quat_from_matrix(mats)
    pos = np.stack(
        [0.1 * np.cos(yaw) * np.ones(T), 0.1 * np.sin(yaw) * np.ones(T), np.asarray(z)], axis=-1
    ) + rng.normal(0, 0.0005, (T, 3))
    w = np.asarray(width)
    state = np.concatenate([pos, quat, w[:, None] / 2, -w[:, None] / 2], axis=1)
    g = np.asarray(grip)
    if flicker:
        g[A // 2] = 1.0
    action = np.zeros((T, 7))
    action[1:, :3] = np.diff(pos, axis=0)
    action[:, 6] = g
    env = np.zeros((T, 7))
    env[:, :3] = np.where(np.asarray(held)[:, None], pos - [0, 0, 0.02], [0.1, 0.0, 0.83])
    env[:, 6] = 1.0
    kind = cycles[0].kind
    task = templates.original_task(kind, obj, obj2 if kind == "move_near" else None)
    approach_vec = mats[grasps[0]] @ np.array([0.0, 0.0, 1.0])
    gt = {
        "task": task,
        "kind": kind,
        "object": obj,
        "object2": obj2 if kind == "move_near" else None,
        "approach": first_approach,
        "approach_vector": [round(float(v), 5) for v in approach_vec],
        "length": T,
        "segments": segments,
        "grasp_frames": grasps,
        "release_frames": releases,
    }
    arrays = {
        "state": state.astype(np.float32),
        "env": env.astype(np.float32),
        "action": action.astype(np.float32),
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


__all__ = ["Cycle", "default_episode_mix", "make_episode", "rot", "sim_features", "write_dataset"]
