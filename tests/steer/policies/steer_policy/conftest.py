"""Fixtures of the STEER policy tests: a real tiny dataset (``steer collect``, 2 episodes, then ``steer
relabel``) and one short training run on it, each built once per test run (also across pytest-xdist workers)
and shared by the modules here; a private MiniLM embedding cache for them all.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

TASKS = ["pick red can", "knock pink cup over"]


def _shared_dir(tmp_path_factory: pytest.TempPathFactory, name: str) -> Path:
    """A directory shared by the pytest-xdist workers of one run (built once, under a file lock)."""
    return tmp_path_factory.getbasetemp().parent / name


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    """A private MiniLM embedding cache (``STEER_CACHE_DIR``) for these tests."""
    path = _shared_dir(tmp_path_factory, "steer_policy_cache")
    path.mkdir(parents=True, exist_ok=True)
    old = os.environ.get("STEER_CACHE_DIR")
    os.environ["STEER_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("STEER_CACHE_DIR", None)
    else:
        os.environ["STEER_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def datasets(tmp_path_factory) -> tuple[Path, Path]:
    """``(source, relabeled)``: 2 scripted episodes collected with ``sim_scenes.collect``, then relabeled."""
    from filelock import FileLock

    from relabel import RelabelConfig, relabel
    from sim_scenes.collect import CollectConfig, collect

    root = _shared_dir(tmp_path_factory, "steer_policy_data")
    src, out = root / "sim", root / "sim_steer"
    root.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(root) + ".lock"):
        if not (out / "meta" / "info.json").is_file():
            summary = collect(CollectConfig(out=src, tasks=TASKS, episodes=2, seed=3, overwrite=True))
            assert summary.episodes == 2
            relabel(src, out, RelabelConfig(profile="steer-sim", report=False, overwrite=True))
    return src, out


def small_config(dataset: Path, out: Path, **kw):
    """A :class:`TrainConfig` of a small network and a short run (``kw`` overrides)."""
    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.train_config import TrainConfig

    small = SteerPolicyConfig(d_model=64, n_layers=2, n_heads=4, n_bins=31)
    base = dict(
        dataset=dataset,
        out=out,
        steps=150,
        batch_size=64,
        lr=2e-3,
        warmup=10,
        val_fraction=0.0,
        eval_every=50,
        save_every=50,
        seed=0,
        balance=0.0,
        midline_y=None,
        policy=small,
    )
    return TrainConfig(**(base | kw))


@pytest.fixture(scope="session")
def make_cfg():
    """:func:`small_config`."""
    return small_config


@pytest.fixture(scope="session")
def trained(datasets, cache_dir, tmp_path_factory):
    """One short dense-label training run on the relabeled dataset: ``(checkpoint, history)``."""
    from filelock import FileLock

    from steer.policies.steer_policy.training import LOG_FILE, TRAIN_STATE_FILE, train

    out = _shared_dir(tmp_path_factory, "steer_policy_ckpt")
    with FileLock(str(out) + ".lock"):
        if not (out / LOG_FILE).is_file():
            if out.exists():
                import shutil

                shutil.rmtree(out)
            train(small_config(datasets[1], out), progress=False)
    import torch

    history = torch.load(out / TRAIN_STATE_FILE, weights_only=True)["history"]
    return out, history


def frame_obs(dataset: Path, row: int) -> tuple[dict, str]:
    """A live-style observation dict (as ``TabletopEnv`` returns) built from one dataset frame, and its task."""
    from steer.policies.steer_policy.features import object_names_from_features
    from steer_common.lerobot_io import open_layout, read_columns

    layout = open_layout(dataset)
    names = object_names_from_features(layout.feature_names("observation.environment_state"))
    cols = read_columns(
        layout.data_files[0], ["observation.state", "observation.environment_state", "task_index"]
    )
    s = cols["observation.state"][row].astype(np.float64)
    e = cols["observation.environment_state"][row].astype(np.float64).reshape(-1, 7)
    obs = {
        "eef_pos": s[:3],
        "eef_quat": s[3:7],
        "gripper_qpos": s[7:9],
        "objects": {n: e[i] for i, n in enumerate(names)},
    }
    return obs, layout.tasks[int(cols["task_index"][row])]


@pytest.fixture(scope="session")
def obs_of():
    """:func:`frame_obs`."""
    return frame_obs
