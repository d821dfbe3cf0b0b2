"""Benchmark ROAM's per-step costs, each beside its baseline measured in the same run.

    python bench/roam.py [--behaviors 9] [--steps 2000] [--updates 50] [--threads 1]

Printed, all measured in this process on this machine:

* selection overhead per step for ``--behaviors`` behaviors (target <= 0.5 ms): the stacked forward in numpy
  (:class:`steer.roam.selection.FastValues`, what deployment uses), the same in torch
  (:class:`steer.roam.selection.BehaviorStack`: all actors, then all behaviors' critics, one batched call each),
  both with softmax and sampling, beside a loop calling each behavior's own ``SAC.values``;
* environment control steps/s of :class:`sim_scenes.quadruped.QuadrupedEnv` (25 physics steps, PD
  interpolation, observation, reward) beside raw ``mj_step`` calls/s on the same model (and the control-step
  rate that raw rate would give, /25);
* learner critic updates/s of the batched 10-critic LayerNorm ensemble (one wide GEMM for the shared first
  layer, one ``baddbmm`` per later layer) beside the same update written as a loop over 10 ordinary
  ``nn.Sequential`` critics, and full ``SAC.update`` calls/s (critic + actor + temperature), at RLPD's size
  (2x256, batch 256) and at the behaviors' CPU-budget width (2x128, batch 128).

Networks are untrained (timing does not depend on the weights); the selection uses the shipped behaviors'
architecture (2x128 actors, 2 critics each) unless ``--hidden``/``--critics`` say otherwise.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from steer_common.machine import describe_machine

# this file is named like the package it measures: keep its folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]


def _rate(fn, n: int, warm: int = 5) -> float:
    """Calls of ``fn`` per second over ``n`` calls, after ``warm`` untimed ones."""
    for _ in range(warm):
        fn()
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - t)


def bench_selection(
    n_behaviors: int, hidden: tuple[int, ...], critics: int, n: int
) -> tuple[float, float, float]:
    """(stacked numpy ms/step, stacked torch ms/step, per-behavior torch loop ms/step)."""
    import torch

    from steer.rl.sac import SAC, SACConfig
    from steer.roam.selection import BehaviorStack, FastValues, softmax_probs

    cfg = SACConfig(hidden=hidden, n_critics=critics, n_min=min(2, critics))
    agents = [SAC(44, 12, cfg, seed=i) for i in range(n_behaviors)]
    for a in agents:
        a.critic.eval()
    stack = BehaviorStack(agents)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal(44).astype(np.float32)

    fast = FastValues(stack)

    def stacked_numpy() -> None:  # what run_life uses
        fast.select(obs)

    def stacked_torch() -> None:
        p = softmax_probs(stack.values(obs)[:, 0])
        rng.choice(n_behaviors, p=p)

    def loop() -> None:
        with torch.no_grad():
            o = torch.as_tensor(obs)[None]
            v = torch.stack([a.values(o)[0] for a in agents])
        rng.choice(n_behaviors, p=softmax_probs(v))

    return 1e3 / _rate(stacked_numpy, n), 1e3 / _rate(stacked_torch, n), 1e3 / _rate(loop, max(n // 4, 20))


def bench_env(steps: int) -> tuple[float, float, int]:
    """(control steps/s, raw mj_step/s, physics steps per control step)."""
    from sim_scenes.quadruped import QuadrupedConfig, QuadrupedEnv, raw_step_rate

    env = QuadrupedEnv(QuadrupedConfig(max_episode_steps=0))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (steps, 12))
    i = [0]

    def step() -> None:
        _, _, term, _, _ = env.step(actions[i[0] % steps])
        i[0] += 1
        if term:
            env.recover()

    ctrl = _rate(step, steps)
    env.reset(seed=0)
    raw = raw_step_rate(env, steps * 5)
    return ctrl, raw, env.n_sub


def bench_learner(n: int, critics: int = 10, hidden: tuple[int, ...] = (256, 256), batch: int = 256):
    """(batched critic updates/s, per-critic loop updates/s, full SAC.update calls/s)."""
    import torch
    import torch.nn.functional as F

    from steer.rl.buffer import ReplayBuffer
    from steer.rl.sac import SAC, SACConfig
    from steer_common.memory import keep_freed_memory

    keep_freed_memory()  # as the learners' loops do (steer.rl.loop.train_online, ROAM's fine-tuning and lives)

    rng = np.random.default_rng(0)
    buf = ReplayBuffer(44, 12, 4096)
    for _ in range(4096):
        buf.add(
            rng.standard_normal(44), rng.uniform(-1, 1, 12), rng.standard_normal(), rng.standard_normal(44), 0
        )
    cfg = SACConfig(hidden=hidden, n_critics=critics, n_min=2, batch_size=batch)
    agent = SAC(44, 12, cfg)

    def batched() -> None:  # one critic step exactly as SAC.update takes it
        loss, _ = agent.bellman_loss(buf.sample(batch, rng))
        agent.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        agent.critic_opt.step()
        agent._soft_update()

    mods = torch.nn.ModuleList(agent.critic.member_modules())
    targets = torch.nn.ModuleList(agent.critic_target.member_modules()).requires_grad_(False)
    opt = torch.optim.Adam(mods.parameters(), lr=cfg.critic_lr)
    gen = torch.Generator().manual_seed(0)

    def per_critic() -> None:  # the same step, written as a loop over ordinary critic modules
        b = buf.sample(batch, rng)
        obs, act, rew = (torch.as_tensor(x) for x in (b.obs, b.act, b.rew))
        nxt, term = torch.as_tensor(b.next_obs), torch.as_tensor(b.terminal)
        with torch.no_grad():
            na, nlp = agent.policy(nxt)
            sub = torch.randperm(critics, generator=gen)[:2].tolist()
            x = torch.cat([nxt, na], -1)
            tq = torch.stack([targets[k](x)[:, 0] for k in sub]).min(0).values - agent.log_alpha.exp() * nlp
            y = rew + cfg.gamma * (1 - term) * tq
        x = torch.cat([obs, act], -1)
        loss = sum(F.mse_loss(m(x)[:, 0], y) for m in mods) / critics
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        with torch.no_grad():
            for p, tp in zip(mods.parameters(), targets.parameters(), strict=True):
                tp.lerp_(p, cfg.tau)

    def full() -> None:
        agent.update([buf.sample(batch, rng)])

    return _rate(batched, n), _rate(per_critic, n), _rate(full, n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--behaviors", type=int, default=9)
    ap.add_argument("--hidden", type=int, nargs="+", default=[128, 128], help="selection nets' hidden widths")
    ap.add_argument("--critics", type=int, default=2, help="critics per behavior for the selection")
    ap.add_argument("--selections", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=2000, help="env control steps")
    ap.add_argument("--updates", type=int, default=50, help="learner updates per variant")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    print(f"machine: {describe_machine()}")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s)")
    s_ms, t_ms, loop_ms = bench_selection(args.behaviors, tuple(args.hidden), args.critics, args.selections)
    print(
        f"selection, {args.behaviors} behaviors ({'x'.join(map(str, args.hidden))}, {args.critics} critics, "
        f"5 actions, incl. softmax + sampling): stacked numpy {s_ms:.3f} ms/step (used by deploy), stacked torch "
        f"{t_ms:.3f} ms, per-behavior torch loop {loop_ms:.3f} ms ({loop_ms / s_ms:.1f}x the numpy stack); "
        f"target <= 0.5 ms: {'met' if s_ms <= 0.5 else 'NOT met'}"
    )
    ctrl, raw, n_sub = bench_env(args.steps)
    print(
        f"env: {ctrl:,.0f} control steps/s (20 Hz, {n_sub} physics steps each) = {ctrl * n_sub:,.0f} physics "
        f"steps/s; raw mj_step {raw:,.0f}/s (= {raw / n_sub:,.0f} control steps/s); env at "
        f"{ctrl * n_sub / raw:.0%} of raw"
    )
    for width, batch in ((256, 256), (128, 128)):  # RLPD's size, then the CPU-budget size of the behaviors
        b, loop, full = bench_learner(args.updates, 10, (width, width), batch)
        print(
            f"learner (10 LayerNorm critics 2x{width}, batch {batch}): batched ensemble {b:.1f} critic updates/s, "
            f"per-critic loop {loop:.1f}/s ({b / loop:.2f}x); full SAC.update (critic+actor+temperature) "
            f"{full:.1f}/s"
        )
    print(f"machine after: {describe_machine()}")


if __name__ == "__main__":
    main()
