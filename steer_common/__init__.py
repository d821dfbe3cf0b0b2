"""Shared low-level helpers: rotations and dataset I/O.

This package imports none of the project's other packages, so every layer (sim_scenes, relabel, steer,
skills_api) may depend on it.
"""

from steer_common.errors import SteerCommonError

__all__ = ["SteerCommonError"]
