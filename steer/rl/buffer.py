"""A numpy ring replay buffer and RLPD's symmetric prior/online sampling.

Transitions are ``(obs, act, rew, next_obs, terminal)``; ``terminal`` is 1 only for true terminations (a
fall), not for time-limit truncations, so the Bellman target still bootstraps through truncations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from steer.rl.errors import ReplayError

FIELDS = ("obs", "act", "rew", "next_obs", "terminal")


@dataclass
class Batch:
    """A sampled minibatch as float32 numpy arrays (``rew`` and ``terminal`` are ``(n,)``)."""

    obs: np.ndarray
    act: np.ndarray
    rew: np.ndarray
    next_obs: np.ndarray
    terminal: np.ndarray

    def __len__(self) -> int:
        return len(self.rew)

    @staticmethod
    def concat(batches: list[Batch]) -> Batch:
        return Batch(*(np.concatenate([getattr(b, f) for b in batches]) for f in FIELDS))


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions; once full the oldest are overwritten."""

    def __init__(self, obs_dim: int, act_dim: int, capacity: int) -> None:
        if capacity < 1:
            raise ReplayError(f"capacity must be >= 1, got {capacity}")
        self.obs_dim, self.act_dim, self.capacity = obs_dim, act_dim, capacity
        self.obs = np.zeros((capacity, obs_dim), np.float32)
        self.act = np.zeros((capacity, act_dim), np.float32)
        self.rew = np.zeros(capacity, np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), np.float32)
        self.terminal = np.zeros(capacity, np.float32)
        self.ptr = 0  # next slot to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: Any, act: Any, rew: float, next_obs: Any, terminal: bool) -> None:
        """Append one transition."""
        i = self.ptr
        self.obs[i], self.act[i], self.rew[i] = obs, act, rew
        self.next_obs[i], self.terminal[i] = next_obs, float(terminal)
        self.ptr = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def add_batch(self, batch: Batch) -> None:
        """Append many transitions (in order)."""
        if batch.obs.shape[1:] != (self.obs_dim,) or batch.act.shape[1:] != (self.act_dim,):
            raise ReplayError(
                f"batch shapes {batch.obs.shape}/{batch.act.shape} do not fit ({self.obs_dim},)/({self.act_dim},)"
            )
        n = len(batch)
        if n >= self.capacity:  # only the newest `capacity` survive
            batch = Batch(*(getattr(batch, f)[-self.capacity :] for f in FIELDS))
            n = self.capacity
        idx = (self.ptr + np.arange(n)) % self.capacity
        for f in FIELDS:
            getattr(self, f)[idx] = getattr(batch, f)
        self.ptr = int((self.ptr + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, n: int, rng: np.random.Generator) -> Batch:
        """``n`` transitions drawn uniformly with replacement.

        Raises:
            ReplayError: the buffer is empty.
        """
        if self.size == 0:
            raise ReplayError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, n)
        return self.take(idx)

    def take(self, idx: np.ndarray) -> Batch:
        """The transitions at storage indices ``idx``."""
        return Batch(self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.terminal[idx])

    def last(self, n: int) -> Batch:
        """The newest ``min(n, len)`` transitions, oldest first (ROAM keeps each behavior's last 40k)."""
        n = min(n, self.size)
        idx = (self.ptr - n + np.arange(n)) % self.capacity
        return self.take(idx)

    def all(self) -> Batch:
        """Every stored transition, oldest first."""
        return self.last(self.size)

    # -------------------------------------------------------------- persistence
    def state(self, prefix: str = "", dtype: Any = np.float32) -> tuple[dict[str, np.ndarray], dict]:
        """Tensors (the stored transitions, oldest first, as ``dtype``) and metadata for a checkpoint."""
        b = self.all()
        arrays = {f"{prefix}{f}": getattr(b, f).astype(dtype) for f in FIELDS}
        return arrays, {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "capacity": self.capacity}

    @classmethod
    def from_state(cls, arrays: dict[str, np.ndarray], meta: dict, prefix: str = "") -> ReplayBuffer:
        """Rebuild a buffer saved with :meth:`state` (same order, so :meth:`last` is preserved)."""
        buf = cls(int(meta["obs_dim"]), int(meta["act_dim"]), int(meta["capacity"]))
        try:
            batch = Batch(*(arrays[f"{prefix}{f}"].astype(np.float32) for f in FIELDS))
        except KeyError as e:
            raise ReplayError(f"buffer state lacks {e}") from e
        if len(batch):
            buf.add_batch(batch)
        return buf


def sample_symmetric(
    online: ReplayBuffer, prior: ReplayBuffer | None, n: int, rng: np.random.Generator
) -> Batch:
    """RLPD's symmetric sampling: half the batch from ``prior`` and half from ``online``.

    Falls back to whichever buffer is non-empty when the other is missing or empty.
    """
    if prior is None or len(prior) == 0:
        return online.sample(n, rng)
    if len(online) == 0:
        return prior.sample(n, rng)
    half = n // 2
    return Batch.concat([online.sample(n - half, rng), prior.sample(half, rng)])
