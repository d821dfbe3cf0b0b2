"""Typed errors of the relabeling pipeline. Every message names the problem and the fix."""

from __future__ import annotations


class RelabelError(Exception):
    """Base class for everything ``relabel`` raises on purpose."""


class ProfileError(RelabelError):
    """A profile is malformed, unknown, or does not fit the dataset (missing feature, wrong width)."""


class SourceDatasetError(RelabelError):
    """The source dataset is missing, half-written, or has unusable signals (NaN, zero-norm rotations)."""


class OutputPathError(RelabelError):
    """The output directory is the source (or inside it), or exists and ``overwrite`` was not asked for."""


class NothingLabeledError(RelabelError):
    """Every episode was skipped; the report lists why per episode."""


class LabelMapError(RelabelError):
    """A label-map file (anchor or cluster -> approach name) is malformed."""


class ScoreError(RelabelError):
    """A ground-truth sidecar is missing or malformed."""
