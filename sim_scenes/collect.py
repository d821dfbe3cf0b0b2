"""Collect scripted demonstrations into a LeRobot v3 dataset (through lerobot's own writer).

Episode ``i`` performs ``tasks[i % len(tasks)]``; its attempts use seeds derived from ``(seed, i, attempt)``,
so the dataset depends only on the seed, never on the worker count. Failed demonstrations are retried with
the next attempt seed (or kept, with ``keep_failures``). Beside the data, ``groundtruth.jsonl`` in the root
records what each demonstrator knew: grasp approach, primitive segments, grasp and release frames.

The dataset is written to a temporary sibling directory and moved into place at the end, so an interrupted
run never leaves a half-written dataset at ``out`` and an existing dataset is never damaged.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim_scenes.errors import PlacementError, SceneError
from steer_common import sim_layout

MAX_ATTEMPTS = 6


@dataclass
class CollectConfig:
    """What ``steer collect`` does.

    Attributes:
        out: dataset root to create.
        tasks: coarse task strings, e.g. ``["pick pink cup", "knock red can over"]``.
        episodes: successful episodes to record.
        scene: scene preset name (see :func:`sim_scenes.tabletop.scene_config`).
        seed: base seed.
        workers: parallel simulation processes.
        cameras: camera names to record as video features.
        image_size: square camera resolution.
        keep_failures: keep failed demonstrations instead of retrying.
        overwrite: replace an existing dataset at ``out``.
        repo_id: the LeRobot repo id written into the metadata.
        press_prob: chance that a place pushes the object onto the table before letting go, labeled "open"
            (:func:`sim_scenes.demonstrators.run_demo`); 0 (default): never.
        lying_inward: chance that a place-upright task's object lies with its top towards the robot's
            midline (:func:`sim_scenes.demonstrators.run_demo`); 0 (default): always away from it.
        other_side: chance that an episode's side and diagonal grasps come from the other side of the object
            than the demonstrator would choose, where that side is clear (:func:`sim_scenes.demonstrators.run_demo`);
            0 (default): never.
        lower_blockers: where neighbours block both sides of a side or diagonal grasp, come from the side
            whose tallest blocker is lower (:func:`sim_scenes.scripted.lower_blocked_side`); False (default):
            the demonstrator's preferred side.
        approach: grasp every object with this strategy (``top-down``, ``side``, ``diagonal``) instead of
            one drawn per episode; every task must allow it (a knock-over is always from the side, a stand-up
            always from the top). None (default): drawn.
    """

    out: Path
    tasks: list[str]
    episodes: int = 20
    scene: str = "tabletop"
    seed: int = 0
    workers: int = 1
    cameras: tuple[str, ...] = ()
    image_size: int = 84
    keep_failures: bool = False
    overwrite: bool = False
    repo_id: str = "local/steer_sim"
    press_prob: float = 0.0
    lying_inward: float = 0.0
    approach: str | None = None
    other_side: float = 0.0
    lower_blockers: bool = False


@dataclass
class CollectSummary:
    """What a collection produced (printed by the CLI and returned to callers)."""

    out: Path
    episodes: int = 0
    frames: int = 0
    attempts: int = 0
    failures: int = 0
    seconds: float = 0.0
    per_task: Counter = field(default_factory=Counter)
    per_approach: Counter = field(default_factory=Counter)

    def format(self) -> str:
        lines = [
            f"dataset: {self.out}",
            f"episodes: {self.episodes}   frames: {self.frames}   attempts: {self.attempts} "
            f"(failed demos discarded: {self.failures})   time: {self.seconds:.1f} s",
            "tasks:      " + ", ".join(f"{t} x{n}" for t, n in sorted(self.per_task.items())),
            "approaches: " + ", ".join(f"{a} x{n}" for a, n in sorted(self.per_approach.items())),
        ]
        return "\n".join(lines)


def episode_seed(seed: int, episode: int, attempt: int) -> int:
    """Seed of one attempt, independent of how episodes are split across workers."""
    return int(np.random.SeedSequence([seed, episode, attempt]).generate_state(1)[0])


# ---------------------------------------------------------------------------------------------------------
# Worker side: one environment per process.

_ENV = None
# run_demo keywords: press_prob, lying_inward, approach, other_side, lower_blockers
_DEMO_OPTIONS: dict[str, Any] = {}


def _init_worker(
    scene: str, cameras: tuple[str, ...], image_size: int, demo_options: dict[str, Any] | None = None
) -> None:
    global _ENV, _DEMO_OPTIONS
    _DEMO_OPTIONS = dict(demo_options or {})
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim_scenes.tabletop import TabletopEnv, scene_config

    _ENV = TabletopEnv(scene_config(scene, cameras=tuple(cameras), image_size=image_size))


def _record_episode(job: tuple[int, str, int, bool]) -> dict[str, Any]:
    """Run attempts of one episode until a demo succeeds; returns frames as arrays plus ground truth."""
    from sim_scenes.demonstrators import parse_task, run_demo

    index, task_text, seed, keep_failures = job
    env = _ENV
    task = parse_task(task_text, env.object_names)
    demo = None
    attempts = 0
    for attempt in range(MAX_ATTEMPTS):
        attempts += 1
        try:
            demo = run_demo(env, task, seed=episode_seed(seed, index, attempt), **_DEMO_OPTIONS)
        except PlacementError:
            # A crowded seed (a lying object takes more room): the next attempt's seed lays the table anew.
            if attempt == MAX_ATTEMPTS - 1 and demo is None:
                raise
            continue
        if demo.truth.success or keep_failures:
            break
    obs = demo.observations
    names = env.object_names
    frames = {
        "observation.state": np.array(
            [np.concatenate([o["eef_pos"], o["eef_quat"], o["gripper_qpos"]]) for o in obs], dtype=np.float32
        ),
        "observation.environment_state": np.array(
            [np.concatenate([o["objects"][n] for n in names]) for o in obs], dtype=np.float32
        ),
        "action": np.array(demo.actions, dtype=np.float32),
    }
    for cam in env.config.cameras:
        frames[f"observation.images.{cam}"] = np.stack([o["images"][cam] for o in obs])
    return {
        "index": index,
        "task": task.text,
        "frames": frames,
        "truth": demo.truth.to_json(),
        "attempts": attempts,
        "success": demo.truth.success,
    }


def _demo_options(cfg: CollectConfig) -> dict[str, Any]:
    return {
        "press_prob": cfg.press_prob,
        "lying_inward": cfg.lying_inward,
        "approach": cfg.approach,
        "other_side": cfg.other_side,
        "lower_blockers": cfg.lower_blockers,
    }


def _iter_episodes(cfg: CollectConfig, jobs: list) -> Iterator[dict[str, Any]]:
    if cfg.workers <= 1:
        _init_worker(cfg.scene, cfg.cameras, cfg.image_size, _demo_options(cfg))
        for job in jobs:
            yield _record_episode(job)
        return
    ctx = mp.get_context("spawn")  # MuJoCo/EGL state must not be forked
    with ctx.Pool(
        cfg.workers,
        initializer=_init_worker,
        initargs=(cfg.scene, cfg.cameras, cfg.image_size, _demo_options(cfg)),
    ) as pool:
        yield from pool.imap(_record_episode, jobs, chunksize=1)


# ---------------------------------------------------------------------------------------------------------
# Main side: validation, writing, atomic move.


def validate(cfg: CollectConfig, object_names: list[str], specs: dict) -> None:
    """Check tasks, scene and output before any simulation starts (errors list the valid choices)."""
    from sim_scenes.demonstrators import parse_task, task_approaches, validate_task

    if not cfg.tasks:
        raise SceneError("no tasks given; pass --tasks, e.g. --tasks 'pick pink cup' 'knock red can over'")
    for t in cfg.tasks:
        task = parse_task(t, object_names)
        validate_task(task, specs)
        allowed = task_approaches(task, specs)
        if cfg.approach is not None and cfg.approach not in allowed:
            raise SceneError(
                f"--approach {cfg.approach} is not a way to do {t!r} (its approaches: {', '.join(allowed)}); "
                "drop --approach or the task"
            )
    if cfg.episodes < 1:
        raise SceneError(f"--episodes must be at least 1, got {cfg.episodes}")
    if cfg.workers < 1:
        raise SceneError(f"--workers must be at least 1, got {cfg.workers}")
    out = Path(cfg.out)
    if out.exists() and not cfg.overwrite:
        raise SceneError(f"{out} already exists; choose a new --out or pass --overwrite to replace it")


def collect(cfg: CollectConfig, progress: Callable[[int], None] | None = None) -> CollectSummary:
    """Record ``cfg.episodes`` demonstrations into a new LeRobot dataset at ``cfg.out``."""
    from sim_scenes.tabletop import scene_config

    config = scene_config(cfg.scene, cameras=tuple(cfg.cameras), image_size=cfg.image_size)
    names = [o.name for o in config.objects]
    validate(cfg, names, {o.name: o for o in config.objects})

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out = Path(cfg.out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    size = cfg.image_size
    features = sim_layout.sim_features(names, {c: (size, size, 3) for c in cfg.cameras})
    summary = CollectSummary(out=out)
    t0 = time.time()
    jobs = [(i, cfg.tasks[i % len(cfg.tasks)], cfg.seed, cfg.keep_failures) for i in range(cfg.episodes)]
    try:
        ds = LeRobotDataset.create(
            repo_id=cfg.repo_id,
            fps=sim_layout.FPS,
            features=features,
            root=tmp,
            robot_type=sim_layout.ROBOT_TYPE,
            use_videos=bool(cfg.cameras),
        )
        truth_rows = []
        for ep in _iter_episodes(cfg, jobs):
            frames = ep["frames"]
            n = len(frames["action"])
            for t in range(n):
                ds.add_frame({k: v[t] for k, v in frames.items()} | {"task": ep["task"]})
            ds.save_episode()
            truth = ep["truth"] | {"episode_index": ep["index"]}
            truth_rows.append(truth)
            summary.episodes += 1
            summary.frames += n
            summary.attempts += ep["attempts"]
            summary.failures += ep["attempts"] - (1 if ep["success"] else 0)
            summary.per_task[ep["task"]] += 1
            summary.per_approach[truth["approach"]] += 1
            if progress:
                progress(1)
        ds.finalize()
        with open(tmp / sim_layout.GROUNDTRUTH_FILE, "w") as f:
            for row in truth_rows:
                f.write(json.dumps({"episode_index": row.pop("episode_index"), **row}) + "\n")
        _move_into_place(tmp, out, cfg.overwrite)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    summary.seconds = time.time() - t0
    return summary


def _move_into_place(tmp: Path, out: Path, overwrite: bool) -> None:
    """Rename ``tmp`` to ``out``; an existing ``out`` is removed only after the new one is complete."""
    if out.exists():
        if not overwrite:
            raise SceneError(f"{out} appeared while collecting; the new dataset is left at {tmp}")
        backup = out.parent / f".{out.name}.old-{os.getpid()}"
        out.rename(backup)
        tmp.rename(out)
        shutil.rmtree(backup)
    else:
        tmp.rename(out)
