"""Bench reports: the paper's figures from a method's lives, reports combined, the table and a plot.

A report (what ``steer roam bench --json`` writes) holds, per method, the aggregate figures and every life's
summary. A long bench is split over processes by seed (``--first-seed``) or over invocations by method;
:func:`combine_reports` puts the pieces back into one report, recomputing each method's figures from the
union of its lives, and refuses pieces whose settings differ (a table mixing them would compare unlike
things). ``steer roam report A.json B.json --plot lives.png`` is its command.

Imports nothing heavy (no torch): reading reports must not pay for the learner.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from steer.rl.checkpoint import atomic_write_bytes
from steer.roam.errors import ReportError

# steer.roam.deploy.METHODS without "roam" (kept here so this module stays light; a test keeps them in step)
BASELINES: tuple[str, ...] = ("roam_noft", "hlc", "rlpd", "walking")

# Report keys that must agree for two reports' lives to be pooled into one table.
MATCHING_KEYS: tuple[str, ...] = ("suite", "behaviors", "deploy", "finetune", "spring_reference", "setup")

TURNED_DEG = 90.0  # a life "turned" when the robot faced more than this away from the goal at some step


def aggregate_lives(lives: list[dict[str, Any]], cap: int) -> dict[str, Any]:
    """The table's figures for one method's lives (:meth:`LifeResult.summary` dicts; a failed life counts as
    ``cap`` steps)."""
    if not lives:
        raise ReportError("no lives to aggregate")
    steps = np.array([life["steps"] if life["reached"] else cap for life in lives], float)
    n = len(steps)
    acc = [life["selection_accuracy"] for life in lives if life.get("selection_accuracy") is not None]
    sw = [life["switch_rate"] for life in lives if life.get("switch_rate") is not None]
    return {
        "seeds": n,
        "mean_steps": float(steps.mean()),
        "se_steps": float(steps.std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0,
        "median_steps": float(np.median(steps)),
        "successes": int(sum(bool(life["reached"]) for life in lives)),
        "mean_falls": float(np.mean([life["falls"] for life in lives])),
        "mean_distance_m": float(np.mean([life["distance"] for life in lives])),
        # None where a life was recorded without its heading: unknown, not "none turned"
        "turned_lives": (
            int(sum(life["max_heading_deg"] > TURNED_DEG for life in lives))
            if all("max_heading_deg" in life for life in lives)
            else None
        ),
        "wall_s": float(sum(life["wall_s"] for life in lives)),
        "lives": list(lives),
        "selection_accuracy": float(np.mean(acc)) if acc else None,
        "switch_rate": float(np.mean(sw)) if sw else None,
    }


def _same_life(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return all(a.get(k) == b.get(k) for k in ("steps", "reached", "falls", "distance"))


def _pool_method(name: str, parts: list[dict[str, Any]], cap: int) -> dict[str, Any]:
    """One method's entry from several reports' entries: the union of their lives by seed."""
    by_seed: dict[int, dict[str, Any]] = {}
    for part in parts:
        if "lives" not in part:
            raise ReportError(
                f"method {name!r} has no lives in one of the reports (written by an older steer roam bench?); "
                "rerun that bench to combine it"
            )
        for life in part["lives"]:
            seen = by_seed.get(life["seed"])
            if seen is not None and not _same_life(seen, life):
                raise ReportError(
                    f"method {name!r}, seed {life['seed']}: two different lives ({seen['steps']} and "
                    f"{life['steps']} steps); a life is deterministic for its seed, so the reports were made "
                    "with different behaviors or code: combine reports of one setting only"
                )
            by_seed.setdefault(life["seed"], life)
    pooled = aggregate_lives([by_seed[s] for s in sorted(by_seed)], cap)
    pooled["prepare_s"] = float(sum(p.get("prepare_s", 0.0) for p in parts))
    probes = [p["probe"] for p in parts if "probe" in p]  # the oracle's (the same for every part)
    if probes:
        pooled["probe"] = probes[0]
    return pooled


def _lives_wall_s(methods: dict[str, dict[str, Any]]) -> float:
    """Total time of the lives and their preparation, whichever invocation ran them."""
    return sum(m["wall_s"] + m.get("prepare_s", 0.0) for m in methods.values())


def _setting(report: dict[str, Any], key: str) -> Any:
    """``report[key]``, with the deploy settings added since the first reports filled in as they then were."""
    value = report.get(key)
    if key == "deploy" and isinstance(value, dict):
        value = {"goal_metric": "forward", **value}  # reports before the radial goal measured forward
    return value


def _check_matching(first: dict[str, Any], other: dict[str, Any], where: str) -> None:
    for key in MATCHING_KEYS:
        a, b = _setting(first, key), _setting(other, key)
        if a != b:
            if isinstance(a, dict) and isinstance(b, dict):  # name the settings, not two whole dicts
                diff = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
                what = ", ".join(f"{k} {a.get(k)!r} against {b.get(k)!r}" for k in diff)
            else:
                what = f"{a!r} against {b!r}"
            raise ReportError(
                f"{where}: {key!r} differs ({what}); reports can be "
                "combined only when they ran the same suite, behaviors and settings (bench the other setting "
                "into its own report)"
            )


def combine_reports(reports: list[dict[str, Any]], names: list[str] | None = None) -> dict[str, Any]:
    """One report from ``reports`` of the same suite and settings: each method's lives pooled by seed and its
    figures recomputed; the values before and after fine-tuning and the beta sensitivity from the first
    report that has them.

    Raises:
        ReportError: no reports, a file that is not a bench report, settings that differ, or one seed with
            two different lives.
    """
    if not reports:
        raise ReportError("give at least one report")
    names = names or [f"report {i + 1}" for i in range(len(reports))]
    for rep, name in zip(reports, names, strict=True):
        if not isinstance(rep, dict) or not isinstance(rep.get("methods"), dict) or "deploy" not in rep:
            raise ReportError(f"{name} is not a steer roam bench report (no 'methods' and 'deploy')")
    first = reports[0]
    for rep, name in zip(reports[1:], names[1:], strict=True):
        _check_matching(first, rep, f"{name} against {names[0]}")
    cap = int(first["deploy"]["cap"])
    out: dict[str, Any] = {k: first[k] for k in first if k not in ("methods", "beta_sensitivity")}
    for key in ("values_before", "values_after", "finetune_s", "pretrain_budget"):
        if key not in out and any(key in r for r in reports):
            out[key] = next(r[key] for r in reports if key in r)
    out["first_seed"] = min(r.get("first_seed", 0) for r in reports)
    out["wall_s"] = float(sum(r.get("wall_s", 0.0) for r in reports))
    out["sources"] = list(names)
    methods: dict[str, list[dict[str, Any]]] = {}
    for rep in reports:
        for m, entry in rep["methods"].items():
            methods.setdefault(m, []).append(entry)
    out["methods"] = {m: _pool_method(m, parts, cap) for m, parts in methods.items()}
    betas: dict[str, Any] = {}
    for rep in reports:
        for beta, entry in rep.get("beta_sensitivity", {}).items():
            betas.setdefault(beta, entry)
    if betas:
        out["beta_sensitivity"] = betas
    out["lives_wall_s"] = _lives_wall_s(out["methods"])
    return out


def merge_into(path: Path, report: dict[str, Any]) -> dict[str, Any]:
    """``report`` merged over an earlier report of the same suite and settings at ``path`` (methods run in
    separate invocations, to keep each one short, end up in one file; a method run again on other seeds
    keeps both runs' lives, on the same seeds the new run replaces the old); otherwise ``report`` itself."""
    if not path.is_file():
        return report
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return report
    if (
        not isinstance(old, dict)
        or old.get("suite") != report["suite"]
        or _setting(old, "deploy") != _setting(report, "deploy")
    ):
        return report
    merged = {**old, **{k: v for k, v in report.items() if k not in ("methods", "beta_sensitivity")}}
    methods = dict(old.get("methods", {}))
    cap = int(report["deploy"]["cap"])
    for m, entry in report["methods"].items():
        before = methods.get(m)
        if before is not None and "lives" in before and "lives" in entry:
            old_seeds = {life["seed"] for life in before["lives"]}
            if old_seeds.isdisjoint(life["seed"] for life in entry["lives"]):
                methods[m] = _pool_method(m, [before, entry], cap)
                continue
        methods[m] = entry
    merged["methods"] = methods
    if "beta_sensitivity" in old or "beta_sensitivity" in report:
        merged["beta_sensitivity"] = {**old.get("beta_sensitivity", {}), **report.get("beta_sensitivity", {})}
    merged["lives_wall_s"] = _lives_wall_s(merged["methods"])
    return merged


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
    metric = _setting(report, "deploy")["goal_metric"]
    goal = (
        "straight-line distance from the start (the authors' code)" if metric == "radial" else "forward (+x)"
    )
    lines = [
        f"suite {report['suite']}, cap {report['deploy']['cap']} steps, {len(report['behaviors'])} behaviors, "
        f"goal measured {goal}",
        f"{'method':<10} {'mean±se steps':>16} {'median':>8} {'succ':>6} {'falls':>6} {'sel.acc':>8} {'switch':>7}"
        f" {'turned':>6}",
    ]
    for m, r in report["methods"].items():
        acc = f"{r['selection_accuracy']:.2f}" if r["selection_accuracy"] is not None else "-"
        sw = f"{r['switch_rate']:.3f}" if r["switch_rate"] is not None else "-"
        lines.append(
            f"{m:<10} {r['mean_steps']:>9.0f} ± {r['se_steps']:<5.0f} {r['median_steps']:>8.0f} "
            f"{r['successes']:>3}/{r['seeds']:<2} {r['mean_falls']:>6.1f} {acc:>8} {sw:>7}"
            f" {'-' if r.get('turned_lives') is None else r['turned_lives']:>6}"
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


def plot_report(report: dict[str, Any], path: str | Path) -> Path:
    """Every life's steps to the goal, one column per method: a dot per life (a cross where it failed, at the
    cap), orange where the robot turned more than 90 degrees away from the goal (grey: a life from before the
    heading was recorded), the mean as a bar and the
    median as a dashed bar, the cap as a dashed line. Written atomically to ``path``.

    Raises:
        ReportError: the report has no method with lives.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [m for m, r in report["methods"].items() if r.get("lives")]
    if not methods:
        raise ReportError("the report holds no lives to plot")
    cap = int(report["deploy"]["cap"])
    rng = np.random.default_rng(0)  # the horizontal jitter only
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(methods), 4.2))
    for i, m in enumerate(methods):
        r = report["methods"][m]
        for life in r["lives"]:
            steps = life["steps"] if life["reached"] else cap
            heading = life.get("max_heading_deg")  # absent in lives run before it was recorded
            color = "tab:gray" if heading is None else "tab:orange" if heading > TURNED_DEG else "tab:blue"
            ax.scatter(
                i + rng.uniform(-0.18, 0.18),
                steps,
                s=22,
                marker="o" if life["reached"] else "x",
                color=color,
                alpha=0.8,
                zorder=3,
            )
        ax.hlines(r["mean_steps"], i - 0.3, i + 0.3, color="black", lw=2, zorder=4)
        ax.hlines(r["median_steps"], i - 0.3, i + 0.3, color="black", lw=1, ls="--", zorder=4)
    ax.axhline(cap, color="grey", ls=":", lw=1)
    ax.set_xticks(range(len(methods)), methods)
    ax.set_xlim(-0.6, len(methods) - 0.4)
    ax.set_ylabel("control steps to the goal")
    ratio = roam_ratio(report)
    title = f"{report['suite']}: {max(report['methods'][m]['seeds'] for m in methods)} lives per method"
    if ratio is not None:
        title += f"; ROAM / best baseline ({ratio['baseline']}) {ratio['ratio']:.2f}"
    ax.set_title(title, fontsize=9)
    handles = [
        plt.Line2D([], [], marker="o", ls="", color="tab:blue", label="reached"),
        plt.Line2D([], [], marker="x", ls="", color="tab:blue", label="failed (at the cap)"),
        plt.Line2D([], [], marker="o", ls="", color="tab:orange", label="turned > 90 deg"),
        plt.Line2D([], [], color="black", lw=2, label="mean"),
        plt.Line2D([], [], color="black", lw=1, ls="--", label="median"),
    ]
    if any("max_heading_deg" not in life for m in methods for life in report["methods"][m]["lives"]):
        handles.insert(
            3, plt.Line2D([], [], marker="o", ls="", color="tab:gray", label="heading not recorded")
        )
    ax.legend(handles=handles, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=120)
    plt.close(fig)
    atomic_write_bytes(path, png.getvalue())
    return Path(path)
