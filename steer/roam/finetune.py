"""ROAM's critic fine-tuning: ``(1 - beta) * Bellman + beta * cross-entropy`` over the behaviors' values.

For behavior ``i`` the cross-entropy term classifies states drawn from every behavior's buffer: the logits at a
state ``s`` from buffer ``j`` are ``[V_1(s), ..., V_n(s)]`` and the label is ``j``. Only ``V_i`` carries gradient
in behavior ``i``'s step (the other values come from a no-grad stacked forward, refreshed every step), so the
term raises ``V_i`` on ``D_i``'s states and lowers it on the other buffers' states, while the Bellman term on
``D_i`` keeps ``Q_i`` consistent with its own data. The actors are not changed here. ``beta`` = 0.5 in the
paper's results; ``beta`` = 0 is plain Bellman fine-tuning.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from steer.rl.buffer import ReplayBuffer
from steer.rl.sac import SAC
from steer.roam.behaviors import Behavior, BehaviorSet
from steer.roam.selection import BehaviorStack, softmax_probs
from steer_common.memory import keep_freed_memory


@dataclass
class FinetuneConfig:
    """Budget and weights of the critic fine-tuning."""

    beta: float = 0.5
    steps: int = 300
    batch_size: int = 128  # Bellman minibatch from D_i
    ce_states_per_behavior: int = 16  # states per buffer in each cross-entropy batch
    n_actions: int = 5
    seed: int = 0


def labelled_states(
    buffers: list[ReplayBuffer], per_buffer: int, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    """``per_buffer`` states from each buffer and the buffer index of each, as tensors."""
    obs = [b.sample(per_buffer, rng).obs for b in buffers]
    labels = np.repeat(np.arange(len(buffers)), per_buffer)
    return torch.as_tensor(np.concatenate(obs)), torch.as_tensor(labels)


def cross_entropy_term(
    i: int, states: torch.Tensor, labels: torch.Tensor, others: torch.Tensor, beta: float, n_actions: int
) -> Callable[[SAC, int], tuple[torch.Tensor, dict[str, float]]]:
    """ROAM's ``beta * CE`` for behavior ``i``, as a :meth:`SAC.update` ``critic_extra_loss``.

    ``others``: ``(n, S)`` no-grad values of every behavior at ``states``; row ``i`` is replaced by behavior
    ``i``'s own values with gradient, so only ``V_i`` is trained to name ``labels`` (the buffer of each state).
    """

    def term(agent: SAC, _step: int) -> tuple[torch.Tensor, dict[str, float]]:
        vi = agent.values(states, n_actions)
        logits = torch.cat([others[:i], vi[None], others[i + 1 :]], 0).T  # (S, n)
        ce = F.cross_entropy(logits, labels)
        return beta * ce, {"ce": float(ce.detach())}

    return term


def finetune_critics(
    agents: list[SAC],
    buffers: list[ReplayBuffer],
    cfg: FinetuneConfig,
    log: Callable[[str], None] | None = None,
) -> list[SAC]:
    """Copies of ``agents`` whose critics were fine-tuned with ROAM's loss on ``buffers`` (``D_i``)."""
    agents = [copy.deepcopy(a) for a in agents]
    rng = np.random.default_rng(cfg.seed)
    stack = BehaviorStack(agents, cfg.n_actions, seed=cfg.seed)
    n = len(agents)
    keep_freed_memory()  # the updates' tensors, freed and allocated again every step, stay mapped
    for step in range(cfg.steps):
        states, labels = labelled_states(buffers, cfg.ce_states_per_behavior, rng)
        others = stack.values(states)  # (n, S), no grad
        ce_total = 0.0
        for i, agent in enumerate(agents):
            ce_term = cross_entropy_term(i, states, labels, others, cfg.beta, cfg.n_actions)
            info = agent.update(
                [buffers[i].sample(cfg.batch_size, rng)],
                critic_extra_loss=ce_term if cfg.beta > 0 else None,
                critic_weight=1.0 - cfg.beta,
                update_actor=False,
            )
            ce_total += info.extra.get("ce", 0.0) / n
            stack.refresh(i)
        if log and (step + 1) % max(1, cfg.steps // 5) == 0:
            log(f"critic fine-tuning step {step + 1}/{cfg.steps}: cross-entropy {ce_total:.3f}")
    return agents


@torch.no_grad()
def id_ood_values(
    agents: list[SAC],
    buffers: list[ReplayBuffer],
    per_buffer: int = 256,
    seed: int = 0,
    temperature: float = 1.0,
) -> dict[str, float]:
    """Mean ``V_i`` on ``D_i``'s states (ID) and on the other buffers' states (OOD), averaged over ``i``.

    Also the accuracy of ``argmax_i V_i(s)`` at naming the buffer ``s`` came from, and ``softmax_own``: the
    mean probability ROAM's selection ``softmax(V(s) / temperature)`` gives that buffer's behavior (what the
    sampled choice gets right; 1/n when the values do not tell the behaviors apart).
    """
    rng = np.random.default_rng(seed)
    states, labels = labelled_states(buffers, per_buffer, rng)
    v = BehaviorStack(agents, seed=seed).values(states)  # (n, S)
    n = len(agents)
    ids = [float(v[i, labels == i].mean()) for i in range(n)]
    oods = [float(v[i, labels != i].mean()) for i in range(n)] if n > 1 else [float("nan")]
    acc = float((v.argmax(0) == labels).double().mean())
    probs = softmax_probs(v, temperature)  # (n, S), the selection's own softmax
    own = float(probs[labels.numpy(), np.arange(probs.shape[1])].mean())
    return {
        "id": float(np.mean(ids)),
        "ood": float(np.mean(oods)),
        "argmax_accuracy": acc,
        "softmax_own": own,
    }


def finetuned_dir(behaviors_dir: str | Path) -> Path:
    """Where ``steer roam pretrain`` caches the ROAM-fine-tuned critics of a behavior set."""
    return Path(behaviors_dir) / "roam_finetuned"


def roam_agents(
    bset: BehaviorSet,
    behaviors_dir: str | Path | None,
    cfg: FinetuneConfig,
    log: Callable[[str], None] | None = None,
) -> list[SAC]:
    """The ROAM-fine-tuned agents: from the cache beside the set when it was made with ``cfg``, else computed."""
    if behaviors_dir is not None:
        cache = finetuned_dir(behaviors_dir)
        if (cache / "manifest.json").is_file():
            cached = BehaviorSet.load(cache, bset.suite)
            made = cached.info.get("finetune", {})
            if made.get("beta") == cfg.beta and made.get("steps") == cfg.steps and len(cached) == len(bset):
                return [b.agent for b in cached.behaviors]
    return finetune_critics([b.agent for b in bset.behaviors], [b.buffer for b in bset.behaviors], cfg, log)


def save_finetuned(
    bset: BehaviorSet, agents: list[SAC], cfg: FinetuneConfig, out: str | Path, half: bool
) -> None:
    """Write the fine-tuned agents as a behavior set tagged with ``cfg``.

    Their buffers are the base set's, so none are stored here (:func:`roam_agents` only takes the agents).
    """
    behaviors = [
        Behavior(b.name, a, ReplayBuffer(b.buffer.obs_dim, b.buffer.act_dim, 1), b.condition)
        for b, a in zip(bset.behaviors, agents, strict=True)
    ]
    BehaviorSet(bset.suite, behaviors, {"finetune": asdict(cfg)}).save(out, half=half)
