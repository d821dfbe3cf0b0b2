"""The relabeling pipeline: read signal columns per shard, detect events, write a NEW annotated dataset.

Two phases, each parallel over the data shards (``workers``; an episode never spans shards in LeRobot v3):

1. **label** (:func:`label_shard`): read only the profile's columns with pyarrow, convert orientations and
   gripper signals for all frames at once (numpy), then segment all its episodes at once
   (:func:`relabel.events.segment_episodes`, numpy over the concatenated frames and episode bounds);
2. **write** (:func:`write_shard`): rewrite each shard with the per-frame dense instruction as its task and the
   ``language_persistent`` / ``language_events`` columns (Arrow ``take``), streamed in row groups of whole
   episodes.

:func:`relabel` wraps both: it refuses to write into the source, builds the output in a temporary sibling
directory (videos and other files hard-linked, or copied, byte for byte), stages the language rows through
lerobot's ``EpisodeStaging`` and checks them with its ``StagingValidator``, updates ``meta/`` (tasks, episodes,
stats, ``info.json``) so ``LeRobotDataset(root=out)`` reloads it, writes the segments file and the report,
and finally moves the directory into place. The source is only ever read.

Performance (``bench/relabel.py``): labeling runs at about 2.5x the time of reading its columns alone; end to
end, most of the time is the format itself, re-reading every source column and writing each frame's copy of
its episode's language rows (the bench prints that floor as (c)).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from relabel import signals
from relabel.anchors import ANCHOR_KEYS, LabelMap, nearest_anchor
from relabel.errors import NothingLabeledError, OutputPathError, ProfileError, SourceDatasetError
from relabel.events import (
    EpisodeLabels,
    EventConfig,
    gripper_state,
    name_grasp_sides,
    segment_episodes,
)
from relabel.profiles import Profile, check_profile_fits, load_profile
from steer_common.errors import DatasetIOError
from steer_common.lerobot_io import DatasetLayout, episode_bounds, open_layout, read_columns
from steer_common.tasks import parse_original_task

STEER_DIR = "steer"
SEGMENTS_FILE = "segments.jsonl"
SUMMARY_FILE = "summary.json"


@dataclass
class RelabelConfig:
    """Options of one relabeling run.

    Attributes:
        profile: built-in profile name, path to a YAML/JSON profile, or a :class:`Profile`.
        events: thresholds of the event rules.
        label_map: path to a label-map file (anchor/cluster -> approach name); default names otherwise.
        object_name: use this object name for every episode instead of parsing the original task.
        workers: processes for the per-shard phases (1 = in process).
        overwrite: replace an existing output directory (never the source).
        link_files: hard-link videos and other unchanged files (falls back to copying across filesystems);
            ``False`` always copies.
        report: write the HTML/PNG report under ``<out>/steer/``.
        name_sides: say which side a side grasp comes from ("grasp the pink cup from the left side", the
            robot's left along the profile's ``left_axis``) instead of the plain "from the side"
            (:func:`relabel.events.name_grasp_sides`).
    """

    profile: str | Path | Profile = "steer-sim"
    events: EventConfig = field(default_factory=EventConfig)
    label_map: str | Path | None = None
    object_name: str | None = None
    workers: int = 1
    overwrite: bool = False
    link_files: bool = True
    report: bool = True
    name_sides: bool = False


@dataclass
class RelabelResult:
    """What a run produced: per-episode labels, output paths and timings (seconds)."""

    episodes: list[EpisodeLabels]
    output: Path | None
    segments_path: Path | None
    report_path: Path | None
    timings: dict[str, float]
    total_frames: int
    validator_warnings: list[str] = field(default_factory=list)

    @property
    def labeled(self) -> list[EpisodeLabels]:
        return [e for e in self.episodes if e.skipped is None]

    @property
    def skipped(self) -> list[EpisodeLabels]:
        return [e for e in self.episodes if e.skipped is not None]


# ---------------------------------------------------------------------------------------------------------
# Phase 1: labeling


@dataclass(frozen=True)
class _ShardJob:
    path: str
    profile: Profile
    names: tuple[str, ...]
    events: EventConfig
    tasks: dict[int, str]
    fps: float
    object_name: str | None
    env_objects: tuple[str, ...]
    name_sides: bool = False


def _object_for(task: str, job: _ShardJob) -> tuple[str | None, str | None]:
    if job.object_name:
        return job.object_name, None
    parsed = parse_original_task(task)
    if parsed is not None:
        return parsed.obj, None
    if len(job.env_objects) == 1:
        return job.env_objects[0], None
    return None, (
        f"task {task!r} fits no original-task template (pick X, knock X over, place X upright, move X near Y) "
        "and the object cannot be read from the environment state; pass --object NAME"
    )


def _place_target(task: str) -> str | None:
    """The object a "move X near Y" task carries X to (its place segments say "near Y"), else None."""
    parsed = parse_original_task(task)
    return parsed.obj2 if parsed is not None and parsed.kind == "move_near" else None


def _move_target(task: str) -> str | None:
    """The object a "move X over Y" task carries X over (its carry says "move X over Y"), else None."""
    parsed = parse_original_task(task)
    return parsed.obj2 if parsed is not None and parsed.kind == "move_over" else None


@dataclass
class ShardSignals:
    """The per-frame signals of one data shard that events are detected from (global frame arrays)."""

    episodes: np.ndarray  # episode indices, shard order
    starts: np.ndarray  # their first frames
    stops: np.ndarray  # one past their last frames
    task_index: np.ndarray  # per frame
    bad_orientation: np.ndarray  # per frame: NaN or non-unit/zero-norm orientation
    closedness: np.ndarray  # per frame, in [0, 1] (NaN where the gripper signal is)
    state: np.ndarray  # debounced gripper state, 1 closed
    approach: np.ndarray  # (N, 3) unit approach vectors
    anchor_idx: np.ndarray  # nearest anchor of each approach vector
    height: np.ndarray  # end-effector height (NaN as 0)


def _orientations(
    data: dict[str, np.ndarray], prof: Profile, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rotation matrices, bad-orientation mask, height)`` of every frame, by forward kinematics or from the
    profile's orientation feature (bad frames replaced by the identity before conversion)."""
    pos_raw = data[prof.position.feature] if prof.position is not None else None
    if prof.fk is not None:
        from relabel.fk import forward_kinematics

        mats, fk_pos = forward_kinematics(data[prof.fk.feature], prof.fk)
        bad = ~np.isfinite(mats.reshape(n, 9)).all(axis=1)
        height = (
            signals.heights(pos_raw, prof, n)
            if pos_raw is not None
            else fk_pos @ (np.asarray(prof.up_axis) / np.linalg.norm(prof.up_axis))
        )
        return mats, bad, height
    assert prof.orientation is not None
    spec = prof.orientation
    raw = data[spec.feature]
    bad = signals.orientation_problems(raw, spec)
    safe = raw.astype(np.float64, copy=True)
    if bad.any():
        identity = {
            "quat_xyzw": [0, 0, 0, 1],
            "quat_wxyz": [1, 0, 0, 0],
            "matrix": np.eye(3).ravel(),
            "rot6d": [1, 0, 0, 0, 1, 0],
        }
        block = safe[:, spec.start : spec.stop]
        block[bad] = identity.get(spec.format, 0.0)
        safe[:, spec.start : spec.stop] = block
    return signals.orientation_matrices(safe, spec), bad, signals.heights(pos_raw, prof, n)


def shard_signals(job: _ShardJob) -> ShardSignals:
    """Read the profile's columns of one shard (pyarrow) and convert them to signals, all frames at once."""
    prof = job.profile
    try:
        data = read_columns(job.path, ["episode_index", "task_index"] + prof.needed_columns())
    except DatasetIOError as exc:
        raise ProfileError(f"profile {prof.name!r} does not fit: {exc}") from exc
    eps, starts, stops = episode_bounds(data["episode_index"])
    mats, bad, height = _orientations(data, prof, data["episode_index"].size)
    approach = signals.approach_vectors(mats, prof.approach_axis)
    closed = signals.gripper_closedness(data[prof.gripper.feature], prof.gripper)
    min_run = max(1, round(prof.gripper.debounce_s * job.fps))
    return ShardSignals(
        episodes=eps,
        starts=starts,
        stops=stops,
        task_index=data["task_index"],
        bad_orientation=bad,
        closedness=closed,
        state=gripper_state(
            closed, starts, stops, prof.gripper.close_threshold, prof.gripper.open_threshold, min_run
        ),
        approach=approach,
        anchor_idx=nearest_anchor(approach),
        height=np.nan_to_num(height),
    )


def _unusable_episodes(
    job: _ShardJob,
    sig: ShardSignals,
    tasks: list[str],
    objects: dict[str, tuple[str | None, str | None]],
) -> list[EpisodeLabels | None]:
    """Per episode: skipped labels when its object is unknown (``objects``: :func:`_object_for` of each
    task), an orientation is bad or the gripper signal is NaN throughout; None for the episodes to segment."""
    n_ep = sig.episodes.size
    starts, stops = sig.starts, sig.stops
    n_bad = np.add.reduceat(sig.bad_orientation.astype(np.int64), starts) if n_ep else np.zeros(0, np.int64)
    n_nan = np.add.reduceat(np.isnan(sig.closedness).astype(np.int64), starts) if n_ep else n_bad
    all_nan = n_nan == (stops - starts)
    first_bad = np.zeros(n_ep, dtype=np.int64)
    if n_bad.any():
        pos = np.flatnonzero(sig.bad_orientation)
        first_bad = pos[np.minimum(np.searchsorted(pos, starts), pos.size - 1)] - starts
    fmt = job.profile.orientation.format if job.profile.orientation else "fk"
    out: list[EpisodeLabels | None] = [None] * n_ep
    for i in range(n_ep):
        e, length, task = int(sig.episodes[i]), int(stops[i] - starts[i]), tasks[i]
        obj, why = objects[task]
        if why is None and n_bad[i]:
            why = (
                f"{int(n_bad[i])} frame(s) with NaN or non-unit/zero-norm orientation (first at frame "
                f"{int(first_bad[i])}); check the profile's orientation format ({fmt})"
            )
        elif why is None and all_nan[i]:
            why = "gripper signal is NaN throughout"
        if why is not None:
            out[i] = EpisodeLabels(episode_index=e, length=length, task=task, object=obj, skipped=why)
    return out


def label_shard(job: _ShardJob) -> list[EpisodeLabels]:
    """Label every episode of one data shard (see the module docstring)."""
    sig = shard_signals(job)
    tasks = (
        [job.tasks.get(int(t), "") for t in sig.task_index[sig.starts].tolist()] if sig.starts.size else []
    )
    objects = {t: _object_for(t, job) for t in set(tasks)}
    near = {t: _place_target(t) for t in objects}  # "move X near Y": the place segments say "near Y"
    over = {t: _move_target(t) for t in objects}  # "move X over Y": the carry says "move X over Y"
    out = _unusable_episodes(job, sig, tasks, objects)
    sel = [i for i, e in enumerate(out) if e is None]
    if sel:
        labels = segment_episodes(
            episode_index=sig.episodes[sel],
            starts=sig.starts[sel],
            stops=sig.stops[sel],
            tasks=[tasks[i] for i in sel],
            objs=[str(objects[tasks[i]][0]) for i in sel],
            nears=[near[tasks[i]] for i in sel],
            overs=[over[tasks[i]] for i in sel],
            state=sig.state,
            approach=sig.approach,
            anchor_idx=sig.anchor_idx,
            height=sig.height,
            fps=job.fps,
            label_map=LabelMap(dict(zip(ANCHOR_KEYS, job.names, strict=True))),
            cfg=job.events,
        )
        for i, e in zip(sel, labels, strict=True):
            out[i] = e
    labeled = [e for e in out if e is not None]
    if job.name_sides:
        for e in labeled:
            if e.skipped is None:
                name_grasp_sides(e, job.profile.left_axis)
    return labeled


def _env_objects(layout: DatasetLayout) -> tuple[str, ...]:
    names = layout.feature_names("observation.environment_state") or []
    objs: list[str] = []
    for n in names:
        base = n.split(".")[0]
        if "." in n and base.replace("_", " ") not in objs:
            objs.append(base.replace("_", " "))
    return tuple(objs)


def _run_jobs(fn: Any, jobs: list[Any], workers: int, pool: Any = None) -> list[Any]:
    if pool is not None and len(jobs) > 1:
        return list(pool.map(fn, jobs))
    if workers <= 1 or len(jobs) <= 1:
        return [fn(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as p:
        return list(p.map(fn, jobs))


def _label_shards(
    src: str | Path, config: RelabelConfig, layout: DatasetLayout | None = None, pool: Any = None
) -> tuple[DatasetLayout, Profile, list[list[EpisodeLabels]]]:
    try:
        layout = layout or open_layout(src)
    except DatasetIOError as exc:
        raise SourceDatasetError(str(exc)) from exc
    profile = load_profile(config.profile)
    problems = check_profile_fits(profile, layout.features)
    if problems:
        raise ProfileError(
            f"profile {profile.name!r} does not fit {layout.root}: "
            + "; ".join(problems)
            + ". Run `steer relabel SRC --inspect` for a suggested profile, or pass --profile FILE"
        )
    label_map = LabelMap.load(config.label_map) if config.label_map else LabelMap()
    names = tuple(label_map.mapping[k] for k in ANCHOR_KEYS)
    jobs = [
        _ShardJob(
            str(p),
            profile,
            names,
            config.events,
            layout.tasks,
            layout.fps,
            config.object_name,
            _env_objects(layout),
            name_sides=config.name_sides,
        )
        for p in layout.data_files
    ]
    return layout, profile, _run_jobs(label_shard, jobs, config.workers, pool)


def label_dataset(
    src: str | Path, config: RelabelConfig | None = None, layout: DatasetLayout | None = None
) -> tuple[DatasetLayout, Profile, list[EpisodeLabels]]:
    """Phase 1 only: label every episode of ``src`` without writing anything.

    Raises:
        SourceDatasetError: the source is missing or half-written.
        ProfileError: the profile does not fit the dataset's features.
    """
    layout, profile, shards = _label_shards(src, config or RelabelConfig(), layout)
    episodes = [e for shard in shards for e in shard]
    episodes.sort(key=lambda e: e.episode_index)
    return layout, profile, episodes


# ---------------------------------------------------------------------------------------------------------
# Phase 2: writing


#: Target rows per parquet row group of the written data files. Row groups hold whole episodes (a group ends
#: at the first episode boundary at or after this many rows): one row group per episode, as lerobot's recorder
#: writes, costs more than twice the write time on datasets of short episodes, for no reader that needs it.
ROW_GROUP_FRAMES = 65_536


@dataclass(frozen=True)
class _WriteJob:
    src: str
    dst: str
    episodes: np.ndarray  # episode indices in shard order
    lengths: np.ndarray  # their frame counts
    task_index: np.ndarray  # new per-frame task index, shard order
    rows: dict[int, list[dict[str, Any]]]  # language_persistent rows of this shard's episodes
    row_group_frames: int = ROW_GROUP_FRAMES


def episode_row_groups(episode_index: np.ndarray, target: int) -> list[tuple[int, int]]:
    """``(start, stop)`` row ranges of at least ``target`` rows (the last may be shorter), cut at episode boundaries."""
    _, starts, stops = episode_bounds(episode_index)
    if not starts.size:
        return []
    if target <= 1:
        return list(zip(starts.tolist(), stops.tolist(), strict=True))
    groups: list[tuple[int, int]] = []
    a = 0
    # episode stops at or past each multiple of the target, relative to the current group's start
    for b in stops.tolist():
        if b - a >= target:
            groups.append((a, b))
            a = b
    if a < int(stops[-1]):
        groups.append((a, int(stops[-1])))
    return groups


def _dictionary_columns(schema: Any) -> list[str]:
    """Columns worth dictionary encoding: index columns with few values and the language leaves."""
    cols = [c for c in ("episode_index", "task_index") if c in schema.names]
    for leaf in ("role", "content", "style", "timestamp"):
        cols.append(f"language_persistent.list.element.{leaf}")
    return cols


def _leaf_paths(field: Any, prefix: str = "") -> list[str]:
    """Parquet column paths of an Arrow field's leaves (lists as ``name.list.element``, as pyarrow writes them)."""
    import pyarrow as pa

    name = prefix + field.name
    t = field.type
    if pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t):
        return _leaf_paths(t.value_field, name + ".list.")
    if pa.types.is_struct(t):
        return [p for i in range(t.num_fields) for p in _leaf_paths(t.field(i), name + ".")]
    return [name]


def _open_writer(path: str | Path, schema: Any, row_group_frames: int) -> Any:
    """A ``ParquetWriter`` with the data files' encoding options (see :func:`write_table_episode_row_groups`)."""
    import pyarrow.parquet as pq

    use_dict: Any = True if row_group_frames <= 1 else _dictionary_columns(schema)
    # min/max statistics of the language leaves serve no reader (nobody filters on a row's content) and cost
    # ~15% of the write: each frame repeats its episode's whole row list
    stats = [p for f in schema if not f.name.startswith("language_") for p in _leaf_paths(f)]
    return pq.ParquetWriter(
        str(path), schema, compression="snappy", use_dictionary=use_dict, write_statistics=stats
    )


def write_table_episode_row_groups(
    table: Any, path: str | Path, row_group_frames: int = ROW_GROUP_FRAMES
) -> None:
    """Write ``table`` with row groups of whole episodes (``row_group_frames`` 1: one per episode, like lerobot)."""
    ep = table.column("episode_index").to_numpy()
    writer = _open_writer(path, table.schema, row_group_frames)
    try:
        for a, b in episode_row_groups(ep, row_group_frames):
            writer.write_table(table.slice(a, b - a), row_group_size=b - a)
    finally:
        writer.close()


def write_table_one_row_group_per_episode(table: Any, path: str | Path) -> None:
    """Write ``table`` with one row group per episode (as lerobot's recorder and annotation writer do)."""
    write_table_episode_row_groups(table, path, row_group_frames=1)


def write_shard(job: _WriteJob) -> None:
    """Rewrite one shard: new ``task_index`` per frame plus the language columns.

    Streamed one output row group at a time (source row groups read, language columns built, written), so
    peak memory is one group's worth, not the whole shard's per-frame language lists (hundreds of MB per
    million frames).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from relabel.language import empty_persistent, language_columns

    pf = pq.ParquetFile(job.src)
    ep = pf.read(columns=["episode_index"]).column(0).to_numpy()
    eps, starts, stops = episode_bounds(ep)
    if not (np.array_equal(eps, job.episodes) and np.array_equal(stops - starts, job.lengths)):
        raise SourceDatasetError(f"{job.src} changed while it was being relabeled; run again")
    meta = pf.metadata
    rg_start = np.zeros(meta.num_row_groups + 1, dtype=np.int64)
    np.cumsum([meta.row_group(i).num_rows for i in range(meta.num_row_groups)], out=rg_start[1:])
    # one shard-wide type for the persistent column: a group of skipped episodes only must match the rest
    any_rows = any(job.rows.get(int(e)) for e in eps.tolist())
    keep = [
        n
        for n in pf.schema_arrow.names
        if n not in ("subtask_index", "language_persistent", "language_events", "tools")
    ]
    writer = None
    try:
        # an empty shard still gets a file with the schema: one empty group
        for a, b in episode_row_groups(ep, job.row_group_frames) or [(0, 0)]:
            i0 = max(0, int(np.searchsorted(rg_start, a, side="right")) - 1)
            i1 = int(np.searchsorted(rg_start, b, side="left"))
            part = pf.read_row_groups(list(range(i0, i1)), columns=keep)
            part = part.slice(a - int(rg_start[i0]), b - a)
            persistent, events = language_columns(ep[a:b], job.rows)
            if any_rows and not pa.types.is_struct(persistent.type.value_type):
                persistent = empty_persistent(b - a)
            cols = [
                pa.array(job.task_index[a:b]) if name == "task_index" else part.column(name) for name in keep
            ]
            table = pa.Table.from_arrays(
                [*cols, persistent, events], names=[*keep, "language_persistent", "language_events"]
            )
            if writer is None:
                writer = _open_writer(job.dst, table.schema, job.row_group_frames)
            writer.write_table(table, row_group_size=b - a)
    finally:
        if writer is not None:
            writer.close()


def _link_or_copy(src: Path, dst: Path, link: bool) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if link:
        try:
            os.link(src, dst)
            return
        except OSError:
            pass
    shutil.copy2(src, dst)


def _check_output(src: Path, out: Path, overwrite: bool) -> None:
    s, o = src.resolve(), out.resolve()
    if o == s or s in o.parents:
        raise OutputPathError(
            f"output {out} is the source dataset or inside it; the source is never modified: "
            "choose a new directory, e.g. " + str(s.parent / (s.name + "_steer"))
        )
    if o in s.parents:
        raise OutputPathError(
            f"output {out} contains the source dataset {src}; choose a directory outside it"
        )
    if o.exists() and not overwrite:
        raise OutputPathError(
            f"output {out} already exists; pass --overwrite to replace it or choose another path"
        )


_STAT_NAMES = ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99")
_QUANTILES = np.array([0.01, 0.10, 0.50, 0.90, 0.99])


def _stats(values: np.ndarray) -> dict[str, list[float]]:
    """``meta/stats.json`` statistics of the new ``task_index`` column, with exact quantiles (``np.quantile``).

    Not lerobot's ``compute_stats.get_feature_stats``: its quantiles come from a 5000-bin histogram, so on
    integer task indices they are off by up to ~2e-3 (q50 2.0017 for 2.0, q01 -1e-10 for 0.0 on a 2102-frame
    dataset) and its std differs in the last bit.
    """
    v = values.astype(np.float64)
    qs = np.quantile(v, _QUANTILES) if v.size else np.zeros(5)
    return {
        "min": [float(v.min())],
        "max": [float(v.max())],
        "mean": [float(v.mean())],
        "std": [float(v.std())],
        "count": [int(v.size)],
        "q01": [float(qs[0])],
        "q10": [float(qs[1])],
        "q50": [float(qs[2])],
        "q90": [float(qs[3])],
        "q99": [float(qs[4])],
    }


def segment_stats(values: np.ndarray, offsets: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`_stats` of every segment ``values[offsets[i]:offsets[i+1]]`` at once (segments non-empty).

    Same numbers as ``np.quantile`` (linear method, numpy's lerp), ``mean`` and ``std`` per segment; vectorized
    with ``reduceat`` and one sort, for the per-episode ``stats/task_index/*`` of ``meta/episodes``.
    """
    v = np.asarray(values, dtype=np.float64)
    starts = offsets[:-1]
    n = np.diff(offsets)
    if not n.size:
        return {k: np.zeros(0) for k in _STAT_NAMES}
    seg = np.repeat(np.arange(n.size), n)
    srt = v[np.lexsort((v, seg))]
    out: dict[str, np.ndarray] = {
        "min": srt[starts],
        "max": srt[offsets[1:] - 1],
        "count": n.astype(np.int64),
    }
    mean = np.add.reduceat(v, starts) / n
    out["mean"] = mean
    d = v - np.repeat(mean, n)
    out["std"] = np.sqrt(np.add.reduceat(d * d, starts) / n)
    for q, name in zip(_QUANTILES, ("q01", "q10", "q50", "q90", "q99"), strict=True):
        vi = (n - 1) * q
        lo = np.floor(vi).astype(np.int64)
        hi = np.minimum(lo + 1, n - 1)
        t = vi - lo
        a, b = srt[starts + lo], srt[starts + hi]
        diff = b - a
        r = a + diff * t
        r = np.where(t >= 0.5, b - diff * (1 - t), r)
        out[name] = r
    return out


def _update_episodes_meta(
    tmp: Path,
    layout: DatasetLayout,
    seen_tasks: dict[int, list[str]],
    stats: dict[str, np.ndarray],
    position: dict[int, int],
) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    for src in layout.episode_files:
        rel = src.relative_to(layout.root)
        t = pq.read_table(src)
        eps = t.column("episode_index").to_pylist()
        pos = np.array([position[e] for e in eps], dtype=np.int64)
        if "tasks" in t.column_names:
            i = t.column_names.index("tasks")
            t = t.set_column(
                i, t.schema.field(i), pa.array([seen_tasks[e] for e in eps], type=t.schema.field(i).type)
            )
        for stat in _STAT_NAMES:
            name = f"stats/task_index/{stat}"
            if name not in t.column_names:
                continue
            i = t.column_names.index(name)
            field_ = t.schema.field(i)
            vals = stats[stat][pos]
            vals = vals.astype(np.int64) if stat == "count" else vals.astype(np.float64)
            arr = pa.ListArray.from_arrays(pa.array(np.arange(vals.size + 1, dtype=np.int32)), pa.array(vals))
            t = t.set_column(i, field_, arr.cast(field_.type) if arr.type != field_.type else arr)
        dst = tmp / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(t, dst)


def _frame_tasks(
    episodes: list[EpisodeLabels], task_id: dict[str, int]
) -> tuple[np.ndarray, np.ndarray, dict[int, list[str]]]:
    """Per-frame new task index of every episode (concatenated in ``episodes`` order), its offsets, seen tasks."""
    lengths = np.array([e.length for e in episodes], dtype=np.int64)
    offsets = np.zeros(len(episodes) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    default = np.empty(len(episodes), dtype=np.int64)
    seg_start: list[int] = []
    seg_len: list[int] = []
    seg_tid: list[int] = []
    seen: dict[int, list[str]] = {}
    for i, e in enumerate(episodes):
        if e.skipped is None:
            default[i] = task_id[e.segments[0].instruction] if e.segments else task_id[e.task]
            base = int(offsets[i])
            for sg in e.segments:
                seg_start.append(base + sg.start)
                seg_len.append(sg.end - sg.start)
                seg_tid.append(task_id[sg.instruction])
            seen[e.episode_index] = list(dict.fromkeys(sg.instruction for sg in e.segments))
        else:
            default[i] = task_id[e.task]
            seen[e.episode_index] = [e.task]
    ids = np.repeat(default, lengths)
    if seg_len:
        sl = np.asarray(seg_len, dtype=np.int64)
        cum = np.zeros(sl.size, dtype=np.int64)
        np.cumsum(sl[:-1], out=cum[1:])
        idx = np.arange(int(sl.sum()), dtype=np.int64) + np.repeat(np.asarray(seg_start) - cum, sl)
        ids[idx] = np.repeat(np.asarray(seg_tid, dtype=np.int64), sl)
    return ids, offsets, seen


def relabel(src: str | Path, out: str | Path, config: RelabelConfig | None = None) -> RelabelResult:
    """Relabel ``src`` into the NEW dataset ``out`` (see the module docstring).

    Raises:
        OutputPathError: ``out`` is (inside) the source, contains it, or exists without ``overwrite``.
        SourceDatasetError, ProfileError: unusable source or profile (nothing is written).
        NothingLabeledError: every episode was skipped (nothing is written; the reasons are in the message).
    """
    config = config or RelabelConfig()
    src, out = Path(src), Path(out)
    _check_output(src, out, config.overwrite)
    try:
        layout = open_layout(src)
    except DatasetIOError as exc:
        raise SourceDatasetError(str(exc)) from exc
    n_jobs = min(config.workers, len(layout.data_files))
    pool = ProcessPoolExecutor(max_workers=n_jobs) if n_jobs > 1 else None
    try:
        return _relabel(src, out, config, layout, pool)
    finally:
        if pool is not None:
            pool.shutdown()


def _task_table(episodes: list[EpisodeLabels]) -> list[str]:
    """Every dense instruction plus the original task where a frame keeps it (skipped episodes, frames
    before the first segment), sorted: the new ``meta/tasks.parquet``."""
    all_tasks: set[str] = set()
    for e in episodes:
        if e.skipped is None:
            all_tasks.update(s.instruction for s in e.segments)
            if any(s.start > 0 for s in e.segments[:1]) or not e.segments:
                all_tasks.add(e.task)
        else:
            all_tasks.add(e.task)
    return sorted(all_tasks)


def _language_rows(
    labeled: list[EpisodeLabels], fps: float
) -> tuple[dict[int, list[dict[str, Any]]], dict[int, np.ndarray]]:
    """The ``language_persistent`` rows of every labeled episode and the frame timestamps per length."""
    from relabel.language import persistent_rows

    rows: dict[int, list[dict[str, Any]]] = {}
    timestamps: dict[int, np.ndarray] = {}
    for e in labeled:
        ts = timestamps.get(e.length)
        if ts is None:
            ts = (np.arange(e.length, dtype=np.float32) / np.float32(fps)).astype(np.float32)
            timestamps[e.length] = ts
        rows[e.episode_index] = persistent_rows(e, ts)
    return rows, timestamps


def _copy_unchanged(layout: DatasetLayout, dst: Path, link: bool) -> None:
    """Hard-link (or copy) every source file the relabeling does not rewrite (videos, images, ...)."""
    rewritten = {"meta/info.json", "meta/tasks.parquet", "meta/stats.json"}
    for path in layout.root.rglob("*"):
        if not path.is_file():
            continue
        rel = path.relative_to(layout.root).as_posix()
        if rel in rewritten or rel.startswith(("data/", "meta/episodes/", STEER_DIR + "/")):
            continue
        _link_or_copy(path, dst / rel, link)


def _write_jobs(
    layout: DatasetLayout,
    shards: list[list[EpisodeLabels]],
    dst: Path,
    ids: np.ndarray,
    ep_off: np.ndarray,
    position: dict[int, int],
    rows: dict[int, list[dict[str, Any]]],
) -> list[_WriteJob]:
    """One :class:`_WriteJob` per source shard: its frames' new task indices and its episodes' rows."""
    jobs = []
    for p, shard in zip(layout.data_files, shards, strict=True):
        rel = p.relative_to(layout.root)
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        pos = np.array([position[e.episode_index] for e in shard], dtype=np.int64)
        if pos.size and np.array_equal(pos, np.arange(pos[0], pos[0] + pos.size)):
            frame_ids = ids[ep_off[pos[0]] : ep_off[pos[-1] + 1]]
        else:
            frame_ids = np.concatenate([ids[ep_off[i] : ep_off[i + 1]] for i in pos] or [ids[:0]])
        jobs.append(
            _WriteJob(
                str(p),
                str(dst / rel),
                np.array([e.episode_index for e in shard], dtype=np.int64),
                np.array([e.length for e in shard], dtype=np.int64),
                frame_ids,
                {e.episode_index: rows[e.episode_index] for e in shard if e.skipped is None},
            )
        )
    return jobs


def _write_segments(
    steer_dir: Path,
    src: Path,
    profile: Profile,
    config: RelabelConfig,
    episodes: list[EpisodeLabels],
    warnings: list[str],
) -> None:
    """``steer/segments.jsonl`` (one episode's labels per line) and ``steer/summary.json``."""
    steer_dir.mkdir(parents=True, exist_ok=True)
    with open(steer_dir / SEGMENTS_FILE, "w") as f:
        f.writelines(json.dumps(e.to_dict()) + "\n" for e in episodes)
    summary = {
        "source": str(src.resolve()),
        "profile": profile.to_dict(),
        "events": config.events.__dict__,
        "episodes": len(episodes),
        "labeled": sum(e.skipped is None for e in episodes),
        "skipped": {str(e.episode_index): e.skipped for e in episodes if e.skipped},
        "validator_warnings": warnings[:20],
    }
    (steer_dir / SUMMARY_FILE).write_text(json.dumps(summary, indent=2))


@contextlib.contextmanager
def _staged_directory(out: Path) -> Iterator[Path]:
    """A new temporary sibling of ``out`` to build it in: moved into place (replacing ``out``) when the block
    ends, removed when it raises, so ``out`` is never seen half-written. The files inside are written
    plainly; the directory rename is the atomic step (``steer_common.files.atomic_write`` is for files)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        yield tmp
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _relabel(src: Path, out: Path, config: RelabelConfig, layout: DatasetLayout, pool: Any) -> RelabelResult:
    timings: dict[str, float] = {}

    def timed(name: str, since: float) -> float:
        now = time.perf_counter()
        timings[name] = now - since
        return now

    t0 = t = time.perf_counter()
    layout, profile, shards = _label_shards(src, config, layout, pool)
    episodes = sorted((e for shard in shards for e in shard), key=lambda e: e.episode_index)
    t = timed("label", t)
    labeled = [e for e in episodes if e.skipped is None]
    if not labeled:
        reasons = sorted({e.skipped or "" for e in episodes})
        raise NothingLabeledError(
            f"no episode of {src} could be labeled ({len(episodes)} skipped): " + " | ".join(reasons[:5])
        )
    task_list = _task_table(episodes)
    ids, ep_off, seen_tasks = _frame_tasks(episodes, {task: i for i, task in enumerate(task_list)})
    position = {e.episode_index: i for i, e in enumerate(episodes)}
    t = timed("tasks", t)
    # language rows through lerobot's staging + validator
    from relabel.language import validate_rows

    rows, timestamps = _language_rows(labeled, layout.fps)
    report_path = None
    with _staged_directory(out) as tmp:
        staging = tmp / STEER_DIR / "staging"
        recordings = [(e.episode_index, e.task, timestamps[e.length]) for e in labeled]
        warnings, _ = validate_rows(staging, rows, recordings, layout.video_keys)
        t = timed("language_rows", t)
        _copy_unchanged(layout, tmp, config.link_files)
        t = timed("copy_files", t)
        _run_jobs(
            write_shard, _write_jobs(layout, shards, tmp, ids, ep_off, position, rows), config.workers, pool
        )
        t = timed("write_data", t)
        _write_meta(tmp, layout, task_list, ids, ep_off, seen_tasks, position)
        t = timed("write_meta", t)
        shutil.rmtree(staging, ignore_errors=True)
        _write_segments(tmp / STEER_DIR, src, profile, config, episodes, warnings)
        t = timed("segments", t)
        if config.report:
            from relabel.report import write_report

            report_path = write_report(tmp / STEER_DIR, episodes, title=f"STEER relabel of {src.name}")
            timed("report", t)
    timings["total"] = time.perf_counter() - t0
    return RelabelResult(
        episodes=episodes,
        output=out,
        segments_path=out / STEER_DIR / SEGMENTS_FILE,
        report_path=(out / STEER_DIR / report_path.name) if report_path else None,
        timings=timings,
        total_frames=sum(e.length for e in episodes),
        validator_warnings=warnings,
    )


def _write_meta(
    tmp: Path,
    layout: DatasetLayout,
    task_list: list[str],
    ids: np.ndarray,
    ep_off: np.ndarray,
    seen_tasks: dict[int, list[str]],
    position: dict[int, int],
) -> None:
    import pandas as pd

    tasks_df = pd.DataFrame(
        {"task_index": np.arange(len(task_list), dtype=np.int64)}, index=pd.Index(task_list, name="task")
    )
    (tmp / "meta").mkdir(parents=True, exist_ok=True)
    tasks_df.to_parquet(tmp / "meta" / "tasks.parquet")
    _update_episodes_meta(tmp, layout, seen_tasks, segment_stats(ids, ep_off), position)
    stats_path = layout.root / "meta" / "stats.json"
    if stats_path.is_file():
        stats = json.loads(stats_path.read_text())
        if "task_index" in stats:
            stats["task_index"] = _stats(ids)
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=4))
    info = json.loads(json.dumps(layout.info))
    info["total_tasks"] = len(task_list)
    info["features"]["language_persistent"] = {"dtype": "language", "shape": [1], "names": None}
    info["features"]["language_events"] = {"dtype": "language", "shape": [1], "names": None}
    tools = info.get("tools") or []
    if not any((t.get("function") or {}).get("name") == "say" for t in tools if isinstance(t, dict)):
        from lerobot.datasets.language import SAY_TOOL_SCHEMA

        info["tools"] = [*tools, SAY_TOOL_SCHEMA]
    (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=4))
