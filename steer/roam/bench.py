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

import numpy as np

from steer.rl.checkpoint import atomic_write_bytes
from steer.roam.behaviors import BehaviorSet
from steer.roam.deploy import METHODS, DeployConfig, LifeResult, prepare, run_life
from steer.roam.finetune import FinetuneConfig, finetune_critics, id_ood_values, roam_agents


def aggregate(results: list[LifeResult], cap: int) -> dict[str, Any]:
    """The table's figures for one method's lives."""
    steps = np.array([r.steps if r.reached else cap for r in results], float)
    n = len(steps)
    out: dict[str, Any] = {
        "seeds": n,
        "mean_steps": float(steps.mean()),
        "se_steps": float(steps.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0,
        "median_steps": float(np.median(steps)),
        "successes": int(sum(r.reached for r in results)),
        "mean_falls": float(np.mean([r.falls for r in results])),
        "mean_distance_m": float(np.mean([r.distance for r in results])),
        # lives in which the robot turned more than 90 degrees away from the goal at some step
        "turned_lives": int(sum(r.max_heading_deg > 90.0 for r in results)),
        "wall_s": float(sum(r.wall_s for r in results)),
        "lives": [r.summary() for r in results],
    }
    acc = [r.selection_accuracy for r in results if r.selection_accuracy is not None]
    sw = [r.switch_rate for r in results if r.switch_rate is not None]
    out["selection_accuracy"] = float(np.mean(acc)) if acc else None
    out["switch_rate"] = float(np.mean(sw)) if sw else None
    return out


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


def merge_into(path: Path, report: dict[str, Any]) -> dict[str, Any]:
    """``report`` merged over an earlier report of the same suite and settings at ``path`` (methods run in
    separate invocations, to keep each one short, end up in one file); otherwise ``report`` itself."""
    if not path.is_file():
        return report
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return report
    if old.get("suite") != report["suite"] or old.get("deploy") != report["deploy"]:
        return report
    merged = {**old, **{k: v for k, v in report.items() if k not in ("methods", "beta_sensitivity")}}
    merged["methods"] = {**old.get("methods", {}), **report["methods"]}
    if "beta_sensitivity" in old or "beta_sensitivity" in report:
        merged["beta_sensitivity"] = {**old.get("beta_sensitivity", {}), **report.get("beta_sensitivity", {})}
    # total time of the lives and their preparation, whichever invocation ran them
    merged["lives_wall_s"] = sum(m["wall_s"] + m.get("prepare_s", 0.0) for m in merged["methods"].values())
    return merged


BASELINES: tuple[str, ...] = tuple(m for m in METHODS if m != "roam")


def roam_ratio(report: dict[str, Any]) -> dict[str, Any] | None:
    """ROAM's mean steps over those of the best (fewest mean steps) baseline in the same report, or None when
    the report lacks ROAM or every baseline. The oracle is a ceiling, not a baseline, and is left out."""
    methods = report["methods"]
    base = {m: r["mean_steps"] for m, r in methods.items() if m in BASELINES}
    if "roam" not in methods or not base:
        return None
    best = min(base, key=base.get)
    return {
        "ratio": methods["roam"]["mean_steps"] / base[best],
        "baseline": best,
        "baseline_steps": base[best],
    }


def format_table(report: dict[str, Any]) -> str:
    """A plain-text table of the report's methods."""
    lines = [
        f"suite {report['suite']}, cap {report['deploy']['cap']} steps, {len(report['behaviors'])} behaviors",
        f"{'method':<10} {'mean±se steps':>16} {'median':>8} {'succ':>6} {'falls':>6} {'sel.acc':>8} {'switch':>7}"
        f" {'turned':>6}",
    ]
    for m, r in report["methods"].items():
        acc = f"{r['selection_accuracy']:.2f}" if r["selection_accuracy"] is not None else "-"
        sw = f"{r['switch_rate']:.3f}" if r["switch_rate"] is not None else "-"
        lines.append(
            f"{m:<10} {r['mean_steps']:>9.0f} ± {r['se_steps']:<5.0f} {r['median_steps']:>8.0f} "
            f"{r['successes']:>3}/{r['seeds']:<2} {r['mean_falls']:>6.1f} {acc:>8} {sw:>7}"
            f" {r.get('turned_lives', '-'):>6}"
        )
    lines.append(
        "turned: lives in which the robot faced more than 90 degrees away from the goal at some step"
    )
    ratio = roam_ratio(report)
    if ratio is not None:
        lines.append(
            f"ROAM needs {ratio['ratio']:.2f}x the mean steps of the best baseline in this report "
            f"({ratio['baseline']}, {ratio['baseline_steps']:.0f}); the paper's target: at most 0.5x"
        )
    for m, r in report["methods"].items():
        if "probe" in r:
            pr = r["probe"]
            picks = ", ".join(f"{c} -> {b}" for c, b in zip(pr["conditions"], pr["choice"], strict=True))
            lines.append(f"{m} (a ceiling: told the active condition) uses {picks}")
    for key in ("values_before", "values_after"):
        if key in report:
            v = report[key]
            lines.append(
                f"{key}: ID {v['id']:.2f}, OOD {v['ood']:.2f}, argmax accuracy {v['argmax_accuracy']:.2f}"
                + (f", softmax p(own) {v['softmax_own']:.2f}" if "softmax_own" in v else "")
            )
    for beta, r in report.get("beta_sensitivity", {}).items():
        lines.append(
            f"beta {beta}: {r['mean_steps']:.0f} ± {r['se_steps']:.0f} steps, {r['successes']}/{r['seeds']}"
        )
    return "\n".join(lines)
