"""Real LeRobot datasets for the relabel tests, written once per session through lerobot's own writer."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from relabel.synthetic import Cycle, write_dataset


def _tree_hash(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` (relative path -> digest)."""
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="session")
def tree_hash():
    """The tree-hash function (source-untouched checks)."""
    return _tree_hash


@pytest.fixture(scope="session")
def sim_dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    """6 episodes (pick, knock over, place upright, move near, two two-cycle episodes) with a 32x32 video (smaller crashes the AV1 encoder)."""
    root = tmp_path_factory.mktemp("src") / "sim"
    truth = write_dataset(root, n_episodes=6, image_shape=(32, 32, 3), seed=1)
    return root, truth


@pytest.fixture(scope="session")
def relabeled(sim_dataset, tmp_path_factory):
    """The sim dataset relabeled once (the source hash is taken before)."""
    from relabel import RelabelConfig, relabel

    src, truth = sim_dataset
    before = _tree_hash(src)
    out = tmp_path_factory.mktemp("out") / "sim_steer"
    result = relabel(src, out, RelabelConfig(profile="steer-sim"))
    return src, out, result, truth, before


@pytest.fixture(scope="session")
def nan_dataset(tmp_path_factory) -> Path:
    """A real dataset whose second episode has NaN orientations and whose third has no grasp."""
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from relabel.synthetic import make_episode, sim_features

    root = tmp_path_factory.mktemp("bad") / "nan"
    ds = LeRobotDataset.create(
        "local/nan", root=str(root), fps=20, features=sim_features(["pink cup"]), robot_type="panda"
    )
    rng = np.random.default_rng(3)
    for k in range(3):
        arrays, gt = make_episode([Cycle("pick", "top-down")], rng=rng)
        if k == 1:
            arrays["state"][10:12, 3:7] = np.nan
        if k == 2:
            arrays["action"][:, 6] = -1.0
        for i in range(arrays["state"].shape[0]):
            ds.add_frame(
                {
                    "observation.state": arrays["state"][i],
                    "observation.environment_state": arrays["env"][i],
                    "action": arrays["action"][i],
                    "task": gt["task"],
                }
            )
        ds.save_episode()
    ds.finalize()
    return root
