"""Benchmark: STEER policy inference latency per step, training throughput, and the default training's wall-clock.

    python bench/policy.py [--policy CKPT] [--dataset DIR] [--steps 200] [--calls 300]

- **Inference** (target at most 2 ms per step): ``done`` + ``act`` on a live ``TabletopEnv`` observation,
  batch 1, one torch thread (they share one forward), beside the simulator's own control step measured in the
  same run (the ratio says how much of a rollout step the policy costs), and the network's forward pass with
  the instruction- and name-only part computed once per primitive (as the policy does) beside recomputing it
  every step, and with the encoder layers' fused kernel called directly (as the model does at inference)
  beside going through ``TransformerEncoderLayer.forward``, each pair timed alternately in the same run.
- **Training throughput**: optimizer steps/s of ``steer train``'s loop at the default batch size on
  ``--dataset`` (a relabeled dataset; default: the shipped checkpoint's record of its training run when the
  dataset is absent), beside a forward-only pass over the same batches (the backward + optimizer overhead),
  and the loss alone (what the loop computes) beside the loss with the accuracies validation logs, and the
  loop on one torch thread beside two threads with LayerNorm's backward on one (the same weights,
  ``steer train --threads 2 --reduce-threads 1``), in alternate blocks of 50 steps.
- **Default training wall-clock** (target at most 20 minutes on 2 cores): read from the shipped
  checkpoint's ``train_log.json`` (``steps_per_second`` and ``seconds`` of the run that produced it, plus,
  for a warm start, ``init_steps`` and ``init_seconds`` of the runs before it), and projected from this run's
  throughput for the default step count.

Prints the machine it ran on; the load average matters on shared machines.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from steer_common.machine import describe_machine  # noqa: E402


def _median_ms(fn, n: int) -> float:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return 1e3 * statistics.median(out)


def _paired_median_ms(fn_a, fn_b, n: int) -> tuple[float, float]:
    """Median milliseconds of ``fn_a`` and ``fn_b`` timed alternately, so both see the same machine load."""
    a, b = [], []
    for _ in range(n):
        for fn, out in ((fn_a, a), (fn_b, b)):
            t = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t)
    return 1e3 * statistics.median(a), 1e3 * statistics.median(b)


def bench_inference(policy_dir: Path, calls: int) -> None:
    import numpy as np
    import torch

    torch.set_num_threads(1)
    import steer
    from sim_scenes.tabletop import TabletopEnv, scene_config

    policy = steer.load_policy(policy_dir)
    env = TabletopEnv(scene_config("tabletop"))
    obs = env.reset(seed=0)
    instruction = "grasp the pink cup from the side"
    for _ in range(20):
        policy.done(dict(obs), instruction)
        policy.act(obs, instruction)

    def one_step() -> None:
        o = dict(obs)  # a new observation object each step, as in a rollout (no cached forward)
        policy.done(o, instruction)
        policy.act(o, instruction)

    policy_ms = _median_ms(one_step, calls)
    zero = np.zeros(7)
    env_ms = _median_ms(lambda: env.step(zero), min(calls, 100))
    print(f"inference: {policy_ms:.2f} ms per step (done + act, batch 1, 1 thread; target <= 2 ms)")
    print(
        f"  simulator control step (same run): {env_ms:.2f} ms; policy / simulator = {policy_ms / env_ms:.3f}"
    )
    # The network alone, with the primitive's instruction- and name-only part reused (what the policy does)
    # and recomputed at every step.
    from steer.policies.steer_policy.features import observation_arrays, token_features

    state, objects, names = observation_arrays(obs)
    robot_np, objects_np = token_features(state, objects, policy.config.midline_y)
    robot, objs = torch.from_numpy(robot_np), torch.from_numpy(objects_np)
    names_t = torch.from_numpy(policy.embedder.embed(names))
    instr_t = torch.from_numpy(policy.embedder.embed([instruction]))
    model = policy.model
    with torch.inference_mode():
        cond = model.condition(names_t, instr_t)
        reused_ms, every_ms = _paired_median_ms(
            lambda: model(robot, objs, None, None, conditioning=cond),
            lambda: model(robot, objs, names_t, instr_t),
            calls,
        )
    print(
        f"  network forward: {reused_ms:.2f} ms with the primitive's conditioning reused, {every_ms:.2f} ms "
        f"recomputing it every step; ratio {every_ms / reused_ms:.2f}"
    )

    # The encoder layers' fused kernel called directly (what the model does at inference)
    # and through TransformerEncoderLayer.forward, which checks its fast-path conditions first.
    def through_module():
        model._fusable = False
        try:
            model(robot, objs, None, None, conditioning=cond)
        finally:
            model._fusable = True

    with torch.inference_mode():
        direct_ms, module_ms = _paired_median_ms(
            lambda: model(robot, objs, None, None, conditioning=cond), through_module, calls
        )
    print(
        f"  network forward: {direct_ms:.2f} ms with the encoder kernel called directly, {module_ms:.2f} ms "
        f"through TransformerEncoderLayer.forward; ratio {module_ms / direct_ms:.2f}"
    )


def bench_training(dataset: Path, steps: int) -> float:
    import torch

    from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.data import action_range, load_training_data
    from steer.policies.steer_policy.embeddings import TextEmbedder
    from steer.policies.steer_policy.losses import TrainingTensors, compute_loss
    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicyModel
    from steer.policies.steer_policy.threads import layer_norm_backward_threads, torch_threads
    from steer.policies.steer_policy.train_config import TrainConfig
    from steer_common.memory import keep_freed_memory

    cfg = TrainConfig(dataset=dataset, out=Path(tempfile.mkdtemp()))
    data = load_training_data(dataset, "dense")
    low, high = action_range(data.actions)
    pcfg = SteerPolicyConfig.from_dict(cfg.policy.to_dict() | {"action_low": low, "action_high": high})
    emb = TextEmbedder()
    t = TrainingTensors(data, pcfg, emb.embed(data.vocabulary))
    names = torch.from_numpy(emb.embed(data.object_names))
    model = SteerPolicyModel(pcfg)
    model.set_normalization(data.robot, data.objects)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, foreach=True)
    gen = torch.Generator().manual_seed(0)
    batches = [torch.randint(0, t.frame.numel(), (cfg.batch_size,), generator=gen) for _ in range(steps)]

    def train_step(idx) -> None:  # as steer train's loop, less its augmentations
        loss, _ = compute_loss(model, t, names, idx, details=False)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()

    model.train()
    keep_freed_memory()  # as steer train does before its loop
    t0 = time.perf_counter()
    for idx in batches:
        train_step(idx)
    train_sps = steps / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    with torch.no_grad():
        for idx in batches:
            compute_loss(model, t, names, idx)
    fwd_sps = steps / (time.perf_counter() - t0)
    print(
        f"training: {train_sps:.1f} steps/s at batch {cfg.batch_size} ({train_sps * cfg.batch_size:,.0f} samples/s, "
        f"torch threads {torch.get_num_threads()}); forward only (same batches): {fwd_sps:.1f} steps/s, "
        f"ratio {train_sps / fwd_sps:.2f}"
    )
    # The loss alone (what steer train's loop asks for) beside the loss with the accuracies
    # validation logs, timed alternately on the same batch.
    with torch.no_grad():
        lean_ms, detailed_ms = _paired_median_ms(
            lambda: compute_loss(model, t, names, batches[0], details=False),
            lambda: compute_loss(model, t, names, batches[0]),
            steps,
        )
    print(
        f"  loss: {lean_ms:.2f} ms alone, {detailed_ms:.2f} ms with the accuracies; "
        f"{detailed_ms - lean_ms:.2f} ms a step saved, ratio {detailed_ms / lean_ms:.3f}"
    )
    # The weights of a one-thread run, trained on one thread and on two with LayerNorm's backward on one
    # (steer train --threads 2 --reduce-threads 1; .threads): blocks of 50 steps of the loop, alternately, each
    # after 5 untimed steps (switching the count costs the first steps after it: 10-step blocks measured 0.92).
    threads = torch.get_num_threads()
    hooks = layer_norm_backward_threads(model, 1)  # on one thread a no-op, so the two differ only in threads

    def block(n: int) -> float:
        with torch_threads(n):
            for i in range(55):
                if i == 5:
                    t0 = time.perf_counter()
                train_step(batches[i % len(batches)])
        return 50 / (time.perf_counter() - t0)

    one, two = [], []
    for _ in range(max(2, steps // 100)):
        one.append(block(1))
        two.append(block(2))
    for h in hooks:
        h.remove()
    one_sps, two_sps = statistics.median(one), statistics.median(two)
    print(
        f"  one-thread weights: {one_sps:.1f} steps/s on 1 thread, {two_sps:.1f} on 2 with LayerNorm's backward "
        f"on 1 (--reduce-threads 1), ratio {two_sps / one_sps:.2f} (median of {len(one)} blocks of 50 each; "
        f"torch threads back to {threads})"
    )
    return train_sps


def main() -> int:
    from steer import DEFAULT_POLICY

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--policy", type=Path, default=DEFAULT_POLICY, help="checkpoint (default: the shipped one)"
    )
    ap.add_argument("--dataset", type=Path, default=None, help="relabeled dataset for the throughput run")
    ap.add_argument("--steps", type=int, default=200, help="training steps to time (default 200)")
    ap.add_argument("--calls", type=int, default=300, help="inference calls to time (default 300)")
    args = ap.parse_args()
    print(f"machine: {describe_machine()}")
    if not (args.policy / "model.safetensors").is_file():
        print(f"no checkpoint at {args.policy}; train one (docs/policy.md) or pass --policy", file=sys.stderr)
        return 1
    bench_inference(args.policy, args.calls)
    log_path = args.policy / "train_log.json"
    record = json.loads(log_path.read_text()) if log_path.is_file() else {}
    default_steps = int(record.get("steps", 0)) or None
    sps = None
    if args.dataset is not None:
        sps = bench_training(args.dataset, args.steps)
    if record:
        wall = record.get("seconds")
        wall_s = f"{wall / 60:.1f} min" if wall else "not recorded"
        line = (
            f"default training run (from {log_path}): {default_steps} steps at "
            f"{record.get('steps_per_second', float('nan')):.1f} steps/s, wall-clock {wall_s}"
        )
        if record.get("init_seconds"):  # a warm start: what produced its starting checkpoint counts too
            total = (wall or 0.0) + record["init_seconds"]
            line += (
                f", continuing a checkpoint trained {record['init_steps']} steps in "
                f"{record['init_seconds'] / 60:.1f} min: {total / 60:.1f} min in all"
            )
        print(line + " (target <= 20 min)")
    if sps and default_steps:
        print(
            f"  projected from this run's throughput: {default_steps / sps / 60:.1f} min for {default_steps} steps"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
