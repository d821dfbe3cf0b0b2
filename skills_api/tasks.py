"""Task descriptions in plain English: parse several phrasings into a kind and the objects they name.

Kinds: ``pour`` (pour the balls out of a cup), ``pick``, ``knock_over``, ``place_upright``, ``move_near``.
Objects are resolved against the scene by full name (``"red can"``), by kind (``"the can"``) or by a word of
the name when that is unambiguous. The same parse gives the scene setup a task needs (a lying object for
``place_upright``) and its simulator success check.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from skills_api.errors import PlannerError

TASK_KINDS: tuple[str, ...] = ("pour", "pick", "knock_over", "place_upright", "move_near")

_RULES: list[tuple[str, re.Pattern[str]]] = [
    ("pour", re.compile(r"\b(pour|empty|dump)\b|\btip (the )?(balls|contents)\b")),
    (
        "knock_over",
        re.compile(
            r"\bknock\b.*\bover\b|\b(topple|tip over|push over|knock down)\b|\btip\b.*\bover\b|\blay\b.*\b(down|on its side|flat)\b"
        ),
    ),
    (
        "place_upright",
        re.compile(r"\bupright\b|\bstand\b.*\bup\b|\bstand up\b|\bright\b.*\bup\b|\bset\b.*\bstraight\b"),
    ),
    ("move_near", re.compile(r"\b(near|next to|beside|close to|by)\b")),
    ("pick", re.compile(r"\b(pick|grab|grasp|lift|take|raise|hold)\b")),
]

_PREPOSITION = re.compile(r"\b(near|next to|beside|close to|by)\b")


@dataclass(frozen=True)
class TaskSpec:
    """A parsed task.

    Attributes:
        kind: one of :data:`TASK_KINDS`.
        obj: the object acted on.
        obj2: the second object (``move_near`` target, or the bowl poured into), else None.
        text: the original description.
    """

    kind: str
    obj: str
    obj2: str | None = None
    text: str = ""

    def reset_options(self) -> dict[str, Any]:
        """Scene reset options the task needs (``place_upright`` starts with the object lying)."""
        return {"lying": [self.obj]} if self.kind == "place_upright" else {}

    def success(self, env: Any) -> bool:
        """Simulator success check of the task on ``env`` (see :mod:`sim_scenes.checkers`)."""
        from sim_scenes import checkers

        if self.kind == "move_near":
            return checkers.task_success(env, "move_near", self.obj, self.obj2)
        if self.kind == "pick":
            return checkers.lifted(env, self.obj)
        return checkers.task_success(env, self.kind, self.obj)


def _normalise(text: str) -> str:
    return " ".join(re.sub(r"[^a-z0-9\- ]", " ", text.lower()).split())


def find_objects(text: str, objects: dict[str, str]) -> list[str]:
    """Scene objects mentioned in ``text`` in order of mention (``objects``: name -> kind).

    Raises :class:`PlannerError` when a mention is ambiguous (``"block"`` with two blocks).
    """
    t = f" {_normalise(text)} "
    hits: list[tuple[int, str]] = []
    taken: list[tuple[int, int]] = []

    def free(a: int, b: int) -> bool:
        return all(b <= s or a >= e for s, e in taken)

    for name in sorted(objects, key=len, reverse=True):
        for m in re.finditer(rf"(?<=\s){re.escape(name)}(?=\s)", t):
            if free(m.start(), m.end()):
                hits.append((m.start(), name))
                taken.append((m.start(), m.end()))
    words: dict[str, list[str]] = {}
    for name, kind in objects.items():
        for w in {kind, kind.replace("_", " "), name.split()[-1]}:
            words.setdefault(w, []).append(name)
    for w, names in sorted(words.items(), key=lambda kv: -len(kv[0])):
        names = sorted(set(names))
        for m in re.finditer(rf"(?<=\s){re.escape(w)}s?(?=\s)", t):
            if not free(m.start(), m.end()):
                continue
            if len(names) > 1:
                raise PlannerError(
                    f"{w!r} in {text!r} is ambiguous: it could be {' or '.join(repr(n) for n in names)}; "
                    "name the object in full"
                )
            hits.append((m.start(), names[0]))
            taken.append((m.start(), m.end()))
    ordered: list[str] = []
    for _, name in sorted(hits):
        if name not in ordered:
            ordered.append(name)
    return ordered


def parse_task(text: str, objects: dict[str, str]) -> TaskSpec:
    """Parse a task description against the scene's objects (``objects``: name -> kind).

    Raises:
        PlannerError: the kind or the objects cannot be recognised; the message lists the supported tasks
            and the scene's objects.
    """
    t = _normalise(text)
    kind = next((k for k, pat in _RULES if pat.search(t)), None)
    examples = (
        "'pour the balls from the pink cup into the bowl', 'pick up the red can', 'knock the red can over', "
        "'place the red can upright', 'move the red can near the blue bowl'"
    )
    if kind is None:
        raise PlannerError(
            f"the stub planner does not know the task {text!r}; it knows tasks like {examples}"
        )
    mentioned = find_objects(t, objects)
    names = ", ".join(repr(n) for n in objects)
    if kind == "pour":
        cups = [n for n in mentioned if objects[n] == "cup"] or [n for n, k in objects.items() if k == "cup"]
        if not cups:
            raise PlannerError(f"nothing to pour from: no cup in the scene (objects: {names})")
        bowls = [n for n in mentioned if n != cups[0]]
        return TaskSpec("pour", cups[0], bowls[0] if bowls else None, text)
    if not mentioned:
        raise PlannerError(f"no scene object named in {text!r}; objects in the scene: {names}")
    if kind == "move_near":
        m = _PREPOSITION.search(t)
        before = find_objects(t[: m.start()], objects) if m else []
        after = find_objects(t[m.end() :], objects) if m else []
        if not before or not after:
            raise PlannerError(f"'move near' needs two objects in {text!r} (X near Y); objects: {names}")
        return TaskSpec("move_near", before[0], after[0], text)
    return TaskSpec(kind, mentioned[0], None, text)
