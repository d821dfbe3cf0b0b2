"""Who executes the commands of an evaluation episode: a learned policy, or the scripted oracle.

A :class:`Command` is one instruction the evaluation sends, in the executor's own language: a dense STEER
instruction (``"grasp the pink cup from the side"``) or a coarse RT-1-style task (``"knock pink cup over"``).
Executors run one command until they say it is finished or ``max_steps`` pass, stepping the environment only
through the ``step`` callable the harness hands them, so that every executor is measured the same way.

- :class:`PolicyExecutor`: a trained policy (``steer.load_policy``); it sees only the instruction string and
  observations, so naming and steering tests are tests of the policy.
- :class:`OracleExecutor`: the noise-free scripted demonstrator, which reads the structured call. It is the
  harness's own test: an ideal executor must score the oracle's known numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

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
    """

    instruction: str
    primitive: str
    obj: str
    arg: str | None = None
    max_steps: int = 300


class Executor(Protocol):
    """Runs one :class:`Command` on an environment."""

    name: str

    def execute(self, env: Any, command: Command, step: StepFn) -> tuple[int, bool]:
        """Run ``command``; returns ``(steps taken, finished by itself)``."""
        ...


class PolicyExecutor:
    """A learned policy: ``act(obs, instruction)`` each step until ``done(obs, instruction)`` or the cap.

    Args:
        policy: an object with ``act`` and optionally ``done`` and ``reset`` (``steer.load_policy``).
        name: label in reports (e.g. ``steer`` or ``baseline``).
        min_steps: steps before the termination head is consulted (guards against a premature stop at
            the first frame of a command).
    """

    def __init__(self, policy: Any, name: str = "policy", min_steps: int = 3):
        self.policy = policy
        self.name = name
        self.min_steps = min_steps

    def execute(self, env: Any, command: Command, step: StepFn) -> tuple[int, bool]:
        if hasattr(self.policy, "reset"):
            self.policy.reset()
        done = getattr(self.policy, "done", None)
        obs = env.last_obs
        for n in range(command.max_steps):
            if done is not None and n >= self.min_steps and done(obs, command.instruction):
                return n, True
            obs = step(np.asarray(self.policy.act(obs, command.instruction), dtype=np.float64))
        return command.max_steps, False


class OracleExecutor:
    """The scripted demonstrator (noise-free ``Style()``), reading the structured command."""

    name = "oracle"

    def __init__(self, seed: int = 0):
        self.seed = seed

    def execute(self, env: Any, command: Command, step: StepFn) -> tuple[int, bool]:
        from sim_scenes.demonstrators import primitive_actions
        from sim_scenes.errors import SceneError

        rng = np.random.default_rng(self.seed)
        n = 0
        try:
            for action in primitive_actions(env, command.primitive, command.obj, command.arg, rng=rng):
                if n >= command.max_steps:
                    return n, False
                step(action)
                n += 1
        except SceneError:  # the script refused the situation (e.g. nothing held): not finished
            return n, False
        return n, True
