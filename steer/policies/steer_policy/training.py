"""Training of the STEER state policy (what ``steer train`` runs).

Data: the parquet shards are read column-wise with :mod:`steer_common.lerobot_io` (never per-frame
``__getitem__``); token features for every frame are computed once, vectorized (:mod:`.features`).

Labels:

- ``dense``: each frame's task in the relabeled dataset (``steer relabel`` writes the dense instruction,
  "grasp the pink cup from the side", as the frame's task);
- ``original``: the episode's coarse task ("pick pink cup"): from ``steer/segments.jsonl`` of a relabeled
  dataset (which records each episode's original task), or the frames' own task in a dataset that was never
  relabeled. This is the RT-1-style baseline.

Several datasets (``steer train --dataset A B``) train as one: their episodes are renumbered one after
another, their instruction vocabularies merged, and the split draws from all of them (e.g. DAgger: the
expert's own demonstrations plus the ones recorded after a learner's roll-ins, ``steer collect
--rollin-policy``). They must record the same objects in the same order.

Termination targets come from the label runs: within an episode, the last ``done_window`` frames of each run
of one instruction are "done"; the first ``done_window`` frames of the *next* run, paired with the finished
instruction, are extra "done" samples (their actions are not trained).

Runs are seeded and deterministic: the episode split, the batch sampler (its own ``torch.Generator``),
initialization and dropout all derive from ``seed``. Every ``save_every`` steps (and at the end, or on Ctrl-C
or SIGTERM after the current step) the checkpoint directory gets the inference files (:func:`save_pretrained`) and one
``train_state.pt`` with model, optimizer, RNG states and history, each written to a temporary file and moved
into place with ``os.replace``. ``resume`` continues from ``train_state.pt``; the result is bit-identical to a
run that was never interrupted.
"""

from __future__ import annotations

import copy
import json
import math
import re
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from steer.policies.steer_policy.configuration_steer_policy import LABEL_KINDS, SteerPolicyConfig
from steer.policies.steer_policy.errors import (
    TrainingConfigError,
    TrainingDataError,
    TrainingResumeError,
)
from steer.policies.steer_policy.features import (
    object_names_from_features,
    split_environment_state,
    token_features,
)
from steer_common.errors import DatasetIOError
from steer_common.lerobot_io import episode_bounds, open_layout, read_columns
from steer_common.rotations import matrix_to_axis_angle, quat_to_matrix

TRAIN_STATE_FILE = "train_state.pt"
CURVE_FILE = "training_curve.png"
LOG_FILE = "train_log.json"
SEGMENTS_REL = "steer/segments.jsonl"


@dataclass
class TrainConfig:
    """Options of one training run (``steer train``).

    Attributes:
        dataset: LeRobot v3 dataset root (relabeled by ``steer relabel`` for ``dense`` labels), or a list of
            roots trained as one (:func:`merge_training_data`).
        out: checkpoint directory to write.
        labels: ``dense`` or ``original``.
        steps: optimizer steps in total.
        batch_size: samples per step.
        lr: peak learning rate (linear warmup, cosine decay to 10%).
        warmup: warmup steps.
        weight_decay: AdamW weight decay.
        seed: seed of everything random.
        val_fraction: fraction of episodes held out for validation (at least one when there are two or more).
        eval_every: validation interval in steps.
        val_samples: the validations before the last use a fixed subset of at most this many validation
            samples, drawn once from ``seed`` (so every point of the curve is measured on the same samples);
            the last step's validation, what ``train_log.json`` reports, uses all of them. On the shipped
            recipe's first 10,000 steps (68,097 validation samples) validating all of them every 250 steps
            made the run 848 s instead of 672 s with 20,000 (session 25, the same data and VM); the default
            5000 (session 37) leaves the curve's points where they were at a quarter of their cost. 0
            validates on all of them every time. None of these changes the trained weights.
        save_every: checkpoint interval in steps.
        resume: continue from ``out/train_state.pt``.
        name_augment: probability that a training sample's instruction names its object by a paraphrase
            (entity-level augmentation, :func:`relabel.templates.training_name_forms`: "mug", "pink
            object", "small pink cup"); object tokens keep the scene names. 0 turns it off.
        side_augment: probability that a grasp instruction naming its side ("grasp the pink cup from the left
            side", ``steer relabel --name-sides``) is given as the plain "from the side" instead
            (:func:`relabel.templates.without_side`), so a policy trained on named sides still follows the
            plain command, choosing a side itself. Applied before the name paraphrase; no effect on data
            without named sides.
        name_swap: probability that a training sample's objects are renamed to made-up names
            (:func:`relabel.templates.swap_names`: "orange bottle", "gray jar"), distinct within the sample:
            the object its instruction acts on (as for ``name_augment``) in the instruction and its token
            alike, and every object the instruction does not mention in its token. The policy then learns to
            find the object named by matching names rather than by knowing the training objects', and what to
            do with objects it knows only by their poses (as it knows objects never demonstrated). Applied
            after the paraphrase, to instructions that still carry the scene name. 0 (default) off.
        pointer_loss: weight of a cross-entropy term that teaches the target pointer (the network's
            attention from the instruction to the object names) the object each sample's instruction aims
            at (:func:`aimed_at`: the destination of "place the pink cup near the blue bowl", else the
            object acted on); without it the pointer learns only from the actions, too slowly to match
            names it was never shown. 0 (default) off.
        ema_decay: keep an exponential moving average of the weights with this decay per step (the
            effective decay ramps up as ``min(ema_decay, (1 + step) / (10 + step))``); validation and the
            saved inference weights are the average, ``train_state.pt`` keeps both. 0 turns it off.
        balance: rebalance the batches over instruction *kinds* (the instruction with its object's name
            taken out, :func:`instruction_kinds`: "reorient the {obj} to be vertical"): each training sample is
            drawn with probability proportional to ``count(kind) ** -balance``. 0 is the plain uniform
            sampler over samples; 1 gives every kind the same share of the batches.
        policy: network sizes (the action range and feature sizes are filled in from the data).
        init: warm start: a checkpoint directory (``steer train``'s ``--out``) whose weights, action bins
            and input normalization the run starts from and keeps, so more data continues a trained policy
            instead of training a new one. Its feature options (``midline_y``, ``bearing_from``) and head
            (``arm_modes``, ``chunk``) must be the ones of ``policy``, and its labels ``labels``.
        close_radius: extend every gripper close backwards in time (:func:`extend_close_labels`): the
            open-labeled frames just before a close whose hand is within this many metres (and
            :data:`CLOSE_TURN` radians) of where the demonstrator closed are labeled "close" too. 0 (default)
            keeps the recorded labels.
        close_threshold: the gripper-close probability written into the checkpoint's config
            (:attr:`SteerPolicyConfig.close_threshold`), an inference-only setting; None keeps the default,
            or with ``init`` the warm start's. Weights trained with ``close_radius`` say "close" with
            confidence at the closing pose, and a low threshold then closes a centimetre or two short of it.
        reduce_threads: run LayerNorm's backward, the one kernel of the step whose sums depend on the thread
            count, on this many threads (:mod:`.threads`), the rest of the step on torch's own count: with 1,
            a run on two threads gets the weights of a one-thread run bit for bit (tested), faster. 0
            (default) leaves LayerNorm on torch's count too. Like the thread count, not part of a run's
            identity: resuming with another changes the weights from there on.
    """

    dataset: Path | list[Path]
    out: Path
    labels: str = "dense"
    steps: int = 3000
    batch_size: int = 128
    lr: float = 1e-3
    warmup: int = 100
    weight_decay: float = 1e-4
    seed: int = 0
    val_fraction: float = 0.15
    eval_every: int = 250
    val_samples: int = 5000
    save_every: int = 500
    resume: bool = False
    name_augment: float = 0.3
    side_augment: float = 0.5
    name_swap: float = 0.0
    pointer_loss: float = 0.0
    ema_decay: float = 0.0
    balance: float = 0.0
    policy: SteerPolicyConfig = field(default_factory=SteerPolicyConfig)
    init: Path | None = None
    close_radius: float = 0.0
    close_threshold: float | None = None
    reduce_threads: int = 0

    def identity(self) -> dict[str, Any]:
        """The fields a resumed run must share with the saved one (everything but ``steps`` and ``resume``)."""
        d = asdict(self)
        for k in ("steps", "resume", "out", "eval_every", "val_samples", "save_every", "reduce_threads"):
            d.pop(k)
        # options added after runs were saved are left out at their defaults, so those runs resume
        for key in ("ema_decay", "balance", "init", "close_radius", "name_swap", "pointer_loss"):
            if not d[key]:
                d.pop(key)
        if d["close_threshold"] is None:
            d.pop("close_threshold")
        if d["side_augment"] == 0.5:  # the default, added after runs were saved
            d.pop("side_augment")
        if "init" in d:
            d["init"] = str(Path(d["init"]).resolve())
        for key, default in (
            ("bearing_from", None),
            ("arm_modes", 1),
            ("chunk", 1),
            ("side_code", 0.0),
            ("name_match", 0.0),
        ):
            if d["policy"].get(key) == default:
                d["policy"].pop(key, None)
        d["policy"].pop("chunk_decay", None)  # inference only: a resumed run may act differently
        roots = self.dataset_roots()
        d["dataset"] = roots[0] if len(roots) == 1 else roots  # one root stays a string: older runs resume
        return json.loads(json.dumps(d))

    def dataset_roots(self) -> list[str]:
        """The dataset roots, resolved, in the order given."""
        paths = self.dataset if isinstance(self.dataset, list | tuple) else [self.dataset]
        return [str(Path(p).resolve()) for p in paths]


# ---------------------------------------------------------------------------------------------------------
# Data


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


#: Turn (radians) within which a frame before a close counts as at the closing pose (:func:`extend_close_labels`);
#: the demonstrator's own "near enough to close" tolerance (``sim_scenes.scripted.close_enough``).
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
    bearing_from: list[float] | None = None,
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
    relabeled = "language_persistent" in layout.features or (root / SEGMENTS_REL).is_file()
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
    episode = arr["episode_index"].astype(np.int64)
    order = np.argsort(episode, kind="stable")  # shards are episode-ordered; be safe
    arr = {c: v[order] for c, v in arr.items()}
    episode = episode[order]
    task_idx = arr["task_index"].astype(np.int64)
    if labels == "dense":
        if not relabeled:
            raise TrainingDataError(
                f"{root} is not relabeled (no language columns, no {SEGMENTS_REL}); dense labels need "
                f"`steer relabel {root} {root}_steer` first, or pass --labels original"
            )
        frame_text = [layout.tasks[int(t)] for t in task_idx]
    else:
        originals = _original_tasks(root) if relabeled else None
        if relabeled and originals is None:
            raise TrainingDataError(
                f"{root} is relabeled but has no {SEGMENTS_REL} recording the original tasks; train the "
                "baseline on the source dataset instead"
            )
        if originals is not None:
            missing = sorted(set(np.unique(episode).tolist()) - set(originals))
            if missing:
                raise TrainingDataError(f"{SEGMENTS_REL} has no original task for episodes {missing[:5]}")
            frame_text = [originals[int(e)] for e in episode]
        else:
            frame_text = [layout.tasks[int(t)] for t in task_idx]
    vocabulary = sorted(set(frame_text))
    vid = {t: i for i, t in enumerate(vocabulary)}
    instr = np.array([vid[t] for t in frame_text], dtype=np.int64)

    state = arr["observation.state"].astype(np.float64)
    objects = split_environment_state(arr["observation.environment_state"], len(names))
    robot, objs = token_features(state, objects, midline_y, bearing_from)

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
        raise TrainingDataError(f"{root} has no frames")
    return TrainingData(
        robot=robot,
        objects=objs,
        actions=extend_close_labels(arr["action"], state, episode, instr, close_radius)[0].astype(np.float32),
        episode=episode,
        object_names=names,
        vocabulary=vocabulary,
        sample_frame=np.concatenate(s_frame),
        sample_instr=np.concatenate(s_instr),
        sample_done=np.concatenate(s_done),
        sample_act=np.concatenate(s_act),
    )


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


# ---------------------------------------------------------------------------------------------------------
# Training loop


def name_augmentation_table(vocabulary: list[str], object_names: list[str]) -> tuple[list[str], np.ndarray]:
    """Paraphrased instructions for entity-level augmentation.

    Each instruction that mentions an object (the first scene name in it, the longest where names overlap:
    the object acted on) gets one variant per
    :func:`relabel.templates.training_name_forms` of that name; instructions that mention none keep only
    themselves.

    Returns:
        ``(texts, table)``: ``texts`` extends ``vocabulary`` with the new instructions; ``table[i]`` holds the
        text indices that may replace instruction ``i`` (padded by repeating ``i``), shape ``(V, M)``.
    """
    from relabel.templates import training_name_forms

    texts = list(vocabulary)
    index = {t: i for i, t in enumerate(texts)}
    rows: list[list[int]] = []
    for i, text in enumerate(vocabulary):
        name = acted_on(text, object_names)
        row = [i]
        if name is not None:
            for form in training_name_forms(name):
                variant = re.sub(rf"\b{re.escape(name)}\b", form, text, count=1)
                if variant not in index:
                    index[variant] = len(texts)
                    texts.append(variant)
                row.append(index[variant])
        rows.append(row)
    width = max(len(r) for r in rows)
    table = np.array([r + [r[0]] * (width - len(r)) for r in rows], dtype=np.int64)
    return texts, table


def _mention(name: str, text: str) -> re.Match[str] | None:
    """Where ``text`` names ``name`` as whole words ("pink cup" not in "pink cups"), or None."""
    return re.search(rf"\b{re.escape(name)}\b", text)


def acted_on(text: str, object_names: list[str]) -> str | None:
    """The scene name in ``text`` of the object acted on: the first one mentioned, the longest where names
    overlap ("place the pink cup near the blue bowl": "pink cup"); None when it names none (whole words)."""
    found = [(m.start(), -len(n), n) for n in object_names if (m := _mention(n, text))]
    return min(found)[2] if found else None


def aimed_at(text: str, object_names: list[str]) -> str | None:
    """The scene name in ``text`` of the object its motion is aimed at, the pointer loss's target: for a
    place near another object, that one ("place the pink cup near the blue bowl": "blue bowl", the object
    whose pose says where to go once the cup is in hand); otherwise the object acted on (:func:`acted_on`;
    the coarse "move the pink cup near the blue bowl" starts by going to the cup)."""
    _, near, destination = text.partition(" near ")
    placing = near and text.startswith("place ")
    return (placing and acted_on(destination, object_names)) or acted_on(text, object_names)


def name_swap_table(
    texts: list[str], object_names: list[str], pool: list[str]
) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Every instruction with the object it acts on renamed to each made-up name, for ``name_swap``.

    Returns:
        ``(swapped, target, table)``: ``swapped`` the renamed instructions; ``target[i]`` the index in
        ``object_names`` of the object text ``i`` acts on (-1: it names none, or a made-up name is in it);
        ``table[i, q]`` the index in ``swapped`` of text ``i`` with that name replaced by ``pool[q]``
        (0 where ``target[i]`` is -1; never read there), shape ``(len(texts), len(pool))``.
    """
    swapped: list[str] = []
    target = np.full(len(texts), -1, dtype=np.int64)
    table = np.zeros((len(texts), len(pool)), dtype=np.int64)
    for i, text in enumerate(texts):
        name = acted_on(text, object_names)
        if name is None or any(_mention(q, text) for q in pool):
            continue
        target[i] = object_names.index(name)
        for q, made_up in enumerate(pool):
            table[i, q] = len(swapped)
            swapped.append(re.sub(rf"\b{re.escape(name)}\b", made_up, text, count=1))
    return swapped, target, table


def side_generalization(vocabulary: list[str]) -> tuple[list[str], np.ndarray]:
    """The plain form of every instruction that names a grasp's side, for ``side_augment``.

    Returns:
        ``(texts, plain)``: ``texts`` extends ``vocabulary`` with the plain forms not already in it ("grasp
        the pink cup from the side" for "grasp the pink cup from the left side"); ``plain[i]`` is the index
        in ``texts`` of instruction ``i``'s plain form (``i`` itself when it names no side), shape ``(V,)``.
    """
    from relabel.templates import without_side

    texts = list(vocabulary)
    index = {t: i for i, t in enumerate(texts)}
    plain = np.arange(len(vocabulary), dtype=np.int64)
    for i, text in enumerate(vocabulary):
        generic = without_side(text)
        if generic != text:
            if generic not in index:
                index[generic] = len(texts)
                texts.append(generic)
            plain[i] = index[generic]
    return texts, plain


def instruction_kinds(vocabulary: list[str], object_names: list[str]) -> list[str]:
    """The kind of each instruction: its text with the object names replaced by ``{obj}``.

    "reorient the pink cup to be vertical" and "reorient the red can to be vertical" are one kind; "place the
    pink cup near the blue bowl" is "place the {obj} near the {obj}". Longer names are replaced first, so a
    name inside another never splits it.
    """
    if not object_names:
        return list(vocabulary)
    names = sorted(object_names, key=len, reverse=True)
    # whole words only, as name_augmentation_table matches them
    pattern = re.compile(r"\b(?:" + "|".join(re.escape(n) for n in names) + r")\b")
    return [pattern.sub("{obj}", t) for t in vocabulary]


def balanced_sample_weights(
    sample_instr: np.ndarray, vocabulary: list[str], object_names: list[str], balance: float
) -> np.ndarray:
    """``(S,)`` sampling probabilities of the samples: ``count(kind) ** -balance``, normalized.

    ``sample_instr`` indexes ``vocabulary``; counts are over the samples given (the training split).
    """
    kinds = instruction_kinds(vocabulary, object_names)
    kind_ids = {k: i for i, k in enumerate(dict.fromkeys(kinds))}
    of_instr = np.array([kind_ids[k] for k in kinds], dtype=np.int64)
    sample_kind = of_instr[sample_instr]
    counts = np.bincount(sample_kind, minlength=len(kind_ids)).astype(np.float64)
    w = counts[sample_kind] ** -balance
    return w / w.sum()


def lr_at(step: int, cfg: TrainConfig) -> float:
    """Linear warmup to ``lr``, then cosine decay to ``0.1 * lr`` at ``steps``."""
    if step < cfg.warmup:
        return cfg.lr * (step + 1) / cfg.warmup
    t = min(1.0, (step - cfg.warmup) / max(1, cfg.steps - cfg.warmup))
    return cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * t)))


@dataclass
class TrainResult:
    """What a run produced.

    Attributes:
        out: checkpoint directory.
        steps: optimizer steps done in total (including before a resume).
        history: ``train`` (per-step loss) and ``val`` (list of ``{step, loss, ...}``) records.
        seconds: wall-clock of this invocation.
        steps_per_second: training throughput of this invocation.
        interrupted: stopped early (Ctrl-C, SIGTERM or ``stop_at``), after saving.
        stop_signal: the signal that stopped it (``SIGINT`` or ``SIGTERM``), None otherwise.
    """

    out: Path
    steps: int
    history: dict[str, Any]
    seconds: float
    steps_per_second: float
    interrupted: bool = False
    stop_signal: int | None = None


class _Tensors:
    """The training data as torch tensors, plus the per-sample targets."""

    def __init__(self, data: TrainingData, policy: SteerPolicyConfig, embeddings: np.ndarray):
        import torch

        from steer.policies.steer_policy.modeling_steer_policy import actions_to_bins

        self.robot = torch.from_numpy(data.robot)
        self.objects = torch.from_numpy(data.objects)
        self.bins = torch.from_numpy(actions_to_bins(data.actions, policy))
        self.gripper = torch.from_numpy((data.actions[:, 6] > policy.gripper_threshold).astype(np.int64))
        self.frame = torch.from_numpy(data.sample_frame)
        self.instr = torch.from_numpy(data.sample_instr)
        self.done = torch.from_numpy(data.sample_done)
        self.act = torch.from_numpy(data.sample_act)
        self.instr_emb = torch.from_numpy(embeddings)
        self.future = torch.from_numpy(chunk_frames(data, policy.chunk)) if policy.chunk > 1 else None


def chunk_frames(data: TrainingData, chunk: int) -> np.ndarray:
    """``(F, chunk)`` int64: for every frame, the frames of its next ``chunk`` actions (itself first), or -1
    past the end of its instruction run (the same instruction, contiguous, in the same episode).

    The action-chunking targets: a primitive's policy predicts its own future only, never the next
    primitive's motion.
    """
    n = data.episode.size
    instr = np.full(n, -1, dtype=np.int64)
    acted = data.sample_act
    instr[data.sample_frame[acted]] = data.sample_instr[acted]
    change = np.ones(n, dtype=bool)
    change[1:] = (np.diff(data.episode) != 0) | (np.diff(instr) != 0)
    run = np.cumsum(change)
    ahead = np.arange(n)[:, None] + np.arange(chunk)[None, :]
    inside = ahead < n
    ahead = np.where(inside, ahead, n - 1)
    return np.where(inside & (run[ahead] == run[:, None]), ahead, -1)


def arm_nll(out: dict[str, Any], bins: Any) -> Any:
    """``(B,)`` arm loss of each sample: the negative log-likelihood of its ``(B, 6)`` target ``bins``, over 6.

    One component (``out`` without ``mode``): the mean over the 6 dimensions of each one's cross-entropy.
    A mixture: ``-log sum_k pi_k prod_d p_kd(bin_d) / 6``, the whole action's likelihood on the same scale
    (with one component the two are equal).
    """
    import torch
    import torch.nn.functional as F

    if "mode" not in out:
        return F.cross_entropy(out["arm"].transpose(1, 2), bins, reduction="none").mean(1)
    logp = torch.log_softmax(out["arm_modes"], dim=-1)  # (B, M, 6, n_bins)
    target = bins[:, None, :, None].expand(-1, logp.shape[1], -1, 1)
    joint = logp.gather(-1, target).squeeze(-1).sum(-1)  # (B, M): log prod_d p_kd(bin_d)
    return -torch.logsumexp(torch.log_softmax(out["mode"], dim=-1) + joint, dim=-1) / bins.shape[1]


def chunk_nll(chunk_logits: Any, bins: Any, future: Any) -> Any:
    """``(B,)`` arm loss with action chunking: the per-dimension cross-entropy of each predicted step,
    averaged over the steps that exist (``future`` ``(B, H)`` frame indices, -1 past the run's end; the
    first, the current frame, always exists) and the 6 dimensions.

    ``chunk_logits``: ``(B, H, 6, n_bins)``; ``bins``: ``(F, 6)`` every frame's target bins.
    """
    import torch.nn.functional as F

    valid = (future >= 0).float()
    target = bins[future.clamp_min(0)]  # (B, H, 6)
    ce = F.cross_entropy(chunk_logits.permute(0, 3, 1, 2), target, reduction="none").mean(-1)  # (B, H)
    return (ce * valid).sum(1) / valid.sum(1)


def compute_loss(
    model: Any,
    t: _Tensors,
    names: Any,
    idx: Any,
    instr: Any = None,
    pointer_target: Any = None,
    pointer_weight: float = 0.0,
    details: bool = True,
) -> tuple[Any, dict[str, float]]:
    """Loss of samples ``idx``: arm-bin cross-entropy + gripper cross-entropy (action samples) + termination BCE.

    With a mixture arm head (``arm_modes`` > 1) the arm term is the negative log-likelihood of the whole 6-D
    bin vector under the mixture, divided by 6 (with one component it equals the per-dimension cross-entropy).
    With action chunking (``chunk`` > 1) it is the cross-entropy averaged over the chunk (:func:`chunk_nll`).

    ``instr`` overrides the samples' instruction indices (name augmentation); default: their own.
    ``pointer_target`` ``(B,)`` (the object each sample's instruction acts on, -1 for none) adds
    ``pointer_weight`` x the cross-entropy of the target pointer against it. With ``details=False`` the
    metrics hold the loss alone (all the training loop records; the rest cost about 0.4 ms a step).

    Returns:
        ``(loss tensor, metrics)`` with ``loss``, ``arm``, ``gripper``, ``done`` and accuracies.
    """
    import torch
    import torch.nn.functional as F

    fr = t.frame[idx]
    instr = t.instr[idx] if instr is None else instr
    out = model(t.robot[fr], t.objects[fr], names, t.instr_emb[instr])
    act = t.act[idx]
    n_act = act.sum().clamp_min(1)
    if t.future is None:
        arm_ce = arm_nll(out, t.bins[fr])
    else:
        arm_ce = chunk_nll(out["arm_chunk"], t.bins, t.future[fr])
    grip_ce = F.cross_entropy(out["gripper"], t.gripper[fr], reduction="none")
    arm = (arm_ce * act).sum() / n_act
    grip = (grip_ce * act).sum() / n_act
    done = F.binary_cross_entropy_with_logits(out["done"], t.done[idx])
    loss = arm + grip + done
    pointer = None
    if pointer_target is not None and pointer_weight > 0:
        named = pointer_target >= 0
        picked = out["pointer"][named, pointer_target[named]]
        pointer = -torch.log(picked.clamp_min(1e-8)).sum() / named.sum().clamp_min(1)
        loss = loss + pointer_weight * pointer
    if not details:
        return loss, {"loss": loss.item()}
    with torch.no_grad():
        near = ((out["arm"].argmax(-1) - t.bins[fr]).abs() <= 1).float().mean(1)
        pred_done = out["done"] > 0
        tgt_done = t.done[idx] > 0.5
        tp = (pred_done & tgt_done).sum().item()
        metrics = {
            "loss": float(loss),
            "arm": float(arm),
            "gripper": float(grip),
            "done": float(done),
            "arm_acc_1bin": float((near * act).sum() / n_act),
            "gripper_acc": float(((out["gripper"].argmax(-1) == t.gripper[fr]).float() * act).sum() / n_act),
            "done_precision": tp / max(1, pred_done.sum().item()),
            "done_recall": tp / max(1, tgt_done.sum().item()),
        }
        if pointer is not None:
            metrics["pointer"] = float(pointer)
    return loss, metrics


def _evaluate(model: Any, t: _Tensors, names: Any, idx: Any, batch: int = 2048) -> dict[str, float]:
    import torch

    if idx.numel() == 0:
        return {}
    was = model.training
    model.eval()
    sums: dict[str, float] = {}
    with torch.no_grad():
        for i in range(0, idx.numel(), batch):
            part = idx[i : i + batch]
            _, m = compute_loss(model, t, names, part)
            for k, v in m.items():
                sums[k] = sums.get(k, 0.0) + v * part.numel()
    model.train(was)
    return {k: v / idx.numel() for k, v in sums.items()}


def _load_init(cfg: TrainConfig) -> tuple[Any, dict[str, np.ndarray]]:
    """The warm start's model (:attr:`TrainConfig.init`), checked against the run's options, and its cached
    instruction embeddings (saved on with the run's, so that its instructions need no MiniLM either).

    Raises:
        TrainingConfigError: no checkpoint there, or one whose labels, features or head differ from the run's.
    """
    from steer.policies.steer_policy.errors import CheckpointError
    from steer.policies.steer_policy.modeling_steer_policy import load_pretrained

    try:
        model, vocabulary = load_pretrained(cfg.init)
    except CheckpointError as exc:
        raise TrainingConfigError(f"init: {exc}") from None
    have, want = model.config, cfg.policy
    diff = [
        f"{name} {getattr(have, name)!r} (the run has {getattr(want, name)!r})"
        for name in ("midline_y", "bearing_from", "arm_modes", "chunk")
        if getattr(have, name) != getattr(want, name)
    ]
    if have.labels != cfg.labels:
        diff.append(f"labels {have.labels!r} (the run has {cfg.labels!r})")
    if diff:
        raise TrainingConfigError(
            f"init: {cfg.init} was trained with {', '.join(diff)}; pass the same options or train from scratch"
        )
    return model, vocabulary


def _init_lineage(cfg: TrainConfig) -> dict[str, Any]:
    """For a warm start, the steps and wall-clock seconds that produced its starting checkpoint (from that
    checkpoint's own ``train_log.json``, its own starts included), so the log says what the weights cost in
    all; empty for a run from scratch or a start whose log is missing."""
    if cfg.init is None:
        return {}
    path = Path(cfg.init) / LOG_FILE
    try:
        record = json.loads(path.read_text())
        steps = int(record["steps"]) + int(record.get("init_steps", 0))
        seconds = float(record["seconds"]) + float(record.get("init_seconds", 0.0))
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    return {"init_steps": steps, "init_seconds": seconds}


def _save_state(out: Path, state: dict[str, Any]) -> None:
    import torch

    from steer.policies.steer_policy.modeling_steer_policy import _atomic_write

    _atomic_write(out / TRAIN_STATE_FILE, lambda p: torch.save(state, p))


def plot_curve(history: dict[str, Any], path: Path) -> None:
    """Training-curve PNG: per-step train loss (and its moving average) and validation loss."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from steer.policies.steer_policy.modeling_steer_policy import _atomic_write

    train = np.asarray(history.get("train", []), dtype=np.float64)
    fig, ax = plt.subplots(figsize=(7, 4))
    if train.size:
        steps = np.arange(1, train.size + 1)
        ax.plot(steps, train, color="tab:blue", alpha=0.25, lw=0.8, label="train (step)")
        w = max(1, train.size // 50)
        smooth = np.convolve(train, np.ones(w) / w, mode="valid")
        ax.plot(steps[w - 1 :], smooth, color="tab:blue", label=f"train ({w}-step mean)")
    val = [v for v in history.get("val", []) if "loss" in v]
    part = [v for v in val if v.get("subset")]
    full = [v for v in val if not v.get("subset")]
    if part:
        label = f"validation ({part[0]['samples']:,} of its samples)"
        ax.plot([v["step"] for v in part], [v["loss"] for v in part], "o-", color="tab:orange", label=label)
    if full:
        label = "validation (all samples)"
        ax.plot([v["step"] for v in full], [v["loss"] for v in full], "s", color="tab:red", label=label)
    ax.set_xlabel("step")
    ax.set_ylabel("loss (arm CE + gripper CE + done BCE)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=110))
    plt.close(fig)


def train(
    cfg: TrainConfig,
    progress: bool = True,
    stop_at: int | None = None,
    log: Callable[[str], None] | None = None,
) -> TrainResult:
    """Train a STEER policy (module docstring); returns the result after the final checkpoint.

    Args:
        cfg: the run's options.
        progress: show a tqdm bar.
        stop_at: stop *without saving* after this many total steps (simulates a crash, for tests).
        log: called with one-line messages (validation results, checkpoints).

    Raises:
        TrainingDataError: unusable dataset or labels.
        TrainingResumeError: ``resume`` with no saved state, or a saved state from a different run.
        TrainingConfigError: an option out of its range.
    """
    import torch

    from steer.policies.steer_policy.embeddings import TextEmbedder, code_sides
    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicyModel, save_pretrained
    from steer.policies.steer_policy.threads import layer_norm_backward_threads
    from steer_common.memory import keep_freed_memory

    if not 0.0 <= cfg.balance <= 1.0:
        raise TrainingConfigError(
            f"balance must be in [0, 1] (0: uniform over samples, 1: uniform over instruction kinds), got "
            f"{cfg.balance}"
        )
    if not 0.0 <= cfg.close_radius <= 0.05:
        raise TrainingConfigError(
            f"close_radius must be in [0, 0.05] metres (0 keeps the recorded gripper labels), got "
            f"{cfg.close_radius}"
        )
    if cfg.close_threshold is not None and not 0.0 <= cfg.close_threshold <= 1.0:
        raise TrainingConfigError(f"close_threshold is a probability (0 to 1), got {cfg.close_threshold}")
    if cfg.pointer_loss < 0:
        raise TrainingConfigError(f"pointer_loss is a weight (>= 0), got {cfg.pointer_loss}")
    if not 0.0 <= cfg.name_swap <= 1.0:
        raise TrainingConfigError(f"name_swap is a probability (0 to 1), got {cfg.name_swap}")
    if cfg.val_samples < 0:
        raise TrainingConfigError(
            f"val_samples must be >= 0 (0 validates on every validation sample each time), got "
            f"{cfg.val_samples}"
        )
    if cfg.reduce_threads < 0:
        raise TrainingConfigError(
            f"reduce_threads must be >= 0 (0: LayerNorm's backward on torch's thread count), got "
            f"{cfg.reduce_threads}"
        )
    if not 0.0 <= cfg.ema_decay < 1.0:
        raise TrainingConfigError(
            f"ema_decay must be in [0, 1) (0 turns the weight average off), got {cfg.ema_decay}"
        )
    log = log or (lambda s: None)
    out = Path(cfg.out)
    t_start = time.perf_counter()
    init, init_vocabulary = _load_init(cfg) if cfg.init is not None else (None, {})  # before the data load
    roots = cfg.dataset_roots()
    data = merge_training_data(
        [
            load_training_data(
                r,
                cfg.labels,
                cfg.policy.done_window,
                cfg.policy.midline_y,
                cfg.policy.bearing_from,
                cfg.close_radius,
            )
            for r in roots
        ],
        roots,
    )
    train_eps, val_eps = split_episodes(data.episode, cfg.val_fraction, cfg.seed)
    frame_is_train = np.isin(data.episode, train_eps)
    sample_train = frame_is_train[data.sample_frame]
    train_idx = torch.from_numpy(np.flatnonzero(sample_train))
    val_idx = torch.from_numpy(np.flatnonzero(~sample_train))
    val_subset = val_idx  # its own random stream: the training draws stay those of a run without it
    if 0 < cfg.val_samples < val_idx.numel():
        keep = np.random.default_rng(cfg.seed).choice(val_idx.numel(), cfg.val_samples, replace=False)
        val_subset = val_idx[torch.from_numpy(np.sort(keep))]
    if init is None:
        low, high = action_range(data.actions[frame_is_train])
        base = cfg.policy.to_dict() | {"action_low": low, "action_high": high}
    else:  # the bins the weights were trained on; actions outside them fall in the end bins
        base = init.config.to_dict() | {"warm_start": str(Path(cfg.init).resolve())}
        if cfg.policy.side_code:  # a side code may be given to weights trained without one (0 keeps theirs)
            base["side_code"] = cfg.policy.side_code
        if cfg.policy.name_match and not init.config.name_match:  # likewise the name-match term
            base["name_match"] = cfg.policy.name_match
    if cfg.close_threshold is not None:
        base["close_threshold"] = cfg.close_threshold
    policy_cfg = SteerPolicyConfig.from_dict(
        base
        | {
            "labels": cfg.labels,
            "dataset": " + ".join(roots),
            "seed": cfg.seed,
            "object_names": data.object_names,
        }
    )
    init_steps = init.config.steps if init is not None else 0
    embedder = TextEmbedder()
    vocabulary, plain_side = data.vocabulary, np.arange(len(data.vocabulary))
    if cfg.side_augment > 0:
        vocabulary, plain_side = side_generalization(data.vocabulary)
    # only data with named sides draws the extra random numbers: other runs keep their random stream
    has_named_sides = bool((plain_side != np.arange(len(data.vocabulary))).any())
    plain_side_t = torch.from_numpy(plain_side) if has_named_sides else None
    if cfg.name_augment > 0:
        texts, aug_table = name_augmentation_table(vocabulary, data.object_names)
    else:
        texts, aug_table = vocabulary, np.arange(len(vocabulary))[:, None]
    instr_emb = code_sides(texts, embedder.embed(texts), policy_cfg.side_code)
    aug_table_t = torch.from_numpy(aug_table)
    names_emb = torch.from_numpy(embedder.embed(data.object_names))
    swap_target_t = swap_table_t = pool_emb = None
    if cfg.name_swap > 0:
        from relabel.templates import swap_names

        pool = swap_names()
        if len(pool) <= len(data.object_names):  # each sample's objects get distinct made-up names
            raise TrainingConfigError(
                f"name_swap needs more made-up names ({len(pool)}) than objects ({len(data.object_names)})"
            )
        swapped, swap_target, swap_table = name_swap_table(texts, data.object_names, pool)
        # an embedder of its own: the renamed instructions are training data, not saved with the checkpoint
        swap_embedder = TextEmbedder()
        instr_emb = np.concatenate(
            [instr_emb, code_sides(swapped, swap_embedder.embed(swapped), policy_cfg.side_code)]
        )
        swap_target_t = torch.from_numpy(swap_target)
        # the objects an instruction does not mention are renamed too ("near the blue bowl" keeps its bowl)
        mentioned = torch.tensor([[_mention(n, t) is not None for n in data.object_names] for t in texts])
        swap_table_t = torch.from_numpy(swap_table + len(texts))  # the renamed rows follow the texts
        pool_emb = torch.from_numpy(swap_embedder.embed(pool))
    tensors = _Tensors(data, policy_cfg, instr_emb)
    pointer_target_t = None
    if cfg.pointer_loss > 0:  # the object each recorded instruction aims at (augmentation keeps it)
        names_at = {n: i for i, n in enumerate(data.object_names)}
        aims = [aimed_at(text, data.object_names) for text in data.vocabulary]
        pointer_target_t = torch.tensor([-1 if a is None else names_at[a] for a in aims])
    sample_weights = None
    if cfg.balance > 0:
        w = balanced_sample_weights(
            data.sample_instr[train_idx.numpy()], data.vocabulary, data.object_names, cfg.balance
        )
        sample_weights = torch.from_numpy(w)

    torch.manual_seed(cfg.seed)
    model = SteerPolicyModel(policy_cfg)
    model.set_normalization(data.robot[frame_is_train], data.objects[frame_is_train])
    if init is not None:  # its weights and its normalization buffers, which the weights were fitted to
        # a name-match term the warm start lacks starts at its configured weight
        missing, _ = model.load_state_dict(init.state_dict(), strict=False)
        if set(missing) - {"match_scale"}:
            raise TrainingConfigError(f"--init {cfg.init}: its weights lack {', '.join(sorted(missing))}")
    decay = [p for n, p in model.named_parameters() if p.dim() >= 2 and "type_emb" not in n]
    no_decay = [p for n, p in model.named_parameters() if p.dim() < 2 or "type_emb" in n]
    opt = torch.optim.AdamW(
        [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
        lr=cfg.lr,
        foreach=True,
    )
    # The weight average is what validation sees and what inference loads (a copy made after the
    # normalization buffers are set, so it shares them).
    ema = copy.deepcopy(model).requires_grad_(False) if cfg.ema_decay > 0 else None
    served = ema if ema is not None else model
    ema_pairs = list(zip(ema.parameters(), model.parameters(), strict=True)) if ema is not None else []
    gen = torch.Generator().manual_seed(cfg.seed)
    history: dict[str, Any] = {"train": [], "val": []}
    start = 0
    identity = cfg.identity()
    state_path = out / TRAIN_STATE_FILE
    if cfg.resume:
        if not state_path.is_file():
            raise TrainingResumeError(f"--resume: {state_path} does not exist; start without --resume")
        saved = torch.load(state_path, weights_only=True)
        if saved["identity"] != identity:
            keys = set(identity) | set(saved["identity"])  # an option given to one run only is a difference
            diff = sorted(k for k in keys if saved["identity"].get(k) != identity.get(k))
            raise TrainingResumeError(
                f"--resume: {out} was trained with different settings ({', '.join(diff)}); "
                "use the same options or a new --out"
            )
        model.load_state_dict(saved["model"])
        if ema is not None:
            ema.load_state_dict(saved["ema"])
        opt.load_state_dict(saved["optimizer"])
        gen.set_state(saved["generator"])
        torch.set_rng_state(saved["torch_rng"])
        history = saved["history"]
        start = int(saved["step"])
        log(f"resumed from step {start}")
    elif state_path.exists():
        raise TrainingResumeError(f"{out} already holds a training run; pass --resume or choose a new --out")

    def checkpoint(step: int) -> None:
        model.config.steps = served.config.steps = init_steps + step
        save_pretrained(out, served, init_vocabulary | embedder.vocabulary)
        _save_state(
            out,
            {
                "identity": identity,
                "step": step,
                "model": model.state_dict(),
                **({"ema": ema.state_dict()} if ema is not None else {}),
                "optimizer": opt.state_dict(),
                "generator": gen.get_state(),
                "torch_rng": torch.get_rng_state(),
                "history": history,
            },
        )
        plot_curve(history, out / CURVE_FILE)
        log(f"checkpoint at step {step} -> {out}")

    val_seconds = 0.0

    def validate(step: int) -> dict[str, Any]:
        nonlocal val_seconds
        t0 = time.perf_counter()
        idx = val_idx if step == cfg.steps else val_subset
        v = _evaluate(served, tensors, names_emb, idx)
        val_seconds += time.perf_counter() - t0
        if not v:
            return {}
        return {"step": step, **v, "samples": int(idx.numel()), "subset": idx.numel() < val_idx.numel()}

    if start == 0 and not history["val"] and val_idx.numel():
        history["val"].append(validate(0))
    # Ctrl-C and SIGTERM (a supervisor, a session's end) both stop after the current step and save, so the
    # run resumes from there; handlers can only be set from the main thread.
    stop = threading.Event()
    stop_signal: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop_signal.append(signum)
        stop.set()

    old_handlers: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        old_handlers = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=start, desc="train", unit="step")
    model.train()
    # LayerNorm's gradient sums as on that many threads, and so their weights (.threads)
    hooks = layer_norm_backward_threads(model, cfg.reduce_threads) if cfg.reduce_threads else []
    keep_freed_memory()  # each step frees what the next allocates again: keep it mapped (stage 1: 1.7%)
    step = start
    interrupted = False
    t_loop = time.perf_counter()
    try:
        while step < cfg.steps:
            if stop_at is not None and step >= stop_at:
                return TrainResult(out, step, history, time.perf_counter() - t_start, 0.0, True)
            for g in opt.param_groups:
                g["lr"] = lr_at(step, cfg)
            if sample_weights is None:
                pick = torch.randint(0, train_idx.numel(), (cfg.batch_size,), generator=gen)
            else:
                pick = torch.multinomial(sample_weights, cfg.batch_size, replacement=True, generator=gen)
            batch_idx = train_idx[pick]
            instr = tensors.instr[batch_idx]
            if plain_side_t is not None:
                plain = torch.rand(instr.shape, generator=gen) < cfg.side_augment
                instr = torch.where(plain, plain_side_t[instr], instr)
            if cfg.name_augment > 0:
                swap = torch.rand(instr.shape, generator=gen) < cfg.name_augment
                alt = aug_table_t[instr, torch.randint(0, aug_table_t.shape[1], instr.shape, generator=gen)]
                instr = torch.where(swap, alt, instr)
            names = names_emb
            if swap_target_t is not None:
                target = swap_target_t[instr]
                renamed = (torch.rand(instr.shape, generator=gen) < cfg.name_swap) & (target >= 0)
                # distinct made-up names per sample: the first for the object acted on, one per other object
                k = names_emb.shape[0]
                made_up = torch.rand(instr.shape[0], pool_emb.shape[0], generator=gen).argsort(1)[:, : k + 1]
                rename = renamed[:, None] & ~mentioned[instr]
                names = torch.where(rename[..., None], pool_emb[made_up[:, 1:]], names_emb)
                rows = renamed.nonzero(as_tuple=True)[0]
                names[rows, target[rows]] = pool_emb[made_up[rows, 0]]
                instr = torch.where(renamed, swap_table_t[instr, made_up[:, 0]], instr)
            pointer_target = None if pointer_target_t is None else pointer_target_t[tensors.instr[batch_idx]]
            loss, m = compute_loss(
                model, tensors, names, batch_idx, instr, pointer_target, cfg.pointer_loss, details=False
            )
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            if ema_pairs:
                decay = min(cfg.ema_decay, (1 + step) / (10 + step))
                with torch.no_grad():
                    for e, p in ema_pairs:
                        e.lerp_(p, 1.0 - decay)
            step += 1
            history["train"].append(m["loss"])
            if bar is not None:
                bar.update(1)
                if step % 20 == 0:
                    bar.set_postfix(loss=f"{m['loss']:.3f}")
            if step % cfg.eval_every == 0 or step == cfg.steps:
                v = validate(step)
                if v:
                    history["val"].append(v)
                    log(
                        f"step {step}: val loss {v['loss']:.3f}  arm acc(+-1 bin) {v['arm_acc_1bin']:.3f}  "
                        f"gripper acc {v['gripper_acc']:.3f}  done P/R {v['done_precision']:.2f}/"
                        f"{v['done_recall']:.2f}  ({v['samples']:,} samples)"
                    )
            if step % cfg.save_every == 0 or step == cfg.steps:
                checkpoint(step)
            if stop.is_set():
                checkpoint(step)
                interrupted = True
                log(f"interrupted: saved step {step}; continue with --resume")
                break
    finally:
        if bar is not None:
            bar.close()
        for hook in hooks:
            hook.remove()
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
    loop_s = time.perf_counter() - t_loop
    done_steps = step - start
    result = TrainResult(
        out=out,
        steps=step,
        history=history,
        seconds=time.perf_counter() - t_start,
        steps_per_second=done_steps / loop_s if loop_s > 0 else 0.0,
        interrupted=interrupted,
        stop_signal=stop_signal[0] if interrupted and stop_signal else None,
    )
    from steer.policies.steer_policy.modeling_steer_policy import _atomic_write

    summary = {
        "steps": step,
        "labels": cfg.labels,
        "dataset": roots[0] if len(roots) == 1 else roots,
        "options": identity,
        "train_episodes": train_eps.tolist(),
        "val_episodes": val_eps.tolist(),
        "vocabulary": data.vocabulary,
        "steps_per_second": result.steps_per_second,
        "seconds": result.seconds,
        # the weights depend on these (.threads), though a resumed run may change them
        "threads": torch.get_num_threads(),
        "reduce_threads": cfg.reduce_threads,
        "validation_seconds": val_seconds,
        "validation_samples": int(val_idx.numel()),
        "first_train_loss": history["train"][0] if history["train"] else None,
        "last_train_loss": float(np.mean(history["train"][-50:])) if history["train"] else None,
        "val": history["val"],
        **_init_lineage(cfg),
    }
    _atomic_write(out / LOG_FILE, lambda p: Path(p).write_text(json.dumps(summary, indent=2)))
    return result
