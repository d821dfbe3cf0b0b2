"""``steer run``: plan a task with a planner (or take a hand-written program) and run it on the robot.

Examples::

    steer run --task "pour the balls from the pink cup into the bowl"            # stub planner, seed 0
    steer run --planner openai --task "knock the red can over" --image          # STEER_OPENAI_* env vars
    steer run --planner human --task "pick up the red can"                       # type the program
    steer run --program my_program.py --task "pick up the red can" --record out/pick
    steer run --task "pour ..." --confirm --json result.json

Each call is printed with its instruction and result, then a final SUCCESS/FAILURE line. Exit status: 0 task
succeeded, 1 task failed (or declined at --confirm), 2 usage or setup error, 3 the sandbox refused the program
(the refusals are printed).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from steer.commands import add_backend_arguments
from steer_common.files import atomic_write_text


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "run",
        help="plan and run a task through the skill API (stub, human or openai planner, or --program FILE)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--task", help="task in plain English, e.g. 'pour the balls from the pink cup into the bowl'"
    )
    p.add_argument(
        "--planner", default="stub", choices=("stub", "human", "openai"), help="planner (default stub)"
    )
    p.add_argument(
        "--program", metavar="FILE", help="run this program file instead of planning ('-' = stdin)"
    )
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument("--scene", default="tabletop", help="scene preset (tabletop, tabletop_novel)")
    add_backend_arguments(p)
    p.add_argument("--record", metavar="DIR", help="record the rollout into DIR (manifest.json + steps.npz)")
    p.add_argument("--json", metavar="PATH", help="write the outcome as JSON to PATH")
    p.add_argument("--confirm", action="store_true", help="show the plan and ask before executing it")
    p.add_argument("--image", action="store_true", help="send the scene image to the openai planner")
    p.add_argument(
        "--store", metavar="FILE", help="program store for the openai planner (successes are added)"
    )
    p.add_argument("--max-steps", type=int, default=600, help="step limit per call (default 600)")
    p.add_argument("--keep-going", action="store_true", help="continue the program after a failed call")
    return p


def _refused(err) -> int:
    print(str(err), file=sys.stderr)
    print("REFUSED: the sandbox did not run the program", file=sys.stderr)
    return 3


def run(args: argparse.Namespace) -> int:
    from skills_api import (
        PlannerError,
        ProgramRejected,
        Session,
        SessionConfig,
        SkillsApiError,
        format_call,
        format_checks,
        make_planner,
        run_task,
        validate,
    )

    if not args.task and not args.program:
        print("steer run: give --task TEXT (to plan) or --program FILE (to run a program)", file=sys.stderr)
        return 2
    program = None
    if args.program:
        try:
            if args.program == "-":
                program = sys.stdin.read()
            else:
                with open(args.program) as f:
                    program = f.read()
        except OSError as err:
            print(f"steer run: cannot read program {args.program!r}: {err}", file=sys.stderr)
            return 2
        try:
            validate(program)  # before building the scene
        except ProgramRejected as err:
            return _refused(err)
    planner = None
    kwargs = {}
    if program is None:
        try:
            if args.planner == "openai":
                from planner_prompts import ProgramStore
                from skills_api import OpenAIConfig

                kwargs["config"] = OpenAIConfig.from_env(send_image=args.image)
                store_path = args.store or os.environ.get("STEER_PROGRAM_STORE")
                kwargs["store"] = ProgramStore(store_path) if store_path else None
            planner = make_planner(args.planner, **kwargs)
        except PlannerError as err:
            print(f"steer run: {err}", file=sys.stderr)
            return 2

    def confirm(plan) -> bool:
        print(f"Plan ({plan.planner}):\n{plan.program}")
        answer = input("Execute this plan? [y/N] ").strip().lower()
        return answer in ("y", "yes")

    def show_plan(plan) -> bool:
        print(f"Plan ({plan.planner}):")
        for line in plan.program.rstrip().splitlines():
            print(f"    {line}")
        return True

    try:
        config = SessionConfig(
            scene=args.scene,
            seed=args.seed,
            backend=args.backend,
            checkpoint=args.checkpoint,
            max_steps_per_call=args.max_steps,
        )
        session = Session(config)
        print(f"scene {args.scene}, seed {args.seed}, backend {session.backend.name}")
        outcome = run_task(
            session,
            task=args.task,
            planner=planner,
            program=program,
            seed=args.seed,
            record=args.record,
            confirm=confirm if args.confirm else show_plan,
            store=kwargs.get("store"),
            stop_on_failure=not args.keep_going,
            on_result=lambda r: print(format_call(r), flush=True),
            send_image=args.image and args.planner == "openai",
        )
    except ProgramRejected as err:
        return _refused(err)
    except SkillsApiError as err:
        print(f"steer run: {err}", file=sys.stderr)
        return 2
    if args.json:
        atomic_write_text(args.json, json.dumps(outcome.to_dict(), indent=2))
    if outcome.run is None:
        print("NOT RUN: the plan was declined")
        return 1
    for line in outcome.run.output:
        print(f"program: {line}")
    if outcome.run.error:
        print(f"stopped: {outcome.run.error}")
    what = outcome.task or args.program
    if outcome.checks:
        check = f"checked: {format_checks(outcome.checks)}"
    elif outcome.run.completed:  # no task to check: the calls decide
        check = "every call succeeded" if outcome.success else "a call failed"
    else:
        check = "the program stopped"
    verdict = "SUCCESS" if outcome.success else "FAILURE"
    print(
        f"{verdict}: {what} ({check}; {len(outcome.run.calls)} calls, {outcome.steps} steps, {outcome.duration_s:.1f} s)"
    )
    if outcome.record:
        print(f"recorded: {outcome.record}")
    return 0 if outcome.success else 1
