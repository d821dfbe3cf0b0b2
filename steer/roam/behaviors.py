"""A set of prior behaviors (policy + critic ensemble + the behavior's last transitions ``D_i``) on disk.

Layout of a behavior directory (written by ``steer roam pretrain`` and shipped under ``steer/assets/roam``)::

    manifest.json                 suite, behavior names and conditions, budgets, the reproducing command
    <k>.safetensors / <k>.json    behavior k: actor, critic, target critic, temperature, and its buffer D_k
                                  (tensors prefixed ``buf.``), optionally stored as float16 to stay small

Behaviors are ordinary :class:`~steer.rl.sac.SAC` agents; loading gives fresh optimizers (the deployment's
online fine-tuning starts its own Adam moments, as a new RLPD run on prior data would).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from steer.rl.buffer import ReplayBuffer
from steer.rl.checkpoint import atomic_write_bytes, load_checkpoint, save_checkpoint
from steer.rl.errors import CheckpointError
from steer.rl.sac import SAC, SACConfig
from steer.roam.errors import BehaviorSetError

ASSETS = Path(__file__).resolve().parent.parent / "assets" / "roam"


@dataclass
class Behavior:
    """One prior behavior: its name, the condition it was trained under, its agent and its data ``D_i``."""

    name: str
    agent: SAC
    buffer: ReplayBuffer
    condition: str = ""


@dataclass
class BehaviorSet:
    """The behaviors of one suite, in the suite's prior order."""

    suite: str
    behaviors: list[Behavior]
    info: dict[str, Any] = field(default_factory=dict)
    walking: Behavior | None = None  # the base walking policy (the "walking" and "rlpd" baselines start here)

    def __len__(self) -> int:
        return len(self.behaviors)

    def __getitem__(self, i: int) -> Behavior:
        return self.behaviors[i]

    @property
    def names(self) -> list[str]:
        return [b.name for b in self.behaviors]

    @property
    def spring_reference(self) -> str:
        """Where stiff joints pulled while these behaviors trained (``QuadrupedConfig.spring_reference``).

        Sets saved before the manifest recorded it trained with springs toward the standing pose.
        """
        return str(self.info.get("spring_reference", "stand"))

    @property
    def setup(self) -> str:
        """The quadruped set-up these behaviors trained on (``QuadrupedConfig.setup``).

        Sets saved before the manifest recorded it trained on the project's first set-up.
        """
        return str(self.info.get("setup", "project"))

    def save(self, directory: str | Path, half: bool = False, keep: int | None = None) -> Path:
        """Write the set.

        ``half`` makes it small for shipping: tensors as float16 (loaded back as float32), no target critics
        (they restart equal to the critics). ``keep`` stores only each buffer's newest ``keep`` transitions.
        """
        directory = Path(directory)
        named = [(str(k), b) for k, b in enumerate(self.behaviors)]
        if self.walking is not None:
            named.append(("walking", self.walking))
        for k, b in named:
            state = b.agent.state_tensors(optimizers=False, target=not half)
            tensors = {n: v.detach().float() for n, v in state.items()}
            buffer = b.buffer
            if keep is not None and keep < len(buffer):
                buffer = ReplayBuffer(buffer.obs_dim, buffer.act_dim, keep)
                buffer.add_batch(b.buffer.last(keep))
            arrays, bmeta = buffer.state(prefix="buf.", dtype=np.float16 if half else np.float32)
            if half:
                tensors = {n: v.half() for n, v in tensors.items()}
            meta = {**b.agent.meta(), "buffer": bmeta, "name": b.name, "condition": b.condition}
            save_checkpoint(directory, k, {**tensors, **arrays}, meta)
        manifest = {
            "suite": self.suite,
            "names": self.names,
            "walking": self.walking is not None,
            **self.info,
        }
        atomic_write_bytes(directory / "manifest.json", json.dumps(manifest, indent=1).encode())
        return directory

    @classmethod
    def load(cls, directory: str | Path, suite: str | None = None) -> BehaviorSet:
        """Load a set saved with :meth:`save`.

        Raises:
            BehaviorSetError: no manifest, a behavior file is missing or broken, or the suite differs.
        """
        directory = Path(directory)
        path = directory / "manifest.json"
        if not path.is_file():
            raise BehaviorSetError(
                f"{directory} holds no behavior set (no manifest.json); run `steer roam pretrain`"
            )
        manifest = json.loads(path.read_text())
        if suite is not None and manifest.get("suite") != suite:
            raise BehaviorSetError(f"{directory} holds the {manifest.get('suite')!r} suite, not {suite!r}")
        behaviors = []
        keys = [(str(k), name) for k, name in enumerate(manifest["names"])]
        if manifest.get("walking"):
            keys.append(("walking", "walking"))
        for k, name in keys:
            try:
                arrays, meta = load_checkpoint(directory, k)
                arrays = {n: v.astype(np.float32) if v.dtype == np.float16 else v for n, v in arrays.items()}
                seed = len(behaviors)
                agent = SAC(
                    int(meta["obs_dim"]), int(meta["act_dim"]), SACConfig(**meta["config"]), seed=seed
                )
                agent.load_tensors({n: v for n, v in arrays.items() if not n.startswith("buf.")})
                buffer = ReplayBuffer.from_state(arrays, meta["buffer"], prefix="buf.")
            except (CheckpointError, KeyError, TypeError) as e:
                raise BehaviorSetError(f"behavior {k} ({name}) in {directory}: {e}") from e
            behaviors.append(Behavior(name, agent, buffer, meta.get("condition", "")))
        walking = behaviors.pop() if manifest.get("walking") else None
        info = {k: v for k, v in manifest.items() if k not in ("suite", "names", "walking")}
        return cls(manifest["suite"], behaviors, info, walking)


def default_dir(suite: str) -> Path:
    """Where the shipped behaviors of ``suite`` live."""
    return ASSETS / suite
