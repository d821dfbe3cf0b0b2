"""One episode to replay, read from a ``steer-rollout`` directory or a LeRobot v3 dataset (numpy/json/pyarrow).

The viewer never imports ``skills_api`` (imports point down the data flow): it reads the rollout format of
``docs/rollout_format.md`` itself, and LeRobot datasets through :mod:`steer_common.lerobot_io`.

Sources understood by :func:`load_episode`:

- a rollout directory (``manifest.json`` with ``format: "steer-rollout"`` + ``steps.npz``), as written by
  ``steer run --record DIR``; its skill calls become the timeline segments and its per-step
  ``instruction``/``program_line`` arrays drive the instruction and program panels;
- a directory of rollout directories (``steer demo --out DIR``): ``episode`` picks the K-th one (sorted);
- a LeRobot v3 dataset from ``steer collect`` (``observation.state`` = eef pos(3) + quat xyzw(4) + fingers(2),
  ``observation.environment_state`` = per-object pos + quat named ``<slug>.pos.x`` ...); the per-frame task is
  the instruction. A dataset relabeled by ``steer relabel`` also has ``steer/segments.jsonl``, whose segments
  (grasp, reorient, lift, place ...) become the colored timeline.

Rollouts also carry the arm's ``joint_pos``; ``steer collect`` datasets, whose ``observation.state`` is the
end-effector pose + fingers only, do not (the arm links are then not drawn).

Everything lands in an :class:`Episode`: ``T`` frames of end-effector pose, finger positions, object poses (by
name), balls, per-frame instruction and program line, labeled segments and free per-step scalar ``series``
(plotted as a chart). Fields a source lacks are ``None`` or empty; the viewer then draws less (a source with
no known scene is drawn as the end-effector trail and object frames only). Quadruped rollouts (base pose,
behavior per step, softmax probabilities) are meant to use the same fields (``eef_pos`` as the tracked point,
``series`` for the probabilities) once they are recorded.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from steer.viewer.errors import EpisodeFormatError, EpisodeNotFoundError

ROLLOUT_FORMAT = "steer-rollout"
ROLLOUT_VERSIONS = (1,)
SEGMENTS_RELPATH = "steer/segments.jsonl"


@dataclass(frozen=True)
class Segment:
    """A labeled frame range ``[start, end)`` of the episode (a skill call or a relabeled primitive).

    Attributes:
        label: short label, colored on the timeline (``grasp``, ``lift``, ``reorient``, ``place`` ...).
        start: first frame.
        end: one past the last frame.
        text: the full instruction of the segment (``"grasp the pink cup from the side"``).
    """

    label: str
    start: int
    end: int
    text: str = ""


@dataclass
class Episode:
    """Per-frame state of one episode, in world coordinates (z up, quaternions xyzw).

    Attributes:
        source: ``"rollout"`` or ``"lerobot"``.
        path: where it was read from.
        fps: frames per second (the rollout's ``control_freq`` or the dataset's ``fps``).
        eef_pos: ``(T, 3)`` end-effector position (the trail follows it).
        eef_quat: ``(T, 4)`` end-effector orientation (xyzw), or ``None``.
        gripper_qpos: ``(T, 2)`` finger joint positions, or ``None``.
        joint_pos: ``(T, 7)`` arm joint angles (``robot0_joint1..7``), or ``None`` (LeRobot datasets):
            with them the viewer poses the arm links, without them it draws the gripper alone.
        object_names: object names, the order of ``object_poses``' second axis.
        object_poses: ``(T, N, 7)`` object position + xyzw, or ``None``.
        balls: ``(T, B, 3)`` ball positions, or ``None``.
        instruction: ``(T,)`` instruction active at each frame (empty strings when unknown).
        program: the planner's program source, or ``None``.
        program_line: ``(T,)`` 1-based program line at each frame, ``-1`` when none.
        segments: labeled frame ranges, sorted by start.
        series: extra per-frame scalars ``{name: (T,)}`` shown as a chart.
        scene: scene preset name when known (``tabletop``, ``tabletop_novel``), else ``None``.
        seed: scene seed when known.
        task: the episode's task text.
        episode_index: the index inside a dataset or demo directory (0 for a single rollout).
        meta: anything else worth showing (success, planner, backend ...).
    """

    source: str
    path: Path
    fps: float
    eef_pos: np.ndarray
    eef_quat: np.ndarray | None = None
    gripper_qpos: np.ndarray | None = None
    joint_pos: np.ndarray | None = None
    object_names: list[str] = field(default_factory=list)
    object_poses: np.ndarray | None = None
    balls: np.ndarray | None = None
    instruction: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.str_))
    program: str | None = None
    program_line: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    segments: list[Segment] = field(default_factory=list)
    series: dict[str, np.ndarray] = field(default_factory=dict)
    scene: str | None = None
    seed: int | None = None
    task: str | None = None
    episode_index: int = 0
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.eef_pos.shape[0])

    def segment_at(self, frame: int) -> Segment | None:
        """The segment covering ``frame``, or ``None``."""
        for s in self.segments:
            if s.start <= frame < s.end:
                return s
        return None

    def validate(self) -> None:
        """Check every per-frame array has ``T`` rows and the right width.

        Raises:
            EpisodeFormatError: a shape disagrees (the message names the array and both shapes).
        """
        t = self.n_frames
        if self.eef_pos.ndim != 2 or self.eef_pos.shape[1] != 3:
            raise EpisodeFormatError(f"{self.path}: eef_pos must be (T, 3), got {self.eef_pos.shape}")
        checks: dict[str, tuple[np.ndarray | None, tuple[int, ...]]] = {
            "eef_quat": (self.eef_quat, (t, 4)),
            "gripper_qpos": (self.gripper_qpos, (t, 2)),
            "joint_pos": (self.joint_pos, (t, 7)),
            "object_poses": (self.object_poses, (t, len(self.object_names), 7)),
            "instruction": (self.instruction, (t,)),
            "program_line": (self.program_line, (t,)),
        }
        if self.balls is not None:
            checks["balls"] = (self.balls, (t, self.balls.shape[1] if self.balls.ndim == 3 else -1, 3))
        for name, series in self.series.items():
            checks[f"series[{name!r}]"] = (series, (t,))
        for name, (arr, shape) in checks.items():
            if arr is not None and tuple(arr.shape) != shape:
                raise EpisodeFormatError(f"{self.path}: {name} has shape {arr.shape}, expected {shape}")
        for s in self.segments:
            if not (0 <= s.start <= s.end <= t):
                raise EpisodeFormatError(f"{self.path}: segment {s} lies outside the {t} frames")


# ---------------------------------------------------------------------------------------------------------
# Rollouts


def is_rollout_dir(path: Path) -> bool:
    """``path`` holds a rollout (``manifest.json`` + ``steps.npz``)."""
    return (path / "manifest.json").is_file() and (path / "steps.npz").is_file()


def load_rollout_dir(path: str | Path) -> Episode:
    """Read one ``steer-rollout`` directory into an :class:`Episode`.

    Raises:
        EpisodeFormatError: no manifest or arrays, a wrong ``format``/``version``, or inconsistent arrays.
    """
    p = Path(path)
    mpath = p / "manifest.json"
    if not mpath.is_file():
        raise EpisodeFormatError(f"{p} has no manifest.json; record a rollout with `steer run --record DIR`")
    try:
        manifest = json.loads(mpath.read_text())
    except json.JSONDecodeError as exc:
        raise EpisodeFormatError(f"{mpath} is not valid JSON ({exc}); re-record the rollout") from exc
    if manifest.get("format") != ROLLOUT_FORMAT:
        raise EpisodeFormatError(
            f"{mpath} has format {manifest.get('format')!r}, expected {ROLLOUT_FORMAT!r}"
        )
    if manifest.get("version") not in ROLLOUT_VERSIONS:
        raise EpisodeFormatError(
            f"{mpath} is rollout version {manifest.get('version')!r}; this viewer reads {ROLLOUT_VERSIONS}"
        )
    spath = p / "steps.npz"
    if not spath.is_file():
        raise EpisodeFormatError(f"{p} has a manifest but no steps.npz; the recording was interrupted")
    try:
        with np.load(spath, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise EpisodeFormatError(f"{spath} cannot be read ({exc}); re-record the rollout") from exc
    missing = [
        k for k in ("eef_pos", "eef_quat", "gripper_qpos", "joint_pos", "object_poses") if k not in arrays
    ]
    if missing:
        raise EpisodeFormatError(f"{spath} lacks arrays {missing}; it has {sorted(arrays)}")
    t = arrays["eef_pos"].shape[0]
    objects = [o["name"] if isinstance(o, dict) else str(o) for o in manifest.get("objects", [])]
    segments = [
        Segment(
            label=str(c.get("primitive") or "call"),
            start=int(c["start_step"]),
            end=int(c["end_step"]),
            text=str(c.get("instruction") or ""),
        )
        for c in manifest.get("calls", [])
        if c.get("start_step") is not None and c.get("end_step") is not None
    ]
    action = arrays.get("action")
    series: dict[str, np.ndarray] = {}
    if action is not None and action.shape == (t, 7):
        series["gripper command"] = action[:, 6].astype(np.float32)
    series["gripper opening"] = np.abs(arrays["gripper_qpos"][:, 0] - arrays["gripper_qpos"][:, 1]).astype(
        np.float32
    )
    balls = arrays.get("balls")
    joints = arrays["joint_pos"]
    episode = Episode(
        source="rollout",
        path=p,
        fps=float(manifest.get("control_freq") or 20),
        eef_pos=arrays["eef_pos"].astype(np.float32),
        eef_quat=arrays["eef_quat"].astype(np.float32),
        gripper_qpos=arrays["gripper_qpos"].astype(np.float32),
        joint_pos=joints.astype(np.float32) if len(joints) else None,
        object_names=objects,
        object_poses=arrays["object_poses"].astype(np.float32),
        balls=balls.astype(np.float32) if balls is not None and balls.size else None,
        instruction=arrays.get("instruction", np.full(t, "", dtype=np.str_)).astype(np.str_),
        program=manifest.get("program"),
        program_line=arrays.get("program_line", np.full(t, -1, dtype=np.int32)).astype(np.int32),
        segments=sorted(segments, key=lambda s: s.start),
        series=series,
        scene=manifest.get("scene"),
        seed=manifest.get("seed"),
        task=manifest.get("task"),
        meta={
            k: manifest.get(k)
            for k in ("success", "planner", "backend", "created", "n_steps")
            if manifest.get(k) is not None
        },
    )
    episode.validate()
    return episode


def rollout_dirs(path: Path) -> list[Path]:
    """Rollout directories directly under ``path`` (a ``steer demo --out`` directory), sorted by name."""
    return sorted(d for d in path.iterdir() if d.is_dir() and is_rollout_dir(d))


# ---------------------------------------------------------------------------------------------------------
# LeRobot datasets


def _unslug(slug: str) -> str:
    return slug.replace("_", " ")


def _object_slugs(names: list[str] | None, width: int) -> list[str]:
    """Object slugs of ``observation.environment_state`` from its ``<slug>.pos.x`` ... names."""
    if not names:
        return [f"object_{i}" for i in range(width // 7)]
    slugs: list[str] = []
    for n in names:
        s = n.split(".", 1)[0]
        if s not in slugs:
            slugs.append(s)
    if len(slugs) * 7 != width:
        raise EpisodeFormatError(
            f"observation.environment_state has {width} values but names for {len(slugs)} objects "
            "(expected pos(3) + quat xyzw(4) per object)"
        )
    return slugs


def read_segments_file(root: Path, episode_index: int) -> list[Segment]:
    """Segments of ``episode_index`` from a relabeled dataset's ``steer/segments.jsonl`` (``[]`` if none)."""
    path = root / SEGMENTS_RELPATH
    if not path.is_file():
        return []
    with open(path) as f:
        for line in f:
            if not line.strip():
                continue
            rec = json.loads(line)
            if int(rec.get("episode_index", -1)) == episode_index:
                return sorted(
                    (
                        Segment(
                            str(s["label"]), int(s["start"]), int(s["end"]), str(s.get("instruction", ""))
                        )
                        for s in rec.get("segments", [])
                    ),
                    key=lambda s: s.start,
                )
    return []


def load_lerobot_episode(root: str | Path, episode: int = 0) -> Episode:
    """Read episode ``episode`` of a LeRobot v3 dataset (our sim layout) into an :class:`Episode`.

    Raises:
        EpisodeFormatError: not a complete v3 dataset, or ``observation.state`` is not eef pos + quat + fingers.
        EpisodeNotFoundError: no such episode (the message gives the valid indices).
    """
    from steer_common.errors import DatasetIOError
    from steer_common.lerobot_io import open_layout, read_columns

    root = Path(root)
    try:
        layout = open_layout(root)
    except DatasetIOError as exc:
        raise EpisodeFormatError(str(exc)) from exc
    feats = layout.features
    if "observation.state" not in feats:
        raise EpisodeFormatError(f"{root} has no observation.state feature; features: {sorted(feats)}")
    cols = ["episode_index", "frame_index", "observation.state"]
    has_env = "observation.environment_state" in feats
    if has_env:
        cols.append("observation.environment_state")
    import pyarrow.parquet as pq

    found: dict[str, np.ndarray] | None = None
    seen: set[int] = set()
    for shard in layout.data_files:
        try:
            ep = read_columns(shard, ["episode_index"])["episode_index"]
        except DatasetIOError as exc:
            raise EpisodeFormatError(str(exc)) from exc
        seen.update(np.unique(ep).tolist())
        rows = np.flatnonzero(ep == episode)
        if rows.size == 0:
            continue
        has_task = "task_index" in pq.ParquetFile(shard).schema_arrow.names
        try:
            data = read_columns(shard, cols + (["task_index"] if has_task else []))
        except DatasetIOError as exc:
            raise EpisodeFormatError(str(exc)) from exc
        found = {k: v[rows] for k, v in data.items()}
        break
    if found is None:
        valid = sorted(int(e) for e in seen)
        rng = f"{valid[0]}..{valid[-1]}" if valid else "none"
        raise EpisodeNotFoundError(f"{root} has no episode {episode}; episodes: {rng} ({len(valid)} in all)")
    order = np.argsort(found["frame_index"], kind="stable")
    state = np.asarray(found["observation.state"], dtype=np.float32)[order]
    if state.ndim != 2 or state.shape[1] < 7:
        raise EpisodeFormatError(
            f"{root}: observation.state has shape {state.shape}; the viewer expects eef pos(3) + quat xyzw(4) "
            "+ fingers(2) per frame (the `steer collect` layout)"
        )
    t = state.shape[0]
    names: list[str] = []
    poses = None
    if has_env:
        env = np.asarray(found["observation.environment_state"], dtype=np.float32)[order]
        slugs = _object_slugs(layout.feature_names("observation.environment_state"), env.shape[1])
        names = [_unslug(s) for s in slugs]
        poses = env.reshape(t, len(slugs), 7)
    if "task_index" in found:
        idx = np.asarray(found["task_index"])[order]
        instruction = np.array([layout.tasks.get(int(i), "") for i in idx], dtype=np.str_)
    else:
        instruction = np.full(t, "", dtype=np.str_)
    fingers = state[:, 7:9] if state.shape[1] >= 9 else None
    series: dict[str, np.ndarray] = {}
    if fingers is not None:
        series["gripper opening"] = np.abs(fingers[:, 0] - fingers[:, 1]).astype(np.float32)
    segments = read_segments_file(root, episode)
    result = Episode(
        source="lerobot",
        path=root,
        fps=layout.fps,
        eef_pos=state[:, :3].copy(),
        eef_quat=state[:, 3:7].copy(),
        gripper_qpos=fingers.copy() if fingers is not None else None,
        object_names=names,
        object_poses=poses,
        instruction=instruction,
        program=None,
        program_line=np.full(t, -1, dtype=np.int32),
        segments=[s for s in segments if s.end <= t],
        series=series,
        task=str(instruction[0]) if t else None,
        episode_index=episode,
        meta={"robot_type": layout.info.get("robot_type"), "relabeled": bool(segments)},
    )
    result.validate()
    return result


def is_lerobot_root(path: Path) -> bool:
    """``path`` looks like a LeRobot dataset root (has ``meta/info.json``)."""
    return (path / "meta" / "info.json").is_file()


def load_episode(path: str | Path, episode: int = 0) -> Episode:
    """Read whatever ``path`` is: a rollout, a directory of rollouts, or a LeRobot v3 dataset.

    Raises:
        EpisodeFormatError: ``path`` is none of these (the message says what each needs).
        EpisodeNotFoundError: ``episode`` is out of range.
    """
    p = Path(path)
    if not p.exists():
        raise EpisodeFormatError(f"{p} does not exist")
    if p.is_file() and p.name in ("manifest.json", "steps.npz"):
        p = p.parent
    if not p.is_dir():
        raise EpisodeFormatError(f"{p} is a file; pass a rollout directory or a LeRobot dataset root")
    if is_rollout_dir(p):
        if episode != 0:
            raise EpisodeNotFoundError(f"{p} is a single rollout; it has only episode 0")
        return load_rollout_dir(p)
    if is_lerobot_root(p):
        return load_lerobot_episode(p, episode)
    subs = rollout_dirs(p)
    if subs:
        if not 0 <= episode < len(subs):
            raise EpisodeNotFoundError(
                f"{p} holds {len(subs)} rollouts ({', '.join(d.name for d in subs[:6])}...); "
                f"--episode must be 0..{len(subs) - 1}"
            )
        ep = load_rollout_dir(subs[episode])
        ep.episode_index = episode
        return ep
    raise EpisodeFormatError(
        f"{p} is neither a rollout directory (manifest.json + steps.npz, from `steer run --record DIR`), "
        "a directory of rollouts (`steer demo --out DIR`) nor a LeRobot v3 dataset (meta/info.json)"
    )
