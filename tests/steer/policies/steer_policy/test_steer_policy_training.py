"""The training loop: losses, checkpoints, resume, warm starts, threads, signals
(:mod:`steer.policies.steer_policy.training` and the modules it runs)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest


def test_loss_decreases_and_files_written(trained):
    out, history = trained
    train_loss = np.asarray(history["train"])
    assert train_loss.size == 150
    first, last = train_loss[:10].mean(), train_loss[-10:].mean()
    assert last < 0.6 * first, (first, last)
    for name in (
        "model.safetensors",
        "config.json",
        "embeddings.safetensors",
        "train_state.pt",
        "training_curve.png",
        "train_log.json",
    ):
        assert (out / name).is_file(), name
    assert (out / "training_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_the_training_loops_loss_is_the_detailed_one(datasets, cache_dir):
    """``compute_loss(..., details=False)`` (what the training loop calls) gives the same loss, and gradient,
    as the detailed call the validation makes, with the loss alone in its metrics."""
    import torch

    from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.data import action_range, load_training_data
    from steer.policies.steer_policy.embeddings import TextEmbedder
    from steer.policies.steer_policy.losses import TrainingTensors, compute_loss
    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicyModel

    data = load_training_data(datasets[1], "dense")
    low, high = action_range(data.actions)
    cfg = SteerPolicyConfig(d_model=32, n_heads=2, n_bins=21, action_low=low, action_high=high)
    embedder = TextEmbedder()
    t = TrainingTensors(data, cfg, embedder.embed(data.vocabulary))
    names = torch.from_numpy(embedder.embed(data.object_names))
    torch.manual_seed(0)
    model = SteerPolicyModel(cfg).train()
    idx = torch.arange(min(64, t.frame.numel()))
    results = []
    for details in (True, False):
        model.zero_grad(set_to_none=True)
        torch.manual_seed(3)  # the same dropout
        loss, metrics = compute_loss(model, t, names, idx, details=details)
        loss.backward()
        results.append(
            (loss.detach(), metrics, [p.grad.clone() for p in model.parameters() if p.grad is not None])
        )
    (loss, full, grads), (lean_loss, lean, lean_grads) = results
    assert torch.equal(loss, lean_loss) and full["loss"] == lean["loss"] == float(loss)
    assert lean.keys() == {"loss"} and {"arm", "gripper", "done", "arm_acc_1bin"} <= full.keys()
    assert len(grads) == len(lean_grads) > 0 and all(
        torch.equal(a, b) for a, b in zip(grads, lean_grads, strict=True)
    )


def test_resume_gives_the_same_result(datasets, cache_dir, tmp_path, make_cfg):
    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.errors import TrainingResumeError
    from steer.policies.steer_policy.training import train

    kw = dict(steps=30, save_every=10, eval_every=10, batch_size=32, val_fraction=0.5)
    full = train(make_cfg(datasets[1], tmp_path / "full", **kw), progress=False)
    # a "crash" at step 25 loses the steps after the checkpoint at 20; resume redoes them
    crashed = train(make_cfg(datasets[1], tmp_path / "resumed", **kw), progress=False, stop_at=25)
    assert crashed.interrupted and crashed.steps == 25
    with pytest.raises(TrainingResumeError, match="--resume"):
        train(make_cfg(datasets[1], tmp_path / "resumed", **kw), progress=False)
    with pytest.raises(TrainingResumeError, match="different settings"):
        train(make_cfg(datasets[1], tmp_path / "resumed", resume=True, **(kw | {"lr": 1e-4})), progress=False)
    resumed = train(make_cfg(datasets[1], tmp_path / "resumed", resume=True, **kw), progress=False)
    assert resumed.history["train"] == full.history["train"]
    a = load_file(str(tmp_path / "full" / "model.safetensors"))
    b = load_file(str(tmp_path / "resumed" / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_layer_norm_backward_threads_gives_the_one_thread_gradients():
    """On two threads LayerNorm's weight and bias gradients are two partial sums added; hooked, its backward
    runs on one thread (the sums of a one-thread run) and the count is set back after it."""
    import torch

    from steer.policies.steer_policy.threads import layer_norm_backward_threads, torch_threads

    g = torch.Generator().manual_seed(0)
    x = torch.randn(128 * 9, 64, generator=g, requires_grad=True)  # a batch of 128 samples' 9 tokens
    dy = torch.randn(128 * 9, 64, generator=g)
    norm = torch.nn.LayerNorm(64)

    def backward(threads: int, hooked: bool) -> tuple[list, int]:
        handles = layer_norm_backward_threads(norm, 1) if hooked else []
        norm.zero_grad(set_to_none=True)
        x.grad = None
        with torch_threads(threads):
            norm(x).backward(dy)
            after = torch.get_num_threads()
        for h in handles:
            h.remove()
        return [norm.weight.grad.clone(), norm.bias.grad.clone(), x.grad.clone()], after

    one, _ = backward(1, hooked=False)
    two, _ = backward(2, hooked=False)
    hooked, threads_after = backward(2, hooked=True)
    if all(torch.equal(a, b) for a, b in zip(one, two, strict=True)):
        pytest.skip("this torch's LayerNorm backward gives the same sums on one thread and on two")
    assert torch.equal(two[2], one[2])  # the input's gradient never differed: row by row
    assert all(torch.equal(a, b) for a, b in zip(hooked, one, strict=True))
    assert threads_after == 2


def test_reduce_threads_trains_the_one_thread_weights_on_two_threads(datasets, cache_dir, tmp_path, make_cfg):
    """``reduce_threads=1`` on two threads: the weights and losses of a one-thread run, bit for bit."""
    import json

    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.threads import torch_threads
    from steer.policies.steer_policy.training import train

    kw = dict(steps=20, save_every=20, eval_every=10, batch_size=128, val_fraction=0.5)
    with torch_threads(1):
        one = train(make_cfg(datasets[1], tmp_path / "one", **kw), progress=False)
    with torch_threads(2):
        two = train(make_cfg(datasets[1], tmp_path / "two", reduce_threads=1, **kw), progress=False)
    assert two.history == one.history
    a = load_file(str(tmp_path / "one" / "model.safetensors"))
    b = load_file(str(tmp_path / "two" / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    log = json.loads((tmp_path / "two" / "train_log.json").read_text())
    assert (log["threads"], log["reduce_threads"]) == (2, 1)
    with pytest.raises(TrainingConfigError, match="reduce_threads"):
        train(make_cfg(datasets[1], tmp_path / "bad", reduce_threads=-1, **kw), progress=False)
    assert not (tmp_path / "bad").exists()


def test_validation_subset_leaves_the_weights_and_the_final_validation_unchanged(
    datasets, cache_dir, tmp_path, make_cfg
):
    """``val_samples``: the validations before the last see a fixed subset, the last one all samples; the
    trained weights, the training losses and that final validation are those of validating on everything."""
    import json

    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.training import train

    kw = dict(steps=30, save_every=10, eval_every=10, batch_size=32, val_fraction=0.5)
    every = train(make_cfg(datasets[1], tmp_path / "all", val_samples=0, **kw), progress=False)
    part = train(make_cfg(datasets[1], tmp_path / "part", val_samples=50, **kw), progress=False)
    assert part.history["train"] == every.history["train"]
    a = load_file(str(tmp_path / "all" / "model.safetensors"))
    b = load_file(str(tmp_path / "part" / "model.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)
    total = every.history["val"][-1]["samples"]
    assert total > 50 and all(v["samples"] == total and not v["subset"] for v in every.history["val"])
    assert [v["step"] for v in part.history["val"]] == [0, 10, 20, 30]
    assert all(v["samples"] == 50 and v["subset"] for v in part.history["val"][:-1])
    assert part.history["val"][-1] == every.history["val"][-1]  # the same weights on all the samples
    assert part.history["val"][1]["loss"] != every.history["val"][1]["loss"]  # a subset, not the whole
    log = json.loads((tmp_path / "part" / "train_log.json").read_text())
    assert log["validation_samples"] == total and log["validation_seconds"] > 0
    with pytest.raises(TrainingConfigError, match="val_samples"):
        train(make_cfg(datasets[1], tmp_path / "bad", val_samples=-1, **kw), progress=False)
    assert not (tmp_path / "bad").exists()


def test_warm_start_continues_the_checkpoint_and_checks_its_options(
    trained, datasets, cache_dir, tmp_path, make_cfg
):
    """``init``: the run starts from the checkpoint's weights (its first loss is the trained one, far below a
    fresh network's), keeps its bins and normalization, counts its steps, resumes, and refuses a checkpoint
    trained with other labels or feature options before loading any data."""
    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.training import train

    ckpt, history = trained
    base = SteerPolicyConfig.load(ckpt)
    kw = dict(steps=20, save_every=10, eval_every=10, batch_size=32, lr=1e-4)
    fresh = train(make_cfg(datasets[1], tmp_path / "fresh", **kw), progress=False)
    warm = train(make_cfg(datasets[1], tmp_path / "warm", init=ckpt, **kw), progress=False)
    assert warm.history["train"][0] < 0.7 * fresh.history["train"][0]
    assert warm.history["train"][0] < 1.5 * float(np.mean(history["train"][-20:]))
    cfg = SteerPolicyConfig.load(tmp_path / "warm")
    assert cfg.steps == base.steps + 20 and cfg.warm_start == str(ckpt.resolve())
    # its log says what the starting checkpoint cost (bench/policy.py adds it to the run's own wall-clock)
    import json

    init_log = json.loads((ckpt / "train_log.json").read_text())
    warm_log = json.loads((tmp_path / "warm" / "train_log.json").read_text())
    assert warm_log["init_steps"] == init_log["steps"] and warm_log["init_seconds"] == init_log["seconds"]
    assert "init_steps" not in json.loads((tmp_path / "fresh" / "train_log.json").read_text())
    assert (cfg.action_low, cfg.action_high) == (base.action_low, base.action_high)
    w, b = load_file(str(tmp_path / "warm" / "model.safetensors")), load_file(str(ckpt / "model.safetensors"))
    assert torch.equal(w["robot_mean"], b["robot_mean"]) and torch.equal(w["object_std"], b["object_std"])
    # the checkpoint's cached instruction embeddings are saved on, also those of instructions the new data lacks
    import shutil

    from steer.policies.steer_policy.modeling_steer_policy import load_pretrained, save_pretrained

    model, vocabulary = load_pretrained(ckpt)
    extra = tmp_path / "init_extra"
    shutil.copytree(ckpt, extra)
    save_pretrained(extra, model, vocabulary | {"wave at the camera": np.ones(model.config.text_dim)})
    train(make_cfg(datasets[1], tmp_path / "warm_extra", init=extra, **(kw | {"steps": 2})), progress=False)
    saved = load_pretrained(tmp_path / "warm_extra")[1]
    assert set(vocabulary) | {"wave at the camera"} <= set(saved)
    np.testing.assert_array_equal(saved["wave at the camera"], np.ones(model.config.text_dim))
    # interrupted and resumed: the same weights as the uninterrupted warm run
    train(make_cfg(datasets[1], tmp_path / "warm2", init=ckpt, **kw), progress=False, stop_at=15)
    again = train(make_cfg(datasets[1], tmp_path / "warm2", init=ckpt, resume=True, **kw), progress=False)
    assert again.history["train"] == warm.history["train"]
    # other labels, or other feature options, are refused before anything is written
    with pytest.raises(TrainingConfigError, match="labels 'dense'"):
        train(make_cfg(datasets[1], tmp_path / "bad1", init=ckpt, labels="original", **kw), progress=False)
    with pytest.raises(TrainingConfigError, match="midline_y"):
        train(make_cfg(datasets[1], tmp_path / "bad2", init=ckpt, midline_y=0.0, **kw), progress=False)
    with pytest.raises(TrainingConfigError, match="no model.safetensors"):
        train(make_cfg(datasets[1], tmp_path / "bad3", init=tmp_path / "nothing", **kw), progress=False)
    assert not any((tmp_path / n).exists() for n in ("bad1", "bad2", "bad3"))


def test_balanced_training_draws_other_batches_and_resumes(datasets, cache_dir, tmp_path, make_cfg):
    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.training import TRAIN_STATE_FILE, train

    kw = dict(steps=20, save_every=10, eval_every=10, batch_size=32, val_fraction=0.5)
    plain = train(make_cfg(datasets[1], tmp_path / "plain", **kw), progress=False)
    full = train(make_cfg(datasets[1], tmp_path / "full", balance=1.0, **kw), progress=False)
    assert full.history["train"] != plain.history["train"]
    assert (
        torch.load(tmp_path / "plain" / TRAIN_STATE_FILE, weights_only=True)["identity"].get("balance")
        is None
    )
    train(make_cfg(datasets[1], tmp_path / "resumed", balance=1.0, **kw), progress=False, stop_at=15)
    resumed = train(
        make_cfg(datasets[1], tmp_path / "resumed", balance=1.0, resume=True, **kw), progress=False
    )
    assert resumed.history["train"] == full.history["train"]
    a = load_file(str(tmp_path / "full" / "model.safetensors"))
    b = load_file(str(tmp_path / "resumed" / "model.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(TrainingConfigError, match="balance"):
        train(make_cfg(datasets[1], tmp_path / "bad", balance=2.0, **kw), progress=False)
    assert not (tmp_path / "bad").exists()


def test_sigterm_saves_the_run_and_exits_143(datasets, cache_dir, tmp_path):
    """``steer train`` stopped by SIGTERM (a supervisor, a session's end) saves after the current step, as
    Ctrl-C does, and says it was stopped (exit 143); the saved state is the step it reports."""
    import signal
    import time

    import torch

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "steer.cli", "train", "--dataset", str(datasets[1]), "--out", str(out)]
    cmd += ["--steps", "100000", "--eval-every", "5", "--save-every", "100000", "--threads", "1"]
    cmd += ["--no-progress", "--val-fraction", "0.5"]
    env = os.environ | {"HF_HUB_OFFLINE": "1", "STEER_CACHE_DIR": str(cache_dir)}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300
        for line in proc.stderr:  # training has started once the first validation line is out
            if line.startswith("step 5:") or time.monotonic() > deadline:
                break
        proc.send_signal(signal.SIGTERM)
        rest, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM
    assert "interrupted" in rest
    state = torch.load(out / "train_state.pt", weights_only=False)
    assert 5 <= state["step"] < 100000
    assert f"steps: {state['step']}" in rest


def test_name_swap_training_finds_an_object_by_a_name_never_trained_on(trained, datasets, tmp_path, make_cfg):
    """Warm-started with the name-match term and trained with made-up names swapped in (instruction and token
    alike), the policy's target pointer picks an object called by a name in neither the data nor the swap
    pool, where the warm start's does not; the renamed instructions are not saved with the checkpoint; the
    options are checked and recorded for resuming."""
    import numpy as np

    import steer
    from steer.policies.steer_policy.errors import TrainingConfigError, TrainingResumeError
    from steer.policies.steer_policy.modeling_steer_policy import load_pretrained
    from steer.policies.steer_policy.training import train

    _, dst = datasets
    out = tmp_path / "swap"
    cfg = make_cfg(dst, out, init=trained[0], steps=100, name_swap=0.3, pointer_loss=1.0, name_match=10.0)
    train(cfg, progress=False)
    assert steer.load_policy(out).config.name_match == 10.0
    _, vocabulary = load_pretrained(out)
    assert not any("bottle" in t or "sponge" in t for t in vocabulary)

    def pointer(path, names, instruction):
        return steer.load_policy(path)._conditioning(names, instruction).pointer.detach().numpy()[0]

    names = ["pink cup", "blue bowl", "teal kettle", "green block"]  # the red can, renamed
    swapped = pointer(out, names, "lift the teal kettle")
    plain = pointer(trained[0], names, "lift the teal kettle")
    assert swapped.argmax() == 2 and swapped[2] > 0.5 > plain[2], (swapped, plain)
    with pytest.raises(TrainingResumeError, match="name_swap, pointer_loss, policy"):
        train(make_cfg(dst, out, init=trained[0], steps=110, resume=True), progress=False)
    with pytest.raises(TrainingConfigError, match=r"name_swap must be in \[0.0, 1.0\]"):
        train(make_cfg(dst, tmp_path / "bad", name_swap=-0.1), progress=False)
    assert not (tmp_path / "bad").exists()
    assert np.isclose(swapped.sum(), 1.0)


def test_training_on_named_sides_also_learns_the_plain_command(datasets, cache_dir, tmp_path, make_cfg):
    """Relabeled with --name-sides, the knock-over's side grasp names its side; trained with the default
    side_augment the checkpoint has learned the plain "from the side" too (it embeds both), with 0 only the
    named one."""
    import json

    from safetensors import safe_open

    from relabel import RelabelConfig, relabel
    from steer.policies.steer_policy.training import train

    src, _ = datasets
    named = tmp_path / "named"
    relabel(src, named, RelabelConfig(profile="steer-sim", report=False, name_sides=True))
    rows = [json.loads(line) for line in (named / "steer" / "segments.jsonl").read_text().splitlines()]
    sided = {s["instruction"] for r in rows for s in r["segments"] if s["instruction"].endswith(" side")}
    assert sided and all(t.endswith(("left side", "right side")) for t in sided), sided
    out = tmp_path / "ckpt"
    train(make_cfg(named, out, steps=40, save_every=40, eval_every=40), progress=False)
    with safe_open(str(out / "embeddings.safetensors"), "np") as f:
        texts = json.loads(f.metadata()["texts"])
        emb = f.get_tensor("embeddings")
    plain = {t.replace(" left side", " side").replace(" right side", " side") for t in sided}
    assert sided <= set(texts) and plain <= set(texts)
    assert emb.shape[0] == len(texts)
    out0 = tmp_path / "ckpt0"
    train(make_cfg(named, out0, steps=40, save_every=40, eval_every=40, side_augment=0.0), progress=False)
    with safe_open(str(out0 / "embeddings.safetensors"), "np") as f:
        texts0 = json.loads(f.metadata()["texts"])
    assert sided <= set(texts0) and not plain & set(texts0)


def test_side_code_reaches_the_policy_and_is_kept_by_a_warm_start(
    trained, datasets, cache_dir, tmp_path, make_cfg
):
    """A checkpoint with a side code conditions on "left" and "right" differently at inference where one
    without it barely does; ``--side-code`` given with ``--init`` is saved, and 0 keeps the warm start's."""
    import torch

    import steer
    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.errors import CheckpointError
    from steer.policies.steer_policy.training import train

    out, _ = trained
    _, dst = datasets
    left, right = "grasp the pink cup from the left side", "grasp the pink cup from the right side"
    coded = tmp_path / "coded"
    train(make_cfg(dst, coded, init=out, steps=2, save_every=2, eval_every=2, side_code=1.0), progress=False)
    assert steer.load_policy(coded).config.side_code == 1.0
    kept = tmp_path / "kept"
    train(make_cfg(dst, kept, init=coded, steps=2, save_every=2, eval_every=2), progress=False)
    assert steer.load_policy(kept).config.side_code == 1.0
    gaps = {}
    for name, path in (("plain", out), ("coded", coded)):
        policy = steer.load_policy(path)
        names = policy.config.object_names
        with torch.no_grad():
            a, b = (policy._conditioning(names, t).instruction for t in (left, right))
        gaps[name] = float(torch.linalg.norm(a - b) / torch.linalg.norm(a))
    assert gaps["coded"] > 5 * gaps["plain"], gaps
    with pytest.raises(CheckpointError, match="side_code must be >= 0"):
        SteerPolicyConfig(side_code=-1.0)


def test_close_threshold_is_saved_kept_by_a_warm_start_and_decides_the_close(
    trained, datasets, tmp_path, make_cfg
):
    """``close_threshold`` given to training is written into the checkpoint (with ``init`` too), a run
    without it keeps the warm start's, a value outside [0, 1] is refused before anything is written, and
    the saved value is the one the gripper closes at."""
    import numpy as np

    import steer
    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.training import train

    out, _ = trained
    _, dst = datasets
    raised = tmp_path / "raised"
    train(
        make_cfg(dst, raised, init=out, steps=2, save_every=2, eval_every=2, close_threshold=0.6),
        progress=False,
    )
    assert steer.load_policy(out).config.close_threshold == 0.05
    assert steer.load_policy(raised).config.close_threshold == 0.6
    kept = tmp_path / "kept"
    train(make_cfg(dst, kept, init=raised, steps=2, save_every=2, eval_every=2), progress=False)
    policy = steer.load_policy(kept)
    assert policy.config.close_threshold == 0.6
    open_fingers = np.array([[0.0] * 7 + [0.04, -0.04]])
    policy.reset()
    assert [policy._gripper(p, open_fingers) for p in (0.3, 0.55, 0.65)] == [-1, -1, 1]
    bad = tmp_path / "bad"
    with pytest.raises(TrainingConfigError, match=r"close_threshold must be in \[0.0, 1.0\]"):
        train(make_cfg(dst, bad, init=out, steps=2, close_threshold=1.5), progress=False)
    assert not bad.exists()
