"""The relabeling pipeline: read signal columns per shard, detect events, write a NEW annotated dataset.

Two phases, each parallel over the data shards (``workers``; an episode never spans shards in LeRobot v3):

1. **label** (:func:`label_shard`): read only the profile's columns with pyarrow, convert orientations and
   gripper signals for all frames at once (numpy), then segment each episode (:mod:`relabel.events`);
2. **write** (:func:`write_shard`): rewrite each shard with the per-frame dense instruction as its task and the
   ``language_persistent`` / ``language_events`` columns, one row group per episode.

:func:`relabel` wraps both: it refuses to write into the source, builds the output in a temporary sibling
directory (videos and other files hard-linked, or copied, byte for byte), stages the language rows through
lerobot's ``EpisodeStaging`` and checks them with its ``StagingValidator``, updates ``meta/`` (tasks, episodes,
stats, ``info.json``) so ``LeRobotDataset(root=out)`` reloads it, writes the segments file and the report,
and finally moves the directory into place. The source is only ever read.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from relabel import signals
from relabel.anchors import LabelMap, nearest_anchor
from relabel.errors import NothingLabeledError, OutputPathError, ProfileError, SourceDatasetError
from relabel.events import EpisodeLabels, EventConfig, gripper_state, segment_episode
from relabel.profiles import Profile, check_profile_fits, load_profile
from relabel.templates import parse_original_task
from steer_common.errors import DatasetIOError
from steer_common.lerobot_io import DatasetLayout, episode_bounds, open_layout, read_columns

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
    """

    profile: str | Path | Profile = "steer-sim"
    events: EventConfig = field(default_factory=EventConfig)
    label_map: str | Path | None = None
    object_name: str | None = None
    workers: int = 1
    overwrite: bool = False
    link_files: bool = True
    report: bool = True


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


def label_shard(job: _ShardJob) -> list[EpisodeLabels]:
    """Label every episode of one data shard (see the module docstring)."""
    prof = job.profile
    cols = ["episode_index", "task_index"] + prof.needed_columns()
    try:
        data = read_columns(job.path, cols)
    except DatasetIOError as exc:
        raise ProfileError(f"profile {prof.name!r} does not fit: {exc}") from exc
    ep_col = data["episode_index"]
    n = ep_col.size
    eps, starts, stops = episode_bounds(ep_col)
    if prof.fk is not None:
        from relabel.fk import forward_kinematics

        mats, fk_pos = forward_kinematics(data[prof.fk.feature], prof.fk)
        bad = ~np.isfinite(mats.reshape(n, 9)).all(axis=1)
        pos_raw = data[prof.position.feature] if prof.position is not None else None
        height = (
            signals.heights(pos_raw, prof, n)
            if pos_raw is not None
            else fk_pos @ (np.asarray(prof.up_axis) / np.linalg.norm(prof.up_axis))
        )
    else:
        assert prof.orientation is not None
        raw = data[prof.orientation.feature]
        bad = signals.orientation_problems(raw, prof.orientation)
        safe = raw.astype(np.float64, copy=True)
        if bad.any():
            fill = {"quat_xyzw": [0, 0, 0, 1], "quat_wxyz": [1, 0, 0, 0]}.get(prof.orientation.format)
            sl = slice(prof.orientation.start, prof.orientation.stop)
            block = safe[:, sl]
            block[bad] = fill if fill is not None else 0.0
            if prof.orientation.format in ("matrix",):
                block[bad] = np.eye(3).ravel()
            if prof.orientation.format == "rot6d":
                block[bad] = [1, 0, 0, 0, 1, 0]
            safe[:, sl] = block
        mats = signals.orientation_matrices(safe, prof.orientation)
        pos_raw = data[prof.position.feature] if prof.position is not None else None
        height = signals.heights(pos_raw, prof, n)
    approach = signals.approach_vectors(mats, prof.approach_axis)
    closed = signals.gripper_closedness(data[prof.gripper.feature], prof.gripper)
    min_run = max(1, round(prof.gripper.debounce_s * job.fps))
    state = gripper_state(
        closed, starts, stops, prof.gripper.close_threshold, prof.gripper.open_threshold, min_run
    )
    anchor_idx = nearest_anchor(approach)
    label_map = LabelMap(dict(zip(_keys(), job.names, strict=True)))
    task_idx = data["task_index"]
    out: list[EpisodeLabels] = []
    height = np.nan_to_num(height)
    for e, a, b in zip(eps.tolist(), starts.tolist(), stops.tolist(), strict=True):
        task = job.tasks.get(int(task_idx[a]), "")
        obj, why = _object_for(task, job)
        if why is not None:
            out.append(EpisodeLabels(episode_index=e, length=b - a, task=task, skipped=why))
            continue
        nbad = int(bad[a:b].sum())
        if nbad:
            first = int(np.flatnonzero(bad[a:b])[0])
            out.append(
                EpisodeLabels(
                    episode_index=e,
                    length=b - a,
                    task=task,
                    object=obj,
                    skipped=f"{nbad} frame(s) with NaN or non-unit/zero-norm orientation (first at frame {first}); "
                    f"check the profile's orientation format ({prof.orientation.format if prof.orientation else 'fk'})",
                )
            )
            continue
        if np.isnan(closed[a:b]).all():
            out.append(
                EpisodeLabels(
                    episode_index=e,
                    length=b - a,
                    task=task,
                    object=obj,
                    skipped="gripper signal is NaN throughout",
                )
            )
            continue
        out.append(
            segment_episode(
                episode_index=e,
                task=task,
                obj=str(obj),
                state=state[a:b],
                approach=approach[a:b],
                anchor_idx=anchor_idx[a:b],
                height=height[a:b],
                fps=job.fps,
                label_map=label_map,
                cfg=job.events,
            )
        )
    return out


def _keys() -> tuple[str, ...]:
    from relabel.anchors import ANCHOR_KEYS

    return ANCHOR_KEYS


def _env_objects(layout: DatasetLayout) -> tuple[str, ...]:
    names = layout.feature_names("observation.environment_state") or []
    objs: list[str] = []
    for n in names:
        base = n.split(".")[0]
        if "." in n and base.replace("_", " ") not in objs:
            objs.append(base.replace("_", " "))
    return tuple(objs)


def _run_jobs(fn: Any, jobs: list[Any], workers: int) -> list[Any]:
    if workers <= 1 or len(jobs) <= 1:
        return [fn(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        return list(pool.map(fn, jobs))


def label_dataset(
    src: str | Path, config: RelabelConfig | None = None, layout: DatasetLayout | None = None
) -> tuple[DatasetLayout, Profile, list[EpisodeLabels]]:
    """Phase 1 only: label every episode of ``src`` without writing anything.

    Raises:
        SourceDatasetError: the source is missing or half-written.
        ProfileError: the profile does not fit the dataset's features.
    """
    config = config or RelabelConfig()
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
    from relabel.anchors import ANCHOR_KEYS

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
        )
        for p in layout.data_files
    ]
    results = _run_jobs(label_shard, jobs, config.workers)
    episodes = [e for shard in results for e in shard]
    episodes.sort(key=lambda e: e.episode_index)
    return layout, profile, episodes


# ---------------------------------------------------------------------------------------------------------
# Phase 2: writing


@dataclass(frozen=True)
class _WriteJob:
    src: str
    dst: str
    frame_task: dict[int, list[tuple[int, int, int]]]  # episode -> [(start, end, task_index)]
    default_task: dict[int, int]  # episode -> task index for uncovered frames
    rows: dict[int, list[dict[str, Any]]]


def write_table_one_row_group_per_episode(table: Any, path: str | Path) -> None:
    """Write ``table`` with one row group per episode (as lerobot's recorder and annotation writer do)."""
    import pyarrow.parquet as pq

    ep = table.column("episode_index").to_numpy()
    starts = np.concatenate(([0], np.flatnonzero(np.diff(ep)) + 1)) if ep.size else np.zeros(0, dtype=int)
    stops = np.append(starts[1:], ep.size)
    writer = pq.ParquetWriter(str(path), table.schema, compression="snappy", use_dictionary=True)
    try:
        for a, b in zip(starts, stops, strict=True):
            writer.write_table(table.slice(int(a), int(b - a)))
    finally:
        writer.close()


def write_shard(job: _WriteJob) -> None:
    """Rewrite one shard: new ``task_index`` per frame plus the language columns."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from relabel.language import language_columns

    table = pq.read_table(job.src)
    ep = table.column("episode_index").to_numpy()
    eps, starts, stops = episode_bounds(ep)
    task_index = table.column("task_index").to_numpy().astype(np.int64, copy=True)
    for e, a, b in zip(eps.tolist(), starts.tolist(), stops.tolist(), strict=True):
        if e in job.default_task:
            task_index[a:b] = job.default_task[e]
        for s, t, ti in job.frame_task.get(e, []):
            task_index[a + s : a + t] = ti
    persistent, events = language_columns(ep, job.rows)
    cols, names = [], []
    for name in table.column_names:
        if name in ("subtask_index", "language_persistent", "language_events", "tools"):
            continue
        cols.append(pa.array(task_index) if name == "task_index" else table.column(name))
        names.append(name)
    cols += [persistent, events]
    names += ["language_persistent", "language_events"]
    write_table_one_row_group_per_episode(pa.Table.from_arrays(cols, names=names), job.dst)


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


def _stats(values: np.ndarray) -> dict[str, list[float]]:
    v = values.astype(np.float64)
    qs = np.quantile(v, [0.01, 0.10, 0.50, 0.90, 0.99]) if v.size else np.zeros(5)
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


def _update_episodes_meta(
    tmp: Path, layout: DatasetLayout, per_episode: dict[int, tuple[list[str], np.ndarray]]
) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    for src in layout.episode_files:
        rel = src.relative_to(layout.root)
        t = pq.read_table(src)
        eps = t.column("episode_index").to_pylist()
        ep_stats = {e: _stats(per_episode[e][1]) for e in eps}
        if "tasks" in t.column_names:
            i = t.column_names.index("tasks")
            t = t.set_column(
                i, t.schema.field(i), pa.array([per_episode[e][0] for e in eps], type=t.schema.field(i).type)
            )
        for stat in ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"):
            name = f"stats/task_index/{stat}"
            if name not in t.column_names:
                continue
            i = t.column_names.index(name)
            vals = [ep_stats[e][stat] for e in eps]
            t = t.set_column(i, t.schema.field(i), pa.array(vals, type=t.schema.field(i).type))
        dst = tmp / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(t, dst)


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
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    layout, profile, episodes = label_dataset(src, config)
    timings["label"] = time.perf_counter() - t0
    labeled = [e for e in episodes if e.skipped is None]
    if not labeled:
        reasons = sorted({e.skipped or "" for e in episodes})
        raise NothingLabeledError(
            f"no episode of {src} could be labeled ({len(episodes)} skipped): " + " | ".join(reasons[:5])
        )
    t1 = time.perf_counter()
    # global task table: every dense instruction plus the original tasks of skipped episodes
    all_tasks: set[str] = set()
    for e in episodes:
        if e.skipped is None:
            all_tasks.update(s.instruction for s in e.segments)
            if any(s.start > 0 for s in e.segments[:1]) or not e.segments:
                all_tasks.add(e.task)
        else:
            all_tasks.add(e.task)
    task_list = sorted(all_tasks)
    task_id = {t: i for i, t in enumerate(task_list)}
    frame_task: dict[int, list[tuple[int, int, int]]] = {}
    default_task: dict[int, int] = {}
    per_episode_meta: dict[int, tuple[list[str], np.ndarray]] = {}
    for e in episodes:
        if e.skipped is None:
            default_task[e.episode_index] = (
                task_id[e.segments[0].instruction] if e.segments else task_id[e.task]
            )
            frame_task[e.episode_index] = [(s.start, s.end, task_id[s.instruction]) for s in e.segments]
            seen = list(dict.fromkeys(s.instruction for s in e.segments))
            ids = np.full(e.length, default_task[e.episode_index], dtype=np.int64)
            for s in e.segments:
                ids[s.start : s.end] = task_id[s.instruction]
        else:
            default_task[e.episode_index] = task_id[e.task]
            seen = [e.task]
            ids = np.full(e.length, task_id[e.task], dtype=np.int64)
        per_episode_meta[e.episode_index] = (seen, ids)

    # language rows through lerobot's staging + validator
    from relabel.language import persistent_rows, stage_episodes, validate_staging

    fps = layout.fps
    rows_by_ep: dict[int, list[dict[str, Any]]] = {}
    ts_by_ep: dict[int, np.ndarray] = {}
    for e in labeled:
        ts = (np.arange(e.length, dtype=np.float32) / np.float32(fps)).astype(np.float32)
        ts_by_ep[e.episode_index] = ts
        rows_by_ep[e.episode_index] = persistent_rows(e, ts)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        staging = tmp / STEER_DIR / "staging"
        stage_episodes(staging, rows_by_ep)
        warnings = validate_staging(
            staging,
            [(e.episode_index, e.task, ts_by_ep[e.episode_index]) for e in labeled],
            layout.video_keys,
        )
        timings["language_rows"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        # copy everything that does not change
        skip_rel = {"meta/info.json", "meta/tasks.parquet", "meta/stats.json"}
        for path in layout.root.rglob("*"):
            if not path.is_file():
                continue
            rel = path.relative_to(layout.root).as_posix()
            if rel in skip_rel or rel.startswith(("data/", "meta/episodes/", STEER_DIR + "/")):
                continue
            _link_or_copy(path, tmp / rel, config.link_files)
        timings["copy_files"] = time.perf_counter() - t2
        t3 = time.perf_counter()
        by_shard: dict[str, list[int]] = {}
        for p in layout.data_files:
            by_shard[str(p)] = []
        jobs = []
        for p in layout.data_files:
            rel = p.relative_to(layout.root)
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            jobs.append(_WriteJob(str(p), str(tmp / rel), frame_task, default_task, rows_by_ep))
        _run_jobs(write_shard, jobs, config.workers)
        timings["write_data"] = time.perf_counter() - t3
        t4 = time.perf_counter()
        _write_meta(tmp, layout, task_list, per_episode_meta)
        timings["write_meta"] = time.perf_counter() - t4
        # segments file + report
        steer_dir = tmp / STEER_DIR
        steer_dir.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(staging, ignore_errors=True)
        seg_path = steer_dir / SEGMENTS_FILE
        with open(seg_path, "w") as f:
            for e in episodes:
                f.write(json.dumps(e.to_dict()) + "\n")
        summary = {
            "source": str(src.resolve()),
            "profile": profile.to_dict(),
            "events": config.events.__dict__,
            "episodes": len(episodes),
            "labeled": len(labeled),
            "skipped": {str(e.episode_index): e.skipped for e in episodes if e.skipped},
            "validator_warnings": warnings[:20],
        }
        (steer_dir / SUMMARY_FILE).write_text(json.dumps(summary, indent=2))
        report_path = None
        if config.report:
            t5 = time.perf_counter()
            from relabel.report import write_report

            report_path = write_report(steer_dir, episodes, title=f"STEER relabel of {src.name}")
            timings["report"] = time.perf_counter() - t5
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    timings["total"] = time.perf_counter() - t0
    total_frames = sum(e.length for e in episodes)
    return RelabelResult(
        episodes=episodes,
        output=out,
        segments_path=out / STEER_DIR / SEGMENTS_FILE,
        report_path=(out / STEER_DIR / report_path.name) if report_path else None,
        timings=timings,
        total_frames=total_frames,
        validator_warnings=warnings,
    )


def _write_meta(
    tmp: Path,
    layout: DatasetLayout,
    task_list: list[str],
    per_episode: dict[int, tuple[list[str], np.ndarray]],
) -> None:
    import pandas as pd

    tasks_df = pd.DataFrame(
        {"task_index": np.arange(len(task_list), dtype=np.int64)}, index=pd.Index(task_list, name="task")
    )
    (tmp / "meta").mkdir(parents=True, exist_ok=True)
    tasks_df.to_parquet(tmp / "meta" / "tasks.parquet")
    _update_episodes_meta(tmp, layout, per_episode)
    stats_path = layout.root / "meta" / "stats.json"
    if stats_path.is_file():
        stats = json.loads(stats_path.read_text())
        all_ids = np.concatenate([per_episode[k][1] for k in sorted(per_episode)])
        if "task_index" in stats:
            stats["task_index"] = _stats(all_ids)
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
