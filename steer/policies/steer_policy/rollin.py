"""A trained STEER policy as the learner of the collector's roll-ins (``steer collect --rollin-policy``).

``sim_scenes.demonstrators.RollIn`` lets a learner start each primitive before the scripted expert takes
over (DAgger-style data: the expert's way back from the learner's own states). This adapter turns the
structured call the demonstrator hands it into the dense instruction the policy was trained on. It is
picklable and loads the checkpoint lazily, once per collection worker, with one torch thread.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from relabel.templates import primitive_instruction


@dataclass
class PolicyLearner:
    """``reset()`` / ``act(obs, primitive, obj, arg)`` over a ``steer train`` checkpoint.

    Attributes:
        checkpoint: the checkpoint directory (``steer.load_policy``).
    """

    checkpoint: str
    _policy: Any = field(default=None, repr=False, compare=False)

    def __getstate__(self) -> dict[str, Any]:
        return {"checkpoint": self.checkpoint, "_policy": None}  # each worker loads its own copy

    def _loaded(self) -> Any:
        if self._policy is None:
            import torch

            from steer.policies.steer_policy.modeling_steer_policy import load_policy

            torch.set_num_threads(1)  # one per collection worker, like the simulation
            self._policy = load_policy(self.checkpoint)
        return self._policy

    def reset(self) -> None:
        self._loaded().reset()

    def act(self, obs: dict, primitive: str, obj: str, arg: str | None) -> np.ndarray:
        return np.asarray(self._loaded().act(obs, primitive_instruction(primitive, obj, arg)))
