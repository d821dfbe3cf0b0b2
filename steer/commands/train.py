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

Every file is written to a temporary name and moved into place, so an interrupted run leaves the last complete
checkpoint. Ctrl-C or SIGTERM saves after the current step. ``--resume`` continues a run to the same result as an
uninterrupted one with the same options.

Examples::

    steer collect --episodes 16 --workers 2 --out data/sim --seed 1
    steer relabel data/sim data/sim_steer
    steer train --dataset data/sim_steer --out ckpt/steer --steps 3000 --seed 0
    steer train --dataset data/sim_steer --out ckpt/rt1 --labels original --steps 3000 --seed 0
    steer train --dataset data/sim_steer --out ckpt/steer --steps 3000 --seed 0 --resume
    steer train --dataset data/sim_steer data/rollin_steer --out ckpt/dagger --steps 5000   # aggregated
    steer train --dataset data/more_steer --out ckpt/more --init steer/assets/policies/steer --lr 3e-4

Exit status: 0 on success (also after Ctrl-C, once the checkpoint is saved), 143 after SIGTERM (saved
too), 1 when the dataset or the resume state is unusable (the message names the problem and the fix), 2 on
an option out of range (``--midline-y`` not a number, ``--arm-modes`` or ``--chunk`` below 1, ``--chunk``
with ``--arm-modes``, a negative ``--chunk-decay``, ``--balance`` outside [0, 1], ``--ema-decay`` outside
[0, 1), ``--close-radius`` outside [0, 0.05], ``--close-threshold`` or ``--name-swap`` outside [0, 1], a
negative ``--val-samples``, ``--side-code``, ``--name-match`` or ``--pointer-loss``, an ``--init`` checkpoint
that is missing or trained with other labels or feature/head options); nothing is written then.
"""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "train",
        help="train the language-conditioned STEER policy (or the coarse-label baseline)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--dataset",
        required=True,
        nargs="+",
        metavar="DIR",
        help="LeRobot v3 dataset root; several train as one (e.g. the demonstrations plus a roll-in "
        "collection, DAgger-style); they must record the same objects",
    )
    p.add_argument("--out", required=True, metavar="CKPT", help="checkpoint directory to write")
    p.add_argument(
        "--labels",
        choices=("dense", "original"),
        default="dense",
        help="dense relabeled instructions (STEER, default) or the original coarse task (baseline)",
    )
    p.add_argument("--steps", type=int, default=3000, help="optimizer steps in total (default 3000)")
    p.add_argument("--seed", type=int, default=0, help="seed of split, init, sampling, dropout (default 0)")
    p.add_argument("--resume", action="store_true", help="continue the run saved in --out")
    p.add_argument(
        "--init",
        metavar="CKPT",
        default=None,
        help="warm start from this checkpoint's weights, action bins and normalization (e.g. a shipped "
        "policy continued on new demonstrations); its --labels and feature/head options must match",
    )
    p.add_argument("--batch-size", type=int, default=128, help="samples per step (default 128)")
    p.add_argument("--lr", type=float, default=1e-3, help="peak learning rate (default 1e-3)")
    p.add_argument("--val-fraction", type=float, default=0.15, help="episodes held out (default 0.15)")
    p.add_argument("--eval-every", type=int, default=250, help="validation interval in steps (default 250)")
    p.add_argument(
        "--val-samples",
        type=int,
        default=5000,
        metavar="N",
        help="validate on a fixed subset of N validation samples until the last step, which uses all of "
        "them (default 5000; 0: all of them every time; the trained weights are the same either way)",
    )
    p.add_argument("--save-every", type=int, default=500, help="checkpoint interval in steps (default 500)")
    p.add_argument(
        "--name-augment",
        type=float,
        default=0.3,
        metavar="P",
        help="probability of naming the object by a paraphrase ('mug', 'pink object') in a training "
        "instruction: entity-level augmentation (default 0.3; 0 turns it off)",
    )
    p.add_argument(
        "--side-augment",
        type=float,
        default=0.5,
        metavar="P",
        help="probability of giving a grasp instruction that names its side ('from the left side', "
        "relabeled with --name-sides) as the plain 'from the side' (default 0.5; no effect on other data)",
    )
    p.add_argument(
        "--name-swap",
        type=float,
        default=0.0,
        metavar="P",
        help="probability of renaming a training sample's objects to made-up names ('orange bottle'): the "
        "one its instruction acts on in the instruction and its token alike, the others in their tokens, so "
        "the policy finds an object it was never shown by its name (default 0: off)",
    )
    p.add_argument(
        "--pointer-loss",
        type=float,
        default=0.0,
        metavar="W",
        help="weight of a cross-entropy term teaching the network's target pointer which object each "
        "instruction acts on (e.g. 1.0 with --name-swap; default 0: off)",
    )
    p.add_argument(
        "--side-code",
        type=float,
        default=0.0,
        metavar="C",
        help="give the side an instruction names ('from the left side') a direction of its own, of length "
        "C, in the instruction embedding, which MiniLM hardly changes between left and right (e.g. 1.0; "
        "default 0: none; with --init, 0 keeps the warm start's)",
    )
    p.add_argument(
        "--name-match",
        type=float,
        default=0.0,
        metavar="S",
        help="add the sentence encoder's similarity of the instruction and each object name, times a "
        "learned scale starting at S, to the target pointer, so it finds objects by names never trained on "
        "(e.g. 10; default 0: none; with --init, 0 keeps the warm start's)",
    )
    p.add_argument(
        "--close-threshold",
        type=float,
        default=None,
        metavar="P",
        help="gripper-close probability above which the trained policy closes an open gripper, saved in "
        "the checkpoint (inference only; default: 0.05, or with --init the warm start's; the shipped "
        "checkpoints, trained with --close-radius, use 0.6)",
    )
    p.add_argument(
        "--ema-decay",
        type=float,
        default=0.0,
        metavar="D",
        help="keep an exponential moving average of the weights (decay D per step, e.g. 0.999) and save "
        "and validate the average (default 0: off)",
    )
    p.add_argument(
        "--balance",
        type=float,
        default=0.0,
        metavar="A",
        help="draw training samples with probability count(kind)**-A, where a kind is the instruction "
        "without its object ('reorient the {obj} to be vertical'): 0 samples frames uniformly (default), 1 "
        "gives every kind the same share",
    )
    p.add_argument(
        "--close-radius",
        type=float,
        default=0.0,
        metavar="M",
        help="also label 'close' the open frames just before each demonstrated close whose hand is within M "
        "metres (and 0.1 rad) of where the demonstrator closed, e.g. 0.012: at the grasp pose the recorded "
        "labels say 'open' a step away from 'close' (default 0: the recorded labels)",
    )
    p.add_argument(
        "--midline-y",
        default="0.0",
        metavar="Y|none",
        help="world y of the robot's midline, for the object side feature (which way a side grasp comes "
        "from depends on it); default 0.0, the base of our tabletop scenes; 'none' leaves the feature out",
    )
    p.add_argument(
        "--bearing",
        action="store_true",
        help="add each object's bearing from the robot's base (a horizontal unit vector) to its features: "
        "the yaw of side and diagonal grasps follows from it (off by default)",
    )
    p.add_argument(
        "--arm-modes",
        type=int,
        default=1,
        metavar="K",
        help="components of the arm action head: 1 (default) is one bin distribution per dimension; K > 1 "
        "a mixture of K joint ones, so that two different motions are not averaged into one",
    )
    p.add_argument(
        "--chunk",
        type=int,
        default=1,
        metavar="H",
        help="action chunking: predict the current and the next H-1 arm actions of the instruction and act "
        "on the temporal ensemble of the last H predictions (default 1: the current action only)",
    )
    p.add_argument(
        "--chunk-decay",
        type=float,
        default=0.25,
        metavar="K",
        help="with --chunk: a prediction made n steps ago weighs exp(-K*n) in the temporal ensemble "
        "(default 0.25; 0 weighs all equally)",
    )
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    p.add_argument(
        "--reduce-threads",
        type=int,
        default=0,
        metavar="N",
        help="run LayerNorm's backward, the one kernel whose sums depend on the thread count, on N threads and "
        "the rest on --threads: --threads 2 --reduce-threads 1 trains the weights of a --threads 1 run bit for "
        "bit, faster (the recipe's stages 1 and 2); default 0: all on --threads",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run(args: argparse.Namespace) -> int:
    import signal
    import sys
    from pathlib import Path

    from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.errors import CheckpointError, PolicyError, TrainingConfigError
    from steer.policies.steer_policy.features import object_feature_dim
    from steer.policies.steer_policy.training import TrainConfig, train

    if args.midline_y.lower() == "none":
        midline_y = None
    else:
        try:
            midline_y = float(args.midline_y)
        except ValueError:
            print(
                f"steer train: --midline-y must be a number or 'none', got {args.midline_y!r}",
                file=sys.stderr,
            )
            return 2

    bearing_from = None
    if args.bearing:
        from sim_scenes.tabletop import ROBOT_BASE_XY

        bearing_from = [float(v) for v in ROBOT_BASE_XY]

    try:
        policy = SteerPolicyConfig(
            midline_y=midline_y,
            bearing_from=bearing_from,
            arm_modes=args.arm_modes,
            chunk=args.chunk,
            chunk_decay=args.chunk_decay,
            side_code=args.side_code,
            name_match=args.name_match,
            object_feature_dim=object_feature_dim(midline_y, bearing_from),
        )
    except CheckpointError as exc:  # the config checks its own ranges; name the options, not the fields
        print(f"steer train: error: {_as_options(exc)}", file=sys.stderr)
        return 2
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    cfg = TrainConfig(
        dataset=[Path(d) for d in args.dataset],  # one root keeps the single-dataset identity (TrainConfig)
        out=Path(args.out),
        labels=args.labels,
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        seed=args.seed,
        val_fraction=args.val_fraction,
        eval_every=args.eval_every,
        val_samples=args.val_samples,
        save_every=args.save_every,
        resume=args.resume,
        name_augment=args.name_augment,
        side_augment=args.side_augment,
        name_swap=args.name_swap,
        pointer_loss=args.pointer_loss,
        ema_decay=args.ema_decay,
        balance=args.balance,
        policy=policy,
        init=Path(args.init) if args.init else None,
        close_radius=args.close_radius,
        close_threshold=args.close_threshold,
        reduce_threads=args.reduce_threads,
    )
    try:
        result = train(cfg, progress=not args.no_progress, log=lambda s: print(s, file=sys.stderr))
    except TrainingConfigError as exc:
        print(f"steer train: error: {_as_options(exc)}", file=sys.stderr)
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


_OPTION_OF_FIELD = {
    "arm_modes": "--arm-modes",
    "chunk": "--chunk",
    "chunk_decay": "--chunk-decay",
    "balance": "--balance",
    "ema_decay": "--ema-decay",
    "init": "--init",
    "close_radius": "--close-radius",
    "close_threshold": "--close-threshold",
    "side_augment": "--side-augment",
    "name_swap": "--name-swap",
    "pointer_loss": "--pointer-loss",
    "side_code": "--side-code",
    "name_match": "--name-match",
    "val_samples": "--val-samples",
    "reduce_threads": "--reduce-threads",
}


def _as_options(exc: Exception) -> str:
    """The config's error message with its field names spelled as this command's options."""
    import re

    fields = r"\b(" + "|".join(_OPTION_OF_FIELD) + r")\b"  # whole words: "chunk" not in "chunk_decay"
    return re.sub(fields, lambda m: _OPTION_OF_FIELD[m[1]], str(exc))
