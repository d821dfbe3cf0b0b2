"""Rollout recording: what a session did, step by step, for the viewer and for later scoring.

Format (``format: "steer-rollout"``, ``version: 1``), one directory per rollout::

    <dir>/manifest.json   # everything but the per-step arrays
    <dir>/steps.npz       # per-step arrays, T = number of control steps recorded
    <dir>/scene_geometry.npz   # optional: the scene's visual geoms for the viewer (written by Session)

``manifest.json`` keys: ``format``, ``version``, ``created`` (ISO time), ``task``, ``planner``, ``backend``,
``scene``, ``seed``, ``control_freq``, ``objects`` (``[{"name", "kind"}]``, the order of ``object_poses``),
``program`` (source text or null), ``calls`` (one per skill call: ``index``, ``line`` (1-based program line or
null), ``primitive``, ``object``, ``arg``, ``instruction``, ``success``, ``steps``, ``start_step``,
``end_step`` (half-open range into the arrays), ``reason``), ``success`` (task result or null),
``n_steps`` and ``meta`` (free-form extras).

``steps.npz`` arrays (step ``t`` is the state *after* applying action ``t``; ``initial_*`` is before any):
``eef_pos`` (T, 3), ``eef_quat`` (T, 4, xyzw), ``gripper_qpos`` (T, 2), ``joint_pos`` (T, 7: the arm joint
angles, ``robot0_joint1`` ... ``robot0_joint7``, radians), ``object_poses`` (T, N, 7: position + xyzw), ``balls``
(T, B, 3), ``action`` (T, 7), ``call_index`` (T,) int, ``program_line`` (T,) int (-1 when not from a program),
``instruction`` (T,) unicode, ``initial_eef_pos`` (3,), ``initial_joint_pos`` (7,), ``initial_object_poses``
(N, 7). Load with ``numpy.load(path)`` (no pickle needed).

``scene_geometry.npz`` is the viewer's geometry of the scene the rollout was recorded in
(``steer.viewer.geometry.SceneGeometry.save``, zlib-compressed, ~2 MB for ``tabletop``), written by
``Session.stop_recording``: ``steer view`` reads it first, so a rollout opens on any machine without building
robosuite. Readers that do not draw the scene ignore it.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from steer_common.files import atomic_write, atomic_write_text

FORMAT = "steer-rollout"
VERSION = 1


@dataclass
class Recorder:
    """Collects per-step arrays and per-call records; :meth:`save` writes the rollout directory.

    Attributes:
        path: output directory (created on save).
        object_names: object order of ``object_poses``.
        meta: manifest fields (task, planner, backend, scene, seed, program...).
    """

    path: Path
    object_names: list[str]
    meta: dict[str, Any] = field(default_factory=dict)
    calls: list[dict[str, Any]] = field(default_factory=list)
    _rows: dict[str, list[Any]] = field(default_factory=dict)
    _initial: dict[str, np.ndarray] = field(default_factory=dict)

    def start(self, obs: dict[str, Any]) -> None:
        """Remember the state before the first recorded step."""
        self._initial = {
            "initial_eef_pos": np.asarray(obs["eef_pos"], dtype=np.float32),
            "initial_object_poses": np.stack([obs["objects"][n] for n in self.object_names]).astype(
                np.float32
            ),
            "initial_joint_pos": np.asarray(obs["joint_pos"], dtype=np.float32),
        }

    @property
    def n_steps(self) -> int:
        return len(self._rows.get("action", []))

    def add_step(
        self, obs: dict[str, Any], action: np.ndarray, call_index: int, line: int | None, instruction: str
    ) -> None:
        """Append one step's state (after ``action``)."""
        if not self._initial:
            self.start(obs)
        state = {
            "eef_pos": obs["eef_pos"],
            "eef_quat": obs["eef_quat"],
            "gripper_qpos": obs["gripper_qpos"],
            "joint_pos": obs["joint_pos"],
            "object_poses": np.stack([obs["objects"][n] for n in self.object_names]),
            "balls": np.reshape(obs["balls"], (-1, 3)),
            "action": action,
        }
        for key, value in state.items():
            self._rows.setdefault(key, []).append(np.asarray(value, dtype=np.float32))
        self._rows.setdefault("call_index", []).append(call_index)
        self._rows.setdefault("program_line", []).append(-1 if line is None else line)
        self._rows.setdefault("instruction", []).append(instruction)

    def add_call(self, call: dict[str, Any]) -> None:
        self.calls.append(call)

    def save(self, success: bool | None = None, **meta: Any) -> Path:
        """Write ``manifest.json`` and ``steps.npz`` into :attr:`path`; returns the manifest path."""
        self.meta.update(meta)
        os.makedirs(self.path, exist_ok=True)
        arrays: dict[str, np.ndarray] = dict(self._initial)
        n_obj = len(self.object_names)
        empty = {
            "eef_pos": (0, 3),
            "eef_quat": (0, 4),
            "gripper_qpos": (0, 2),
            "object_poses": (0, n_obj, 7),
            "balls": (0, 0, 3),
            "action": (0, 7),
            "joint_pos": (0, 7),
        }
        for key, shape in empty.items():
            rows = self._rows.get(key)
            arrays[key] = np.stack(rows) if rows else np.zeros(shape, dtype=np.float32)
        arrays["call_index"] = np.asarray(self._rows.get("call_index", []), dtype=np.int32)
        arrays["program_line"] = np.asarray(self._rows.get("program_line", []), dtype=np.int32)
        arrays["instruction"] = np.asarray(self._rows.get("instruction", []), dtype=np.str_)
        atomic_write(self.path / "steps.npz", lambda tmp: np.savez_compressed(tmp, **arrays), suffix=".npz")
        manifest = {
            "format": FORMAT,
            "version": VERSION,
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "task": self.meta.pop("task", None),
            "planner": self.meta.pop("planner", None),
            "backend": self.meta.pop("backend", None),
            "scene": self.meta.pop("scene", None),
            "seed": self.meta.pop("seed", None),
            "control_freq": self.meta.pop("control_freq", None),
            "objects": self.meta.pop("objects", [{"name": n} for n in self.object_names]),
            "program": self.meta.pop("program", None),
            "calls": self.calls,
            "success": success,
            "n_steps": self.n_steps,
            "meta": self.meta,
        }
        out = self.path / "manifest.json"
        atomic_write_text(out, json.dumps(manifest, indent=2, default=_json_default))
        return out


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def load_rollout(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a rollout directory: ``(manifest, arrays)``; raises ``ValueError`` if it is not one."""
    p = Path(path)
    mpath = p / "manifest.json"
    if not mpath.exists():
        raise ValueError(f"{p} is not a rollout directory (no manifest.json); record one with --record DIR")
    manifest = json.loads(mpath.read_text())
    if manifest.get("format") != FORMAT:
        raise ValueError(f"{mpath} has format {manifest.get('format')!r}, expected {FORMAT!r}")
    with np.load(p / "steps.npz") as data:
        arrays = {k: data[k] for k in data.files}
    return manifest, arrays
