"""Grasp-approach anchors: the 26 non-zero directions with components in {-1, 0, 1}, and their names.

Each approach vector takes the label of its nearest anchor by cosine similarity (the STEER paper). Anchors are
named through a label map; the default one, :data:`DEFAULT_ANCHOR_NAMES`, encodes the modes the paper found:

* ``top-down``: straight down, ``(0, 0, -1)``;
* ``side``: the 8 horizontal anchors (z = 0);
* ``diagonal``: the 8 anchors tilted 45 degrees (or 55 for the corner ones) below the horizon (z = -1);
* ``from-below``: the 9 anchors with z = +1 (a gripper pointing upwards). No instruction phrase exists for it,
  so a grasp labeled ``from-below`` makes its episode skip with a reason, unless a label map renames it.

A label map is a JSON/YAML file ``{"anchors": {"0,0,-1": "top-down", ...}}`` (keys ``"x,y,z"`` of the integer
anchor); the cluster review (:mod:`relabel.cluster`) writes one with a ``clusters`` list whose ``name`` fields
the user edits, and every anchor then takes the name of the nearest named cluster centroid.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from relabel.errors import LabelMapError

#: ``(26, 3)`` integer anchors, in a fixed order (itertools.product over -1, 0, 1, skipping zero).
ANCHORS_INT: np.ndarray = np.array(
    [v for v in itertools.product((-1, 0, 1), repeat=3) if any(v)], dtype=np.int64
)
#: Unit-norm anchors, same order.
ANCHORS: np.ndarray = ANCHORS_INT / np.linalg.norm(ANCHORS_INT, axis=1, keepdims=True)


def anchor_key(v: np.ndarray | tuple[int, int, int]) -> str:
    """``"x,y,z"`` key of an integer anchor."""
    return ",".join(str(int(c)) for c in v)


ANCHOR_KEYS: tuple[str, ...] = tuple(anchor_key(v) for v in ANCHORS_INT)


def _default_name(v: np.ndarray) -> str:
    if v[2] == -1 and v[0] == 0 and v[1] == 0:
        return "top-down"
    if v[2] == 0:
        return "side"
    if v[2] == -1:
        return "diagonal"
    return "from-below"


DEFAULT_ANCHOR_NAMES: dict[str, str] = {anchor_key(v): _default_name(v) for v in ANCHORS_INT}


_ANCHORS_T: np.ndarray = np.ascontiguousarray(ANCHORS.T)
#: Rows per block of :func:`nearest_anchor` (its ``(block, 26)`` cosines, 1.7 MB, stay in cache).
_ANCHOR_CHUNK = 8192


def nearest_anchor(vectors: np.ndarray) -> np.ndarray:
    """Index into :data:`ANCHORS` of the nearest anchor by cosine for each ``(N, 3)`` vector."""
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim != 2 or v.shape[0] <= _ANCHOR_CHUNK:
        return np.argmax(v @ _ANCHORS_T, axis=1)
    # in blocks whose (block, 26) cosines stay in cache: ~7x faster than one (N, 26) matrix on 1M frames
    out = np.empty(v.shape[0], dtype=np.int64)
    for a in range(0, v.shape[0], _ANCHOR_CHUNK):
        np.argmax(v[a : a + _ANCHOR_CHUNK] @ _ANCHORS_T, axis=1, out=out[a : a + _ANCHOR_CHUNK])
    return out


class LabelMap:
    """Anchor -> approach name. ``names[i]`` is the name of ``ANCHORS[i]``."""

    def __init__(self, mapping: dict[str, str] | None = None) -> None:
        merged = dict(DEFAULT_ANCHOR_NAMES)
        for key, name in (mapping or {}).items():
            norm = anchor_key(tuple(int(c) for c in str(key).replace(" ", "").split(",")))
            if norm not in merged:
                raise LabelMapError(f"unknown anchor {key!r}; anchors are 'x,y,z' with x, y, z in -1, 0, 1")
            merged[norm] = str(name)
        self.mapping = merged
        self.names: np.ndarray = np.array([merged[k] for k in ANCHOR_KEYS], dtype=object)
        # integer code per anchor, equal for anchors of equal name: comparing per-frame names as ints is
        # what the segmentation needs, without ``np.unique`` over object arrays of strings
        self.codes: np.ndarray = np.unique(self.names.astype(str), return_inverse=True)[1].astype(np.int64)

    def label(self, vectors: np.ndarray) -> np.ndarray:
        """Approach names (object array) of ``(N, 3)`` vectors."""
        return self.names[nearest_anchor(vectors)]

    def to_dict(self) -> dict[str, Any]:
        return {"version": 1, "anchors": dict(self.mapping)}

    @classmethod
    def from_clusters(
        cls, clusters: list[dict[str, Any]], overrides: dict[str, str] | None = None
    ) -> LabelMap:
        """Each anchor takes the ``name`` of the nearest named cluster centroid (cosine)."""
        named = [c for c in clusters if c.get("name")]
        if not named:
            raise LabelMapError("label map has clusters but none is named; fill in their 'name' fields")
        cents = np.asarray([c["centroid"] for c in named], dtype=np.float64)
        cents /= np.linalg.norm(cents, axis=1, keepdims=True)
        best = np.argmax(ANCHORS @ cents.T, axis=1)
        mapping = {ANCHOR_KEYS[i]: str(named[j]["name"]) for i, j in enumerate(best)}
        mapping.update(overrides or {})
        return cls(mapping)

    @classmethod
    def load(cls, path: str | Path) -> LabelMap:
        """Read a label-map file (JSON or YAML; see the module docstring).

        Raises:
            LabelMapError: missing or malformed file.
        """
        p = Path(path)
        if not p.is_file():
            raise LabelMapError(f"label map {p} does not exist (write one with `steer relabel SRC --review`)")
        try:
            text = p.read_text()
            if p.suffix.lower() in (".yaml", ".yml"):
                import yaml

                data = yaml.safe_load(text)
            else:
                data = json.loads(text)
        except (OSError, ValueError) as exc:
            raise LabelMapError(f"cannot read label map {p}: {exc}") from exc
        if not isinstance(data, dict):
            raise LabelMapError(f"label map {p} must be a mapping with 'anchors' and/or 'clusters'")
        anchors = data.get("anchors") or {}
        if not isinstance(anchors, dict):
            raise LabelMapError(f"label map {p}: 'anchors' must map 'x,y,z' to a name")
        if data.get("clusters"):
            return cls.from_clusters(list(data["clusters"]), overrides=data.get("overrides") or {})
        return cls(anchors)
