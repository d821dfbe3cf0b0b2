"""Bench reports pooled across split runs (steer.roam.report) and the `steer roam report` command."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from steer.roam.errors import ReportError
from steer.roam.report import BASELINES, aggregate_lives, combine_reports, merge_into, plot_report

CAP = 1000
DEPLOY = {"cap": CAP, "online_finetune": True, "temperature": 1.0}


def _life(method: str, seed: int, steps: int, reached: bool = True, heading: float = 10.0) -> dict:
    return {
        "method": method,
        "suite": "friction",
        "seed": seed,
        "cap": CAP,
        "steps": steps if reached else CAP,
        "reached": reached,
        "falls": seed % 3,
        "distance": 10.0 if reached else -1.5,
        "wall_s": 2.0,
        "selection_accuracy": 0.5 if method == "roam" else None,
        "switch_rate": 0.25 if method == "roam" else None,
        "max_heading_deg": heading,
    }


def _report(lives: dict[str, list[dict]], first_seed: int = 0, deploy: dict | None = None) -> dict:
    return {
        "suite": "friction",
        "behaviors": ["a", "b"],
        "deploy": deploy or DEPLOY,
        "finetune": {"beta": 0.5, "steps": 300},
        "spring_reference": "zero",
        "first_seed": first_seed,
        "wall_s": 10.0,
        "methods": {m: {**aggregate_lives(ls, CAP), "prepare_s": 1.0} for m, ls in lives.items()},
    }


@pytest.fixture
def halves():
    """A bench split by seed over two processes: ROAM and RLPD on seeds 0-1 and on 2-3."""
    roam = [
        _life("roam", 0, 300),
        _life("roam", 1, 500, heading=120.0),
        _life("roam", 2, 0, False),
        _life("roam", 3, 400),
    ]
    rlpd = [
        _life("rlpd", 0, 600),
        _life("rlpd", 1, 700),
        _life("rlpd", 2, 800),
        _life("rlpd", 3, 0, False, 170.0),
    ]
    first = _report({"roam": roam[:2], "rlpd": rlpd[:2]})
    second = _report({"roam": roam[2:], "rlpd": rlpd[2:]}, first_seed=2)
    return first, second, roam, rlpd


def test_split_reports_pool_into_the_table_one_run_would_give(halves):
    first, second, roam, rlpd = halves
    pooled = combine_reports([second, first], ["second.json", "first.json"])
    whole = _report({"roam": roam, "rlpd": rlpd})
    for m in ("roam", "rlpd"):
        got, want = pooled["methods"][m], whole["methods"][m]
        assert [life["seed"] for life in got["lives"]] == [
            0,
            1,
            2,
            3,
        ]  # sorted by seed, whatever the file order
        for key in ("mean_steps", "se_steps", "median_steps", "successes", "turned_lives", "switch_rate"):
            assert got[key] == want[key], key
    assert pooled["methods"]["roam"]["mean_steps"] == np.mean([300, 500, CAP, 400])
    assert pooled["methods"]["roam"]["turned_lives"] == 1 and pooled["methods"]["rlpd"]["successes"] == 3
    assert pooled["first_seed"] == 0 and pooled["sources"] == ["second.json", "first.json"]
    # The same file twice is the same lives, not twice the lives.
    assert combine_reports([first, first])["methods"]["roam"]["seeds"] == 2


def test_reports_of_other_settings_or_other_lives_are_refused(halves):
    first, second, _, _ = halves
    other = _report({"roam": [_life("roam", 5, 200)]}, deploy={**DEPLOY, "online_finetune": False})
    with pytest.raises(ReportError, match="online_finetune True against False"):
        combine_reports([first, other], ["a.json", "b.json"])
    clash = _report({"roam": [_life("roam", 1, 900)]})  # seed 1 again, another life: other code or behaviors
    with pytest.raises(ReportError, match="seed 1: two different lives"):
        combine_reports([first, clash])
    # a report from before the goal metric existed measured forward: it pools with forward, not with radial
    new_forward = _report({"roam": [_life("roam", 7, 300)]}, deploy={**DEPLOY, "goal_metric": "forward"})
    assert combine_reports([first, new_forward])["methods"]["roam"]["seeds"] == 3
    radial = _report({"roam": [_life("roam", 7, 300)]}, deploy={**DEPLOY, "goal_metric": "radial"})
    with pytest.raises(ReportError, match="goal_metric 'forward' against 'radial'"):
        combine_reports([first, radial])
    with pytest.raises(ReportError, match="not a steer roam bench report"):
        combine_reports([first, {"some": "json"}], ["a.json", "other.json"])


def test_merge_into_keeps_both_runs_of_a_method_on_other_seeds_and_replaces_a_rerun(halves, tmp_path):
    first, second, _, _ = halves
    path = tmp_path / "r.json"
    path.write_text(json.dumps(first))
    merged = merge_into(path, second)
    assert [life["seed"] for life in merged["methods"]["roam"]["lives"]] == [0, 1, 2, 3]
    rerun = _report({"roam": [_life("roam", 0, 250), _life("roam", 1, 260)]})
    merged = merge_into(path, rerun)
    assert [life["steps"] for life in merged["methods"]["roam"]["lives"]] == [250, 260]
    assert merged["methods"]["rlpd"] == first["methods"]["rlpd"]  # a method not rerun is kept


def test_lives_from_before_the_heading_record_count_as_unknown_not_as_straight():
    lives = [_life("hlc", 0, 300), _life("hlc", 1, 400)]
    del lives[1]["max_heading_deg"]
    assert aggregate_lives(lives, CAP)["turned_lives"] is None


def test_baselines_are_every_method_but_roam():
    from steer.roam.deploy import METHODS

    assert set(BASELINES) == set(METHODS) - {"roam"}


def test_report_command_prints_writes_and_plots_without_touching_its_inputs(halves, tmp_path, capsys):
    from steer.cli import main

    first, second, _, _ = halves
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(first))
    b.write_text(json.dumps(second))
    before = a.read_bytes(), b.read_bytes()
    out, png = tmp_path / "out" / "pooled.json", tmp_path / "lives.png"
    assert main(["roam", "report", str(a), str(b), "--json", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    # ROAM 550 mean steps (300, 500, 1000, 400) against RLPD's 775 (600, 700, 800, 1000)
    assert "ROAM needs 0.71x the mean steps of the best baseline in this report (rlpd, 775)" in text
    assert json.loads(out.read_text())["methods"]["roam"]["seeds"] == 4
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (a.read_bytes(), b.read_bytes()) == before
    # Reading reports loads no learner: the command runs without importing torch.
    code = f"import sys; from steer.cli import main; assert main(['roam', 'report', {str(a)!r}]) == 0; " + (
        "assert 'torch' not in sys.modules, 'torch imported'"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).returncode == 0

    assert main(["roam", "report", str(a), str(b), "--json", str(a)]) == 2  # would overwrite an input
    assert "is one of the inputs" in capsys.readouterr().err and a.read_bytes() == before[0]
    c = tmp_path / "c.json"
    c.write_text("not json")
    assert main(["roam", "report", str(a), str(c)]) == 2
    assert f"cannot read {c} as a JSON report" in capsys.readouterr().err


def test_plot_needs_lives(halves, tmp_path):
    first, _, _, _ = halves
    empty = {
        **first,
        "methods": {m: {k: v for k, v in r.items() if k != "lives"} for m, r in first["methods"].items()},
    }
    with pytest.raises(ReportError, match="no lives to plot"):
        plot_report(empty, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()
