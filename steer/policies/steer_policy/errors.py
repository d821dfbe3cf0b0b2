"""Typed exceptions of the STEER policy (training, checkpoints, inference)."""

from __future__ import annotations

import steer_common.errors


class PolicyError(Exception):
    """Base class of every error the STEER policy raises."""


class CheckpointError(PolicyError, steer_common.errors.CheckpointError):
    """A checkpoint directory is missing, incomplete, corrupt or from an incompatible version."""


class TrainingDataError(PolicyError):
    """The training dataset cannot be used (missing columns, no episodes, no original task for baseline)."""


class TrainingResumeError(PolicyError):
    """``--resume`` was asked for, but the saved run does not match the requested one."""


class ObservationError(PolicyError):
    """An observation passed to the policy lacks a part the policy needs (e.g. ``eef_pos``)."""


class TrainingConfigError(PolicyError):
    """A training option is out of its range or does not fit (e.g. ``balance`` outside [0, 1]); the message
    starts with the option's name (``steer train`` spells it as its flag)."""
