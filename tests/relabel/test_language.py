"""The vectorized language columns equal what lerobot's LanguageColumnsWriter writes."""

from __future__ import annotations

import shutil

import numpy as np
import pyarrow.parquet as pq

from relabel.language import language_columns, persistent_rows, stage_episodes
from relabel.pipeline import label_dataset


def test_columns_identical_to_lerobot_writer(sim_dataset, tmp_path):
    from lerobot.annotations.steerable_pipeline.reader import iter_episodes
    from lerobot.annotations.steerable_pipeline.writer import LanguageColumnsWriter

    src, _ = sim_dataset
    _, _, episodes = label_dataset(src)
    rows = {
        e.episode_index: persistent_rows(e, np.arange(e.length, dtype=np.float32) / np.float32(20))
        for e in episodes
    }
    root = tmp_path / "copy"
    shutil.copytree(src, root)
    staging = tmp_path / "staging"
    stage_episodes(staging, rows)
    records = list(iter_episodes(root))
    LanguageColumnsWriter().write_all(records, staging, root)
    shard = sorted((root / "data").rglob("*.parquet"))[0]
    theirs = pq.read_table(shard)
    ep = (
        pq.read_table(src / shard.relative_to(root), columns=["episode_index"])
        .column("episode_index")
        .to_numpy()
    )
    persistent, events = language_columns(ep, rows)
    assert persistent.type == theirs.column("language_persistent").type
    assert persistent.to_pylist() == theirs.column("language_persistent").to_pylist()
    assert events.type == theirs.column("language_events").type
    assert events.to_pylist() == theirs.column("language_events").to_pylist()
    styles = {r["style"] for r in persistent[0].as_py()}
    assert styles == {"plan", "subtask", "motion"}
