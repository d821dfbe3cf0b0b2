"""Evaluation of steerable policies: suites of episodes scored from simulator state (``steer eval``).

- :mod:`steer.evaluation.executors`: who runs the commands (a learned policy, or the scripted oracle); the
  skill API's backends are executors too.
- :mod:`steer.evaluation.harness`: trials, episodes and the four suites (steerability, new objects, pouring,
  object naming).
- :mod:`steer.evaluation.report`: summaries, confusion matrices and the console table.

Importing this package does not import torch or robosuite.
"""

from steer.evaluation.executors import Command, CommandResult, Executor, OracleExecutor, PolicyExecutor
from steer.evaluation.harness import SUITES, EvalError, Trial, build_trials, run_trials
from steer.evaluation.report import format_table, summarize

__all__ = [
    "SUITES",
    "Command",
    "CommandResult",
    "EvalError",
    "Executor",
    "OracleExecutor",
    "PolicyExecutor",
    "Trial",
    "build_trials",
    "format_table",
    "run_trials",
    "summarize",
]
