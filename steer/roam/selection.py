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

from steer.rl.networks import EnsembleMLP, tanh_gaussian_action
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
        heads = self.actors(o)  # (n, B, 2*act): the policy is the same for every one of the m draws
        heads = heads.repeat_interleave(m, 1)  # (n, B*m, 2*act)
        acts = tanh_gaussian_action(heads, self.gen)
        rep = o.repeat_interleave(m, 0).expand(self.n, -1, -1)
        sa = torch.cat([rep, acts], -1).repeat_interleave(self.k, 0)  # (n*k, B*m, obs+act)
        q = self.critics(sa)[..., 0].reshape(self.n, self.k, b, m)
        return q.mean((1, 3))


class FastValues:
    """The stack's ``V_i(s)`` for one state in numpy, on views of the stack's torch weights.

    Per-step selection is a few dozen tiny operations; numpy's per-call overhead is a fraction of torch's, so
    this path is several times faster for a single state (``bench/roam.py`` measures both). The arrays share
    memory with the stack's parameters, so :meth:`BehaviorStack.refresh` updates them too.
    """

    def __init__(self, stack: BehaviorStack, seed: int = 0) -> None:
        self.stack = stack
        self.rng = np.random.default_rng(seed)
        self.aw = [w.detach().numpy() for w in stack.actors.weights]
        self.ab = [b.detach().numpy() for b in stack.actors.biases]
        self.cw = [w.detach().numpy() for w in stack.critics.weights]
        self.cb = [b.detach().numpy() for b in stack.critics.biases]
        self.lw = [w.detach().numpy() for w in stack.critics.ln_weights]
        self.lb = [b.detach().numpy() for b in stack.critics.ln_biases]
        obs_dim = stack.actors.in_dim
        # the critics' first layer split into its state rows (shared by every member and action) and action rows
        self.ws = self.cw[0][:, :obs_dim, :]  # (n*k, obs, h)
        self.wa = self.cw[0][:, obs_dim:, :]  # (n*k, act, h)

    def __call__(self, obs: np.ndarray, eps: np.ndarray | None = None) -> np.ndarray:
        """``(n,)`` values at ``obs`` (``(obs_dim,)``); ``eps`` ``(n, m, act)`` fixes the action noise."""
        st = self.stack
        n, k, m = st.n, st.k, st.n_actions
        o = np.asarray(obs, np.float32).reshape(1, -1)
        x = np.einsum("bi,eio->eo", o, self.aw[0])[:, None, :] + self.ab[0]  # (n, 1, h)
        for w, b in zip(self.aw[1:], self.ab[1:], strict=True):
            x = np.matmul(np.maximum(x, 0.0), w) + b
        mean, log_std = np.split(x, 2, axis=-1)  # (n, 1, act)
        if eps is None:
            eps = self.rng.standard_normal((n, m, mean.shape[-1]), dtype=np.float32)
        acts = np.tanh(mean + eps * np.exp(np.clip(log_std, -10.0, 2.0)))  # (n, m, act)
        acts = np.repeat(acts, k, axis=0)  # (n*k, m, act): each behavior's critics see its actions
        hs = np.einsum("bi,eio->eo", o, self.ws)[:, None, :]  # (n*k, 1, h)
        h = np.matmul(acts, self.wa) + hs + self.cb[0]
        layers = len(self.cw)
        for i in range(layers):
            if i > 0:
                h = np.matmul(h, self.cw[i]) + self.cb[i]
            if i < layers - 1:
                if st.critics.layer_norm:
                    mu = h.mean(-1, keepdims=True)
                    var = h.var(-1, keepdims=True)
                    h = (h - mu) / np.sqrt(var + 1e-5) * self.lw[i] + self.lb[i]
                h = np.maximum(h, 0.0)
        return h[..., 0].reshape(n, k * m).mean(1)

    def select(self, obs: np.ndarray, temperature: float = 1.0) -> tuple[int, np.ndarray]:
        """ROAM's per-step choice: ``b ~ softmax(V(s) / temperature)``; returns ``(b, probabilities)``."""
        v = self(obs).astype(np.float64) / temperature
        p = np.exp(v - v.max())
        p /= p.sum()
        b = int(np.searchsorted(np.cumsum(p), self.rng.random() * p.sum()))
        return min(b, len(p) - 1), p


def softmax_probs(values: torch.Tensor, temperature: float = 1.0) -> np.ndarray:
    """ROAM's selection distribution ``softmax(V / temperature)`` over behaviors (``values``: ``(n,)``)."""
    return torch.softmax(values.double() / temperature, 0).numpy()
