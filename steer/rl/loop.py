"""Online SAC training on a Gymnasium-style env, with periodic checkpoints and resume.

A run directory holds ``agent.safetensors/.json`` (weights, Adam moments, generator state), ``buffer.*`` (the
online replay buffer) and ``loop.json`` (steps done, episode statistics, the numpy RNG state). Resuming loads
all three and continues from the saved step; the episode that was in flight restarts from ``reset`` (MuJoCo
state is not saved), everything else continues where it stopped.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from steer.rl.buffer import ReplayBuffer, sample_symmetric
from steer.rl.checkpoint import atomic_write_bytes, load_checkpoint, save_checkpoint
from steer.rl.errors import CheckpointError
from steer.rl.sac import SAC
from steer_common.memory import keep_freed_memory


class Env(Protocol):
    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]: ...

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]: ...


@dataclass
class LoopConfig:
    """Budget of one online run."""

    steps: int = 10_000  # environment steps
    start_steps: int = 1_000  # uniform random actions first (skipped when there is prior data)
    buffer_capacity: int = 100_000
    checkpoint_every: int = 5_000
    log_every: int = 1_000
    seed: int = 0


@dataclass
class LoopStats:
    """What a run has done so far (saved in ``loop.json``)."""

    step: int = 0
    episodes: int = 0
    falls: int = 0
    returns: list[float] = field(default_factory=list)  # finished episodes' returns
    lengths: list[int] = field(default_factory=list)
    wall_s: float = 0.0


def save_run(
    directory: Path, agent: SAC, buffer: ReplayBuffer, stats: LoopStats, rng: np.random.Generator
) -> None:
    """Checkpoint a run: agent, buffer, then ``loop.json`` last (its presence marks a complete checkpoint)."""
    agent.save(directory, "agent")
    arrays, meta = buffer.state()
    save_checkpoint(directory, "buffer", arrays, meta)
    loop = {"stats": asdict(stats), "rng": rng.bit_generator.state}
    atomic_write_bytes(directory / "loop.json", json.dumps(loop).encode())


def load_run(directory: Path) -> tuple[SAC, ReplayBuffer, LoopStats, np.random.Generator]:
    """Load what :func:`save_run` wrote.

    Raises:
        CheckpointError: the directory lacks a complete checkpoint.
    """
    path = directory / "loop.json"
    if not path.is_file():
        raise CheckpointError(f"no resumable run in {directory} (no loop.json)")
    loop = json.loads(path.read_text())
    agent = SAC.load(directory, "agent")
    arrays, meta = load_checkpoint(directory, "buffer")
    buffer = ReplayBuffer.from_state(arrays, meta)
    rng = np.random.default_rng()
    rng.bit_generator.state = loop["rng"]
    return agent, buffer, LoopStats(**loop["stats"]), rng


def train_online(
    env: Env,
    agent: SAC,
    config: LoopConfig,
    run_dir: str | Path | None = None,
    prior: ReplayBuffer | None = None,
    resume: bool = False,
    log: Callable[[str], None] | None = print,
    buffer: ReplayBuffer | None = None,
) -> tuple[SAC, ReplayBuffer, LoopStats]:
    """Train ``agent`` online for ``config.steps`` environment steps in total (counting resumed ones).

    With ``prior`` (a buffer of earlier data) each minibatch is half prior, half online (RLPD) and no random
    warm-up is done. ``agent.config.utd`` critic steps are taken per environment step. With ``run_dir`` the run
    is checkpointed every ``checkpoint_every`` steps and at the end; ``resume=True`` continues a checkpoint
    there (the agent passed in is replaced by the saved one).
    """
    run = Path(run_dir) if run_dir is not None else None
    if resume and run is not None and (run / "loop.json").is_file():
        agent, buffer, stats, rng = load_run(run)
        if log:
            log(f"resumed {run} at step {stats.step}")
    else:
        buffer = buffer or ReplayBuffer(agent.obs_dim, agent.act_dim, config.buffer_capacity)
        stats, rng = LoopStats(), np.random.default_rng(config.seed)
    cfg = agent.config
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    ep_ret, ep_len = 0.0, 0
    warm = 0 if prior is not None and len(prior) else config.start_steps
    t0 = time.perf_counter() - stats.wall_s
    keep_freed_memory()  # each update frees what the next allocates again: keep it mapped (about 25% faster)
    while stats.step < config.steps:
        action = rng.uniform(-1, 1, agent.act_dim).astype(np.float32) if stats.step < warm else agent.act(obs)
        nxt, rew, term, trunc, _ = env.step(action)
        buffer.add(obs, action, rew, nxt, term)
        obs, ep_ret, ep_len = nxt, ep_ret + rew, ep_len + 1
        stats.step += 1
        if term or trunc:
            stats.episodes += 1
            stats.falls += int(term)
            stats.returns.append(round(ep_ret, 3))
            stats.lengths.append(ep_len)
            obs, _ = env.reset()
            ep_ret, ep_len = 0.0, 0
        if stats.step >= warm and len(buffer) >= cfg.batch_size:
            agent.update([sample_symmetric(buffer, prior, cfg.batch_size, rng) for _ in range(cfg.utd)])
        stats.wall_s = time.perf_counter() - t0
        if log and stats.step % config.log_every == 0:
            recent = stats.returns[-10:]
            log(
                f"step {stats.step}: episodes {stats.episodes}, falls {stats.falls}, "
                f"return(last10) {np.mean(recent) if recent else float('nan'):.2f}, "
                f"len {np.mean(stats.lengths[-10:]) if recent else 0:.0f}, alpha {agent.temperature:.3f}, "
                f"{stats.step / max(stats.wall_s, 1e-9):.0f} steps/s"
            )
        if run is not None and stats.step % config.checkpoint_every == 0:
            save_run(run, agent, buffer, stats, rng)
    if run is not None:
        save_run(run, agent, buffer, stats, rng)
    return agent, buffer, stats


def evaluate(
    env: Env, agent: SAC, episodes: int = 3, seed: int = 0, deterministic: bool = True
) -> dict[str, Any]:
    """Mean return, length and distance (``info['distance']`` where the env reports it) over ``episodes``."""
    rets, lens, dists = [], [], []
    for e in range(episodes):
        obs, info = env.reset(seed=seed + e)
        done, ret, n = False, 0.0, 0
        while not done:
            obs, r, term, trunc, info = env.step(agent.act(obs, deterministic))
            ret, n, done = ret + r, n + 1, term or trunc
        rets.append(ret)
        lens.append(n)
        dists.append(float(info.get("distance", np.nan)))
    return {"return": float(np.mean(rets)), "length": float(np.mean(lens)), "distance": float(np.mean(dists))}
