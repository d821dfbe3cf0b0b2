"""steer: language-steerable robot skills (the ``steer`` CLI, the STEER policy, the viewer).

Importing ``steer`` is light: torch loads only when a policy is loaded or trained.

``steer.load_policy(path)`` loads a checkpoint directory written by ``steer train`` and returns a
:class:`steer.policies.steer_policy.modeling_steer_policy.SteerPolicy` with ``reset()``,
``act(obs, instruction) -> (7,) action`` and ``done(obs, instruction) -> bool`` (the skill API's policy backend
contract). :data:`DEFAULT_POLICY` and :data:`DEFAULT_BASELINE` are the shipped checkpoints (model card:
``steer/assets/policies/README.md``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

#: The shipped STEER checkpoint (dense labels) and the RT-1-style baseline trained on the same frames.
DEFAULT_POLICY = Path(__file__).resolve().parent / "assets" / "policies" / "steer"
DEFAULT_BASELINE = Path(__file__).resolve().parent / "assets" / "policies" / "rt1_baseline"


def load_policy(path: str | os.PathLike[str]) -> Any:
    """Load a trained STEER policy (lazy wrapper: imports torch on first call).

    Args:
        path: checkpoint directory from ``steer train``.

    Raises:
        steer.policies.steer_policy.errors.CheckpointError: the directory is not a usable checkpoint.
    """
    from steer.policies.steer_policy.modeling_steer_policy import load_policy as _load

    return _load(path)


__all__ = ["DEFAULT_BASELINE", "DEFAULT_POLICY", "load_policy"]
