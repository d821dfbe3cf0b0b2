"""``steer demo``: the main job. Scene, default backend, stub planner, several tasks (pouring included),
results printed and rollouts recorded for the viewer.

Examples::

    steer demo                                   # 5 tasks, seed 0, recorded under rollouts/demo/
    steer demo --seeds 0 1 2 --out runs/demo     # each task on three seeds
    steer demo --task "pour the balls from the pink cup into the bowl" --no-record

The default backend is the learned policy: the shipped checkpoint (steer/assets/policies/steer), or the one
given by --checkpoint or STEER_POLICY; --backend reference runs the scripted reference instead (what a perfect
policy would do; seconds instead of minutes). Exit status 0 when every task ran (failures are reported), 2 on setup
errors.
"""

from __future__ import annotations

import argparse
import sys

from steer.commands import add_backend_arguments


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "demo",
        help="the main job: run several tasks (pouring included) with the stub planner and record rollouts",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default="rollouts/demo", help="recording directory (default rollouts/demo)")
    p.add_argument("--no-record", action="store_true", help="do not record rollouts")
    p.add_argument(
        "--task", action="append", dest="tasks", help="run this task instead of the defaults (repeatable)"
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds per task (default 0)")
    p.add_argument("--scene", default="tabletop", help="scene preset (default tabletop)")
    add_backend_arguments(p)
    p.add_argument("--max-steps", type=int, default=600, help="step limit per call (default 600)")
    return p


def run(args: argparse.Namespace) -> int:
    from skills_api import Session, SessionConfig, SkillsApiError
    from skills_api.demo import DEMO_TASKS, run_demo

    try:
        config = SessionConfig(
            scene=args.scene,
            backend=args.backend,
            checkpoint=args.checkpoint,
            max_steps_per_call=args.max_steps,
        )
        session = Session(config)
        print(f"steer demo: scene {args.scene}, backend {session.backend.name}, planner stub", flush=True)
        result = run_demo(
            session,
            None if args.no_record else args.out,
            tuple(args.tasks or DEMO_TASKS),
            tuple(args.seeds),
            echo=lambda s: print(s, flush=True),
        )
    except SkillsApiError as err:
        print(f"steer demo: {err}", file=sys.stderr)
        return 2
    print(f"\n{result.successes}/{len(result.outcomes)} tasks succeeded in {result.duration_s:.0f} s")
    for o in result.outcomes:
        print(f"  {'ok  ' if o.success else 'FAIL'} {o.task}  ({o.steps} steps)")
    if result.out:
        print(f"rollouts and summary.json in {result.out}/")
    return 0
