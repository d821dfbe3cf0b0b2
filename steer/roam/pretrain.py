"""Prior behaviors for a ROAM suite, each trained from scratch under its own condition, as the authors do.

Every behavior, walking (the nominal robot) included, is a fresh SAC agent trained online under its prior
condition (e.g. stiffness 10 on the FR hip) on the authors' set-up (:data:`sim_scenes.quadruped.SETUPS`,
episodes of 600 steps). SAC's gait is not monotone in training (it can unlearn a gait for a while and fall
more), so a run is scored every ``select_every`` steps from ``select_from`` on by the distance its stochastic
policy walks under its condition (deployment samples actions) and its best snapshot is kept; the snapshot's
last ``keep`` transitions become the behavior's buffer ``D_i``.

Budgets (:class:`PretrainConfig`) are sized for 2 shared CPU cores and are far below the paper's: the paper
trains every behavior 250k steps (stiffness) or 50k (friction) at UTD 20 with 2x256 networks and keeps 40k
transitions; the defaults here are 2x128 DroQ-style critics (2, dropout 0.01, LayerNorm), UTD 1, batch 128,
``steps`` per behavior, keeping ``keep``. Every run checkpoints to ``<out>/runs/<name>`` and resumes from
there, so a budget can be spread over several invocations; ``workers`` runs that many behaviors at once.
"""

from __future__ import annotations

import copy
import json
import shlex
import shutil
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from sim_scenes.quadruped import (
    ACT_DIM,
    OBS_DIM,
    Perturbation,
    QuadrupedConfig,
    QuadrupedEnv,
    get_setup,
    get_suite,
)
from steer.rl.buffer import ReplayBuffer
from steer.rl.checkpoint import atomic_write_bytes
from steer.rl.loop import LoopConfig, evaluate, load_run, train_online
from steer.rl.sac import SAC, SACConfig
from steer.roam.behaviors import Behavior, BehaviorSet
from steer.roam.errors import BehaviorSetError


def default_sac_config() -> SACConfig:
    """The CPU-budget learner: DroQ-style 2 critics with dropout 0.01 and LayerNorm, 2x128, batch 128.

    Initial temperature 0.1 and target entropy -|A|/2, as the authors' DroQ config.
    """
    return SACConfig(
        hidden=(128, 128),
        n_critics=2,
        n_min=2,
        critic_dropout=0.01,
        batch_size=128,
        utd=1,
        init_temperature=0.1,
    )


@dataclass
class PretrainConfig:
    """Pretraining budget (paper: 250k stiffness / 50k friction steps per behavior, UTD 20, 40k kept)."""

    steps: int = 150_000  # per behavior, from scratch
    keep: int = 5_000  # transitions kept as D_i (paper 40k)
    episode_steps: int | None = None  # None: the set-up's (the authors' 600)
    sac: SACConfig = field(default_factory=default_sac_config)
    seed: int = 0
    checkpoint_every: int = 2_000
    select_every: int = 10_000  # score the run every this many steps and keep the best snapshot
    select_from: int = 50_000  # ...from this step on
    start_steps: int = 1_000  # uniform random actions first (the authors' start_training)
    setup: str = "authors"  # sim_scenes.quadruped.SETUPS
    spring_reference: str = "zero"  # where stiff joints pull (QuadrupedConfig.spring_reference)

    @property
    def episode_length(self) -> int:
        return self.episode_steps or get_setup(self.setup).prior_episode_steps


def make_env(condition: Perturbation | None, cfg: PretrainConfig) -> QuadrupedEnv:
    """The training env for one prior condition (``None``: the nominal robot)."""
    return QuadrupedEnv(
        QuadrupedConfig(
            setup=cfg.setup,
            perturbation=condition,
            max_episode_steps=cfg.episode_length,
            spring_reference=cfg.spring_reference,
        )
    )


def _run_steps(run: Path) -> int:
    path = run / "loop.json"
    return int(json.loads(path.read_text())["stats"]["step"]) if path.is_file() else 0


def run_finished(run: Path, cfg: PretrainConfig) -> bool:
    """Whether the run under ``run`` has trained its whole budget (its best snapshot is then final)."""
    return _run_steps(run) >= cfg.steps and (run.parent / f"{run.name}_best" / "loop.json").is_file()


def train_from_scratch(
    run: Path,
    condition: Perturbation | None,
    cfg: PretrainConfig,
    seed: int,
    log: Callable[[str], None] | None = print,
) -> tuple[SAC, ReplayBuffer]:
    """Train (or resume, or just load when finished) one behavior under ``condition`` in ``run``.

    Returns the best snapshot's agent and buffer (kept in ``<run>_best``).
    """
    best_dir = run.parent / f"{run.name}_best"
    score_path = best_dir / "score.json"
    if not run_finished(run, cfg):
        env = make_env(condition, cfg)
        agent = SAC(OBS_DIM, ACT_DIM, copy.deepcopy(cfg.sac), seed=seed)
        loop = LoopConfig(
            steps=cfg.steps,
            start_steps=cfg.start_steps,
            buffer_capacity=max(cfg.steps, 1),
            checkpoint_every=cfg.checkpoint_every,
            seed=seed,
        )
        best = json.loads(score_path.read_text())["distance"] if score_path.is_file() else -np.inf
        done = _run_steps(run)
        first = min(cfg.select_from, cfg.steps)
        every = max(cfg.select_every, 1)
        targets = [t for t in range(first, cfg.steps + 1, every) if t > done]
        if not targets or targets[-1] != cfg.steps:
            targets.append(cfg.steps)
        for target in targets:
            agent, buffer, stats = train_online(
                env, agent, replace(loop, steps=target), run, resume=True, log=log
            )
            ev = evaluate(make_env(condition, cfg), agent, episodes=2, seed=1000, deterministic=False)
            if log:
                log(f"{run.name} at {stats.step} steps: {ev}")
            if ev["distance"] > best or not score_path.is_file():
                best = ev["distance"]
                tmp = run.parent / f"{run.name}_best.tmp"
                if tmp.exists():
                    shutil.rmtree(tmp)
                shutil.copytree(run, tmp)
                atomic_write_bytes(tmp / "score.json", json.dumps({**ev, "step": stats.step}).encode())
                if best_dir.exists():
                    shutil.rmtree(best_dir)
                tmp.rename(best_dir)
    agent, buffer, _, _ = load_run(best_dir)
    return agent, buffer


def _file_log(run: Path) -> Callable[[str], None]:
    def log(line: str) -> None:
        with open(run.parent / f"{run.name}.log", "a") as f:
            f.write(line + "\n")
        print(f"[{run.name}] {line}", flush=True)

    return log


def _train_job(job: tuple[str, Perturbation | None, PretrainConfig, int]) -> str:
    """One behavior's run in a worker process (its log also goes to ``<runs>/<name>.log``)."""
    import torch

    torch.set_num_threads(1)
    run_str, condition, cfg, seed = job
    run = Path(run_str)
    run.parent.mkdir(parents=True, exist_ok=True)
    train_from_scratch(run, condition, cfg, seed, log=_file_log(run))
    return run_str


def pretrain(
    suite_name: str,
    out: str | Path,
    cfg: PretrainConfig | None = None,
    walk_run: str | Path | None = None,
    only: list[int] | None = None,
    workers: int = 1,
    log: Callable[[str], None] | None = print,
) -> BehaviorSet | None:
    """Train walking (or reuse ``walk_run``) and every prior behavior of the suite, each from scratch.

    ``walk_run``: a walking run directory trained with the same budget (``<out>/runs/walk``, e.g. the other
    suite's), whose best snapshot is the walking baseline here too. ``only`` trains just those behavior
    indices now (-1: walking); ``workers`` trains that many at once, one process each. The set is written to
    ``out`` once every run has finished. Returns it, or ``None`` while some are missing.
    """
    cfg = cfg or PretrainConfig()
    out = Path(out)
    suite = get_suite(suite_name)
    t0 = time.perf_counter()
    runs = out / "runs"
    walk = Path(walk_run) if walk_run is not None else runs / "walk"
    if walk_run is not None and not (walk / "loop.json").is_file():
        raise BehaviorSetError(
            f"--walk-run {walk_run} is not a walking run (no loop.json); give e.g. outputs/roam/<suite>/runs/walk"
        )
    jobs = {-1: (str(walk), None, cfg, cfg.seed)}
    for i, cond in enumerate(suite.priors):
        jobs[i] = (str(runs / f"behavior_{i}"), cond, cfg, cfg.seed + 1 + i)
    todo = [k for k in jobs if (only is None or k in only) and not run_finished(Path(jobs[k][0]), cfg)]
    if todo and log:
        log(
            f"training {len(todo)} run(s), {workers} at a time: {', '.join(Path(jobs[k][0]).name for k in todo)}"
        )
    if workers > 1 and len(todo) > 1:
        with ProcessPoolExecutor(min(workers, len(todo)), mp_context=get_context("spawn")) as pool:
            list(pool.map(_train_job, [jobs[k] for k in todo]))
    else:
        for k in todo:
            _train_job(jobs[k])
    if not all(run_finished(Path(j[0]), cfg) for j in jobs.values()):
        return None
    kept = []
    for k in sorted(jobs):
        run, cond, _, seed = jobs[k]
        agent, buffer = train_from_scratch(Path(run), cond, cfg, seed, log=None)
        d = ReplayBuffer(OBS_DIM, ACT_DIM, cfg.keep)
        d.add_batch(buffer.last(cfg.keep))
        name = "walking" if k < 0 else cond.name
        kept.append(Behavior(name, agent, d, "nominal" if k < 0 else cond.name))
    walking, behaviors = kept[0], kept[1:]
    scores = {
        b.name: json.loads(
            (Path(jobs[k][0]).parent / f"{Path(jobs[k][0]).name}_best" / "score.json").read_text()
        )
        for k, b in zip(sorted(jobs), kept, strict=True)
    }
    info = {
        "budget": {
            "steps": cfg.steps,
            "keep": cfg.keep,
            "episode_steps": cfg.episode_length,
            "from_scratch": True,
            "sac": asdict(cfg.sac),
            "paper": {
                "behavior_steps": 250_000 if suite_name == "stiffness" else 50_000,
                "utd": 20,
                "keep": 40_000,
            },
        },
        "scores": scores,
        "setup": cfg.setup,
        "spring_reference": cfg.spring_reference,
        "command": " ".join(shlex.quote(a) for a in sys.argv),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    bset = BehaviorSet(suite_name, behaviors, info, walking)
    bset.save(out)
    return bset
