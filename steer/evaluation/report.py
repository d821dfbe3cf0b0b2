"""Summaries of evaluation rows: the figures ``steer eval`` prints and writes with ``--json``."""

from __future__ import annotations

from collections import Counter, defaultdict
from typing import Any


def _rate(rows: list[dict], *keys: str) -> float:
    """Share of ``rows`` in which every one of ``keys`` is true."""
    return round(sum(all(r[k] for k in keys) for r in rows) / len(rows), 4) if rows else 0.0


def summarize_steerability(rows: list[dict]) -> dict[str, Any]:
    """Match rate, grasp rate, their conjunction, per-case match and the commanded x executed confusion.

    ``match_rate`` is the steerability measure: the approach the wrist had when the gripper was first commanded
    closed, whether or not the object ended up between the fingers. ``held_match_rate`` also requires the
    object held at the end (the physics checker: both finger pads in contact); it is the stricter figure,
    though the checker misses the bowl's rim grasp (the scripted oracle scores 0/3 on it).
    """
    confusion: dict[str, Counter] = defaultdict(Counter)
    cases: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        confusion[r["commanded"]][r["executed"]] += 1
        cases[r["case"]].append(r)
    return {
        "episodes": len(rows),
        "match_rate": _rate(rows, "match"),
        "grasp_rate": _rate(rows, "grasped"),
        "held_match_rate": _rate(rows, "match", "grasped"),
        "per_case": {c: _rate(rs, "match") for c, rs in cases.items()},
        "confusion": {k: dict(v) for k, v in confusion.items()},
    }


def command_stages(rows: list[dict]) -> list[dict[str, Any]]:
    """Where the episodes of one program break: per command, how many episodes reached it and finished it.

    A command is *reached* when every command before it finished by itself (rather than at its step cap),
    and *finished* when it did too; so ``finished / reached`` of each command is its own success rate on the
    states the earlier ones left, and the first command whose rate is low is where the program breaks.
    ``rows`` are episodes of one case (the same program); each entry gives the command's ``instruction``,
    a grasp that names its side in its plain form (a named pour says "left" in one scene, "right" in the
    next: the same command of the program).
    """
    from relabel.templates import without_side

    stages: list[dict[str, Any]] = []
    for r in rows:
        ok = True
        for i, c in enumerate(r.get("commands", [])):
            if i == len(stages):
                stages.append({"instruction": without_side(c["instruction"]), "reached": 0, "finished": 0})
            if not ok:
                break
            stages[i]["reached"] += 1
            ok = bool(c["finished"])
            stages[i]["finished"] += ok
    return stages


def summarize_outcomes(rows: list[dict]) -> dict[str, Any]:
    """Success and partial-success rates overall and per case (new objects, pouring, naming), and per case
    the :func:`command_stages` of its program."""
    cases: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        cases[r["case"]].append(r)
    out: dict[str, Any] = {
        "episodes": len(rows),
        "success_rate": _rate(rows, "success"),
        "partial_rate": _rate(rows, "partial"),
        "per_case": {
            c: {
                "success_rate": _rate(rs, "success"),
                "partial_rate": _rate(rs, "partial"),
                "n": len(rs),
                "stages": command_stages(rs),
            }
            for c, rs in cases.items()
        },
    }
    for key in ("balls_left", "gap_cm", "moved_cm"):  # pouring; move_near
        if rows and key in rows[0]:
            out[f"mean_{key}"] = round(sum(r[key] for r in rows) / len(rows), 3)
    return out


def summarize_pouring(rows: list[dict]) -> dict[str, Any]:
    """:func:`summarize_outcomes` plus the paper's scoring: full and half successes, the paper score
    (full + half/2, ``paper_score``), pours into the bowl and the balls that landed there."""
    out = summarize_outcomes(rows)
    n = len(rows)
    out["full"] = sum(r["success"] for r in rows)
    out["half"] = sum(r["half"] for r in rows)
    out["half_rate"] = _rate(rows, "half")
    out["paper_score"] = round(sum(r["credit"] for r in rows) / n, 4) if n else 0.0
    out["into_bowl_rate"] = _rate(rows, "into_bowl")
    out["knocked_rate"] = _rate(rows, "knocked")
    out["mean_balls_in_bowl"] = round(sum(r["balls_in_bowl"] for r in rows) / n, 3) if n else 0.0
    return out


def summarize_naming(rows: list[dict]) -> dict[str, Any]:
    """Success per name form (canonical, short, synonym, overspecified, generic) and the drop from canonical."""
    base = summarize_outcomes(rows)
    forms: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        forms[r["case"].split("/", 1)[1].split(":", 1)[0]].append(r)
    per_form = {f: _rate(rs, "success") for f, rs in forms.items()}
    canonical = per_form.get("canonical", 0.0)
    others = [r for f, rs in forms.items() if f != "canonical" for r in rs]
    base["per_form"] = per_form
    base["paraphrased_success_rate"] = _rate(others, "success")
    base["drop_points"] = round(100 * (canonical - base["paraphrased_success_rate"]), 1)
    return base


SUMMARIZERS = {
    "steerability": summarize_steerability,
    "new_objects": summarize_outcomes,
    "pouring": summarize_pouring,
    "naming": summarize_naming,
    "sides": summarize_steerability,
    "move_near": summarize_outcomes,
}


def summarize(rows: list[dict]) -> dict[str, dict[str, Any]]:
    """``{suite: summary}`` for the rows of one executor."""
    by_suite: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_suite[r["suite"]].append(r)
    return {s: SUMMARIZERS[s](rs) for s, rs in by_suite.items()}


def _stage_rows(lines: list[str], row: Any, case: str, stages: list[list[dict[str, Any]]]) -> None:
    """Table rows of :func:`command_stages` for one case: one block if every method ran the same program
    (STEER against STEER), else one block per method (a baseline's coarse program has other commands)."""
    programs = [[st["instruction"] for st in s] for s in stages]
    groups = (
        [list(range(len(stages)))]
        if all(p == programs[0] for p in programs)
        else [[i] for i in range(len(stages))]
    )
    for group in groups:
        if not any(stages[m] for m in group):
            continue
        lines.append(f"  {case}: commands finished / reached (where the program breaks)")
        for i, text in enumerate(programs[group[0]]):
            cells = [
                f"{stages[m][i]['finished']}/{stages[m][i]['reached']}" if m in group else ""
                for m in range(len(stages))
            ]
            row(f"    {i + 1}. {text[:31]}", cells)


def format_table(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """A readable table: one column per method (``results[method][suite]``)."""
    methods = list(results)
    lines: list[str] = []

    def row(label: str, values: list[str]) -> None:
        lines.append(f"  {label:<38}" + "".join(f"{v:>14}" for v in values))

    def breakdown(get: list[dict[str, Any]], field: str, key: str | None = None) -> None:
        """One row per key of each summary's ``field`` (a rate, or ``key``'s rate inside it)."""
        for k in sorted({k for d in get for k in d.get(field, {})}):
            values = [d.get(field, {}).get(k) for d in get]
            row(
                f"  {k}",
                ["-" if v is None else f"{100 * (v if key is None else v[key]):.0f}%" for v in values],
            )

    for suite in [s for s in SUMMARIZERS if any(s in results[m] for m in methods)]:
        lines.append(f"{suite}")
        row("", methods)
        get = [results[m].get(suite, {}) for m in methods]
        pct = lambda d, k: f"{100 * d[k]:.0f}%" if k in d else "-"  # noqa: E731
        if suite in ("steerability", "sides"):
            what = "approach" if suite == "steerability" else "side"
            row(f"{what} matches command", [pct(d, "match_rate") for d in get])
            row("object grasped", [pct(d, "grasp_rate") for d in get])
            row(f"{what} matches and object held", [pct(d, "held_match_rate") for d in get])
            breakdown(get, "per_case")
            for m, d in zip(methods, get, strict=True):
                conf = d.get("confusion", {})
                if conf:
                    lines.append(f"  confusion ({m}): commanded -> executed")
                    for cmd in sorted(conf):
                        cells = ", ".join(f"{e} {n}" for e, n in sorted(conf[cmd].items()))
                        lines.append(f"    {cmd:<10} {cells}")
        else:
            row("success", [pct(d, "success_rate") for d in get])
            row("partial success", [pct(d, "partial_rate") for d in get])
            if suite == "naming":
                breakdown(get, "per_form")
                row("drop from canonical (points)", [str(d.get("drop_points", "-")) for d in get])
            else:
                breakdown(get, "per_case", "success_rate")
            if suite == "move_near":
                row("gap to the bowl, cm (mean)", [str(d.get("mean_gap_cm", "-")) for d in get])
                row("distance moved, cm (mean)", [str(d.get("mean_moved_cm", "-")) for d in get])
            if suite == "pouring":
                row("half success (knocked over, stood up)", [pct(d, "half_rate") for d in get])
                row("paper score (full + half/2)", [pct(d, "paper_score") for d in get])
                row("into the bowl (>= 3/4 of the balls)", [pct(d, "into_bowl_rate") for d in get])
                row("balls in the bowl (mean)", [str(d.get("mean_balls_in_bowl", "-")) for d in get])
                row("balls left in the cup (mean)", [str(d.get("mean_balls_left", "-")) for d in get])
                for c in sorted({c for d in get for c in d.get("per_case", {})}):
                    _stage_rows(
                        lines, row, c, [d.get("per_case", {}).get(c, {}).get("stages", []) for d in get]
                    )
        lines.append("")
    return "\n".join(lines)
