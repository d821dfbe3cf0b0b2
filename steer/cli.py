"""The ``steer`` command: one entry point, one subcommand module per job.

Each subcommand lives in ``steer/commands/<name>.py`` and defines ``add_parser(subparsers)`` and
``run(args) -> int``. Modules are imported only when their subcommand runs (and for ``--help`` they are
imported for their parser alone), so ``steer --help`` never imports torch, robosuite or lerobot.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading

#: Subcommand modules under ``steer.commands``, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = ("collect", "relabel", "train", "eval", "run", "serve", "demo", "view", "roam")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="steer",
        description="Language-steerable robot skills: collect demonstrations, relabel them with STEER "
        "primitives, train and evaluate steerable policies, and drive them from planners.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"steer.commands.{name}")
        p = module.add_parser(sub)
        p.set_defaults(_module=module)
    return parser


def _exit_on_sigterm(signum: int, frame: object) -> None:
    # SIGTERM's default action ends this process at once and orphans its worker processes (`steer eval
    # --workers`, `steer collect --workers` go on computing with nobody to report to). As SystemExit it
    # unwinds instead: the worker pools' context managers terminate the workers, atomic writes clean up.
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_module", None):
        parser.print_help()
        return 2
    # signal handlers can only be set from the main thread; called in-process (tests, notebooks), the
    # caller's handler is put back afterwards
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        return int(args._module.run(args) or 0)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
