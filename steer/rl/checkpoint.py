"""Checkpoints as ``<name>.safetensors`` (tensors) + ``<name>.json`` (metadata), written atomically.

Each file is written to a temporary file in the same directory, flushed and fsynced, then moved into place
with ``os.replace``: a crash mid-write leaves the previous checkpoint intact, never a half-written one. The
JSON is written *after* the tensors and names their byte size, so a reader can tell a complete pair from a
pair interrupted between the two replaces.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from steer.rl.errors import CheckpointError
from steer_common.files import atomic_write_bytes  # also this module's public name (ROAM and the loop use it)

FORMAT_VERSION = 1


def save_checkpoint(
    directory: str | os.PathLike[str], name: str, tensors: dict[str, Any], meta: dict[str, Any]
) -> Path:
    """Save ``tensors`` (torch tensors or numpy arrays) and JSON-able ``meta`` as ``directory/name.*``.

    Returns the path of the ``.safetensors`` file.
    """
    from safetensors.numpy import save

    arrays = {}
    for k, v in tensors.items():
        a = v.detach().cpu().numpy() if hasattr(v, "detach") else np.asarray(v)
        arrays[k] = np.ascontiguousarray(a)
    blob = save(arrays)
    directory = Path(directory)
    st = directory / f"{name}.safetensors"
    atomic_write_bytes(st, blob)
    full = {"format_version": FORMAT_VERSION, "tensor_bytes": len(blob), **meta}
    atomic_write_bytes(directory / f"{name}.json", json.dumps(full, indent=1, sort_keys=True).encode())
    return st


def load_checkpoint(directory: str | os.PathLike[str], name: str) -> tuple[dict[str, np.ndarray], dict]:
    """Load ``directory/name.safetensors`` and ``.json``; returns ``(arrays, meta)``.

    Raises:
        CheckpointError: a file is missing or unreadable, the pair is inconsistent, or the format is newer.
    """
    from safetensors.numpy import load

    directory = Path(directory)
    st, js = directory / f"{name}.safetensors", directory / f"{name}.json"
    if not st.is_file() or not js.is_file():
        raise CheckpointError(f"no checkpoint {name!r} in {directory} (need {st.name} and {js.name})")
    try:
        meta = json.loads(js.read_text())
        blob = st.read_bytes()
    except (OSError, json.JSONDecodeError) as e:
        raise CheckpointError(f"cannot read checkpoint {name!r} in {directory}: {e}") from e
    if meta.get("format_version", 0) > FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {js} has format {meta['format_version']}, this code reads <= 1")
    if meta.get("tensor_bytes") not in (None, len(blob)):
        raise CheckpointError(
            f"{st} has {len(blob)} bytes but {js.name} expects {meta['tensor_bytes']} (interrupted save?)"
        )
    try:
        arrays = load(blob)
    except Exception as e:  # safetensors raises its own error types
        raise CheckpointError(f"corrupt tensors in {st}: {e}") from e
    return arrays, meta
