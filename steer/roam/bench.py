"""``steer roam bench``: every method over several single lives, in the paper's terms.

Per method: mean ± standard error and median of the steps to the goal (a failed life counts as ``cap``),
successes out of the seeds, falls, behavior-selection accuracy (share of steps whose behavior is relevant to
the active test condition, :attr:`Suite.relevant`), switch frequency, lives in which the robot turned more
than 90 degrees away from the goal (it cannot see its heading), and wall time. The ``oracle`` ceiling
(:mod:`steer.roam.ceiling`) also reports its probe. Also ID versus OOD values
before and after ROAM's critic fine-tuning, and optionally ROAM's sensitivity to ``beta``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from steer.rl.checkpoint import atomic_write_bytes
from steer.roam.behaviors import BehaviorSet
from steer.roam.deploy import METHODS, DeployConfig, LifeResult, prepare, run_life
from steer.roam.finetune import FinetuneConfig, finetune_critics, id_ood_values, roam_agents
from steer.roam.report import aggregate_lives, merge_into


def aggregate(results: list[LifeResult], cap: int) -> dict[str, Any]:
    """The table's figures for one method's lives (:func:`steer.roam.report.aggregate_lives`)."""
    return aggregate_lives([r.summary() for r in results], cap)


def run_bench(
    bset: BehaviorSet,
    methods: tuple[str, ...] = METHODS,
    seeds: int = 10,
    deploy: DeployConfig | None = None,
    ft: FinetuneConfig | None = None,
    betas: tuple[float, ...] = (),
    json_path: str | Path | None = None,
    record_dir: str | Path | None = None,
    log: Callable[[str], None] | None = print,
    behaviors_dir: str | Path | None = None,
    first_seed: int = 0,
) -> dict[str, Any]:
    """Run ``methods`` for ``seeds`` lives each on ``bset``'s suite; returns (and optionally writes) the report.

    The lives use seeds ``first_seed .. first_seed + seeds - 1``; a life is deterministic for its seed, so a
    long bench can be split over processes (``--first-seed``) and its halves agree with one whole run.

    ``behaviors_dir``: where ``bset`` came from, to reuse its cached ROAM critics when made with ``ft``.
    """
    deploy = deploy or DeployConfig()
    ft = ft or FinetuneConfig()
    seed_range = range(first_seed, first_seed + seeds)
    t0 = time.perf_counter()
    buffers = [b.buffer for b in bset.behaviors]
    agents = [b.agent for b in bset.behaviors]
    report: dict[str, Any] = {
        "suite": bset.suite,
        "behaviors": bset.names,
        "deploy": asdict(deploy),
        "finetune": asdict(ft),
        "pretrain_budget": bset.info.get("budget"),
        "spring_reference": bset.spring_reference,
        "setup": bset.setup,
        "first_seed": first_seed,
        "methods": {},
    }
    finetuned = None
    if "roam" in methods or betas:
        tf = time.perf_counter()
        finetuned = roam_agents(bset, behaviors_dir, ft, log)  # the cache beside the set when it matches
        report["finetune_s"] = time.perf_counter() - tf
        report["values_before"] = id_ood_values(agents, buffers, temperature=deploy.temperature)
        report["values_after"] = id_ood_values(finetuned, buffers, temperature=deploy.temperature)
        if log:
            log(f"ID/OOD values before {report['values_before']}, after {report['values_after']}")
    for method in methods:
        prepared = prepare(method, bset, ft, finetuned if method == "roam" else None)
        lives = []
        for s in seed_range:
            rec = Path(record_dir) / f"{method}_seed{s}" if record_dir is not None else None
            lives.append(run_life(prepared, bset.suite, replace(deploy, seed=s), rec))
            if log:
                r = lives[-1]
                log(
                    f"{method} seed {s}: {r.steps} steps, reached {r.reached}, falls {r.falls}, {r.distance:.2f} m, "
                    f"turned up to {r.max_heading_deg:.0f} deg"
                )
        report["methods"][method] = {**aggregate(lives, deploy.cap), "prepare_s": prepared.prep_s}
        if prepared.probe is not None:
            report["methods"][method]["probe"] = prepared.probe
        if json_path is not None:  # write after every method: a long bench interrupted keeps what it measured
            atomic_write_bytes(json_path, json.dumps(merge_into(Path(json_path), report), indent=1).encode())
    if betas:
        report["beta_sensitivity"] = {}
        for beta in betas:
            agents_b = finetuned if beta == ft.beta and finetuned is not None else None
            if agents_b is None:
                agents_b = finetune_critics(agents, buffers, replace(ft, beta=beta))
            prepared = prepare("roam", bset, ft, agents_b)
            lives = [run_life(prepared, bset.suite, replace(deploy, seed=s)) for s in seed_range]
            agg = aggregate(lives, deploy.cap)
            agg.pop("lives")
            report["beta_sensitivity"][str(beta)] = {
                **agg,
                "values_after": id_ood_values(agents_b, buffers, temperature=deploy.temperature),
            }
    report["wall_s"] = time.perf_counter() - t0
    if json_path is not None:
        report = merge_into(Path(json_path), report)
        atomic_write_bytes(json_path, json.dumps(report, indent=1).encode())
    return report
