"""``steer eval``: measure a policy on the STEER suites, beside the coarse-label baseline and the oracle.

Suites (``--suite``, or ``all``):

- ``steerability``: "grasp X from the top / from the side / diagonally" for every object and approach; the
  executed approach is read from the wrist orientation at the grasp. Prints match rate and the confusion
  matrix (target: STEER >= 90% match).
- ``new_objects``: kettle from the top, potted plant from the side (plant untouched), apple in clutter (the
  blocks undisturbed), in the ``tabletop_novel`` scene; success and partial success.
- ``pouring`` (never demonstrated): grasp from the side, lift, reorient horizontal, reorient vertical, place;
  success = no ball left in the cup and the cup upright on the table (target: STEER >= 90% over 20 seeds). The
  first grasp names the side with room for a checkpoint trained with a side code (``--pour-side``). The
  baseline runs the best program its coarse tasks allow: knock the cup over, then place it upright.
- ``naming``: grasp + lift with short, synonym, over-specified and generic object names; drop from the scene
  name (target: <= 10 points).

Asked for by name only (not in ``all``): ``sides`` ("grasp X from the left side"; the executed side) and
``move_near`` (the cup, the can and the block carried to the blue bowl: grasp, lift, "place X near the blue
bowl", or the coarse "move X near blue bowl"; success, the gap left to the bowl and the distance moved).

A checkpoint trained on dense labels is sent STEER's primitive instructions; one trained with ``--labels
original`` is sent coarse tasks (and, for steerability, the same dense grasp command: it has no other way to
be asked for an approach). ``--oracle`` adds the scripted demonstrator as an upper reference.

Examples::

    steer eval --suite pouring --episodes 20 --seed 0
    steer eval --suite all --episodes 5 --json eval.json --workers 2
    steer eval --policy ckpt/steer --baseline ckpt/rt1 --suite steerability --episodes 10
    steer eval --policy oracle --baseline none --suite all --episodes 2     # the harness on the oracle

Exit status 0 when the evaluation ran (whatever the numbers), 2 on a usage error.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace

from steer_common.files import atomic_write_text


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "eval",
        help="evaluate a policy: steerability, new objects, pouring, object naming",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--policy",
        default=None,
        help="checkpoint directory, or 'oracle' for the scripted demonstrator (default: the shipped policy)",
    )
    p.add_argument(
        "--baseline",
        default=None,
        help="coarse-label baseline checkpoint, or 'none' (default: the shipped baseline)",
    )
    p.add_argument("--oracle", action="store_true", help="also run the scripted oracle as a reference")
    p.add_argument(
        "--suite",
        default="all",
        help="steerability, new_objects, pouring, naming or all (default all); also, not in all, sides: "
        "'grasp X from the left/right side', the executed side measured (policies relabeled with --name-sides), "
        "and move_near: the cup, can and block carried to the blue bowl (grasp, lift, 'place X near the bowl')",
    )
    p.add_argument(
        "--termination",
        choices=("head", "state"),
        default="state",
        help="when a policy's command is finished: a success detector from simulator state (held, raised, "
        "turned, set down; the default) or the policy's termination head (coarse tasks always use the head)",
    )
    p.add_argument(
        "--gripper",
        choices=("policy", "hold"),
        default="policy",
        help="who decides the gripper during a policy's lift and reorient: the network at every step "
        "(default), or hold: it stays closed, as in every demonstration of them (grasp and place, and "
        "coarse tasks, are always the network's)",
    )
    p.add_argument(
        "--pour-side",
        choices=("auto", "plain", "named"),
        default="auto",
        help="how the pouring program's first command is worded: 'grasp the pink cup from the side' "
        "(plain) or naming the side with room, 'from the left side' (named: where the scripted "
        "demonstrator comes from, the lower neighbour's side where both have one; what the skill API's "
        "stub planner says to a backend that follows named sides). auto (default): named for a checkpoint "
        "trained with `steer train --side-code`, plain for the others and the oracle",
    )
    p.add_argument("--episodes", type=int, default=5, help="seeds per case (default 5)")
    p.add_argument("--seed", type=int, default=0, help="first scene seed (default 0)")
    p.add_argument("--workers", type=int, default=1, help="simulation processes (default 1)")
    p.add_argument("--json", metavar="PATH", help="write summaries and per-episode rows as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _auto_pour_side(source: str) -> str:
    """``named`` for a checkpoint trained to follow named sides (a side code), else ``plain``."""
    if source == "oracle":
        return "plain"
    from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig

    return "named" if SteerPolicyConfig.load(source).side_code > 0 else "plain"


def knows_move(source: str) -> bool:
    """Whether ``source`` can carry a cup over the bowl: the oracle, or a checkpoint trained on "move X over Y"
    (its training vocabulary, ``train_log.json``); the pouring program carries the cup there only then."""
    if source == "oracle":
        return True
    path = os.path.join(source, "train_log.json")
    if not os.path.isfile(path):
        return False
    from relabel.templates import parse_instruction

    with open(path) as f:
        vocabulary = json.load(f).get("vocabulary", [])
    return any(parse_instruction(text, []).primitive == "move" for text in vocabulary)


def run(args: argparse.Namespace) -> int:
    from steer import DEFAULT_BASELINE, DEFAULT_POLICY
    from steer.evaluation.harness import EvalError, build_trials
    from steer.evaluation.report import format_table, summarize
    from steer.evaluation.runner import MethodSpec, evaluate

    methods = []
    policy = args.policy or str(DEFAULT_POLICY)
    methods.append(
        MethodSpec("oracle" if policy == "oracle" else "steer", policy, args.termination, args.gripper)
    )
    if args.baseline != "none":
        baseline = args.baseline or str(DEFAULT_BASELINE)
        if args.baseline is None and not os.path.isdir(baseline):
            print(f"note: no shipped baseline at {baseline}; skipping it (--baseline PATH)", file=sys.stderr)
        else:
            methods.append(MethodSpec("baseline", baseline, args.termination, args.gripper))
    if args.oracle and policy != "oracle":
        methods.append(MethodSpec("oracle", "oracle"))
    for m in methods:
        if m.source != "oracle" and not os.path.isfile(os.path.join(m.source, "model.safetensors")):
            print(
                f"error: {m.label} checkpoint {m.source!r} has no model.safetensors; train one with "
                "`steer train` (docs/policy.md) or pass --policy/--baseline PATH",
                file=sys.stderr,
            )
            return 2
    from steer.policies.steer_policy.errors import CheckpointError

    try:
        methods = [
            replace(
                m,
                pour_side=args.pour_side if args.pour_side != "auto" else _auto_pour_side(m.source),
                pour_into=knows_move(m.source),
            )
            for m in methods
        ]
        n = len(build_trials(args.suite, args.episodes, args.seed, methods[0].pour_side))
    except (EvalError, CheckpointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from tqdm import tqdm

    bar = tqdm(total=n * len(methods), unit="episode", disable=args.no_progress, desc="eval")
    t0 = time.perf_counter()
    rows = evaluate(
        methods,
        args.suite,
        args.episodes,
        args.seed,
        args.workers,
        progress=bar.update,
        pour_side="plain",  # each method carries its own (above)
    )
    bar.close()
    summaries = {label: summarize(r) for label, r in rows.items()}
    from steer_common.machine import describe_machine

    print(f"suite {args.suite}, {args.episodes} seeds per case from {args.seed}; " + describe_machine())
    for m in methods:
        print(
            f"  {m.label}: {m.source}"
            + ("" if m.source == "oracle" else f" (termination: {m.termination}, gripper: {m.gripper})")
            + (
                f", pour side: {m.pour_side}, "
                + ("carried over the bowl" if m.pour_into else "poured where lifted (no 'move X over Y')")
                if args.suite in ("pouring", "all")
                else ""
            )
        )
    print(format_table(summaries))
    print(f"{sum(len(r) for r in rows.values())} episodes in {time.perf_counter() - t0:.0f} s")
    if args.json:
        payload = {
            "suite": args.suite,
            "episodes": args.episodes,
            "seed": args.seed,
            "methods": {m.label: m.source for m in methods},
            "termination": args.termination,
            "pour_side": args.pour_side,
            "pour_sides": {m.label: m.pour_side for m in methods},
            "pour_into": {m.label: m.pour_into for m in methods},
            "gripper": args.gripper,
            "summary": summaries,
            "rows": rows,
        }
        atomic_write_text(args.json, json.dumps(payload, indent=1, default=str))
        print(f"wrote {args.json}")
    return 0
