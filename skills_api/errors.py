"""Exceptions raised by ``skills_api``: each message names the problem and, where there is one, the fix."""

from __future__ import annotations


class SkillsApiError(Exception):
    """Base class of every error the skill API raises on purpose."""


class UnknownObjectError(SkillsApiError, ValueError):
    """A call named an object that is not in the scene; the message lists the scene's objects."""


class UnknownApproachError(SkillsApiError, ValueError):
    """A grasp approach (or reorientation target) is not one the policy knows; the message lists the valid ones."""


class WorkspaceError(SkillsApiError):
    """An object or target lies outside the robot's allowed workspace."""


class StepBudgetExceeded(SkillsApiError):
    """The session's total step budget is spent; call ``reset()`` or raise ``max_total_steps``."""


class BackendUnavailable(SkillsApiError):
    """The requested execution backend cannot run here (e.g. the learned policy does not exist yet)."""


class ProgramRejected(SkillsApiError):
    """A planner's program was refused by the sandbox; ``problems`` lists each refusal with its line."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("program refused:\n" + "\n".join(f"  - {p}" for p in self.problems))


class ProgramBudgetExceeded(SkillsApiError):
    """A running program used up its time, call or step budget and was stopped."""


class ProgramError(SkillsApiError):
    """A program failed while running (a Python error in its own code); the message gives the line."""


class PlannerError(SkillsApiError):
    """A planner could not produce a program (bad configuration, endpoint error, no code in the reply)."""


class SessionBusy(SkillsApiError):
    """The robot is already executing a command (one command at a time per robot)."""


class InvalidCall(SkillsApiError, ValueError):
    """A call is well-formed but cannot apply here (e.g. reorienting a bowl); the message says what can."""


class LocomotionError(SkillsApiError, ValueError):
    """A locomotion call with an unknown suite or an invalid distance or step limit."""
