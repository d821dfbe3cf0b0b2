"""Programs in their own process: the OS limits end what the sandbox's own budgets cannot see, the robot's
calls and their results cross the pipe intact, and the parent stays free while a program computes."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import pytest

from skills_api import ProgramRejected, SandboxLimits, SceneObject, UnknownObjectError
from skills_api.program_process import GRACE_SECONDS, Record, run_isolated

CUP = SceneObject("pink cup", "cup", (0.0, 0.0, 0.85), (0.0, 0.0, 0.0, 1.0), True, False, False, True)


@dataclass
class Result:
    """A robot call's result, as the session's carry it: ``success`` and the object's state."""

    success: bool
    line: int | None
    state: SceneObject = field(default_factory=lambda: CUP)
    reason: str | None = None


class Robot:
    """What run_isolated needs of a Session: the program API and ``current_line``; each call logged."""

    def __init__(self, seconds_per_call: float = 0.0):
        self.current_line: int | None = None
        self.log: list[tuple] = []
        self.seconds = seconds_per_call

    def _robot(self, name: str, obj: str, *rest) -> Result:
        if obj != "pink cup":
            raise UnknownObjectError(f"unknown object {obj!r}; objects in the scene: 'pink cup'")
        time.sleep(self.seconds)
        self.log.append((name, obj, *rest, self.current_line))
        return Result(success=name != "place", line=self.current_line)

    def grasp(self, obj, approach="top-down", side=None):
        return self._robot("grasp", obj, approach, side)

    def lift(self, obj):
        return self._robot("lift", obj)

    def reorient(self, obj, to):
        return self._robot("reorient", obj, to)

    def place(self, obj, near=None):
        return self._robot("place", obj, near)

    def objects(self):
        return [CUP]


def test_calls_reach_the_robot_with_their_lines_and_results_read_as_in_process():
    robot, seen = Robot(), []
    source = (
        "o = objects()[0]\n"
        "print(o.name, o.position, o.upright)\n"
        'r = grasp(o.name, "side", side="left")\n'
        "print(r.success, r.state.kind, r.line)\n"
        "lift(o.name)\n"
        "place(o.name)\n"
        "lift(o.name)\n"
    )
    run = run_isolated(robot, source, on_result=seen.append)
    assert robot.log == [
        ("grasp", "pink cup", "side", "left", 3),
        ("lift", "pink cup", 5),
        ("place", "pink cup", None, 6),
    ]
    assert run.output == ["pink cup (0.0, 0.0, 0.85) True", "True cup 3"]  # positions stay tuples
    assert run.calls == seen and all(isinstance(c, Result) for c in run.calls)  # the session's own results
    assert run.error == "line 6: place() failed; program stopped" and not run.completed
    assert robot.current_line is None


def test_a_robot_error_stops_the_program_on_its_line():
    run = run_isolated(Robot(), 'lift("pink cup")\ngrasp("unicorn")\n')
    assert (
        run.error == "line 2: UnknownObjectError: unknown object 'unicorn'; objects in the scene: 'pink cup'"
    )
    run = run_isolated(Robot(), "grasp()")
    assert (
        run.error.startswith("line 1: TypeError: ") and "missing 1 required positional argument" in run.error
    )


def test_refused_programs_never_start_a_process():
    with pytest.raises(ProgramRejected):
        run_isolated(Robot(), "import os")


@pytest.mark.parametrize(
    ("limits", "reason"),
    [
        (SandboxLimits(max_memory_mb=50), "line 3: budget exceeded: memory limit of 50 MiB used up"),
        (
            SandboxLimits(max_cpu_seconds=1, max_iterations=10**9),
            "budget exceeded: CPU limit of 1 s used up (the program was stopped)",
        ),
    ],
    ids=["memory", "cpu"],
)
def test_the_os_limits_end_what_the_budgets_do_not_see(limits, reason):
    # 1000 lists of 10k items: every value within the size budget, 80 MB in all; or a loop with no budget
    source = (
        "y = []\nfor i in range(1000):\n    y = y + [[i] * 9999]\n"
        if limits.max_memory_mb == 50
        else "x = 0\nwhile True:\n    x = x + 1\n"
    )
    t0 = time.monotonic()
    run = run_isolated(Robot(), source, limits)
    assert run.error == reason and not run.completed
    assert time.monotonic() - t0 < 60  # CPU seconds, not wall: slower on a loaded machine, but it ends


def test_the_wall_clock_counts_the_robots_time_and_the_parent_stays_free():
    robot = Robot(seconds_per_call=0.4)
    source = 'x = 0\nwhile True:\n    x = x + 1\n    if x % 2000 == 0:\n        lift("pink cup")\n'
    result: dict = {}
    worker = threading.Thread(
        target=lambda: result.update(
            run=run_isolated(robot, source, SandboxLimits(max_seconds=2.0, max_iterations=10**9))
        )
    )
    t0 = time.monotonic()
    worker.start()
    lags = []
    while worker.is_alive():  # this thread is answered at once while the program computes in its own process
        t = time.monotonic()
        time.sleep(0.005)
        lags.append(time.monotonic() - t)
    run = result["run"]
    assert "time budget of 2 s used up" in run.error
    # the budget runs from the program's start, after the process has started (slow on a loaded machine)
    assert 2.0 <= time.monotonic() - t0 < 2.0 + GRACE_SECONDS + 6.0
    # a program holding this process (one long builtin under the GIL) froze it for its whole run
    assert robot.log and max(lags) < 0.5


def test_results_in_the_program_are_read_only_records():
    r = Record({"success": True, "state": Record({"name": "cup"})})
    assert r.success and r.state.name == "cup"
    with pytest.raises(AttributeError, match="read-only"):
        r.success = False


def test_lists_stay_lists_and_tuples_tuples():
    run = run_isolated(Robot(), "o = objects()\nprint(o + [1], o[0].quat + (5,), len(o))")
    assert run.completed, run.error
    assert run.output == [f"{[CUP, 1]} (0.0, 0.0, 0.0, 1.0, 5) 1"]  # printed as in-process


def test_a_last_call_that_ends_past_the_budget_completes_the_program():
    """In-process the budget is checked before each call, so a program whose last call ends late completes;
    its own process must not kill it while it reports."""
    robot = Robot(seconds_per_call=1.5)
    run = run_isolated(robot, 'lift("pink cup")\n', SandboxLimits(max_seconds=0.5))
    assert run.completed, run.error
    run = run_isolated(robot, 'lift("pink cup")\nlift("pink cup")\n', SandboxLimits(max_seconds=0.5))
    assert run.error == "line 2: budget exceeded: time budget of 0.5 s used up" and len(run.calls) == 1
