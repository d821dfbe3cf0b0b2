"""ROAM's selection through the production code: the numpy values against a by-hand torch computation, and
``FastValues.select``'s draws against ``softmax(V / temperature)`` (10k seeded draws; argmax, uniform or another
temperature cannot pass)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from steer.rl.sac import SAC, SACConfig
from steer.roam.selection import BehaviorStack, FastValues, softmax_probs

torch.set_num_threads(1)
DRAWS = 10_000


def _agents(n: int = 3, layer_norm: bool = True, hidden=(16, 16), n_critics: int = 2) -> list[SAC]:
    cfg = SACConfig(hidden=hidden, n_critics=n_critics, n_min=n_critics, critic_layer_norm=layer_norm)
    return [SAC(2, 2, cfg, seed=s) for s in range(n)]


@torch.no_grad()
def _constant_values(agents: list[SAC], values: list[float]) -> list[SAC]:
    """Every critic of behavior ``i`` outputs ``values[i]`` whatever the state and action."""
    for a, v in zip(agents, values, strict=True):
        a.critic.weights[-1].zero_()
        a.critic.biases[-1].fill_(v)
    return agents


def _softmax(v: np.ndarray, t: float) -> np.ndarray:
    e = np.exp((v - v.max()) / t)
    return e / e.sum()


def _manual_values(agents: list[SAC], obs: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """``V_i(s)`` with torch, agent by agent, from the same action noise."""
    out = []
    for i, a in enumerate(agents):
        a.critic.eval()
        with torch.no_grad():
            head = a.actor(torch.as_tensor(obs)[None])[0]
            mean, log_std = head.chunk(2, -1)
            acts = torch.tanh(mean + torch.as_tensor(eps[i]) * log_std.clamp(-10, 2).exp())
            out.append(float(a.q(torch.as_tensor(obs).expand(len(acts), -1), acts).mean()))
    return np.array(out)


@pytest.mark.parametrize(
    "layer_norm,hidden,n_critics", [(True, (16, 16), 2), (False, (16, 16), 2), (True, (8, 8, 8), 3)]
)
def test_fast_values_match_torch_per_behavior(layer_norm, hidden, n_critics):
    agents = _agents(3, layer_norm, hidden, n_critics)
    with torch.no_grad():
        for a in agents:  # non-trivial LayerNorm affine, so the comparison covers it
            for w, b in zip(a.critic.ln_weights, a.critic.ln_biases, strict=True):
                w.uniform_(0.5, 1.5), b.uniform_(-0.3, 0.3)
    stack = BehaviorStack(agents, n_actions=4)
    fast = FastValues(stack)
    rng = np.random.default_rng(1)
    for _ in range(3):
        obs = rng.standard_normal(2).astype(np.float32)
        eps = rng.standard_normal((3, 4, 2)).astype(np.float32)
        np.testing.assert_allclose(fast(obs, eps), _manual_values(agents, obs, eps), rtol=1e-4, atol=1e-5)


def test_fast_values_clip_a_large_log_std():
    agents = _agents(2)
    with torch.no_grad():
        for a in agents:
            a.actor.biases[-1][..., 2:].fill_(5.0)  # log_std 5: clipped to 2
    fast = FastValues(BehaviorStack(agents, n_actions=5))
    obs = np.array([0.2, -0.4], np.float32)
    eps = np.random.default_rng(2).standard_normal((2, 5, 2)).astype(np.float32) * 0.2
    np.testing.assert_allclose(fast(obs, eps), _manual_values(agents, obs, eps), rtol=1e-4, atol=1e-5)


def test_fast_values_average_the_stacks_noisy_values():
    """Without fixed noise each call draws its own actions: the mean over calls is the stack's ``V``."""
    agents = _agents(2)
    stack = BehaviorStack(agents, n_actions=5, seed=0)
    fast = FastValues(stack, seed=3)
    obs = np.array([0.5, 0.1], np.float32)
    a, b = fast(obs), fast(obs)
    assert a.shape == (2,) and not np.allclose(a, b)
    fast_mean = np.mean([fast(obs) for _ in range(400)], axis=0)
    torch_mean = np.mean([stack.values(obs).numpy()[:, 0] for _ in range(400)], axis=0)
    np.testing.assert_allclose(fast_mean, torch_mean, atol=0.02)
    again = FastValues(stack, seed=3)
    np.testing.assert_array_equal(again(obs), a)  # the seed fixes the noise


def test_the_stack_is_built_from_every_agent_and_refreshes_views():
    agents = _agents(3, n_critics=2)
    stack = BehaviorStack(agents)
    assert (stack.n, stack.k, stack.n_actions) == (3, 2, 5)
    assert not stack.critics.training and stack.critics.n_members == 6 and stack.actors.n_members == 3
    fast = FastValues(stack)
    obs = np.array([0.1, 0.2], np.float32)
    eps = np.zeros((3, 5, 2), np.float32)
    before = fast(obs, eps)
    _constant_values(agents[1:2], [7.0])
    np.testing.assert_array_equal(fast(obs, eps), before)  # the stack holds copies
    stack.refresh(1)
    after = fast(obs, eps)
    assert after[1] == pytest.approx(7.0) and after[0] == before[0] and after[2] == before[2]


@pytest.mark.parametrize("temperature", [1.0, 0.5])
def test_select_draws_from_the_softmax_of_the_values_over_the_temperature(temperature):
    v = np.array([1.0, 0.0, -1.0, 0.5])
    fast = FastValues(BehaviorStack(_constant_values(_agents(4), list(v))), seed=0)
    obs = np.zeros(2, np.float32)
    want = _softmax(v, temperature)
    picks, probs = zip(*(fast.select(obs, temperature) for _ in range(DRAWS)), strict=True)
    np.testing.assert_allclose(probs[0], want, rtol=1e-6)
    freq = np.bincount(picks, minlength=4) / DRAWS
    # 4 standard errors at 10k draws; T=1 vs T=0.5 differ by > 0.1 in p_0, uniform by > 0.1, argmax by > 0.3
    assert (np.abs(freq - want) < 4 * np.sqrt(want * (1 - want) / DRAWS) + 1e-3).all(), (freq, want)


def test_select_is_stable_for_large_values_and_seeded():
    fast = FastValues(BehaviorStack(_constant_values(_agents(2), [1000.0, 999.0])), seed=5)
    obs = np.zeros(2, np.float32)
    b, p = fast.select(obs)
    np.testing.assert_allclose(p, _softmax(np.array([1000.0, 999.0]), 1.0), rtol=1e-6)
    seq = [fast.select(obs)[0] for _ in range(50)]
    again = FastValues(fast.stack, seed=5)
    assert [b, *seq[:-1]] == [again.select(obs)[0] for _ in range(50)]
    other = FastValues(fast.stack, seed=6)
    assert [b, *seq[:-1]] != [other.select(obs)[0] for _ in range(50)]


def test_a_near_zero_temperature_picks_the_best_behavior():
    fast = FastValues(BehaviorStack(_constant_values(_agents(3), [0.2, 0.9, 0.5])), seed=0)
    picks = {fast.select(np.zeros(2, np.float32), 1e-3)[0] for _ in range(200)}
    assert picks == {1}


def test_softmax_probs_of_values_and_temperature():
    v = torch.tensor([2.0, 0.0, 1.0])
    p = softmax_probs(v)
    assert isinstance(p, np.ndarray) and p.dtype == np.float64
    np.testing.assert_allclose(p, _softmax(v.numpy().astype(float), 1.0), rtol=1e-12)
    np.testing.assert_allclose(softmax_probs(v, 0.25), _softmax(v.numpy().astype(float), 0.25), rtol=1e-12)
    batch = softmax_probs(torch.tensor([[1.0, 0.0], [0.0, 1.0]]), 1.0)  # (n, S): over behaviors, per state
    np.testing.assert_allclose(batch.sum(0), [1.0, 1.0])
    np.testing.assert_allclose(batch[:, 0], _softmax(np.array([1.0, 0.0]), 1.0))
