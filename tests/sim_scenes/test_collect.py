"""``steer collect`` writes a real LeRobot dataset with a ground-truth sidecar, deterministically."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from sim_scenes import SceneError
from sim_scenes.collect import CollectConfig, collect
from steer_common.sim_layout import STATE_NAMES

TASKS = ["pick red can", "knock pink cup over"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("collect") / "ds"
    summary = collect(CollectConfig(out=out, tasks=TASKS, episodes=2, seed=5))
    assert summary.episodes == 2
    return out


def _data_table(root: Path):
    files = sorted((root / "data").rglob("*.parquet"))
    return pq.read_table(files[0]) if len(files) == 1 else None


def test_dataset_reloads_with_lerobot(dataset):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/steer_sim", root=dataset)
    assert ds.num_episodes == 2
    truth = [json.loads(line) for line in (dataset / "groundtruth.jsonl").read_text().splitlines()]
    assert ds.num_frames == sum(t["length"] for t in truth)
    feats = ds.meta.features
    assert feats["observation.state"]["names"] == STATE_NAMES
    assert feats["observation.environment_state"]["shape"] == (28,)
    assert "pink_cup.quat.w" in feats["observation.environment_state"]["names"]
    assert feats["action"]["shape"] == (7,)
    item = ds[0]
    assert item["task"] == "pick red can"
    assert item["observation.state"].shape == (9,)


def test_sidecar_lines_up_with_frames(dataset):
    truth = [json.loads(line) for line in (dataset / "groundtruth.jsonl").read_text().splitlines()]
    table = _data_table(dataset).to_pydict()
    ep = np.array(table["episode_index"])
    actions = np.array(table["action"])
    state = np.array(table["observation.state"])
    for t in truth:
        rows = np.nonzero(ep == t["episode_index"])[0]
        assert len(rows) == t["length"]
        grip = actions[rows, 6]
        g = t["grasp_frames"][0]
        assert grip[g] > 0 and grip[g - 1] < 0  # the close command starts at the grasp frame
        # The fingers are open before the grasp and closed (on the object) well after it.
        open_width = state[rows[g - 1], 7]
        assert open_width > 0.035
        assert state[rows[min(g + 12, len(rows) - 1)], 7] < open_width - 0.005
        for r in t["release_frames"]:
            assert grip[r] < 0 and grip[r - 1] > 0


def _tree_hash(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_overwrite_refusal_leaves_the_old_dataset_intact(dataset):
    before = _tree_hash(dataset)
    with pytest.raises(SceneError, match="--overwrite"):
        collect(CollectConfig(out=dataset, tasks=TASKS, episodes=1, seed=1))
    assert _tree_hash(dataset) == before
    assert not list(dataset.parent.glob(".ds.partial-*"))


def test_unknown_task_or_object_lists_valid_choices(tmp_path):
    with pytest.raises(SceneError, match="scene objects: pink cup"):
        collect(CollectConfig(out=tmp_path / "x", tasks=["pick teapot"], episodes=1))
    with pytest.raises(SceneError, match="valid tasks"):
        collect(CollectConfig(out=tmp_path / "x", tasks=["knock blue bowl over"], episodes=1))
    assert not (tmp_path / "x").exists()


def test_a_forced_approach_grasps_every_episode_that_way_and_a_task_without_it_is_refused(tmp_path):
    with pytest.raises(SceneError, match="not a way to do 'knock pink cup over'"):
        collect(CollectConfig(out=tmp_path / "x", tasks=TASKS, episodes=1, approach="top-down"))
    assert not (tmp_path / "x").exists()
    summary = collect(
        CollectConfig(out=tmp_path / "side", tasks=["pick pink cup"], episodes=2, seed=3, approach="side")
    )
    assert summary.per_approach == {"side": 2}
    truths = [json.loads(line) for line in (tmp_path / "side" / "groundtruth.jsonl").read_text().splitlines()]
    assert [t["segments"][0]["approach"] for t in truths] == ["side", "side"]


def test_same_seed_gives_the_same_dataset_with_any_worker_count(dataset, tmp_path):
    again = tmp_path / "again"
    collect(CollectConfig(out=again, tasks=TASKS, episodes=2, seed=5, workers=2))
    a, b = _data_table(dataset), _data_table(again)
    for col in ("observation.state", "action", "episode_index", "task_index"):
        np.testing.assert_array_equal(np.array(a[col].to_pylist()), np.array(b[col].to_pylist()))
    assert (dataset / "groundtruth.jsonl").read_text() == (again / "groundtruth.jsonl").read_text()


def test_a_seed_whose_layout_cannot_be_placed_is_a_failed_attempt(tmp_path, monkeypatch):
    """A PlacementError at reset (a crowded random layout) moves on to the next attempt's seed."""
    from sim_scenes import PlacementError
    from sim_scenes.collect import episode_seed
    from sim_scenes.tabletop import TabletopEnv

    seeds = []
    reset = TabletopEnv.reset

    def crowded_once(self, seed=None, options=None):
        seeds.append(seed)
        if len(seeds) == 1:
            raise PlacementError("could not place 'red can' without overlap in 500 tries")
        return reset(self, seed=seed, options=options)

    monkeypatch.setattr(TabletopEnv, "reset", crowded_once)
    summary = collect(CollectConfig(out=tmp_path / "ds", tasks=["pick red can"], episodes=1, seed=5))
    assert summary.episodes == 1
    assert seeds[:2] == [episode_seed(5, 0, 0), episode_seed(5, 0, 1)]
