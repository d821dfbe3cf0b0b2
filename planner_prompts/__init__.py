"""System prompts, in-context examples and a store of successful programs for code-writing planners.

This package is data plus a renderer and imports nothing else of the project: the caller (``skills_api``)
passes in the API description generated from its own signatures and docstrings, so the prompt never drifts
from the code; the quadruped's locomotion API, passed the same way, is an optional second section. Built-in
examples live in ``planner_prompts/examples/*.txt`` (first line ``# task: ...``, the rest the program);
:class:`ProgramStore` keeps programs that succeeded and feeds them back as examples.
"""

from planner_prompts.prompts import (
    QUADRUPED,
    RULES,
    Example,
    ProgramStore,
    build_messages,
    load_examples,
    render_api,
    render_scene,
    render_system_prompt,
    select_examples,
)

__all__ = [
    "QUADRUPED",
    "RULES",
    "Example",
    "ProgramStore",
    "build_messages",
    "load_examples",
    "render_api",
    "render_scene",
    "render_system_prompt",
    "select_examples",
]
