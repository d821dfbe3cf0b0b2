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


def test_bad_scenes_steps_and_ports_are_one_line_and_exit_2(capsys) -> None:
    """Before: a traceback for run and demo, a server that started and answered 500, a viser thread's
    traceback and a hang for an impossible port, a uvicorn error after "serving ... on :P" for a taken one."""
    import socket

    import pytest

    for argv in (["run", "--task", "pick up the red can", "--scene", "bogus"], ["demo", "--scene", "bogus"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "unknown scene 'bogus'; scenes: tabletop, tabletop_novel" in err and "Traceback" not in err
    assert main(["serve", "--scene", "bogus"]) == 2
    assert "unknown scene 'bogus'" in capsys.readouterr().err
    assert main(["run", "--task", "pick up the red can", "--max-steps", "0"]) == 2
    assert "max steps per call and per session must be at least 1, got 0" in capsys.readouterr().err
    for argv, message in (
        (["view", "x", "--port", "99999"], "port 99999 is out of range; give 1-65535"),
        (["serve", "--port", "0"], "port 0 is out of range; give 1-65535"),
        (["serve", "--port", "http"], "'http' is not a port number; give 1-65535"),
    ):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2 and message in capsys.readouterr().err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        number = taken.getsockname()[1]
        assert main(["serve", "--port", str(number), "--backend", "reference"]) == 2
        out = capsys.readouterr()
        assert f"port {number} on 127.0.0.1 is in use; pick another with --port" in out.err
        assert "serving" not in out.out


def test_a_stopped_program_without_a_task_says_it_stopped(tmp_path, capsys) -> None:
    prog = tmp_path / "p.py"
    prog.write_text('grasp("unicorn", "side")\n')
    assert main(["run", "--program", str(prog), "--backend", "reference"]) == 1
    out = capsys.readouterr().out
    assert "stopped: line 1: UnknownObjectError: unknown object 'unicorn'" in out
    assert "FAILURE: " in out and "(the program stopped; 0 calls" in out and "succeeded" not in out
