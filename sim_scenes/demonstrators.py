"""Scripted demonstrators for the RT-1-style original tasks, with ground truth of what they did.

``run_demo`` executes one task with a sampled grasp strategy and operator style and returns the recorded
frames plus a :class:`GroundTruth` (approach, the frames each primitive began and ended, grasp and release
frames). The coarse task string hides all of that; recovering it is the relabeler's job.

Tasks and how they are done:
- ``pick <obj>``: grasp (top-down, side or diagonal), lift. Ends holding it lifted.
- ``knock <obj> over``: side grasp, reorient to horizontal in the hand, place. Ends lying.
- ``place <obj> upright``: the object starts lying; top-down grasp, reorient to vertical, place.
- ``move <obj> near <obj2>``: grasp, lift, carry and place beside ``obj2``.
- ``move <obj> over <obj2>``: grasp, lift, carry until it hangs over ``obj2`` ready to pour into it
  (:func:`sim_scenes.scripted.carry_over`). Ends holding it there.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from sim_scenes import checkers, scripted
from sim_scenes.errors import DemonstrationFailed, SceneError
from sim_scenes.objects import KIND_APPROACHES, REORIENTABLE
from sim_scenes.scripted import Style
from sim_scenes.tabletop import TabletopEnv
from steer_common.tasks import ORIGINAL_TASKS, ParsedTask, parse_original_task

#: One original task (``Task("knock_over", "pink cup").text == "knock pink cup over"``).
Task = ParsedTask


def parse_task(text: str, env_objects: list[str] | None = None) -> Task:
    """Parse ``"knock pink cup over"`` into a :class:`Task`, checking object names against the scene."""
    task = parse_original_task(text)
    if task is None:
        raise SceneError(f"unknown task {text!r}; valid forms: {'; '.join(ORIGINAL_TASKS.values())}")
    if env_objects is not None:
        for o in (task.obj, task.obj2):
            if o is not None and o not in env_objects:
                raise SceneError(
                    f"unknown object {o!r} in task {text!r}; scene objects: {', '.join(env_objects)}"
                )
    return task


def allowed_tasks(env_specs: dict) -> list[Task]:
    """Every original task the demonstrators can do in a scene (``env_specs``: name -> ObjectSpec)."""
    tasks = []
    names = list(env_specs)
    for n, spec in env_specs.items():
        if spec.kind in ("cup", "can", "bowl", "fruit", "block", "kettle"):
            tasks.append(Task("pick", n))
        if spec.kind in REORIENTABLE:
            tasks += [Task("knock_over", n), Task("place_upright", n)]
            tasks += [Task("move_near", n, o) for o in names if env_specs[o].kind == "bowl"]
            tasks += [Task("move_over", n, o) for o in names if env_specs[o].kind == "bowl"]
    return tasks


def validate_task(task: Task, env_specs: dict) -> None:
    """Raise :class:`SceneError` listing the valid tasks if the demonstrators cannot do ``task``."""
    valid = allowed_tasks(env_specs)
    if task not in valid:
        raise SceneError(
            f"no demonstrator for {task.text!r}; valid tasks: {', '.join(t.text for t in valid)}"
        )


@dataclass
class Segment:
    """One primitive the demonstrator executed, over frames ``[start, end)``."""

    label: str
    start: int
    end: int
    approach: str | None = None
    direction: str | None = None

    def to_json(self) -> dict[str, Any]:
        d = {"label": self.label, "start": self.start, "end": self.end}
        if self.approach:
            d["approach"] = self.approach
        if self.direction:
            d["direction"] = self.direction
        return d


@dataclass
class GroundTruth:
    """What the demonstrator knew about one episode (the collector's sidecar row)."""

    task: str
    kind: str
    object: str
    object2: str | None
    approach: str
    approach_vector: list[float]
    length: int = 0
    success: bool = False
    segments: list[Segment] = field(default_factory=list)
    grasp_frames: list[int] = field(default_factory=list)
    release_frames: list[int] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        row = {
            "task": self.task,
            "kind": self.kind,
            "object": self.object,
            "object2": self.object2,
            "approach": self.approach,
            "approach_vector": [round(float(v), 5) for v in self.approach_vector],
            "length": self.length,
            "success": self.success,
            "segments": [s.to_json() for s in self.segments],
            "grasp_frames": self.grasp_frames,
            "release_frames": self.release_frames,
        }
        return row


@dataclass
class Demo:
    """A recorded demonstration: per-frame observations and actions, plus ground truth."""

    observations: list[dict[str, Any]]
    actions: list[np.ndarray]
    truth: GroundTruth

    def __len__(self) -> int:
        return len(self.actions)


def task_approaches(task: Task, env_specs: dict) -> tuple[str, ...]:
    """The grasp strategies the demonstrator can do ``task`` with (``env_specs``: name -> ObjectSpec)."""
    if task.kind == "knock_over":
        return ("side",)
    if task.kind == "place_upright":
        return ("top-down",)
    return tuple(KIND_APPROACHES[env_specs[task.obj].kind])


def choose_approach(task: Task, env: TabletopEnv, rng: np.random.Generator) -> str:
    """The grasp strategy a random operator would pick for ``task``."""
    options = task_approaches(task, env.specs)
    if task.kind in ("knock_over", "place_upright"):  # set by the task: nothing drawn
        return options[0]
    # Drawn even from a single option, so the random stream stays that of the recorded datasets.
    return options[int(rng.integers(len(options)))]


def near_spot(env: TabletopEnv, obj: str, other: str, rng: np.random.Generator) -> np.ndarray:
    """A free spot on the table beside ``other``, on the side facing ``obj``, within the robot's reach."""
    p_obj = env.last_obs["objects"][obj][:2]
    p_other = env.last_obs["objects"][other][:2]
    gap = env.geometry[obj].radius + env.geometry[other].radius + rng.uniform(0.035, 0.06)
    facing = np.arctan2(*(p_obj - p_other)[::-1])
    bystanders = [n for n in env.object_names if n not in (obj, other)]
    best, best_clearance = None, -np.inf
    for da in np.linspace(-1.2, 1.2, 13):
        spot = p_other + gap * np.array([np.cos(facing + da), np.sin(facing + da)])
        if not (-0.2 < spot[0] < 0.2 and -0.3 < spot[1] < 0.3):
            continue
        clearance = min(
            (
                np.linalg.norm(spot - env.last_obs["objects"][n][:2]) - env.geometry[n].radius
                for n in bystanders
            ),
            default=1.0,
        )
        if clearance > best_clearance:
            best, best_clearance = spot, clearance
    if best is None:
        raise DemonstrationFailed(f"no free spot near {other}")
    return best


def plan(task: Task, env: TabletopEnv, approach: str, style: Style, rng: np.random.Generator):
    """The primitive sequence for ``task``: a list of ``(label, extra, generator factory)``."""
    o = task.obj
    if task.kind == "pick":
        return [
            ("grasp", {"approach": approach}, lambda: scripted.grasp(env, o, approach, style)),
            ("lift", {}, lambda: scripted.lift(env, o, style, height=float(rng.uniform(0.1, 0.15)))),
        ]
    if task.kind == "knock_over":
        return [
            ("grasp", {"approach": approach}, lambda: scripted.grasp(env, o, approach, style)),
            ("reorient", {"direction": "horizontal"}, lambda: scripted.reorient(env, o, "horizontal", style)),
            ("place", {}, lambda: scripted.place(env, o, style)),
        ]
    if task.kind == "place_upright":
        return [
            ("grasp", {"approach": approach}, lambda: scripted.grasp(env, o, approach, style)),
            ("reorient", {"direction": "vertical"}, lambda: scripted.reorient(env, o, "vertical", style)),
            ("place", {}, lambda: scripted.place(env, o, style)),
        ]
    if task.kind == "move_near":
        return [
            ("grasp", {"approach": approach}, lambda: scripted.grasp(env, o, approach, style)),
            ("lift", {}, lambda: scripted.lift(env, o, style, height=float(rng.uniform(0.08, 0.12)))),
            ("place", {}, lambda: scripted.place(env, o, style, at_xy=near_spot(env, o, task.obj2, rng))),
        ]
    if task.kind == "move_over":
        return [
            ("grasp", {"approach": approach}, lambda: scripted.grasp(env, o, approach, style)),
            ("lift", {}, lambda: scripted.lift(env, o, style, height=float(rng.uniform(0.08, 0.12)))),
            ("move", {}, lambda: scripted.carry_over(env, o, task.obj2, style)),
        ]
    raise SceneError(f"no demonstrator for task kind {task.kind!r}")


def primitive_actions(
    env: TabletopEnv,
    primitive: str,
    obj: str,
    arg: str | None = None,
    style: Style | None = None,
    rng: np.random.Generator | None = None,
    side: str | None = None,
) -> Iterator[np.ndarray]:
    """Scripted actions for one call: a primitive (``grasp``/``lift``/``reorient``/``place``/``move``) or a
    coarse task.

    The skill API's reference backend and the evaluation's oracle both execute calls through this, so they
    are the same script. ``arg``: the approach (grasp), target (reorient), object to place near (place), object to
    move over (move) or the second object (``move_near``, ``move_over``). Coarse kinds (``pick``,
    ``knock_over``, ``place_upright``, ``move_near``, ``move_over``) run the demonstrator's whole plan with its default strategy. ``side``: a side grasp's
    side (``"left"``/``"right"``, :func:`sim_scenes.scripted.approach_vector`); None lets the script choose.
    """
    style = style or Style()
    rng = rng if rng is not None else np.random.default_rng(0)
    if primitive == "grasp":
        yield from scripted.grasp(env, obj, arg or "", style, side=side)
    elif primitive == "lift":
        yield from scripted.lift(env, obj, style)
    elif primitive == "reorient":
        yield from scripted.reorient(env, obj, arg or "", style)
    elif primitive == "place":
        at_xy = near_spot(env, obj, arg, rng) if arg is not None else None
        yield from scripted.place(env, obj, style, at_xy=at_xy)
    elif primitive == "move":
        yield from scripted.carry_over(env, obj, arg or "", style)
    elif primitive in ORIGINAL_TASKS:
        task = Task(primitive, obj, arg)
        approach = choose_approach(task, env, rng)
        for label, _extra, factory in plan(task, env, approach, style, rng):
            yield from factory()
            if label == "grasp" and not env.is_grasped(obj):
                return
    else:
        raise SceneError(
            f"unknown primitive {primitive!r}; valid: grasp, lift, reorient, place, move, "
            f"{', '.join(ORIGINAL_TASKS)}"
        )


def run_demo(
    env: TabletopEnv,
    task: Task,
    seed: int,
    approach: str | None = None,
    style: Style | None = None,
    record: bool = True,
    max_steps: int = 900,
    press_prob: float = 0.0,
    lying_inward: float = 0.0,
    other_side: float = 0.0,
    lower_blockers: bool = False,
) -> Demo:
    """Reset ``env`` with ``seed`` and execute ``task``; returns the demo (check ``demo.truth.success``).

    Args:
        approach: force a grasp strategy instead of sampling one.
        style: force an operator style instead of sampling one (``Style()`` is noise-free).
        record: keep per-frame observations (False saves memory when only success matters).
        press_prob: chance that a place pushes the held object onto the table before letting go
            (:func:`sim_scenes.scripted.press`, labeled "open"), drawn from its own stream: everything before
            a pressed place is the demonstration without presses. 0: never.
        lying_inward: chance that a place-upright task's object lies with its top towards the robot's
            midline instead of away from it (drawn from its own stream). Standing it up then ends in a side
            grasp from the far side, the grasp a side-grasped cup tipped over in the hand is held by. 0: never.
        other_side: chance that the side and diagonal grasps come from the other side of the object than the
            script would choose, where that side's corridor is clear (:func:`sim_scenes.scripted.other_side`;
            drawn from its own stream). The script's choice follows from the layout, so without this a
            demonstration's side is a function of the scene and an instruction naming it (``steer relabel
            --name-sides``) tells a policy nothing the scene does not. 0: never.
        lower_blockers: where neighbours stand in the corridors of both sides of a side or diagonal grasp,
            come from the side whose tallest blocker is lower (:func:`sim_scenes.scripted.lower_blocked_side`)
            instead of the script's preferred side, whose hand may land on a can beside the cup and stall.
    """
    validate_task(task, env.specs)
    rng = np.random.default_rng([seed, 7])  # decorrelated from the scene's placement stream
    options: dict = {}
    if task.kind == "place_upright":
        inward = lying_inward > 0 and np.random.default_rng([seed, 17]).random() < lying_inward
        options = {"lying": [task.obj], "lying_top": "inward" if inward else "outward"}
    obs = env.reset(seed=seed, options=options)
    approach = approach or choose_approach(task, env, rng)
    style = style or Style.sample(rng)
    if press_prob:  # a copy: a style the caller passed in stays as it was
        style = replace(style, press_prob=press_prob, press_rng=np.random.default_rng([seed, 13]))
    if other_side > 0 and approach != "top-down" and np.random.default_rng([seed, 19]).random() < other_side:
        flip = scripted.other_side(env, task.obj)
        if flip is not None:
            style = replace(style, side=flip)
    if lower_blockers:
        style = replace(style, lower_blockers=True)
    side = None
    if approach != "top-down":
        side = style.side or (scripted.lower_blocked_side(env, task.obj) if lower_blockers else None)
    truth = GroundTruth(
        task=task.text,
        kind=task.kind,
        object=task.obj,
        object2=task.obj2,
        approach=approach,
        approach_vector=list(scripted.grasp_pose(env, task.obj, approach, side)[1][:, 2]),
    )
    observations, actions = [], []
    aborted = False
    for label, extra, factory in plan(task, env, approach, style, rng):
        start = len(actions)
        gen: Iterator[np.ndarray] = factory()
        try:
            for action in gen:
                if record:
                    observations.append(obs)
                # Executed with the operator's noise, recorded as the clean action (scripted.Style.last_label).
                actions.append(scripted.take_label(style, action))
                obs, *_ = env.step(action)
                if len(actions) >= max_steps:
                    break
        except (SceneError, DemonstrationFailed):
            # The script refused the situation it got into (e.g. the object was knocked over on the way):
            # a failed attempt, not an error of the caller's; the collector retries with another seed.
            aborted = True
        truth.segments.append(Segment(label, start, len(actions), **extra))
        if aborted or (label == "grasp" and not env.is_grasped(task.obj)):
            break
    truth.length = len(actions)
    # Grasp and release frames: the first frame of each close / open command, as the relabeler defines them.
    grip = np.array([a[6] for a in actions]) if actions else np.zeros(0)
    truth.grasp_frames = [int(f) for f in np.nonzero((grip[1:] > 0) & (grip[:-1] < 0))[0] + 1]
    truth.release_frames = [int(f) for f in np.nonzero((grip[1:] < 0) & (grip[:-1] > 0))[0] + 1]
    truth.success = not aborted and checkers.task_success(env, task.kind, task.obj, task.obj2)
    return Demo(observations, actions, truth)
