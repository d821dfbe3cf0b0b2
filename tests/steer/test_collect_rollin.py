"""``steer collect --rollin-policy``: DAgger-style collection with the shipped policy starting the primitives."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np

import steer
from steer.cli import main
from steer.policies.steer_policy.rollin import PolicyLearner


def test_a_checkpoint_that_is_not_one_is_refused_before_anything_is_written(tmp_path: Path, capsys):
    out = tmp_path / "sim"
    rc = main(["collect", "--episodes", "1", "--out", str(out), "--rollin-policy", str(tmp_path)])
    assert rc == 2
    assert "not a checkpoint directory" in capsys.readouterr().err
    assert not out.exists()


def test_a_probability_outside_0_1_is_refused_naming_the_flag(tmp_path: Path, capsys):
    out = tmp_path / "sim"
    for flag in ("--press-prob", "--lying-inward"):
        assert main(["collect", "--episodes", "1", "--out", str(out), flag, "1.5"]) == 2
        assert f"{flag} must be in [0, 1], got 1.5" in capsys.readouterr().err
    assert not out.exists()


def test_the_learner_pickles_without_its_weights_and_acts_on_the_dense_instruction():
    learner = PolicyLearner(str(steer.DEFAULT_POLICY))
    from sim_scenes.tabletop import TabletopEnv

    env = TabletopEnv()
    try:
        obs = env.reset(seed=0)
        learner.reset()
        a_top = learner.act(obs, "grasp", "pink cup", "top-down")
        a_side = learner.act(obs, "grasp", "pink cup", "side")
    finally:
        env.close()
    assert a_top.shape == (7,) and not np.allclose(a_top[:6], a_side[:6])  # steered by the approach
    copy = pickle.loads(pickle.dumps(learner))
    assert copy.checkpoint == learner.checkpoint and copy._policy is None


def test_rollin_collection_over_two_workers_records_the_rollin_steps(tmp_path: Path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    out = tmp_path / "sim"
    args = ["collect", "--episodes", "2", "--workers", "2", "--out", str(out), "--seed", "5", "--tasks"]
    args += ["pick pink cup", "--rollin-policy", str(steer.DEFAULT_POLICY), "--rollin-prob", "1"]
    assert main(args) == 0
    rows = [json.loads(line) for line in (out / "groundtruth.jsonl").read_text().splitlines()]
    assert len(rows) == 2
    for row in rows:
        assert len(row["rollin_steps"]) == len(row["segments"]) == 2  # grasp and lift, both rolled in
        assert row["length"] == row["segments"][-1]["end"]
