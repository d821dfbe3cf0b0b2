"""The STEER policy network and its inference wrapper (:mod:`steer.policies.steer_policy.modeling_steer_policy`)
and its config."""

from __future__ import annotations

import numpy as np
import pytest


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
        mean_actions,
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
    sure = np.eye(21)[bins[0]]  # every probability on the zero action's bin
    np.testing.assert_allclose(mean_actions(sure, cfg), 0.0, atol=1e-12)  # zero is a bin centre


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


def test_the_policy_recomputes_its_conditioning_when_the_instruction_changes(trained, datasets, obs_of):
    import steer

    out, _ = trained
    obs, _ = obs_of(datasets[1], 20)
    vocab = [t for t in steer.load_policy(out).embedder.vocabulary if t.startswith(("grasp", "lift"))]
    first, second = vocab[0], vocab[-1]
    policy = steer.load_policy(out)
    policy.predict(obs, first)
    after = policy.predict(dict(obs), second)  # the cached conditioning was the first instruction's
    fresh = steer.load_policy(out).predict(dict(obs), second)
    np.testing.assert_array_equal(after.arm_probs, fresh.arm_probs)
    assert after.done == fresh.done and after.gripper_close == fresh.gripper_close


def test_checkpoint_round_trip(trained, datasets, obs_of):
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
    obs, task = obs_of(datasets[1], 5)
    a1 = policy.act(obs, task)
    again = steer.load_policy(out)
    np.testing.assert_array_equal(a1, again.act(obs, task))
    assert a1.shape == (7,) and a1[6] in (-1.0, 1.0)
    # done() says whether the termination head's probability passes done_threshold
    p = policy.predict(obs, task).done
    assert 0.0 < p < 1.0
    policy.config.done_threshold = p - 1e-6
    assert policy.done(obs, task) is True
    policy.config.done_threshold = p + 1e-6
    assert policy.done(obs, task) is False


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


def test_instructions_change_the_action_distribution(trained, datasets, obs_of):
    import steer

    out, _ = trained
    policy = steer.load_policy(out)
    vocab = [t for t in policy.embedder.vocabulary if t.startswith(("grasp", "lift", "place", "reorient"))]
    grasp = next(t for t in vocab if t.startswith("grasp the red can"))
    obs, _ = obs_of(datasets[1], 20)  # early in the pick-red-can episode: reaching for the can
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


def test_mean_decoding_is_the_expected_bin_centre():
    """The default decoder: a mode of "no motion" does not stall a dimension whose mass is mostly moving."""
    from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.modeling_steer_policy import mean_actions

    cfg = SteerPolicyConfig(n_bins=21, action_low=[-1.0] * 6, action_high=[1.0] * 6)
    p = np.zeros((6, 21))
    p[:, 10] = 0.4  # zero motion: the single most likely bin
    p[:, 14:18] = 0.15  # but 60% of the mass moves forwards
    centres = np.tile(-1.0 + (np.arange(21) + 0.5) * 2.0 / 21, (6, 1))  # (6, 21)
    expected = (p * centres).sum(-1)
    np.testing.assert_allclose(mean_actions(p, cfg), expected)
    assert np.all(mean_actions(p, cfg) > 0.3) and np.allclose(centres[:, 10], 0.0)  # not the mode's 0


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


def test_the_shipped_checkpoints_load_and_retired_fields_are_dropped_only_at_their_value():
    """A config written before the decoding, bearing, mixture and chunking options went (every shipped one)
    loads with those fields dropped; one that used them is refused, naming the field."""
    import json

    import steer
    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.configuration_steer_policy import RETIRED_FIELDS
    from steer.policies.steer_policy.errors import CheckpointError

    for path in (steer.DEFAULT_POLICY, steer.DEFAULT_BASELINE):
        saved = json.loads((path / "config.json").read_text())
        assert {k: saved[k] for k in RETIRED_FIELDS} == RETIRED_FIELDS
        cfg = SteerPolicyConfig.from_dict(saved)
        assert cfg.to_dict() == {k: v for k, v in saved.items() if k not in RETIRED_FIELDS}
        assert steer.load_policy(path).config == cfg
    for key, value in (("decode", "argmax"), ("arm_modes", 2), ("chunk", 4), ("bearing_from", [0.0, 0.0])):
        with pytest.raises(CheckpointError, match=key):
            SteerPolicyConfig.from_dict(SteerPolicyConfig().to_dict() | {key: value})
