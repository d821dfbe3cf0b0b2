"""``steer run``/``serve``/``demo`` command lines (in-process through ``steer.cli.main``)."""

from __future__ import annotations

import json

from steer.cli import main


def test_help_lists_the_commands(capsys) -> None:
    main([])
    out = capsys.readouterr().out
    for name in ("run", "serve", "demo"):
        assert name in out


def test_refused_program_exits_nonzero_with_the_refusal(tmp_path, capsys) -> None:
    prog = tmp_path / "evil.py"
    prog.write_text('import os\nopen("/etc/passwd")\n')
    assert main(["run", "--program", str(prog)]) == 3
    err = capsys.readouterr().err
    assert "line 1: imports are not allowed" in err and "line 2: calling open() is not allowed" in err
    assert "REFUSED" in err


def test_usage_errors(capsys) -> None:
    assert main(["run"]) == 2
    assert "--task" in capsys.readouterr().err
    assert main(["serve", "--host", "0.0.0.0"]) == 2
    assert "--token" in capsys.readouterr().err


def test_run_stub_task_prints_calls_and_a_final_line(tmp_path, capsys) -> None:
    out = tmp_path / "o.json"
    rc = main(
        [
            "run",
            "--task",
            "pick up the red can",
            "--seed",
            "0",
            "--json",
            str(out),
            "--max-steps",
            "30",
            "--record",
            str(tmp_path / "rec"),
        ]
    )
    text = capsys.readouterr().out
    assert rc == 1  # 30 steps are too few to grasp: the final line reports the failure
    assert (
        '[1] line 2: grasp("red can", "side") -> \'grasp the red can from the side\': FAILED (step limit (30) reached)'
        in text
    )
    assert "FAILURE: pick up the red can (checked: pick red can: no;" in text
    data = json.loads(out.read_text())
    assert data["program"].splitlines()[1:] == ['grasp("red can", "side")', 'lift("red can")']
    assert (tmp_path / "rec" / "manifest.json").exists()
