"""A training run's files beside the inference checkpoint: the warm start it came from, the resumable state
and the summary log.

Every ``save_every`` steps the checkpoint directory gets the inference files
(:func:`.modeling_steer_policy.save_pretrained`) and one ``train_state.pt`` with model, optimizer, RNG states
and history, each written to a temporary file and moved into place. A resumed run checks that it is the saved
one (:meth:`.train_config.TrainConfig.identity`) and continues to the result of one never interrupted.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from steer.policies.steer_policy.configuration_steer_policy import RETIRED_FIELDS
from steer.policies.steer_policy.errors import TrainingConfigError, TrainingResumeError
from steer.policies.steer_policy.train_config import TrainConfig
from steer_common.files import atomic_write

TRAIN_STATE_FILE = "train_state.pt"
CURVE_FILE = "training_curve.png"
LOG_FILE = "train_log.json"


def load_init(cfg: TrainConfig) -> tuple[Any, dict[str, Any]]:
    """The warm start's model (:attr:`TrainConfig.init`), checked against the run's options, and its cached
    instruction embeddings (saved on with the run's, so that its instructions need no MiniLM either).

    Raises:
        TrainingConfigError: no checkpoint there, or one whose labels or features differ from the run's.
    """
    from steer.policies.steer_policy.errors import CheckpointError
    from steer.policies.steer_policy.modeling_steer_policy import load_pretrained

    try:
        model, vocabulary = load_pretrained(cfg.init)
    except CheckpointError as exc:
        raise TrainingConfigError(f"init: {exc}") from None
    have = model.config
    diff = [
        f"{name} {getattr(have, name)!r} (the run has {getattr(cfg, name)!r})"
        for name in ("labels", "midline_y")
        if getattr(have, name) != getattr(cfg, name)
    ]
    if diff:
        raise TrainingConfigError(
            f"init: {cfg.init} was trained with {', '.join(diff)}; pass the same options or train from scratch"
        )
    return model, vocabulary


def init_lineage(cfg: TrainConfig) -> dict[str, Any]:
    """For a warm start, the steps and wall-clock seconds that produced its starting checkpoint (from that
    checkpoint's own ``train_log.json``, its own starts included), so the log says what the weights cost in
    all; empty for a run from scratch or a start whose log is missing."""
    if cfg.init is None:
        return {}
    try:
        record = json.loads((Path(cfg.init) / LOG_FILE).read_text())
        steps = int(record["steps"]) + int(record.get("init_steps", 0))
        seconds = float(record["seconds"]) + float(record.get("init_seconds", 0.0))
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    return {"init_steps": steps, "init_seconds": seconds}


def save_state(out: Path, state: dict[str, Any]) -> None:
    """Write ``train_state.pt`` atomically."""
    import torch

    atomic_write(out / TRAIN_STATE_FILE, lambda p: torch.save(state, p))


def load_state(out: Path, identity: dict[str, Any], resume: bool) -> dict[str, Any] | None:
    """The saved state to resume (None for a fresh run), checked to be this run's.

    Raises:
        TrainingResumeError: ``resume`` without a saved state, a saved state of other options, or a saved
            state without ``resume``.
    """
    import torch

    path = out / TRAIN_STATE_FILE
    if not resume:
        if path.exists():
            raise TrainingResumeError(
                f"{out} already holds a training run; pass --resume or choose a new --out"
            )
        return None
    if not path.is_file():
        raise TrainingResumeError(f"--resume: {path} does not exist; start without --resume")
    saved = torch.load(path, weights_only=True)
    policy = saved["identity"].get("policy", {})  # runs saved before options retired: at their one value
    retired = {k for k, v in policy.items() if k in RETIRED_FIELDS and v == RETIRED_FIELDS[k]}
    saved["identity"]["policy"] = {k: v for k, v in policy.items() if k not in retired}
    if saved["identity"] != identity:
        keys = set(identity) | set(saved["identity"])  # an option given to one run only is a difference
        diff = sorted(k for k in keys if saved["identity"].get(k) != identity.get(k))
        raise TrainingResumeError(
            f"--resume: {out} was trained with different settings ({', '.join(diff)}); "
            "use the same options or a new --out"
        )
    return saved


def write_log(out: Path, summary: dict[str, Any]) -> None:
    """Write ``train_log.json`` atomically."""
    atomic_write(out / LOG_FILE, lambda p: Path(p).write_text(json.dumps(summary, indent=2)))
