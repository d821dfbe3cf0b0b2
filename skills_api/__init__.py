"""The skill API: the System 2 interface through which a human or a code-writing model steers the robot.

A :class:`Session` exposes ``grasp(obj, approach, side=None)``, ``lift(obj)``, ``reorient(obj, to)``,
``move(obj, over)``, ``place(obj)``, ``reset()``, ``objects()`` and ``image()``; each primitive call becomes
the exact instruction the policy was trained on (:mod:`relabel.templates`) and returns a typed :class:`CallResult`. Planners
(``stub``, ``human``, ``openai``) write programs, the sandbox (:mod:`skills_api.sandbox`) checks and runs
them, and :mod:`skills_api.server` serves the same API over HTTP (``steer serve``). :class:`LocomotionSkill`
walks the quadruped (``walk_forward``, ROAM behavior selection); its API is listed in the planner's system
prompt too.

Import is light: the names below load their submodule on first use (numpy and the standard library with
most); robosuite loads when a session first builds its scene, and FastAPI only with :mod:`skills_api.server`.

Example::

    from skills_api import Session, make_planner, run_task
    s = Session()
    outcome = run_task(s, "pour the balls from the pink cup into the bowl", make_planner("stub"), seed=0)
    print(outcome.success)
"""

from __future__ import annotations

from skills_api.errors import (
    BackendUnavailable,
    InvalidCall,
    LocomotionError,
    PlannerError,
    ProgramBudgetExceeded,
    ProgramError,
    ProgramRejected,
    SessionBusy,
    SkillsApiError,
    StepBudgetExceeded,
    UnknownApproachError,
    UnknownObjectError,
    WorkspaceError,
)
from steer_common.lazy import lazy_exports

#: Public name -> the submodule that defines it, imported when the name is first read (so that
#: ``skills_api.sandbox`` and ``skills_api.errors`` load without the rest: a program's process needs only them).
_LAZY: dict[str, str] = {
    **dict.fromkeys(("BACKEND_NAMES", "PolicyBackend", "make_backend"), "backends"),
    **dict.fromkeys(
        (
            "LOCOMOTION_API",
            "LOCOMOTION_SUITES",
            "LocomotionSkill",
            "WalkResult",
            "locomotion_api_description",
        ),
        "locomotion",
    ),
    **dict.fromkeys(("TaskOutcome", "format_call", "format_checks", "run_task"), "orchestrate"),
    **dict.fromkeys(
        (
            "PLANNER_NAMES",
            "HumanPlanner",
            "OpenAIConfig",
            "OpenAIPlanner",
            "Plan",
            "PlanContext",
            "Planner",
            "StubPlanner",
            "extract_code",
            "make_planner",
        ),
        "planners",
    ),
    **dict.fromkeys(("load_rollout",), "recording"),
    **dict.fromkeys(("ProgramRun", "SandboxLimits", "run_in_session", "run_program", "validate"), "sandbox"),
    **dict.fromkeys(
        ("PROGRAM_API", "CallResult", "SceneObject", "Session", "SessionConfig", "api_description"), "session"
    ),
    **dict.fromkeys(("TASK_KINDS", "TaskJudge", "TaskSpec", "parse_task"), "tasks"),
}


__all__ = [
    "BACKEND_NAMES",
    "LOCOMOTION_API",
    "LOCOMOTION_SUITES",
    "LocomotionError",
    "LocomotionSkill",
    "WalkResult",
    "PLANNER_NAMES",
    "PROGRAM_API",
    "TASK_KINDS",
    "BackendUnavailable",
    "CallResult",
    "HumanPlanner",
    "InvalidCall",
    "OpenAIConfig",
    "OpenAIPlanner",
    "Plan",
    "PlanContext",
    "Planner",
    "PlannerError",
    "PolicyBackend",
    "ProgramBudgetExceeded",
    "ProgramError",
    "ProgramRejected",
    "ProgramRun",
    "SandboxLimits",
    "SceneObject",
    "Session",
    "SessionBusy",
    "SessionConfig",
    "SkillsApiError",
    "StepBudgetExceeded",
    "StubPlanner",
    "TaskOutcome",
    "TaskJudge",
    "TaskSpec",
    "UnknownApproachError",
    "UnknownObjectError",
    "WorkspaceError",
    "api_description",
    "extract_code",
    "format_call",
    "format_checks",
    "load_rollout",
    "locomotion_api_description",
    "make_backend",
    "make_planner",
    "parse_task",
    "run_in_session",
    "run_program",
    "run_task",
    "validate",
]

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
