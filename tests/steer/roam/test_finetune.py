"""ROAM's critic fine-tuning by its parts: the labelled states, the cross-entropy term on hand-set values, what
each fine-tuning step asks of the learner, the ID/OOD summary on designed values, and the fine-tuned cache."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from steer.rl.buffer import Batch, ReplayBuffer
from steer.rl.sac import SAC, SACConfig
from steer.roam import finetune
from steer.roam.behaviors import Behavior, BehaviorSet
from steer.roam.finetune import (
    FinetuneConfig,
    cross_entropy_term,
    finetune_critics,
    finetuned_dir,
    id_ood_values,
    labelled_states,
    roam_agents,
    save_finetuned,
)

torch.set_num_threads(1)


def _buffer(value: float, n: int = 32, obs_dim: int = 2) -> ReplayBuffer:
    """``n`` transitions whose states are all ``value`` (so a state names its buffer)."""
    buf = ReplayBuffer(obs_dim, 1, n)
    obs = np.full((n, obs_dim), value, np.float32)
    z = np.zeros(n, np.float32)
    buf.add_batch(Batch(obs, np.zeros((n, 1), np.float32), z, obs, z))
    return buf


def _agents(n: int = 2, critic_lr: float = 3e-4) -> list[SAC]:
    cfg = SACConfig(hidden=(8, 8), n_critics=2, n_min=2, batch_size=8, critic_lr=critic_lr)
    return [SAC(2, 1, cfg, seed=s) for s in range(n)]


def test_defaults_are_the_papers():
    assert asdict(FinetuneConfig()) == {
        "beta": 0.5,
        "steps": 300,
        "batch_size": 128,
        "ce_states_per_behavior": 16,
        "n_actions": 5,
        "seed": 0,
    }


def test_labelled_states_take_per_buffer_states_from_each_buffer_with_its_index():
    buffers = [_buffer(0.0), _buffer(1.0), _buffer(2.0)]
    states, labels = labelled_states(buffers, 5, np.random.default_rng(0))
    assert (
        states.shape == (15, 2)
        and states.dtype == torch.float32
        and labels.tolist() == [0] * 5 + [1] * 5 + [2] * 5
    )
    assert torch.equal(states[:, 0], labels.float())  # each state came from the buffer its label names


def test_cross_entropy_term_replaces_row_i_with_the_agents_values_and_scales_by_beta():
    states = torch.zeros(3, 2)
    labels = torch.tensor([0, 1, 2])
    others = torch.tensor([[1.0, 0.0, 2.0], [9.0, 9.0, 9.0], [0.0, 1.0, -1.0]])  # row 1 must be replaced
    vi = torch.tensor([0.5, 3.0, 0.0], requires_grad=True)
    seen = []

    class Agent:
        def values(self, s, n_actions):
            seen.append((s, n_actions))
            return vi

    term = cross_entropy_term(1, states, labels, others, beta=0.3, n_actions=7)
    loss, logged = term(Agent(), 0)
    logits = torch.stack([others[0], vi.detach(), others[2]]).T  # (S, n)
    ce = F.cross_entropy(logits, labels)
    assert seen[0][0] is states and seen[0][1] == 7
    assert float(loss.detach()) == pytest.approx(0.3 * float(ce), rel=1e-6) and logged == {
        "ce": pytest.approx(float(ce))
    }
    loss.backward()
    p = torch.softmax(logits, 1)
    # d(0.3 * CE)/d vi_s = 0.3 * (p[s, 1] - [label_s == 1]) / S
    torch.testing.assert_close(vi.grad, 0.3 * (p[:, 1] - torch.tensor([0.0, 1.0, 0.0])) / 3)
    first = cross_entropy_term(0, states, labels, others, 1.0, 5)(Agent(), 0)[1]["ce"]
    logits0 = torch.stack([vi.detach(), others[1], others[2]]).T
    assert first == pytest.approx(float(F.cross_entropy(logits0, labels)))


def test_finetune_steps_each_agents_critics_only_on_its_own_buffer(monkeypatch):
    agents = _agents(2)
    buffers = [_buffer(-1.0), _buffer(1.0)]
    calls, refreshed, logs = [], [], []
    real_update = SAC.update

    def update(self, batches, critic_extra_loss=None, critic_weight=1.0, update_actor=True):
        calls.append((self, batches, critic_extra_loss, critic_weight, update_actor))
        info = real_update(self, batches, critic_extra_loss, critic_weight, update_actor)
        info.extra["ce"] = 1.0 + len(calls) % 2  # 2.0 for the first agent, 1.0 for the second
        return info

    monkeypatch.setattr(SAC, "update", update)
    real_refresh = finetune.BehaviorStack.refresh
    monkeypatch.setattr(
        finetune.BehaviorStack, "refresh", lambda st, i: refreshed.append(i) or real_refresh(st, i)
    )
    cfg = FinetuneConfig(beta=0.25, steps=10, batch_size=8, ce_states_per_behavior=4, n_actions=3)
    out = finetune_critics(agents, buffers, cfg, log=logs.append)
    assert len(out) == 2 and all(o is not a for o, a in zip(out, agents, strict=True))
    assert [a.updates for a in agents] == [0, 0] and [a.updates for a in out] == [10, 10]  # copies trained
    assert len(calls) == 20 and [c[0] for c in calls[:2]] == out
    for k, (_, batches, extra, weight, update_actor) in enumerate(calls):
        i = k % 2
        assert len(batches) == 1 and len(batches[0]) == 8 and weight == 0.75 and update_actor is False
        np.testing.assert_array_equal(batches[0].obs, np.full((8, 2), -1.0 if i == 0 else 1.0))
        assert extra is not None
    assert refreshed == [0, 1] * 10
    for a, b in zip(agents, out, strict=True):  # the actors are not changed
        for p, q in zip(a.actor.parameters(), b.actor.parameters(), strict=True):
            assert torch.equal(p, q)
    assert logs == [f"critic fine-tuning step {s}/10: cross-entropy 1.500" for s in (2, 4, 6, 8, 10)]


def test_beta_zero_is_plain_bellman_and_short_runs_log_every_step(monkeypatch):
    extras = []
    real_update = SAC.update

    def update(self, batches, critic_extra_loss=None, critic_weight=1.0, update_actor=True):
        extras.append((critic_extra_loss, critic_weight))
        return real_update(self, batches, critic_extra_loss, critic_weight, update_actor)

    monkeypatch.setattr(SAC, "update", update)
    logs = []
    finetune_critics(
        _agents(2),
        [_buffer(-1.0), _buffer(1.0)],
        FinetuneConfig(beta=0.0, steps=3, batch_size=8),
        logs.append,
    )
    assert extras == [(None, 1.0)] * 6
    assert logs == [f"critic fine-tuning step {s}/3: cross-entropy 0.000" for s in (1, 2, 3)]
    finetune_critics(
        _agents(2), [_buffer(-1.0), _buffer(1.0)], FinetuneConfig(steps=1, batch_size=8)
    )  # no log


def test_the_cross_entropy_term_separates_the_buffers():
    """A few steps with beta = 1 (no Bellman term) raise each behavior's value on its own buffer's states."""
    agents = _agents(2, critic_lr=3e-3)
    buffers = [_buffer(-1.0), _buffer(1.0)]
    before = id_ood_values(agents, buffers, per_buffer=16)
    after = id_ood_values(
        finetune_critics(agents, buffers, FinetuneConfig(beta=1.0, steps=30, batch_size=8)),
        buffers,
        per_buffer=16,
    )
    assert after["id"] - after["ood"] > before["id"] - before["ood"] + 0.2, (before, after)
    assert after["argmax_accuracy"] > 0.9 and after["softmax_own"] > before["softmax_own"] + 0.1


class _DesignedStack:
    """Stands in for the value stack: ``V_0(s) = 2 s + 1`` and ``V_1(s) = -0.5 s`` on the first coordinate."""

    made: list[tuple[int, int]] = []

    def __init__(self, agents, n_actions=5, seed=0):
        _DesignedStack.made.append((len(agents), seed))
        self.n = len(agents)

    def values(self, states):
        s = torch.as_tensor(states)[:, 0].double()
        return torch.stack([2 * s + 1, -0.5 * s, s * 0 - 5][: self.n])


def test_id_ood_values_on_designed_values(monkeypatch):
    monkeypatch.setattr(finetune, "BehaviorStack", _DesignedStack)
    buffers = [_buffer(1.0), _buffer(-1.0)]
    out = id_ood_values(_agents(2), buffers, per_buffer=8, seed=4)
    assert _DesignedStack.made[-1] == (2, 4)
    # D_0's states (s = 1): V = [3, -0.5]; D_1's (s = -1): V = [-1, 0.5]
    assert out["id"] == pytest.approx((3 + 0.5) / 2) and out["ood"] == pytest.approx((-1 - 0.5) / 2)
    assert out["argmax_accuracy"] == 1.0
    own = (1 / (1 + np.exp(-3.5)) + 1 / (1 + np.exp(-1.5))) / 2
    assert out["softmax_own"] == pytest.approx(own)
    hot = id_ood_values(_agents(2), buffers, per_buffer=8, temperature=2.0)["softmax_own"]
    assert hot == pytest.approx((1 / (1 + np.exp(-1.75)) + 1 / (1 + np.exp(-0.75))) / 2)
    swapped = id_ood_values(_agents(2), buffers[::-1], per_buffer=8)
    assert swapped["argmax_accuracy"] == 0.0 and swapped["id"] == pytest.approx(-0.75)
    three = id_ood_values(_agents(3), [*buffers, _buffer(0.0)], per_buffer=4)
    # s = 0 (D_2): V = [1, 0, -5]: argmax names D_0, so 2 of 3 buffers are named right
    assert three["argmax_accuracy"] == pytest.approx(2 / 3)
    single = id_ood_values(_agents(1), buffers[:1], per_buffer=4)
    assert single["id"] == pytest.approx(3.0) and np.isnan(single["ood"]) and single["softmax_own"] == 1.0


def test_id_ood_values_default_sample_size_and_seed(monkeypatch):
    seen = []
    real = finetune.labelled_states
    monkeypatch.setattr(
        finetune, "labelled_states", lambda b, n, rng: seen.append((n, rng.random())) or real(b, n, rng)
    )
    monkeypatch.setattr(finetune, "BehaviorStack", _DesignedStack)
    id_ood_values(_agents(2), [_buffer(1.0), _buffer(-1.0)])
    assert seen[0] == (256, np.random.default_rng(0).random()) and _DesignedStack.made[-1] == (2, 0)


# ---------------------------------------------------------------------- the cache beside a behavior set
def _set(agents: list[SAC]) -> BehaviorSet:
    return BehaviorSet(
        "friction", [Behavior(f"b{i}", a, _buffer(float(i)), f"cond{i}") for i, a in enumerate(agents)]
    )


def test_finetuned_dir_is_beside_the_set(tmp_path):
    assert finetuned_dir(tmp_path) == tmp_path / "roam_finetuned" and finetuned_dir(
        str(tmp_path)
    ) == finetuned_dir(tmp_path)


def test_saved_fine_tuned_agents_are_reused_only_for_the_same_config(tmp_path, monkeypatch):
    bset = _set(_agents(2))
    tuned = _agents(2)
    with torch.no_grad():
        for a in tuned:
            a.critic.biases[-1].add_(3.0)  # tell them apart from the base set's
    cfg = FinetuneConfig(beta=0.5, steps=7)
    save_finetuned(bset, tuned, cfg, finetuned_dir(tmp_path), half=False)
    saved = BehaviorSet.load(finetuned_dir(tmp_path), "friction")
    assert saved.names == ["b0", "b1"] and [b.condition for b in saved.behaviors] == ["cond0", "cond1"]
    assert saved.info == {"finetune": asdict(cfg)} and all(
        b.buffer.capacity == 1 and len(b.buffer) == 0 for b in saved.behaviors
    )
    computed = []
    monkeypatch.setattr(
        finetune, "finetune_critics", lambda a, b, c, log=None: computed.append((a, b, c)) or "fresh"
    )
    hit = roam_agents(bset, tmp_path, cfg)
    assert computed == [] and len(hit) == 2
    obs, act = torch.zeros(3, 2), torch.zeros(3, 1)
    for a, t in zip(hit, tuned, strict=True):
        a.critic.eval(), t.critic.eval()
        torch.testing.assert_close(a.q(obs, act), t.q(obs, act))
    for other in (FinetuneConfig(beta=0.4, steps=7), FinetuneConfig(beta=0.5, steps=8)):
        assert roam_agents(bset, tmp_path, other) == "fresh"
    assert roam_agents(_set(_agents(3)), tmp_path, cfg) == "fresh"  # a set of another size
    assert (
        roam_agents(bset, None, cfg) == "fresh" and roam_agents(bset, tmp_path / "elsewhere", cfg) == "fresh"
    )
    agents_arg, buffers_arg, cfg_arg = computed[0]
    assert agents_arg == [b.agent for b in bset.behaviors] and buffers_arg == [
        b.buffer for b in bset.behaviors
    ]
    assert cfg_arg == FinetuneConfig(beta=0.4, steps=7)


def test_save_finetuned_half_precision(tmp_path):
    bset = _set(_agents(2))
    save_finetuned(bset, _agents(2), FinetuneConfig(), tmp_path / "h", half=True)
    save_finetuned(bset, _agents(2), FinetuneConfig(), tmp_path / "f", half=False)
    size = {k: sum(p.stat().st_size for p in (tmp_path / k).glob("*.safetensors")) for k in ("h", "f")}
    assert size["h"] < 0.6 * size["f"]
