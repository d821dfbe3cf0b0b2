"""End to end on real LeRobot datasets: output reloads with language rows, source untouched, bad inputs."""

from __future__ import annotations

import json
import shutil

import pytest

from relabel import (
    NothingLabeledError,
    OutputPathError,
    ProfileError,
    RelabelConfig,
    SourceDatasetError,
    relabel,
)
from relabel.pipeline import label_dataset
from relabel.score import load_sidecar, score


def test_output_reloads_in_lerobot_with_dense_tasks_and_language_rows(relabeled):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    _, out, result, truth, _ = relabeled
    assert len(result.labeled) == len(truth)
    ds = LeRobotDataset("local/sim_steer", root=out)
    assert ds.num_frames == sum(t["length"] for t in truth)
    ep0 = truth[0]
    tasks = set(ds.meta.tasks.index)
    assert any(t.startswith("grasp the pink cup") for t in tasks)
    assert "lift the pink cup" in tasks and "reorient the pink cup to be horizontal" in tasks
    item = ds[ep0["segments"][0]["end"] + 2]
    assert item["task"] == "lift the pink cup"
    rows = ds.hf_dataset[0]["language_persistent"]
    subtasks = [r["content"] for r in rows if r["style"] == "subtask"]
    assert subtasks == [s.instruction for s in result.episodes[0].segments]
    assert any(r["style"] == "motion" for r in rows)
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["features"]["language_persistent"]["dtype"] == "language"
    assert info["total_tasks"] == len(ds.meta.tasks)


def test_source_untouched_and_videos_byte_identical(relabeled, tree_hash):
    src, out, _, _, before = relabeled
    assert tree_hash(src) == before
    videos = sorted((src / "videos").rglob("*.mp4"))
    assert videos
    for v in videos:
        assert (out / v.relative_to(src)).read_bytes() == v.read_bytes()


def test_segments_file_report_and_score(relabeled):
    src, out, result, _, _ = relabeled
    lines = (out / "steer" / "segments.jsonl").read_text().splitlines()
    assert len(lines) == len(result.episodes)
    assert json.loads(lines[1])["segments"][0]["label"] == "grasp"
    html = (out / "steer" / "report.html").read_text()
    assert "Skipped episodes (0)" in html and "data:image/png;base64" in html
    sc = score(result.episodes, load_sidecar(src / "groundtruth.jsonl"), tolerance=3)
    assert sc.event_precision >= 0.95 and sc.event_recall >= 0.95
    assert sc.approach_accuracy >= 0.95 and sc.reorient_direction_accuracy == 1.0
    assert sc.frame_label_accuracy >= 0.9


def test_refuses_to_write_into_source_or_existing_output(sim_dataset, relabeled, tmp_path):
    src, _ = sim_dataset
    with pytest.raises(OutputPathError, match="source"):
        relabel(src, src)
    with pytest.raises(OutputPathError, match="inside"):
        relabel(src, src / "steer_out")
    with pytest.raises(OutputPathError, match="contains the source"):
        relabel(src, src.parent)
    _, out, _, _, _ = relabeled
    with pytest.raises(OutputPathError, match="--overwrite"):
        relabel(src, out)


def test_bad_episodes_are_skipped_with_reasons(nan_dataset, tmp_path):
    res = relabel(nan_dataset, tmp_path / "out", RelabelConfig(report=True))
    reasons = {e.episode_index: e.skipped for e in res.episodes}
    assert reasons[0] is None
    assert "NaN" in reasons[1] and "frame 10" in reasons[1]
    assert reasons[2].startswith("no grasp")
    html = (tmp_path / "out" / "steer" / "report.html").read_text()
    assert "Skipped episodes (2)" in html


def test_profile_that_does_not_fit_names_the_feature(nan_dataset, tmp_path):
    with pytest.raises(ProfileError, match="observation.state.cartesian_position"):
        relabel(nan_dataset, tmp_path / "o", RelabelConfig(profile="droid"))
    assert not (tmp_path / "o").exists()


def test_nothing_labeled_is_an_error_and_writes_nothing(nan_dataset, tmp_path):
    with pytest.raises(NothingLabeledError, match="no episode .* could be labeled"):
        relabel(nan_dataset, tmp_path / "o", RelabelConfig(profile=_never_closes(tmp_path)))
    assert not (tmp_path / "o").exists()
    assert not list(tmp_path.glob(".o.tmp-*"))


def _never_closes(tmp_path):
    p = tmp_path / "never.json"
    p.write_text(json.dumps({"base": "steer-sim", "gripper": {"open_value": -1.0, "closed_value": 5.0}}))
    return str(p)


def test_half_written_sources_give_clear_errors(sim_dataset, tmp_path):
    src, _ = sim_dataset
    broken = tmp_path / "broken"
    shutil.copytree(src, broken)
    shard = sorted((broken / "data").rglob("*.parquet"))[0]
    shard.unlink()
    with pytest.raises(SourceDatasetError, match="incomplete"):
        relabel(broken, tmp_path / "o1")
    shutil.rmtree(broken)
    shutil.copytree(src, broken)
    info = json.loads((broken / "meta" / "info.json").read_text())
    info["total_frames"] += 5
    (broken / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(SourceDatasetError, match="half-written"):
        relabel(broken, tmp_path / "o2")
    (broken / "meta" / "info.json").unlink()
    with pytest.raises(SourceDatasetError, match="finalize"):
        relabel(broken, tmp_path / "o3")
    with pytest.raises(SourceDatasetError, match="does not exist"):
        relabel(tmp_path / "nowhere", tmp_path / "o4")


def test_workers_give_identical_labels(sim_dataset):
    src, _ = sim_dataset
    _, _, one = label_dataset(src, RelabelConfig(workers=1))
    _, _, two = label_dataset(src, RelabelConfig(workers=2))
    assert [e.to_dict() for e in one] == [e.to_dict() for e in two]


def test_place_names_its_target_only_in_move_near_episodes(relabeled):
    _, _, result, truth, _ = relabeled
    by_index = {e.episode_index: e for e in result.episodes}
    targeted = 0
    for i, t in enumerate(truth):
        places = [s.instruction for s in by_index[i].segments if s.label == "place"]
        assert places == [s["instruction"] for s in t["segments"] if s["label"] == "place"]
        for p in places:
            assert (" near the " in p) == (t["kind"] == "move_near")
            targeted += t["kind"] == "move_near"
    assert targeted >= 2  # the move-near episode and the move-near-then-pick one
