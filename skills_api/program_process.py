"""Planner programs in their own process: the sandbox's second wall, under OS limits.

:func:`run_isolated` validates a program here (the AST checks stay the first layer), then runs it in a fresh
Python process (spawned, never forked from this one, which holds the simulator) that can compute but not touch
anything: it starts in an empty temporary directory with no inherited descriptors but its two pipes, may not
write files (``RLIMIT_FSIZE`` 0), and is capped in memory (``RLIMIT_AS``) and CPU time (``RLIMIT_CPU``).
Every skill call the program makes is a message to this process, which owns the robot, makes the call on the
session and answers with the result's fields; the child rebuilds them as read-only records, so the program
reads ``r.success`` or ``o.position`` as before. Messages are JSON lines, never pickles, so nothing the child
sends can run code here.

When a limit is hit the child is killed and the run ends with an error naming the limit (``ProgramRun.error``,
as for the in-process budgets); the robot is left as the last finished call left it. The program's
``print`` output, its loop, call and size budgets are the in-process sandbox's
(:func:`skills_api.sandbox.run_program`), which is what the child runs.

The child is started by :func:`run_isolated` only; it reads one request on stdin.
"""

from __future__ import annotations

import dataclasses
import json
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

from skills_api.errors import SkillsApiError
from skills_api.sandbox import ProgramRun, SandboxLimits, run_program, validate

#: Beyond the program's wall-time budget, how long the child may take to report before it is killed.
GRACE_SECONDS = 1.0

# The child imports this very copy of the package (isolated mode ignores PYTHONPATH and the working directory).
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_BOOT = "import sys; sys.path.insert(0, {root}); from skills_api.program_process import _child; sys.exit(_child())"


def run_isolated(
    session: Any,
    source: str,
    limits: SandboxLimits | None = None,
    stop_on_failure: bool = True,
    on_result: Callable[[Any], None] | None = None,
    api_names: tuple[str, ...] | None = None,
) -> ProgramRun:
    """Run ``source`` in its own process against ``session``'s skill API (:data:`PROGRAM_API` by default).

    The calls land in :attr:`ProgramRun.calls` as the session's own results (tagged with their program line
    through ``session.current_line``), ``on_result`` sees each as it returns, and ``stop_on_failure`` ends the
    program at the first failed call, as :func:`skills_api.sandbox.run_in_session` does in-process.

    Raises:
        ProgramRejected: validation refused the program (nothing ran, no process started).
    """
    from skills_api.session import PROGRAM_API, RESULT_ATTRIBUTES

    limits = limits or SandboxLimits()
    names = tuple(PROGRAM_API if api_names is None else api_names)
    validate(source, names, RESULT_ATTRIBUTES, limits)
    request = {
        "source": source,
        "api": list(names),
        "attributes": sorted(RESULT_ATTRIBUTES),
        "limits": dataclasses.asdict(limits),
        "stop_on_failure": stop_on_failure,
    }
    run = ProgramRun()
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="steer-program-") as cwd:
        child = subprocess.Popen(
            [sys.executable, "-I", "-B", "-c", _BOOT.format(root=repr(_ROOT))],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            cwd=cwd,
            env={"PATH": os.defpath},
            close_fds=True,
        )
        try:
            _serve(child, request, session, run, limits, on_result, t0)
        finally:
            if child.poll() is None:
                child.kill()
            child.wait()
            for stream in (child.stdin, child.stdout, child.stderr):
                if stream is not None:
                    stream.close()
            session.current_line = None
    run.duration_s = round(time.monotonic() - t0, 4)
    return run


def _serve(
    child: subprocess.Popen,
    request: dict[str, Any],
    session: Any,
    run: ProgramRun,
    limits: SandboxLimits,
    on_result: Callable[[Any], None] | None,
    t0: float,
) -> None:
    """Answer the child's calls until it reports; fill ``run``."""
    assert child.stdin is not None and child.stdout is not None
    _send(child, request)
    deadline = t0 + limits.max_seconds + GRACE_SECONDS
    reader = selectors.DefaultSelector()
    reader.register(child.stdout, selectors.EVENT_READ)
    calls = 0
    while True:
        line = _read_line(child, reader, deadline)
        if line is None:
            run.error = _death(child, deadline, limits)
            return
        message = json.loads(line)
        if "done" in message:
            done = message["done"]
            run.completed, run.error = bool(done["completed"]), done["error"]
            run.output = [str(o) for o in done["output"]]
            return
        calls += 1
        if calls > limits.max_calls:  # the child counts too: this one holds even if the child did not
            run.error = f"budget exceeded: call budget of {limits.max_calls} API calls used up"
            return
        _send(child, _answer(session, message, run, on_result))
        # A call that ran past the budget is the robot's time: the child, not this deadline, refuses what
        # comes next (its own check before each call and loop turn), as in-process; this kill stays the net
        # for a child stuck in one builtin, GRACE_SECONDS after the last answer at the latest.
        deadline = max(deadline, time.monotonic() + GRACE_SECONDS)


def _answer(
    session: Any, message: dict[str, Any], run: ProgramRun, on_result: Callable[[Any], None] | None
) -> dict[str, Any]:
    """Make one skill call on the session; the reply carries the result's fields or the error."""
    session.current_line = message.get("line")
    try:
        result = getattr(session, message["call"])(*message["args"], **message["kwargs"])
    except Exception as err:  # as in-process: the program's error line names it (a wrong argument, ...)
        return {"error": {"type": type(err).__name__, "message": str(err)}}
    if hasattr(result, "success"):
        run.calls.append(result)
        if on_result is not None:
            on_result(result)
    return {"result": _plain(result)}


def _plain(value: Any) -> Any:
    """A result as JSON-ready data: dataclasses as ``{"__record__": fields}``, tuples as
    ``{"__tuple__": items}`` (a program adds lists to lists, and indexes positions as tuples)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return {"__record__": fields, "type": type(value).__name__}
    if isinstance(value, tuple):
        return {"__tuple__": [_plain(v) for v in value]}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def _send(child: subprocess.Popen, message: dict[str, Any]) -> None:
    assert child.stdin is not None
    try:
        child.stdin.write(json.dumps(message).encode() + b"\n")
        child.stdin.flush()
    except BrokenPipeError:
        pass  # the child died: its exit is read next


def _read_line(child: subprocess.Popen, reader: selectors.BaseSelector, deadline: float) -> bytes | None:
    """The child's next message line, or None if it died or the deadline passed (the child then killed)."""
    assert child.stdout is not None
    while True:
        left = deadline - time.monotonic()
        if left <= 0 or not reader.select(timeout=left):
            if time.monotonic() >= deadline:
                child.kill()
                return None
            continue
        line = child.stdout.readline()
        return line or None


def _death(child: subprocess.Popen, deadline: float, limits: SandboxLimits) -> str:
    """Why the child ended without reporting, naming the limit it hit."""
    code = child.wait()
    if time.monotonic() >= deadline:
        return f"budget exceeded: time budget of {limits.max_seconds:g} s used up (the program was stopped)"
    if code in (-signal.SIGXCPU, -signal.SIGKILL):
        return f"budget exceeded: CPU limit of {limits.max_cpu_seconds} s used up (the program was stopped)"
    if code == -signal.SIGXFSZ:
        return "budget exceeded: programs may not write files (the program was stopped)"
    tail = (child.stderr.read()[-300:] if child.stderr else b"").decode(errors="replace").strip()
    if "MemoryError" in tail:
        return (
            f"budget exceeded: memory limit of {limits.max_memory_mb} MiB used up (the program was stopped)"
        )
    return f"the program's process ended unexpectedly (exit code {code})" + (f": {tail}" if tail else "")


# ------------------------------------------------------------------------------------------------------------
# The child


class Record:
    """A read-only result the parent sent: its fields as attributes (what a program reads, ``r.success``)."""

    def __init__(self, fields: dict[str, Any], type_name: str = "Record"):
        object.__setattr__(self, "_fields", fields)
        object.__setattr__(self, "_type", type_name)
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("API results are read-only")

    def __repr__(self) -> str:  # as the dataclass it stands for prints
        return f"{self._type}(" + ", ".join(f"{k}={v!r}" for k, v in self._fields.items()) + ")"


def _rebuild(value: Any) -> Any:
    if isinstance(value, dict) and "__record__" in value:
        return Record({k: _rebuild(v) for k, v in value["__record__"].items()}, value.get("type", "Record"))
    if isinstance(value, dict) and "__tuple__" in value:
        return tuple(_rebuild(v) for v in value["__tuple__"])
    if isinstance(value, list):
        return [_rebuild(v) for v in value]
    return value


def _limit_self(limits: SandboxLimits) -> None:
    """The OS limits, set before the program is even parsed here."""
    import resource

    mem = limits.max_memory_mb * 2**20
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
    resource.setrlimit(resource.RLIMIT_CPU, (limits.max_cpu_seconds, limits.max_cpu_seconds))
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))


def _child() -> int:
    """Read the request, run the program, forward each skill call to the parent, report."""
    stdin, stdout = sys.stdin.buffer, sys.stdout.buffer
    request = json.loads(stdin.readline())
    limits = SandboxLimits(**request["limits"])
    _limit_self(limits)
    errors = __import__("skills_api.errors", fromlist=["*"])

    def remote(name: str) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            line = sys._getframe(2).f_lineno  # the program's frame, above the sandbox's wrapper
            message = {"call": name, "args": args, "kwargs": kwargs, "line": line}
            stdout.write(json.dumps(message, default=str).encode() + b"\n")
            stdout.flush()
            reply = json.loads(stdin.readline())
            if "error" in reply:
                kind = getattr(errors, reply["error"]["type"], None)
                if not (isinstance(kind, type) and issubclass(kind, Exception)):
                    kind = {"TypeError": TypeError, "ValueError": ValueError}.get(reply["error"]["type"])
                raise (kind or SkillsApiError)(reply["error"]["message"])
            return _rebuild(reply["result"])

        return call

    run = run_program(
        request["source"],
        {name: remote(name) for name in request["api"]},
        limits,
        stop_on_failure=request["stop_on_failure"],
        result_types=(Record,),
        attributes=frozenset(request["attributes"]),
    )
    error = run.error
    if error and ": MemoryError" in error:
        line = error.split(":", 1)[0]
        error = f"{line}: budget exceeded: memory limit of {limits.max_memory_mb} MiB used up"
    done = {"completed": run.completed, "error": error, "output": run.output}
    stdout.write(json.dumps({"done": done}).encode() + b"\n")
    stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(_child())
