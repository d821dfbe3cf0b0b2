"""The main job, ``steer demo``: the whole story on the default scene with the stub planner, recorded.

For each task (pouring included) and seed: reset the scene, plan with the planner, run the program through the
sandbox on the session's backend, check the task in the simulator and record the rollout for the viewer
(``<out>/<NN>_<task-slug>_seed<S>/`` in the :mod:`skills_api.recording` format), then write
``<out>/summary.json``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from skills_api.orchestrate import TaskOutcome, format_call, format_checks, run_task
from skills_api.planners import make_planner
from skills_api.session import Session
from steer_common.files import atomic_write_text, slug

#: The demo's tasks, pouring first (the paper's new task for seen objects).
DEMO_TASKS: tuple[str, ...] = (
    "pour the balls from the pink cup into the bowl",
    "pick up the red can",
    "knock the red can over",
    "place the red can upright",
    "move the green block near the blue bowl",
)


@dataclass
class DemoResult:
    """All outcomes of a demo run and where they were written."""

    outcomes: list[TaskOutcome] = field(default_factory=list)
    out: Path | None = None
    duration_s: float = 0.0

    @property
    def successes(self) -> int:
        return sum(o.success for o in self.outcomes)

    def summary(self) -> dict[str, Any]:
        return {
            "tasks": len(self.outcomes),
            "successes": self.successes,
            "duration_s": round(self.duration_s, 2),
            "outcomes": [o.to_dict() for o in self.outcomes],
        }


def run_demo(
    session: Session,
    out: str | Path | None,
    tasks: tuple[str, ...] | list[str] = DEMO_TASKS,
    seeds: tuple[int, ...] | list[int] = (0,),
    echo: Callable[[str], None] = print,
) -> DemoResult:
    """Run every task for every seed with the stub planner; records under ``out`` (None: no recording) and
    writes a summary."""
    planner = make_planner("stub")
    result = DemoResult(out=Path(out) if out else None)
    t0 = time.perf_counter()
    n = 0
    for task in tasks:
        for seed in seeds:
            n += 1
            record = (
                result.out / f"{n:02d}_{slug(task, '-', lower=True, max_len=48)}_seed{seed}"
                if result.out
                else None
            )
            echo(f"== task {n}: {task} (seed {seed})")
            outcome = run_task(
                session,
                task,
                planner,
                seed=seed,
                record=record,
                on_result=lambda r: echo("   " + format_call(r)),
            )
            if outcome.run and outcome.run.error:
                echo(f"   stopped: {outcome.run.error}")
            if outcome.checks:
                echo(f"   checked: {format_checks(outcome.checks)}")
            echo(f"   {'SUCCESS' if outcome.success else 'FAILURE'} in {outcome.duration_s:.1f} s")
            result.outcomes.append(outcome)
    result.duration_s = time.perf_counter() - t0
    if result.out:
        atomic_write_text(result.out / "summary.json", json.dumps(result.summary(), indent=2))
    return result
