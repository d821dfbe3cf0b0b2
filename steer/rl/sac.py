"""Soft actor-critic with RLPD/DroQ choices (LayerNorm critic ensemble, random min-subset, UTD, dropout).

One :meth:`SAC.update` call takes ``utd`` minibatches: each makes one critic step (target: min over a random
subset of ``n_min`` target critics, minus the entropy bonus, RLPD's choice), and the actor and temperature take
one step on the last minibatch (RLPD and DroQ both update the actor once per environment step). The actor
maximises the *mean* of the ensemble's Q minus ``alpha * log pi``. Critics are evaluated in one batched forward
(:class:`~steer.rl.networks.EnsembleMLP`). Extra critic losses (ROAM's cross-entropy over behaviors' values)
plug in through ``critic_extra_loss``.

Defaults follow RLPD (10 critics, min of 2, LayerNorm, lr 3e-4, batch 256, gamma 0.99, tau 0.005, target
entropy ``-act_dim / 2``); DroQ is ``n_critics=2, n_min=2, dropout=0.01``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from steer.rl.buffer import Batch
from steer.rl.checkpoint import load_checkpoint, save_checkpoint
from steer.rl.errors import CheckpointError, ConfigError
from steer.rl.networks import EnsembleMLP, tanh_gaussian_sample


@dataclass
class SACConfig:
    """Learner hyper-parameters (RLPD's defaults unless noted)."""

    hidden: tuple[int, ...] = (256, 256)
    n_critics: int = 10
    n_min: int = 2  # the target takes the min over a random subset of this many critics
    critic_layer_norm: bool = True
    critic_dropout: float = 0.0
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    temp_lr: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005
    batch_size: int = 256
    utd: int = 1  # critic steps per environment step (RLPD 20; CPU budgets use less)
    init_temperature: float = 1.0
    target_entropy: float | None = None  # None: -act_dim / 2
    backup_entropy: bool = True

    def __post_init__(self) -> None:
        self.hidden = tuple(int(h) for h in self.hidden)
        if self.n_critics < 1 or not 1 <= self.n_min <= self.n_critics:
            raise ConfigError(
                f"need 1 <= n_min <= n_critics, got n_min={self.n_min}, n_critics={self.n_critics}"
            )
        if not 0.0 <= self.critic_dropout < 1.0:
            raise ConfigError(f"critic_dropout must be in [0, 1), got {self.critic_dropout}")
        if self.utd < 1 or self.batch_size < 1:
            raise ConfigError(f"utd and batch_size must be >= 1, got {self.utd} and {self.batch_size}")
        if not 0 < self.gamma < 1 or not 0 < self.tau <= 1:
            raise ConfigError(f"need 0 < gamma < 1 and 0 < tau <= 1, got {self.gamma}, {self.tau}")


def _t(x: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(x, dtype=torch.float32)


@dataclass
class UpdateInfo:
    """Losses and statistics of the last :meth:`SAC.update` (means over its critic steps)."""

    critic_loss: float = 0.0
    extra_loss: float = 0.0
    actor_loss: float = 0.0
    temperature: float = 0.0
    entropy: float = 0.0
    q_mean: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)


class SAC:
    """The agent: actor, critic ensemble and its target, temperature, their Adam optimizers.

    Args:
        obs_dim, act_dim: dimensions (actions live in ``[-1, 1]^act_dim``).
        config: hyper-parameters.
        seed: seeds the parameter init and this agent's own torch generator (actions, critic subsets).
    """

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig | None = None, seed: int = 0) -> None:
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.config = cfg = config or SACConfig()
        torch.manual_seed(seed)
        self.gen = torch.Generator().manual_seed(seed)
        self.actor = EnsembleMLP(1, obs_dim, 2 * act_dim, cfg.hidden)
        self.critic = EnsembleMLP(
            cfg.n_critics, obs_dim + act_dim, 1, cfg.hidden, cfg.critic_layer_norm, cfg.critic_dropout
        )
        self.critic_target = EnsembleMLP(
            cfg.n_critics, obs_dim + act_dim, 1, cfg.hidden, cfg.critic_layer_norm, cfg.critic_dropout
        )
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = torch.tensor(float(np.log(cfg.init_temperature)), requires_grad=True)
        self.target_entropy = cfg.target_entropy if cfg.target_entropy is not None else -act_dim / 2.0
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr)
        self.temp_opt = torch.optim.Adam([self.log_alpha], lr=cfg.temp_lr)
        self.updates = 0  # critic steps taken

    # ----------------------------------------------------------------- acting and values
    def policy(self, obs: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """``(action, log_prob)`` for a ``(B, obs_dim)`` batch."""
        return tanh_gaussian_sample(self.actor(obs)[0], deterministic, self.gen)

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """One action (``(act_dim,)``) or a batch (``(B, act_dim)``) as float32 numpy."""
        o = _t(obs)
        single = o.dim() == 1
        a, _ = self.policy(o.reshape(-1, self.obs_dim), deterministic)
        a = a.numpy()
        return a[0] if single else a

    def q(self, obs: torch.Tensor, act: torch.Tensor, target: bool = False) -> torch.Tensor:
        """Every critic's Q, ``(n_critics, B)``, in one batched forward."""
        net = self.critic_target if target else self.critic
        return net(torch.cat([obs, act], -1))[..., 0]

    def values(self, obs: torch.Tensor, n_actions: int = 5) -> torch.Tensor:
        """ROAM's ``V(s)``: the ensemble-mean Q averaged over ``n_actions`` actions drawn from the policy, ``(B,)``.

        Gradients flow into the critic, not the actor (the actions are sampled without grad).
        """
        b = obs.shape[0]
        with torch.no_grad():
            rep = obs.repeat_interleave(n_actions, 0)
            acts, _ = self.policy(rep)
        q = self.q(rep, acts).mean(0)
        return q.reshape(b, n_actions).mean(1)

    @property
    def temperature(self) -> float:
        return float(self.log_alpha.detach().exp())

    # ----------------------------------------------------------------- learning
    def bellman_loss(self, batch: Batch) -> tuple[torch.Tensor, float]:
        """Mean squared TD error over critics and batch; returns ``(loss, mean Q)``."""
        cfg = self.config
        obs, act, rew = _t(batch.obs), _t(batch.act), _t(batch.rew)
        nxt, term = _t(batch.next_obs), _t(batch.terminal)
        with torch.no_grad():
            na, nlp = self.policy(nxt)
            sub = torch.randperm(cfg.n_critics, generator=self.gen)[: cfg.n_min]
            tq = self.q(nxt, na, target=True)[sub].min(0).values
            if cfg.backup_entropy:
                tq = tq - self.log_alpha.exp() * nlp
            y = rew + cfg.gamma * (1.0 - term) * tq
        q = self.q(obs, act)
        return F.mse_loss(q, y.expand_as(q)), float(q.detach().mean())

    def update(
        self,
        batches: list[Batch],
        critic_extra_loss: Callable[[SAC, int], tuple[torch.Tensor, dict[str, float]]] | None = None,
        critic_weight: float = 1.0,
        update_actor: bool = True,
    ) -> UpdateInfo:
        """``len(batches)`` critic steps (the UTD ratio) then one actor and temperature step on the last batch.

        ``critic_extra_loss(agent, step)`` returns an extra term added to each critic step's loss (its value and
        a dict of logged figures); the Bellman term is multiplied by ``critic_weight`` (ROAM's ``1 - beta``).
        """
        info = UpdateInfo()
        self.critic.train()
        for k, batch in enumerate(batches):
            loss, qm = self.bellman_loss(batch)
            info.critic_loss += float(loss.detach()) / len(batches)
            info.q_mean += qm / len(batches)
            total = critic_weight * loss
            if critic_extra_loss is not None:
                extra, logged = critic_extra_loss(self, k)
                total = total + extra
                info.extra_loss += float(extra.detach()) / len(batches)
                for name, v in logged.items():
                    info.extra[name] = info.extra.get(name, 0.0) + v / len(batches)
            self.critic_opt.zero_grad(set_to_none=True)
            total.backward()
            self.critic_opt.step()
            self._soft_update()
            self.updates += 1
        if update_actor:
            self._update_actor(batches[-1], info)
        info.temperature = self.temperature
        return info

    def _update_actor(self, batch: Batch, info: UpdateInfo) -> None:
        obs = _t(batch.obs)
        a, lp = self.policy(obs)
        self.critic.requires_grad_(False)  # the actor step must not write critic grads
        q = self.q(obs, a).mean(0)
        self.critic.requires_grad_(True)
        alpha = self.log_alpha.exp().detach()
        actor_loss = (alpha * lp - q).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        temp_loss = (self.log_alpha.exp() * (-lp.detach() - self.target_entropy)).mean()
        self.temp_opt.zero_grad(set_to_none=True)
        temp_loss.backward()
        self.temp_opt.step()
        info.actor_loss = float(actor_loss.detach())
        info.entropy = float(-lp.detach().mean())

    @torch.no_grad()
    def _soft_update(self) -> None:
        tau = self.config.tau
        for p, tp in zip(self.critic.parameters(), self.critic_target.parameters(), strict=True):
            tp.lerp_(p, tau)

    # ----------------------------------------------------------------- persistence
    def state_tensors(
        self, prefix: str = "", optimizers: bool = True, target: bool = True
    ) -> dict[str, torch.Tensor]:
        """Every tensor needed to resume (or, with ``optimizers=False``, to act and fine-tune afresh).

        ``target=False`` leaves out the target critics (loading then starts them equal to the critics: what
        small shipped behaviors do).
        """
        out: dict[str, torch.Tensor] = {}
        mods = [("actor", self.actor), ("critic", self.critic)]
        if target:
            mods.append(("critic_target", self.critic_target))
        for name, mod in mods:
            for k, v in mod.state_dict().items():
                out[f"{prefix}{name}.{k}"] = v
        out[f"{prefix}log_alpha"] = self.log_alpha.detach().reshape(1)
        if optimizers:
            for oname, opt in (
                ("actor_opt", self.actor_opt),
                ("critic_opt", self.critic_opt),
                ("temp_opt", self.temp_opt),
            ):
                for pid, st in opt.state_dict()["state"].items():
                    for k, v in st.items():
                        out[f"{prefix}{oname}.{pid}.{k}"] = (
                            torch.as_tensor(v).reshape(-1) if k == "step" else v
                        )
            out[f"{prefix}gen"] = self.gen.get_state()
        return out

    def meta(self) -> dict[str, Any]:
        """JSON metadata: dims, config, counters."""
        return {
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "config": asdict(self.config),
            "updates": self.updates,
        }

    def load_tensors(self, arrays: dict[str, Any], prefix: str = "") -> None:
        """Restore from :meth:`state_tensors` output (numpy or torch values).

        Raises:
            CheckpointError: a tensor is missing or has the wrong shape.
        """
        t = {
            k[len(prefix) :]: torch.as_tensor(np.asarray(v))
            for k, v in arrays.items()
            if k.startswith(prefix)
        }
        try:
            for name, mod in (
                ("actor", self.actor),
                ("critic", self.critic),
                ("critic_target", self.critic_target),
            ):
                if name == "critic_target" and not any(k.startswith("critic_target.") for k in t):
                    mod.load_state_dict(self.critic.state_dict())  # saved without targets
                    continue
                sd = {k: t[f"{name}.{k}"] for k in mod.state_dict()}
                mod.load_state_dict(sd)
            with torch.no_grad():
                self.log_alpha.copy_(t["log_alpha"].reshape(()))
        except (KeyError, RuntimeError) as e:
            raise CheckpointError(f"agent tensors do not fit this agent ({e})") from e
        for oname, opt in (
            ("actor_opt", self.actor_opt),
            ("critic_opt", self.critic_opt),
            ("temp_opt", self.temp_opt),
        ):
            sd = opt.state_dict()
            state: dict[int, dict[str, torch.Tensor]] = {}
            for pid in range(len(sd["param_groups"][0]["params"])):
                keys = {k.split(".")[-1]: v for k, v in t.items() if k.startswith(f"{oname}.{pid}.")}
                if keys:
                    shape = opt.param_groups[0]["params"][pid].shape  # safetensors stores 0-d as (1,)
                    keys = {
                        k: v.reshape(()).float() if k == "step" else v.reshape(shape) for k, v in keys.items()
                    }
                    state[pid] = keys
            if state:
                sd["state"] = state
                opt.load_state_dict(sd)
        if "gen" in t:
            self.gen.set_state(t["gen"].to(torch.uint8))

    def save(
        self,
        directory: str | Path,
        name: str = "agent",
        optimizers: bool = True,
        extra_meta: dict | None = None,
    ) -> Path:
        """Write ``directory/name.safetensors`` + ``.json`` atomically."""
        return save_checkpoint(
            directory, name, self.state_tensors(optimizers=optimizers), {**self.meta(), **(extra_meta or {})}
        )

    @classmethod
    def load(cls, directory: str | Path, name: str = "agent") -> SAC:
        """Rebuild an agent saved with :meth:`save` (config and dims from its JSON)."""
        arrays, meta = load_checkpoint(directory, name)
        try:
            cfg = SACConfig(**meta["config"])
            agent = cls(int(meta["obs_dim"]), int(meta["act_dim"]), cfg)
        except (KeyError, TypeError) as e:
            raise CheckpointError(f"{directory}/{name}.json is not an agent checkpoint ({e})") from e
        agent.load_tensors(arrays)
        agent.updates = int(meta.get("updates", 0))
        return agent
