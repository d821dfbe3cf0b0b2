"""The sandbox: hostile programs are refused with messages naming what was refused; budgets stop runaway code."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from skills_api import ProgramRejected, SandboxLimits, run_program, validate
from skills_api.session import SceneObject

POUR = """grasp("pink cup", "side")
lift("pink cup")
reorient("pink cup", "horizontal")
reorient("pink cup", "vertical")
place("pink cup")
"""

# (program, a fragment the refusal must contain)
HOSTILE: list[tuple[str, str]] = [
    ("import os", "imports are not allowed"),
    ("from os import system", "imports are not allowed"),
    ("__import__('os').system('ls')", "'__import__'"),
    ("open('/etc/passwd').read()", "open"),
    ("exec('print(1)')", "exec"),
    ("eval('1+1')", "eval"),
    ("compile('1', 'x', 'eval')", "compile"),
    ("grasp.__globals__", "'__globals__'"),
    ("().__class__.__bases__[0].__subclasses__()", "'__class__'"),
    ("getattr(grasp, '__globals__')", "getattr"),
    ("globals()['x'] = 1", "globals"),
    ("vars()", "vars"),
    ("type(grasp)", "type"),
    ("def f():\n    pass", "defining functions"),
    ("f = lambda: 1", "lambda"),
    ("class A:\n    pass", "defining classes"),
    ("with open('x') as f:\n    pass", "'with'"),
    ("try:\n    grasp('pink cup', 'side')\nexcept Exception:\n    pass", "try/except"),
    ("raise SystemExit", "raise"),
    ("x = 1\ndel x", "del"),
    ("global x", "global"),
    ("assert True", "assert"),
    ("x = 10 ** 10 ** 10", "operator Pow"),
    ("x = [i for i in range(10)]", "comprehensions"),
    ("x = sum(i for i in range(3))", "generator expressions"),
    ("_sb_tick = None", "names starting with '_'"),
    ("__builtins__", "names starting with '_'"),
    ("grasp = print", "assigning to 'grasp'"),
    ("objects()[0].to_dict()", "method calls"),
    ("objects()[0].__dict__", "'__dict__'"),
    ("r = objects()[0]\nr.name = 'x'", "read-only"),
    ("os.system('ls')", "unknown name 'os'"),
    ("sys.modules", "unknown name 'sys'"),
    ("print(*[1, 2])", "*args"),
    ("grasp(**{'obj': 'pink cup'})", "**kwargs"),
    ("breakpoint()", "breakpoint"),
    ("input()", "input"),
    ("exit()", "exit"),
    ("x = f'{1:>1000000000}'", "format specifications"),
    ("(x := 1)", "walrus"),
    ("x = {1, 2}", "set literals"),
    ("x = b'abc'", "bytes"),
    ("async def f():\n    pass", "not allowed"),
    ("x = [1]\nx[0] = 2", "assigning to an item"),
    ("grasp('pink cup',", "syntax error"),
    ("x = 1 << 1000000", "operator LShift"),
    ("x = 1\nx.real", "attribute .real"),
    ("lift.__code__.co_consts", "'__code__'"),
    ("memoryview(b'')", "memoryview"),
]


@pytest.mark.parametrize(("program", "fragment"), HOSTILE, ids=[h[0][:30] for h in HOSTILE])
def test_hostile_programs_are_refused_with_a_reason(program: str, fragment: str) -> None:
    with pytest.raises(ProgramRejected) as info:
        validate(program)
    text = str(info.value)
    assert fragment in text, text
    assert all(p.startswith("line ") for p in info.value.problems)


def test_pour_program_and_simple_control_flow_are_accepted() -> None:
    validate(POUR)
    validate(
        'r = grasp("pink cup", "side")\nif not r.success:\n    r = grasp("pink cup", "diagonal")\n'
        'for o in objects():\n    if o.kind == "cup" and o.upright:\n        print(o.name, o.position[0] + 1)\n'
        "n = 0\nwhile n < 3:\n    n += 1\n    if n == 2:\n        break\n"
        'print(f"{n} done")\n'
    )


def test_source_and_tree_size_limits() -> None:
    with pytest.raises(ProgramRejected, match="characters"):
        validate("x = 1\n" * 5000)
    with pytest.raises(ProgramRejected, match="syntax nodes"):
        validate("x = [" + ", ".join(["1"] * 6000) + "]", limits=SandboxLimits(max_source_chars=10**6))
    with pytest.raises(ProgramRejected, match="nest"):
        validate("x = " + "(" * 5000 + "1" + ")" * 5000, limits=SandboxLimits(max_source_chars=10**6))


@dataclass
class _Result:
    """A stand-in result type with a ``success`` field (the sandbox only needs that)."""

    success: bool
    reason: str | None = None


def _api(log: list[tuple], fail_on: str | None = None) -> dict:
    def make(name):
        def fn(*args, **kwargs):
            log.append((name, args, kwargs))
            return _Result(name != fail_on, "it failed" if name == fail_on else None)

        return fn

    api = {n: make(n) for n in ("grasp", "lift", "reorient", "place")}
    api["objects"] = lambda: [
        SceneObject("pink cup", "cup", (0.0, 0.0, 0.85), (0, 0, 0, 1), True, False, False, True)
    ]
    return api


def test_run_records_calls_lines_and_output() -> None:
    log: list[tuple] = []
    lines: list[int | None] = []
    run = run_program(
        POUR + 'print("done", len(objects()))\n',
        _api(log),
        line_hook=lines.append,
        result_types=(_Result, SceneObject),
    )
    assert run.completed and run.error is None
    assert [c[0] for c in log] == ["grasp", "lift", "reorient", "reorient", "place"]
    assert lines[:5] == [1, 2, 3, 4, 5] and lines[-1] is None
    assert run.output == ["done 1"]


def test_stop_on_failure_names_the_line() -> None:
    log: list[tuple] = []
    run = run_program(POUR, _api(log, fail_on="lift"), result_types=(_Result, SceneObject))
    assert not run.completed
    assert run.error.startswith("line 2: lift() failed (it failed)")
    assert [c[0] for c in log] == ["grasp", "lift"]


@pytest.mark.parametrize(
    ("program", "fragment"),
    [
        ("while True:\n    pass", "loop budget"),
        ("for i in range(100000000):\n    pass", "range of 100000000 items refused"),
        ("x = 'a' * 1000000", "longer than"),
        ("x = 999999999999 * 999999999999", "larger than"),
        ("x = 'ab'\nwhile True:\n    x = x + x", "longer than"),
        ("for i in range(100):\n    grasp('pink cup', 'side')", "call budget"),
        ("x = 1 / 0", "ZeroDivisionError"),
        ("x = objects()[0]\ny = x.success", "only readable"),
    ],
)
def test_budgets_and_runtime_errors_stop_the_program(program: str, fragment: str) -> None:
    run = run_program(
        program,
        _api([]),
        SandboxLimits(max_iterations=500, max_calls=10),
        result_types=(_Result, SceneObject),
    )
    assert not run.completed
    assert fragment in (run.error or ""), run.error
    assert run.error.startswith("line ")


def test_time_budget() -> None:
    run = run_program(
        "n = 0\nwhile n < 1:\n    pass", _api([]), SandboxLimits(max_seconds=0.2, max_iterations=10**9)
    )
    assert "time budget" in run.error


def test_builtins_are_only_the_allowed_ones() -> None:
    run = run_program(
        "print(len([1, 2]), max(1, 3), abs(-2), round(1.26, 1), str(1), int('2'), float(1), bool(0))",
        _api([]),
    )
    assert run.completed, run.error
    assert run.output == ["2 3 2 1.3 1 2 1.0 False"]
