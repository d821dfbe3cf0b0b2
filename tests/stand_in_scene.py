"""A stand-in for :class:`~sim_scenes.tabletop.TabletopEnv`: just what the checkers read, set by hand."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from sim_scenes.tabletop import TABLE_TOP_Z
from steer_common.rotations import axis_angle_to_matrix, matrix_to_quat

H, R = 0.12, 0.04  # the cup's height and radius: distinct, so a rule that mixes them up shows
UPRIGHT_Z = TABLE_TOP_Z + H / 2
LYING_Z = TABLE_TOP_Z + R


def _quat_tilted(deg: float, axis: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> np.ndarray:
    return matrix_to_quat(axis_angle_to_matrix(np.deg2rad(deg) * np.asarray(axis)))


@dataclass
class FakeScene:
    """What the checkers read from a :class:`~sim_scenes.tabletop.TabletopEnv`, set by hand."""

    poses: dict[str, np.ndarray] = field(default_factory=dict)
    geometry: dict[str, SimpleNamespace] = field(default_factory=dict)
    grasped: set[str] = field(default_factory=set)
    balls: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    eef: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.5]))
    initial_poses: dict[str, np.ndarray] = field(default_factory=dict)
    specs: dict[str, SimpleNamespace] = field(default_factory=dict)

    def put(
        self,
        name: str,
        xyz,
        tilt_deg: float = 0.0,
        axis=(1.0, 0.0, 0.0),
        radius: float = R,
        kind: str = "cup",
    ) -> None:
        self.geometry.setdefault(name, SimpleNamespace(height=H, radius=radius))
        self.specs.setdefault(name, SimpleNamespace(kind=kind))
        self.poses[name] = np.concatenate([np.asarray(xyz, float), _quat_tilted(tilt_deg, axis)])
        self.initial_poses.setdefault(name, self.poses[name].copy())

    def object_pose(self, name: str) -> np.ndarray:
        return self.poses[name].copy()

    def is_grasped(self, name: str) -> bool:
        return name in self.grasped

    def ball_positions(self) -> np.ndarray:
        return self.balls

    @property
    def last_obs(self) -> dict:
        return {"eef_pos": self.eef, "objects": self.poses}
