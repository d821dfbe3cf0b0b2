"""The tabletop scene: a Panda arm (OSC_POSE) over a table with named objects, in robosuite.

:class:`TabletopEnv` has a Gymnasium-style API: ``reset(seed=, options=)`` and ``step(action)`` return
observations with named parts (end-effector pose, gripper, each object's pose under its name, the pouring
balls, optional camera images). Objects are placed by a seeded sampler; every object can be put upright or
lying at reset, which the place-upright task needs.

Conventions: world frame with z up and the table top at ``TABLE_TOP_Z``; quaternions xyzw; the robot base
stands at x = -0.56 facing +x. The gripper's approach axis is the end-effector frame's +z and the fingers
open along its +y.
"""

from __future__ import annotations

import logging
import os
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim_scenes.errors import PlacementError, SceneError
from sim_scenes.objects import Geometry, ObjectSpec, object_geoms
from steer_common.rotations import quat_multiply, quat_to_matrix, quat_wxyz_to_xyzw, quat_xyzw_to_wxyz

TABLE_TOP_Z = 0.8
TABLE_SIZE = (0.9, 1.0, 0.05)
ROBOT_BASE_XY = np.array([-0.56, 0.0])

#: Where a lying object's top points at reset (``TabletopEnv.reset(options={"lying_top": ...})``).
LYING_TOPS: tuple[str, ...] = ("outward", "inward")

#: Reachable, uncluttered region where objects are placed (x, y ranges in world coordinates).
PLACEMENT_X = (-0.18, 0.04)
PLACEMENT_Y = (-0.24, 0.24)

BALL_RADIUS = 0.011


def default_objects() -> tuple[ObjectSpec, ...]:
    """The training tabletop: the pouring pair (a cup holding balls, a bowl), a can and a distractor block."""
    return (
        ObjectSpec("pink cup", "cup", "pink"),
        ObjectSpec("blue bowl", "bowl", "blue"),
        ObjectSpec("red can", "can", "red"),
        ObjectSpec("green block", "block", "green"),
    )


def novel_objects() -> tuple[ObjectSpec, ...]:
    """Objects never demonstrated, each needing a grasp strategy: kettle, potted plant, fruit in clutter."""
    return (
        ObjectSpec("white kettle", "kettle", "white"),
        ObjectSpec("potted plant", "potted_plant", "brown"),
        ObjectSpec("red apple", "fruit", "red"),
        ObjectSpec("green block", "block", "green"),
        ObjectSpec("yellow block", "block", "yellow"),
    )


@dataclass
class TabletopConfig:
    """Parameters of a tabletop scene.

    Attributes:
        objects: named objects on the table (names must be unique).
        n_balls: small balls that start inside the first cup (for pouring); 0 for none.
        cameras: robosuite camera names to render (``agentview``, ``frontview``, ``robot0_eye_in_hand``...).
        image_size: square image side in pixels.
        control_freq: control steps per second.
        clutter: names of objects placed close around ``clutter_center`` (a fruit among clutter).
        clutter_center: the object the clutter surrounds.
    """

    objects: tuple[ObjectSpec, ...] = field(default_factory=default_objects)
    n_balls: int = 3
    cameras: tuple[str, ...] = ()
    image_size: int = 84
    control_freq: int = 20
    clutter: tuple[str, ...] = ()
    clutter_center: str | None = None

    @property
    def objects_by_name(self) -> dict[str, ObjectSpec]:
        return {o.name: o for o in self.objects}

    def __post_init__(self) -> None:
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            raise SceneError(f"object names must be unique, got {names}")
        if self.clutter and not self.clutter_center:
            raise SceneError("clutter needs a clutter_center object to surround")
        for n in (*self.clutter, *([self.clutter_center] if self.clutter_center else [])):
            if n not in names:
                raise SceneError(f"clutter object {n!r} is not in the scene; objects: {', '.join(names)}")


def _make_robosuite_env(config: TabletopConfig):
    """Build the robosuite environment class and instance (robosuite is imported here, not at module load)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    # robosuite logs setup advice (private macro file, optional robot models) as warnings at every import.
    logging.getLogger("robosuite_logs").addFilter(lambda record: record.levelno >= logging.ERROR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SyntaxWarning)  # an escape sequence in robosuite's ASCII logo
        import robosuite
    from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
    from robosuite.models.arenas import TableArena
    from robosuite.models.objects import BallObject
    from robosuite.models.tasks import ManipulationTask

    from sim_scenes.objects import build_mujoco_object

    class _TabletopTask(ManipulationEnv):
        """robosuite task holding our objects; placement and observations are done by TabletopEnv."""

        def __init__(self, scene_config: TabletopConfig, **kwargs):
            self.scene_config = scene_config
            self.table_offset = np.array((0.0, 0.0, TABLE_TOP_Z))
            super().__init__(robots="Panda", **kwargs)

        def _load_model(self):
            super()._load_model()
            xpos = self.robots[0].robot_model.base_xpos_offset["table"](TABLE_SIZE[0])
            self.robots[0].robot_model.set_base_xpos(xpos)
            arena = TableArena(table_full_size=TABLE_SIZE, table_offset=self.table_offset)
            arena.set_origin([0, 0, 0])
            self.scene_objects = {}
            self.scene_geometry = {}
            for spec in self.scene_config.objects:
                obj, geometry = build_mujoco_object(spec)
                self.scene_objects[spec.name] = obj
                self.scene_geometry[spec.name] = geometry
            self.balls = [
                BallObject(f"ball{i}", size=[BALL_RADIUS], rgba=[0.95, 0.8, 0.1, 1], density=500.0)
                for i in range(self.scene_config.n_balls)
            ]
            self.model = ManipulationTask(
                mujoco_arena=arena,
                mujoco_robots=[r.robot_model for r in self.robots],
                mujoco_objects=[*self.scene_objects.values(), *self.balls],
            )
            self._add_ball_contacts()

        def _add_ball_contacts(self):
            # Balls roll freely inside containers: explicit contact pairs override the containers' high
            # (grip-friendly) sliding and rolling friction for ball contacts only.
            import xml.etree.ElementTree as ET

            containers = [
                o
                for n, o in self.scene_objects.items()
                if self.scene_config.objects_by_name[n].kind in ("cup", "bowl")
            ]
            for ball in self.balls:
                for bg in ball.contact_geoms:
                    for obj in containers:
                        for og in obj.contact_geoms:
                            pair = ET.Element(
                                "pair", geom1=bg, geom2=og, condim="3", friction="0.2 0.2 0.005 0.0001 0.0001"
                            )
                            self.model.contact.append(pair)

        def reward(self, action=None):
            return 0.0

    controller = robosuite.load_composite_controller_config(robot="Panda")
    cams = list(config.cameras)
    return _TabletopTask(
        config,
        controller_configs=controller,
        has_renderer=False,
        has_offscreen_renderer=bool(cams),
        use_camera_obs=bool(cams),
        camera_names=cams or "agentview",
        camera_heights=config.image_size,
        camera_widths=config.image_size,
        control_freq=config.control_freq,
        ignore_done=True,
        hard_reset=False,
        horizon=100000,
    )


class TabletopEnv:
    """A Panda tabletop with named objects, seeded placement and named observations.

    Example::

        env = TabletopEnv()
        obs = env.reset(seed=0)
        obs, reward, terminated, truncated, info = env.step(np.zeros(7))
        obs["objects"]["pink cup"]  # (7,) position + xyzw quaternion

    Actions are 7 values in [-1, 1]: end-effector translation delta (x, y, z; 1 = 5 cm), rotation delta as
    axis-angle in the world frame (1 = 0.5 rad), gripper (-1 open, +1 close).
    """

    def __init__(self, config: TabletopConfig | None = None):
        self.config = config or TabletopConfig()
        self._env = _make_robosuite_env(self.config)
        self.sim = self._env.sim
        self.geometry: dict[str, Geometry] = {s.name: object_geoms(s)[1] for s in self.config.objects}
        self.specs: dict[str, ObjectSpec] = {s.name: s for s in self.config.objects}
        self._rng = np.random.default_rng(0)
        self._setup_ids()
        self.touched: dict[str, set[str]] = {}
        self.initial_poses: dict[str, np.ndarray] = {}
        self.last_obs: dict[str, Any] | None = None
        self.steps = 0

    # ----------------------------------------------------------------------------------------------------
    @property
    def object_names(self) -> list[str]:
        return [s.name for s in self.config.objects]

    def _setup_ids(self) -> None:
        model = self.sim.model
        env = self._env
        self._body_ids = {n: model.body_name2id(o.root_body) for n, o in env.scene_objects.items()}
        self._joint_names = {n: o.joints[0] for n, o in env.scene_objects.items()}
        self._ball_body_ids = [model.body_name2id(b.root_body) for b in env.balls]
        self._ball_joint_names = [b.joints[0] for b in env.balls]
        # Map every geom to the object it belongs to, and collect the gripper's geoms (for touch tracking).
        self._geom_owner: dict[int, tuple[str, str]] = {}
        for n, o in env.scene_objects.items():
            for gname in o.contact_geoms + o.visual_geoms:
                gid = model.geom_name2id(gname)
                self._geom_owner[gid] = (n, gname[len(o.naming_prefix) :])
        gripper = env.robots[0].gripper["right"]
        finger_geoms = [g for g in gripper.contact_geoms]
        self._gripper_geom_ids = {model.geom_name2id(g) for g in finger_geoms}
        self._finger_pad_ids = {
            side: {model.geom_name2id(g) for g in gripper.important_geoms[side]}
            for side in ("left_fingerpad", "right_fingerpad")
        }

    # ----------------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None) -> dict[str, Any]:
        """Reset the robot and place every object; returns the first observation.

        Options:
            lying: names of objects to lay on their side.
            lying_top: where a lying object's top points: ``outward`` (away from the robot's midline, the
                default) or ``inward`` (towards it).
            positions: ``{name: (x, y)}`` to pin objects instead of sampling them.
        """
        options = options or {}
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        lying = set(options.get("lying", ()))
        unknown = lying - set(self.object_names)
        if unknown:
            raise SceneError(
                f"unknown objects {sorted(unknown)}; scene objects: {', '.join(self.object_names)}"
            )
        lying_top = options.get("lying_top", "outward")
        if lying_top not in LYING_TOPS:
            raise SceneError(f"unknown lying_top {lying_top!r}; valid: {', '.join(LYING_TOPS)}")
        self._env.reset()
        layout = self._sample_layout(lying, options.get("positions", {}), inward=lying_top == "inward")
        for name, (pos, quat_wxyz) in layout.items():
            self.sim.data.set_joint_qpos(self._joint_names[name], np.concatenate([pos, quat_wxyz]))
        self._place_balls(layout)
        self.sim.forward()
        # Let contacts settle with the arm still.
        for _ in range(5):
            self._env.step(np.array([0, 0, 0, 0, 0, 0, -1.0]))
        self.touched = {n: set() for n in self.object_names}
        self.steps = 0
        obs = self._observe()
        self.initial_poses = {n: p.copy() for n, p in obs["objects"].items()}
        self.last_obs = obs
        return obs

    def step(self, action: np.ndarray) -> tuple[dict[str, Any], float, bool, bool, dict]:
        """Apply one control action; returns ``(obs, reward, terminated, truncated, info)``."""
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        if action.shape != (7,):
            raise SceneError(f"action must have shape (7,), got {action.shape}")
        self._env.step(action)
        self._track_touches()
        self.steps += 1
        obs = self._observe()
        self.last_obs = obs
        return obs, 0.0, False, False, {}

    def close(self) -> None:
        self._env.close()

    # ----------------------------------------------------------------------------------------------------
    def _sample_layout(
        self, lying: set[str], pinned: dict, inward: bool = False
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Rejection-sample non-overlapping positions; clutter goes in a ring around its centre object.

        ``inward``: lying objects point their top towards the robot's midline instead of away from it.
        """
        rng = self._rng
        placed: dict[str, tuple[np.ndarray, float]] = {}
        layout = {}
        order = self.object_names
        if self.config.clutter_center:  # place the centre first so its clutter can ring it
            order = [self.config.clutter_center] + [n for n in order if n != self.config.clutter_center]
        for name in order:
            geom = self.geometry[name]
            spec = self.specs[name]
            footprint = (
                (geom.height / 2 + 0.01)
                if name in lying
                else geom.radius + (0.03 if spec.kind == "kettle" else 0.0)
            )
            for _attempt in range(500):
                if name in pinned:
                    xy = np.asarray(pinned[name], dtype=float)
                elif name in self.config.clutter and self.config.clutter_center in placed:
                    c, _ = placed[self.config.clutter_center]
                    ang = rng.uniform(0, 2 * np.pi)
                    xy = c + rng.uniform(0.075, 0.09) * np.array([np.cos(ang), np.sin(ang)])
                else:
                    xy = np.array([rng.uniform(*PLACEMENT_X), rng.uniform(*PLACEMENT_Y)])
                margin = 0.005 if name in self.config.clutter else 0.06
                if name in pinned or all(
                    np.linalg.norm(xy - p) > footprint + r + margin for p, r in placed.values()
                ):
                    break
            else:
                raise PlacementError(
                    f"could not place {name!r} without overlap in 500 tries; try another seed, or use fewer or "
                    "smaller objects"
                )
            placed[name] = (xy, footprint)
            yaw = rng.uniform(-np.pi, np.pi)
            if name in lying:
                # Lay it down with its top pointing across the workspace, away from the robot's midline (or
                # towards it), so that standing it up from a top-down grasp ends in a side grasp the arm can
                # reach (see sim_scenes.scripted).
                radial = np.arctan2(xy[1] - ROBOT_BASE_XY[1], xy[0] - ROBOT_BASE_XY[0])
                outward = radial + (np.pi / 2 if xy[1] >= ROBOT_BASE_XY[1] else -np.pi / 2)
                q = _quat_wxyz_lying(outward + (np.pi if inward else 0.0) + rng.uniform(-0.3, 0.3))
                z = TABLE_TOP_Z + geom.radius
            else:
                if spec.kind == "kettle":
                    yaw = rng.uniform(-0.6, 0.6)  # handle roughly across the robot's view
                q = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
                z = TABLE_TOP_Z + geom.height / 2 + 0.001
            layout[name] = (np.array([xy[0], xy[1], z]), q)
        return layout

    def _place_balls(self, layout) -> None:
        if not self._ball_joint_names:
            return
        cups = [n for n in self.object_names if self.specs[n].kind == "cup"]
        if not cups:
            raise SceneError("balls need a cup in the scene; set n_balls=0 or add a cup")
        pos, q = layout[cups[0]]
        base = pos - quat_to_matrix(quat_wxyz_to_xyzw(q))[:, 2] * self.geometry[cups[0]].height / 2
        axis = quat_to_matrix(quat_wxyz_to_xyzw(q))[:, 2]
        for i, jn in enumerate(self._ball_joint_names):
            off = 0.012 + 2.2 * BALL_RADIUS * i
            p = base + axis * (off + BALL_RADIUS)
            if abs(axis[2]) > 0.7:  # upright cup: stack balls with a small horizontal jitter
                p[:2] += self._rng.uniform(-0.006, 0.006, 2)
            self.sim.data.set_joint_qpos(jn, np.concatenate([p, [1, 0, 0, 0]]))

    def _track_touches(self) -> None:
        data = self.sim.data
        for i in range(data.ncon):
            c = data.contact[i]
            g1, g2 = c.geom1, c.geom2
            if g1 in self._gripper_geom_ids and g2 in self._geom_owner:
                name, part = self._geom_owner[g2]
            elif g2 in self._gripper_geom_ids and g1 in self._geom_owner:
                name, part = self._geom_owner[g1]
            else:
                continue
            self.touched[name].add(part)

    # ----------------------------------------------------------------------------------------------------
    def object_pose(self, name: str) -> np.ndarray:
        """``(7,)`` position and xyzw quaternion of object ``name``'s body (its centre)."""
        if name not in self._body_ids:
            raise SceneError(f"unknown object {name!r}; scene objects: {', '.join(self.object_names)}")
        bid = self._body_ids[name]
        return np.concatenate(
            [self.sim.data.body_xpos[bid], quat_wxyz_to_xyzw(self.sim.data.body_xquat[bid])]
        )

    def is_grasped(self, name: str) -> bool:
        """Both finger pads touch object ``name``."""
        data = self.sim.data
        hits = {"left_fingerpad": False, "right_fingerpad": False}
        for i in range(data.ncon):
            c = data.contact[i]
            for a, b in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                owner = self._geom_owner.get(b)
                if owner and owner[0] == name:
                    for side, ids in self._finger_pad_ids.items():
                        if a in ids:
                            hits[side] = True
        return all(hits.values())

    def ball_positions(self) -> np.ndarray:
        return np.array([self.sim.data.body_xpos[b] for b in self._ball_body_ids]).reshape(-1, 3)

    def _observe(self) -> dict[str, Any]:
        raw = self._env._get_observations(force_update=True)
        obs: dict[str, Any] = {
            "eef_pos": np.asarray(raw["robot0_eef_pos"], dtype=np.float64),
            "eef_quat": np.asarray(raw["robot0_eef_quat"], dtype=np.float64),
            "gripper_qpos": np.asarray(raw["robot0_gripper_qpos"], dtype=np.float64),
            "joint_pos": np.asarray(raw["robot0_joint_pos"], dtype=np.float64),
            "objects": {n: self.object_pose(n) for n in self.object_names},
            "balls": self.ball_positions(),
        }
        images = {}
        for cam in self.config.cameras:
            img = raw.get(f"{cam}_image")
            if img is not None:
                images[cam] = np.ascontiguousarray(img[::-1])  # robosuite renders upside down
        obs["images"] = images
        return obs

    def render(self, camera: str = "agentview", size: int = 256) -> np.ndarray:
        """Render an RGB image (H, W, 3 uint8) from ``camera`` (needs an offscreen renderer: EGL or OSMesa)."""
        img = self.sim.render(camera_name=camera, width=size, height=size)
        return np.ascontiguousarray(img[::-1])


def _quat_wxyz_lying(direction_yaw: float) -> np.ndarray:
    """Quaternion (wxyz) that turns the object's +z (its top) to the horizontal direction ``direction_yaw``."""
    # First pitch +90 deg about y (z -> x), then yaw about world z.
    qy = np.array([0, np.sin(np.pi / 4), 0, np.cos(np.pi / 4)])  # xyzw
    qz = np.array([0, 0, np.sin(direction_yaw / 2), np.cos(direction_yaw / 2)])
    return quat_xyzw_to_wxyz(quat_multiply(qz, qy))


#: Named scene presets for ``steer collect --scene`` and the evaluation suites.
SCENE_NAMES: tuple[str, ...] = ("tabletop", "tabletop_novel")


def scene_config(name: str, **overrides: Any) -> TabletopConfig:
    """The preset scene ``name`` (``tabletop`` or ``tabletop_novel``) with field overrides."""
    presets = {
        "tabletop": lambda: TabletopConfig(),
        "tabletop_novel": lambda: TabletopConfig(
            objects=novel_objects(),
            n_balls=0,
            clutter=("green block", "yellow block"),
            clutter_center="red apple",
        ),
    }
    if name not in presets:
        raise SceneError(f"unknown scene {name!r}; valid scenes: {', '.join(presets)}")
    config = presets[name]()
    for key, value in overrides.items():
        setattr(config, key, value)
    return config
