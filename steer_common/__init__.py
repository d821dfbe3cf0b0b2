"""Shared low-level helpers: rotations, dataset I/O, the machine a benchmark ran on, and the allocator setting
that training loops share (:func:`steer_common.memory.keep_freed_memory`).

This package imports none of the project's other packages, so every layer (sim_scenes, relabel, steer,
skills_api) may depend on it.
"""

from steer_common.errors import CheckpointError, DatasetIOError, SteerCommonError
from steer_common.files import atomic_write, atomic_write_bytes, atomic_write_text, slug

__all__ = [
    "CheckpointError",
    "DatasetIOError",
    "SteerCommonError",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "slug",
]
