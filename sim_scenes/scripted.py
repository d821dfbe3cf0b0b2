"""Scripted motion primitives for the tabletop: grasp (top-down, side, diagonal), lift, reorient, place.

Each primitive is a generator of actions that reads ``env.last_obs`` after every step, so demonstrators and the
skill API's reference backend drive the real simulation the same way::

    for action in grasp(env, "pink cup", "side", style):
        env.step(action)

A :class:`Style` carries the per-demonstration variation (speed, action noise, corrective overshoots) that
makes collected datasets look like several human operators rather than one script.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from sim_scenes.errors import SceneError
from sim_scenes.objects import KIND_APPROACHES, REORIENTABLE
from sim_scenes.tabletop import ROBOT_BASE_XY, TABLE_TOP_Z, TabletopEnv
from steer_common.rotations import (
    SIDES,
    approach_side,
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    quat_to_matrix,
)

POS_SCALE = 0.05  # metres per unit action (OSC output_max)
ROT_SCALE = 0.5  # radians per unit action

Z = np.array([0.0, 0.0, 1.0])

#: A side approach points this far below the horizon (the scripted oracle poured on 9/20 seeds with a level
#: hand and 19/20 with 10 or 15 degrees, pouring seeds 1000-1019).
SIDE_TILT = np.deg2rad(10.0)

#: Where the expert heads from an observation: ``obs -> (position, rotation matrix)`` (see :func:`servo`).
LabelTarget = Callable[[dict], tuple[np.ndarray, np.ndarray]]


@dataclass
class Style:
    """How one demonstration is executed.

    Attributes:
        speed: fraction of the maximum end-effector speed used while moving.
        noise: standard deviation of the Gaussian innovations of the action noise (translation/rotation).
        drift: persistence of the action noise from step to step (AR(1) coefficient): 0 is white noise, which
            the proportional law cancels within a step; near 1 the hand drifts off its path for several
            steps and the (clean) labels show the way back, which is the state coverage DART is after.
        correction_prob: chance that an approach first overshoots to a wrong spot, or a reorientation first
            turns the wrong way, and then corrects.
        raise_extra: the hand rises by up to this much more (uniform, metres) before a reorientation than
            the object needs to clear the table, so reorientations are shown from several heights.
        press_prob: chance that a place overshoots the release point and pushes the held object down onto
            the table for a few steps before the gripper opens (see :func:`press`). Off in :meth:`sample`.
        side: the side (``"left"``/``"right"``) every side and diagonal grasp of this demonstration comes
            from, overriding the script's own choice (:func:`approach_vector`); None: the script chooses.
        lower_blockers: where a neighbour stands in both sides' corridors, come from the side whose tallest
            blocker is lower (:func:`lower_blocked_side`) instead of the preferred one. Off by default
            (the shipped data were collected without it).
        rng: random generator for noise and corrections.
        press_rng: random generator of the press decisions, when they should not draw from ``rng`` (then a
            dataset collected with presses differs from one without only in its pressed places); None: ``rng``.
        last_label: the noise-free action, towards the true target, behind the last action :func:`servo`
            yielded (None after a :func:`hold` or once read). Demonstrations record it as the action (DART:
            execute the perturbed action, label the clean one), so the data show how to recover from the
            perturbations instead of the perturbations themselves; see :func:`take_label`.
    """

    speed: float = 0.8
    noise: float = 0.0
    drift: float = 0.0
    correction_prob: float = 0.0
    raise_extra: float = 0.0
    press_prob: float = 0.0
    side: str | None = None
    lower_blockers: bool = False
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    press_rng: np.random.Generator | None = field(default=None, repr=False, compare=False)
    last_label: np.ndarray | None = field(default=None, repr=False, compare=False)
    _noise_state: np.ndarray = field(default_factory=lambda: np.zeros(6), repr=False, compare=False)

    @classmethod
    def sample(cls, rng: np.random.Generator) -> Style:
        """A random operator: speed 0.5-1.0, noise 0.02-0.08 drifting (0.8), corrections in 50% of approaches
        and reorientations, reorientations up to 10 cm higher than needed.

        ``press_prob`` stays off: the collector sets it (``steer collect --press-prob``).
        """
        return cls(
            speed=float(rng.uniform(0.5, 1.0)),
            noise=float(rng.uniform(0.02, 0.08)),
            drift=0.8,
            correction_prob=0.5,
            raise_extra=0.10,
            rng=rng,
        )


def take_label(style: Style, executed: np.ndarray) -> np.ndarray:
    """The action to record for ``executed``: the clean label :func:`servo` left in ``style``, or ``executed``."""
    label, style.last_label = style.last_label, None
    return executed if label is None else label


def gripper_frame(approach: np.ndarray, finger: np.ndarray) -> np.ndarray:
    """Rotation matrix whose +z is ``approach`` and +y is ``finger`` (orthogonalised)."""
    z = approach / np.linalg.norm(approach)
    y = finger - np.dot(finger, z) * z
    y /= np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z], axis=1)


def approach_vector(env: TabletopEnv, name: str, approach: str, side: str | None = None) -> np.ndarray:
    """World-frame unit vector the gripper points along for ``approach`` to object ``name``.

    ``side`` (``"left"``/``"right"``, :func:`steer_common.rotations.approach_side`; side and diagonal
    approaches only) makes a side approach come from that side of the object as the robot sees it, instead
    of the demonstrator's own choice (from the midline outwards, unless a neighbour blocks that corridor).
    """
    if side is not None and (side not in SIDES or approach == "top-down"):
        raise SceneError(f"side {side!r} needs a side or diagonal approach and one of {', '.join(SIDES)}")
    pos = env.last_obs["objects"][name][:3]
    radial = pos[:2] - ROBOT_BASE_XY
    radial /= np.linalg.norm(radial)
    # Side approaches run across the workspace, from the robot's midline outwards: pointing the hand
    # straight away from the base would need the Panda's wrist beyond its joint limits at table height.
    sign = 1.0 if pos[1] >= ROBOT_BASE_XY[1] else -1.0
    tangent = np.array([-radial[1], radial[0], 0.0])
    if side is not None:
        own = approach_side(sign * tangent)
        if own is None:
            raise SceneError(f"{name} stands where its left and right sides cannot be told apart")
        if own != side:
            sign = -sign
    # Come from the other side when a neighbour stands in the way of the preferred one.
    elif not _corridor_clear(env, name, sign * tangent) and _corridor_clear(env, name, -sign * tangent):
        sign = -sign
    horizontal = sign * tangent
    if approach == "top-down":
        return -Z.copy()
    if approach == "side":
        # Tilted slightly down: a level hand low over the table near the robot's midline is a pose the OSC
        # often cannot reach (the hand stalled 2 cm above the grasp point); 10 degrees still reads as "side".
        return np.cos(SIDE_TILT) * horizontal - np.sin(SIDE_TILT) * Z
    if approach == "diagonal":
        v = horizontal - Z
        return v / np.linalg.norm(v)
    raise SceneError(f"unknown approach {approach!r}; valid: top-down, side, diagonal")


def other_side(env: TabletopEnv, name: str) -> str | None:
    """The side opposite the one the script would take for a side grasp of ``name``, if a hand coming from
    there has a clear corridor (no neighbour in its way); None otherwise."""
    own = approach_side(approach_vector(env, name, "side"))
    other = {"left": "right", "right": "left"}.get(own or "")
    if other is None or not _corridor_clear(env, name, approach_vector(env, name, "side", other)):
        return None
    return other


def _corridor_clear(env: TabletopEnv, name: str, direction: np.ndarray, length: float = 0.2) -> bool:
    """No other object within a hand's width of the path that ends at ``name`` travelling along ``direction``."""
    return not _corridor_blockers(env, name, direction, length)


def _corridor_blockers(env: TabletopEnv, name: str, direction: np.ndarray, length: float = 0.2) -> list[str]:
    """The objects within a hand's width (6 cm beyond their radius) of the ``length`` of path that ends at
    ``name`` travelling along ``direction``."""
    end = env.last_obs["objects"][name][:2]
    start = end - direction[:2] * length
    seg = end - start
    blockers = []
    for other, pose in env.last_obs["objects"].items():
        if other == name:
            continue
        p = pose[:2]
        t = np.clip(np.dot(p - start, seg) / np.dot(seg, seg), 0.0, 1.0)
        if np.linalg.norm(p - (start + t * seg)) < env.geometry[other].radius + 0.06:
            blockers.append(other)
    return blockers


def object_top(env: TabletopEnv, name: str) -> float:
    """World height of the object's highest point (upright: its top face; lying: its side)."""
    pose = env.last_obs["objects"][name]
    g = env.geometry[name]
    up = abs(object_axis(env, name)[2])
    return float(pose[2] + up * g.height / 2 + (1.0 - up) * g.radius)


def lower_blocked_side(env: TabletopEnv, name: str) -> str | None:
    """Where neighbours stand in both corridors of a side grasp of ``name``: the side whose tallest blocker
    is lower (ties: None); None when either corridor is clear (the script's own rule then holds).

    Why: the script otherwise keeps its preferred side, and a hand coming in level with a cup cannot pass
    over a can beside it: the hand's body lands on the can's top and the approach stalls there until the
    servo gives up (pouring seeds 4012, 5004, 5005, 7016: 442-451 of the grasp's 450 steps; from the other
    side, whose blockers are low, 132-239).
    """
    tops = {}
    for side in SIDES:
        try:
            v = approach_vector(env, name, "side", side)
        except SceneError:  # on the line through the robot's base: no left and right
            return None
        horizontal = v[:2] / np.linalg.norm(v[:2])
        blockers = _corridor_blockers(env, name, horizontal)
        if not blockers:
            return None
        tops[side] = max(object_top(env, b) for b in blockers)
    (a, ta), (b, tb) = tops.items()
    if abs(ta - tb) < 0.01:
        return None
    return a if ta < tb else b


def side_with_room(env: TabletopEnv, name: str) -> str | None:
    """The side (``"left"``/``"right"``) a side grasp of ``name`` has room to come from: the demonstrator's
    own choice (from the robot's midline outwards, unless a neighbour blocks that corridor), or where
    neighbours block both, the side whose tallest one is lower (:func:`lower_blocked_side`). None where
    left and right cannot be told apart (on the line through the robot's base)."""
    return lower_blocked_side(env, name) or approach_side(approach_vector(env, name, "side"))


def object_axis(env: TabletopEnv, name: str) -> np.ndarray:
    """The object's own up axis (its +z) in the world."""
    return quat_to_matrix(env.last_obs["objects"][name][3:])[:, 2]


def object_base(env: TabletopEnv, name: str) -> np.ndarray:
    """World position of the centre of the object's base (bottom face)."""
    pose = env.last_obs["objects"][name]
    return pose[:3] - object_axis(env, name) * env.geometry[name].height / 2


def is_lying(env: TabletopEnv, name: str) -> bool:
    return abs(object_axis(env, name)[2]) < 0.5


def _rotation_error(current_quat: np.ndarray, target: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking the current orientation to ``target``."""
    return matrix_to_axis_angle(target @ quat_to_matrix(current_quat).T)


def servo(
    env: TabletopEnv,
    target_pos: np.ndarray,
    target_rot: np.ndarray,
    gripper: float,
    style: Style,
    pos_tol: float = 0.006,
    rot_tol: float = 0.06,
    max_steps: int = 120,
    speed: float | None = None,
    label_target: LabelTarget | None = None,
) -> Iterator[np.ndarray]:
    """Move the end effector to a pose with a proportional law until within tolerance.

    The law is a function of the current observation only (no integral or other memory), so a policy that
    sees the same observation can reproduce it exactly. Each yielded action is the clean action plus the
    style's noise; the clean one is left in ``style.last_label``. It aims at the servo's own target, or at
    ``label_target(obs)`` when given: the pose the expert would head for from this observation (where a
    deliberate detour should have gone, or the next waypoint when the hand is already lined up).
    """
    speed = style.speed if speed is None else speed
    for _ in range(max_steps):
        obs = env.last_obs
        dp = target_pos - obs["eef_pos"]
        dr = _rotation_error(obs["eef_quat"], target_rot)
        if np.linalg.norm(dp) < pos_tol and np.linalg.norm(dr) < rot_tol:
            return
        action = _servo_action(dp, dr, gripper, speed)
        if label_target is None:
            style.last_label = action.copy()
        else:
            label_pos, label_rot = label_target(obs)
            label_dr = _rotation_error(obs["eef_quat"], label_rot)
            style.last_label = _servo_action(label_pos - obs["eef_pos"], label_dr, gripper, speed)
        if style.noise > 0:
            style._noise_state = style.drift * style._noise_state + style.rng.normal(0, style.noise, 6)
        # Noise shrinks near the goal (to a quarter) so that demonstrations still converge.
        fade = float(np.clip(np.linalg.norm(dp) / 0.03, 0.25, 1.0))
        action[:6] += style._noise_state * fade
        yield action


def _servo_action(dp: np.ndarray, dr: np.ndarray, gripper: float, speed: float) -> np.ndarray:
    """The proportional law: translation and rotation commands towards errors ``dp``/``dr``, speed-capped."""
    a_pos = dp * 1.5 / POS_SCALE
    n = np.linalg.norm(a_pos)
    a_pos = a_pos * min(1.0, 0.6 * speed / n) if n > 0 else a_pos
    a_rot = dr / ROT_SCALE * 0.8
    nr = np.linalg.norm(a_rot)
    a_rot = a_rot * min(1.0, 0.4 * speed / nr) if nr > 0 else a_rot
    return np.concatenate([a_pos, a_rot, [gripper]])


def move_linear(
    env: TabletopEnv,
    target_pos: np.ndarray,
    target_rot: np.ndarray,
    gripper: float,
    style: Style,
    spacing: float = 0.015,
    pos_tol: float = 0.004,
    speed: float | None = None,
) -> Iterator[np.ndarray]:
    """Move along the straight line to ``target_pos`` through waypoints, so the hand does not swing wide."""
    start = env.last_obs["eef_pos"].copy()
    n = max(1, int(np.ceil(np.linalg.norm(target_pos - start) / spacing)))
    for i in range(1, n + 1):
        last = i == n
        yield from servo(
            env,
            start + (target_pos - start) * i / n,
            target_rot,
            gripper,
            style,
            pos_tol=pos_tol if last else 0.008,
            rot_tol=0.05 if last else 0.1,
            max_steps=80 if last else 15,
            speed=speed,
        )


def hold(env: TabletopEnv, gripper: float, steps: int) -> Iterator[np.ndarray]:
    """Keep the pose and command the gripper for ``steps`` steps (closing/opening takes ~8)."""
    for _ in range(steps):
        yield np.array([0, 0, 0, 0, 0, 0, gripper], dtype=np.float64)


def press(style: Style, steps: int) -> Iterator[np.ndarray]:
    """The operator overshoots a release: the closed hand keeps pushing down for ``steps`` steps.

    Each step is labeled with what the expert does from there, open and stay (DART again): a policy that
    sets an object down a little lower than the script, so that it rests on the table while still held,
    has seen that state and lets go. Without it the data only show releases a few millimetres above the
    table, and a policy holding a cup that already stood on the table kept pushing down (pouring, seed 1017).
    """
    release = np.array([0, 0, 0, 0, 0, 0, -1.0])
    for _ in range(steps):
        style.last_label = release.copy()
        yield np.array([0, 0, -0.3, 0, 0, 0, 1.0])


def _current_rot(env: TabletopEnv) -> np.ndarray:
    return quat_to_matrix(env.last_obs["eef_quat"])


# ----------------------------------------------------------------------------------------------------------
# Primitives


def grasp_pose(
    env: TabletopEnv, name: str, approach: str, side: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Grasp point and gripper orientation for ``approach`` (from ``side``, if named) on object ``name`` as
    it lies now."""
    spec = env.specs[name]
    geom = env.geometry[name]
    a = approach_vector(env, name, approach, side)
    base = object_base(env, name)
    axis = object_axis(env, name)
    cur_finger = _current_rot(env)[:, 1]
    if is_lying(env, name):
        if approach != "top-down":
            raise SceneError(f"{name} is lying down: only a top-down grasp is scripted for it")
        # Fingers across the body, oriented so that turning the object upright ends in a reachable side grasp.
        finger = np.cross(Z, axis)
        point = base + axis * geom.grasp_height_side + Z * 0.004
    elif approach == "top-down":
        point = base + Z * geom.grasp_height_top
        if geom.handle_yaw is not None:
            bar = quat_to_matrix(env.last_obs["objects"][name][3:])[:, 0]
            finger = np.cross(bar, Z)  # close across the handle bar
        elif geom.wall_thickness is not None:
            # Wider than the open gripper: pinch the wall at the rim point nearest the robot, fingers across it.
            finger = np.append(ROBOT_BASE_XY - base[:2], 0.0)
            finger /= max(np.linalg.norm(finger), 1e-9)
            point = point + finger * (geom.radius - geom.wall_thickness / 2)
        else:
            finger = cur_finger - np.dot(cur_finger, Z) * Z
    else:
        # Palm facing down-and-in (z x a): the Panda reaches this wrist pose without hitting joint limits.
        finger = np.cross(Z, a)
        if approach == "side":
            point = base + Z * geom.grasp_height_side
        else:
            # Fingertips reach over the rim-side of the object at 45 degrees.
            point = base + Z * (geom.grasp_height_top - 0.005) + a * 0.004
    if np.linalg.norm(finger) < 1e-6:
        finger = np.array([0.0, -1.0, 0.0])
    finger = finger / np.linalg.norm(finger)
    if approach == "top-down" and not is_lying(env, name) and np.dot(finger, cur_finger) < 0:
        finger = -finger  # the two finger directions are equivalent; turn the wrist less
    if spec.kind == "fruit":
        point = base + Z * geom.radius
    return point, gripper_frame(a, finger)


def grasp(
    env: TabletopEnv,
    name: str,
    approach: str,
    style: Style,
    side: str | None = None,
) -> Iterator[np.ndarray]:
    """Approach object ``name`` along ``approach`` (from ``side``, if named: :func:`approach_vector`) with the
    gripper open and close on it."""
    kind = env.specs[name].kind
    if approach not in KIND_APPROACHES[kind] and not (is_lying(env, name) and approach == "top-down"):
        raise SceneError(
            f"{name} ({kind}) allows approaches {', '.join(KIND_APPROACHES[kind])}, not {approach!r}"
        )
    if side is None and approach != "top-down":
        side = style.side
    if side is None and approach != "top-down" and style.lower_blockers:
        side = lower_blocked_side(env, name)
    point, rot = grasp_pose(env, name, approach, side)
    a = rot[:, 2]
    # Pre-grasp: back off along the approach and stay above everything on the table.
    standoff = 0.12 if approach != "top-down" else 0.10

    def pre_grasp(point: np.ndarray) -> np.ndarray:
        # Side grasps come in level (fingers clear the rim); the others from above.
        pre = point - a * standoff
        if approach != "side":
            pre[2] = max(pre[2], point[2] + 0.06)
        return pre

    pre = pre_grasp(point)
    toward = approach_label(point, rot, pre)
    above = env.last_obs["eef_pos"].copy()
    above[2] = max(above[2], pre[2] + 0.02)
    start_rot = _current_rot(env)
    if approach == "top-down":
        yield from servo(env, above, rot, -1.0, style, pos_tol=0.03, rot_tol=0.25)
    else:
        # Move over first, then turn the hand towards the object in stages (the OSC follows a turn of
        # up to 90 degrees poorly in one go), high enough that the turning hand clears everything.
        high = pre + Z * max(0.0, point[2] + 0.07 - pre[2])
        yield from servo(env, high, start_rot, -1.0, style, pos_tol=0.02, rot_tol=0.25)
        for frac in (0.33, 0.66, 1.0):
            mid = axis_angle_to_matrix(matrix_to_axis_angle(rot @ start_rot.T) * frac) @ start_rot
            yield from servo(env, high, mid, -1.0, style, pos_tol=0.02, rot_tol=0.15, max_steps=60)
    if style.correction_prob and style.rng.random() < style.correction_prob:
        wrong = pre + style.rng.uniform(-0.04, 0.04, 3) * np.array([1, 1, 0.5])
        yield from servo(env, wrong, rot, -1.0, style, pos_tol=0.01, label_target=toward)
    yield from servo(env, pre, rot, -1.0, style, pos_tol=0.006, label_target=toward)
    yield from _final_approach(env, name, approach, rot, style, pre_grasp, side=side)


def _final_approach(
    env: TabletopEnv,
    name: str,
    approach: str,
    rot: np.ndarray,
    style: Style,
    pre_grasp: Callable[[np.ndarray], np.ndarray],
    side: str | None = None,
) -> Iterator[np.ndarray]:
    """From about the pre-grasp pose, move in and close."""
    # Look again before the final approach: the object may have been nudged or rolled meanwhile.
    point, _ = grasp_pose(env, name, approach, side)
    pre = pre_grasp(point)
    toward = approach_label(point, rot, pre)
    yield from servo(env, pre, rot, -1.0, style, pos_tol=0.006, max_steps=40, label_target=toward)
    yield from move_linear(env, point, rot, -1.0, style, speed=min(style.speed, 0.5))
    yield from hold(env, 1.0, 10)
    if env.geometry[name].wall_thickness is not None:
        # a thin wall (a bowl's rim) is reached only when the fingers are nearly shut, after the usual 10 steps
        for _ in range(15):
            if env.is_grasped(name):
                break
            yield from hold(env, 1.0, 1)


def _grasp_offsets(obs: dict, point: np.ndarray, rot: np.ndarray) -> tuple[float, float, float]:
    """Where a hand at ``obs`` is relative to the grasp pose: ``(metres short of the point along the
    approach, metres off the approach line, radians turned away)``."""
    a = rot[:, 2]
    rel = obs["eef_pos"] - point
    back = -float(np.dot(rel, a))
    lateral = float(np.linalg.norm(rel + back * a))
    return back, lateral, float(np.linalg.norm(_rotation_error(obs["eef_quat"], rot)))


def approach_label(point: np.ndarray, rot: np.ndarray, pre: np.ndarray, step: float = 0.015) -> LabelTarget:
    """The memoryless expert of a grasp's final approach: once lined up, go in; otherwise go to ``pre``.

    The script itself works in phases (settle at the pre-grasp pose, then move in), so at the pre-grasp
    pose its own action depends on the phase: near zero while settling, inwards after. A state policy
    averages the two and creeps (a side grasp stalled 11-13 cm short for 300 steps). Labeled with this
    function instead, a hand on the approach line (within 1 cm of it, no further out than ``pre``, turned
    within 0.15 rad) is always told to advance ``step`` along the line, as :func:`move_linear` does; any
    other hand is sent to ``pre``.
    """
    a = rot[:, 2]
    standoff = float(np.dot(point - pre, a))

    def target(obs: dict) -> tuple[np.ndarray, np.ndarray]:
        back, lateral, turned = _grasp_offsets(obs, point, rot)
        if lateral < 0.01 and -0.005 < back < standoff + 0.01 and turned < 0.15:
            return point - a * max(back - step, 0.0), rot
        return pre, rot

    return target


def lift(env: TabletopEnv, name: str, style: Style, height: float = 0.12) -> Iterator[np.ndarray]:
    """Raise the held object by ``height`` metres, keeping the gripper's orientation."""
    target = env.last_obs["eef_pos"] + Z * height
    rot = _current_rot(env)
    yield from servo(env, target, rot, 1.0, style, pos_tol=0.01)


#: How far short of the target a reorientable object hangs, against the way it will tip (m): a "horizontal"
#: reorientation swings its top about this far out, and what pours from it falls on beyond the mouth.
POUR_REACH = 0.07


def pour_spot(env: TabletopEnv, name: str, over: str) -> np.ndarray:
    """The ground-plane point over ``over`` where :func:`carry_over` hangs the held ``name``'s centre:
    ``over``'s centre, or for a cup or can :data:`POUR_REACH` short of it against the way it will tip."""
    spot = env.last_obs["objects"][over][:2].copy()
    if env.specs[name].kind in REORIENTABLE:
        spot -= pour_direction(env, name) * POUR_REACH
    return spot


def carry_over(
    env: TabletopEnv, name: str, over: str, style: Style, clearance: float = 0.03
) -> Iterator[np.ndarray]:
    """Carry the held object until it hangs over ``over``, ready to pour into it, its bottom ``clearance`` above.

    A cup or can hangs :data:`POUR_REACH` short of ``over``'s centre against the direction a "horizontal"
    reorientation will tip it (:func:`pour_direction`), so that tipping it then empties it into ``over``
    (centred over a bowl, 6 of 29 scripted pours put every ball in; so placed, 25 of 29); anything else hangs
    centred. Keeps the gripper's orientation.
    """
    if over not in env.object_names or over == name:
        raise SceneError(f"cannot move the {name} over {over!r}; name another object in the scene")
    obs = env.last_obs
    rot = _current_rot(env)
    held = obs["objects"][name][:3]
    offset = obs["eef_pos"] - held
    spot = pour_spot(env, name, over)
    bottom = held[2] - env.geometry[name].height / 2
    z = obs["eef_pos"][2] - bottom + object_top(env, over) + clearance
    target = np.array([spot[0] + offset[0], spot[1] + offset[1], z])
    yield from servo(env, target, rot, 1.0, style, pos_tol=0.01)


#: A "horizontal" reorientation tips the object's top this far below the horizon, so that a cup pours out.
POUR_TILT = np.deg2rad(20.0)


def _signed_angle(u: np.ndarray, v: np.ndarray, k: np.ndarray) -> float:
    """Angle rotating ``u`` onto ``v`` about unit axis ``k`` (both projected onto the plane normal to ``k``)."""
    u = u - np.dot(u, k) * k
    v = v - np.dot(v, k) * k
    return float(np.arctan2(np.dot(k, np.cross(u, v)), np.dot(u, v)))


def _tip_rotation(env: TabletopEnv, name: str) -> np.ndarray:
    """The world rotation a "horizontal" reorientation applies to the held object, about the finger axis.

    Of the two ways to tip the top to ``POUR_TILT`` below the horizon, the one whose top goes outwards (away
    from the robot's base) and never points the hand upwards.
    """
    rot = _current_rot(env)
    finger = rot[:, 1]
    axis = object_axis(env, name)
    across = np.cross(finger, Z)
    across /= np.linalg.norm(across)
    outward = np.append(env.last_obs["eef_pos"][:2] - ROBOT_BASE_XY, 0.0)
    outward = outward / np.linalg.norm(outward)
    best = None
    for d in (across, -across):
        goal = np.cos(POUR_TILT) * d - np.sin(POUR_TILT) * Z
        r = axis_angle_to_matrix(finger * _signed_angle(axis, goal, finger))
        score = np.dot(r @ axis, outward) - 2 * max(0.0, (r @ rot[:, 2])[2])
        if best is None or score > best[0]:
            best = (score, r)
    return best[1]


def pour_direction(env: TabletopEnv, name: str) -> np.ndarray:
    """Unit ground-plane direction the held object's top will point after a "horizontal" reorientation."""
    top = _tip_rotation(env, name) @ object_axis(env, name)
    return top[:2] / max(np.linalg.norm(top[:2]), 1e-6)


def reorient(env: TabletopEnv, name: str, to: str, style: Style) -> Iterator[np.ndarray]:
    """Rotate the held object about the finger axis until it is ``horizontal`` or ``vertical``.

    "horizontal" tips the object's top outwards (away from the robot's midline) to ``POUR_TILT`` below the
    horizon, which empties a cup; "vertical" stands it back up. The hand first rises so the rotating
    object clears the table.
    """
    if env.specs[name].kind not in REORIENTABLE:
        raise SceneError(f"{name} cannot be reoriented; reorientable kinds: {', '.join(REORIENTABLE)}")
    if to not in ("horizontal", "vertical"):
        raise SceneError(f"unknown reorientation target {to!r}; valid: horizontal, vertical")
    rot = _current_rot(env)
    finger = rot[:, 1]
    axis = object_axis(env, name)
    if to == "horizontal":
        r = _tip_rotation(env, name)
    else:
        r = axis_angle_to_matrix(finger * _signed_angle(axis, Z, finger))
    geom = env.geometry[name]
    pos = env.last_obs["eef_pos"].copy()
    pos[2] = max(pos[2], TABLE_TOP_Z + geom.height + 0.03)
    if style.raise_extra > 0:
        pos[2] += style.rng.uniform(0.0, style.raise_extra)
    yield from servo(env, pos, rot, 1.0, style, pos_tol=0.015, rot_tol=0.2)
    # Rotate in a few intermediate steps so the OSC follows a smooth arc.
    turn = matrix_to_axis_angle(r)
    fracs = (0.34, 0.67, 1.0)
    waypoints = [axis_angle_to_matrix(turn * frac) @ rot for frac in fracs]
    if style.correction_prob and style.rng.random() < style.correction_prob:
        # Turn the wrong way first (10-30 degrees about the fingers), labeled with the turn towards the goal:
        # the data then show the reorientation from poses past the start too, e.g. a cup tipped below the
        # horizon when it is to be stood up.
        wrong_by = style.rng.uniform(np.deg2rad(10), np.deg2rad(30)) / max(np.linalg.norm(turn), 1e-6)
        wrong = axis_angle_to_matrix(-turn * wrong_by) @ rot
        yield from servo(
            env,
            pos,
            wrong,
            1.0,
            style,
            pos_tol=0.02,
            rot_tol=0.08,
            max_steps=40,
            label_target=lambda obs: (pos, waypoints[0]),
        )
    for frac, mid in zip(fracs, waypoints, strict=True):
        yield from servo(
            env, pos, mid, 1.0, style, pos_tol=0.02, rot_tol=0.12 if frac < 1 else 0.05, max_steps=60
        )
    if to == "horizontal":
        yield from hold(env, 1.0, 6)  # let anything inside run out


def place(env: TabletopEnv, name: str, style: Style, at_xy: np.ndarray | None = None) -> Iterator[np.ndarray]:
    """Set the held object down (keeping its orientation), open the gripper and retreat.

    ``at_xy`` moves it to another spot first; otherwise it is set down below where it is held.
    """
    rot = _current_rot(env)
    eef = env.last_obs["eef_pos"].copy()
    obj_pos = env.last_obs["objects"][name][:3]
    offset = eef - obj_pos  # keep the grasp offset while carrying
    if at_xy is not None:
        carry = np.array([at_xy[0], at_xy[1], 0.0]) + offset
        carry[2] = max(eef[2], TABLE_TOP_Z + env.geometry[name].height + 0.06)
        yield from servo(env, carry, rot, 1.0, style, pos_tol=0.01)
    geom = env.geometry[name]
    axis = object_axis(env, name)
    # Height of the object's centre when resting in its current orientation.
    rest_center_z = TABLE_TOP_Z + (geom.radius if abs(axis[2]) < 0.5 else geom.height / 2)
    target = env.last_obs["eef_pos"].copy()
    target[2] = rest_center_z + offset[2] + 0.008
    yield from servo(env, target, rot, 1.0, style, pos_tol=0.006, speed=min(style.speed, 0.6))
    press_rng = style.press_rng or style.rng
    if style.press_prob and press_rng.random() < style.press_prob:
        yield from press(style, int(press_rng.integers(3, 9)))
    yield from hold(env, -1.0, 8)
    retreat = env.last_obs["eef_pos"] - rot[:, 2] * 0.08
    retreat[2] = max(retreat[2], env.last_obs["eef_pos"][2]) + 0.08
    yield from servo(env, retreat, rot, -1.0, style, pos_tol=0.02, rot_tol=0.3)
