"""Success and state checks on a :class:`~sim_scenes.tabletop.TabletopEnv` (from simulator state, not learned).

Each task kind has one checker; they read the live simulation, so call them right after the last step.
"""

from __future__ import annotations

import numpy as np

from sim_scenes.scripted import pour_spot
from sim_scenes.tabletop import TABLE_TOP_Z, TabletopEnv
from steer_common.rotations import quat_to_matrix

UPRIGHT_COS = np.cos(np.deg2rad(25))
LYING_COS = np.cos(np.deg2rad(60))


def up_axis(env: TabletopEnv, name: str) -> np.ndarray:
    return quat_to_matrix(env.object_pose(name)[3:])[:, 2]


def is_upright(env: TabletopEnv, name: str) -> bool:
    """The object's up axis is within 25 degrees of vertical."""
    return bool(up_axis(env, name)[2] > UPRIGHT_COS)


def is_lying(env: TabletopEnv, name: str) -> bool:
    """The object's up axis is within 30 degrees of horizontal."""
    return bool(abs(up_axis(env, name)[2]) < LYING_COS)


def on_table(env: TabletopEnv, name: str, tol: float = 0.02) -> bool:
    """Resting on the table: its centre is at its resting height (upright or lying) and it is not held."""
    geom = env.geometry[name]
    z = env.object_pose(name)[2]
    rest = TABLE_TOP_Z + (geom.height / 2 if is_upright(env, name) else geom.radius)
    return bool(abs(z - rest) < tol and not env.is_grasped(name))


def lifted(env: TabletopEnv, name: str, min_height: float = 0.05) -> bool:
    """Held in the gripper at least ``min_height`` above where it started."""
    z0 = env.initial_poses[name][2]
    return bool(env.is_grasped(name) and env.object_pose(name)[2] - z0 > min_height)


def footprint_gap(env: TabletopEnv, name: str, other: str) -> float:
    """The gap between the two objects' footprints on the table (metres; negative where they overlap)."""
    d = np.linalg.norm(env.object_pose(name)[:2] - env.object_pose(other)[:2])
    return float(d - env.geometry[name].radius - env.geometry[other].radius)


def near(env: TabletopEnv, name: str, other: str, max_gap: float = 0.10) -> bool:
    """The gap between the two objects' footprints is at most ``max_gap`` metres."""
    return footprint_gap(env, name, other) < max_gap


#: How far (m) a held object's centre may hang from the spot over another that :func:`over` accepts: the
#: demonstrator's pour offset (``scripted.POUR_REACH``, 7 cm) and the other's radius both fit within it.
OVER_RADIUS = 0.12


def over(env: TabletopEnv, name: str, other: str, radius: float = OVER_RADIUS) -> bool:
    """``name`` is held above ``other``: grasped, its bottom higher than ``other``'s top, its centre within
    ``radius`` of ``other``'s in the ground plane."""
    if not env.is_grasped(name):
        return False
    p, q = env.object_pose(name)[:3], env.object_pose(other)[:3]
    bottom = p[2] - env.geometry[name].height / 2
    top = q[2] + env.geometry[other].height / 2
    return bool(bottom > top and np.linalg.norm(p[:2] - q[:2]) < radius)


def balls_in(env: TabletopEnv, container: str) -> int:
    """How many balls are inside the container's cylinder (a cup or a bowl), in its own frame."""
    pose = env.object_pose(container)
    rot = quat_to_matrix(pose[3:])
    geom = env.geometry[container]
    local = (env.ball_positions() - pose[:3]) @ rot  # ball positions in the cup frame
    inside = (np.linalg.norm(local[:, :2], axis=1) < geom.radius) & (np.abs(local[:, 2]) < geom.height / 2)
    return int(inside.sum())


def poured(env: TabletopEnv, cup: str) -> bool:
    """The cup emptied and standing: no ball left in it and upright on the table (however it got there)."""
    return balls_in(env, cup) == 0 and is_upright(env, cup) and on_table(env, cup)


def lying_on_table(env: TabletopEnv, name: str, tol: float = 0.02) -> bool:
    """On its side at the table: lying, its centre at its lying resting height (held or not)."""
    rest = TABLE_TOP_Z + env.geometry[name].radius
    return bool(is_lying(env, name) and abs(env.object_pose(name)[2] - rest) < tol)


#: A pour "into the bowl" needs at least this share of the balls in the bowl.
INTO_BOWL_SHARE = 0.75
#: Consecutive resting steps after a carry that make a put-down (not a grasp's contact flicker).
PUT_DOWN_STEPS = 5


class PourJudge:
    """Scores a pour the way the STEER paper does, watching it step by step.

    The paper (thesis ch. 8) counts a pour as a full success only if the cup is poured out and set back
    upright without being knocked over; emptying it by knocking it onto the table and standing it up again is
    half a success, "since knocking the cup onto the table is not a desirable pouring motion". Here a pour
    is *clean* when, from the reset to the end, the cup never lay on the table on its side
    (:func:`lying_on_table`) and, between the first time it was carried (held off the table) and its final
    place, it was never set down (resting released on the table for :data:`PUT_DOWN_STEPS` steps, then
    carried again). :meth:`score` then gives

    - ``full``: :func:`poured` and clean; ``half``: :func:`poured` but not clean; ``credit`` 1, 0.5 or 0;
    - with a bowl, ``into_bowl``: at least :data:`INTO_BOWL_SHARE` of the balls in the bowl, the cup upright
      on the table, and clean.

    Build it after the reset; call it once per control step with the environment.

    Args:
        cup: the cup poured from.
        bowl: the container poured into, or None.
    """

    def __init__(self, cup: str, bowl: str | None = None):
        self.cup, self.bowl = cup, bowl
        self.carried = False  # held off the table at some step
        self.knocked = False  # lay on the table on its side at some step
        self.set_down = False  # rested on the table after a carry, then was carried again
        self._resting = 0  # consecutive resting steps since the last carry

    def __call__(self, env: TabletopEnv) -> None:
        cup = self.cup
        if lying_on_table(env, cup):
            self.knocked = True
        if on_table(env, cup):
            self._resting += self.carried
        elif env.is_grasped(cup) and self._off_table(env):
            if self._resting >= PUT_DOWN_STEPS:
                self.set_down = True
            self.carried, self._resting = True, 0

    def _off_table(self, env: TabletopEnv) -> bool:
        geom, z = env.geometry[self.cup], env.object_pose(self.cup)[2]
        return bool(z - TABLE_TOP_Z > max(geom.height / 2, geom.radius) + 0.02)

    @property
    def clean(self) -> bool:
        """Never knocked onto its side, never set down between the first carry and the final place."""
        return not (self.knocked or self.set_down)

    def score(self, env: TabletopEnv) -> dict[str, object]:
        """The outcome now: ``full``, ``half``, ``credit``, ``knocked``, ``set_down``, ``balls_left``,
        ``balls`` (in the scene) and, with a bowl, ``balls_in_bowl`` and ``into_bowl``."""
        done = poured(env, self.cup)
        out: dict[str, object] = {
            "full": bool(done and self.clean),
            "half": bool(done and not self.clean),
            "credit": 1.0 if done and self.clean else 0.5 if done else 0.0,
            "knocked": self.knocked,
            "set_down": self.set_down,
            "balls_left": balls_in(env, self.cup),
            "balls": len(env.ball_positions()),
        }
        if self.bowl is not None:
            n_in = balls_in(env, self.bowl)
            standing = is_upright(env, self.cup) and on_table(env, self.cup)
            enough = n_in >= INTO_BOWL_SHARE * len(env.ball_positions()) and n_in > 0
            out["balls_in_bowl"] = n_in
            out["into_bowl"] = bool(enough and standing and self.clean)
        return out


def moved(env: TabletopEnv, name: str) -> float:
    """How far (metres) the object has moved since reset."""
    return float(np.linalg.norm(env.object_pose(name)[:3] - env.initial_poses[name][:3]))


def task_success(env: TabletopEnv, kind: str, obj: str, obj2: str | None = None) -> bool:
    """Success of an original task kind (``pick``, ``knock_over``, ``place_upright``, ``move_near``,
    ``move_over``, ``pour``)."""
    if kind == "pick":
        return lifted(env, obj)
    if kind == "knock_over":
        return is_lying(env, obj) and on_table(env, obj)
    if kind == "place_upright":
        return is_upright(env, obj) and on_table(env, obj)
    if kind == "move_near":
        return near(env, obj, obj2) and on_table(env, obj) and moved(env, obj) > 0.03
    if kind == "move_over":
        return over(env, obj, obj2)
    if kind == "pour":
        return poured(env, obj)
    raise ValueError(f"no checker for task kind {kind!r}")


#: A move is done once the held object's centre is this close to the spot it is carried to (the
#: demonstrator stops within 1 cm of it): near enough that the pour that follows lands in the bowl.
MOVE_DONE_M = 0.03
#: Primitives a :class:`PrimitiveDetector` can judge.
DETECTED_PRIMITIVES: tuple[str, ...] = ("grasp", "lift", "reorient", "place", "move")
#: A lift is done once the object is this much higher than when the call began (demonstrations: 8-15 cm).
LIFT_DONE_M = 0.08
#: A "horizontal" reorientation is done once the object's top is this far below the horizon: enough for a
#: cup to pour (the demonstrator tips to 20 degrees).
HORIZONTAL_DONE_Z = -np.sin(np.deg2rad(10))
#: A "vertical" one once its up axis is within this of vertical.
VERTICAL_DONE_Z = np.cos(np.deg2rad(20))


class PrimitiveDetector:
    """A success detector from simulator state: has one primitive call reached its goal?

    The termination a learned policy's executor can use instead of the policy's own termination head:
    ``grasp`` is done when the object is held (both finger pads in contact), ``lift`` when it is held
    :data:`LIFT_DONE_M` above where the call found it, ``reorient`` when it is held with its up axis past
    :data:`HORIZONTAL_DONE_Z` or :data:`VERTICAL_DONE_Z`, ``place`` when it rests on the table released and
    the hand is 6 cm away from it, ``move`` when it is held :func:`over` the other object (``arg``), within
    :data:`MOVE_DONE_M` of the spot the demonstrator carries it to (``scripted.pour_spot``), and the hand has
    slowed below 1 cm per step. Each condition must hold for ``hold_steps`` consecutive checks, so that a
    grasp has settled and a tipped cup has run out. Build it when the call begins; call it once per step.

    Args:
        env: the environment, as the call begins.
        primitive: ``grasp``, ``lift``, ``reorient``, ``place`` or ``move``.
        obj: the object's scene name.
        arg: the reorientation target (``horizontal`` / ``vertical``) or the object to move over.
        hold_steps: consecutive steps the goal must hold.

    Raises:
        ValueError: an unknown primitive or reorientation target.
    """

    def __init__(
        self, env: TabletopEnv, primitive: str, obj: str, arg: str | None = None, hold_steps: int = 5
    ):
        if primitive not in DETECTED_PRIMITIVES:
            raise ValueError(
                f"no detector for primitive {primitive!r}; valid: {', '.join(DETECTED_PRIMITIVES)}"
            )
        if primitive == "reorient" and arg not in ("horizontal", "vertical"):
            raise ValueError(f"unknown reorientation target {arg!r}; valid: horizontal, vertical")
        self.primitive, self.obj, self.arg, self.hold_steps = primitive, obj, arg, hold_steps
        self.start_z = float(env.object_pose(obj)[2])
        self.streak = 0
        self._last_eef = env.last_obs["eef_pos"].copy()

    def goal_reached(self, env: TabletopEnv) -> bool:
        """Whether the goal holds in the current state (one check, no streak)."""
        obj = self.obj
        if self.primitive == "place":
            hand_away = np.linalg.norm(env.last_obs["eef_pos"] - env.object_pose(obj)[:3]) > 0.06
            return bool(on_table(env, obj) and hand_away)
        if not env.is_grasped(obj):
            return False
        if self.primitive == "lift":
            return bool(env.object_pose(obj)[2] - self.start_z > LIFT_DONE_M)
        if self.primitive == "reorient":
            z = up_axis(env, obj)[2]
            return bool(z < HORIZONTAL_DONE_Z if self.arg == "horizontal" else z > VERTICAL_DONE_Z)
        if self.primitive == "move":
            eef = env.last_obs["eef_pos"]
            slow = np.linalg.norm(eef - self._last_eef) < 0.01
            self._last_eef = eef.copy()
            there = (
                np.linalg.norm(env.object_pose(obj)[:2] - pour_spot(env, obj, str(self.arg))) < MOVE_DONE_M
            )
            return bool(slow and there and over(env, obj, str(self.arg)))
        return True  # grasp: held

    def __call__(self, env: TabletopEnv) -> bool:
        self.streak = self.streak + 1 if self.goal_reached(env) else 0
        return self.streak >= self.hold_steps
