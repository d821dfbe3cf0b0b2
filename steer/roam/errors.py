"""Typed exceptions of ROAM (prior behaviors, deployment, benchmarks)."""

from __future__ import annotations

from steer.rl.errors import RLError


class RoamError(RLError):
    """Base class of every error :mod:`steer.roam` raises."""


class BehaviorSetError(RoamError):
    """A behavior directory is missing, incomplete, or does not match the requested suite."""


class ReportError(RoamError):
    """Bench reports that cannot be read, combined or plotted (not a report, settings that differ)."""
