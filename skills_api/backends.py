"""Execution backends: what actually moves the robot for one skill call.

A backend receives the exact instruction string the policy was trained on (built by
:mod:`relabel.templates`), plus the structured call it came from, and steps the environment until the
primitive terminates or ``max_steps`` is reached. Two backends exist:

- :class:`ReferenceBackend` (``"reference"``): the scripted demonstrator primitives of
  :mod:`sim_scenes.scripted`, noise-free. It is the *reference* backend: it shows what a perfect System 1
  would do, so planners and programs can be tested apart from policy quality. It reads the structured call,
  not the instruction text.
- :class:`PolicyBackend` (``"policy"``): the learned language-conditioned policy, loaded lazily with
  ``steer.load_policy(path)`` (issue 4). It only ever sees the instruction string and observations.

Every step goes through the ``step`` callable the session passes in, so that recording, workspace checks
and step budgets apply to all backends the same way.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from relabel.templates import parse_instruction
from skills_api.errors import BackendUnavailable

StepFn = Callable[[np.ndarray], dict[str, Any]]

#: Backend names accepted by :func:`make_backend` (``auto`` = the learned policy when a checkpoint is given or
#: shipped, else the scripted reference).
BACKEND_NAMES: tuple[str, ...] = ("auto", "reference", "policy")


class StopCall(Exception):
    """Raised by a session's ``step`` callable to end the current call early (budget or workspace)."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


@dataclass
class BackendResult:
    """What a backend reports for one call.

    Attributes:
        steps: control steps it took.
        terminated: the primitive reached its own termination (False when cut off by ``max_steps``).
    """

    steps: int
    terminated: bool


@runtime_checkable
class Backend(Protocol):
    """Executes one primitive call on an environment."""

    name: str

    def execute(
        self,
        env: Any,
        instruction: str,
        primitive: str,
        obj: str,
        arg: str | None,
        max_steps: int,
        step: StepFn,
        side: str | None = None,
    ) -> BackendResult:
        """Run ``instruction`` (primitive ``primitive`` on ``obj`` with ``arg``) for at most ``max_steps`` steps.

        Args:
            env: a :class:`sim_scenes.tabletop.TabletopEnv` (``env.last_obs`` is the latest observation).
            instruction: the policy-language string, e.g. ``"grasp the pink cup from the side"``.
            primitive: ``grasp``, ``lift``, ``reorient`` or ``place``.
            obj: the object's scene name.
            arg: the approach for grasp, the target for reorient, the object to place near for place, else None.
            max_steps: hard cap on control steps for this call.
            step: apply one action (7 values); raises :class:`StopCall` to end the call early.
            side: a side grasp's named side (``"left"``/``"right"``), which ``instruction`` says too; None
                when the call leaves the side to the robot.
        """
        ...


@dataclass
class ReferenceConfig:
    """Settings of the scripted reference backend.

    Attributes:
        lift_height: metres the object is raised by ``lift``.
        place_near_seed: seed of the spot chooser for ``place(obj, near=...)`` (deterministic spots).
    """

    lift_height: float = 0.12
    place_near_seed: int = 0


class ReferenceBackend:
    """The scripted demonstrator as a backend (the *reference* backend; noise-free ``Style()``)."""

    name = "reference"

    def __init__(self, config: ReferenceConfig | None = None):
        self.config = config or ReferenceConfig()

    def _actions(self, env: Any, primitive: str, obj: str, arg: str | None, side: str | None = None):
        from sim_scenes.demonstrators import primitive_actions

        rng = np.random.default_rng(self.config.place_near_seed)
        return primitive_actions(
            env, primitive, obj, arg, rng=rng, lift_height=self.config.lift_height, side=side
        )

    def execute(
        self,
        env: Any,
        instruction: str,
        primitive: str,
        obj: str,
        arg: str | None,
        max_steps: int,
        step: StepFn,
        side: str | None = None,
    ) -> BackendResult:
        """Run the scripted primitive for the call (``instruction`` is recorded by the session, not parsed)."""
        n = 0
        for action in self._actions(env, primitive, obj, arg, side):
            if n >= max_steps:
                return BackendResult(n, False)
            step(action)
            n += 1
        return BackendResult(n, True)


class PolicyBackend:
    """The learned policy as a backend, loaded lazily with ``steer.load_policy(checkpoint)``.

    The policy object is expected to provide ``reset()`` (optional), ``act(obs, instruction) -> action`` (7
    values) and optionally ``done(obs, instruction) -> bool`` for the primitive's termination; without
    ``done`` a call runs for ``max_steps``. This is the contract issue 4's ``steer.load_policy`` must meet.

    Args:
        checkpoint: the policy checkpoint directory.
        termination: ``head`` (the policy's ``done``) or ``state`` (a success detector from simulator state,
            :class:`sim_scenes.checkers.PrimitiveDetector`), as in ``steer eval --termination``.
        gripper: ``policy`` (the network opens and closes the gripper at every step) or ``hold`` (lift and
            reorient keep it closed), as in ``steer eval --gripper``.

    ``knows_place_near`` (set by :meth:`load`): whether the checkpoint was trained on targeted place
    instructions ("place X near Y"); ``place(obj, near=...)`` is refused with the fix when it was not.
    ``knows_sides`` likewise: whether it was trained on grasps that name their side (``steer relabel
    --name-sides``); ``grasp(obj, "side", side=...)`` is refused with the fix when it was not.
    """

    name = "policy"

    def __init__(
        self, checkpoint: str | os.PathLike[str], termination: str = "state", gripper: str = "policy"
    ):
        from steer.evaluation.executors import GRIPPER_MODES, TERMINATIONS

        if termination not in TERMINATIONS:
            raise BackendUnavailable(f"unknown termination {termination!r}; valid: {', '.join(TERMINATIONS)}")
        if gripper not in GRIPPER_MODES:
            raise BackendUnavailable(f"unknown gripper mode {gripper!r}; valid: {', '.join(GRIPPER_MODES)}")
        self.checkpoint = str(checkpoint)
        self.termination = termination
        self.gripper = gripper
        self._policy: Any = None
        self.knows_place_near = False
        self.knows_sides = False

    def load(self) -> Any:
        """Load (once) and return the policy; raises :class:`BackendUnavailable` with the fix if it cannot."""
        if self._policy is not None:
            return self._policy
        import steer

        loader = getattr(steer, "load_policy", None)
        if loader is None:
            raise BackendUnavailable(
                "the learned-policy backend needs steer.load_policy(path), which this version of steer does "
                "not provide yet (the policy issue); use the reference backend (--backend reference)"
            )
        if not os.path.exists(self.checkpoint):
            raise BackendUnavailable(
                f"policy checkpoint {self.checkpoint!r} does not exist; pass --checkpoint PATH"
            )
        self._policy = loader(self.checkpoint)
        # read before the session embeds new texts: the vocabulary as trained
        vocabulary = getattr(getattr(self._policy, "embedder", None), "vocabulary", {})
        names = list(getattr(getattr(self._policy, "config", None), "object_names", None) or [])
        said = [parse_instruction(t, names) for t in vocabulary]
        self.knows_place_near = any(p.primitive == "place" and p.near is not None for p in said)
        self.knows_sides = any(p.side is not None for p in said)
        return self._policy

    def execute(
        self,
        env: Any,
        instruction: str,
        primitive: str,
        obj: str,
        arg: str | None,
        max_steps: int,
        step: StepFn,
        side: str | None = None,
    ) -> BackendResult:
        """Feed ``instruction`` and observations to the policy until it says done or ``max_steps``."""
        from steer.evaluation.executors import run_policy_call

        policy = self.load()
        if primitive == "place" and arg is not None and not self.knows_place_near:
            raise BackendUnavailable(
                f"checkpoint {self.checkpoint!r} was trained without targeted place instructions, so it does "
                f"not know {instruction!r}; retrain it on a dataset relabeled by this version (its 'move X "
                "near Y' demonstrations become 'place X near Y'), use the reference backend, or call "
                "place(obj) without near"
            )
        if side is not None and not self.knows_sides:
            raise BackendUnavailable(
                f"checkpoint {self.checkpoint!r} was trained without named sides, so it does not know "
                f"{instruction!r}; retrain it on data relabeled with `steer relabel --name-sides`, use the "
                "reference backend, or call grasp(obj, 'side') without side"
            )
        steps, finished = run_policy_call(
            env,
            policy,
            instruction,
            primitive,
            obj,
            arg,
            max_steps,
            step,
            self.termination,
            gripper=self.gripper,
        )
        no_termination = self.termination == "head" and not hasattr(policy, "done")
        return BackendResult(steps, finished or no_termination)


def _shipped_policy() -> str | None:
    """The shipped checkpoint directory (``steer.DEFAULT_POLICY``), or None when it holds no weights."""
    from steer import DEFAULT_POLICY

    return str(DEFAULT_POLICY) if (DEFAULT_POLICY / "model.safetensors").is_file() else None


def make_backend(name: str = "auto", checkpoint: str | None = None) -> Backend:
    """Backend by name: ``reference``, ``policy`` or ``auto``.

    ``policy`` loads ``checkpoint`` (argument or ``STEER_POLICY`` environment variable), else the shipped
    checkpoint (``steer.DEFAULT_POLICY``). ``auto`` (the default) is the learned policy whenever one of those
    exists, and the scripted reference only when no checkpoint is given and none is shipped.
    """
    checkpoint = checkpoint or os.environ.get("STEER_POLICY") or None
    if name == "auto":
        name = "policy" if checkpoint or _shipped_policy() else "reference"
    if name == "reference":
        return ReferenceBackend()
    if name == "policy":
        if not checkpoint:
            shipped = _shipped_policy()
            if shipped is None:
                from steer import DEFAULT_POLICY

                raise BackendUnavailable(
                    "the policy backend needs a checkpoint: pass --checkpoint PATH or set STEER_POLICY "
                    f"(no shipped checkpoint at {DEFAULT_POLICY})"
                )
            checkpoint = shipped
        return PolicyBackend(checkpoint)
    raise BackendUnavailable(f"unknown backend {name!r}; valid: {', '.join(BACKEND_NAMES)}")
