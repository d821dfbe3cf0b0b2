"""Training data of the STEER policy: a dataset's columns read once, as arrays over samples.

The parquet shards are read column-wise with :mod:`steer_common.lerobot_io` (never per-frame
``__getitem__``); token features for every frame are computed once, vectorized (:mod:`.features`).

Labels:

- ``dense``: each frame's task in the relabeled dataset (``steer relabel`` writes the dense instruction,
  "grasp the pink cup from the side", as the frame's task);
- ``original``: the episode's coarse task ("pick pink cup"): from ``steer/segments.jsonl`` of a relabeled
  dataset (which records each episode's original task), or the frames' own task in a dataset that was never
  relabeled. This is the RT-1-style baseline.

Several datasets train as one (:func:`merge_training_data`): their episodes are renumbered one after another,
their instruction vocabularies merged, and the split draws from all of them. They must record the same
objects in the same order.

Termination targets come from the label runs: within an episode, the last ``done_window`` frames of each run
of one instruction are "done"; the first ``done_window`` frames of the *next* run, paired with the finished
instruction, are extra "done" samples (their actions are not trained).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from steer.policies.steer_policy.configuration_steer_policy import LABEL_KINDS
from steer.policies.steer_policy.errors import TrainingDataError
from steer.policies.steer_policy.features import (
    object_names_from_features,
    split_environment_state,
    token_features,
)
from steer_common.errors import DatasetIOError
from steer_common.lerobot_io import episode_bounds, open_layout, read_columns
from steer_common.rotations import matrix_to_axis_angle, quat_to_matrix

SEGMENTS_REL = "steer/segments.jsonl"


@dataclass
class TrainingData:
    """Everything training needs, as arrays over samples (a sample is a frame paired with an instruction).

    Attributes:
        robot: ``(F, R)`` robot features per frame.
        objects: ``(F, K, O)`` object features per frame.
        actions: ``(F, 7)`` recorded actions.
        episode: ``(F,)`` episode index of each frame.
        object_names: the ``K`` object names.
        vocabulary: instruction texts, indexed by ``sample_instr``.
        sample_frame, sample_instr, sample_done, sample_act: per-sample frame index, instruction index,
            termination target and whether the action is trained.
    """

    robot: np.ndarray
    objects: np.ndarray
    actions: np.ndarray
    episode: np.ndarray
    object_names: list[str]
    vocabulary: list[str]
    sample_frame: np.ndarray
    sample_instr: np.ndarray
    sample_done: np.ndarray
    sample_act: np.ndarray


def _original_tasks(root: Path) -> dict[int, str] | None:
    path = root / SEGMENTS_REL
    if not path.is_file():
        return None
    out: dict[int, str] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            row = json.loads(line)
            out[int(row["episode_index"])] = str(row["task"])
    return out


#: Turn (radians, about 6 degrees) within which a frame before a close counts as at the closing pose
#: (:func:`extend_close_labels`).
CLOSE_TURN = 0.1


def extend_close_labels(
    actions: np.ndarray,
    state: np.ndarray,
    episode: np.ndarray,
    instr: np.ndarray,
    radius: float,
    turn: float = CLOSE_TURN,
    gripper_threshold: float = 0.0,
) -> tuple[np.ndarray, int]:
    """Label "close" the open frames just before each close whose hand is already at the closing pose.

    The demonstrator moves in at a few millimetres per step and closes the moment it is within 4 mm of its
    grasp point, so at the grasp pose one frame says "close" and the frames a step or two away say "open and
    advance": the network's close probability there is about 0.3, and a hand that stops a centimetre off, or
    a little past the point (never demonstrated), is told to keep its fingers open (pouring seeds 1011 and
    4009: the hand at the grasp point for 250 steps, p(close) 0.03). Walking back from each open-to-close
    label change, within the episode and the instruction run, every frame whose end effector is within
    ``radius`` metres and ``turn`` radians of its pose at the close gets the close label; the walk stops at
    the first frame outside. The arm labels are unchanged (the hand still advances while the fingers close).

    Args:
        actions: ``(F, 7)`` recorded actions; column 6 is the gripper (``> gripper_threshold`` is close).
        state: ``(F, 9)`` robot state (eef position, xyzw quaternion, fingers).
        episode, instr: ``(F,)`` episode and instruction index per frame.
        radius: metres; 0 returns the actions unchanged.

    Returns:
        ``(actions with the extended labels (a copy), frames relabeled)``.
    """
    actions = np.array(actions, copy=True)
    if radius <= 0:
        return actions, 0
    closed = actions[:, 6] > gripper_threshold
    onsets = np.flatnonzero(closed[1:] & ~closed[:-1] & (episode[1:] == episode[:-1])) + 1
    rot = quat_to_matrix(state[:, 3:7])
    close_value = float(actions[closed, 6].max()) if closed.any() else 1.0
    relabeled = 0
    for i in onsets.tolist():
        j = i - 1
        while j >= 0 and episode[j] == episode[i] and instr[j] == instr[i] and not closed[j]:
            near = np.linalg.norm(state[j, :3] - state[i, :3]) <= radius
            if not (near and np.linalg.norm(matrix_to_axis_angle(rot[j].T @ rot[i])) <= turn):
                break
            actions[j, 6] = close_value
            relabeled += 1
            j -= 1
    return actions, relabeled


def load_training_data(
    dataset: str | Path,
    labels: str,
    done_window: int = 2,
    midline_y: float | None = None,
    close_radius: float = 0.0,
) -> TrainingData:
    """Read a dataset's columns and build the samples for ``labels`` (module docstring); ``close_radius``
    extends the gripper's close labels backwards (:func:`extend_close_labels`).

    Raises:
        TrainingDataError: the dataset is missing or incomplete, lacks a needed column, is not relabeled
            (for ``dense``), or has no record of its original tasks (for ``original``).
    """
    if labels not in LABEL_KINDS:
        raise TrainingDataError(f"--labels must be one of {', '.join(LABEL_KINDS)}, got {labels!r}")
    try:
        layout = open_layout(dataset)
    except DatasetIOError as exc:
        raise TrainingDataError(str(exc)) from exc
    root = Path(dataset)
    env_names = layout.feature_names("observation.environment_state")
    if not env_names:
        raise TrainingDataError(
            f"{root} has no named observation.environment_state feature; the state policy needs object poses "
            "(record with `steer collect`)"
        )
    names = object_names_from_features(env_names)
    cols = ["episode_index", "task_index", "observation.state", "observation.environment_state", "action"]
    parts: dict[str, list[np.ndarray]] = {c: [] for c in cols}
    for path in layout.data_files:
        try:
            data = read_columns(path, cols)
        except DatasetIOError as exc:
            raise TrainingDataError(str(exc)) from exc
        for c in cols:
            parts[c].append(data[c])
    arr = {c: np.concatenate(v) for c, v in parts.items()}
    order = np.argsort(arr["episode_index"], kind="stable")  # shards are episode-ordered; be safe
    arr = {c: v[order] for c, v in arr.items()}
    episode = arr["episode_index"].astype(np.int64)
    frame_text = _frame_texts(root, layout, labels, episode, arr["task_index"].astype(np.int64))
    vocabulary = sorted(set(frame_text))
    vid = {t: i for i, t in enumerate(vocabulary)}
    instr = np.array([vid[t] for t in frame_text], dtype=np.int64)

    state = arr["observation.state"].astype(np.float64)
    objects = split_environment_state(arr["observation.environment_state"], len(names))
    robot, objs = token_features(state, objects, midline_y)
    samples = _samples(episode, instr, done_window)
    if samples[0].size == 0:
        raise TrainingDataError(f"{root} has no frames")
    return TrainingData(
        robot,
        objs,
        extend_close_labels(arr["action"], state, episode, instr, close_radius)[0].astype(np.float32),
        episode,
        names,
        vocabulary,
        *samples,
    )


def _frame_texts(root: Path, layout, labels: str, episode: np.ndarray, task_idx: np.ndarray) -> list[str]:
    """Every frame's instruction for ``labels``: its own task (dense), or its episode's original task."""
    relabeled = "language_persistent" in layout.features or (root / SEGMENTS_REL).is_file()
    if labels == "dense":
        if not relabeled:
            raise TrainingDataError(
                f"{root} is not relabeled (no language columns, no {SEGMENTS_REL}); dense labels need "
                f"`steer relabel {root} {root}_steer` first, or pass --labels original"
            )
        return [layout.tasks[int(t)] for t in task_idx]
    if not relabeled:
        return [layout.tasks[int(t)] for t in task_idx]
    originals = _original_tasks(root)
    if originals is None:
        raise TrainingDataError(
            f"{root} is relabeled but has no {SEGMENTS_REL} recording the original tasks; train the "
            "baseline on the source dataset instead"
        )
    missing = sorted(set(np.unique(episode).tolist()) - set(originals))
    if missing:
        raise TrainingDataError(f"{SEGMENTS_REL} has no original task for episodes {missing[:5]}")
    return [originals[int(e)] for e in episode]


def _samples(
    episode: np.ndarray, instr: np.ndarray, done_window: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(frame, instr, done, act)`` of every sample: each frame with its own instruction, then, after each
    instruction run but the episode's last, the next ``done_window`` frames with the finished instruction
    (done, action not trained)."""
    s_frame, s_instr, s_done, s_act = [], [], [], []
    _, starts, stops = episode_bounds(episode)
    for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
        ids = instr[a:b]
        cut = np.concatenate(([0], np.flatnonzero(np.diff(ids)) + 1, [b - a]))
        done = np.zeros(b - a, dtype=np.float32)
        for r0, r1 in zip(cut[:-1], cut[1:], strict=True):
            done[max(r0, r1 - done_window) : r1] = 1.0
            if r1 < b - a:  # the frames just after the run, with the finished instruction
                extra = np.arange(r1, min(r1 + done_window, b - a))
                s_frame.append(a + extra)
                s_instr.append(np.full(extra.size, ids[r0]))
                s_done.append(np.ones(extra.size, dtype=np.float32))
                s_act.append(np.zeros(extra.size, dtype=bool))
        s_frame.append(np.arange(a, b))
        s_instr.append(ids)
        s_done.append(done)
        s_act.append(np.ones(b - a, dtype=bool))
    if not s_frame:
        return (np.zeros(0, dtype=np.int64),) * 4  # type: ignore[return-value]
    return np.concatenate(s_frame), np.concatenate(s_instr), np.concatenate(s_done), np.concatenate(s_act)


def merge_training_data(parts: list[TrainingData], roots: list[str] | None = None) -> TrainingData:
    """Concatenate datasets' samples into one :class:`TrainingData` (module docstring).

    Episodes are renumbered so that each part's come after the previous part's; the vocabulary is the sorted
    union, every part's instruction indices remapped into it.

    Raises:
        TrainingDataError: the parts record different objects (names or order); ``roots`` name them.
    """
    if len(parts) == 1:
        return parts[0]
    roots = roots or [f"dataset {i}" for i in range(len(parts))]
    for part, root in zip(parts[1:], roots[1:], strict=True):
        if part.object_names != parts[0].object_names:
            raise TrainingDataError(
                f"{root} records the objects {part.object_names}, {roots[0]} records {parts[0].object_names}; "
                "datasets trained together must come from the same scene (same objects, same order)"
            )
    vocabulary = sorted({t for part in parts for t in part.vocabulary})
    vid = {t: i for i, t in enumerate(vocabulary)}
    episodes, sample_frame, sample_instr = [], [], []
    frame_offset = episode_offset = 0
    for part in parts:
        remap = np.array([vid[t] for t in part.vocabulary], dtype=np.int64)
        episodes.append(part.episode + episode_offset)
        sample_frame.append(part.sample_frame + frame_offset)
        sample_instr.append(remap[part.sample_instr])
        frame_offset += len(part.episode)
        episode_offset += int(part.episode.max()) + 1 if len(part.episode) else 0
    return TrainingData(
        robot=np.concatenate([p.robot for p in parts]),
        objects=np.concatenate([p.objects for p in parts]),
        actions=np.concatenate([p.actions for p in parts]),
        episode=np.concatenate(episodes),
        object_names=parts[0].object_names,
        vocabulary=vocabulary,
        sample_frame=np.concatenate(sample_frame),
        sample_instr=np.concatenate(sample_instr),
        sample_done=np.concatenate([p.sample_done for p in parts]),
        sample_act=np.concatenate([p.sample_act for p in parts]),
    )


def split_episodes(episodes: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Seeded split of the unique episodes into ``(train, val)``; val is non-empty when there are >= 2 episodes
    and ``val_fraction > 0``, and never takes every episode."""
    uniq = np.unique(episodes)
    rng = np.random.default_rng(seed)
    perm = rng.permutation(uniq)
    n_val = (
        0
        if uniq.size < 2 or val_fraction <= 0
        else min(uniq.size - 1, max(1, round(val_fraction * uniq.size)))
    )
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def action_range(actions: np.ndarray) -> tuple[list[float], list[float]]:
    """Symmetric per-dimension bin range from the 0.5/99.5 percentiles (a zero action is a bin centre)."""
    q = np.quantile(np.abs(actions[:, :6].astype(np.float64)), 0.995, axis=0)
    m = np.maximum(q * 1.05, 1e-3)
    return (-m).tolist(), m.tolist()
