"""lerobot language rows: STEER segments -> ``language_persistent`` ``subtask`` / ``motion`` / ``plan`` rows.

Rows follow ``lerobot.datasets.language`` (fields ``role, content, style, timestamp, camera, tool_calls``).
Per episode the relabeler emits, through lerobot's own staging (``EpisodeStaging``, module ``plan``):

* one ``plan`` row at ``t = 0``: the episode's instructions, numbered, one per line;
* one ``subtask`` row per segment at its start time: the dense instruction ("grasp the pink cup from the side");
* one ``motion`` row per segment at its start time: *how* the arm moves, in robot-frame terms
  (:func:`motion_text`), since nothing in lerobot produces ``motion`` rows.

The staged rows are checked by lerobot's ``StagingValidator`` (:func:`validate_staging`). The parquet columns
are then built by :func:`language_columns`, which produces exactly what lerobot's ``LanguageColumnsWriter``
writes (same rows, order and inferred Arrow types; a test compares the two) but with Arrow ``take`` instead of a
Python loop over frames: the writer's per-frame loop and ``pa.array`` over one list per frame dominate runtime
on million-frame datasets.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from relabel.errors import RelabelError
from relabel.events import EpisodeLabels, Segment


def motion_text(seg: Segment, approach_vector: Sequence[float] | None = None) -> str:
    """Robot-frame description of how a segment moves (the ``motion`` style)."""
    if seg.label == "grasp":
        vec = (
            ""
            if approach_vector is None
            else " along [" + ", ".join(f"{v:.2f}" for v in approach_vector) + "]"
        )
        return f"move the gripper to the object, approach {seg.approach}{vec}, close the gripper"
    if seg.label == "lift":
        return "keep the gripper closed and move up"
    if seg.label == "reorient":
        turn = "down" if seg.direction == "horizontal" else "up to horizontal"
        return f"keep the gripper closed and rotate the wrist so the approach axis points {turn}"
    if seg.label == "place":
        return "keep the orientation, lower the object, open the gripper and retreat"
    return seg.instruction


def persistent_rows(ep: EpisodeLabels, timestamps: np.ndarray) -> list[dict[str, Any]]:
    """The ``language_persistent`` rows of one labeled episode (timestamps from the source frames)."""
    if not ep.segments:
        return []
    rows: list[dict[str, Any]] = []
    plan = "\n".join(f"{i + 1}. {s.instruction}" for i, s in enumerate(ep.segments))
    t0 = float(timestamps[0])
    rows.append(_row("plan", plan, t0))
    vectors = {g.frame: g.vector for g in ep.grasps}
    grasp_iter = iter(ep.grasps)
    for seg in ep.segments:
        t = float(timestamps[seg.start])
        rows.append(_row("subtask", seg.instruction, t))
        vec = None
        if seg.label == "grasp":
            g = next(grasp_iter, None)
            vec = vectors.get(g.frame) if g is not None else None
        rows.append(_row("motion", motion_text(seg, vec), t))
    return rows


def _row(style: str, content: str, t: float) -> dict[str, Any]:
    return {
        "role": "assistant",
        "content": content,
        "style": style,
        "timestamp": t,
        "camera": None,
        "tool_calls": None,
    }


def stage_episodes(staging_dir: Path, rows_by_episode: dict[int, list[dict[str, Any]]]) -> None:
    """Write each episode's rows as lerobot staging (``<staging>/episode_XXXXXX/plan.jsonl``)."""
    from lerobot.annotations.steerable_pipeline.staging import EpisodeStaging

    for ep, rows in rows_by_episode.items():
        EpisodeStaging(staging_dir, ep).write("plan", rows)


def validate_staging(
    staging_dir: Path,
    episodes: Sequence[tuple[int, str, np.ndarray]],
    camera_keys: Sequence[str] = (),
) -> list[str]:
    """Run lerobot's ``StagingValidator`` over staged episodes ``(index, task, timestamps)``; returns warnings.

    Raises:
        RelabelError: the validator reports errors (a bug in the row builder; the message lists them).
    """
    from lerobot.annotations.steerable_pipeline.reader import EpisodeRecord
    from lerobot.annotations.steerable_pipeline.validator import StagingValidator

    records = [
        EpisodeRecord(
            episode_index=int(ep),
            episode_task=task,
            frame_timestamps=tuple(float(t) for t in ts),
            frame_indices=tuple(range(len(ts))),
            data_path=Path("."),
            row_offset=0,
            row_count=len(ts),
        )
        for ep, task, ts in episodes
    ]
    report = StagingValidator(dataset_camera_keys=tuple(camera_keys) or None).validate(records, staging_dir)
    if not report.ok:
        raise RelabelError(
            "lerobot StagingValidator rejected the language rows: " + "; ".join(report.errors[:10])
        )
    return list(report.warnings)


def _sort_key(row: dict[str, Any]) -> tuple:
    return (float(row["timestamp"]), row.get("style") or "", row.get("role") or "")


#: Styles our row builder emits; for episodes made only of these (no camera, no tool calls) the validator's
#: checks depend on nothing but the sequence of ``(role, style)`` (no event rows, so no timestamp alignment;
#: no memory or interjection rows): one staged episode per distinct sequence is validated for all of them.
_STRUCTURAL_STYLES = frozenset({"plan", "subtask", "motion"})


def validation_key(rows: Sequence[dict[str, Any]]) -> tuple | int:
    """What the ``StagingValidator`` verdict on one episode's rows depends on (see :data:`_STRUCTURAL_STYLES`).

    Rows outside that simple shape get a unique key (``id``), so such an episode is always validated itself.
    """
    key = []
    for r in rows:
        if r.get("style") not in _STRUCTURAL_STYLES or r.get("camera") is not None or r.get("tool_calls"):
            return id(rows)
        key.append((r.get("role"), r.get("style"), r.get("content") is None))
    return tuple(key)


def validate_rows(
    staging_dir: Path,
    rows_by_episode: dict[int, list[dict[str, Any]]],
    episodes: Sequence[tuple[int, str, np.ndarray]],
    camera_keys: Sequence[str] = (),
) -> tuple[list[str], int]:
    """Stage and validate (lerobot's ``EpisodeStaging`` + ``StagingValidator``) one episode per validation key.

    Returns ``(warnings, episodes_validated)``; a warning of a representative stands for all episodes with its
    key. Raises :class:`RelabelError` like :func:`validate_staging`.
    """
    reps: dict[Any, int] = {}
    for ep, rows in rows_by_episode.items():
        reps.setdefault(validation_key(rows), ep)
    chosen = set(reps.values())
    stage_episodes(staging_dir, {ep: rows_by_episode[ep] for ep in chosen})
    warnings = validate_staging(staging_dir, [r for r in episodes if r[0] in chosen], camera_keys)
    return warnings, len(chosen)


def _row_type() -> Any:
    """The struct type ``LanguageColumnsWriter`` infers for ``language_persistent`` elements from our rows."""
    import pyarrow as pa

    return pa.struct(
        [
            ("role", pa.string()),
            ("content", pa.string()),
            ("style", pa.string()),
            ("timestamp", pa.float64()),
            ("camera", pa.null()),
            ("tool_calls", pa.null()),
        ]
    )


def episode_values(
    rows_by_episode: dict[int, list[dict[str, Any]]], eps: Sequence[int]
) -> tuple[Any, np.ndarray]:
    """One Arrow struct array with every episode's sorted persistent rows, and the per-episode offsets."""
    import pyarrow as pa

    role: list[str] = []
    content: list[str | None] = []
    style: list[str | None] = []
    stamp: list[float] = []
    off = np.zeros(len(eps) + 1, dtype=np.int64)
    for i, e in enumerate(eps):
        rows = sorted(rows_by_episode.get(int(e), []), key=_sort_key)
        for r in rows:
            if r.get("camera") is not None or r.get("tool_calls") is not None:
                raise RelabelError(
                    f"episode {e}: persistent row with camera/tool_calls is not supported: {r!r}"
                )
            role.append(str(r["role"]))
            c = r.get("content")
            content.append(None if c is None else str(c))
            style.append(r.get("style"))
            stamp.append(float(r["timestamp"]))
        off[i + 1] = len(role)
    n = len(role)
    values = pa.StructArray.from_arrays(
        [
            pa.array(role, pa.string()),
            pa.array(content, pa.string()),
            pa.array(style, pa.string()),
            pa.array(stamp, pa.float64()),
            pa.nulls(n),
            pa.nulls(n),
        ],
        fields=list(_row_type()),
    )
    return values, off


def empty_persistent(n: int) -> Any:
    """A ``language_persistent`` column of ``n`` empty lists, of the type the labeled rows have."""
    import pyarrow as pa

    return pa.ListArray.from_arrays(pa.array(np.zeros(n + 1, dtype=np.int32)), pa.array([], type=_row_type()))


def _take(values: Any, idx: Any) -> Any:
    """``values.take(idx)``; strings with few distinct values (the instructions) through their dictionary.

    Taking int32 codes and then the few dictionary strings, which stay in cache, is ~2x faster than gathering
    the long strings straight from an array as large as a shard's distinct rows.
    """
    import pyarrow as pa

    if pa.types.is_string(values.type) and len(values) > 64:
        d = values.dictionary_encode()
        if len(d.dictionary) * 8 <= len(values):
            return d.dictionary.take(d.indices.take(idx))
    return values.take(idx)


def language_columns(
    episode_index: np.ndarray, rows_by_episode: dict[int, list[dict[str, Any]]]
) -> tuple[Any, Any]:
    """``(language_persistent, language_events)`` Arrow arrays for a shard's rows, vectorized.

    Each frame carries its episode's full (sorted) persistent list, as ``LanguageColumnsWriter`` does; the
    events column is empty (STEER emits no events). Episodes without rows get empty lists. The per-episode
    rows are built once (columnar), then repeated per frame with one Arrow ``take``.
    """
    import pyarrow as pa

    ep = np.asarray(episode_index)
    n = ep.size
    eps = np.unique(ep)
    values, ep_off = episode_values(rows_by_episode, eps.tolist())
    pos = np.searchsorted(eps, ep)
    counts = (ep_off[1:] - ep_off[:-1])[pos]
    offsets = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(counts, out=offsets[1:])
    if len(values) == 0:
        persistent = pa.ListArray.from_arrays(pa.array(offsets), pa.nulls(0))
    else:
        # take-indices: for each frame, its episode's row range
        starts = ep_off[:-1][pos]
        rep = np.repeat(starts - offsets[:-1], counts)
        take = np.arange(offsets[-1], dtype=np.int64) + rep
        idx = pa.array(take)
        # a struct ``take`` is several times slower than taking its children one by one
        taken = pa.StructArray.from_arrays(
            [_take(values.field(i), idx) for i in range(values.type.num_fields)], fields=list(values.type)
        )
        persistent = pa.ListArray.from_arrays(pa.array(offsets), taken)
    events = pa.ListArray.from_arrays(pa.array(np.zeros(n + 1, dtype=np.int32)), pa.nulls(0))
    return persistent, events
