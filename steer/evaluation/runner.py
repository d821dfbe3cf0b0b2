"""Run evaluation suites for several methods (policies, the oracle), optionally in worker processes.

A method is named by a :class:`MethodSpec` (``oracle`` or a checkpoint directory); trials are rebuilt in each
worker from ``(suite, episodes, seed)`` because their scorers are closures, and the rows come back as plain
data in trial order, so the result does not depend on the worker count.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from steer.evaluation.executors import Executor, OracleExecutor, PolicyExecutor
from steer.evaluation.harness import EvalError, build_trials, run_trials


@dataclass(frozen=True)
class MethodSpec:
    """One evaluated method: a label and ``oracle`` or a checkpoint path (language read from its config).

    ``termination``: how a policy's commands end, ``head`` or ``state``; ``gripper``: ``policy`` or ``hold``
    (:class:`steer.evaluation.executors.PolicyExecutor`). The oracle ends with its script. ``pour_side``:
    this method's wording of the pour's grasp (:data:`steer.evaluation.harness.POUR_SIDES`), or None for
    :func:`evaluate`'s.
    """

    label: str
    source: str
    termination: str = "state"
    gripper: str = "policy"
    pour_side: str | None = None
    pour_into: bool = True  # the pouring program carries the cup over the bowl (the policy knows "move")

    def make_executor(self) -> tuple[Executor, str]:
        """``(executor, language)`` for this method (loads the checkpoint; imports torch)."""
        if self.source == "oracle":
            return OracleExecutor(), "dense"
        if not (Path(self.source) / "model.safetensors").is_file():
            raise EvalError(
                f"{self.source} is not a policy checkpoint (no model.safetensors); train one with "
                "`steer train` or pass --policy PATH"
            )
        import torch

        torch.set_num_threads(1)
        import steer

        policy = steer.load_policy(self.source)
        return PolicyExecutor(
            policy, self.label, self.termination, gripper=self.gripper
        ), policy.config.labels


def _worker(args: tuple[MethodSpec, str, int, int, list[int], str]) -> list[dict[str, Any]]:
    method, suite, episodes, seed, indices, pour_side = args
    executor, language = method.make_executor()
    trials = build_trials(suite, episodes, seed, method.pour_side or pour_side, method.pour_into)
    rows = list(run_trials(executor, language, [trials[i] for i in indices]))
    for r in rows:
        r["method"] = method.label
    return rows


def evaluate(
    methods: list[MethodSpec],
    suite: str,
    episodes: int,
    seed: int,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
    pour_side: str = "plain",
) -> dict[str, list[dict[str, Any]]]:
    """Rows per method label for ``suite`` (``all`` for every suite).

    Args:
        workers: processes; each runs a contiguous slice of trials with its own simulator and policy copy.
        progress: called with the number of trials just finished.
        pour_side: how the pouring program words its grasp (:data:`steer.evaluation.harness.POUR_SIDES`).
    """
    n = len(build_trials(suite, episodes, seed, pour_side))
    out: dict[str, list[dict[str, Any]]] = {}
    for method in methods:
        if workers <= 1:
            executor, language = method.make_executor()
            rows = []
            trials = build_trials(suite, episodes, seed, method.pour_side or pour_side, method.pour_into)
            for row in run_trials(executor, language, trials):
                row["method"] = method.label
                rows.append(row)
                if progress:
                    progress(1)
        else:
            chunks = [list(range(n))[i::workers] for i in range(workers)]
            # Small jobs of interleaved trials keep both workers busy; order is restored below.
            jobs = [
                (method, suite, episodes, seed, idx[j : j + 4], pour_side)
                for idx in chunks
                for j in range(0, len(idx), 4)
            ]
            rows_by_index: dict[int, dict] = {}
            ctx = mp.get_context("spawn")
            with ctx.Pool(workers) as pool:
                for (_, _, _, _, idx, _), res in zip(jobs, pool.imap(_worker, jobs), strict=True):
                    for i, row in zip(idx, res, strict=True):
                        rows_by_index[i] = row
                    if progress:
                        progress(len(idx))
            rows = [rows_by_index[i] for i in range(n)]
        out[method.label] = rows
    return out
