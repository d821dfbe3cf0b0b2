"""The STEER state policy on a real tiny dataset: ``steer collect`` (2 episodes) then ``steer relabel``.

The dataset is collected and relabeled once per module through the real Python APIs; one short training run
is shared by the loss, round-trip, skill-API and steerability tests, and the resume test runs its own pair.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

TASKS = ["pick red can", "knock pink cup over"]


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    """A private MiniLM embedding cache (``STEER_CACHE_DIR``) for this module."""
    path = tmp_path_factory.mktemp("steer_cache")
    old = os.environ.get("STEER_CACHE_DIR")
    os.environ["STEER_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("STEER_CACHE_DIR", None)
    else:
        os.environ["STEER_CACHE_DIR"] = old


def _shared_dir(tmp_path_factory: pytest.TempPathFactory, name: str) -> Path:
    """A directory shared by the pytest-xdist workers of one run (built once, under a file lock)."""
    return tmp_path_factory.getbasetemp().parent / name


@pytest.fixture(scope="module")
def datasets(tmp_path_factory) -> tuple[Path, Path]:
    """``(source, relabeled)``: 2 scripted episodes collected with ``sim_scenes.collect``, then relabeled.

    Built once per test run even when xdist spreads this module over several workers.
    """
    from filelock import FileLock

    from relabel import RelabelConfig, relabel
    from sim_scenes.collect import CollectConfig, collect

    root = _shared_dir(tmp_path_factory, "steer_policy_data")
    src, out = root / "sim", root / "sim_steer"
    root.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(root) + ".lock"):
        if not (out / "meta" / "info.json").is_file():
            summary = collect(CollectConfig(out=src, tasks=TASKS, episodes=2, seed=3, overwrite=True))
            assert summary.episodes == 2
            relabel(src, out, RelabelConfig(profile="steer-sim", report=False, overwrite=True))
    return src, out


def _cfg(dataset: Path, out: Path, **kw):
    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.training import TrainConfig

    small = SteerPolicyConfig(d_model=64, n_layers=2, n_heads=4, n_bins=31)
    base = dict(
        dataset=dataset,
        out=out,
        steps=150,
        batch_size=64,
        lr=2e-3,
        warmup=10,
        val_fraction=0.0,
        eval_every=50,
        save_every=50,
        seed=0,
        policy=small,
    )
    return TrainConfig(**(base | kw))


@pytest.fixture(scope="module")
def trained(datasets, cache_dir, tmp_path_factory):
    """One short dense-label training run on the relabeled dataset: ``(checkpoint, result)``."""
    from filelock import FileLock

    from steer.policies.steer_policy.training import LOG_FILE, TRAIN_STATE_FILE, train

    out = _shared_dir(tmp_path_factory, "steer_policy_ckpt")
    with FileLock(str(out) + ".lock"):
        if not (out / LOG_FILE).is_file():
            if out.exists():
                import shutil

                shutil.rmtree(out)
            train(_cfg(datasets[1], out), progress=False)
    import torch

    history = torch.load(out / TRAIN_STATE_FILE, weights_only=True)["history"]
    return out, history


def _frame_obs(dataset: Path, row: int) -> tuple[dict, str]:
    """A live-style observation dict (as ``TabletopEnv`` returns) built from one dataset frame, and its task."""
    from steer.policies.steer_policy.features import object_names_from_features
    from steer_common.lerobot_io import open_layout, read_columns

    layout = open_layout(dataset)
    names = object_names_from_features(layout.feature_names("observation.environment_state"))
    cols = read_columns(
        layout.data_files[0], ["observation.state", "observation.environment_state", "task_index"]
    )
    s = cols["observation.state"][row].astype(np.float64)
    e = cols["observation.environment_state"][row].astype(np.float64).reshape(-1, 7)
    obs = {
        "eef_pos": s[:3],
        "eef_quat": s[3:7],
        "gripper_qpos": s[7:9],
        "objects": {n: e[i] for i, n in enumerate(names)},
    }
    return obs, layout.tasks[int(cols["task_index"][row])]


# ---------------------------------------------------------------------------------------------------------


def test_import_steer_and_help_do_not_import_torch():
    code = (
        "import sys, steer, steer.cli; steer.cli.build_parser(); "
        "import steer.policies.steer_policy, steer.commands.train; "
        "assert 'torch' not in sys.modules, 'torch imported'; print('ok')"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "ok" in r.stdout


def test_model_shapes_and_binning():
    import torch

    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.features import (
        OBJECT_FEATURE_DIM,
        ROBOT_FEATURE_DIM,
        object_features,
        robot_features,
    )
    from steer.policies.steer_policy.modeling_steer_policy import (
        SteerPolicyModel,
        actions_to_bins,
        bins_to_actions,
    )

    cfg = SteerPolicyConfig(d_model=32, n_heads=2, n_bins=21, action_low=[-0.5] * 6, action_high=[0.5] * 6)
    rng = np.random.default_rng(0)
    state = np.concatenate([rng.normal(size=(5, 3)), [[0, 0, 0, 1]] * 5, rng.normal(size=(5, 2))], axis=1)
    objs = np.concatenate([rng.normal(size=(5, 3, 3)), np.tile([0, 0, 0, 1.0], (5, 3, 1))], axis=2)
    rf, of = robot_features(state), object_features(state, objs)
    assert rf.shape == (5, ROBOT_FEATURE_DIM) and of.shape == (5, 3, OBJECT_FEATURE_DIM)
    # identity orientations: the relative position in the eef frame equals the world offset
    np.testing.assert_allclose(of[..., :3], objs[..., :3] - state[:, None, :3], atol=1e-5)
    model = SteerPolicyModel(cfg)
    out = model(
        torch.from_numpy(rf), torch.from_numpy(of), torch.randn(3, cfg.text_dim), torch.randn(5, cfg.text_dim)
    )
    assert out["arm"].shape == (5, 6, 21)
    assert out["gripper"].shape == (5, 2)
    assert out["done"].shape == (5,)
    # a different number of objects works with the same weights (objects are a set, found by name)
    out2 = model(torch.from_numpy(rf), torch.from_numpy(of[:, :2]), torch.randn(2, 384), torch.randn(5, 384))
    assert out2["arm"].shape == (5, 6, 21)
    acts = np.array([[0.0] * 6, [0.49] * 6, [-2.0] * 6])
    bins = actions_to_bins(acts, cfg)
    assert bins[0].tolist() == [10] * 6 and bins[2].tolist() == [0] * 6
    np.testing.assert_allclose(bins_to_actions(bins[0], cfg), 0.0, atol=1e-12)  # zero is a bin centre


def test_token_features_are_the_separate_features_exactly():
    from steer.policies.steer_policy.features import object_features, robot_features, token_features

    rng = np.random.default_rng(1)
    state = np.concatenate(
        [rng.normal(size=(4, 3)), rng.normal(size=(4, 4)), rng.normal(size=(4, 2))], axis=1
    )
    objs = np.concatenate([rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3, 4))], axis=2)
    robot, objects = token_features(state, objs, 0.0, (-0.56, 0.0))
    np.testing.assert_array_equal(robot, robot_features(state))
    np.testing.assert_array_equal(objects, object_features(state, objs, 0.0, (-0.56, 0.0)))


def test_a_reused_conditioning_gives_the_forward_pass_without_it():
    """``condition`` (instruction- and name-only) computed once and passed in: the same logits, exactly,
    also for a padded batch; without names or conditioning the forward pass says what is missing."""
    import torch

    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicyModel

    torch.manual_seed(0)
    cfg = SteerPolicyConfig(d_model=32, n_heads=2, n_bins=21, action_low=[-0.5] * 6, action_high=[0.5] * 6)
    model = SteerPolicyModel(cfg).eval()
    with torch.no_grad():
        for film in model.films:  # zero-initialized (identity FiLM): give them something to carry
            film.weight.normal_(0, 0.05)
    robot = torch.randn(3, cfg.robot_feature_dim)
    objects = torch.randn(3, 4, cfg.object_feature_dim)
    names, instruction = torch.randn(3, 4, cfg.text_dim), torch.randn(3, cfg.text_dim)
    mask = torch.tensor([[False] * 4, [False, False, False, True], [False, False, True, True]])
    with torch.no_grad():
        plain = model(robot, objects, names, instruction, mask)
        cond = model.condition(names, instruction, mask)
        reused = model(robot, objects, None, None, mask, conditioning=cond)
        other = model(robot, objects, names, torch.randn(3, cfg.text_dim), mask)
    for key in ("arm", "gripper", "done", "pointer"):
        torch.testing.assert_close(reused[key], plain[key], rtol=0, atol=0)
    assert not torch.allclose(other["arm"], plain["arm"])  # the instruction does reach the logits
    with pytest.raises(ValueError, match="names and instruction"):
        model(robot, objects, None, instruction)


def test_the_encoder_kernel_called_directly_gives_the_layers_own_outputs():
    """At inference without padding the model calls the encoder layers' fused kernel itself: the outputs
    are exactly those of going through ``TransformerEncoderLayer.forward``; in training, with padding or
    with an odd head count (no fused kernel) it goes through the layers."""
    import torch

    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicyModel

    torch.manual_seed(0)
    cfg = SteerPolicyConfig(d_model=32, n_heads=2, n_bins=21, action_low=[-0.5] * 6, action_high=[0.5] * 6)
    model = SteerPolicyModel(cfg).eval()
    assert model._fusable
    robot, objects = torch.randn(3, cfg.robot_feature_dim), torch.randn(3, 4, cfg.object_feature_dim)
    names, instruction = torch.randn(4, cfg.text_dim), torch.randn(3, cfg.text_dim)
    calls = []
    for layer in model.layers:  # counts the calls through the layers' own forward
        layer.forward = (lambda f: lambda *a, **k: calls.append(1) or f(*a, **k))(layer.forward)
    with torch.inference_mode():
        direct = model(robot, objects, names, instruction)
        assert calls == []
        model._fusable = False
        through = model(robot, objects, names, instruction)
        assert len(calls) == cfg.n_layers
        model._fusable = True
        model(robot, objects, names, instruction, torch.zeros(3, 4, dtype=torch.bool))  # padding
        assert len(calls) == 2 * cfg.n_layers
    for key in ("arm", "gripper", "done", "pointer"):
        torch.testing.assert_close(direct[key], through[key], rtol=0, atol=0)
    model.train()
    model(robot, objects, names, instruction)
    assert len(calls) == 3 * cfg.n_layers
    odd = SteerPolicyConfig(d_model=33, n_heads=3, n_bins=21, action_low=[-0.5] * 6, action_high=[0.5] * 6)
    assert not SteerPolicyModel(odd)._fusable


def test_the_policy_recomputes_its_conditioning_when_the_instruction_changes(trained, datasets):
    import steer

    out, _ = trained
    obs, _ = _frame_obs(datasets[1], 20)
    vocab = [t for t in steer.load_policy(out).embedder.vocabulary if t.startswith(("grasp", "lift"))]
    first, second = vocab[0], vocab[-1]
    policy = steer.load_policy(out)
    policy.predict(obs, first)
    after = policy.predict(dict(obs), second)  # the cached conditioning was the first instruction's
    fresh = steer.load_policy(out).predict(dict(obs), second)
    np.testing.assert_array_equal(after.arm_probs, fresh.arm_probs)
    assert after.done == fresh.done and after.gripper_close == fresh.gripper_close


def test_training_data_labels(datasets, cache_dir):
    from steer.policies.steer_policy.errors import TrainingDataError
    from steer.policies.steer_policy.training import load_training_data

    src, steer_ds = datasets
    dense = load_training_data(steer_ds, "dense")
    original = load_training_data(steer_ds, "original")
    assert set(original.vocabulary) == set(TASKS)
    assert any(t.startswith("grasp the red can") for t in dense.vocabulary)
    assert "lift the red can" in dense.vocabulary
    assert not set(dense.vocabulary) & set(TASKS)
    assert dense.object_names == ["pink cup", "blue bowl", "red can", "green block"]
    # the baseline from the never-relabeled source gives the same coarse labels
    assert load_training_data(src, "original").vocabulary == original.vocabulary
    with pytest.raises(TrainingDataError, match="not relabeled"):
        load_training_data(src, "dense")
    # termination targets: positives at the end of every instruction run, extra positives after it
    assert dense.sample_done.sum() > original.sample_done.sum() > 0
    assert (~dense.sample_act).sum() > 0 and dense.sample_done[~dense.sample_act].all()


def test_the_training_loops_loss_is_the_detailed_one(datasets, cache_dir):
    """``compute_loss(..., details=False)`` (what the training loop calls) gives the same loss, and gradient,
    as the detailed call the validation makes, with the loss alone in its metrics."""
    import torch

    from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.embeddings import TextEmbedder
    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicyModel
    from steer.policies.steer_policy.training import _Tensors, action_range, compute_loss, load_training_data

    data = load_training_data(datasets[1], "dense")
    low, high = action_range(data.actions)
    cfg = SteerPolicyConfig(d_model=32, n_heads=2, n_bins=21, action_low=low, action_high=high)
    embedder = TextEmbedder()
    t = _Tensors(data, cfg, embedder.embed(data.vocabulary))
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


def test_datasets_merge_into_one(datasets, cache_dir):
    """Two datasets train as one: episodes renumbered after each other, vocabularies merged, objects checked."""
    import dataclasses

    from steer.policies.steer_policy.errors import TrainingDataError
    from steer.policies.steer_policy.training import TrainConfig, load_training_data, merge_training_data

    _, steer_ds = datasets
    dense = load_training_data(steer_ds, "dense")
    # a second part with a smaller vocabulary, so its instruction indices must be remapped
    keep = [i for i, t in enumerate(dense.vocabulary) if t.startswith("lift")]
    sel = np.isin(dense.sample_instr, keep)
    lifts = dataclasses.replace(
        dense,
        vocabulary=[dense.vocabulary[i] for i in keep],
        sample_frame=dense.sample_frame[sel],
        sample_instr=np.searchsorted(keep, dense.sample_instr[sel]),
        sample_done=dense.sample_done[sel],
        sample_act=dense.sample_act[sel],
    )
    merged = merge_training_data([dense, lifts])
    n = len(dense.episode)
    assert len(merged.episode) == 2 * n
    assert merged.episode[n:].min() == dense.episode.max() + 1  # the second part's episodes come after
    assert len(np.unique(merged.episode)) == 2 * len(np.unique(dense.episode))
    assert merged.vocabulary == dense.vocabulary
    second = slice(len(dense.sample_frame), None)
    assert (merged.sample_frame[second] >= n).all()
    texts = [merged.vocabulary[i] for i in merged.sample_instr[second]]
    assert texts == [dense.vocabulary[i] for i in dense.sample_instr[sel]]  # the same instruction per sample
    np.testing.assert_array_equal(
        merged.actions[merged.sample_frame[second]], dense.actions[lifts.sample_frame]
    )

    other = dataclasses.replace(dense, object_names=list(reversed(dense.object_names)))
    with pytest.raises(TrainingDataError, match="same scene"):
        merge_training_data([dense, other], ["a", "b"])
    # one root keeps the identity older runs saved (a string); several are a list
    cfg = TrainConfig(dataset=steer_ds, out=Path("x"))
    assert cfg.identity()["dataset"] == str(steer_ds.resolve())
    cfg2 = TrainConfig(dataset=[steer_ds, steer_ds], out=Path("x"))
    assert cfg2.identity()["dataset"] == [str(steer_ds.resolve())] * 2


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


def test_checkpoint_round_trip(trained, datasets):
    import torch
    from safetensors.torch import load_file

    import steer
    from steer.policies.steer_policy import SteerPolicyConfig

    out, _ = trained
    policy = steer.load_policy(out)
    saved = load_file(str(out / "model.safetensors"))
    for k, v in policy.model.state_dict().items():
        assert torch.equal(v, saved[k]), k
    assert SteerPolicyConfig.load(out) == policy.config
    assert policy.config.steps == 150 and policy.config.labels == "dense"
    obs, task = _frame_obs(datasets[1], 5)
    a1 = policy.act(obs, task)
    again = steer.load_policy(out)
    np.testing.assert_array_equal(a1, again.act(obs, task))
    assert a1.shape == (7,) and a1[6] in (-1.0, 1.0)
    assert isinstance(policy.done(obs, task), bool)


def test_policy_backend_runs_on_the_real_scene(trained):
    """skills_api's PolicyBackend drives the real TabletopEnv with the trained checkpoint."""
    from sim_scenes.tabletop import TabletopEnv
    from skills_api.backends import PolicyBackend
    from steer.evaluation.executors import Command

    out, _ = trained
    env = TabletopEnv()
    try:
        env.reset(seed=0)
        steps = []

        def step(action):
            assert action.shape == (7,) and np.all(np.abs(action) <= 1.0 + 1e-9)
            steps.append(action)
            obs, *_ = env.step(action)
            return obs

        grasp = Command("grasp the red can from the side", "grasp", "red can", "side", 5)
        res = PolicyBackend(out).execute(env, grasp, step)
        assert len(steps) == res.steps <= 5
        assert res.finished or res.steps == 5
        # lift with gripper="hold": every step commands the gripper closed, whatever the network says
        steps.clear()
        lift = Command("lift the red can", "lift", "red can", None, 5)
        PolicyBackend(out, gripper="hold").execute(env, lift, step)
        assert len(steps) == 5 and all(a[6] == 1.0 for a in steps)
    finally:
        env.close()
    from skills_api.errors import BackendUnavailable

    with pytest.raises(BackendUnavailable, match="valid: policy, hold"):
        PolicyBackend(out, gripper="sometimes")


def test_instructions_change_the_action_distribution(trained, datasets):
    import steer

    out, _ = trained
    policy = steer.load_policy(out)
    vocab = [t for t in policy.embedder.vocabulary if t.startswith(("grasp", "lift", "place", "reorient"))]
    grasp = next(t for t in vocab if t.startswith("grasp the red can"))
    obs, _ = _frame_obs(datasets[1], 20)  # early in the pick-red-can episode: reaching for the can
    p_grasp = policy.predict(obs, grasp)
    p_same = policy.predict(dict(obs), grasp)
    np.testing.assert_allclose(p_grasp.arm_probs, p_same.arm_probs, atol=1e-6)
    tv = []
    for other in vocab:
        if other == grasp:
            continue
        q = policy.predict(obs, other)
        tv.append(0.5 * np.abs(p_grasp.arm_probs - q.arm_probs).sum(axis=1).mean())
    # the same network before training (same normalization, fresh weights) as the reference
    import torch

    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicy, SteerPolicyModel

    torch.manual_seed(0)
    fresh = SteerPolicyModel(policy.config)
    for name in ("robot_mean", "robot_std", "object_mean", "object_std"):
        getattr(fresh, name).copy_(getattr(policy.model, name))
    untrained = SteerPolicy(fresh, policy.embedder)
    u = untrained.predict(obs, grasp)
    tv0 = [
        0.5 * np.abs(u.arm_probs - untrained.predict(obs, o).arm_probs).sum(axis=1).mean()
        for o in vocab
        if o != grasp
    ]
    # total-variation distance between the per-dimension bin distributions, averaged over dimensions
    assert max(tv) > 0.03 and max(tv) > 3 * max(tv0), (tv, tv0)


def test_resume_gives_the_same_result(datasets, cache_dir, tmp_path):
    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.errors import TrainingResumeError
    from steer.policies.steer_policy.training import train

    kw = dict(steps=30, save_every=10, eval_every=10, batch_size=32, val_fraction=0.5)
    full = train(_cfg(datasets[1], tmp_path / "full", **kw), progress=False)
    # a "crash" at step 25 loses the steps after the checkpoint at 20; resume redoes them
    crashed = train(_cfg(datasets[1], tmp_path / "resumed", **kw), progress=False, stop_at=25)
    assert crashed.interrupted and crashed.steps == 25
    with pytest.raises(TrainingResumeError, match="--resume"):
        train(_cfg(datasets[1], tmp_path / "resumed", **kw), progress=False)
    with pytest.raises(TrainingResumeError, match="different settings"):
        train(_cfg(datasets[1], tmp_path / "resumed", resume=True, **(kw | {"lr": 1e-4})), progress=False)
    resumed = train(_cfg(datasets[1], tmp_path / "resumed", resume=True, **kw), progress=False)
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


def test_reduce_threads_trains_the_one_thread_weights_on_two_threads(datasets, cache_dir, tmp_path):
    """``reduce_threads=1`` on two threads: the weights and losses of a one-thread run, bit for bit."""
    import json

    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.threads import torch_threads
    from steer.policies.steer_policy.training import train

    kw = dict(steps=20, save_every=20, eval_every=10, batch_size=128, val_fraction=0.5)
    with torch_threads(1):
        one = train(_cfg(datasets[1], tmp_path / "one", **kw), progress=False)
    with torch_threads(2):
        two = train(_cfg(datasets[1], tmp_path / "two", reduce_threads=1, **kw), progress=False)
    assert two.history == one.history
    a = load_file(str(tmp_path / "one" / "model.safetensors"))
    b = load_file(str(tmp_path / "two" / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    log = json.loads((tmp_path / "two" / "train_log.json").read_text())
    assert (log["threads"], log["reduce_threads"]) == (2, 1)
    with pytest.raises(TrainingConfigError, match="reduce_threads"):
        train(_cfg(datasets[1], tmp_path / "bad", reduce_threads=-1, **kw), progress=False)
    assert not (tmp_path / "bad").exists()


def test_validation_subset_leaves_the_weights_and_the_final_validation_unchanged(
    datasets, cache_dir, tmp_path
):
    """``val_samples``: the validations before the last see a fixed subset, the last one all samples; the
    trained weights, the training losses and that final validation are those of validating on everything."""
    import json

    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.training import train

    kw = dict(steps=30, save_every=10, eval_every=10, batch_size=32, val_fraction=0.5)
    every = train(_cfg(datasets[1], tmp_path / "all", val_samples=0, **kw), progress=False)
    part = train(_cfg(datasets[1], tmp_path / "part", val_samples=50, **kw), progress=False)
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
        train(_cfg(datasets[1], tmp_path / "bad", val_samples=-1, **kw), progress=False)
    assert not (tmp_path / "bad").exists()


def test_warm_start_continues_the_checkpoint_and_checks_its_options(trained, datasets, cache_dir, tmp_path):
    """``init``: the run starts from the checkpoint's weights (its first loss is the trained one, far below a
    fresh network's), keeps its bins and normalization, counts its steps, resumes, and refuses a checkpoint
    trained with other labels or feature options before loading any data."""
    import dataclasses

    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.training import train

    ckpt, history = trained
    base = SteerPolicyConfig.load(ckpt)
    kw = dict(steps=20, save_every=10, eval_every=10, batch_size=32, lr=1e-4)
    fresh = train(_cfg(datasets[1], tmp_path / "fresh", **kw), progress=False)
    warm = train(_cfg(datasets[1], tmp_path / "warm", init=ckpt, **kw), progress=False)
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
    train(_cfg(datasets[1], tmp_path / "warm_extra", init=extra, **(kw | {"steps": 2})), progress=False)
    saved = load_pretrained(tmp_path / "warm_extra")[1]
    assert set(vocabulary) | {"wave at the camera"} <= set(saved)
    np.testing.assert_array_equal(saved["wave at the camera"], np.ones(model.config.text_dim))
    # interrupted and resumed: the same weights as the uninterrupted warm run
    train(_cfg(datasets[1], tmp_path / "warm2", init=ckpt, **kw), progress=False, stop_at=15)
    again = train(_cfg(datasets[1], tmp_path / "warm2", init=ckpt, resume=True, **kw), progress=False)
    assert again.history["train"] == warm.history["train"]
    # other labels, or other feature options, are refused before anything is written
    with pytest.raises(TrainingConfigError, match="labels 'dense'"):
        train(_cfg(datasets[1], tmp_path / "bad1", init=ckpt, labels="original", **kw), progress=False)
    other = dataclasses.replace(_cfg(datasets[1], tmp_path).policy, midline_y=0.0, object_feature_dim=18)
    with pytest.raises(TrainingConfigError, match="midline_y"):
        train(_cfg(datasets[1], tmp_path / "bad2", init=ckpt, policy=other, **kw), progress=False)
    with pytest.raises(TrainingConfigError, match="no model.safetensors"):
        train(_cfg(datasets[1], tmp_path / "bad3", init=tmp_path / "nothing", **kw), progress=False)
    assert not any((tmp_path / n).exists() for n in ("bad1", "bad2", "bad3"))


def test_weight_average_is_what_is_saved_and_resumes(datasets, cache_dir, tmp_path):
    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.training import TRAIN_STATE_FILE, train

    kw = dict(steps=30, save_every=10, eval_every=10, batch_size=32, val_fraction=0.5, ema_decay=0.9)
    full = train(_cfg(datasets[1], tmp_path / "full", **kw), progress=False)
    state = torch.load(tmp_path / "full" / TRAIN_STATE_FILE, weights_only=True)
    saved = load_file(str(tmp_path / "full" / "model.safetensors"))
    # inference loads the average, not the last iterate; the two differ after training
    assert all(torch.equal(saved[k], state["ema"][k]) for k in saved)
    assert any(not torch.allclose(state["ema"][k], state["model"][k]) for k in saved if k.endswith("weight"))
    # a crash and --resume continue the average too
    train(_cfg(datasets[1], tmp_path / "resumed", **kw), progress=False, stop_at=25)
    resumed = train(_cfg(datasets[1], tmp_path / "resumed", resume=True, **kw), progress=False)
    assert resumed.history == full.history
    again = load_file(str(tmp_path / "resumed" / "model.safetensors"))
    assert all(torch.equal(saved[k], again[k]) for k in saved)
    # a vanishing decay averages nothing: the saved weights are the last iterate
    tiny = kw | {"ema_decay": 1e-9, "steps": 10}
    train(_cfg(datasets[1], tmp_path / "tiny", **tiny), progress=False)
    st = torch.load(tmp_path / "tiny" / TRAIN_STATE_FILE, weights_only=True)
    assert all(torch.allclose(st["ema"][k], st["model"][k], atol=1e-6) for k in st["model"])
    with pytest.raises(TrainingConfigError, match=r"\[0, 1\)"):
        train(_cfg(datasets[1], tmp_path / "bad", **(kw | {"ema_decay": 1.0})), progress=False)
    assert not (tmp_path / "bad").exists()


def test_balanced_sampling_gives_each_instruction_kind_its_share():
    from steer.policies.steer_policy.training import balanced_sample_weights, instruction_kinds

    vocab = [
        "reorient the pink cup to be vertical",
        "reorient the red can to be vertical",
        "lift the pink cup",
    ]
    names = ["pink cup", "red can", "cup"]  # "cup" inside "pink cup" must not split it
    assert instruction_kinds(vocab, names) == ["reorient the {obj} to be vertical"] * 2 + ["lift the {obj}"]
    # 1 vertical sample for the cup, 1 for the can, 8 lifts: the two kinds are 2 and 8 samples
    instr = np.array([0, 1] + [2] * 8)
    assert np.allclose(balanced_sample_weights(instr, vocab, names, 0.0), 0.1)  # uniform over samples
    w = balanced_sample_weights(instr, vocab, names, 1.0)
    assert np.isclose(w[:2].sum(), 0.5) and np.isclose(w[2:].sum(), 0.5)  # uniform over kinds
    half = balanced_sample_weights(instr, vocab, names, 0.5)
    assert np.isclose(half[:2].sum() / half[2:].sum(), (2 / 8) ** 0.5)


def test_balanced_training_draws_other_batches_and_resumes(datasets, cache_dir, tmp_path):
    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.errors import TrainingConfigError
    from steer.policies.steer_policy.training import TRAIN_STATE_FILE, train

    kw = dict(steps=20, save_every=10, eval_every=10, batch_size=32, val_fraction=0.5)
    plain = train(_cfg(datasets[1], tmp_path / "plain", **kw), progress=False)
    full = train(_cfg(datasets[1], tmp_path / "full", balance=1.0, **kw), progress=False)
    assert full.history["train"] != plain.history["train"]
    assert (
        torch.load(tmp_path / "plain" / TRAIN_STATE_FILE, weights_only=True)["identity"].get("balance")
        is None
    )
    train(_cfg(datasets[1], tmp_path / "resumed", balance=1.0, **kw), progress=False, stop_at=15)
    resumed = train(_cfg(datasets[1], tmp_path / "resumed", balance=1.0, resume=True, **kw), progress=False)
    assert resumed.history["train"] == full.history["train"]
    a = load_file(str(tmp_path / "full" / "model.safetensors"))
    b = load_file(str(tmp_path / "resumed" / "model.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(TrainingConfigError, match="balance"):
        train(_cfg(datasets[1], tmp_path / "bad", balance=2.0, **kw), progress=False)
    assert not (tmp_path / "bad").exists()


def _train_interrupted_and_resumed(dataset: Path, tmp_path: Path, **kw) -> dict:
    """Train ``tmp_path/full`` straight through and ``tmp_path/resumed`` stopped at step 8 then resumed;
    assert both give the same loss history and weights; return the weights."""
    import torch
    from safetensors.torch import load_file

    from steer.policies.steer_policy.training import train

    full = train(_cfg(dataset, tmp_path / "full", **kw), progress=False)
    train(_cfg(dataset, tmp_path / "resumed", **kw), progress=False, stop_at=8)
    resumed = train(_cfg(dataset, tmp_path / "resumed", resume=True, **kw), progress=False)
    assert resumed.history["train"] == full.history["train"]
    a = load_file(str(tmp_path / "full" / "model.safetensors"))
    b = load_file(str(tmp_path / "resumed" / "model.safetensors"))
    assert all(torch.equal(a[k], b[k]) for k in a)
    return a


def test_bearing_and_mixture_training_records_them_and_resumes(datasets, cache_dir, tmp_path):
    import torch

    from sim_scenes.tabletop import ROBOT_BASE_XY
    from steer import load_policy
    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.features import object_feature_dim
    from steer.policies.steer_policy.training import TRAIN_STATE_FILE, train

    base = [float(v) for v in ROBOT_BASE_XY]
    small = SteerPolicyConfig(
        d_model=64,
        n_bins=31,
        midline_y=0.0,
        bearing_from=base,
        object_feature_dim=object_feature_dim(0.0, base),
        arm_modes=2,
    )
    kw = dict(steps=16, save_every=8, eval_every=8, batch_size=32, val_fraction=0.5, policy=small)
    _train_interrupted_and_resumed(datasets[1], tmp_path, **kw)
    loaded = load_policy(tmp_path / "full")
    assert loaded.config.bearing_from == base and loaded.config.arm_modes == 2
    assert loaded.model.mode_head is not None
    identity = torch.load(tmp_path / "full" / TRAIN_STATE_FILE, weights_only=True)["identity"]
    assert identity["policy"]["bearing_from"] == base and identity["policy"]["arm_modes"] == 2
    # runs without the feature keep their old identity (no bearing_from key), so they resume
    plain = train(_cfg(datasets[1], tmp_path / "plain", steps=2, val_fraction=0.5), progress=False)
    assert plain.history["train"]
    identity = torch.load(tmp_path / "plain" / TRAIN_STATE_FILE, weights_only=True)["identity"]
    assert not {"bearing_from", "arm_modes", "chunk", "chunk_decay"} & set(identity["policy"])


def test_chunked_training_records_the_chunk_and_resumes(datasets, cache_dir, tmp_path):
    import torch

    from steer import load_policy
    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.training import TRAIN_STATE_FILE, train

    small = SteerPolicyConfig(d_model=64, n_bins=31, chunk=4, chunk_decay=0.5)
    kw = dict(steps=16, save_every=8, eval_every=8, batch_size=32, val_fraction=0.5, policy=small)
    a = _train_interrupted_and_resumed(datasets[1], tmp_path, **kw)
    assert a["arm_head.weight"].shape[0] == 4 * 6 * 31
    loaded = load_policy(tmp_path / "full")
    assert (loaded.config.chunk, loaded.config.chunk_decay) == (4, 0.5)
    obs, task = _frame_obs(datasets[1], 5)
    assert loaded.act(obs, task).shape == (7,) and len(loaded._chunks) == 1
    identity = torch.load(tmp_path / "full" / TRAIN_STATE_FILE, weights_only=True)["identity"]
    assert identity["policy"]["chunk"] == 4 and "chunk_decay" not in identity["policy"]
    # the temporal ensemble's weighting is inference only: a run resumes under another chunk_decay
    other = SteerPolicyConfig(d_model=64, n_bins=31, chunk=4, chunk_decay=0.0)
    more = kw | {"steps": 20, "policy": other}
    assert train(_cfg(datasets[1], tmp_path / "full", resume=True, **more), progress=False).steps == 20


def test_cli_train_errors_and_help(datasets, tmp_path, capsys):
    from steer.cli import main

    src, _ = datasets
    assert main(["train", "--dataset", str(src), "--out", str(tmp_path / "x"), "--no-progress"]) == 1
    assert main(["train", "--dataset", str(tmp_path / "missing"), "--out", str(tmp_path / "y")]) == 1
    bad = ["train", "--dataset", str(src), "--out", str(tmp_path / "m"), "--arm-modes", "0"]
    capsys.readouterr()
    assert main(bad) == 2 and not (tmp_path / "m").exists()
    assert "--arm-modes must be >= 1" in capsys.readouterr().err  # the option's name, not the config field's
    for opts in (
        ["--chunk", "0"],
        ["--chunk", "4", "--arm-modes", "2"],
        ["--chunk", "4", "--chunk-decay", "-1"],
        ["--balance", "2"],
        ["--ema-decay", "1"],
        ["--init", str(tmp_path / "no_checkpoint")],
        ["--close-radius", "0.5"],
        ["--close-threshold", "1.5"],
    ):
        assert main(bad[:-2] + opts) == 2 and not (tmp_path / "m").exists()
    # several datasets: each is checked; the unusable second one is named, and nothing is written
    _, steer_ds = datasets
    out = tmp_path / "z"
    two = [str(steer_ds), str(tmp_path / "missing2")]
    argv = ["train", "--dataset", *two, "--out", str(out), "--no-progress"]
    capsys.readouterr()
    assert main(argv) == 1
    assert "missing2" in capsys.readouterr().err
    assert not out.exists()


def test_close_labels_extend_back_to_the_frames_at_the_closing_pose():
    """``--close-radius``: the open frames just before a close whose hand is within the radius (and 0.1 rad)
    of the closing pose become "close"; the walk back stops at the first frame outside, at a turned wrist,
    at the instruction run's start and at the episode's start; the arm labels never change."""
    from steer.policies.steer_policy.training import extend_close_labels
    from steer_common.rotations import axis_angle_to_matrix, matrix_to_quat

    level = [0.0, 0.0, 0.0, 1.0]  # xyzw identity
    turned = matrix_to_quat(axis_angle_to_matrix(np.array([0.0, 0.0, 0.3]))).tolist()
    # (episode, instruction, x of the hand, quaternion, gripper label)
    frames = [
        (0, 0, 0.050, level, -1),  # 4 cm out: stays open, and ends the walk back from frame 4
        (0, 0, 0.020, level, -1),  # 2 cm out: outside a 1.2 cm radius
        (0, 0, 0.010, level, -1),  # relabeled
        (0, 0, 0.004, level, -1),  # relabeled
        (0, 0, 0.000, level, 1),  # the demonstrated close
        (0, 0, 0.000, level, 1),
        (0, 1, 0.005, level, -1),  # next instruction run (a place): open again
        (1, 0, 0.003, turned, -1),  # episode 1: the wrist 0.3 rad off the closing pose: stays open
        (1, 0, 0.001, level, -1),  # relabeled
        (1, 0, 0.000, level, 1),
        (2, 0, 0.000, level, -1),  # episode 2 opens at the closing pose: nothing before it to relabel
        (2, 1, 0.000, level, 1),  # a close at the first frame of a run: the run before is not touched
    ]
    episode = np.array([f[0] for f in frames])
    instr = np.array([f[1] for f in frames])
    state = np.zeros((len(frames), 9))
    state[:, 0] = [f[2] for f in frames]
    state[:, 3:7] = [f[3] for f in frames]
    actions = np.zeros((len(frames), 7))
    actions[:, :6] = np.arange(len(frames) * 6).reshape(-1, 6)
    actions[:, 6] = [f[4] for f in frames]

    new, n = extend_close_labels(actions, state, episode, instr, radius=0.012)
    assert new[:, 6].tolist() == [-1, -1, 1, 1, 1, 1, -1, -1, 1, 1, -1, 1]
    assert n == 3
    np.testing.assert_array_equal(new[:, :6], actions[:, :6])
    assert actions[2, 6] == -1  # the input is not modified
    same, n0 = extend_close_labels(actions, state, episode, instr, radius=0.0)
    assert n0 == 0 and np.array_equal(same, actions)
    wide, _ = extend_close_labels(actions, state, episode, instr, radius=0.03)
    assert wide[:, 6].tolist()[:4] == [-1, 1, 1, 1]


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


def test_name_augmentation_table_paraphrases_only_the_object():
    from relabel.templates import EVAL_ADJECTIVE
    from steer.policies.steer_policy.training import name_augmentation_table

    vocab = ["grasp the pink cup from the side", "lift the red can", "knock pink cup over", "wait"]
    texts, table = name_augmentation_table(vocab, ["pink cup", "red can", "cup holder"])
    assert texts[: len(vocab)] == vocab and table.shape[0] == len(vocab)
    side = {texts[i] for i in table[0]}
    assert {
        "grasp the cup from the side",
        "grasp the pink mug from the side",
        "grasp the pink object from the side",
    } <= side
    assert "grasp the small pink cup from the side" in side
    assert not any(EVAL_ADJECTIVE in t for t in texts)  # the evaluation's adjective stays unseen
    assert {texts[i] for i in table[1]} >= {"lift the can", "lift the red tin"}
    assert set(table[3].tolist()) == {3}  # names no object: only itself
    assert all(table[i, 0] == i for i in range(len(vocab)))


def test_name_augmentation_paraphrases_the_object_acted_on_not_the_place_target():
    from steer.policies.steer_policy.training import name_augmentation_table

    texts, table = name_augmentation_table(["place the red can near the blue bowl"], ["red can", "blue bowl"])
    variants = {texts[i] for i in table[0]} - {texts[0]}
    assert "place the red tin near the blue bowl" in variants
    assert all(v.endswith("near the blue bowl") for v in variants)


def test_the_pointer_loss_aims_a_near_instruction_at_its_destination():
    # the place of "move X near Y" goes to Y: a pointer taught X there set the block down where it stood
    from steer.policies.steer_policy.training import aimed_at

    names = ["green block", "blue bowl", "red can"]
    assert aimed_at("place the green block near the blue bowl", names) == "blue bowl"
    assert aimed_at("move the green block near the blue bowl", names) == "green block"  # the coarse task
    assert aimed_at("grasp the green block from the top", names) == "green block"
    assert aimed_at("place the red can", names) == "red can"
    assert aimed_at("place the red can near the teal kettle", names) == "red can"  # unknown destination
    assert aimed_at("wait", names) is None


def test_name_swap_table_renames_the_object_acted_on_to_every_made_up_name():
    from relabel.templates import name_variants, swap_names
    from sim_scenes.tabletop import novel_objects
    from steer.policies.steer_policy.training import name_swap_table

    pool = swap_names()
    novel = {w for spec in novel_objects() for w in spec.name.split()[1:]}
    novel |= {v.split()[-1] for spec in novel_objects() for v in name_variants(spec.name, spec.kind).values()}
    assert len(pool) == len(set(pool)) and not {p.split()[-1] for p in pool} & (
        novel | {"cup", "can", "block"}
    )
    texts = ["place the red can near the blue bowl", "lift the pink mug", "wait", f"lift the {pool[0]}"]
    swapped, target, table = name_swap_table(texts, ["pink cup", "red can", "blue bowl"], pool)
    assert target.tolist() == [1, -1, -1, -1]  # a paraphrase, no object, or already made up: never renamed
    assert table.shape == (4, len(pool)) and len(swapped) == len(pool)
    assert [swapped[table[0, q]] for q in (0, 5)] == [
        f"place the {pool[0]} near the blue bowl",
        f"place the {pool[5]} near the blue bowl",
    ]


def test_name_swap_training_finds_an_object_by_a_name_never_trained_on(trained, datasets, tmp_path):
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
    cfg = _cfg(dst, out, init=trained[0], steps=100, name_swap=0.3, pointer_loss=1.0)
    cfg.policy.name_match = 10.0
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
        train(_cfg(dst, out, init=trained[0], steps=110, resume=True), progress=False)
    with pytest.raises(TrainingConfigError, match="name_swap is a probability"):
        train(_cfg(dst, tmp_path / "bad", name_swap=-0.1), progress=False)
    assert not (tmp_path / "bad").exists()
    assert np.isclose(swapped.sum(), 1.0)


def test_local_mean_decoding_stays_inside_the_winning_mode():
    from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.modeling_steer_policy import bins_to_actions, local_mean_actions

    cfg = SteerPolicyConfig(decode_window=3)
    p = np.zeros((6, cfg.n_bins))
    p[:, 10], p[:, 11] = 0.3, 0.1  # the winning mode, skewed towards bin 11
    p[:, 50] = 0.25  # a distant mode: averaging it in would give a motion never demonstrated
    a = local_mean_actions(p, cfg)
    lo, hi = bins_to_actions(np.full(6, 10), cfg), bins_to_actions(np.full(6, 11), cfg)
    assert np.all(a > lo) and np.all(a < hi)
    np.testing.assert_allclose(a, lo + 0.25 * (hi - lo))
    with pytest.raises(Exception, match="decode"):
        SteerPolicyConfig(decode="median")


def test_mean_decoding_is_the_expected_bin_centre():
    """The default decoder: a mode of "no motion" does not stall a dimension whose mass is mostly moving."""
    from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.modeling_steer_policy import bins_to_actions, mean_actions

    cfg = SteerPolicyConfig(n_bins=21, action_low=[-1.0] * 6, action_high=[1.0] * 6)
    assert cfg.decode == "mean"
    p = np.zeros((6, 21))
    p[:, 10] = 0.4  # zero motion: the single most likely bin
    p[:, 14:18] = 0.15  # but 60% of the mass moves forwards
    centres = bins_to_actions(np.repeat(np.arange(21)[:, None], 6, axis=1), cfg).T  # (6, 21)
    expected = (p * centres).sum(-1)
    np.testing.assert_allclose(mean_actions(p, cfg), expected)
    assert np.all(mean_actions(p, cfg) > 0.3) and np.all(bins_to_actions(p.argmax(-1), cfg) == 0)


def test_midline_side_feature_says_which_side_and_must_fit_the_config():
    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.errors import CheckpointError
    from steer.policies.steer_policy.features import object_feature_dim, object_features

    state = np.array([[0.0, 0.0, 1.0, 0, 0, 0, 1, 0.02, -0.02]] * 2)
    objs = np.zeros((2, 2, 7))
    objs[..., 6] = 1.0
    objs[:, 0, 1], objs[:, 1, 1] = 0.2, -0.2  # left and right of the midline
    objs[1, :, 1] -= 0.4  # everything moved right: the left object now stands on the right too
    feats = object_features(state, objs, midline_y=0.0)
    assert feats.shape == (2, 2, object_feature_dim(0.0)) == (2, 2, 18)
    assert feats[0, 0, -1] > 0.99 and feats[0, 1, -1] < -0.99 and feats[1, 0, -1] < -0.99
    np.testing.assert_allclose(feats[..., :17], object_features(state, objs))  # the other features unchanged
    with pytest.raises(CheckpointError, match="midline"):
        SteerPolicyConfig(midline_y=0.0)  # 17 object features do not fit a midline config
    assert SteerPolicyConfig(midline_y=0.0, object_feature_dim=18).midline_y == 0.0


def test_mixture_arm_head_scores_whole_actions_and_acts_with_the_likeliest_component():
    import torch
    import torch.nn.functional as F

    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.errors import CheckpointError
    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicyModel
    from steer.policies.steer_policy.training import arm_nll

    n = 9
    up, down = torch.full((1, 6), 7), torch.full((1, 6), 1)  # every dimension up, or every one down
    bins = torch.cat([up, down])
    sure = torch.full((2, 6, n), -50.0)
    sure[0].scatter_(-1, up.T, 50.0)
    sure[1].scatter_(-1, down.T, 50.0)
    # two components, each sure of one of the two motions, weighted 0.3 / 0.7
    arm_modes = torch.stack([sure[0], sure[1]])[None].expand(2, -1, -1, -1)
    mode = torch.log(torch.tensor([[0.3, 0.7]] * 2))
    loss = arm_nll({"arm_modes": arm_modes, "mode": mode, "arm": sure}, bins)
    np.testing.assert_allclose(loss.numpy(), [-np.log(0.3) / 6, -np.log(0.7) / 6], rtol=1e-5)
    # one component can only give each dimension half its mass on "up" and half on "down": log 2 per sample,
    # where the mixture of the two joint motions costs log 2 / 6 (it never mixes up and down dimensions)
    half = torch.full((2, 6, n), -50.0)
    half[..., 7] = half[..., 1] = 0.0
    np.testing.assert_allclose(arm_nll({"arm": half}, bins).numpy(), [np.log(2)] * 2, rtol=1e-5)
    even = torch.log(torch.tensor([[0.5, 0.5]] * 2))
    mixed = arm_nll({"arm_modes": arm_modes, "mode": even, "arm": sure}, bins)
    np.testing.assert_allclose(mixed.numpy(), [np.log(2) / 6] * 2, rtol=1e-5)
    # with one component the mixture formula is the per-dimension cross-entropy
    logits = torch.randn(2, 6, n)
    single = arm_nll({"arm_modes": logits[:, None], "mode": torch.zeros(2, 1), "arm": logits}, bins)
    expected = F.cross_entropy(logits.transpose(1, 2), bins, reduction="none").mean(1)
    np.testing.assert_allclose(single.numpy(), expected.numpy(), rtol=1e-5)

    torch.manual_seed(0)
    model = SteerPolicyModel(SteerPolicyConfig(d_model=32, n_bins=n, arm_modes=3)).eval()
    out = model(torch.randn(4, 10), torch.randn(4, 2, 17), torch.randn(2, 384), torch.randn(4, 384))
    assert out["arm_modes"].shape == (4, 3, 6, n) and out["mode"].shape == (4, 3)
    best = out["mode"].argmax(-1)
    assert torch.equal(out["arm"], out["arm_modes"][torch.arange(4), best])
    with pytest.raises(CheckpointError, match="arm_modes"):
        SteerPolicyConfig(arm_modes=0)


def test_chunk_targets_stay_inside_their_instruction_run():
    """Action chunking predicts a primitive's own next actions: never past its instruction run's end, never
    into the next episode; the loss averages over the steps that exist."""
    import torch
    import torch.nn.functional as F

    from steer.policies.steer_policy.training import TrainingData, chunk_frames, chunk_nll

    # episode 0: instruction 0 for frames 0-2, instruction 1 for 3-4; episode 1: instruction 1 for 5-6.
    # Frames 2 and 3 are also paired with the instruction before them (done samples, actions not trained).
    data = TrainingData(
        robot=np.zeros((7, 10)),
        objects=np.zeros((7, 1, 17)),
        actions=np.zeros((7, 7)),
        episode=np.array([0, 0, 0, 0, 0, 1, 1]),
        object_names=["cup"],
        vocabulary=["a", "b"],
        sample_frame=np.array([0, 1, 2, 3, 4, 3, 5, 6]),
        sample_instr=np.array([0, 0, 0, 1, 1, 0, 1, 1]),
        sample_done=np.zeros(8, dtype=np.float32),
        sample_act=np.array([True, True, True, True, True, False, True, True]),
    )
    fut = chunk_frames(data, 3)
    expected = [[0, 1, 2], [1, 2, -1], [2, -1, -1], [3, 4, -1], [4, -1, -1], [5, 6, -1], [6, -1, -1]]
    assert fut.tolist() == expected
    assert chunk_frames(data, 1).tolist() == [[i] for i in range(7)]

    n = 5
    logits = torch.randn(2, 3, 6, n)
    bins = torch.randint(0, n, (7, 6))
    future = torch.from_numpy(fut[[0, 2]])
    loss = chunk_nll(logits, bins, future)
    per_step = [F.cross_entropy(logits[0, j], bins[j]) for j in range(3)]
    np.testing.assert_allclose(float(loss[0]), float(sum(per_step) / 3), rtol=1e-5)
    # frame 2 ends its run: only its own action counts, whatever the other steps' logits say
    np.testing.assert_allclose(float(loss[1]), float(F.cross_entropy(logits[1, 0], bins[2])), rtol=1e-5)


def test_chunked_policy_acts_on_the_temporal_ensemble():
    """With ``chunk`` H the arm head gives H steps of bin logits (``arm`` is the first); acting averages what
    the last H predictions said about the current step, weighted by age, and a new primitive or instruction
    starts afresh."""
    import torch

    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.errors import CheckpointError
    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicy, SteerPolicyModel

    n = 5
    cfg = SteerPolicyConfig(d_model=32, n_bins=n, chunk=3, chunk_decay=np.log(2.0))
    model = SteerPolicyModel(cfg).eval()
    out = model(torch.randn(4, 10), torch.randn(4, 2, 17), torch.randn(2, 384), torch.randn(4, 384))
    assert out["arm_chunk"].shape == (4, 3, 6, n) and torch.equal(out["arm"], out["arm_chunk"][:, 0])

    def chunk(*bins: int) -> np.ndarray:  # a prediction sure of bin `bins[j]` for step j, every dimension
        p = np.zeros((3, 6, n))
        for j, b in enumerate(bins):
            p[j, :, b] = 1.0
        return p

    policy = SteerPolicy(model, embedder=None)
    first = policy._temporal_ensemble(chunk(0, 1, 2), "lift")
    np.testing.assert_allclose(first[0], np.eye(n)[0])  # nothing older: the newest prediction alone
    second = policy._temporal_ensemble(chunk(4, 4, 4), "lift")
    # the older prediction's step-1 entry (bin 1) at weight 1/2, the newest's step 0 (bin 4) at weight 1
    np.testing.assert_allclose(second[0], [0, 1 / 3, 0, 0, 2 / 3])
    third = policy._temporal_ensemble(chunk(3, 3, 3), "lift")
    np.testing.assert_allclose(third[0], [0.0, 0.0, 1 / 7, 4 / 7, 2 / 7])
    fourth = policy._temporal_ensemble(chunk(0, 0, 0), "lift")  # the first prediction has aged out
    np.testing.assert_allclose(fourth[0], [4 / 7, 0.0, 0.0, 2 / 7, 1 / 7])
    again = policy._temporal_ensemble(chunk(2, 2, 2), "place")  # another instruction: afresh
    np.testing.assert_allclose(again[0], np.eye(n)[2])
    policy._temporal_ensemble(chunk(1, 1, 1), "place")
    policy.reset()  # a new primitive: afresh
    np.testing.assert_allclose(policy._temporal_ensemble(chunk(3, 3, 3), "place")[0], np.eye(n)[3])
    for bad in ({"chunk": 0}, {"chunk": 2, "arm_modes": 2}, {"chunk_decay": -1.0}):
        with pytest.raises(CheckpointError, match="chunk"):
            SteerPolicyConfig(**bad)


def test_bearing_feature_is_the_direction_from_the_base_and_must_fit_the_config():
    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.errors import CheckpointError
    from steer.policies.steer_policy.features import object_feature_dim, object_features

    base = [-0.5, 0.0]
    state = np.array([[0.0, 0.0, 1.0, 0, 0, 0, 1, 0.02, -0.02]] * 2)
    objs = np.zeros((2, 2, 7))
    objs[..., 6] = 1.0
    objs[:, 0, :2] = [0.0, 0.5]  # 45 degrees to the left of the base
    objs[:, 1, :2] = [0.5, 0.0]  # straight ahead
    objs[1, 1, :2] = [1.5, 0.0]  # twice as far, same bearing: a direction, not a position
    feats = object_features(state, objs, midline_y=0.0, bearing_from=base)
    assert feats.shape == (2, 2, object_feature_dim(0.0, base)) == (2, 2, 20)
    np.testing.assert_allclose(feats[0, 0, -2:], [np.sqrt(0.5), np.sqrt(0.5)], atol=1e-6)
    np.testing.assert_allclose(feats[:, 1, -2:], [[1.0, 0.0], [1.0, 0.0]], atol=1e-6)
    np.testing.assert_allclose(feats[..., :18], object_features(state, objs, midline_y=0.0))
    with pytest.raises(CheckpointError, match="bearing"):
        SteerPolicyConfig(midline_y=0.0, bearing_from=base, object_feature_dim=18)
    with pytest.raises(CheckpointError, match="bearing_from is a world"):
        SteerPolicyConfig(bearing_from=[0.0], object_feature_dim=19)
    cfg = SteerPolicyConfig(midline_y=0.0, bearing_from=base, object_feature_dim=20)
    assert SteerPolicyConfig.from_dict(cfg.to_dict()) == cfg


def test_gripper_closes_on_a_weak_close_signal_and_holds_with_hysteresis():
    """An open gripper closes once p(close) passes ``close_threshold`` (the network says ~0.35 at the grasp
    point, where 0.5 never closed); a closed one opens only below ``open_threshold``; the state at a
    primitive's start comes from the fingers."""
    from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.modeling_steer_policy import SteerPolicy, SteerPolicyModel

    cfg = SteerPolicyConfig()
    assert cfg.close_threshold < 0.35 < 0.5 < cfg.open_threshold < 0.9
    policy = SteerPolicy(SteerPolicyModel(cfg), embedder=None)  # _gripper needs neither weights nor text
    open_fingers = np.array([[0, 0, 0, 0, 0, 0, 1, 0.0335, -0.0335]])
    holding = np.array([[0, 0, 0, 0, 0, 0, 1, 0.0309, -0.0308]])  # the pink cup held top-down
    policy.reset()
    hold = cfg.close_hold_steps
    reopen = cfg.open_hold_steps
    probs = [0.0, 0.01, 0.35] + [0.2] * (hold - 1) + [0.9, 0.49] + [0.9] * (reopen - 1) + [0.01, 0.2]
    seq = [policy._gripper(p, open_fingers) for p in probs]
    # closes at 0.35, holds through the uncertain closing steps, then follows p(close) against open_threshold
    # (0.49 opens; the threshold is above 0.5 so that a cup resting on the table is let go); an open is held
    # as long (a cup being set down must be let go), then it closes again at 0.2
    assert seq == [-1, -1] + [1] * hold + [1] + [-1] * reopen + [-1, 1], seq
    policy.reset()
    assert policy._gripper(0.3, holding) == -1  # lift after a grasp: fingers around the cup = closed ...
    policy.reset()
    assert policy._gripper(0.9, holding) == 1  # ... and kept closed while the network says so
    policy.reset()
    assert policy._gripper(0.04, open_fingers) == -1


def test_side_generalization_maps_named_sides_to_the_plain_form():
    from steer.policies.steer_policy.training import side_generalization

    vocab = [
        "grasp the pink cup from the left side",
        "lift the pink cup",
        "grasp the pink cup from the right side",
        "grasp the red can from the side",
        "grasp the red can from the left side",
    ]
    texts, plain = side_generalization(vocab)
    assert texts[: len(vocab)] == vocab
    assert texts[len(vocab) :] == ["grasp the pink cup from the side"]  # the red can's is already there
    assert [texts[i] for i in plain] == [
        "grasp the pink cup from the side",
        "lift the pink cup",
        "grasp the pink cup from the side",
        "grasp the red can from the side",
        "grasp the red can from the side",
    ]
    same, ident = side_generalization(["lift the pink cup", "grasp the red can from the top"])
    assert same == ["lift the pink cup", "grasp the red can from the top"] and ident.tolist() == [0, 1]


def test_training_on_named_sides_also_learns_the_plain_command(datasets, cache_dir, tmp_path):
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
    train(_cfg(named, out, steps=40, save_every=40, eval_every=40), progress=False)
    with safe_open(str(out / "embeddings.safetensors"), "np") as f:
        texts = json.loads(f.metadata()["texts"])
        emb = f.get_tensor("embeddings")
    plain = {t.replace(" left side", " side").replace(" right side", " side") for t in sided}
    assert sided <= set(texts) and plain <= set(texts)
    assert emb.shape[0] == len(texts)
    out0 = tmp_path / "ckpt0"
    train(_cfg(named, out0, steps=40, save_every=40, eval_every=40, side_augment=0.0), progress=False)
    with safe_open(str(out0 / "embeddings.safetensors"), "np") as f:
        texts0 = json.loads(f.metadata()["texts"])
    assert sided <= set(texts0) and not plain & set(texts0)


def test_side_code_separates_left_from_right_and_leaves_other_instructions_alone():
    """Two instructions with the same embedding (as MiniLM nearly gives "left" and "right") end
    ``2 * side_code`` apart, along a fixed direction; other texts and a code of 0 leave them as they were."""
    from steer.policies.steer_policy.embeddings import code_sides, side_direction

    texts = [
        "grasp the pink cup from the left side",
        "grasp the pink cup from the right side",
        "grasp the pink cup from the side",
        "lift the pink cup",
    ]
    emb = np.tile(np.linspace(-1, 1, 384, dtype=np.float32), (4, 1))
    coded = code_sides(texts, emb, 0.75)
    assert np.allclose(coded[0] - coded[1], 1.5 * side_direction(), atol=1e-6)
    assert np.array_equal(coded[2:], emb[2:]) and np.array_equal(code_sides(texts, emb, 0.0), emb)
    assert (
        np.array_equal(side_direction(), side_direction())
        and abs(np.linalg.norm(side_direction()) - 1) < 1e-6
    )
    assert coded is not emb and np.array_equal(emb[0], emb[1])  # the input is not modified


def test_side_code_reaches_the_policy_and_is_kept_by_a_warm_start(trained, datasets, cache_dir, tmp_path):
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
    small = SteerPolicyConfig(d_model=64, n_layers=2, n_heads=4, n_bins=31, side_code=1.0)
    train(_cfg(dst, coded, init=out, steps=2, save_every=2, eval_every=2, policy=small), progress=False)
    assert steer.load_policy(coded).config.side_code == 1.0
    kept = tmp_path / "kept"
    train(_cfg(dst, kept, init=coded, steps=2, save_every=2, eval_every=2), progress=False)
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


def test_close_threshold_is_saved_kept_by_a_warm_start_and_decides_the_close(trained, datasets, tmp_path):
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
        _cfg(dst, raised, init=out, steps=2, save_every=2, eval_every=2, close_threshold=0.6), progress=False
    )
    assert steer.load_policy(out).config.close_threshold == 0.05
    assert steer.load_policy(raised).config.close_threshold == 0.6
    kept = tmp_path / "kept"
    train(_cfg(dst, kept, init=raised, steps=2, save_every=2, eval_every=2), progress=False)
    policy = steer.load_policy(kept)
    assert policy.config.close_threshold == 0.6
    open_fingers = np.array([[0.0] * 7 + [0.04, -0.04]])
    policy.reset()
    assert [policy._gripper(p, open_fingers) for p in (0.3, 0.55, 0.65)] == [-1, -1, 1]
    bad = tmp_path / "bad"
    with pytest.raises(TrainingConfigError, match="close_threshold is a probability"):
        train(_cfg(dst, bad, init=out, steps=2, close_threshold=1.5), progress=False)
    assert not bad.exists()
