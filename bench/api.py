"""Benchmark: per-call overhead of the skill API over HTTP (loopback) versus in-process, of a program's own
process versus running it in this one, and sandbox validation.

    python bench/api.py [--calls 300]

The call measured is ``objects()`` / ``GET /scene`` (the cheapest real call: the same work in both paths), so
the difference is the HTTP, JSON, pydantic and worker-thread overhead a primitive call also pays once.
Primitive calls themselves take hundreds of control steps (seconds). Prints the machine it ran on.
Targets: HTTP overhead at most 3 ms per call; a program's own process at most 2 ms more per call.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from steer_common.machine import describe_machine

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

POUR = """grasp("pink cup", "side")
lift("pink cup")
reorient("pink cup", "horizontal")
reorient("pink cup", "vertical")
place("pink cup")
"""


def timed(fn, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--calls", type=int, default=300)
    args = ap.parse_args()
    import httpx

    from skills_api import Session, SessionConfig, validate
    from skills_api.server import BackgroundServer, create_app

    print(f"machine: {describe_machine()}")
    session = Session(SessionConfig(backend="reference"))
    session.reset(0)
    for _ in range(20):
        session.objects()
    inproc = timed(session.objects, args.calls)
    app = create_app(session)
    with BackgroundServer(app) as url, httpx.Client(base_url=url) as client:
        for _ in range(20):
            client.get("/scene").raise_for_status()
        http = timed(lambda: client.get("/scene").raise_for_status(), args.calls)
    mi, mh = statistics.median(inproc), statistics.median(http)
    p95 = sorted(http)[int(0.95 * len(http)) - 1]
    print(f"in-process objects():   median {mi * 1e3:.3f} ms")
    print(
        f"HTTP GET /scene:        median {mh * 1e3:.3f} ms, p95 {p95 * 1e3:.3f} ms ({args.calls} calls, loopback)"
    )
    print(
        f"HTTP overhead per call: {(mh - mi) * 1e3:.3f} ms (target <= 3 ms); ratio HTTP / in-process = {mh / mi:.1f}x"
    )
    # A program of 40 objects() calls in its own process (the shipped path) against the same program in this
    # process (the engine the child runs): the difference per call is the pipe and JSON round trip.
    from skills_api.program_process import run_isolated
    from skills_api.sandbox import run_program

    program = "o = objects()\n" * 40
    api = {"objects": session.objects}
    here = timed(lambda: run_program(program, api), 20)
    child = timed(lambda: run_isolated(session, program, api_names=("objects",)), 20)
    start = timed(lambda: run_isolated(session, "x = 1", api_names=("objects",)), 20)
    mh_, mc, ms = statistics.median(here), statistics.median(child), statistics.median(start)
    print(f"program of 40 objects() calls: in-process {mh_ * 1e3:.1f} ms, own process {mc * 1e3:.1f} ms")
    print(
        f"own process: start {ms * 1e3:.1f} ms per program; per call {(mc - ms - mh_) / 40 * 1e3:.3f} ms more "
        f"(target <= 2 ms); ratio own / in-process per program = {mc / mh_:.1f}x"
    )
    big = POUR * 40
    for name, src in (("pour (5 calls)", POUR), (f"200 calls, {len(big)} chars", big)):
        times = timed(lambda s=src: validate(s), 200)
        print(f"sandbox validate {name}: median {statistics.median(times) * 1e3:.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
