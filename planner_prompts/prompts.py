"""Rendering of the planner system prompt, the in-context examples and the chat messages.

The API description is a list of dicts ``{"name", "signature", "doc", "choices"}`` as produced by
``skills_api.session.api_description()``; entries without a docstring describe result types. The quadruped's
locomotion API (``skills_api.locomotion.locomotion_api_description()``, same format) is an optional second
section of the system prompt.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

EXAMPLES_DIR = Path(__file__).parent / "examples"

ROBOT = (
    "You control a Franka Panda robot arm with a parallel gripper standing at a table. You steer it by "
    "writing a short Python program that calls the skill API below; each call runs one learned skill "
    "to completion and returns its result."
)

#: Opening of the system prompt's locomotion section: a second robot, whose skills tabletop programs cannot call.
QUADRUPED = (
    "A second robot, a quadruped on its own scene, walks with learned locomotion behaviors. Its skills below "
    "run on the quadruped scene only; they are not defined in tabletop programs."
)

#: Rules for the code, stated in the system prompt (the sandbox enforces them).
RULES: tuple[str, ...] = (
    "Reply with one Python program in a single ```python code block and nothing else after it.",
    "Only call the API functions listed; they are already defined. No imports.",
    'Use object names exactly as the scene lists them, e.g. "pink cup".',
    "Allowed: assignments, if/for/while, literals, arithmetic, and reading result fields such as r.success "
    "or o.position. Not allowed: def, class, lambda, try, with, comprehensions, method calls, names "
    "starting with '_', exec/eval/open.",
    "The program stops at the first call that does not succeed, so plan calls that follow on each other.",
    "Grasp an object before lift, reorient, move or place; place it before grasping another one.",
)


@dataclass(frozen=True)
class Example:
    """An in-context example: a task and a program that does it (``source``: where it came from)."""

    task: str
    program: str
    source: str = "builtin"


def render_api(api: list[dict[str, Any]]) -> str:
    """The API section: one block per function (signature, docstring, valid values), then result types."""
    lines: list[str] = []
    for entry in api:
        if not entry.get("doc"):
            continue
        lines.append(entry["signature"])
        lines.append("    " + " ".join(entry["doc"].split()))
        for param, values in (entry.get("choices") or {}).items():
            lines.append(f"    valid {param}: {', '.join(json.dumps(v) for v in values)}")
    types = [e["signature"] for e in api if not e.get("doc")]
    if types:
        lines.append("")
        lines.append("Result types (read-only fields):")
        lines += [f"    {t}" for t in types]
    return "\n".join(lines)


def render_scene(objects: list[dict[str, Any]]) -> str:
    """One line per object: name, kind, position and state."""
    out = []
    for o in objects:
        pos = ", ".join(f"{float(v):.2f}" for v in o.get("position", ())[:3])
        state = "lying" if o.get("lying") else "upright" if o.get("upright") else "tilted"
        out.append(f"- {o['name']!r} ({o.get('kind', 'object')}) at ({pos}), {state}")
    return "\n".join(out)


def render_system_prompt(
    api: list[dict[str, Any]],
    examples: list[Example] | None = None,
    locomotion_api: list[dict[str, Any]] | None = None,
) -> str:
    """The full system prompt: robot, API (from the caller's description), rules and examples.

    With ``locomotion_api`` (the quadruped's API, same format) a section ``Quadruped locomotion API:`` follows
    the API; without it the prompt is exactly the tabletop one.
    """
    parts = [ROBOT, "", "API:", render_api(api)]
    if locomotion_api:
        parts += ["", "Quadruped locomotion API:", QUADRUPED, render_api(locomotion_api)]
    parts += ["", "Rules:"]
    parts += [f"- {r}" for r in RULES]
    if examples:
        parts += ["", "Examples:"]
        for ex in examples:
            parts += [f"Task: {ex.task}", "```python", ex.program.strip(), "```", ""]
    return "\n".join(parts).rstrip() + "\n"


def build_messages(
    system_prompt: str, task: str, scene: str | None = None, image_data_url: str | None = None
) -> list[dict[str, Any]]:
    """OpenAI chat-completions messages: the system prompt, then the task (and scene text / image)."""
    text = f"Task: {task}"
    if scene:
        text += f"\n\nObjects in the scene:\n{scene}"
    if image_data_url:
        content: Any = [
            {"type": "text", "text": text},
            {"type": "image_url", "image_url": {"url": image_data_url}},
        ]
    else:
        content = text
    return [{"role": "system", "content": system_prompt}, {"role": "user", "content": content}]


def _parse_example(text: str, source: str) -> Example:
    first, _, rest = text.partition("\n")
    if not first.startswith("# task:"):
        raise ValueError(f"example {source} must start with a '# task: ...' line")
    return Example(first.removeprefix("# task:").strip(), rest.strip() + "\n", source)


def load_examples(directory: str | os.PathLike[str] | None = None) -> list[Example]:
    """The built-in in-context examples (``examples/*.txt``), sorted by file name."""
    d = Path(directory) if directory else EXAMPLES_DIR
    return [_parse_example(p.read_text(), p.name) for p in sorted(d.glob("*.txt"))]


class ProgramStore:
    """Programs that succeeded, as JSON lines ``{"task", "program", "created", "meta"}`` in one file.

    They are fed back as in-context examples (the planner's self-improvement): :meth:`examples` returns the
    most recent distinct programs first.
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)

    def add(self, task: str, program: str, **meta: Any) -> None:
        """Append a successful program (duplicates of the same task and program are skipped)."""
        program = program.strip() + "\n"
        if any(e.task == task and e.program == program for e in self.examples()):
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        row = {
            "task": task,
            "program": program,
            "created": _dt.datetime.now(_dt.UTC).isoformat(),
            "meta": meta,
        }
        with self.path.open("a") as f:
            f.write(json.dumps(row) + "\n")

    def examples(self, limit: int | None = None) -> list[Example]:
        """Stored programs as examples, newest first (unreadable lines are skipped)."""
        if not self.path.exists():
            return []
        return _distinct_programs(self._rows_newest_first(), limit)

    def _rows_newest_first(self) -> Iterator[Example]:
        for line in reversed(self.path.read_text().splitlines()):
            try:
                row = json.loads(line)
                yield Example(str(row["task"]), str(row["program"]), f"store:{self.path.name}")
            except (ValueError, KeyError, TypeError):
                continue

    def __len__(self) -> int:
        return len(self.examples())


def select_examples(
    builtin: list[Example], store: ProgramStore | None = None, k: int = 6, store_k: int = 3
) -> list[Example]:
    """Up to ``k`` examples: up to ``store_k`` stored successes first, then built-ins, without duplicates."""
    return _distinct_programs([*(store.examples(store_k) if store else []), *builtin], k)


def _distinct_programs(examples: Iterable[Example], limit: int | None) -> list[Example]:
    """The examples in order, skipping repeated programs, stopping once ``limit`` are kept (checked after
    each one kept, so a limit below 1 still keeps the first)."""
    kept: list[Example] = []
    seen: set[str] = set()
    for ex in examples:
        if ex.program in seen:
            continue
        seen.add(ex.program)
        kept.append(ex)
        if limit is not None and len(kept) >= limit:
            break
    return kept
