"""Task descriptions in plain English: parse several phrasings into a kind and the objects they name.

Kinds: ``pour`` (pour the balls out of a cup, into a bowl if one is named), ``pick``, ``knock_over``,
``place_upright``, ``move_near``. Objects are resolved against the scene by full name (``"red can"``), by kind
(``"the can"``) or by a word of the name when that is unambiguous. A task may have several parts, in order
("pour the balls from the pink cup into the bowl, then move the red can near the bowl"; "... then ..." or
"; "), and a later part may say "it" for the previous part's object. The same parse gives the scene setup a
task needs (a lying object for ``place_upright``) and, through :class:`TaskJudge`, its simulator check.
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
    """A parsed task: its first part, and the parts that follow it in order.

    Attributes:
        kind: one of :data:`TASK_KINDS`.
        obj: the object acted on.
        obj2: the second object (``move_near`` target, or the bowl poured into), else None.
        text: the description (of the whole task for the first part, of its own part for the others).
        then: the parts after this one (each a single-part :class:`TaskSpec`).
    """

    kind: str
    obj: str
    obj2: str | None = None
    text: str = ""
    then: tuple[TaskSpec, ...] = ()

    @property
    def parts(self) -> tuple[TaskSpec, ...]:
        """Every part in order, this one first (each without its ``then``)."""
        return (TaskSpec(self.kind, self.obj, self.obj2, self.text), *self.then)

    def reset_options(self) -> dict[str, Any]:
        """Scene reset options the task needs (``place_upright`` starts with its object lying, if it is the
        object's first part)."""
        lying: list[str] = []
        seen: set[str] = set()
        for p in self.parts:
            if p.kind == "place_upright" and p.obj not in seen:
                lying.append(p.obj)
            seen.add(p.obj)
        return {"lying": lying} if lying else {}

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "obj": self.obj,
            "obj2": self.obj2,
            "parts": [{"kind": p.kind, "obj": p.obj, "obj2": p.obj2} for p in self.parts],
        }


class TaskJudge:
    """The simulator check of a task, part by part, fed every control step of the run.

    Each part is judged by its checker (:mod:`sim_scenes.checkers`): ``pour`` by the paper's rule
    (:class:`~sim_scenes.checkers.PourJudge`: a full, clean pour; into the bowl when a bowl is named),
    ``pick`` by the object held above its start, ``knock_over``, ``place_upright`` and ``move_near`` by their
    end states. A part is judged on the final state, unless a later part acts on the same object (knock the
    can over, then stand it up): then it counts if it held at some step. The task succeeds when every part
    does.

    Build it after the scene's reset; call it with the environment after every control step.
    """

    def __init__(self, spec: TaskSpec):
        from sim_scenes.checkers import PourJudge

        self.parts = spec.parts
        self.pours = {i: PourJudge(p.obj, p.obj2) for i, p in enumerate(self.parts) if p.kind == "pour"}
        later = [{q.obj for q in self.parts[i + 1 :]} for i in range(len(self.parts))]
        self.reached = {i: False for i, p in enumerate(self.parts) if p.obj in later[i]}

    def __call__(self, env: Any) -> None:
        for judge in self.pours.values():
            judge(env)
        for i, done in self.reached.items():
            if not done and self._holds(i, env):
                self.reached[i] = True

    def _holds(self, i: int, env: Any) -> bool:
        from sim_scenes import checkers

        p = self.parts[i]
        if p.kind == "pour":
            score = self.pours[i].score(env)
            return bool(score["into_bowl"] if p.obj2 else score["full"])
        if p.kind == "pick":
            return checkers.lifted(env, p.obj)
        return checkers.task_success(env, p.kind, p.obj, p.obj2)

    def report(self, env: Any) -> list[dict[str, Any]]:
        """Per part: ``kind``, ``obj``, ``obj2``, ``success`` and, for a pour, its
        :meth:`~sim_scenes.checkers.PourJudge.score` (balls in the bowl, knocked over, ...)."""
        out = []
        for i, p in enumerate(self.parts):
            row: dict[str, Any] = {"kind": p.kind, "obj": p.obj, "obj2": p.obj2}
            row["success"] = self.reached[i] if i in self.reached else self._holds(i, env)
            if i in self.pours:
                row.update(self.pours[i].score(env))
            out.append(row)
        return out

    def success(self, env: Any) -> bool:
        """Whether every part succeeded."""
        return all(row["success"] for row in self.report(env))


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


#: The longest task description parsed.
MAX_TASK_CHARS = 1000
#: Where a task's parts split: "..., then ...", "... and then ...", "...; ...".
_THEN = re.compile(r"\s*(?:[,;]\s*(?:and\s+)?then\b|\band then\b|;|\bthen\b)\s*")
_IT = re.compile(r"\bit\b")


def parse_task(text: str, objects: dict[str, str]) -> TaskSpec:
    """Parse a task description against the scene's objects (``objects``: name -> kind); its parts, if
    several, are in :attr:`TaskSpec.then`.

    Raises:
        PlannerError: the kind or the objects of a part cannot be recognised; the message lists the
            supported tasks and the scene's objects.
    """
    if len(text) > MAX_TASK_CHARS:  # the patterns are linear in the text only up to a bounded length
        raise PlannerError(f"the task is {len(text)} characters; describe it in at most {MAX_TASK_CHARS}")
    pieces = [p for p in _THEN.split(text.strip()) if p.strip()]
    parts: list[TaskSpec] = []
    for piece in pieces or [text]:
        previous = parts[-1].obj if parts else None
        if previous and _IT.search(_normalise(piece)):
            piece = _IT.sub(previous, _normalise(piece))
        parts.append(_parse_part(piece, objects))
    first = parts[0]
    return TaskSpec(first.kind, first.obj, first.obj2, text, tuple(parts[1:]))


def _parse_part(text: str, objects: dict[str, str]) -> TaskSpec:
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
