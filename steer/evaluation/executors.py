"""Who executes one primitive command: a learned policy, or the scripted demonstrator.

The one execution protocol of the project, shared by the evaluation harness (:mod:`steer.evaluation.harness`)
and the skill API's sessions (:mod:`skills_api.session`, whose backends are executors). A :class:`Command` is
one instruction in the executor's own language: a dense STEER instruction (``"grasp the pink cup from the
side"``) or a coarse RT-1-style task (``"knock pink cup over"``), with the structured call behind it.
Executors run one command until they say it is finished or ``max_steps`` pass, stepping the environment only
through the ``step`` callable their caller hands them, so that every executor is measured (recorded, limited)
the same way.

- :class:`PolicyExecutor`: a trained policy (``steer.load_policy``); it sees only the instruction string and
  observations, so naming and steering tests are tests of the policy. When a command is finished is decided
  by the policy's termination head (``termination="head"``) or by a success detector from simulator state
  (``"state"``, :class:`sim_scenes.checkers.PrimitiveDetector`; coarse tasks have none and use the head).
- :class:`OracleExecutor`: the noise-free scripted demonstrator, which reads the structured call. It is the
  harness's own test (an ideal executor must score the oracle's known numbers) and the skill API's
  ``reference`` backend (what a perfect policy would do).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

#: Applies one action (7 values) to the environment and returns the new observation; the caller's hook for
#: recording and limits (it may raise to end the command early).
StepFn = Callable[[np.ndarray], dict[str, Any]]


@dataclass(frozen=True)
class Command:
    """One command of an evaluation program.

    Attributes:
        instruction: the text a policy receives.
        primitive: ``grasp``/``lift``/``reorient``/``place`` for dense commands, or a coarse task kind
            (``pick``, ``knock_over``, ``place_upright``, ``move_near``).
        obj: the object's scene name (the oracle's target; a policy only sees ``instruction``).
        arg: approach (grasp), target (reorient) or second object (move_near), else None.
        max_steps: step cap for this command.
        side: the side a side grasp comes from (``"left"``/``"right"``) when the instruction names it, for
            the oracle; None lets the script choose (:func:`sim_scenes.scripted.approach_vector`).
    """

    instruction: str
    primitive: str
    obj: str
    arg: str | None = None
    max_steps: int = 300
    side: str | None = None


@dataclass(frozen=True)
class CommandResult:
    """What an executor reports for one command.

    Attributes:
        steps: control steps it took.
        finished: the command ended by itself (False: cut off by ``max_steps``, or refused).
        reason: why it gave up when it refused the situation (the scripted demonstrator's message), else None.
    """

    steps: int
    finished: bool
    reason: str | None = None


@runtime_checkable
class Executor(Protocol):
    """Runs one :class:`Command` on an environment (``name``: its label in reports and recordings)."""

    name: str

    def execute(self, env: Any, command: Command, step: StepFn) -> CommandResult:
        """Run ``command`` on ``env`` (a :class:`sim_scenes.tabletop.TabletopEnv`; ``env.last_obs`` is the
        latest observation), every action through ``step``."""
        ...


#: How a learned policy's command ends: its termination head, or a success detector from simulator state.
TERMINATIONS: tuple[str, ...] = ("head", "state")

#: Who decides the gripper during a policy's command (:class:`PolicyExecutor`).
GRIPPER_MODES: tuple[str, ...] = ("policy", "hold")

#: Primitives that carry an object already held: no demonstration opens or closes the gripper in them.
HOLDING_PRIMITIVES: tuple[str, ...] = ("lift", "reorient")


class PolicyExecutor:
    """A learned policy: ``act(obs, instruction)`` each step until the command is finished or the cap.

    Args:
        policy: an object with ``act(obs, instruction)`` and optionally ``done`` and ``reset``
            (``steer.load_policy``).
        name: label in reports (e.g. ``steer`` or ``baseline``).
        termination: ``head`` (the policy's ``done``; without one a command runs to the cap) or ``state``
            (:class:`sim_scenes.checkers.PrimitiveDetector`, for the five primitives; the head otherwise).
        min_steps: steps before termination is consulted (guards against a stop at a command's first frame).
        gripper: ``policy`` (the network opens and closes the gripper at every step) or ``hold`` (in the
            primitives that carry a held object, :data:`HOLDING_PRIMITIVES`, the gripper stays closed
            whatever the network says; grasp and place, where the demonstrations close and open it, stay
            the network's).

    Raises:
        ValueError: an unknown ``termination`` or ``gripper``.
    """

    def __init__(
        self,
        policy: Any,
        name: str = "policy",
        termination: str = "state",
        min_steps: int = 3,
        gripper: str = "policy",
    ):
        if termination not in TERMINATIONS:
            raise ValueError(f"unknown termination {termination!r}; valid: {', '.join(TERMINATIONS)}")
        if gripper not in GRIPPER_MODES:
            raise ValueError(f"unknown gripper mode {gripper!r}; valid: {', '.join(GRIPPER_MODES)}")
        self.policy = policy
        self.name = name
        self.termination = termination
        self.min_steps = min_steps
        self.gripper = gripper

    def execute(self, env: Any, command: Command, step: StepFn) -> CommandResult:
        from sim_scenes.checkers import DETECTED_PRIMITIVES, PrimitiveDetector

        policy, primitive, min_steps = self.policy, command.primitive, self.min_steps
        hold = self.gripper == "hold" and primitive in HOLDING_PRIMITIVES
        if hasattr(policy, "reset"):
            policy.reset()
        detector = None
        if self.termination == "state" and primitive in DETECTED_PRIMITIVES:
            detector = PrimitiveDetector(env, primitive, command.obj, command.arg)
        head = getattr(policy, "done", None)
        obs = env.last_obs
        for n in range(command.max_steps):
            if detector is not None:
                finished = detector(env)  # checked every step: it counts a streak
            else:
                finished = head is not None and n >= min_steps and head(obs, command.instruction)
            if finished and n >= min_steps:
                return CommandResult(n, True)
            action = np.asarray(policy.act(obs, command.instruction), dtype=np.float64)
            if hold:
                action[6] = 1.0
            obs = step(action)
        return CommandResult(command.max_steps, False)


class OracleExecutor:
    """The scripted demonstrator (noise-free ``Style()``), reading the structured command.

    Args:
        seed: seed of its choices (the spot ``place`` picks near another object, a coarse task's approach).
        name: label in reports and recordings (``oracle`` in evaluation, ``reference`` in the skill API).
    """

    def __init__(self, seed: int = 0, name: str = "oracle"):
        self.seed = seed
        self.name = name

    def execute(self, env: Any, command: Command, step: StepFn) -> CommandResult:
        from sim_scenes.demonstrators import primitive_actions
        from sim_scenes.errors import DemonstrationFailed, SceneError

        rng = np.random.default_rng(self.seed)
        n = 0
        try:
            actions = primitive_actions(
                env, command.primitive, command.obj, command.arg, rng=rng, side=command.side
            )
            for action in actions:
                if n >= command.max_steps:
                    return CommandResult(n, False)
                step(action)
                n += 1
        except (SceneError, DemonstrationFailed) as err:  # the script refused the situation: not finished
            return CommandResult(n, False, str(err))
        return CommandResult(n, True)
