"""Ensembles of MLPs as stacked weight tensors, evaluated in one batched matmul per layer.

An :class:`EnsembleMLP` with ``E`` members keeps each layer's weights as one ``(E, in, out)`` parameter and
computes all members with ``torch.baddbmm`` on ``(E, B, in)`` inputs: one kernel call per layer instead of ``E``
(on CPU the per-call overhead of many small matmuls dominates; see ``bench/roam.py``). Each member is exactly
the stack ``Linear -> [Dropout] -> [LayerNorm] -> ReLU`` (DroQ's order) followed by a final ``Linear``, with its
own LayerNorm affine parameters and independent dropout masks. :meth:`EnsembleMLP.member_modules` returns the
same members as ordinary ``nn.Sequential`` modules (the reference a per-critic loop would use).

The same class serves as the critic ensemble of one SAC agent (``E`` = number of critics), as the actor
(``E`` = 1) and, stacked across ROAM behaviors, as all behaviors' actors (``E`` = number of behaviors) or all
their critics (``E`` = behaviors x critics) for selection in a single forward.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -10.0, 2.0


class EnsembleMLP(nn.Module):
    """``E`` independent MLPs ``in_dim -> hidden... -> out_dim`` with stacked parameters.

    Args:
        n_members: ensemble size ``E``.
        in_dim, out_dim: input and output widths.
        hidden: hidden layer widths.
        layer_norm: LayerNorm after each hidden linear layer (RLPD's critics).
        dropout: dropout probability after each hidden linear layer (DroQ uses 0.01); 0 disables it.
    """

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        out_dim: int,
        hidden: tuple[int, ...] = (256, 256),
        layer_norm: bool = False,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.n_members, self.in_dim, self.out_dim = n_members, in_dim, out_dim
        self.hidden, self.layer_norm, self.dropout = tuple(hidden), layer_norm, float(dropout)
        dims = [in_dim, *hidden, out_dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        self.ln_weights = nn.ParameterList()
        self.ln_biases = nn.ParameterList()
        for i, (a, b) in enumerate(zip(dims[:-1], dims[1:], strict=True)):
            bound = 1.0 / math.sqrt(a)  # nn.Linear's default init, per member
            self.weights.append(nn.Parameter(torch.empty(n_members, a, b).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n_members, 1, b).uniform_(-bound, bound)))
            if layer_norm and i < len(hidden):
                self.ln_weights.append(nn.Parameter(torch.ones(n_members, 1, b)))
                self.ln_biases.append(nn.Parameter(torch.zeros(n_members, 1, b)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x``: ``(B, in)`` (shared by all members) or ``(E, B, in)``; returns ``(E, B, out)``."""
        n_hidden = len(self.hidden)
        for i in range(n_hidden + 1):
            if i == 0 and x.dim() == 2:
                # a shared input: one wide GEMM against every member's first layer side by side, (B, E*out),
                # is faster than E copies of the input through a batched matmul
                e, a, b = self.weights[0].shape
                w = self.weights[0].permute(1, 0, 2).reshape(a, e * b)
                x = (x @ w).reshape(-1, e, b).transpose(0, 1) + self.biases[0]
            else:
                x = torch.baddbmm(self.biases[i], x, self.weights[i])
            if i < n_hidden:
                if self.dropout > 0:
                    x = F.dropout(x, self.dropout, self.training)
                if self.layer_norm:
                    x = torch.addcmul(self.ln_biases[i], F.layer_norm(x, x.shape[-1:]), self.ln_weights[i])
                x = F.relu(x)
        return x

    def member_modules(self) -> list[nn.Sequential]:
        """Each member as an ordinary ``nn.Sequential`` with copied weights (the per-member reference)."""
        out = []
        n_hidden = len(self.hidden)
        for e in range(self.n_members):
            layers: list[nn.Module] = []
            for i in range(n_hidden + 1):
                w = self.weights[i][e]
                lin = nn.Linear(w.shape[0], w.shape[1])
                with torch.no_grad():
                    lin.weight.copy_(w.T)
                    lin.bias.copy_(self.biases[i][e, 0])
                layers.append(lin)
                if i < n_hidden:
                    if self.dropout > 0:
                        layers.append(nn.Dropout(self.dropout))
                    if self.layer_norm:
                        ln = nn.LayerNorm(w.shape[1])
                        with torch.no_grad():
                            ln.weight.copy_(self.ln_weights[i][e, 0])
                            ln.bias.copy_(self.ln_biases[i][e, 0])
                        layers.append(ln)
                    layers.append(nn.ReLU())
            out.append(nn.Sequential(*layers))
        return out

    @torch.no_grad()
    def copy_member_from(self, dst: int, src: EnsembleMLP, src_member: int = 0) -> None:
        """Overwrite member ``dst`` with member ``src_member`` of ``src`` (same architecture)."""
        for mine, theirs in zip(self.parameters(), src.parameters(), strict=True):
            mine[dst].copy_(theirs[src_member])

    @classmethod
    def stack(cls, nets: list[EnsembleMLP]) -> EnsembleMLP:
        """One ensemble holding every member of ``nets`` in order (``nets[0]``'s members first)."""
        first = nets[0]
        e = sum(n.n_members for n in nets)
        out = cls(e, first.in_dim, first.out_dim, first.hidden, first.layer_norm, first.dropout)
        with torch.no_grad():
            for params in zip(out.parameters(), *(n.parameters() for n in nets), strict=True):
                params[0].copy_(torch.cat(params[1:], dim=0))
        return out


def tanh_gaussian_action(head: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """A squashed-Gaussian action without its log-probability (the cheaper path value estimates use)."""
    mean, log_std = head.chunk(2, dim=-1)
    eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
    return torch.tanh(torch.addcmul(mean, eps, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()))


def tanh_gaussian_sample(
    head: torch.Tensor, deterministic: bool = False, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Squashed-Gaussian action and its log-probability from an actor output ``head`` = ``[mean, log_std]``.

    Returns ``(action in (-1, 1), log_prob)``; ``log_prob`` has the trailing action axis summed out and includes
    the tanh change of variables (in its numerically stable softplus form).
    """
    mean, log_std = head.chunk(2, dim=-1)
    log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
    if deterministic:
        u = mean
    else:
        eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        u = mean + eps * log_std.exp()
    normal_lp = -0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    squash = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return torch.tanh(u), (normal_lp - squash).sum(-1)
