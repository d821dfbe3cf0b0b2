"""The STEER state policy: object-centric tokens, MiniLM instruction conditioning, discretized action bins.

Modules:

- :mod:`.configuration_steer_policy`: :class:`SteerPolicyConfig`, the dataclass saved beside the weights (no
  torch);
- :mod:`.features`: observations (dataset columns or live ``TabletopEnv`` dicts) -> token features (numpy);
- :mod:`.embeddings`: the offline MiniLM instruction/name embedder with a vocabulary cache;
- :mod:`.modeling_steer_policy`: the torch model (:class:`SteerPolicyModel`) and the inference wrapper
  (:class:`SteerPolicy`, what ``steer.load_policy`` returns);
- training, what ``steer train`` runs: :mod:`.train_config` (the options, each defined once, and the
  command line and recipe files made from them), :mod:`.data` (a dataset's columns as samples),
  :mod:`.augmentation` (paraphrased, side-generalized and swapped names; balanced sampling), :mod:`.losses`,
  :mod:`.checkpoint` (warm start, resume state, log), :mod:`.plots` (the curve) and :mod:`.training` (the
  loop);
- :mod:`.threads`: LayerNorm's backward on fewer threads than the rest of a step, so more threads train the
  weights of fewer (``steer train --reduce-threads``).

Nothing here imports torch at package import time.
"""

from steer.policies.steer_policy.configuration_steer_policy import SteerPolicyConfig
from steer.policies.steer_policy.errors import (
    CheckpointError,
    PolicyError,
    TrainingConfigError,
    TrainingDataError,
    TrainingResumeError,
)

__all__ = [
    "CheckpointError",
    "PolicyError",
    "SteerPolicyConfig",
    "TrainingConfigError",
    "TrainingDataError",
    "TrainingResumeError",
]
