"""The coarse RT-1-style task vocabulary demonstrations are recorded with (``"knock pink cup over"``).

The scripted demonstrators (:mod:`sim_scenes.demonstrators`) write these strings and the relabeler
(:mod:`relabel.templates`) reads them back; both use this one grammar.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

#: Task kind -> its coarse task string format.
ORIGINAL_TASKS: dict[str, str] = {
    "pick": "pick {obj}",
    "knock_over": "knock {obj} over",
    "place_upright": "place {obj} upright",
    "move_near": "move {obj} near {obj2}",
    "move_over": "move {obj} over {obj2}",
}

# Tried in this order ("pick" last: it would swallow the others' objects). Also accepts RT-1's articles,
# "pick up" and a trailing "from <place>".
_ORIGINAL_PATTERNS: list[tuple[str, re.Pattern[str]]] = [
    ("knock_over", re.compile(r"^knock (?:the )?(?P<obj>.+?) over$")),
    ("place_upright", re.compile(r"^place (?:the )?(?P<obj>.+?) upright$")),
    ("move_near", re.compile(r"^move (?:the )?(?P<obj>.+?) near (?:the )?(?P<obj2>.+)$")),
    ("move_over", re.compile(r"^move (?:the )?(?P<obj>.+?) over (?:the )?(?P<obj2>.+)$")),
    ("pick", re.compile(r"^pick(?: up)? (?:the )?(?P<obj>.+?)(?: from .+)?$")),
]


@dataclass(frozen=True)
class ParsedTask:
    """An original task: its kind (a key of :data:`ORIGINAL_TASKS`) and the objects it names."""

    kind: str
    obj: str
    obj2: str | None = None

    @property
    def text(self) -> str:
        """The task as its coarse string, e.g. ``"move red can near blue bowl"``."""
        return ORIGINAL_TASKS[self.kind].format(obj=self.obj, obj2=self.obj2)


def parse_original_task(task: str) -> ParsedTask | None:
    """Recover kind and object names from a coarse task string (case, spacing and a final period are
    ignored), or ``None`` if it fits no format."""
    text = " ".join(task.strip().lower().rstrip(".").split())
    for kind, pattern in _ORIGINAL_PATTERNS:
        m = pattern.match(text)
        if m:
            return ParsedTask(kind, m.group("obj"), m.groupdict().get("obj2"))
    return None
