"""Typed exceptions of the RL learner."""

from __future__ import annotations

import steer_common.errors


class RLError(Exception):
    """Base class of every error :mod:`steer.rl` raises."""


class ConfigError(RLError, ValueError):
    """A learner or buffer configuration is inconsistent (e.g. a min-subset larger than the ensemble)."""


class ReplayError(RLError):
    """A replay buffer was asked for something it cannot give (sampling when empty, wrong shapes)."""


class CheckpointError(RLError, steer_common.errors.CheckpointError):
    """A checkpoint is missing, incomplete, corrupt, or was written for different shapes or versions."""
