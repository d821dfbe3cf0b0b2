"""The sandbox for planner-written programs: parse, validate against an allow-list, then run with budgets.

A program may only call the skill API (``grasp``, ``lift``, ``reorient``, ``place``, ``objects``) and a few
harmless builtins (``range``, ``len``, ``min``, ``max``, ``abs``, ``round``, ``print``, ``str``, ``int``,
``float``, ``bool``), assign plain names, read documented fields of API results (``r.success``,
``o.position``...), index lists, and use ``if``/``for``/``while``/``break``/``continue``/``pass`` with literals
and arithmetic. Everything else is refused before anything runs: imports, function/class definitions, lambdas,
comprehensions, ``try``/``with``/``raise``/``global``/``del``, ``**``, method calls, any attribute outside the
result fields, names starting with ``_`` (dunders included), ``exec``/``eval``/``open``/``getattr``... Each
refusal says what was refused, on which line, and what to write instead.

At run time the program executes with no builtins but the allowed ones, under a wall-time budget, a cap on
API calls and loop iterations, and with arithmetic and ``range`` guarded against huge values; the robot's own
step budget is the session's.

Example::

    from skills_api.sandbox import validate, run_in_session
    validate('grasp("pink cup", "side")\\nlift("pink cup")')      # raises ProgramRejected if refused
    run = run_in_session(session, source)                          # ProgramRun with calls and output
"""

from __future__ import annotations

import ast
import builtins
import operator
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from skills_api.errors import ProgramBudgetExceeded, ProgramRejected, SkillsApiError

FILENAME = "<program>"

#: Builtins a program may call.
SAFE_BUILTIN_NAMES: tuple[str, ...] = (
    "range",
    "len",
    "min",
    "max",
    "abs",
    "round",
    "print",
    "str",
    "int",
    "float",
    "bool",
)
CONSTANT_NAMES = ("True", "False", "None")
#: The most digits ``round`` may round to, either way.
MAX_ROUND_DIGITS = 100

_FORBIDDEN_CALLS = {
    "exec": "running code from strings",
    "eval": "running code from strings",
    "compile": "running code from strings",
    "open": "file access",
    "__import__": "imports",
    "input": "reading from the terminal",
    "breakpoint": "the debugger",
    "exit": "exiting the process",
    "quit": "exiting the process",
    "getattr": "introspection",
    "setattr": "introspection",
    "delattr": "introspection",
    "hasattr": "introspection",
    "globals": "introspection",
    "locals": "introspection",
    "vars": "introspection",
    "dir": "introspection",
    "type": "introspection",
    "object": "introspection",
    "help": "introspection",
    "memoryview": "raw memory",
}

_STATEMENT_HINTS = {
    ast.Import: "imports are not allowed: the API functions are already available",
    ast.ImportFrom: "imports are not allowed: the API functions are already available",
    ast.FunctionDef: "defining functions is not allowed: write the calls out, or use a for loop",
    ast.AsyncFunctionDef: "defining functions is not allowed",
    ast.ClassDef: "defining classes is not allowed",
    ast.Lambda: "lambda is not allowed",
    ast.With: "'with' is not allowed (no files or resources)",
    ast.AsyncWith: "'async with' is not allowed",
    ast.Try: "try/except is not allowed: check results with 'if not r.success:' instead",
    ast.Raise: "raise is not allowed: stop with 'break' or let the program end",
    ast.Global: "global is not allowed",
    ast.Nonlocal: "nonlocal is not allowed",
    ast.Delete: "del is not allowed",
    ast.Assert: "assert is not allowed: use 'if' instead",
    ast.ListComp: "comprehensions are not allowed: use a for loop",
    ast.SetComp: "comprehensions are not allowed: use a for loop",
    ast.DictComp: "comprehensions are not allowed: use a for loop",
    ast.GeneratorExp: "generator expressions are not allowed: use a for loop",
    ast.Yield: "yield is not allowed",
    ast.YieldFrom: "yield is not allowed",
    ast.Await: "await is not allowed",
    ast.AsyncFor: "async for is not allowed",
    ast.NamedExpr: "the walrus operator := is not allowed: assign on its own line",
    ast.Starred: "*args unpacking is not allowed: pass arguments one by one",
    ast.Set: "set literals are not allowed: use a list",
}

_ALLOWED_NODES: tuple[type, ...] = (
    ast.Module,
    ast.Expr,
    ast.Assign,
    ast.AugAssign,
    ast.For,
    ast.While,
    ast.If,
    ast.Break,
    ast.Continue,
    ast.Pass,
    ast.Call,
    ast.keyword,
    ast.Name,
    ast.Constant,
    ast.List,
    ast.Tuple,
    ast.Dict,
    ast.Compare,
    ast.BoolOp,
    ast.UnaryOp,
    ast.BinOp,
    ast.IfExp,
    ast.Subscript,
    ast.Slice,
    ast.Attribute,
    ast.JoinedStr,
    ast.FormattedValue,
    ast.Load,
    ast.Store,
    ast.boolop,
    ast.cmpop,
    ast.unaryop,
    ast.operator,
)

_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv,
    ast.Mod: operator.mod,
}


@dataclass
class SandboxLimits:
    """Budgets of one program.

    Attributes:
        max_seconds: wall time for the whole program (checked before each API call and loop iteration).
        max_calls: API calls (grasp, lift, reorient, move, place, objects) per program.
        max_iterations: loop iterations over the whole program.
        max_source_chars: longest accepted source.
        max_nodes: largest accepted syntax tree.
        max_int: largest integer magnitude arithmetic may produce.
        max_len: longest string or list arithmetic or ``range`` may produce.
        max_memory_mb: memory (address space) the program's own process may map
            (:mod:`skills_api.program_process`; Python itself takes about 30 MiB of it).
        max_cpu_seconds: CPU time the program's own process may use (waiting for the robot costs none).
    """

    max_seconds: float = 300.0
    max_calls: int = 40
    max_iterations: int = 1000
    max_source_chars: int = 20_000
    max_nodes: int = 5_000
    max_int: int = 10**12
    max_len: int = 10_000
    max_memory_mb: int = 512
    max_cpu_seconds: int = 10


@dataclass
class ProgramRun:
    """What running a program did.

    Attributes:
        calls: results of the API calls that changed the robot (grasp, lift, reorient, move, place), in order.
        output: lines the program printed, one per ``print`` call, control characters escaped
            (:func:`printable`).
        completed: it ran to its end without error, budget stop or failure stop.
        error: why it stopped early (a budget, a failed call with ``stop_on_failure``, an API error, a
            Python error in the program), with the line; None when completed.
        duration_s: wall time.
    """

    calls: list[Any] = field(default_factory=list)
    output: list[str] = field(default_factory=list)
    completed: bool = False
    error: str | None = None
    duration_s: float = 0.0

    @property
    def all_succeeded(self) -> bool:
        return self.completed and all(getattr(c, "success", True) for c in self.calls)


class _Validator(ast.NodeVisitor):
    def __init__(self, api_names: set[str], attributes: frozenset[str]):
        self.api = api_names
        self.attributes = attributes
        self.problems: list[str] = []
        self.stored: set[str] = set()

    def refuse(self, node: ast.AST, message: str) -> None:
        self.problems.append(f"line {getattr(node, 'lineno', '?')}: {message}")

    def generic_visit(self, node: ast.AST) -> None:
        hint = _STATEMENT_HINTS.get(type(node))
        if hint:
            self.refuse(node, hint)
            return
        if not isinstance(node, _ALLOWED_NODES):
            self.refuse(node, f"{type(node).__name__} is not allowed in programs")
            return
        super().generic_visit(node)

    def visit_Name(self, node: ast.Name) -> None:
        name = node.id
        if name.startswith("_"):
            self.refuse(node, f"name {name!r} is not allowed: names starting with '_' are reserved")
        elif isinstance(node.ctx, ast.Store):
            if name in self.api or name in SAFE_BUILTIN_NAMES or name in _FORBIDDEN_CALLS:
                self.refuse(
                    node, f"assigning to {name!r} is not allowed: it is a built-in name; pick another"
                )
            self.stored.add(name)
        elif name in _FORBIDDEN_CALLS:
            self.refuse(node, f"{name!r} is not allowed (no {_FORBIDDEN_CALLS[name]} in programs)")

    def visit_Call(self, node: ast.Call) -> None:
        f = node.func
        if isinstance(f, ast.Name):
            if f.id in _FORBIDDEN_CALLS:
                self.refuse(
                    node, f"calling {f.id}() is not allowed (no {_FORBIDDEN_CALLS[f.id]} in programs)"
                )
            elif f.id not in self.api and f.id not in SAFE_BUILTIN_NAMES and not f.id.startswith("_"):
                allowed = ", ".join([*sorted(self.api), *SAFE_BUILTIN_NAMES])
                self.refuse(node, f"calling {f.id}() is not allowed; callable: {allowed}")
        elif isinstance(f, ast.Attribute):
            self.refuse(node, f"method calls (.{f.attr}()) are not allowed: call API functions directly")
        else:
            self.refuse(node, "only named functions can be called")
        for kw in node.keywords:
            if kw.arg is None:
                self.refuse(node, "**kwargs unpacking is not allowed: pass keyword arguments one by one")
        self.generic_visit(node)

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if node.attr.startswith("_"):
            self.refuse(node, f"attribute {node.attr!r} is not allowed: no underscore or dunder attributes")
        elif node.attr not in self.attributes:
            self.refuse(
                node,
                f"attribute .{node.attr} is not allowed: only fields of API results "
                f"({', '.join(sorted(self.attributes))})",
            )
        elif isinstance(node.ctx, ast.Store):
            self.refuse(node, f"assigning to .{node.attr} is not allowed: results are read-only")
        self.generic_visit(node)

    def visit_BinOp(self, node: ast.BinOp) -> None:
        if type(node.op) not in _BINOPS:
            self.refuse(node, f"operator {type(node.op).__name__} is not allowed; allowed: + - * / // %")
        self.generic_visit(node)

    def visit_AugAssign(self, node: ast.AugAssign) -> None:
        # the guard rewrites ``x op= v`` as ``x = x op v``: the same operator rule, a plain name only
        if type(node.op) not in _BINOPS:
            self.refuse(node, f"operator {type(node.op).__name__} is not allowed; allowed: + - * / // %")
        self.generic_visit(node)

    def visit_FormattedValue(self, node: ast.FormattedValue) -> None:
        if node.format_spec is not None:
            self.refuse(node, "format specifications in f-strings are not allowed: use round() or str()")
        self.generic_visit(node)

    def visit_Subscript(self, node: ast.Subscript) -> None:
        if isinstance(node.ctx, ast.Store):
            self.refuse(node, "assigning to an item (x[i] = ...) is not allowed: assign a new name")
        self.generic_visit(node)

    def visit_Constant(self, node: ast.Constant) -> None:
        if isinstance(node.value, bytes):
            self.refuse(node, "bytes literals are not allowed")


def printable(text: str) -> str:
    """``text`` as one line with no control characters: newlines, escapes (ANSI colours, OSC 52 clipboard
    writes) and other non-printing characters written as Python escapes (``\\n``, ``\\x1b``), so that a
    program's output can never start a line of its own or drive the terminal."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def validate(
    source: str,
    api_names: tuple[str, ...] | set[str] | None = None,
    attributes: frozenset[str] | None = None,
    limits: SandboxLimits | None = None,
) -> ast.Module:
    """Parse and check ``source``; returns the tree or raises :class:`ProgramRejected` listing every refusal.

    Args:
        api_names: callable API functions (default: :data:`skills_api.session.PROGRAM_API`).
        attributes: readable result fields (default: :data:`skills_api.session.RESULT_ATTRIBUTES`).
    """
    if api_names is None or attributes is None:
        from skills_api.session import PROGRAM_API, RESULT_ATTRIBUTES

        api_names = PROGRAM_API if api_names is None else api_names
        attributes = RESULT_ATTRIBUTES if attributes is None else attributes
    limits = limits or SandboxLimits()
    api = set(api_names)
    if not isinstance(source, str):
        raise ProgramRejected([f"a program must be text, got {type(source).__name__}"])
    if len(source) > limits.max_source_chars:
        raise ProgramRejected(
            [f"program is {len(source)} characters; the limit is {limits.max_source_chars}"]
        )
    try:
        tree = ast.parse(source, filename=FILENAME, mode="exec")
    except SyntaxError as err:
        raise ProgramRejected([f"line {err.lineno}: syntax error: {err.msg}"]) from None
    except (RecursionError, MemoryError, ValueError) as err:
        raise ProgramRejected(
            [f"program cannot be parsed safely ({type(err).__name__}): nest less deeply"]
        ) from None
    n_nodes = sum(1 for _ in ast.walk(tree))
    if n_nodes > limits.max_nodes:
        raise ProgramRejected([f"program has {n_nodes} syntax nodes; the limit is {limits.max_nodes}"])
    v = _Validator(api, attributes)
    try:
        v.visit(tree)
    except RecursionError:
        raise ProgramRejected(["program is nested too deeply to check: write simpler expressions"]) from None
    known = api | set(SAFE_BUILTIN_NAMES) | set(CONSTANT_NAMES) | v.stored | set(_FORBIDDEN_CALLS)
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Name)
            and isinstance(node.ctx, ast.Load)
            and node.id not in known
            and not node.id.startswith("_")
        ):
            v.refuse(
                node, f"unknown name {node.id!r}: only API functions, allowed builtins and your own variables"
            )
    if v.problems:
        raise ProgramRejected(sorted(set(v.problems), key=_line_key))
    try:  # what only the compiler refuses ('break' outside a loop): refused here, not when run
        compile(tree, FILENAME, "exec", dont_inherit=True)
    except SyntaxError as err:
        raise ProgramRejected([f"line {err.lineno}: syntax error: {err.msg}"]) from None
    return tree


def _line_key(problem: str) -> tuple[int, str]:
    try:
        return int(problem.split(":", 1)[0].removeprefix("line ")), problem
    except ValueError:
        return 0, problem


class _Guard(ast.NodeTransformer):
    """Rewrites arithmetic and attribute reads into guarded helper calls and ticks every loop iteration."""

    def visit_BinOp(self, node: ast.BinOp) -> ast.AST:
        self.generic_visit(node)
        call = ast.Call(
            ast.Name("_sb_binop", ast.Load()),
            [ast.Constant(type(node.op).__name__), node.left, node.right],
            [],
        )
        return ast.copy_location(call, node)

    def visit_AugAssign(self, node: ast.AugAssign) -> ast.AST:
        self.generic_visit(node)
        target = node.target
        value = ast.Call(
            ast.Name("_sb_binop", ast.Load()),
            [ast.Constant(type(node.op).__name__), ast.Name(target.id, ast.Load()), node.value],
            [],
        )
        return ast.copy_location(ast.Assign([ast.Name(target.id, ast.Store())], value), node)

    def visit_Attribute(self, node: ast.Attribute) -> ast.AST:
        self.generic_visit(node)
        call = ast.Call(ast.Name("_sb_getattr", ast.Load()), [node.value, ast.Constant(node.attr)], [])
        return ast.copy_location(call, node)

    def visit_FormattedValue(self, node: ast.FormattedValue) -> ast.AST:
        # an f-string's value is checked for its printed size before Python formats it
        self.generic_visit(node)
        node.value = ast.copy_location(ast.Call(ast.Name("_sb_text", ast.Load()), [node.value], []), node)
        return node

    def visit_JoinedStr(self, node: ast.JoinedStr) -> ast.AST:
        self.generic_visit(node)
        return ast.copy_location(ast.Call(ast.Name("_sb_size", ast.Load()), [node], []), node)

    def _tick(self, node: ast.For | ast.While) -> ast.AST:
        self.generic_visit(node)
        tick = ast.Expr(ast.Call(ast.Name("_sb_tick", ast.Load()), [], []))
        node.body.insert(0, ast.copy_location(tick, node))
        return node

    visit_For = _tick
    visit_While = _tick


class _StopProgram(Exception):
    pass


@dataclass
class _Runtime:
    """One run's budget counters and the guarded helpers the rewritten program calls.

    The clock starts when the runtime is made, so build it just before the program runs.
    """

    limits: SandboxLimits
    result_types: tuple[type, ...]
    attributes: frozenset[str]
    line_hook: Callable[[int | None], None] | None = None
    stop_on_failure: bool = True
    on_result: Callable[[Any], None] | None = None
    run: ProgramRun = field(default_factory=ProgramRun)
    t0: float = field(default_factory=lambda: time.monotonic())
    used: dict[str, int] = field(default_factory=lambda: {"calls": 0, "iterations": 0})

    def check_time(self) -> None:
        if time.monotonic() - self.t0 > self.limits.max_seconds:
            raise ProgramBudgetExceeded(f"time budget of {self.limits.max_seconds:g} s used up")

    def spend(self, budget: str, limit: int, message: str) -> None:
        """Count one unit of ``budget`` (refused past ``limit``, ``message`` formatted with it), then the time."""
        self.used[budget] += 1
        if self.used[budget] > limit:
            raise ProgramBudgetExceeded(message.format(limit))
        self.check_time()

    def tick(self) -> None:
        self.spend("iterations", self.limits.max_iterations, "loop budget of {} iterations used up")

    def refuse_long(self) -> None:
        raise ProgramBudgetExceeded(f"a string or list longer than {self.limits.max_len} refused")

    def check_size(self, value: Any) -> Any:
        if isinstance(value, int) and abs(value) > self.limits.max_int:
            raise ProgramBudgetExceeded(f"arithmetic result larger than {self.limits.max_int} refused")
        if isinstance(value, str | list | tuple) and len(value) > self.limits.max_len:
            self.refuse_long()
        return value

    def text(self, value: Any) -> Any:
        """``value`` unchanged if its printed form fits :attr:`SandboxLimits.max_len`, measured before it is
        built (a list of lists of lists is cheap to make and huge to print) from below: brackets,
        separators, quotes and each scalar's own text."""
        budget = [self.limits.max_len]

        def spend(v: Any, nested: bool) -> None:
            if isinstance(v, list | tuple | dict):
                budget[0] -= 2 + 2 * max(len(v) - 1, 0)
            elif isinstance(v, str):
                budget[0] -= len(v) + 2 * nested
            else:
                budget[0] -= len(repr(v)) if isinstance(v, int | float | None) else 1
            if budget[0] < 0:
                self.refuse_long()
            if isinstance(v, list | tuple):
                for item in v:
                    spend(item, True)
            elif isinstance(v, dict):
                for k, item in v.items():
                    spend(k, True)
                    spend(item, True)

        spend(value, False)
        return value

    def str_(self, value: Any = "") -> str:
        return str(self.text(value))

    def round_(self, number: Any, ndigits: Any = None) -> Any:
        # int rounding to -10**9 digits computes 10**(10**9): refused before it starts
        if ndigits is not None and isinstance(ndigits, int) and abs(ndigits) > MAX_ROUND_DIGITS:
            raise ProgramBudgetExceeded(f"round() to more than {MAX_ROUND_DIGITS} digits refused")
        return round(number, ndigits)

    def binop(self, op: str, a: Any, b: Any) -> Any:
        fn = _BINOPS[getattr(ast, op)]
        if op == "Mod" and isinstance(a, str):
            # "%0100000000d" % 0 allocates its width before anything could check it
            raise ProgramBudgetExceeded("string formatting with % is not allowed: use an f-string or str()")
        if op == "Mult":
            # Checked before multiplying: 'ab' * 10**11 would otherwise be built before check_size saw it.
            seq, times = (a, b) if isinstance(a, str | list | tuple) else (b, a)
            if (
                isinstance(seq, str | list | tuple)
                and isinstance(times, int)
                and len(seq) * times > self.limits.max_len
            ):
                self.refuse_long()
        numbers = isinstance(a, int | float) and isinstance(b, int | float)
        if numbers and max(abs(a), abs(b)) > self.limits.max_int:
            raise ProgramBudgetExceeded(f"arithmetic on numbers larger than {self.limits.max_int} refused")
        return self.check_size(fn(a, b))

    def getattr_(self, obj: Any, name: str) -> Any:
        if not isinstance(obj, self.result_types) or name not in self.attributes or not hasattr(obj, name):
            raise SkillsApiError(
                f"attribute .{name} is only readable on API results, not on {type(obj).__name__}"
            )
        return getattr(obj, name)

    def range_(self, *args: int) -> range:
        r = range(*args)
        if len(r) > self.limits.max_len:
            raise ProgramBudgetExceeded(f"range of {len(r)} items refused (limit {self.limits.max_len})")
        return r

    def print_(self, *args: Any) -> None:
        text = " ".join(self.str_(a) for a in args)[: self.limits.max_len]
        self.run.output.append(printable(text))

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` under the call budget, tagged with the calling program line, its results recorded."""

        def call(*args: Any, **kwargs: Any) -> Any:
            self.spend("calls", self.limits.max_calls, "call budget of {} API calls used up")
            if self.line_hook is not None:
                self.line_hook(sys._getframe(1).f_lineno)
            result = fn(*args, **kwargs)
            if hasattr(result, "success"):
                self.run.calls.append(result)
                if self.on_result is not None:
                    self.on_result(result)
                if self.stop_on_failure and not result.success:
                    raise _StopProgram(
                        f"line {sys._getframe(1).f_lineno}: {name}() failed"
                        + (f" ({result.reason})" if getattr(result, "reason", None) else "")
                        + "; program stopped"
                    )
            return result

        call.__name__ = name
        return call

    def namespace(self, api: Mapping[str, Callable[..., Any]]) -> dict[str, Any]:
        """The program's globals: the allowed builtins (range and print guarded), the wrapped API, the guards."""
        allowed = {name: getattr(builtins, name) for name in SAFE_BUILTIN_NAMES}
        allowed.update({"range": self.range_, "print": self.print_, "str": self.str_, "round": self.round_})
        namespace: dict[str, Any] = {"__builtins__": allowed, "__name__": "program"}
        namespace.update({n: self.wrap(n, f) for n, f in api.items()})
        namespace.update({"_sb_binop": self.binop, "_sb_getattr": self.getattr_, "_sb_tick": self.tick})
        namespace.update({"_sb_text": self.text, "_sb_size": self.check_size})
        return namespace


def run_program(
    source: str,
    api: Mapping[str, Callable[..., Any]],
    limits: SandboxLimits | None = None,
    line_hook: Callable[[int | None], None] | None = None,
    stop_on_failure: bool = True,
    result_types: tuple[type, ...] | None = None,
    on_result: Callable[[Any], None] | None = None,
    attributes: frozenset[str] | None = None,
) -> ProgramRun:
    """Validate and run ``source`` with ``api`` as its only functions, in this process.

    Args:
        api: name -> callable exposed to the program (calls returning an object with ``success`` are the
            robot calls recorded in :attr:`ProgramRun.calls`).
        line_hook: called with the program line before each API call (and None after the run).
        stop_on_failure: end the program at the first call whose result has ``success`` False.
        result_types: types whose documented fields programs may read (default: the session's result types).
        on_result: called with each robot call's result as soon as it returns (for live printing).
        attributes: the result fields programs may read (default: the session's).

    Raises:
        ProgramRejected: validation refused the program (nothing ran).
    """
    if result_types is None or attributes is None:
        from skills_api.session import RESULT_ATTRIBUTES, RESULT_TYPES

        result_types = RESULT_TYPES if result_types is None else result_types
        attributes = RESULT_ATTRIBUTES if attributes is None else attributes
    limits = limits or SandboxLimits()
    tree = validate(source, tuple(api), attributes, limits)
    code = compile(ast.fix_missing_locations(_Guard().visit(tree)), FILENAME, "exec")
    rt = _Runtime(limits, result_types, attributes, line_hook, stop_on_failure, on_result)
    run = rt.run
    try:
        exec(code, rt.namespace(api))  # the tree was validated and guarded above
        run.completed = True
    except _StopProgram as stop:
        run.error = str(stop)
    except ProgramBudgetExceeded as err:
        run.error = f"line {_program_line(err)}: budget exceeded: {err}"
    except Exception as err:  # an API error, or a Python error in the program's own code
        run.error = f"line {_program_line(err)}: {type(err).__name__}: {err}"
    finally:
        if line_hook is not None:
            line_hook(None)
    run.duration_s = round(time.monotonic() - rt.t0, 4)
    return run


def _program_line(err: BaseException) -> int | str:
    tb = err.__traceback__
    line: int | str = "?"
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == FILENAME:
            line = tb.tb_lineno
        tb = tb.tb_next
    return line


def run_in_session(
    session: Any,
    source: str,
    limits: SandboxLimits | None = None,
    stop_on_failure: bool = True,
    on_result: Callable[[Any], None] | None = None,
) -> ProgramRun:
    """Run ``source`` against a :class:`skills_api.session.Session` in a process of its own, under OS limits
    (:func:`skills_api.program_process.run_isolated`); calls are tagged with their program line.

    Raises:
        ProgramRejected: validation refused the program (nothing ran).
    """
    from skills_api.program_process import run_isolated

    return run_isolated(session, source, limits, stop_on_failure, on_result)
