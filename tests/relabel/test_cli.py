"""The ``steer relabel`` subcommand: inspect, relabel + score, review, exit codes."""

from __future__ import annotations

import argparse
import json

from steer.commands import relabel as command


def main(argv: list[str]) -> int:
    """Parse and run ``steer relabel`` exactly as ``steer.cli`` does, without the other subcommands."""
    parser = argparse.ArgumentParser(prog="steer")
    sub = parser.add_subparsers(dest="command")
    command.add_parser(sub)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return command.run(args)


def test_inspect_suggests_profile_and_checks(sim_dataset, capsys):
    src, _ = sim_dataset
    assert main(["relabel", str(src), "--inspect", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["suggested_profile"] == "steer-sim"
    assert rep["checks"]["quat_xyzw"]["unit_norm"] is True
    assert rep["checks"]["quat_xyzw"]["continuous"] is True
    assert rep["warnings"] == []
    # the other quaternion order is checked too (same norms: only the approach plausibility can tell them apart)
    assert rep["checks"]["quat_wxyz"]["unit_norm"] is True
    assert rep["checks"]["quat_xyzw"]["approach_up_fraction_at_grasps"] == 0.0


def test_relabel_with_score_and_review(sim_dataset, tmp_path, capsys):
    src, _ = sim_dataset
    out = tmp_path / "o"
    rc = main(
        [
            "relabel",
            str(src),
            str(out),
            "--score",
            str(src / "groundtruth.jsonl"),
            "--no-report",
            "--review",
            str(tmp_path / "rev"),
            "--clusters",
            "4",
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "relabeled 6/6 episodes" in text and "approach accuracy 1.000" in text
    lm = json.loads((tmp_path / "rev" / "label_map.json").read_text())
    assert lm["clusters"] and all(c["name"] for c in lm["clusters"])
    assert (tmp_path / "rev" / "clusters.png").stat().st_size > 0
    # the review file works as a label map
    assert (
        main(
            [
                "relabel",
                str(src),
                str(tmp_path / "o2"),
                "--label-map",
                str(tmp_path / "rev" / "label_map.json"),
                "--no-report",
            ]
        )
        == 0
    )


def test_errors_exit_nonzero_with_message(sim_dataset, tmp_path, capsys):
    src, _ = sim_dataset
    assert main(["relabel", str(src), str(src)]) == 1
    assert "never modified" in capsys.readouterr().err
    assert main(["relabel", str(tmp_path / "none"), str(tmp_path / "o")]) == 1
    assert main(["relabel", str(src)]) == 2
