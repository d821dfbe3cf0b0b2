"""Light, column-wise access to LeRobot v3.0 datasets on disk (pyarrow only, no torch, no lerobot import).

``LeRobotDataset`` is the reference reader, but it decodes every frame through ``__getitem__`` and, given an
incomplete local root, silently tries the Hub and fails with ``OfflineModeIsEnabled``. These helpers check a
root locally first (with an error naming the missing file and the fix), and read only the columns a caller
asks for, straight from the parquet shards, as numpy arrays.

Layout (v3.0): ``meta/info.json``, ``meta/tasks.parquet``, ``meta/episodes/chunk-XXX/file-XXX.parquet``,
``data/chunk-XXX/file-XXX.parquet`` (many episodes per file, each episode inside one file) and
``videos/<key>/chunk-XXX/file-XXX.mp4``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from steer_common.errors import DatasetIOError

INFO_PATH = "meta/info.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_DIR = "meta/episodes"
DATA_DIR = "data"


@dataclass
class DatasetLayout:
    """What a LeRobot v3.0 root holds: its ``info.json`` and the files the data lives in.

    Attributes:
        root: dataset root directory.
        info: parsed ``meta/info.json``.
        data_files: data parquet shards, sorted (``data/chunk-*/file-*.parquet``).
        episode_files: episode-metadata parquet shards, sorted.
        tasks: ``task_index -> task`` from ``meta/tasks.parquet``.
    """

    root: Path
    info: dict[str, Any]
    data_files: list[Path]
    episode_files: list[Path]
    tasks: dict[int, str] = field(default_factory=dict)

    @property
    def features(self) -> dict[str, dict[str, Any]]:
        """Feature specs from ``info.json`` (``dtype``, ``shape``, ``names``)."""
        return self.info.get("features", {})

    @property
    def fps(self) -> float:
        """Frames per second declared in ``info.json``."""
        return float(self.info["fps"])

    @property
    def video_keys(self) -> list[str]:
        """Features stored as video files."""
        return [k for k, v in self.features.items() if v.get("dtype") == "video"]

    def feature_names(self, key: str) -> list[str] | None:
        """Per-dimension names of a feature, flattened (``None`` when the dataset declares none)."""
        names = self.features.get(key, {}).get("names")
        if isinstance(names, dict):  # older layouts: {"motors": [...]}
            flat: list[str] = []
            for v in names.values():
                flat.extend(v if isinstance(v, list) else [v])
            return flat
        return list(names) if isinstance(names, list) else None


def open_layout(root: str | Path) -> DatasetLayout:
    """Check ``root`` is a complete LeRobot v3.0 dataset and describe its files.

    Raises:
        DatasetIOError: the root, ``meta/info.json``, the data shards, the episode metadata or the tasks file
            is missing or unreadable, or the row count disagrees with ``total_frames`` (a half-written
            source). The message names the missing piece and what to do.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetIOError(
            f"dataset root {root} does not exist; pass the directory that holds meta/info.json"
        )
    info_path = root / INFO_PATH
    if not info_path.is_file():
        raise DatasetIOError(
            f"{root} has no {INFO_PATH}: not a LeRobot v3 dataset, or a recording that was never finalized "
            "(call LeRobotDataset.finalize() after the last save_episode(), or re-record it)"
        )
    try:
        info = json.loads(info_path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetIOError(
            f"{info_path} is not valid JSON ({exc}); the dataset is corrupt or half-written"
        ) from exc
    version = str(info.get("codebase_version", ""))
    if not version.startswith("v3"):
        raise DatasetIOError(
            f"{root} is a LeRobot {version or 'unknown-version'} dataset; only v3.x is supported "
            "(convert it with lerobot's `convert_dataset_v21_to_v30` script first)"
        )
    data_files = sorted((root / DATA_DIR).glob("chunk-*/file-*.parquet"))
    if not data_files:
        raise DatasetIOError(
            f"{root} has no data/chunk-*/file-*.parquet shards: the recording is incomplete "
            "(finalize it, or copy the data/ folder too)"
        )
    episode_files = sorted((root / EPISODES_DIR).glob("chunk-*/file-*.parquet"))
    if not episode_files:
        raise DatasetIOError(
            f"{root} has no {EPISODES_DIR}/chunk-*/file-*.parquet: the recording was not finalized "
            "(call LeRobotDataset.finalize()) or meta/ was copied only partly"
        )
    tasks: dict[int, str] = {}
    if (root / TASKS_PATH).is_file():
        import pyarrow.parquet as pq

        t = pq.read_table(root / TASKS_PATH)
        if "task" in t.column_names and "task_index" in t.column_names:
            tasks = {
                int(i): str(s)
                for i, s in zip(t.column("task_index").to_pylist(), t.column("task").to_pylist(), strict=True)
            }
    else:
        raise DatasetIOError(f"{root} has no {TASKS_PATH}; the recording was not finalized")
    layout = DatasetLayout(
        root=root, info=info, data_files=data_files, episode_files=episode_files, tasks=tasks
    )
    total = int(info.get("total_frames", -1))
    if total >= 0:
        import pyarrow.parquet as pq

        rows = sum(pq.ParquetFile(p).metadata.num_rows for p in data_files)
        if rows != total:
            raise DatasetIOError(
                f"{root}: data shards hold {rows} frames but info.json says total_frames={total}; "
                "the source is half-written (an interrupted recording or copy). Re-copy or re-finalize it"
            )
    return layout


def read_columns(path: str | Path, columns: list[str]) -> dict[str, np.ndarray]:
    """Read ``columns`` of one parquet shard into numpy: fixed-size lists become ``(N, D)`` arrays.

    Raises:
        DatasetIOError: a column is missing from the shard (the message lists the columns it has).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path)
    have = set(pf.schema_arrow.names)
    missing = [c for c in columns if c not in have]
    if missing:
        raise DatasetIOError(f"{path} has no column(s) {missing}; it has {sorted(have)}")
    table = pf.read(columns=list(dict.fromkeys(columns)))
    out: dict[str, np.ndarray] = {}
    for name in columns:
        col = table.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(col.type):
            width = col.type.list_size
            out[name] = col.flatten().to_numpy(zero_copy_only=False).reshape(-1, width)
        elif pa.types.is_list(col.type) or pa.types.is_large_list(col.type):
            out[name] = np.asarray(col.to_pylist(), dtype=np.float64)
        else:
            out[name] = col.to_numpy(zero_copy_only=False)
    return out


def episode_bounds(episode_index: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a contiguous ``episode_index`` column into ``(episodes, starts, stops)`` row ranges."""
    ep = np.asarray(episode_index)
    if ep.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    starts = np.concatenate(([0], np.flatnonzero(np.diff(ep)) + 1))
    stops = np.append(starts[1:], ep.size)
    return ep[starts].astype(np.int64), starts.astype(np.int64), stops.astype(np.int64)
