"""The options of a training run and ``steer train``'s command line, generated from them; the recipe files
(:mod:`steer.policies.steer_policy.train_config`, :mod:`steer.commands.train`, ``recipes/``)."""

from __future__ import annotations

import argparse
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[4]


def test_import_steer_and_help_do_not_import_torch():
    code = (
        "import sys, steer, steer.cli; steer.cli.build_parser(); "
        "import steer.policies.steer_policy, steer.commands.train; "
        "assert 'torch' not in sys.modules, 'torch imported'; print('ok')"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "ok" in r.stdout


def _parse(argv: list[str]) -> argparse.Namespace:
    from steer.cli import build_parser

    return build_parser().parse_args(["train", *argv])


def test_every_option_is_a_flag_with_its_help_and_default():
    from steer.policies.steer_policy.train_config import TrainConfig, option_fields

    names = {f.name for f in option_fields()}
    assert names == {f.name for f in fields(TrainConfig)} - {"policy"}
    text = subprocess.run(
        [sys.executable, "-m", "steer.cli", "train", "--help"], capture_output=True, text=True, timeout=60
    ).stdout
    text = " ".join(text.split())  # argparse wraps the help
    for f in option_fields():
        assert "--" + f.name.replace("_", "-") in text, f.name
    assert "cosine decay to 10%" in text and "(default 0.5)" in text  # balance's default is the recipe's
    args = _parse(["--dataset", "a", "b", "--out", "o", "--close-radius", "0.01", "--midline-y", "none"])
    assert not hasattr(args, "steps")  # a flag not given stays unset: the recipe file's value stands


def test_the_recipe_files_set_every_option_and_flags_override_them(tmp_path):
    from steer.policies.steer_policy.train_config import config_from, option_fields, read_recipe

    recipes = sorted((ROOT / "recipes").glob("*.yaml"))
    assert [p.name for p in recipes] == [f"{w}_stage{n}.yaml" for w in ("rt1", "steer") for n in (1, 2, 3, 4)]
    script = (ROOT / "scripts" / "train_default_policies.sh").read_text()
    per_run = {"dataset", "out", "init", "resume"}  # given by the script
    for path in recipes:
        assert f" {path.stem} " in script, path.name
        assert set(read_recipe(path)) == {f.name for f in option_fields()} - per_run, path.name
    steer3, rt13 = (
        read_recipe(ROOT / "recipes/steer_stage3.yaml"),
        read_recipe(ROOT / "recipes/rt1_stage3.yaml"),
    )
    assert {k for k in steer3 if steer3[k] != rt13[k]} == {"labels", "side_code"}
    steer4, rt14 = (
        read_recipe(ROOT / "recipes/steer_stage4.yaml"),
        read_recipe(ROOT / "recipes/rt1_stage4.yaml"),
    )
    assert {k for k in steer4 if steer4[k] != rt14[k]} == {"labels", "side_code"}
    cfg = config_from(
        _parse(["--config", str(ROOT / "recipes/steer_stage3.yaml"), "--dataset", "d", "--out", "o"])
    )
    assert (cfg.lr, cfg.steps, cfg.name_match, cfg.name_swap, cfg.close_radius) == (
        2e-4,
        3000,
        10.0,
        0.5,
        0.012,
    )
    assert isinstance(cfg.name_match, float) and cfg.dataset == [Path("d")] and cfg.threads == 2
    again = config_from(
        _parse(
            [
                "--config",
                str(ROOT / "recipes/steer_stage3.yaml"),
                "--dataset",
                "d",
                "--out",
                "o",
                "--lr",
                "0.1",
            ]
        )
    )
    assert again.lr == 0.1 and again.steps == 3000
    own = tmp_path / "own.yaml"
    own.write_text("dataset: [d1, d2]\nout: ckpt\nlr: 3e-4\nsteps: 7\n")
    mine = config_from(_parse(["--config", str(own)]))
    assert (mine.dataset, mine.out, mine.lr, mine.steps) == ([Path("d1"), Path("d2")], Path("ckpt"), 3e-4, 7)


def test_cli_train_errors_and_help(datasets, tmp_path, capsys):
    from steer.cli import main

    src, _ = datasets
    assert main(["train", "--dataset", str(src), "--out", str(tmp_path / "x"), "--no-progress"]) == 1
    assert main(["train", "--dataset", str(tmp_path / "missing"), "--out", str(tmp_path / "y")]) == 1
    base = ["train", "--dataset", str(src), "--out", str(tmp_path / "m")]
    for opts, says in (
        (["--balance", "2"], "--balance must be in [0.0, 1.0], got 2.0"),
        (["--close-radius", "0.5"], "--close-radius must be in [0.0, 0.05], got 0.5"),
        (["--close-threshold", "1.5"], "--close-threshold must be in [0.0, 1.0], got 1.5"),
        (["--val-samples", "-1"], "--val-samples must be >= 0, got -1"),
        (["--side-code", "-1"], "--side-code must be >= 0.0, got -1.0"),
        (["--init", str(tmp_path / "no_checkpoint")], "--init: "),
    ):
        capsys.readouterr()
        assert main(base + opts) == 2 and not (tmp_path / "m").exists(), opts
        assert says in capsys.readouterr().err, opts
    capsys.readouterr()
    assert main(["train", "--out", str(tmp_path / "m")]) == 2
    assert "--dataset is required" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    for content, says in (
        ("ema_decay: 0.9\n", "unknown option(s) ['ema_decay']"),
        ("lr: fast\n", "lr must be"),
    ):
        bad.write_text(content)
        capsys.readouterr()
        assert main([*base, "--config", str(bad)]) == 2 and not (tmp_path / "m").exists()
        assert says in capsys.readouterr().err
    for gone in ("--arm-modes", "--chunk", "--bearing", "--ema-decay"):
        with pytest.raises(SystemExit):
            main([*base, gone, "1"])
    # several datasets: each is checked; the unusable second one is named, and nothing is written
    _, steer_ds = datasets
    out = tmp_path / "z"
    argv = [
        "train",
        "--dataset",
        str(steer_ds),
        str(tmp_path / "missing2"),
        "--out",
        str(out),
        "--no-progress",
    ]
    capsys.readouterr()
    assert main(argv) == 1
    assert "missing2" in capsys.readouterr().err
    assert not out.exists()


def test_identity_keeps_the_fields_older_runs_saved(datasets):
    """A resumed run compares identities: options at the defaults they had before they existed are left out,
    the policy's options sit under ``policy`` as they did, one dataset root is a string."""
    from steer.policies.steer_policy.train_config import TrainConfig

    _, steer_ds = datasets
    identity = TrainConfig(dataset=steer_ds, out=Path("x"), balance=0.0).identity()
    assert identity["dataset"] == str(steer_ds.resolve())
    assert not {"balance", "init", "close_radius", "close_threshold", "side_augment", "threads"} & set(
        identity
    )
    assert identity["policy"]["midline_y"] == 0.0 and identity["policy"]["object_feature_dim"] == 18
    assert not {"side_code", "name_match"} & set(identity["policy"])
    assert (
        TrainConfig(dataset=[steer_ds] * 2, out=Path("x")).identity()["dataset"]
        == [str(steer_ds.resolve())] * 2
    )
