"""All behaviors' values ``V_i(s)`` in one batched forward, and ROAM's softmax selection over them.

:class:`BehaviorStack` copies the actors of ``n`` behaviors into one ``n``-member
:class:`~steer.rl.networks.EnsembleMLP` and their critics (``K`` each) into one ``n*K``-member ensemble. For a
state it draws ``N`` actions from every actor at once, evaluates every critic of every behavior on its own
behavior's actions at once, and averages: ``V_i(s) = mean_{a ~ pi_i, k} Q_ik(s, a)`` (``N`` = 5, as ROAM).
That is 2 batched forwards per step instead of ``2n`` small ones; after a behavior is fine-tuned online,
:meth:`BehaviorStack.refresh` copies its new weights into the stack.
"""

from __future__ import annotations

import numpy as np
import torch

from steer.rl.networks import EnsembleMLP, tanh_gaussian_sample
from steer.rl.sac import SAC


class BehaviorStack:
    """Stacked actors and critics of ``agents`` (same architecture) for fast joint value evaluation."""

    def __init__(self, agents: list[SAC], n_actions: int = 5, seed: int = 0) -> None:
        self.agents = agents
        self.n, self.k = len(agents), agents[0].config.n_critics
        self.n_actions = n_actions
        self.actors = EnsembleMLP.stack([a.actor for a in agents])
        self.critics = EnsembleMLP.stack([a.critic for a in agents])
        self.critics.eval()  # selection uses the critics without dropout
        self.gen = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def refresh(self, i: int) -> None:
        """Copy behavior ``i``'s current actor and critics into the stack."""
        self.actors.copy_member_from(i, self.agents[i].actor, 0)
        for k in range(self.k):
            self.critics.copy_member_from(i * self.k + k, self.agents[i].critic, k)

    @torch.no_grad()
    def values(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """``V_i(s)`` for every behavior ``i`` and state: ``(n, B)`` (``obs`` is ``(B, obs_dim)`` or one state)."""
        o = torch.as_tensor(obs, dtype=torch.float32).reshape(-1, self.actors.in_dim)
        b, m = o.shape[0], self.n_actions
        rep = o.repeat_interleave(m, 0)  # (B*m, obs)
        acts, _ = tanh_gaussian_sample(self.actors(rep), generator=self.gen)  # (n, B*m, act)
        sa = torch.cat([rep.expand(self.n, -1, -1), acts], -1).repeat_interleave(self.k, 0)  # (n*k, B*m, .)
        q = self.critics(sa)[..., 0].reshape(self.n, self.k, b, m)
        return q.mean((1, 3))


def softmax_probs(values: torch.Tensor, temperature: float = 1.0) -> np.ndarray:
    """ROAM's selection distribution ``softmax(V / temperature)`` over behaviors (``values``: ``(n,)``)."""
    return torch.softmax(values.double() / temperature, 0).numpy()
