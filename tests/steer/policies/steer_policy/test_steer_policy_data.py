"""Training data: labels, merged datasets, extended close labels (:mod:`steer.policies.steer_policy.data`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

TASKS = ["pick red can", "knock pink cup over"]


def test_training_data_labels(datasets, cache_dir):
    from steer.policies.steer_policy.data import load_training_data
    from steer.policies.steer_policy.errors import TrainingDataError

    src, steer_ds = datasets
    dense = load_training_data(steer_ds, "dense")
    original = load_training_data(steer_ds, "original")
    assert set(original.vocabulary) == set(TASKS)
    assert any(t.startswith("grasp the red can") for t in dense.vocabulary)
    assert "lift the red can" in dense.vocabulary
    assert not set(dense.vocabulary) & set(TASKS)
    assert dense.object_names == ["pink cup", "blue bowl", "red can", "green block"]
    # the baseline from the never-relabeled source gives the same coarse labels
    assert load_training_data(src, "original").vocabulary == original.vocabulary
    with pytest.raises(TrainingDataError, match="not relabeled"):
        load_training_data(src, "dense")
    # termination targets: positives at the end of every instruction run, extra positives after it
    assert dense.sample_done.sum() > original.sample_done.sum() > 0
    assert (~dense.sample_act).sum() > 0 and dense.sample_done[~dense.sample_act].all()


def test_datasets_merge_into_one(datasets, cache_dir):
    """Two datasets train as one: episodes renumbered after each other, vocabularies merged, objects checked."""
    import dataclasses

    from steer.policies.steer_policy.data import load_training_data, merge_training_data
    from steer.policies.steer_policy.errors import TrainingDataError
    from steer.policies.steer_policy.train_config import TrainConfig

    _, steer_ds = datasets
    dense = load_training_data(steer_ds, "dense")
    # a second part with a smaller vocabulary, so its instruction indices must be remapped
    keep = [i for i, t in enumerate(dense.vocabulary) if t.startswith("lift")]
    sel = np.isin(dense.sample_instr, keep)
    lifts = dataclasses.replace(
        dense,
        vocabulary=[dense.vocabulary[i] for i in keep],
        sample_frame=dense.sample_frame[sel],
        sample_instr=np.searchsorted(keep, dense.sample_instr[sel]),
        sample_done=dense.sample_done[sel],
        sample_act=dense.sample_act[sel],
    )
    merged = merge_training_data([dense, lifts])
    n = len(dense.episode)
    assert len(merged.episode) == 2 * n
    assert merged.episode[n:].min() == dense.episode.max() + 1  # the second part's episodes come after
    assert len(np.unique(merged.episode)) == 2 * len(np.unique(dense.episode))
    assert merged.vocabulary == dense.vocabulary
    second = slice(len(dense.sample_frame), None)
    assert (merged.sample_frame[second] >= n).all()
    texts = [merged.vocabulary[i] for i in merged.sample_instr[second]]
    assert texts == [dense.vocabulary[i] for i in dense.sample_instr[sel]]  # the same instruction per sample
    np.testing.assert_array_equal(
        merged.actions[merged.sample_frame[second]], dense.actions[lifts.sample_frame]
    )

    other = dataclasses.replace(dense, object_names=list(reversed(dense.object_names)))
    with pytest.raises(TrainingDataError, match="same scene"):
        merge_training_data([dense, other], ["a", "b"])
    # one root keeps the identity older runs saved (a string); several are a list
    cfg = TrainConfig(dataset=steer_ds, out=Path("x"))
    assert cfg.identity()["dataset"] == str(steer_ds.resolve())
    cfg2 = TrainConfig(dataset=[steer_ds, steer_ds], out=Path("x"))
    assert cfg2.identity()["dataset"] == [str(steer_ds.resolve())] * 2


def test_close_labels_extend_back_to_the_frames_at_the_closing_pose():
    """``--close-radius``: the open frames just before a close whose hand is within the radius (and 0.1 rad)
    of the closing pose become "close"; the walk back stops at the first frame outside, at a turned wrist,
    at the instruction run's start and at the episode's start; the arm labels never change."""
    from steer.policies.steer_policy.data import extend_close_labels
    from steer_common.rotations import axis_angle_to_matrix, matrix_to_quat

    level = [0.0, 0.0, 0.0, 1.0]  # xyzw identity
    turned = matrix_to_quat(axis_angle_to_matrix(np.array([0.0, 0.0, 0.3]))).tolist()
    # (episode, instruction, x of the hand, quaternion, gripper label)
    frames = [
        (0, 0, 0.050, level, -1),  # 4 cm out: stays open, and ends the walk back from frame 4
        (0, 0, 0.020, level, -1),  # 2 cm out: outside a 1.2 cm radius
        (0, 0, 0.010, level, -1),  # relabeled
        (0, 0, 0.004, level, -1),  # relabeled
        (0, 0, 0.000, level, 1),  # the demonstrated close
        (0, 0, 0.000, level, 1),
        (0, 1, 0.005, level, -1),  # next instruction run (a place): open again
        (1, 0, 0.003, turned, -1),  # episode 1: the wrist 0.3 rad off the closing pose: stays open
        (1, 0, 0.001, level, -1),  # relabeled
        (1, 0, 0.000, level, 1),
        (2, 0, 0.000, level, -1),  # episode 2 opens at the closing pose: nothing before it to relabel
        (2, 1, 0.000, level, 1),  # a close at the first frame of a run: the run before is not touched
    ]
    episode = np.array([f[0] for f in frames])
    instr = np.array([f[1] for f in frames])
    state = np.zeros((len(frames), 9))
    state[:, 0] = [f[2] for f in frames]
    state[:, 3:7] = [f[3] for f in frames]
    actions = np.zeros((len(frames), 7))
    actions[:, :6] = np.arange(len(frames) * 6).reshape(-1, 6)
    actions[:, 6] = [f[4] for f in frames]

    new, n = extend_close_labels(actions, state, episode, instr, radius=0.012)
    assert new[:, 6].tolist() == [-1, -1, 1, 1, 1, 1, -1, -1, 1, 1, -1, 1]
    assert n == 3
    np.testing.assert_array_equal(new[:, :6], actions[:, :6])
    assert actions[2, 6] == -1  # the input is not modified
    same, n0 = extend_close_labels(actions, state, episode, instr, radius=0.0)
    assert n0 == 0 and np.array_equal(same, actions)
    wide, _ = extend_close_labels(actions, state, episode, instr, radius=0.03)
    assert wide[:, 6].tolist()[:4] == [-1, 1, 1, 1]
