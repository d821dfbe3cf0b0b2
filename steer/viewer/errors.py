"""Typed errors of the viewer. Every message names the problem and what to do about it."""

from __future__ import annotations


class ViewerError(Exception):
    """Base class for everything :mod:`steer.viewer` raises on purpose."""


class EpisodeFormatError(ViewerError):
    """The path is neither a ``steer-rollout`` directory nor a LeRobot v3 dataset, or it is malformed."""


class EpisodeNotFoundError(ViewerError):
    """The requested episode index is not in the dataset (the message lists the valid range)."""


class SceneGeometryError(ViewerError):
    """The scene model could not be built or read (unknown scene, robosuite/MuJoCo failure)."""


class ExportError(ViewerError):
    """A ``.viser`` export could not be written (bad suffix, unwritable path)."""
