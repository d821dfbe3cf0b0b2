"""The evaluation harness: episodes of commands, scored from simulator state, grouped into suites.

A suite is a list of :class:`Trial` (scene, seed, reset options, one program per language) plus a scorer that
turns the finished episode into named outcomes. :func:`run_trials` runs trials with one executor and
returns plain-data rows; :mod:`steer.evaluation.report` summarises them.

Programs come in two languages, because the baseline only knows its training labels:

- ``dense``: STEER's primitive instructions, e.g. pouring is five commands ("grasp the pink cup from the
  side", "lift the pink cup", "reorient the pink cup to be horizontal", "reorient the pink cup to be
  vertical", "place the pink cup");
- ``original``: RT-1-style coarse tasks, the best program they allow (pouring: "knock pink cup over", then
  "place pink cup upright").

Suites:

- ``steerability``: "grasp X <approach>" for every object and approach it allows; the executed approach is
  measured from the wrist orientation at the grasp (the frame the gripper is commanded closed, as the relabeler
  defines it) and named by the relabeler's anchors. Both languages receive the same dense command (the
  baseline has no other way to be asked for an approach).
- ``new_objects`` (scene ``tabletop_novel``): kettle from the top (lifted), potted plant from the side
  (lifted, plant untouched), apple in clutter (lifted, the blocks undisturbed); partial success = the object
  was grasped at some point.
- ``pouring``: scored as the paper scores it (:class:`sim_scenes.checkers.PourJudge`): success = the cup
  emptied and back upright on the table without ever lying on its side or being set down between the
  carry and the final place; emptied and upright after a knock-over (the baseline's program) is a half
  success; the paper's score is full + half/2. Also: balls in the blue bowl, and ``into_bowl`` (at least
  3/4 of the balls in the bowl, the cup upright, clean). With
  ``pour_side="named"`` the first command names the side to grasp from ("grasp the pink cup from the left
  side"), the side a person looking at the table would say: the one the scripted demonstrator takes
  (from the robot's midline outwards, unless a neighbour stands in that corridor), read after the reset.
- ``naming``: grasp + lift with paraphrased, over-specified and generic names (``relabel.templates``).
- ``sides`` (asked for by name, not part of ``all``; for policies relabeled with ``--name-sides``): "grasp X
  from the left side" and "... right side" for the cup and the can; the executed side is read from the
  wrist at the close (:func:`steer_common.rotations.approach_side`), scored as steerability is.
- ``move_near`` (asked for by name, not part of ``all``): the cup, the can and the block carried to the blue
  bowl, the demo's "move X near Y" as the stub planner writes it (grasp, lift, "place X near the blue
  bowl"); success is the task's checker (footprints under 10 cm apart, set down, moved over 3 cm), beside
  the gap left and the distance moved.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from relabel.templates import (
    APPROACH_PHRASES,
    SIDE_PHRASES,
    grasp_instruction,
    lift_instruction,
    move_instruction,
    name_variants,
    original_task,
    place_instruction,
    reorient_instruction,
)
from steer.evaluation.executors import Command, Executor
from steer_common.rotations import approach_side

SUITES: tuple[str, ...] = ("steerability", "new_objects", "pouring", "naming")
LANGUAGES: tuple[str, ...] = ("dense", "original")

#: Step caps per command (scripted grasps take 150-400 steps, the other primitives 30-150).
GRASP_STEPS, LIFT_STEPS, REORIENT_STEPS, PLACE_STEPS, TASK_STEPS = 450, 120, 240, 200, 800
MOVE_STEPS = 200
#: Setting a cup down beside the bowl from over it: the demonstrator's carry and descent take up to 300 steps.
PLACE_NEAR_STEPS = 400
#: Steps of holding still (arm at rest, last gripper command) after a program, before it is scored.
SETTLE_STEPS = 10
#: An object counts as undisturbed when it moved less than this (metres).
UNDISTURBED_M = 0.02


class EvalError(ValueError):
    """An evaluation was asked for that cannot run; the message names the valid choices."""


@dataclass
class EpisodeLog:
    """What happened in one episode, beyond the final simulator state.

    Attributes:
        steps: control steps in all (the program's, then :data:`SETTLE_STEPS` of holding still).
        commands: per command ``{"instruction", "steps", "finished"}``.
        close_approach: approach vector (gripper +z in the world) at the first frame the gripper was
            commanded closed, or None if it never closed.
        grasped: objects that were held (both finger pads in contact) at some step.
        judge: the trial's step-by-step judge (:attr:`Trial.judge`), fed every step, or None.
        seconds: wall time.
    """

    steps: int = 0
    commands: list[dict[str, Any]] = field(default_factory=list)
    close_approach: np.ndarray | None = None
    grasped: set[str] = field(default_factory=set)
    judge: Any = None
    seconds: float = 0.0


Scorer = Callable[[Any, EpisodeLog], dict[str, Any]]


@dataclass
class Trial:
    """One evaluation episode.

    Attributes:
        suite: suite name.
        case: the condition within the suite (e.g. ``"pink cup/side"``).
        scene: scene preset.
        seed: reset seed (object placement).
        programs: per language, the commands to send, or a function of the environment just reset that
            returns them (a program chosen by looking at the scene).
        scorer: outcomes from the final state and the log.
        options: reset options (``{"lying": [...]}``).
        watch: objects whose grasps are tracked in :attr:`EpisodeLog.grasped`.
        judge: makes, after the reset, a callable fed the environment after every step (it lands in
            :attr:`EpisodeLog.judge` for the scorer: the pour's :class:`~sim_scenes.checkers.PourJudge`).
    """

    suite: str
    case: str
    scene: str
    seed: int
    programs: dict[str, list[Command] | Callable[[Any], list[Command]]]
    scorer: Scorer
    options: dict[str, Any] = field(default_factory=dict)
    watch: tuple[str, ...] = ()
    judge: Callable[[], Callable[[Any], None]] | None = None


def run_episode(env: Any, executor: Executor, trial: Trial, language: str) -> tuple[EpisodeLog, dict]:
    """Reset ``env`` for ``trial``, send its program in ``language``, and score the result."""
    t0 = time.perf_counter()
    env.reset(seed=trial.seed, options=trial.options or None)
    log = EpisodeLog(judge=trial.judge() if trial.judge else None)
    last_grip = [-1.0]

    def step(action: np.ndarray) -> dict[str, Any]:
        if action[6] > 0 and last_grip[0] <= 0 and log.close_approach is None:
            from steer_common.rotations import quat_to_matrix

            log.close_approach = quat_to_matrix(env.last_obs["eef_quat"])[:, 2].copy()
        last_grip[0] = float(action[6])
        obs, *_ = env.step(action)
        log.steps += 1
        for name in trial.watch:
            if name not in log.grasped and env.is_grasped(name):
                log.grasped.add(name)
        if log.judge is not None:
            log.judge(env)
        return obs

    program = trial.programs[language]
    for command in program(env) if callable(program) else program:
        result = executor.execute(env, command, step)
        log.commands.append(
            {"instruction": command.instruction, "steps": result.steps, "finished": result.finished}
        )
    # Hold still with the last gripper command before scoring: an executor that stops right after commanding
    # the gripper closed has not yet closed the fingers (the scripted grasp holds for 10 steps itself).
    hold = np.zeros(7)
    hold[6] = last_grip[0]
    for _ in range(SETTLE_STEPS):
        step(hold)
    log.seconds = time.perf_counter() - t0
    return log, trial.scorer(env, log)


# ---------------------------------------------------------------------------------------------------------
# Suites


def _executed_approach(log: EpisodeLog) -> str:
    if log.close_approach is None:
        return "none"
    from relabel.anchors import LabelMap

    return str(LabelMap().label(log.close_approach[None])[0])


def _lift_scorer(obj: str, avoid_parts: bool = False, undisturbed: tuple[str, ...] = ()) -> Scorer:
    def score(env: Any, log: EpisodeLog) -> dict[str, Any]:
        from sim_scenes import checkers

        lifted = checkers.lifted(env, obj)
        parts_ok = not (set(env.geometry[obj].avoid_geoms) & env.touched[obj]) if avoid_parts else True
        others_ok = all(checkers.moved(env, o) < UNDISTURBED_M for o in undisturbed)
        grasped = obj in log.grasped
        return {
            "success": bool(lifted and parts_ok and others_ok),
            "partial": bool(grasped),
            "lifted": bool(lifted),
            "avoided": bool(parts_ok and others_ok),
            "approach": _executed_approach(log),
        }

    return score


def _match_scorer(obj: str, want: str, executed: Callable[[EpisodeLog], str | None]) -> Scorer:
    """Scores whether the executed approach or side (``executed(log)``; None: never closed) is ``want``."""

    def score(env: Any, log: EpisodeLog) -> dict[str, Any]:
        got = executed(log)
        return {
            "commanded": want,
            "executed": got or "none",
            "match": got == want,
            "grasped": bool(env.is_grasped(obj)),
        }

    return score


def _executed_side(log: EpisodeLog) -> str | None:
    return approach_side(log.close_approach) if log.close_approach is not None else None


def _grasp_then_lift(obj: str, approach: str, name: str | None = None) -> list[Command]:
    said = name or obj
    return [
        Command(grasp_instruction(said, approach), "grasp", obj, approach, GRASP_STEPS),
        Command(lift_instruction(said), "lift", obj, None, LIFT_STEPS),
    ]


def _pick_programs(obj: str, approach: str, said: str | None = None) -> dict[str, list[Command]]:
    """Grasp + lift (dense) or the coarse "pick" (original), calling the object ``said`` (default ``obj``)."""
    said = said or obj
    return {
        "dense": _grasp_then_lift(obj, approach, name=said),
        "original": [Command(original_task("pick", said), "pick", obj, None, TASK_STEPS)],
    }


def _seeds(episodes: int, seed: int, **trial: Any) -> list[Trial]:
    """``episodes`` trials of one case, on the seeds ``seed``, ``seed + 1``, ... (``trial``: the other fields)."""
    return [Trial(seed=seed + i, **trial) for i in range(episodes)]


def _grasp_trials(
    episodes: int, seed: int, suite: str, cases: list[tuple[str, str, str | None, str]], executed: Callable
) -> list[Trial]:
    """One grasp per ``(object, approach, side, wanted)`` case on the tabletop, scored on whether
    ``executed(log)`` is ``wanted``. Both languages get the same dense command: the baseline has no other way
    to be asked for an approach or a side."""
    trials = []
    for obj, approach, side, want in cases:
        program = [Command(grasp_instruction(obj, approach, side), "grasp", obj, approach, GRASP_STEPS, side)]
        trials += _seeds(
            episodes,
            seed,
            suite=suite,
            case=f"{obj}/{want}",
            scene="tabletop",
            programs={"dense": program, "original": program},
            scorer=_match_scorer(obj, want, executed),
            watch=(obj,),
        )
    return trials


def steerability_trials(episodes: int, seed: int) -> list[Trial]:
    """Every tabletop object x every approach it allows, ``episodes`` seeds each."""
    from sim_scenes.objects import KIND_APPROACHES
    from sim_scenes.tabletop import scene_config

    objects = scene_config("tabletop").objects
    cases = [(o.name, a, None, a) for o in objects for a in KIND_APPROACHES[o.kind]]
    return _grasp_trials(episodes, seed, "steerability", cases, _executed_approach)


def new_object_trials(episodes: int, seed: int) -> list[Trial]:
    """Kettle from the top, potted plant from the side, apple in clutter (scene ``tabletop_novel``)."""
    cases = [
        ("white kettle", "top-down", {}),
        ("potted plant", "side", {"avoid_parts": True}),
        ("red apple", "top-down", {"undisturbed": ("green block", "yellow block")}),
    ]
    trials = []
    for obj, approach, extra in cases:
        trials += _seeds(
            episodes,
            seed,
            suite="new_objects",
            case=obj,
            scene="tabletop_novel",
            programs=_pick_programs(obj, approach),
            scorer=_lift_scorer(obj, **extra),
            watch=(obj,),
        )
    return trials


def pouring_program(
    cup: str = "pink cup", side: str | None = None, into: str | None = "blue bowl"
) -> dict[str, list[Command]]:
    """The pouring programs: the STEER commands, or the best the coarse tasks allow (knock over, upright).

    ``side`` (``"left"``/``"right"``) names the side of the first command's grasp; None says "from the side".
    ``into``: the container poured into: the cup is carried over it ("move the pink cup over the blue bowl")
    before it is tipped and set down beside it after (straight down it would land on the rim); None pours
    where the cup was lifted and sets it down there.
    """
    carry = [] if into is None else [Command(move_instruction(cup, into), "move", cup, into, MOVE_STEPS)]
    return {
        "dense": [
            Command(grasp_instruction(cup, "side", side), "grasp", cup, "side", GRASP_STEPS, side),
            Command(lift_instruction(cup), "lift", cup, None, LIFT_STEPS),
            *carry,
            Command(reorient_instruction(cup, "horizontal"), "reorient", cup, "horizontal", REORIENT_STEPS),
            Command(reorient_instruction(cup, "vertical"), "reorient", cup, "vertical", REORIENT_STEPS),
            Command(
                place_instruction(cup, into),
                "place",
                cup,
                into,
                PLACE_STEPS if into is None else PLACE_NEAR_STEPS,
            ),
        ],
        "original": [
            Command(original_task("knock_over", cup), "knock_over", cup, None, TASK_STEPS),
            Command(original_task("place_upright", cup), "place_upright", cup, None, TASK_STEPS),
        ],
    }


#: How the pouring program's grasp is worded: ``plain`` "from the side", ``named`` "from the left side".
POUR_SIDES: tuple[str, ...] = ("plain", "named")


def pouring_trials(episodes: int, seed: int, pour_side: str = "plain", pour_into: bool = True) -> list[Trial]:
    """Pour the balls out of the pink cup; ``episodes`` seeds. ``pour_side``: :data:`POUR_SIDES`.

    ``pour_into``: the dense program carries the cup over the bowl first (for an executor that knows "move
    X over Y"); otherwise it tips the cup where it was lifted and sets it down there.
    """
    into = "blue bowl" if pour_into else None
    if pour_side not in POUR_SIDES:
        raise EvalError(f"unknown pour side {pour_side!r}; valid: {', '.join(POUR_SIDES)}")

    def score(env: Any, log: EpisodeLog) -> dict[str, Any]:
        from sim_scenes import checkers

        s = log.judge.score(env)
        return {
            "success": s["full"],
            "half": s["half"],
            "credit": s["credit"],
            "partial": bool(s["balls_left"] < s["balls"]),
            "balls_left": int(s["balls_left"]),
            "balls_in_bowl": int(s["balls_in_bowl"]),
            "into_bowl": s["into_bowl"],
            "knocked": s["knocked"],
            "set_down": s["set_down"],
            "cup_upright": bool(checkers.is_upright(env, "pink cup") and checkers.on_table(env, "pink cup")),
        }

    def judge() -> Any:
        from sim_scenes.checkers import PourJudge

        return PourJudge("pink cup", "blue bowl")

    programs: dict[str, Any] = pouring_program(into=into)
    if pour_side == "named":
        from sim_scenes.scripted import side_with_room

        # the side the scripted demonstrator comes from, read from the scene after the reset
        programs["dense"] = lambda env: pouring_program("pink cup", side_with_room(env, "pink cup"), into)[
            "dense"
        ]
    return _seeds(
        episodes,
        seed,
        suite="pouring",
        case="pink cup",
        scene="tabletop",
        programs=programs,
        scorer=score,
        watch=("pink cup",),
        judge=judge,
    )


#: Objects and grasp strategies of the naming suite, per scene.
NAMING_TARGETS: tuple[tuple[str, str, str], ...] = (
    ("tabletop", "pink cup", "side"),
    ("tabletop", "red can", "top-down"),
    ("tabletop_novel", "white kettle", "top-down"),
)


def naming_trials(episodes: int, seed: int) -> list[Trial]:
    """Grasp + lift with the scene name and each variant of :func:`relabel.templates.name_variants`."""
    from sim_scenes.tabletop import scene_config

    trials = []
    for scene, obj, approach in NAMING_TARGETS:
        kind = next(o.kind for o in scene_config(scene).objects if o.name == obj)
        variants = {"canonical": obj, **name_variants(obj, kind)}
        for form, said in variants.items():
            trials += _seeds(
                episodes,
                seed,
                suite="naming",
                case=f"{obj}/{form}:{said}",
                scene=scene,
                programs=_pick_programs(obj, approach, said),
                scorer=_lift_scorer(obj),
                watch=(obj,),
            )
    return trials


def side_trials(episodes: int, seed: int) -> list[Trial]:
    """ "grasp X from the left side" and "... from the right side" for the objects a side grasp suits."""
    from sim_scenes.objects import KIND_APPROACHES
    from sim_scenes.tabletop import scene_config

    objects = [o for o in scene_config("tabletop").objects if "side" in KIND_APPROACHES[o.kind]]
    cases = [(o.name, "side", side, side) for o in objects for side in SIDE_PHRASES]
    return _grasp_trials(episodes, seed, "sides", cases, _executed_side)


#: The destination of the move-near suite, and the kinds it carries there.
MOVE_NEAR_DESTINATION = "blue bowl"
MOVE_NEAR_KINDS: tuple[str, ...] = ("cup", "can", "block")


def move_near_trials(episodes: int, seed: int) -> list[Trial]:
    """Carry each object to the blue bowl: grasp, lift, "place X near the blue bowl" (dense; the grasp the
    stub planner takes, :func:`sim_scenes.objects.default_grasp`) or the coarse "move X near blue bowl"
    (original)."""
    from sim_scenes.objects import default_grasp
    from sim_scenes.tabletop import scene_config

    bowl = MOVE_NEAR_DESTINATION

    def score(env: Any, log: EpisodeLog, obj: str) -> dict[str, Any]:
        from sim_scenes import checkers

        return {
            "success": checkers.task_success(env, "move_near", obj, bowl),
            "partial": obj in log.grasped,
            "gap_cm": round(100 * checkers.footprint_gap(env, obj, bowl), 1),  # at the end
            "moved_cm": round(100 * checkers.moved(env, obj), 1),  # a block set down where it stood: ~0
        }

    trials = []
    for spec in scene_config("tabletop").objects:
        if spec.kind not in MOVE_NEAR_KINDS:
            continue
        obj, approach = spec.name, default_grasp(spec.kind)
        programs = {
            "dense": [
                *_grasp_then_lift(obj, approach),
                Command(place_instruction(obj, bowl), "place", obj, bowl, PLACE_STEPS),
            ],
            "original": [Command(original_task("move_near", obj, bowl), "move_near", obj, bowl, TASK_STEPS)],
        }
        trials += _seeds(
            episodes,
            seed,
            suite="move_near",
            case=obj,
            scene="tabletop",
            programs=programs,
            scorer=partial(score, obj=obj),
            watch=(obj,),
        )
    return trials


SUITE_BUILDERS: dict[str, Callable[[int, int], list[Trial]]] = {
    "steerability": steerability_trials,
    "new_objects": new_object_trials,
    "pouring": pouring_trials,
    "naming": naming_trials,
    "sides": side_trials,
    "move_near": move_near_trials,
}


def build_trials(
    suite: str, episodes: int, seed: int, pour_side: str = "plain", pour_into: bool = True
) -> list[Trial]:
    """Trials of one suite (or ``all``); ``pour_side`` words the pouring grasp (:data:`POUR_SIDES`),
    ``pour_into`` carries the cup over the bowl first (:func:`pouring_trials`)."""
    if suite not in (*SUITE_BUILDERS, "all"):
        raise EvalError(f"unknown suite {suite!r}; valid: {', '.join(SUITE_BUILDERS)}, all")
    if episodes < 1:
        raise EvalError("--episodes must be at least 1")
    builders = SUITE_BUILDERS | {"pouring": partial(pouring_trials, pour_side=pour_side, pour_into=pour_into)}
    names = SUITES if suite == "all" else (suite,)
    return [t for name in names for t in builders[name](episodes, seed)]


def run_trials(
    executor: Executor, language: str, trials: list[Trial], envs: dict[str, Any] | None = None
) -> Iterator[dict[str, Any]]:
    """Run ``trials`` with ``executor`` in ``language``; yields one plain-data row per episode.

    ``envs`` caches one environment per scene (built on first use; pass a dict to reuse them across calls).
    """
    if language not in LANGUAGES:
        raise EvalError(f"unknown language {language!r}; valid: {', '.join(LANGUAGES)}")
    from sim_scenes.tabletop import TabletopEnv, scene_config

    envs = {} if envs is None else envs
    for trial in trials:
        if trial.scene not in envs:
            envs[trial.scene] = TabletopEnv(scene_config(trial.scene))
        log, outcome = run_episode(envs[trial.scene], executor, trial, language)
        yield {
            "suite": trial.suite,
            "case": trial.case,
            "seed": trial.seed,
            "executor": executor.name,
            "language": language,
            "steps": log.steps,
            "seconds": round(log.seconds, 3),
            "commands": log.commands,
            **outcome,
        }


__all__ = [
    "APPROACH_PHRASES",
    "Command",
    "EpisodeLog",
    "EvalError",
    "POUR_SIDES",
    "SUITES",
    "Trial",
    "build_trials",
    "pouring_program",
    "run_episode",
    "run_trials",
]
