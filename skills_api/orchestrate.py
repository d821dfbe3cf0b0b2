"""One task end to end: set up the scene, plan, check the program, confirm, run it in the sandbox, record.

Used by ``steer run``, ``steer demo`` and the HTTP server so that they all behave the same way.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skills_api.errors import PlannerError
from skills_api.planners import Plan, PlanContext, Planner
from skills_api.sandbox import ProgramRun, SandboxLimits, run_in_session, validate
from skills_api.session import Session
from skills_api.tasks import TaskJudge, TaskSpec, parse_task


@dataclass
class TaskOutcome:
    """The result of one task.

    Attributes:
        task: the description (None for a bare program).
        planner: the planner's name, or ``program`` for a hand-written program.
        program: the program that ran (or would have).
        spec: the parsed task when it could be parsed (its judge decides ``success``).
        run: what the sandbox did (None when not run: declined at confirmation).
        success: task success from the simulator check of every part (:class:`~skills_api.tasks.TaskJudge`),
            else whether every call succeeded.
        checks: the judge's report, one entry per part (empty without a parsed task).
        steps: control steps used.
        duration_s: wall time, planning included.
        record: manifest path of the recorded rollout, if recorded.
        raw_reply: the planner's raw reply (LLM planners).
    """

    task: str | None
    planner: str
    program: str
    spec: TaskSpec | None = None
    run: ProgramRun | None = None
    success: bool = False
    steps: int = 0
    duration_s: float = 0.0
    record: str | None = None
    raw_reply: str | None = None
    checks: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "planner": self.planner,
            "program": self.program,
            "spec": None if self.spec is None else self.spec.to_dict(),
            "checks": self.checks,
            "completed": bool(self.run and self.run.completed),
            "error": self.run.error if self.run else "not run",
            "calls": [c.to_dict() for c in self.run.calls] if self.run else [],
            "output": self.run.output if self.run else [],
            "success": self.success,
            "steps": self.steps,
            "duration_s": round(self.duration_s, 3),
            "record": self.record,
        }


def scene_kinds(session: Session) -> dict[str, str]:
    env = session.env
    return {n: env.specs[n].kind for n in env.object_names}


def run_task(
    session: Session,
    task: str | None = None,
    planner: Planner | None = None,
    program: str | None = None,
    seed: int | None = None,
    record: str | Path | None = None,
    confirm: Callable[[Plan], bool] | None = None,
    store: Any = None,
    limits: SandboxLimits | None = None,
    stop_on_failure: bool = True,
    on_result: Callable[[Any], None] | None = None,
    send_image: bool = False,
) -> TaskOutcome:
    """Run ``task`` with ``planner`` (or the given ``program``) on a freshly reset scene.

    Raises:
        ProgramRejected: the sandbox refused the program (nothing ran).
        PlannerError: the planner could not produce a program.
    """
    if program is None and planner is None:
        raise PlannerError("run_task needs a planner or a program")
    if program is not None:
        validate(program, limits=limits)  # refuse before touching the robot
    t0 = time.perf_counter()
    kinds = scene_kinds(session)
    spec = None
    if task:
        try:
            spec = parse_task(task, kinds)
        except PlannerError:
            if planner is not None and getattr(planner, "name", "") == "stub":
                raise
    session.reset(seed, spec.reset_options() if spec else None)
    raw = None
    name = "program"
    if program is None:
        assert planner is not None
        ctx = PlanContext(
            task=task or "",
            objects=[o.to_dict() for o in session.objects()],
            api=session.api_description(),
            image_png=session.image_png() if send_image else None,
            named_sides=session.names_sides(),
            carries_over=session.carries_over(),
        )
        plan = planner.plan(ctx)
        program, raw, name = plan.program, plan.raw_reply, plan.planner
        validate(program, limits=limits)
    else:
        plan = Plan(program, name)
    outcome = TaskOutcome(task=task, planner=name, program=program, spec=spec, raw_reply=raw)
    if confirm is not None and not confirm(plan):
        outcome.duration_s = time.perf_counter() - t0
        return outcome
    if record is not None:
        session.start_recording(record, task=task, planner=name, program=program)
    judge = TaskJudge(spec) if spec else None
    if judge is not None:
        session.watch(judge)
    run = run_in_session(session, program, limits, stop_on_failure, on_result=on_result)
    outcome.run = run
    outcome.steps = session.total_steps
    if judge is not None:
        outcome.checks = judge.report(session.env)
        outcome.success = all(c["success"] for c in outcome.checks)
    else:
        outcome.success = run.all_succeeded
    if record is not None:
        path = session.stop_recording(success=outcome.success, raw_reply=raw, error=run.error)
        outcome.record = str(path) if path else None
    if store is not None and outcome.success and name not in ("stub", "program") and task:
        store.add(task, program, planner=name, seed=seed)
    outcome.duration_s = time.perf_counter() - t0
    return outcome


def format_checks(checks: list[dict[str, Any]]) -> str:
    """The judge's report in a line: ``pour pink cup: no (full 0, half 1, 0/3 balls in the blue bowl)``."""
    out = []
    for c in checks:
        head = f"{c['kind'].replace('_', ' ')} {c['obj']}" + (f" -> {c['obj2']}" if c.get("obj2") else "")
        text = f"{head}: {'yes' if c['success'] else 'no'}"
        if c["kind"] == "pour":
            how = (
                "clean"
                if not (c["knocked"] or c["set_down"])
                else "knocked over"
                if c["knocked"]
                else "set down"
            )
            text += f" (emptied {'yes' if c['full'] or c['half'] else 'no'}, {how}"
            if "balls_in_bowl" in c:
                text += f", {c['balls_in_bowl']}/{c['balls']} balls in the {c['obj2']}"
            text += ")"
        out.append(text)
    return "; ".join(out)


def format_call(result: Any) -> str:
    """One printed line per call: ``[1] grasp("pink cup", "side") -> "grasp the pink cup from the side": ok``."""
    status = "ok" if result.success else f"FAILED ({result.reason})"
    line = f"line {result.line}: " if result.line else ""
    return (
        f"[{result.index + 1}] {line}{result.call_text()} -> {result.instruction!r}: {status}, "
        f"{result.steps} steps, {result.duration_s:.1f} s"
    )
