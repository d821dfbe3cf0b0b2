"""The SAC learner: batched ensemble equals per-member modules, buffers, learning on a small task, checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from steer.rl.buffer import Batch, ReplayBuffer, sample_symmetric
from steer.rl.checkpoint import load_checkpoint, save_checkpoint
from steer.rl.errors import CheckpointError, ConfigError, ReplayError
from steer.rl.loop import LoopConfig, evaluate, train_online
from steer.rl.networks import EnsembleMLP
from steer.rl.sac import SAC, SACConfig

torch.set_num_threads(1)


class Reach1D:
    """A point on a line must move to a target and stay: obs (x, target), action dx/0.1, reward -|x - target|."""

    def __init__(self, horizon: int = 20) -> None:
        self.horizon = horizon
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.x, self.g, self.t = self.rng.uniform(-1, 1), self.rng.uniform(-1, 1), 0
        return self._obs(), {}

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.g], np.float32)

    def step(self, a: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.x = float(np.clip(self.x + 0.2 * float(np.clip(a[0], -1, 1)), -1.5, 1.5))
        self.t += 1
        return self._obs(), -abs(self.x - self.g), False, self.t >= self.horizon, {}


def _small() -> SACConfig:
    return SACConfig(hidden=(32, 32), n_critics=4, n_min=2, batch_size=64, critic_dropout=0.01)


def test_batched_ensemble_matches_member_modules():
    torch.manual_seed(0)
    net = EnsembleMLP(5, 7, 3, (16, 16), layer_norm=True).eval()
    for p in net.ln_weights:  # non-trivial LayerNorm affine so the comparison covers it
        p.data.uniform_(0.5, 1.5)
    x = torch.randn(11, 7)
    batched = net(x)
    assert batched.shape == (5, 11, 3)
    for e, mod in enumerate(net.member_modules()):
        torch.testing.assert_close(mod.eval()(x), batched[e], rtol=1e-5, atol=1e-5)
    stacked = EnsembleMLP.stack([net, net])
    torch.testing.assert_close(stacked(x)[5:], batched)


def test_dropout_masks_differ_between_members_and_vanish_in_eval():
    torch.manual_seed(0)
    net = EnsembleMLP(2, 4, 1, (64,), dropout=0.5)
    with torch.no_grad():
        net.weights[0][1].copy_(net.weights[0][0])  # identical members: only dropout can separate them
        net.biases[0][1].copy_(net.biases[0][0])
        net.weights[1][1].copy_(net.weights[1][0])
        net.biases[1][1].copy_(net.biases[1][0])
    x = torch.randn(32, 4)
    y = net.train()(x)
    assert not torch.allclose(y[0], y[1])
    y = net.eval()(x)
    torch.testing.assert_close(y[0], y[1])


def test_config_rejects_bad_subset():
    with pytest.raises(ConfigError):
        SACConfig(n_critics=2, n_min=3)


def test_buffer_ring_last_and_symmetric_sampling():
    buf = ReplayBuffer(2, 1, capacity=5)
    for i in range(8):
        buf.add([i, i], [0], float(i), [i + 1, i + 1], False)
    assert len(buf) == 5
    np.testing.assert_array_equal(buf.last(3).rew, [5, 6, 7])  # oldest first, after wrapping
    prior = ReplayBuffer(2, 1, capacity=10)
    prior.add_batch(
        Batch(
            *(np.full((10, d), -1.0, np.float32) for d in (2, 1)),
            np.full(10, -1.0, np.float32),
            np.full((10, 2), -1.0, np.float32),
            np.zeros(10, np.float32),
        )
    )
    b = sample_symmetric(buf, prior, 64, np.random.default_rng(0))
    assert len(b) == 64 and int((b.rew == -1).sum()) == 32
    with pytest.raises(ReplayError):
        ReplayBuffer(2, 1, 3).sample(4, np.random.default_rng(0))


def test_sac_beats_random_on_reach():
    env = Reach1D()
    rng = np.random.default_rng(1)
    rand_ret = []
    for e in range(10):
        env.reset(seed=100 + e)
        ret, done = 0.0, False
        while not done:
            _, r, _, done, _ = env.step(rng.uniform(-1, 1, 1))
            ret += r
        rand_ret.append(ret)
    agent = SAC(2, 1, _small(), seed=0)
    agent, _, stats = train_online(env, agent, LoopConfig(steps=1200, start_steps=200, seed=0), log=None)
    learned = evaluate(env, agent, episodes=10, seed=100)["return"]
    # random wanders around (about -13 over 20 steps); moving to the target and stopping is about -3
    assert learned > np.mean(rand_ret) + 4.0, (learned, np.mean(rand_ret))


def test_agent_checkpoint_round_trip(tmp_path):
    env = Reach1D()
    agent = SAC(2, 1, _small(), seed=3)
    agent, buf, _ = train_online(env, agent, LoopConfig(steps=200, start_steps=100, seed=0), log=None)
    agent.save(tmp_path, "a")
    back = SAC.load(tmp_path, "a")
    agent.critic.eval(), back.critic.eval()  # no dropout draws from the global RNG
    obs = torch.randn(16, 2)
    act = torch.rand(16, 1) * 2 - 1
    torch.testing.assert_close(back.q(obs, act), agent.q(obs, act))
    np.testing.assert_allclose(back.act(obs.numpy(), deterministic=True), agent.act(obs.numpy(), True))
    assert back.updates == agent.updates and back.temperature == pytest.approx(agent.temperature)
    # optimizer moments and the generator survive: the next update is identical
    batch = buf.sample(64, np.random.default_rng(5))
    torch.manual_seed(0)
    a_info = agent.update([batch])
    torch.manual_seed(0)  # the same dropout masks for both
    b_info = back.update([batch])
    agent.critic.eval(), back.critic.eval()
    assert a_info.critic_loss == pytest.approx(b_info.critic_loss, rel=1e-5)
    torch.testing.assert_close(back.q(obs, act), agent.q(obs, act))


def test_resume_continues_the_run(tmp_path):
    env = Reach1D()
    cfg = LoopConfig(steps=300, start_steps=100, checkpoint_every=150, seed=0)
    train_online(env, SAC(2, 1, _small()), LoopConfig(**{**cfg.__dict__, "steps": 150}), tmp_path, log=None)
    agent, buf, stats = train_online(env, SAC(2, 1, _small()), cfg, tmp_path, resume=True, log=None)
    assert stats.step == 300 and len(buf) == 300 and agent.updates > 150


def test_checkpoint_rejects_truncated_tensors(tmp_path):
    save_checkpoint(tmp_path, "x", {"w": np.ones((3, 3), np.float32)}, {"k": 1})
    arrays, meta = load_checkpoint(tmp_path, "x")
    assert meta["k"] == 1 and arrays["w"].shape == (3, 3)
    blob = (tmp_path / "x.safetensors").read_bytes()
    (tmp_path / "x.safetensors").write_bytes(blob[:-4])
    with pytest.raises(CheckpointError):
        load_checkpoint(tmp_path, "x")
    with pytest.raises(CheckpointError):
        load_checkpoint(tmp_path, "missing")
    assert not list(tmp_path.glob("*.tmp"))  # atomic writes leave no temp files
