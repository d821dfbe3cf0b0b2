"""The viewer's readers: rollout recordings (vs. the writer in skills_api), demo directories, LeRobot v3 episodes
with relabeled segments, malformed inputs, and the scene geometry (extraction + cache round trip)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from steer.viewer import EpisodeFormatError, EpisodeNotFoundError, load_episode
from steer.viewer.episode import load_lerobot_episode
from steer.viewer.errors import SceneGeometryError


def test_rollout_round_trip(recorded):
    """Everything skills_api.recording wrote comes back through the viewer's own reader."""
    from skills_api import load_rollout

    path, saved, _ = recorded
    manifest, arrays = load_rollout(path)
    ep = load_episode(path)
    assert manifest == saved
    assert manifest["success"], "the scripted grasp + lift should succeed (the recording is of a real run)"
    assert ep.source == "rollout" and ep.scene == "tabletop" and ep.seed == 0
    assert ep.n_frames == manifest["n_steps"] == arrays["eef_pos"].shape[0] > 50
    np.testing.assert_array_equal(ep.eef_pos, arrays["eef_pos"])
    np.testing.assert_array_equal(ep.eef_quat, arrays["eef_quat"])
    np.testing.assert_array_equal(ep.gripper_qpos, arrays["gripper_qpos"])
    np.testing.assert_array_equal(ep.joint_pos, arrays["joint_pos"])
    assert ep.joint_pos.shape == (ep.n_frames, 7) and arrays["initial_joint_pos"].shape == (7,)
    assert np.ptp(ep.joint_pos, axis=0).max() > 0.1  # the arm really moved during grasp + lift
    np.testing.assert_array_equal(ep.object_poses, arrays["object_poses"])
    np.testing.assert_array_equal(ep.balls, arrays["balls"])
    assert ep.object_names == [o["name"] for o in manifest["objects"]]
    assert list(ep.instruction) == list(arrays["instruction"])
    np.testing.assert_array_equal(ep.program_line, arrays["program_line"])
    assert ep.program == manifest["program"]
    # One segment per skill call, labeled by its primitive, covering exactly the call's steps.
    assert [(s.label, s.start, s.end, s.text) for s in ep.segments] == [
        (c["primitive"], c["start_step"], c["end_step"], c["instruction"]) for c in manifest["calls"]
    ]
    assert [s.label for s in ep.segments] == ["grasp", "lift"]
    lift = ep.segments[1]
    assert set(ep.program_line[lift.start : lift.end]) == {2}
    assert ep.segment_at(lift.start) == lift and ep.segment_at(ep.n_frames) is None
    # The cup goes up during the lift (the data is the real rollout, not zeros).
    cup = ep.object_names.index("pink cup")
    assert ep.object_poses[-1, cup, 2] > ep.object_poses[lift.start, cup, 2] + 0.05


def test_recorded_joints_reproduce_the_recorded_end_effector(recorded):
    """Forward kinematics of the recorded joint angles on the cached arm chain lands on the recorded eef pose."""
    from steer.viewer.geometry import arm_kinematics
    from steer_common.rotations import quat_xyzw_to_wxyz

    path, _, geo = recorded
    ep = load_episode(path)
    poses = arm_kinematics(geo.arm, ep.joint_pos)
    assert poses.link_pos.shape == (ep.n_frames, 7, 3) and poses.link_wxyz.shape == (ep.n_frames, 7, 4)
    np.testing.assert_allclose(poses.grip_pos, ep.eef_pos, atol=2e-3)  # float32 joints: sub-mm
    dots = np.abs(np.sum(poses.grip_wxyz * quat_xyzw_to_wxyz(ep.eef_quat), axis=1))
    assert dots.min() > 0.9999, dots.min()
    # Link 1 turns about the base's vertical axis only; link 7 moves with the hand.
    assert np.ptp(poses.link_pos[:, 0], axis=0).max() < 1e-6
    assert np.ptp(poses.link_pos[:, 6], axis=0).max() > 0.05
    with pytest.raises(SceneGeometryError, match="joint_pos"):
        arm_kinematics(geo.arm, ep.joint_pos[:, :6])


def test_rollout_rejects_malformed(recorded, tmp_path: Path):
    path, _, _ = recorded
    bad = tmp_path / "bad"
    shutil.copytree(path, bad)
    manifest = json.loads((bad / "manifest.json").read_text())
    (bad / "manifest.json").write_text(json.dumps({**manifest, "format": "something-else"}))
    with pytest.raises(EpisodeFormatError, match="format"):
        load_episode(bad)
    (bad / "manifest.json").write_text(json.dumps({**manifest, "version": 99}))
    with pytest.raises(EpisodeFormatError, match="version"):
        load_episode(bad)
    (bad / "manifest.json").write_text(json.dumps(manifest))
    with np.load(bad / "steps.npz") as data:
        arrays = {k: data[k] for k in data.files}
    np.savez(bad / "steps.npz", **{k: v for k, v in arrays.items() if k != "joint_pos"})
    with pytest.raises(EpisodeFormatError, match="lacks arrays.*joint_pos"):
        load_episode(bad)
    arrays["eef_quat"] = arrays["eef_quat"][:-3]  # truncated array
    np.savez(bad / "steps.npz", **arrays)
    with pytest.raises(EpisodeFormatError, match="eef_quat"):
        load_episode(bad)
    with pytest.raises(EpisodeNotFoundError):
        load_episode(path, episode=1)
    (tmp_path / "empty").mkdir()
    with pytest.raises(EpisodeFormatError, match="neither"):
        load_episode(tmp_path / "empty")
    with pytest.raises(EpisodeFormatError, match="does not exist"):
        load_episode(tmp_path / "missing")


def test_demo_directory_selects_episode(recorded, tmp_path: Path):
    """A `steer demo --out` directory: --episode K picks the K-th rollout (sorted by name)."""
    path, _, _ = recorded
    demo = tmp_path / "demo"
    shutil.copytree(path, demo / "a_first")
    shutil.copytree(path, demo / "b_second")
    manifest = json.loads((demo / "b_second" / "manifest.json").read_text())
    (demo / "b_second" / "manifest.json").write_text(json.dumps({**manifest, "task": "second task"}))
    (demo / "summary.json").write_text("{}")
    assert load_episode(demo, 0).task == manifest["task"]
    second = load_episode(demo, 1)
    assert second.task == "second task" and second.episode_index == 1
    with pytest.raises(EpisodeNotFoundError, match="0..1"):
        load_episode(demo, 2)


# ---------------------------------------------------------------------------------------------------------
# LeRobot v3 (the `steer collect` layout) + relabel segments


def _write_lerobot(root: Path, episodes: list[tuple[np.ndarray, np.ndarray, list[str]]], objects: list[str]):
    """A minimal, complete LeRobot v3.0 root in the layout of `steer collect` (pyarrow only)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from steer_common import sim_layout

    tasks = sorted({t for _, _, ts in episodes for t in ts})
    tid = {t: i for i, t in enumerate(tasks)}
    feats = sim_layout.sim_features(objects)
    for f in feats.values():
        f["shape"] = list(f["shape"])
    info = {
        "codebase_version": "v3.0",
        "fps": 20,
        "robot_type": "panda",
        "total_frames": sum(len(s) for s, _, _ in episodes),
        "total_episodes": len(episodes),
        "features": {**feats, "episode_index": {"dtype": "int64", "shape": [1], "names": None}},
    }
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    (root / "data" / "chunk-000").mkdir(parents=True)
    (root / "meta" / "info.json").write_text(json.dumps(info))
    pq.write_table(
        pa.table({"task": tasks, "task_index": list(range(len(tasks)))}), root / "meta/tasks.parquet"
    )
    cols: dict[str, list] = {k: [] for k in ("state", "env", "ep", "frame", "task")}
    for e, (state, env, ts) in enumerate(episodes):
        n = len(state)
        order = np.arange(n)[::-1]  # rows out of frame order: the reader must sort by frame_index
        cols["state"] += [state[i] for i in order]
        cols["env"] += [env[i] for i in order]
        cols["ep"] += [e] * n
        cols["frame"] += order.tolist()
        cols["task"] += [tid[ts[i]] for i in order]
    table = pa.table(
        {
            "observation.state": pa.array([r.tolist() for r in cols["state"]], pa.list_(pa.float32(), 9)),
            "observation.environment_state": pa.array(
                [r.tolist() for r in cols["env"]], pa.list_(pa.float32(), 7 * len(objects))
            ),
            "episode_index": pa.array(cols["ep"], pa.int64()),
            "frame_index": pa.array(cols["frame"], pa.int64()),
            "task_index": pa.array(cols["task"], pa.int64()),
        }
    )
    pq.write_table(table, root / "data/chunk-000/file-000.parquet")
    pq.write_table(
        pa.table({"episode_index": list(range(len(episodes)))}),
        root / "meta/episodes/chunk-000/file-000.parquet",
    )


def test_lerobot_episode_with_relabel_segments(tmp_path: Path):
    from relabel.events import EpisodeLabels, Segment

    objects = ["pink cup", "red can"]
    rng = np.random.default_rng(0)
    episodes = []
    for n in (30, 40):
        state = rng.normal(size=(n, 9)).astype(np.float32)
        env = rng.normal(size=(n, 14)).astype(np.float32)
        tasks = ["grasp the pink cup from the side"] * (n // 2) + ["lift the pink cup"] * (n - n // 2)
        episodes.append((state, env, tasks))
    root = tmp_path / "sim_steer"
    _write_lerobot(root, episodes, objects)
    # The segments file exactly as relabel.pipeline writes it (EpisodeLabels.to_dict per line).
    labels = [
        EpisodeLabels(
            episode_index=e,
            length=len(s),
            task="pick pink cup",
            object="pink cup",
            segments=[
                Segment("grasp", 0, len(s) // 2, "grasp the pink cup from the side", approach="side"),
                Segment("lift", len(s) // 2, len(s), "lift the pink cup"),
            ],
        )
        for e, (s, _, _) in enumerate(episodes)
    ]
    (root / "steer").mkdir()
    (root / "steer" / "segments.jsonl").write_text(
        "".join(json.dumps(lab.to_dict()) + "\n" for lab in labels)
    )

    ep = load_episode(root, episode=1)
    state, env, tasks = episodes[1]
    assert ep.source == "lerobot" and ep.n_frames == 40 and ep.fps == 20
    np.testing.assert_array_equal(ep.eef_pos, state[:, :3])
    np.testing.assert_array_equal(ep.eef_quat, state[:, 3:7])
    np.testing.assert_array_equal(ep.gripper_qpos, state[:, 7:9])
    assert ep.object_names == objects
    np.testing.assert_array_equal(ep.object_poses, env.reshape(40, 2, 7))
    assert list(ep.instruction) == tasks
    assert [(s.label, s.start, s.end) for s in ep.segments] == [("grasp", 0, 20), ("lift", 20, 40)]
    assert ep.meta["relabeled"] is True
    with pytest.raises(EpisodeNotFoundError, match="0..1"):
        load_lerobot_episode(root, episode=5)
    # Without the segments file (a plain `steer collect` dataset) the episode has no segments.
    (root / "steer" / "segments.jsonl").unlink()
    assert load_episode(root, episode=0).segments == []
    # A half-written dataset is refused with the reason.
    (root / "meta" / "tasks.parquet").unlink()
    with pytest.raises(EpisodeFormatError, match="tasks"):
        load_episode(root)


# ---------------------------------------------------------------------------------------------------------
# Scene geometry


def test_scene_geometry_and_cache(recorded, viewer_cache: Path):
    from steer.viewer.geometry import SceneGeometry, cache_dir, guess_scene, scene_geometry

    _, _, geo = recorded
    owners = {(g.owner, g.key) for g in geo.geoms}
    for name in ("pink cup", "blue bowl", "red can", "green block"):
        assert ("object", name) in owners
    assert {("gripper", ""), ("finger", "0"), ("finger", "1"), ("ball", "0")} <= owners
    assert {("link", f"robot0_link{i}") for i in range(1, 8)} <= owners  # every moving arm link has geoms
    assert geo.arm is not None and geo.arm.joints == [f"robot0_joint{i}" for i in range(1, 8)]
    kinds = {g.kind for g in geo.geoms}
    assert {"box", "cylinder", "sphere", "mesh"} <= kinds
    table = [g for g in geo.owned("static") if "table_visual" in g.name]
    assert table and table[0].kind == "box"
    np.testing.assert_allclose(2 * np.array(table[0].size), [0.9, 1.0, 0.05], atol=1e-6)
    np.testing.assert_allclose(table[0].pos[2] + table[0].size[2], 0.8, atol=1e-6)  # table top
    for g in geo.geoms:
        if g.mesh >= 0:
            v, f = geo.meshes[g.mesh]
            assert v.ndim == 2 and v.shape[1] == 3 and f.max() < len(v)
    # Fingers slide along the eef y axis (the finger-opening axis), in opposite directions.
    assert abs(abs(geo.finger_axes[0][1]) - 1) < 1e-6
    assert np.sign(geo.finger_q0[0]) != np.sign(geo.finger_q0[1])
    # The session cache now holds it; loading gives the same geoms without building robosuite.
    assert str(cache_dir()).startswith(str(viewer_cache))
    cached = scene_geometry("tabletop")
    assert cached.from_cache and [g.name for g in cached.geoms] == [g.name for g in geo.geoms]
    assert cached.arm == geo.arm
    path = next(cache_dir().glob("tabletop-*.npz"))
    again = SceneGeometry.load(path)
    assert again.n_triangles == geo.n_triangles > 1000
    assert guess_scene(["pink cup", "red_can"]) == "tabletop"
    assert guess_scene(["white kettle"]) == "tabletop_novel"
    assert guess_scene(["a unicorn"]) is None


def test_warm_cache_skips_customised_scenes(tmp_path: Path, monkeypatch):
    """The recorder's cache fill only stores a preset's geometry for an env built from that preset."""
    from types import SimpleNamespace

    from sim_scenes.tabletop import scene_config
    from steer.viewer.geometry import cache_dir, warm_cache

    monkeypatch.setenv("STEER_CACHE_DIR", str(tmp_path))
    custom = SimpleNamespace(config=scene_config("tabletop", n_balls=0))
    assert warm_cache("tabletop", custom) is False
    assert warm_cache("kitchen", custom) is False
    assert not cache_dir().exists() or not any(cache_dir().iterdir())


def test_rollout_geometry_copy_round_trips_and_bad_copies_are_ignored(recorded, tmp_path: Path):
    """The rollout's compressed geometry copy loads as the cache's does; a truncated or other-version copy is
    ignored (``None``: the viewer falls back to the cache), never an error."""
    import json
    import shutil

    from steer.viewer.geometry import GEOMETRY_VERSION, ROLLOUT_GEOMETRY_FILE, rollout_geometry

    path, _, geometry = recorded
    copy = rollout_geometry(path)
    assert copy is not None and copy.source == "rollout" and copy.from_cache
    assert [g.name for g in copy.geoms] == [g.name for g in geometry.geoms]
    assert copy.n_triangles == geometry.n_triangles and copy.arm == geometry.arm
    assert (path / ROLLOUT_GEOMETRY_FILE).stat().st_size < 0.5 * sum(
        v.nbytes + f.nbytes for v, f in geometry.meshes.values()
    )  # compressed
    bad = tmp_path / "bad"
    shutil.copytree(path, bad)
    blob = (bad / ROLLOUT_GEOMETRY_FILE).read_bytes()
    (bad / ROLLOUT_GEOMETRY_FILE).write_bytes(blob[: len(blob) // 2])
    assert rollout_geometry(bad) is None
    other = tmp_path / "other"
    other.mkdir()
    copy.save(other / ROLLOUT_GEOMETRY_FILE)
    with np.load(other / ROLLOUT_GEOMETRY_FILE) as data:
        arrays = dict(data)
    header = json.loads(str(arrays["header"]))
    arrays["header"] = np.array(json.dumps({**header, "version": GEOMETRY_VERSION + 1}))
    np.savez(other / ROLLOUT_GEOMETRY_FILE, **arrays)
    assert rollout_geometry(other) is None
    assert rollout_geometry(tmp_path / "missing") is None


def test_collected_dataset_carries_its_viewer_geometry(tmp_path: Path, monkeypatch, free_port):
    """`steer collect` stores the scene geometry in meta/ (a real robosuite build); the viewer reads it from
    there with an empty cache, without touching the cache."""
    from steer.commands.collect import _save_viewer_geometry
    from steer.viewer.geometry import ROLLOUT_GEOMETRY_FILE
    from steer.viewer.serve import open_viewer

    objects = ["pink cup", "blue bowl", "red can", "green block"]
    rng = np.random.default_rng(1)
    state = rng.normal(size=(20, 9)).astype(np.float32)
    state[:, 3:7] = [0, 0, 0, 1]
    env = np.tile(np.array([0.1, 0.0, 0.85, 0, 0, 0, 1], dtype=np.float32), (20, 4))
    root = tmp_path / "sim"
    _write_lerobot(root, [(state, env, ["pick pink cup"] * 20)], objects)
    monkeypatch.setenv("STEER_CACHE_DIR", str(tmp_path / "cache_of_collect"))
    _save_viewer_geometry(root, "tabletop")
    assert (root / "meta" / ROLLOUT_GEOMETRY_FILE).is_file()
    monkeypatch.setenv("STEER_CACHE_DIR", str(tmp_path / "empty_cache"))
    server, viewer, timings = open_viewer(root, port=free_port, gui=False)
    try:
        assert timings.geometry_source == "dataset", timings.format()
        assert any(n.startswith("/static/") for n in viewer.node_names)
    finally:
        viewer.close()
        server.stop()
    assert not (tmp_path / "empty_cache").exists()
