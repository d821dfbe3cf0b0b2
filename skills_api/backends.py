"""Execution backends: what actually moves the robot for one skill call.

A backend is an :class:`~steer.evaluation.executors.Executor`, the protocol the evaluation harness runs too:
it receives a :class:`~steer.evaluation.executors.Command` (the exact instruction string the policy was
trained on, built by :mod:`relabel.templates`, with the structured call it came from) and steps the
environment until the primitive terminates or ``max_steps`` is reached. Two backends exist:

- ``"reference"``: the scripted demonstrator primitives of :mod:`sim_scenes.scripted`, noise-free
  (:class:`~steer.evaluation.executors.OracleExecutor` named ``reference``). It shows what a perfect System 1
  would do, so planners and programs can be tested apart from policy quality. It reads the structured call,
  not the instruction text.
- :class:`PolicyBackend` (``"policy"``): the learned language-conditioned policy, loaded lazily with
  ``steer.load_policy(path)``. It only ever sees the instruction string and observations.

Every step goes through the ``step`` callable the session passes in, so that recording, workspace checks
and step budgets apply to all backends the same way.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

from relabel.templates import parse_instruction
from skills_api.errors import BackendUnavailable
from steer.evaluation.executors import (
    GRIPPER_MODES,
    TERMINATIONS,
    Command,
    CommandResult,
    Executor,
    OracleExecutor,
    PolicyExecutor,
    StepFn,
)

#: Backend names accepted by :func:`make_backend` (``auto`` = the learned policy when a checkpoint is given or
#: shipped, else the scripted reference).
BACKEND_NAMES: tuple[str, ...] = ("auto", "reference", "policy")


class StopCall(Exception):
    """Raised by a session's ``step`` callable to end the current call early (budget or workspace)."""

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


class PolicyBackend:
    """The learned policy as a backend, loaded lazily with ``steer.load_policy(checkpoint)``.

    The policy object provides ``reset()`` (optional), ``act(obs, instruction) -> action`` (7 values) and
    optionally ``done(obs, instruction) -> bool`` for the primitive's termination; without ``done`` a call
    with ``termination="head"`` runs for ``max_steps`` and counts as terminated. Each call runs through a
    :class:`~steer.evaluation.executors.PolicyExecutor`, as ``steer eval`` runs it.

    Args:
        checkpoint: the policy checkpoint directory.
        termination: ``head`` (the policy's ``done``) or ``state`` (a success detector from simulator state,
            :class:`sim_scenes.checkers.PrimitiveDetector`), as in ``steer eval --termination``.
        gripper: ``policy`` (the network opens and closes the gripper at every step) or ``hold`` (lift and
            reorient keep it closed), as in ``steer eval --gripper``.

    ``knows_place_near`` (set by :meth:`load`): whether the checkpoint was trained on targeted place
    instructions ("place X near Y"); ``place(obj, near=...)`` is refused with the fix when it was not.
    ``knows_move``: whether it was trained on "move X over Y"; ``move(obj, over)`` is refused otherwise.
    ``knows_sides`` likewise: whether it was trained on grasps that name their side (``steer relabel
    --name-sides``); ``grasp(obj, "side", side=...)`` is refused with the fix when it was not.
    """

    name = "policy"

    def __init__(
        self, checkpoint: str | os.PathLike[str], termination: str = "state", gripper: str = "policy"
    ):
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
        self.knows_move = False

    def load(self) -> Any:
        """Load (once) and return the policy; raises :class:`BackendUnavailable` with the fix if it cannot."""
        if self._policy is not None:
            return self._policy
        import steer

        if not os.path.exists(self.checkpoint):
            raise BackendUnavailable(
                f"policy checkpoint {self.checkpoint!r} does not exist; pass --checkpoint PATH"
            )
        self._policy = steer.load_policy(self.checkpoint)
        # read before the session embeds new texts: the vocabulary as trained
        vocabulary = getattr(getattr(self._policy, "embedder", None), "vocabulary", {})
        names = list(getattr(getattr(self._policy, "config", None), "object_names", None) or [])
        said = [parse_instruction(t, names) for t in vocabulary]
        self.knows_place_near = any(p.primitive == "place" and p.near is not None for p in said)
        self.knows_sides = any(p.side is not None for p in said)
        self.knows_move = any(p.primitive == "move" for p in said)
        return self._policy

    def execute(self, env: Any, command: Command, step: StepFn) -> CommandResult:
        """Feed the instruction and observations to the policy until it says done or ``max_steps``."""
        policy = self.load()
        if command.primitive == "place" and command.arg is not None and not self.knows_place_near:
            raise BackendUnavailable(
                f"checkpoint {self.checkpoint!r} was trained without targeted place instructions, so it does "
                f"not know {command.instruction!r}; retrain it on a dataset relabeled by this version (its "
                "'move X near Y' demonstrations become 'place X near Y'), use the reference backend, or call "
                "place(obj) without near"
            )
        if command.primitive == "move" and not self.knows_move:
            raise BackendUnavailable(
                f"checkpoint {self.checkpoint!r} was trained without 'move X over Y' instructions, so it does not "
                f"know {command.instruction!r}; retrain it with 'move X over Y' demonstrations (steer collect "
                "--tasks 'move pink cup over blue bowl', then steer relabel) or use the reference backend"
            )
        if command.side is not None and not self.knows_sides:
            raise BackendUnavailable(
                f"checkpoint {self.checkpoint!r} was trained without named sides, so it does not know "
                f"{command.instruction!r}; retrain it on data relabeled with `steer relabel --name-sides`, use "
                "the reference backend, or call grasp(obj, 'side') without side"
            )
        executor = PolicyExecutor(policy, self.name, self.termination, gripper=self.gripper)
        result = executor.execute(env, command, step)
        no_termination = self.termination == "head" and not hasattr(policy, "done")
        return dataclasses.replace(result, finished=result.finished or no_termination)


def _shipped_policy() -> str | None:
    """The shipped checkpoint directory (``steer.DEFAULT_POLICY``), or None when it holds no weights."""
    from steer import DEFAULT_POLICY

    return str(DEFAULT_POLICY) if (DEFAULT_POLICY / "model.safetensors").is_file() else None


def make_backend(name: str = "auto", checkpoint: str | None = None) -> Executor:
    """Backend by name: ``reference``, ``policy`` or ``auto``.

    ``policy`` loads ``checkpoint`` (argument or ``STEER_POLICY`` environment variable), else the shipped
    checkpoint (``steer.DEFAULT_POLICY``). ``auto`` (the default) is the learned policy whenever one of those
    exists, and the scripted reference only when no checkpoint is given and none is shipped.
    """
    checkpoint = checkpoint or os.environ.get("STEER_POLICY") or None
    if name == "auto":
        name = "policy" if checkpoint or _shipped_policy() else "reference"
    if name == "reference":
        return OracleExecutor(name="reference")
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
