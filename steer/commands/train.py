"""``steer train``: train the STEER state policy on a collected (and relabeled) LeRobot dataset.

``--labels dense`` (default) trains on the per-frame instructions written by ``steer relabel`` ("grasp the pink
cup from the side", "lift the pink cup", ...): the steerable STEER policy. ``--labels original`` trains the
same network on each episode's coarse task ("pick pink cup"): the RT-1-style baseline. Episodes are split into
training and validation sets; the checkpoint directory receives, every ``--save-every`` steps and at the end:

- ``model.safetensors`` (weights, config in the metadata), ``config.json``, ``embeddings.safetensors``
  (MiniLM embeddings of the instruction vocabulary and object names): what ``steer.load_policy(CKPT)`` reads;
- ``train_state.pt``: optimizer, RNG states and history, for ``--resume``;
- ``training_curve.png`` and ``train_log.json`` (losses, validation metrics incl. termination precision and
  recall, throughput).

``--config FILE`` reads the options from a YAML file (``option_name: value`` lines); flags given as well
override it. The shipped checkpoints' recipe is in ``recipes/`` (one file per stage of
``scripts/train_default_policies.sh``). Every file is written to a temporary name and moved into place, so an
interrupted run leaves the last complete checkpoint. Ctrl-C or SIGTERM saves after the current step.
``--resume`` continues a run to the same result as an uninterrupted one with the same options.

Examples::

    steer collect --episodes 16 --workers 2 --out data/sim --seed 1
    steer relabel data/sim data/sim_steer
    steer train --dataset data/sim_steer --out ckpt/steer --steps 3000
    steer train --dataset data/sim_steer --out ckpt/rt1 --labels original --steps 3000
    steer train --dataset data/sim_steer --out ckpt/steer --steps 3000 --resume
    steer train --config recipes/steer_stage1.yaml --dataset data/sim_steer --out ckpt/steer
    steer train --dataset data/more_steer --out ckpt/more --init steer/assets/policies/steer --lr 3e-4

Exit status: 0 on success (also after Ctrl-C, once the checkpoint is saved), 143 after SIGTERM (saved
too), 1 when the dataset or the resume state is unusable (the message names the problem and the fix), 2 on
an option out of its range, a bad ``--config`` file, or an ``--init`` checkpoint that is missing or trained
with other labels or features; nothing is written then.
"""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from steer.policies.steer_policy.train_config import add_options

    p = subparsers.add_parser(
        "train",
        help="train the language-conditioned STEER policy (or the coarse-label baseline)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", metavar="YAML", help="read the options from this file (flags override it)")
    add_options(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run(args: argparse.Namespace) -> int:
    import signal
    import sys
    from pathlib import Path

    from steer.policies.steer_policy.errors import PolicyError, TrainingConfigError
    from steer.policies.steer_policy.train_config import as_flags, config_from

    try:
        cfg = config_from(args)
    except TrainingConfigError as exc:
        print(f"steer train: error: {as_flags(exc)}", file=sys.stderr)
        return 2
    from steer.policies.steer_policy.training import train

    try:
        result = train(cfg, progress=not args.no_progress, log=lambda s: print(s, file=sys.stderr))
    except TrainingConfigError as exc:
        print(f"steer train: error: {as_flags(exc)}", file=sys.stderr)
        return 2
    except PolicyError as exc:
        print(f"steer train: error: {exc}", file=sys.stderr)
        return 1
    h = result.history
    first = h["train"][0] if h["train"] else float("nan")
    last = sum(h["train"][-50:]) / max(1, len(h["train"][-50:]))
    print(f"checkpoint: {result.out}")
    print(
        f"steps: {result.steps}   {result.steps_per_second:.1f} steps/s   time: {result.seconds:.1f} s"
        + ("   (interrupted; --resume continues)" if result.interrupted else "")
    )
    print(f"train loss: first step {first:.3f}, last 50 steps {last:.3f}")
    val = [v for v in h["val"] if "loss" in v]
    if val:
        v = val[-1]
        print(
            f"validation @ {v['step']}: loss {v['loss']:.3f}  arm acc(+-1 bin) {v['arm_acc_1bin']:.3f}  "
            f"gripper acc {v['gripper_acc']:.3f}  done precision {v['done_precision']:.2f} "
            f"recall {v['done_recall']:.2f}" + (f"  ({v['samples']:,} samples)" if "samples" in v else "")
        )
    print(f"curve: {Path(result.out) / 'training_curve.png'}")
    if result.stop_signal == signal.SIGTERM:  # saved and resumable, but stopped: say so to the supervisor
        return 128 + signal.SIGTERM
    return 0
