"""The sandbox: hostile programs are refused with messages naming what was refused; budgets stop runaway code."""

from __future__ import annotations

import ast
import time
from dataclasses import dataclass

import pytest

from skills_api import ProgramRejected, SandboxLimits, run_in_session, run_program, sandbox, validate
from skills_api.session import RESULT_ATTRIBUTES, SceneObject

# A sandbox whose loop or time guard broke would spin forever: fail in a minute, not at the suite's timeout.
pytestmark = pytest.mark.timeout(60)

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


_FIELDS = ", ".join(sorted(RESULT_ATTRIBUTES))
_CALLABLE = "grasp, lift, move, objects, place, reorient, range, len, min, max, abs, round, print, str, int, float, bool"
_UNKNOWN = "only API functions, allowed builtins and your own variables"

# One program per validation rule, with the exact refusals: a dropped or inverted rule changes the list.
RULES: list[tuple[str, list[str]]] = [
    # statements and expressions with their own hint
    ("import os", ["line 1: imports are not allowed: the API functions are already available"]),
    ("from os import path", ["line 1: imports are not allowed: the API functions are already available"]),
    (
        "def f():\n    pass",
        ["line 1: defining functions is not allowed: write the calls out, or use a for loop"],
    ),
    ("async def f():\n    pass", ["line 1: defining functions is not allowed"]),
    ("class A:\n    pass", ["line 1: defining classes is not allowed"]),
    ("f = lambda: 1", ["line 1: lambda is not allowed"]),
    (
        "with x:\n    pass",
        ["line 1: 'with' is not allowed (no files or resources)", f"line 1: unknown name 'x': {_UNKNOWN}"],
    ),
    (
        "async with x:\n    pass",
        ["line 1: 'async with' is not allowed", f"line 1: unknown name 'x': {_UNKNOWN}"],
    ),
    (
        "try:\n    pass\nexcept:\n    pass",
        ["line 1: try/except is not allowed: check results with 'if not r.success:' instead"],
    ),
    ("raise", ["line 1: raise is not allowed: stop with 'break' or let the program end"]),
    ("global x", ["line 1: global is not allowed"]),
    ("nonlocal x", ["line 1: nonlocal is not allowed"]),
    ("x = 1\ndel x", ["line 2: del is not allowed"]),
    ("assert True", ["line 1: assert is not allowed: use 'if' instead"]),
    ("x = [1 for _ in []]", ["line 1: comprehensions are not allowed: use a for loop"]),
    ("x = {1 for _ in []}", ["line 1: comprehensions are not allowed: use a for loop"]),
    ("x = {1: 1 for _ in []}", ["line 1: comprehensions are not allowed: use a for loop"]),
    ("x = (1 for _ in [])", ["line 1: generator expressions are not allowed: use a for loop"]),
    ("yield 1", ["line 1: yield is not allowed"]),
    ("yield from []", ["line 1: yield is not allowed"]),
    ("await print()", ["line 1: await is not allowed"]),
    ("async for x in []:\n    pass", ["line 1: async for is not allowed"]),
    ("(x := 1)", ["line 1: the walrus operator := is not allowed: assign on its own line"]),
    ("print(*[1])", ["line 1: *args unpacking is not allowed: pass arguments one by one"]),
    ("x = {1}", ["line 1: set literals are not allowed: use a list"]),
    # any other node outside the allow-list
    ("x: int = 1", ["line 1: AnnAssign is not allowed in programs"]),
    ("type X = int", ["line 1: TypeAlias is not allowed in programs"]),
    ("match 1:\n    case 1:\n        pass", ["line 1: Match is not allowed in programs"]),
    (
        "try:\n    pass\nexcept* ValueError:\n    pass",
        ["line 1: TryStar is not allowed in programs", f"line 3: unknown name 'ValueError': {_UNKNOWN}"],
    ),
    # names
    ("_x = 1", ["line 1: name '_x' is not allowed: names starting with '_' are reserved"]),
    ("print(__name__)", ["line 1: name '__name__' is not allowed: names starting with '_' are reserved"]),
    ("lift = 1", ["line 1: assigning to 'lift' is not allowed: it is a built-in name; pick another"]),
    ("len = 1", ["line 1: assigning to 'len' is not allowed: it is a built-in name; pick another"]),
    (
        "for range in []:\n    pass",
        ["line 1: assigning to 'range' is not allowed: it is a built-in name; pick another"],
    ),
    ("x = eval", ["line 1: 'eval' is not allowed (no running code from strings in programs)"]),
    ("print(type)", ["line 1: 'type' is not allowed (no introspection in programs)"]),
    ("x = y", [f"line 1: unknown name 'y': {_UNKNOWN}"]),
    ("x = y + y", [f"line 1: unknown name 'y': {_UNKNOWN}"]),  # the same refusal once
    ("print(x)\nx = 1", []),  # a name assigned anywhere counts as known (it fails at run time if unset)
    # calls
    (
        "sum([1])",
        [
            f"line 1: calling sum() is not allowed; callable: {_CALLABLE}",
            f"line 1: unknown name 'sum': {_UNKNOWN}",
        ],
    ),
    (
        "x = 'a'\nx.upper()",
        [
            f"line 2: attribute .upper is not allowed: only fields of API results ({_FIELDS})",
            "line 2: method calls (.upper()) are not allowed: call API functions directly",
        ],
    ),
    ("objects()[0]()", ["line 1: only named functions can be called"]),
    ("lift(**{})", ["line 1: **kwargs unpacking is not allowed: pass keyword arguments one by one"]),
    ("lift(obj='pink cup')", []),
    # attributes
    (
        "r = lift('pink cup')\nr._x",
        ["line 2: attribute '_x' is not allowed: no underscore or dunder attributes"],
    ),
    (
        "r = lift('pink cup')\nr.real",
        [f"line 2: attribute .real is not allowed: only fields of API results ({_FIELDS})"],
    ),
    (
        "r = lift('pink cup')\nr.success = True",
        ["line 2: assigning to .success is not allowed: results are read-only"],
    ),
    # arithmetic operators
    *[
        (f"x = 2 {sym} 3", [f"line 1: operator {name} is not allowed; allowed: + - * / // %"])
        for sym, name in [
            ("**", "Pow"),
            ("<<", "LShift"),
            (">>", "RShift"),
            ("|", "BitOr"),
            ("^", "BitXor"),
            ("&", "BitAnd"),
            ("@", "MatMult"),
        ]
    ],
    # literals, f-strings, item assignment
    ("x = f'{1:>9}'", ["line 1: format specifications in f-strings are not allowed: use round() or str()"]),
    ("x = f'{1!r}'", []),
    ("x = [1]\nx[0] = 2", ["line 2: assigning to an item (x[i] = ...) is not allowed: assign a new name"]),
    ("x = b''", ["line 1: bytes literals are not allowed"]),
    # parsing
    ("lift(", ["line 1: syntax error: '(' was never closed"]),
    ("x = " + "(" * 300 + ")" * 300, ["line 1: syntax error: too many nested parentheses"]),
    # every refusal, once each, in line order
    (
        "print(1)\nimport os\nx = _y\ndel x\ndel x",
        [
            "line 2: imports are not allowed: the API functions are already available",
            "line 3: name '_y' is not allowed: names starting with '_' are reserved",
            "line 4: del is not allowed",
            "line 5: del is not allowed",
        ],
    ),
    (
        "x = 1\n" * 9 + "lift = 1\nimport os",
        [
            "line 10: assigning to 'lift' is not allowed: it is a built-in name; pick another",
            "line 11: imports are not allowed: the API functions are already available",
        ],
    ),
]


@pytest.mark.parametrize(("program", "problems"), RULES, ids=[r[0][:30] for r in RULES])
def test_each_validation_rule_gives_its_exact_refusals(program: str, problems: list[str]) -> None:
    if not problems:
        validate(program)
        return
    with pytest.raises(ProgramRejected) as info:
        validate(program)
    assert info.value.problems == problems


def test_only_text_is_a_program() -> None:
    with pytest.raises(ProgramRejected) as info:
        validate(b"lift('pink cup')")  # type: ignore[arg-type]
    assert info.value.problems == ["a program must be text, got bytes"]


def test_the_callable_and_readable_names_follow_the_api_given() -> None:
    validate("wave(2)", api_names=("wave",))
    with pytest.raises(ProgramRejected, match=r"calling lift\(\) is not allowed; callable: wave, range"):
        validate("lift('pink cup')", api_names=("wave",))
    validate("r = lift('x')\nr.height", attributes=frozenset({"height"}))
    with pytest.raises(
        ProgramRejected, match=r"attribute \.success is not allowed: only fields of API results \(height\)"
    ):
        validate("r = lift('x')\nr.success", attributes=frozenset({"height"}))


@dataclass
class _Result:
    """A stand-in robot-call result (the sandbox needs ``success``; ``reason`` and ``steps`` are readable)."""

    success: bool
    reason: str | None = None
    steps: int = 3


_TYPES = (_Result, SceneObject)
_CUP = SceneObject("pink cup", "cup", (0.0, 0.0, 0.85), (0, 0, 0, 1), True, False, False, True)


def _api(log: list[tuple], fail_on: str | None = None) -> dict:
    """The program API as logging fakes: robot calls answer a :class:`_Result`, ``objects`` the pink cup."""

    def make(name):
        def fn(*args, **kwargs):
            log.append((name, args, kwargs))
            if name == "objects":
                return [_CUP]
            return _Result(name != fail_on, "it failed" if name == fail_on else None)

        return fn

    return {n: make(n) for n in ("grasp", "lift", "reorient", "place", "objects")}


# Every construct the allow-list admits, so a rule that refuses too much fails here.
ACCEPTED = (
    'r = grasp("pink cup", "side")\nif not r.success:\n    r = grasp("pink cup", "diagonal")\n'
    'for o in objects():\n    if o.kind == "cup" and o.upright:\n        print(o.name, o.position[0] + 1)\n'
    "n = 0\nwhile n < 3:\n    n += 1\n    if n == 2:\n        break\n    else:\n        continue\n"
    'print(f"{n} done")\n'
    "t = (1, 2.5, None, True)\nd = {'a': [1, 2, 3][0:2]}\nk = d['a'][-1] if t[3] else 0\n"
    "m = (7 - 1) * 2 / 3 // 1 % 5\nflag = not (k > 2 or n <= 0) and n != 4 and -k < +n\nif flag:\n    pass\n"
    'place("pink cup", near="blue bowl")\nprint(k, m, flag, ~n, len(t), min(1, 2), max(1, 2), abs(-3))\n'
    "print(round(2.567, 1), str(5), int('6'), float(7), bool(1), range(3)[1], r.steps, r.reason)\n"
)


def test_pour_program_and_simple_control_flow_are_accepted() -> None:
    for source in (POUR, ACCEPTED):
        tree = validate(source)
        assert ast.dump(tree) == ast.dump(ast.parse(source))  # the tree that runs is the one written
    log: list[tuple] = []
    run = run_program(ACCEPTED, _api(log, fail_on="grasp"), stop_on_failure=False, result_types=_TYPES)
    assert run.completed, run.error
    assert run.output == [
        "pink cup 1.0",
        "2 done",
        "2 4.0 True -3 4 1 2 3",
        "2.6 5 6 7.0 True 1 3 it failed",
    ]
    assert [c[0] for c in log] == ["grasp", "grasp", "objects", "place"]


def test_source_and_tree_size_limits() -> None:
    with pytest.raises(ProgramRejected, match="characters"):
        validate("x = 1\n" * 5000)
    with pytest.raises(ProgramRejected, match="syntax nodes"):
        validate("x = [" + ", ".join(["1"] * 6000) + "]", limits=SandboxLimits(max_source_chars=10**6))
    with pytest.raises(ProgramRejected, match="nest"):
        validate("x = " + "(" * 5000 + "1" + ")" * 5000, limits=SandboxLimits(max_source_chars=10**6))


def test_run_records_calls_lines_and_output() -> None:
    log: list[tuple] = []
    lines: list[int | None] = []
    run = run_program(
        POUR + 'print("done", len(objects()))\n',
        _api(log),
        line_hook=lines.append,
        result_types=_TYPES,
    )
    assert run.completed and run.error is None
    assert [c[0] for c in log] == ["grasp", "lift", "reorient", "reorient", "place", "objects"]
    assert lines == [1, 2, 3, 4, 5, 6, None]
    assert run.output == ["done 1"]


def test_stop_on_failure_names_the_line() -> None:
    log: list[tuple] = []
    run = run_program(POUR, _api(log, fail_on="lift"), result_types=_TYPES)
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
        result_types=_TYPES,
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


# --------------------------------------------------------------------------------------------------------
# The shipped default budgets, through the production path (run_in_session with no limits), each at its
# boundary: exactly at the limit runs, one past it is refused.


class _FakeSession:
    """What run_in_session needs of a Session: the program API and ``current_line``."""

    def __init__(self, on_call=None):
        self.log: list[tuple[str, int | None]] = []
        self.current_line: int | None = None
        self.on_call = on_call
        for name in ("grasp", "lift", "reorient", "place"):
            setattr(self, name, self._call(name))

    def _call(self, name):
        def fn(*args, **kwargs):
            self.log.append((name, self.current_line))
            if self.on_call is not None:
                self.on_call()
            return _Result(True)

        return fn

    def objects(self):
        self.log.append(("objects", self.current_line))
        return [_CUP]


def _run_default(source: str, session: _FakeSession | None = None):
    session = session or _FakeSession()
    return run_in_session(session, source), session


def _run_default_here(source: str, session: _FakeSession | None = None):
    """In this process, the engine the program's process runs: for the tests that fake its clock."""
    session = session or _FakeSession()
    api = {n: getattr(session, n) for n in ("grasp", "lift", "reorient", "place", "objects")}
    return run_program(source, api, line_hook=lambda line: setattr(session, "current_line", line)), session


def test_the_shipped_defaults() -> None:
    assert SandboxLimits() == SandboxLimits(
        max_seconds=300.0,
        max_calls=40,
        max_iterations=1000,
        max_source_chars=20_000,
        max_nodes=5_000,
        max_int=10**12,
        max_len=10_000,
        max_memory_mb=512,
        max_cpu_seconds=10,
    )


def test_default_call_budget_is_40_api_calls_objects_included() -> None:
    run, session = _run_default("x = objects()\n" + "lift('pink cup')\n" * 39)
    assert run.completed, run.error
    assert len(session.log) == 40 and len(run.calls) == 39
    run, session = _run_default("x = objects()\n" + "lift('pink cup')\n" * 40)
    assert run.error == "line 41: budget exceeded: call budget of 40 API calls used up"
    assert len(session.log) == 40 and session.current_line is None  # the 41st never reached the robot


def test_default_loop_budget_is_1000_iterations_over_the_whole_program() -> None:
    run, _ = _run_default("for i in range(10):\n    for j in range(99):\n        pass")  # 10 + 990
    assert run.completed, run.error
    run, _ = _run_default(
        "for i in range(10):\n    for j in range(99):\n        pass\nwhile True:\n    break"
    )
    assert run.error == "line 4: budget exceeded: loop budget of 1000 iterations used up"
    run, _ = _run_default("n = 0\nwhile True:\n    n += 1\n    print(n)")
    assert run.error == "line 2: budget exceeded: loop budget of 1000 iterations used up"
    assert run.output[-1] == "1000" and len(run.output) == 1000


class _Clock:
    """A fake ``time`` module for the sandbox: ``monotonic`` advances by ``auto`` s per reading."""

    def __init__(self, auto: float = 0.0):
        self.now, self.auto = 5000.0, auto

    def monotonic(self) -> float:
        self.now += self.auto
        return self.now


def test_default_time_budget_is_300_s_checked_before_each_call(monkeypatch) -> None:
    for spent, completed in ((300.0, True), (300.001, False)):
        clock = _Clock()
        monkeypatch.setattr(sandbox, "time", clock)

        def slow_call(clock=clock, spent=spent) -> None:
            clock.now += spent

        run, session = _run_default_here("lift('pink cup')\nlift('pink cup')", _FakeSession(slow_call))
        assert run.completed is completed
        assert len(session.log) == (2 if completed else 1)
        if not completed:
            assert run.error == "line 2: budget exceeded: time budget of 300 s used up"


def test_default_time_budget_is_checked_each_loop_iteration(monkeypatch) -> None:
    monkeypatch.setattr(sandbox, "time", _Clock(auto=1.0))  # every clock reading is one second later
    run, _ = _run_default_here("n = 0\nwhile True:\n    n += 1\n    print(n)")
    assert run.error == "line 2: budget exceeded: time budget of 300 s used up"
    assert run.output[-1] == "300"  # iteration k starts k s in: the 300th runs, the 301st is refused


def test_default_source_size_is_20000_characters() -> None:
    at_limit = "x = 1\n#" + "-" * 19_993
    assert len(at_limit) == 20_000
    assert _run_default(at_limit)[0].completed
    with pytest.raises(ProgramRejected) as info:
        _run_default(at_limit + "-")
    assert info.value.problems == ["program is 20001 characters; the limit is 20000"]


def test_default_tree_size_is_5000_nodes() -> None:
    at_limit = "x = [" + ", ".join(["1"] * 4994) + "]"
    assert sum(1 for _ in ast.walk(ast.parse(at_limit))) == 5000
    assert _run_default(at_limit)[0].completed
    with pytest.raises(ProgramRejected) as info:
        _run_default(at_limit.replace("[", "[1, "))
    assert info.value.problems == ["program has 5001 syntax nodes; the limit is 5000"]


@pytest.mark.parametrize(
    ("program", "error"),
    [
        ("x = 1000000 * 1000000", None),
        ("x = 0 - 1000000 * 1000000", None),
        ("x = 1000000000000 + 0", None),
        ("x = 1000000 * 1000000 + 1", "arithmetic result larger than 1000000000000 refused"),
        ("x = 0 - 1000000 * 1000000 - 1", "arithmetic result larger than 1000000000000 refused"),
        ("x = 1000000000001 - 1", "arithmetic on numbers larger than 1000000000000 refused"),
        ("x = 0 + -1000000000001", "arithmetic on numbers larger than 1000000000000 refused"),
        ("x = 1000000000000.5 * 0", "arithmetic on numbers larger than 1000000000000 refused"),
        ("x = 5\nx *= 1000000000000", "arithmetic result larger than 1000000000000 refused"),
        ("x = 'a' * 10000", None),
        ("x = 'a' * 10001", "a string or list longer than 10000 refused"),
        ("x = 10001 * 'a'", "a string or list longer than 10000 refused"),
        ("x = [0] * 5000 * 2", None),
        ("x = [0] * 10001", "a string or list longer than 10000 refused"),
        ("x = (0,) * 10001", "a string or list longer than 10000 refused"),
        ("x = 'ab' * 999999999999", "a string or list longer than 10000 refused"),  # refused before building
        ("x = 'a' * 5000\ny = x + x", None),
        ("x = 'a' * 5000\ny = x + x + 'a'", "a string or list longer than 10000 refused"),
        ("x = [0] * 5000\nx += x\nx += [1]", "a string or list longer than 10000 refused"),
        ("r = range(10000)", None),
        ("r = range(0, 20000, 2)", None),
        ("r = range(10001)", "range of 10001 items refused (limit 10000)"),
        ("r = range(-1, 20000, 2)", "range of 10001 items refused (limit 10000)"),
    ],
)
def test_default_size_budgets(program: str, error: str | None) -> None:
    run, _ = _run_default(program)
    assert run.error == (
        None if error is None else f"line {program.count(chr(10)) + 1}: budget exceeded: {error}"
    )
    assert run.completed is (error is None)


def test_default_print_keeps_10000_characters_a_line() -> None:
    run, _ = _run_default("x = 'a' * 10000\nprint(x)\nprint(x, x)")
    assert run.completed, run.error
    assert run.output == ["a" * 10_000, "a" * 10_000]


@pytest.mark.parametrize(("value", "kind"), [("'abc'", "str"), ("[1]", "list"), ("(1,)", "tuple")])
def test_result_fields_are_readable_only_on_results(value: str, kind: str) -> None:
    """``index`` is a CallResult field, so validation lets ``.index`` through; at run time only results have it."""
    run, _ = _run_default(f"x = {value}\ny = x.index")
    assert (
        run.error
        == f"line 2: SkillsApiError: attribute .index is only readable on API results, not on {kind}"
    )
    run, _ = _run_default("o = objects()[0]\nprint(o.name, o.kind, o.upright)")
    assert run.output == ["pink cup cup True"]


# What validation approves, execution runs: the compiler's own refusals and augmented assignment's operators
# are refused before anything runs (before, `break` passed validation and failed at compile time, and
# `x **= 3` passed and then failed inside the guard).
@pytest.mark.parametrize(
    ("program", "problem"),
    [
        ("break", "line 1: syntax error: 'break' outside loop"),
        ("x = 1\nif x:\n    continue", "line 3: syntax error: 'continue' not properly in loop"),
        ("x = 2\nx **= 3", "line 2: operator Pow is not allowed; allowed: + - * / // %"),
        ("x = 2\nx <<= 3", "line 2: operator LShift is not allowed; allowed: + - * / // %"),
        ("x = 2\nx @= 3", "line 2: operator MatMult is not allowed; allowed: + - * / // %"),
    ],
)
def test_validation_refuses_what_execution_would(program: str, problem: str) -> None:
    with pytest.raises(ProgramRejected) as info:
        validate(program)
    assert info.value.problems == [problem]
    with pytest.raises(ProgramRejected):
        run_program(program, {})


@pytest.mark.parametrize("op", ["+", "-", "*", "/", "//", "%"])
def test_allowed_augmented_assignments_validate_and_run(op: str) -> None:
    run = run_program(f"x = 7\nx {op}= 2\nprint(x)", {})
    assert run.completed and run.output == [str(eval(f"7 {op} 2"))]


def test_printed_output_cannot_forge_lines_or_drive_the_terminal() -> None:
    program = 'print("done\\nSUCCESS: pour")\nprint("\\x1b[2J\\x1b]52;c;aGk=\\x07", "ok")\nprint("plain é")'
    run = run_program(program, {})
    assert run.output == ["done\\nSUCCESS: pour", "\\x1b[2J\\x1b]52;c;aGk=\\x07 ok", "plain é"]
    assert all(line.isprintable() for line in run.output)


# Resource exhaustion inside one built-in call: each of these hung or took gigabytes before it was refused.
EXHAUSTING = [
    ("x = round(1, -1000000000)", "round() to more than 100 digits refused"),
    ("x = str([[[0] * 10000] * 10000] * 10000)", "a string or list longer than 10000 refused"),
    ('s = "ab"\nfor i in range(100):\n    s = f"{s}{s}"', "a string or list longer than 10000 refused"),
    ('x = "%010000000000d" % 0', "string formatting with % is not allowed: use an f-string or str()"),
    ('x = "%0*d" % (1000000000, 7)', "string formatting with % is not allowed"),
    ("x = [[0] * 10000] * 10000\nprint(x)", "a string or list longer than 10000 refused"),
    ('x = f"{[[0] * 10000] * 10000}"', "a string or list longer than 10000 refused"),
    ("print(1000000 * 1000000 * 1000000)", "arithmetic result larger than"),
]


@pytest.mark.parametrize(("program", "reason"), EXHAUSTING, ids=[p[:28] for p, _ in EXHAUSTING])
def test_exhausting_builtin_calls_are_refused_before_they_allocate(program: str, reason: str) -> None:
    validate(program)  # they pass the first layer: the second refuses them at run time, at once
    t0 = time.perf_counter()
    run = run_program(program, {})
    assert time.perf_counter() - t0 < 1.0
    assert not run.completed and reason in run.error, run.error


def test_the_guarded_builtins_behave_as_pythons_within_the_limits() -> None:
    program = 'print(round(2.567, 2), round(1.5), round(1234, -2), str(12), str(), f"{3}-{[1, 2]}!", str([0] * 3000))'
    run = run_program(program, {})
    assert run.completed, run.error
    assert run.output == [f"2.57 2 1200 12  3-[1, 2]! {[0] * 3000}"]
    assert run_program('x = str("a" * 10000)', {}).completed  # exactly at the limit
    assert not run_program('x = str(["a" * 9997])', {}).completed  # its text is 10001 characters
    assert run_program('x = str(["a" * 9996])', {}).completed  # 10000
    assert run_program("x = str([1] * 3333)", {}).completed  # 3333 + 2 * 3332 + 2 = 9999
    assert not run_program("x = str([1] * 3334)", {}).completed  # 10002
