"""The SAC learner's parts on tiny hand-computed cases: the soft target update, the critic target (min over a
random critic subset, the entropy bonus, done masking), the actor and temperature losses, the update loop's
bookkeeping, the config's bounds and the tensors a checkpoint holds."""

from __future__ import annotations

import copy
from dataclasses import asdict

import numpy as np
import pytest
import torch

from steer.rl.buffer import Batch
from steer.rl.errors import CheckpointError, ConfigError
from steer.rl.networks import tanh_gaussian_sample
from steer.rl.sac import SAC, SACConfig

torch.set_num_threads(1)


def _cfg(**kw) -> SACConfig:
    return SACConfig(**{"hidden": (8, 8), "n_critics": 3, "n_min": 2, "batch_size": 4, **kw})


def _batch(n: int = 4, obs_dim: int = 2, act_dim: int = 1, seed: int = 0, terminal=None, rew=None) -> Batch:
    rng = np.random.default_rng(seed)
    f = np.float32
    return Batch(
        rng.standard_normal((n, obs_dim)).astype(f),
        rng.uniform(-1, 1, (n, act_dim)).astype(f),
        (rng.standard_normal(n) if rew is None else np.asarray(rew)).astype(f),
        rng.standard_normal((n, obs_dim)).astype(f),
        (np.zeros(n) if terminal is None else np.asarray(terminal)).astype(f),
    )


# ---------------------------------------------------------------------- config bounds
@pytest.mark.parametrize(
    "kw",
    [
        {"n_critics": 0, "n_min": 0},
        {"n_critics": 2, "n_min": 0},
        {"n_critics": 2, "n_min": 3},
        {"critic_dropout": -0.01},
        {"critic_dropout": 1.0},
        {"utd": 0},
        {"batch_size": 0},
        {"gamma": 0.0},
        {"gamma": 1.0},
        {"tau": 0.0},
        {"tau": 1.01},
    ],
)
def test_config_rejects_out_of_range(kw):
    with pytest.raises(ConfigError):
        _cfg(**kw)


def test_config_accepts_its_edges_and_casts_hidden():
    for kw in ({"n_critics": 1, "n_min": 1}, {"n_min": 3}, {"critic_dropout": 0.0}, {"critic_dropout": 0.99},
               {"utd": 1, "batch_size": 1}, {"tau": 1.0}, {"gamma": 0.999}):  # fmt: skip
        _cfg(**kw)
    assert _cfg(hidden=[16.0, 4]).hidden == (16, 4)
    with pytest.raises(ConfigError, match="need 1 <= n_min <= n_critics, got n_min=4, n_critics=3"):
        _cfg(n_min=4)
    with pytest.raises(ConfigError, match=r"critic_dropout must be in \[0, 1\), got 1.5"):
        _cfg(critic_dropout=1.5)
    with pytest.raises(ConfigError, match="utd and batch_size must be >= 1, got 0 and 4"):
        _cfg(utd=0)
    with pytest.raises(ConfigError, match="need 0 < gamma < 1 and 0 < tau <= 1, got 1.5, 0.005"):
        _cfg(gamma=1.5)


def test_defaults_follow_rlpd():
    c = SACConfig()
    assert (c.hidden, c.n_critics, c.n_min, c.critic_layer_norm, c.critic_dropout) == (
        (256, 256),
        10,
        2,
        True,
        0.0,
    )
    assert (c.actor_lr, c.critic_lr, c.temp_lr, c.gamma, c.tau) == (3e-4, 3e-4, 3e-4, 0.99, 0.005)
    assert (c.batch_size, c.utd, c.init_temperature, c.target_entropy, c.backup_entropy) == (
        256,
        1,
        1.0,
        None,
        True,
    )


# ---------------------------------------------------------------------- construction and acting
def test_agent_starts_with_target_equal_to_critic_and_its_temperature():
    a = SAC(3, 4, _cfg(init_temperature=0.5, critic_dropout=0.1, critic_layer_norm=False), seed=1)
    assert a.target_entropy == -2.0 and a.temperature == pytest.approx(0.5) and a.updates == 0
    assert a.critic.n_members == 3 and a.critic.in_dim == 7 and a.actor.n_members == 1 and a.actor.in_dim == 3
    assert not a.critic.layer_norm and a.critic.dropout == 0.1 and a.critic_target.dropout == 0.1
    for p, tp in zip(a.critic.parameters(), a.critic_target.parameters(), strict=True):
        assert torch.equal(p, tp) and not tp.requires_grad
    assert SAC(3, 4, _cfg(target_entropy=0.0)).target_entropy == 0.0
    assert SAC(3, 4, _cfg(target_entropy=-1.5)).target_entropy == -1.5
    groups = [(o.param_groups[0]["lr"]) for o in (a.actor_opt, a.critic_opt, a.temp_opt)]
    assert groups == [3e-4, 3e-4, 3e-4]
    b = SAC(3, 4, _cfg(actor_lr=1e-3, critic_lr=2e-3, temp_lr=3e-3))
    assert [o.param_groups[0]["lr"] for o in (b.actor_opt, b.critic_opt, b.temp_opt)] == [1e-3, 2e-3, 3e-3]
    assert b.temp_opt.param_groups[0]["params"][0] is b.log_alpha


def test_the_seed_sets_the_weights_and_the_generator():
    a, b, c = SAC(2, 1, _cfg(), seed=4), SAC(2, 1, _cfg(), seed=4), SAC(2, 1, _cfg(), seed=5)
    assert torch.equal(a.actor.weights[0], b.actor.weights[0])
    assert not torch.equal(a.actor.weights[0], c.actor.weights[0])
    o = np.zeros((3, 2), np.float32)
    np.testing.assert_array_equal(a.act(o), b.act(o))
    assert not np.array_equal(a.act(o), c.act(o))


def test_act_shapes_and_the_deterministic_action():
    a = SAC(2, 3, _cfg(), seed=0)
    obs = np.array([0.5, -0.2], np.float32)
    one, batch = a.act(obs), a.act(np.stack([obs] * 5))
    assert one.shape == (3,) and batch.shape == (5, 3) and one.dtype == np.float32
    mean = a.actor(torch.as_tensor(obs)[None])[0][0, :3]
    np.testing.assert_allclose(a.act(obs, deterministic=True), torch.tanh(mean).detach().numpy(), atol=1e-6)
    assert not np.allclose(batch[0], batch[1])  # stochastic by default
    act, lp = a.policy(torch.as_tensor(np.stack([obs] * 2)), deterministic=True)
    assert act.shape == (2, 3) and lp.shape == (2,) and torch.equal(act[0], act[1])


def test_q_reads_the_critic_or_its_target():
    a = SAC(2, 1, _cfg(), seed=0)
    with torch.no_grad():
        for tp in a.critic_target.parameters():
            tp.zero_()
    obs, act = torch.randn(5, 2), torch.rand(5, 1)
    q = a.q(obs, act)
    assert q.shape == (3, 5) and torch.equal(q, a.critic(torch.cat([obs, act], -1))[..., 0])
    assert torch.equal(a.q(obs, act, target=True), torch.zeros(3, 5))


def test_values_average_the_ensemble_over_sampled_actions_with_grad_into_the_critic_only():
    a = SAC(2, 1, _cfg(), seed=0)
    obs = torch.randn(4, 2)
    gen = copy.deepcopy(a.gen)
    v = a.values(obs, n_actions=3)
    rep = obs.repeat_interleave(3, 0)
    acts, _ = tanh_gaussian_sample(a.actor(rep)[0], False, gen)
    manual = a.q(rep, acts).mean(0).reshape(4, 3).mean(1)
    assert v.shape == (4,)
    torch.testing.assert_close(v, manual.detach())
    v.sum().backward()
    assert all(p.grad is None for p in a.actor.parameters())
    assert all(p.grad is not None for p in a.critic.parameters())
    assert a.values(obs).shape == (4,)  # 5 actions by default


# ---------------------------------------------------------------------- the critic target
class _FakeNets:
    """Stands in for the agent's policy and critics with fixed outputs, so the target can be hand-computed."""

    def __init__(self, target_q: list[list[float]], q: list[list[float]], next_lp: list[float]) -> None:
        self.target_q, self.q_now = torch.tensor(target_q), torch.tensor(q, requires_grad=True)
        self.next_lp = torch.tensor(next_lp)

    def install(self, agent: SAC) -> SAC:
        agent.policy = lambda obs, deterministic=False: (torch.zeros(obs.shape[0], 1), self.next_lp)
        agent.q = lambda obs, act, target=False: self.target_q if target else self.q_now
        return agent


def test_bellman_target_with_entropy_bonus_and_done_masking():
    # 2 critics, min over both: min target Q per sample = [1, -2]
    nets = _FakeNets(target_q=[[1.0, 3.0], [2.0, -2.0]], q=[[0.5, 0.0], [1.5, 1.0]], next_lp=[0.4, -1.0])
    agent = nets.install(SAC(2, 1, _cfg(n_critics=2, n_min=2, gamma=0.9, init_temperature=0.5)))
    batch = _batch(2, rew=[1.0, 2.0], terminal=[0.0, 1.0])
    loss, q_mean = agent.bellman_loss(batch)
    # y0 = 1 + 0.9 * (1 - 0.5 * 0.4) = 1.72; y1 = 2 (done: no bootstrap)
    y = torch.tensor([1.72, 2.0])
    expected = ((nets.q_now.detach() - y) ** 2).mean()
    assert float(loss.detach()) == pytest.approx(float(expected), rel=1e-6)
    assert q_mean == pytest.approx(0.75)
    loss.backward()  # the loss reaches the online critic's Q
    torch.testing.assert_close(nets.q_now.grad, (nets.q_now.detach() - y) / 2)


def test_bellman_target_without_the_entropy_backup():
    nets = _FakeNets(target_q=[[1.0, 3.0], [2.0, -2.0]], q=[[0.0, 0.0], [0.0, 0.0]], next_lp=[0.4, -1.0])
    agent = nets.install(SAC(2, 1, _cfg(n_critics=2, n_min=2, gamma=0.5, backup_entropy=False)))
    loss, _ = agent.bellman_loss(_batch(2, rew=[1.0, 0.0], terminal=[0.0, 0.0]))
    y = torch.tensor([1.5, -1.0])  # r + 0.5 * min Q
    assert float(loss.detach()) == pytest.approx(float((y**2).mean()), rel=1e-6)


def test_the_target_takes_the_min_over_a_random_subset_of_n_min_critics():
    """3 critics valued 1, 2, 3: the min over a random pair is 1 with probability 2/3, else 2 (never 3)."""
    nets = _FakeNets(target_q=[[1.0], [2.0], [3.0]], q=[[0.0]] * 3, next_lp=[0.0])
    agent = nets.install(SAC(2, 1, _cfg(n_critics=3, n_min=2, gamma=0.5, backup_entropy=False)))
    batch = _batch(1, rew=[0.0], terminal=[0.0])
    ys = [
        round(2 * float(agent.bellman_loss(batch)[0].detach()) ** 0.5, 6) for _ in range(600)
    ]  # y = 0.5 min Q
    freq = {v: ys.count(v) / len(ys) for v in set(ys)}
    assert set(freq) == {1.0, 2.0}
    assert freq[1.0] == pytest.approx(2 / 3, abs=0.06), freq
    single = nets.install(SAC(2, 1, _cfg(n_critics=3, n_min=1, gamma=0.5, backup_entropy=False)))
    ys = [round(2 * float(single.bellman_loss(batch)[0].detach()) ** 0.5, 6) for _ in range(600)]
    for v in (1.0, 2.0, 3.0):
        assert ys.count(v) / len(ys) == pytest.approx(1 / 3, abs=0.06)


def test_bellman_loss_on_the_real_networks_matches_a_hand_computation():
    agent = SAC(2, 1, _cfg(gamma=0.8, init_temperature=0.3), seed=2)
    with torch.no_grad():
        b = agent.critic_target.biases[-1]
        b.add_(torch.tensor([0.5, -0.5, 1.0]).reshape(3, *[1] * (b.dim() - 1)))  # critics that disagree
    batch = _batch(4, seed=3, terminal=[0, 1, 0, 0])
    twin = copy.deepcopy(agent)
    loss, q_mean = agent.bellman_loss(batch)
    t = {k: torch.as_tensor(v) for k, v in vars(batch).items()}
    na, nlp = tanh_gaussian_sample(twin.actor(t["next_obs"])[0], False, twin.gen)
    sub = torch.randperm(3, generator=twin.gen)[:2]
    tq = twin.critic_target(torch.cat([t["next_obs"], na], -1))[..., 0][sub].min(0).values - 0.3 * nlp
    y = t["rew"] + 0.8 * (1 - t["terminal"]) * tq
    q = twin.critic(torch.cat([t["obs"], t["act"]], -1))[..., 0]
    assert float(loss.detach()) == pytest.approx(float(((q - y) ** 2).mean().detach()), rel=1e-5)
    assert q_mean == pytest.approx(float(q.mean()), rel=1e-5)


# ---------------------------------------------------------------------- soft target update
def test_soft_update_moves_the_target_tau_of_the_way():
    agent = SAC(2, 1, _cfg(tau=0.25), seed=0)
    with torch.no_grad():
        for p, tp in zip(agent.critic.parameters(), agent.critic_target.parameters(), strict=True):
            p.fill_(2.0)
            tp.fill_(-2.0)
    agent._soft_update()
    assert all(torch.allclose(tp, torch.full_like(tp, -1.0)) for tp in agent.critic_target.parameters())
    assert all(torch.equal(p, torch.full_like(p, 2.0)) for p in agent.critic.parameters())


def test_every_critic_step_soft_updates_the_target():
    """With the critics frozen (lr 0), ``utd`` steps move the target ``1 - (1 - tau)^utd`` of the way."""
    agent = SAC(2, 1, _cfg(tau=0.1, critic_lr=0.0, actor_lr=0.0, temp_lr=0.0), seed=0)
    critic = [p.detach().clone() for p in agent.critic.parameters()]
    with torch.no_grad():
        for tp in agent.critic_target.parameters():
            tp.zero_()
    info = agent.update([_batch(seed=s) for s in range(3)], update_actor=False)
    assert agent.updates == 3 and info.actor_loss == 0.0
    for p, tp in zip(critic, agent.critic_target.parameters(), strict=True):
        torch.testing.assert_close(tp, p * (1 - 0.9**3), rtol=1e-5, atol=1e-7)


# ---------------------------------------------------------------------- the update loop
def test_update_scales_the_bellman_term_adds_the_extra_loss_and_averages_the_logs():
    agent = SAC(2, 1, _cfg(), seed=0)
    batches = [_batch(seed=s) for s in range(3)]
    twin = copy.deepcopy(agent)
    calls = []

    def extra(a: SAC, k: int):
        calls.append((a, k))
        return 0.5 + 0.0 * a.critic.biases[-1].sum(), {"ce": float(k), "one": 1.0}

    info = agent.update(batches, critic_extra_loss=extra, critic_weight=0.25, update_actor=False)
    assert [k for _, k in calls] == [0, 1, 2] and all(a is agent for a, _ in calls)
    assert info.extra == pytest.approx({"ce": 1.0, "one": 1.0}) and info.extra_loss == pytest.approx(0.5)
    assert agent.updates == 3
    # the same steps by hand on the twin: each critic step's Bellman loss, weighted 0.25
    losses, qs = [], []
    for b in batches:
        loss, qm = twin.bellman_loss(b)
        losses.append(float(loss.detach()))
        qs.append(qm)
        twin.critic_opt.zero_grad(set_to_none=True)
        (0.25 * loss).backward()
        last_grads = [p.grad.clone() for p in twin.critic.parameters()]
        twin.critic_opt.step()
        twin._soft_update()
    assert info.critic_loss == pytest.approx(np.mean(losses), rel=1e-5)
    assert info.q_mean == pytest.approx(np.mean(qs), rel=1e-5)
    for p, g in zip(agent.critic.parameters(), last_grads, strict=True):
        torch.testing.assert_close(p.grad, g, rtol=1e-5, atol=1e-7)
    for p, tp in zip(agent.critic_target.parameters(), twin.critic_target.parameters(), strict=True):
        torch.testing.assert_close(p, tp)
    for p, tp in zip(agent.actor.parameters(), twin.actor.parameters(), strict=True):
        assert torch.equal(p, tp)  # update_actor=False leaves the actor alone


def test_update_without_extra_loss_and_with_the_actor_step():
    agent = SAC(2, 1, _cfg(init_temperature=0.7), seed=0)
    actor = [p.detach().clone() for p in agent.actor.parameters()]
    info = agent.update([_batch()])
    assert info.extra == {} and info.extra_loss == 0.0 and agent.updates == 1
    assert info.temperature == pytest.approx(agent.temperature) and info.temperature != pytest.approx(0.7)
    assert any(not torch.equal(p, q) for p, q in zip(actor, agent.actor.parameters(), strict=True))
    assert info.actor_loss != 0.0 and info.entropy != 0.0


# ---------------------------------------------------------------------- actor and temperature losses
def test_actor_loss_is_alpha_log_pi_minus_the_ensemble_mean_q():
    agent = SAC(2, 1, _cfg(init_temperature=0.4, target_entropy=-0.3), seed=1)
    batch = _batch(6, seed=2)
    twin = copy.deepcopy(agent)
    info = type("I", (), {})()
    agent._update_actor(batch, info)
    obs = torch.as_tensor(batch.obs)
    a, lp = tanh_gaussian_sample(twin.actor(obs)[0], False, twin.gen)
    q = twin.q(obs, a).mean(0)
    expected = (0.4 * lp - q).mean()
    assert info.actor_loss == pytest.approx(float(expected), rel=1e-5)
    assert info.entropy == pytest.approx(float(-lp.mean()), rel=1e-5)
    # the actor's gradient is that of this loss; the critics get none and stay trainable
    expected.backward()
    for p, tp in zip(agent.actor.parameters(), twin.actor.parameters(), strict=True):
        torch.testing.assert_close(p.grad, tp.grad, rtol=1e-5, atol=1e-7)
    assert all(p.grad is None and p.requires_grad for p in agent.critic.parameters())
    # temperature loss alpha * (-log pi - target): its gradient in log_alpha is alpha * (entropy - target)
    assert float(agent.log_alpha.grad) == pytest.approx(0.4 * (float(-lp.mean()) + 0.3), rel=1e-5)


@pytest.mark.parametrize("target,direction", [(-10.0, -1.0), (10.0, 1.0)])
def test_the_temperature_falls_when_entropy_is_above_target_and_rises_below(target, direction):
    agent = SAC(2, 1, _cfg(temp_lr=0.1, target_entropy=target), seed=0)
    before = float(agent.log_alpha)
    agent.update([_batch()])
    assert float(agent.log_alpha) - before == pytest.approx(0.1 * direction, rel=1e-3)  # Adam's first step


# ---------------------------------------------------------------------- persistence
def _trained(seed: int = 0) -> SAC:
    agent = SAC(2, 1, _cfg(), seed=seed)
    agent.update([_batch(seed=1), _batch(seed=2)])
    return agent


def test_state_tensors_hold_what_is_asked():
    agent = _trained()
    full = agent.state_tensors(prefix="p/")
    assert all(k.startswith("p/") for k in full)
    assert {"p/log_alpha", "p/gen"} <= set(full) and any(k.startswith("p/critic_target.") for k in full)
    for opt in ("actor_opt", "critic_opt", "temp_opt"):
        assert f"p/{opt}.0.step" in full and f"p/{opt}.0.exp_avg" in full
        assert full[f"p/{opt}.0.step"].shape == (1,)
    assert full["p/log_alpha"].shape == (1,) and float(full["p/log_alpha"][0]) == float(agent.log_alpha)
    lean = agent.state_tensors(optimizers=False, target=False)
    assert not any(
        k.startswith(("critic_target.", "actor_opt", "critic_opt", "temp_opt", "gen")) for k in lean
    )
    assert any(k.startswith("actor.") for k in lean) and any(k.startswith("critic.") for k in lean)
    assert agent.meta() == {"obs_dim": 2, "act_dim": 1, "config": asdict(agent.config), "updates": 2}


def test_load_tensors_restores_everything_and_a_missing_target_starts_at_the_critic():
    agent = _trained()
    with torch.no_grad():
        agent.critic_target.biases[0].add_(1.0)  # the target differs from the critic
    arrays = {k: v.numpy() for k, v in agent.state_tensors(prefix="x.").items()}
    arrays["other"] = np.zeros(3)  # keys without the prefix are ignored
    back = SAC(2, 1, _cfg(), seed=9)
    back.load_tensors(arrays, prefix="x.")
    for name in ("actor", "critic", "critic_target"):
        for p, q in zip(getattr(agent, name).parameters(), getattr(back, name).parameters(), strict=True):
            assert torch.equal(p, q), name
    assert float(back.log_alpha) == float(agent.log_alpha)
    assert torch.equal(back.gen.get_state(), agent.gen.get_state())
    for o1, o2 in ((agent.actor_opt, back.actor_opt), (agent.critic_opt, back.critic_opt), (agent.temp_opt, back.temp_opt)):  # fmt: skip
        s1, s2 = o1.state_dict()["state"], o2.state_dict()["state"]
        assert s1.keys() == s2.keys()
        for pid in s1:
            for k in s1[pid]:
                assert torch.equal(torch.as_tensor(s1[pid][k]).float(), torch.as_tensor(s2[pid][k]).float())
    lean = SAC(2, 1, _cfg(), seed=9)
    lean.load_tensors(agent.state_tensors(optimizers=False, target=False))
    for p, q in zip(lean.critic.parameters(), lean.critic_target.parameters(), strict=True):
        assert torch.equal(p, q)
    assert lean.actor_opt.state_dict()["state"] == {}


def test_load_tensors_rejects_a_different_agent():
    small = _trained().state_tensors()
    with pytest.raises(CheckpointError, match="agent tensors do not fit this agent"):
        SAC(3, 1, _cfg()).load_tensors(small)  # wrong shape
    del small["log_alpha"]
    with pytest.raises(CheckpointError, match="do not fit"):
        SAC(2, 1, _cfg()).load_tensors(small)


def test_save_and_load_keep_dims_config_counters_and_extra_meta(tmp_path):
    import json

    agent = _trained()
    path = agent.save(tmp_path, "a", optimizers=False, extra_meta={"note": "x"})
    assert path == tmp_path / "a.safetensors"
    meta = json.loads((tmp_path / "a.json").read_text())
    assert meta["note"] == "x" and meta["updates"] == 2 and meta["obs_dim"] == 2
    back = SAC.load(tmp_path, "a")
    assert back.updates == 2 and back.config == agent.config and (back.obs_dim, back.act_dim) == (2, 1)
    obs = np.zeros((2, 2), np.float32)
    np.testing.assert_array_equal(back.act(obs, True), agent.act(obs, True))
    agent.save(tmp_path)  # default name "agent"
    assert SAC.load(tmp_path).updates == 2
    (tmp_path / "a.json").write_text(json.dumps({"obs_dim": 2}))
    with pytest.raises(CheckpointError, match="is not an agent checkpoint"):
        SAC.load(tmp_path, "a")
