"""The fast paths equal the reference code: segmentation (the oracle in segmentation_oracle.py), per-episode
stats, validation, row groups."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from segmentation_oracle import reference_reorientations, reference_segment_episodes

import relabel.pipeline as pipeline
from relabel import RelabelConfig
from relabel.errors import RelabelError
from relabel.language import persistent_rows, validate_rows
from relabel.pipeline import _label_shards, _stats, episode_row_groups, label_shard, segment_stats


def _shard_jobs(src, monkeypatch, config=None):
    """The label jobs of ``src``'s shards and their labels (as ``_label_shards`` makes and runs them)."""
    jobs = []
    monkeypatch.setattr(pipeline, "label_shard", lambda job: jobs.append(job) or label_shard(job))
    _, _, shards = _label_shards(src, config or RelabelConfig())
    monkeypatch.undo()
    return jobs, shards


def _oracle_labels(job, monkeypatch):
    """``label_shard(job)`` with every episode segmented by the per-episode reference."""
    monkeypatch.setattr(pipeline, "segment_episodes", reference_segment_episodes)
    try:
        return label_shard(job)
    finally:
        monkeypatch.undo()


@pytest.mark.parametrize("fixture", ["sim_dataset", "nan_dataset"])
def test_segmentation_equals_per_episode_reference(fixture, request, monkeypatch):
    ds = request.getfixturevalue(fixture)
    src = ds[0] if isinstance(ds, tuple) else ds
    jobs, shards = _shard_jobs(src, monkeypatch)
    for job, labels in zip(jobs, shards, strict=True):
        assert [e.to_dict() for e in labels] == [e.to_dict() for e in _oracle_labels(job, monkeypatch)]


def test_segmentation_equals_reference_on_flicker_and_multi_grasp(tmp_path, monkeypatch):
    from relabel.synthetic import write_dataset

    root = tmp_path / "flicker"
    write_dataset(root, n_episodes=8, seed=5, flicker=True)
    jobs, shards = _shard_jobs(root, monkeypatch)
    for job, labels in zip(jobs, shards, strict=True):
        assert [e.to_dict() for e in labels] == [e.to_dict() for e in _oracle_labels(job, monkeypatch)]
    # a label map without a phrase for top-down grasps: those episodes are skipped, with the cycles before
    unnamed = tmp_path / "map.json"
    unnamed.write_text('{"anchors": {"0,0,-1": "straight-down"}}')
    jobs, shards = _shard_jobs(root, monkeypatch, RelabelConfig(label_map=unnamed))
    skipped = [e for s in shards for e in s if e.skipped and "straight-down" in e.skipped]
    assert any(len(e.grasps) == 2 and e.release_frames and not e.segments for e in skipped)
    for job, labels in zip(jobs, shards, strict=True):
        assert [e.to_dict() for e in labels] == [e.to_dict() for e in _oracle_labels(job, monkeypatch)]


def test_segment_stats_equal_numpy():
    rng = np.random.default_rng(0)
    lengths = rng.integers(1, 40, size=50)
    off = np.concatenate(([0], np.cumsum(lengths)))
    vals = rng.integers(0, 9, size=int(off[-1])).astype(np.int64)
    got = segment_stats(vals, off)
    for i in range(lengths.size):
        want = _stats(vals[off[i] : off[i + 1]])
        for k, v in want.items():
            assert got[k][i] == pytest.approx(v[0], rel=1e-12, abs=1e-12), (k, i)


def test_validation_dedupes_but_still_rejects_bad_rows(sim_dataset, tmp_path):
    src, _ = sim_dataset
    _, _, eps = _label_shards(src, RelabelConfig())
    eps = [e for s in eps for e in s]
    ts = {e.episode_index: np.arange(e.length, dtype=np.float32) / np.float32(20) for e in eps}
    rows = {e.episode_index: persistent_rows(e, ts[e.episode_index]) for e in eps}
    recs = [(e.episode_index, e.task, ts[e.episode_index]) for e in eps]
    warnings, checked = validate_rows(tmp_path / "s1", rows, recs)
    assert warnings == [] and 1 <= checked <= len(eps)
    bad = dict(rows)
    bad[eps[-1].episode_index] = [
        *rows[eps[-1].episode_index],
        {**rows[eps[-1].episode_index][0], "style": "vqa"},
    ]
    with pytest.raises(RelabelError, match="StagingValidator"):
        validate_rows(tmp_path / "s2", bad, recs)


def test_row_groups_hold_whole_episodes(relabeled):
    _, out, _, _, _ = relabeled
    assert episode_row_groups(np.array([0, 0, 1, 1, 1, 2]), 3) == [(0, 5), (5, 6)]
    assert episode_row_groups(np.array([0, 0, 1]), 1) == [(0, 2), (2, 3)]
    for shard in sorted((out / "data").rglob("*.parquet")):
        pf = pq.ParquetFile(shard)
        ep = pf.read(columns=["episode_index"]).column("episode_index").to_numpy()
        bounds = np.cumsum([pf.metadata.row_group(i).num_rows for i in range(pf.num_row_groups)])[:-1]
        assert all(ep[b - 1] != ep[b] for b in bounds)


def test_review_writes_non_blank_grasp_thumbnails(sim_dataset, tmp_path):
    from PIL import Image

    from relabel.cluster import review

    src, _ = sim_dataset
    _, _, eps = _label_shards(src, RelabelConfig())
    eps = [e for s in eps for e in s]
    review(eps, tmp_path / "rev", k=3, dataset=src)
    thumbs = sorted((tmp_path / "rev" / "thumbs").glob("cluster_*.png"))
    assert thumbs
    for t in thumbs:
        img = np.asarray(Image.open(t).convert("RGB")).astype(float)
        assert img.std() > 5 and (img < 250).mean() > 0.3  # not blank, not just the white background
    html = (tmp_path / "rev" / "review.html").read_text()
    assert "clusters.png" in html and thumbs[0].name in html


def test_batched_reorientations_equal_per_window():
    """detect_reorientations of many windows == the per-window reference, on noisy multi-mode windows."""
    from relabel.anchors import LabelMap, nearest_anchor
    from relabel.events import EventConfig, detect_reorientations

    rng = np.random.default_rng(3)
    modes = np.array([[0, 0, -1.0], [1, 0, 0], [0.7071, 0, -0.7071], [0, 1, 0], [0, 0.7071, -0.7071]])
    chunks, wa, wb, pos = [], [], [], 0
    for _ in range(60):
        n = int(rng.integers(1, 120))
        seq = modes[rng.integers(0, len(modes), size=int(rng.integers(1, 5)))]
        v = np.repeat(seq, -(-n // len(seq)), axis=0)[:n] + rng.normal(0, 0.05, size=(n, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        chunks.append(v)
        wa.append(pos)
        wb.append(pos + n)
        pos += n
    approach = np.concatenate(chunks)
    codes = LabelMap().codes[nearest_anchor(approach)]
    cfg = EventConfig()
    got = detect_reorientations(approach, codes, np.array(wa), np.array(wb), 20.0, cfg)
    want = [
        reference_reorientations(approach[a:b], codes[a:b], 20.0, cfg) for a, b in zip(wa, wb, strict=True)
    ]
    assert got == want
    assert sum(map(len, want)) > 10  # the case is not trivial
