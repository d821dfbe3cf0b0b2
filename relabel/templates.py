"""Instruction templates: the one source of truth for the language the policy is trained on.

The relabeler writes these strings into datasets, the policy is trained on them, and the skill API turns each
call back into exactly the same string. Original (coarse, RT-1-style) tasks are built here from the vocabulary
in :mod:`steer_common.tasks` (which also parses them).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from steer_common.rotations import SIDES
from steer_common.tasks import ORIGINAL_TASKS

#: Grasp approaches the API and the relabeler know, with the phrase used in instructions.
APPROACH_PHRASES: dict[str, str] = {
    "top-down": "from the top",
    "side": "from the side",
    "diagonal": "diagonally",
}

#: Which side a side grasp comes from, as the robot sees the table: "left" is the hand on the object's left
#: (the robot's +y side in a base frame with x forward and z up), travelling to the right as it goes in.
#: (:func:`steer_common.rotations.approach_side` reads it from an approach vector.)
SIDE_PHRASES: dict[str, str] = {side: f"from the {side} side" for side in SIDES}

#: Reorientation targets: the object ends lying ("horizontal") or standing ("vertical").
REORIENT_TARGETS: tuple[str, ...] = ("horizontal", "vertical")

PRIMITIVES: tuple[str, ...] = ("grasp", "lift", "reorient", "place", "move")


class TemplateError(ValueError):
    """An instruction could not be built or parsed; the message lists the valid choices."""


def grasp_instruction(obj: str, approach: str, side: str | None = None) -> str:
    """``grasp the pink cup from the side``, or with ``side`` named ``grasp the pink cup from the left side``.

    ``side`` (``"left"`` or ``"right"``, :data:`SIDE_PHRASES`) only goes with the ``"side"`` approach.
    """
    if approach not in APPROACH_PHRASES:
        raise TemplateError(f"unknown approach {approach!r}; valid: {', '.join(APPROACH_PHRASES)}")
    if side is None:
        return f"grasp the {obj} {APPROACH_PHRASES[approach]}"
    if approach != "side":
        raise TemplateError(f"a side ({side!r}) is named only for the 'side' approach, not {approach!r}")
    if side not in SIDE_PHRASES:
        raise TemplateError(f"unknown side {side!r}; valid: {', '.join(SIDE_PHRASES)}")
    return f"grasp the {obj} {SIDE_PHRASES[side]}"


_NAMED_SIDE = re.compile(r"\b(?:" + "|".join(re.escape(p) for p in SIDE_PHRASES.values()) + r")$")


def without_side(instruction: str) -> str:
    """The instruction with a named side replaced by the plain one ("... from the left side" -> "... from the
    side"); any other instruction unchanged. Training uses it so that both forms are understood."""
    return _NAMED_SIDE.sub(APPROACH_PHRASES["side"], instruction)


def named_side(instruction: str) -> str | None:
    """The side a grasp instruction names ("... from the left side" -> ``"left"``), or None."""
    m = _NAMED_SIDE.search(instruction)
    if m is None:
        return None
    return next(side for side, phrase in SIDE_PHRASES.items() if phrase == m.group(0))


def lift_instruction(obj: str) -> str:
    """``lift the pink cup``."""
    return f"lift the {obj}"


def reorient_instruction(obj: str, to: str) -> str:
    """``reorient the pink cup to be horizontal`` (``to`` is ``horizontal`` or ``vertical``)."""
    if to not in REORIENT_TARGETS:
        raise TemplateError(f"unknown reorientation target {to!r}; valid: {', '.join(REORIENT_TARGETS)}")
    return f"reorient the {obj} to be {to}"


def place_instruction(obj: str, near: str | None = None) -> str:
    """``place the pink cup`` (set down where it is held), or ``place the pink cup near the blue bowl``.

    The relabeler writes the targeted form for the place of a "move X near Y" demonstration, where the
    segment carries the object to Y: without the target the same words would mean two different motions.
    """
    if near is not None and (not near or near == obj):
        raise TemplateError(f"place target {near!r} must name another object than {obj!r}")
    return f"place the {obj} near the {near}" if near else f"place the {obj}"


def move_instruction(obj: str, over: str) -> str:
    """``move the pink cup over the blue bowl``: carry the held object until it hangs over the other, ready to
    pour into it (the carry of a "move X over Y" demonstration)."""
    if not over or over == obj:
        raise TemplateError(f"move target {over!r} must name another object than {obj!r}")
    return f"move the {obj} over the {over}"


def primitive_instruction(primitive: str, obj: str, arg: str | None = None, side: str | None = None) -> str:
    """Build the instruction for ``primitive`` (grasp needs an approach, and may name the ``side`` of a side
    approach; reorient needs a target; place's optional ``arg`` is the object to place near; move's ``arg``
    the object to move over)."""
    if primitive == "grasp":
        return grasp_instruction(obj, arg or "", side)
    if primitive == "reorient":
        return reorient_instruction(obj, arg or "")
    if primitive == "lift":
        return lift_instruction(obj)
    if primitive == "place":
        return place_instruction(obj, arg)
    if primitive == "move":
        return move_instruction(obj, arg or "")
    raise TemplateError(f"unknown primitive {primitive!r}; valid: {', '.join(PRIMITIVES)}")


# ---------------------------------------------------------------------------------------------------------
# Original (coarse) tasks, as in RT-1's data: the vocabulary and its parser are steer_common.tasks's.


def original_task(kind: str, obj: str, obj2: str | None = None) -> str:
    """Build a coarse task string such as ``knock pink cup over``."""
    if kind not in ORIGINAL_TASKS:
        raise TemplateError(f"unknown task {kind!r}; valid: {', '.join(ORIGINAL_TASKS)}")
    if kind in ("move_near", "move_over") and not obj2:
        raise TemplateError(f"{kind} needs a second object (obj2)")
    return ORIGINAL_TASKS[kind].format(obj=obj, obj2=obj2)


# ---------------------------------------------------------------------------------------------------------
# Object naming: paraphrases for entity-level augmentation (training) and the naming evaluation.

#: Other nouns for each object kind.
KIND_SYNONYMS: dict[str, str] = {
    "cup": "mug",
    "can": "tin",
    "bowl": "dish",
    "block": "cube",
    "kettle": "teapot",
    "fruit": "fruit",
    "potted_plant": "plant",
}
#: Adjectives training augmentation adds; the evaluation's over-specified form uses one never seen here.
TRAIN_ADJECTIVES: tuple[str, ...] = ("small", "plastic", "round", "big")
EVAL_ADJECTIVE = "shiny"


def _name_parts(name: str, kind: str | None) -> tuple[str, str, str]:
    """``("pink ", "cup", "mug")`` for ``"pink cup"``: qualifier prefix, noun, synonym (by ``kind``, else noun)."""
    words = name.split()
    prefix = " ".join(words[:-1]) + " " if len(words) > 1 else ""
    noun = words[-1]
    return prefix, noun, KIND_SYNONYMS.get(kind or noun, noun)


#: Made-up object names for name swapping (``steer train --name-swap``): colours x nouns of things in no
#: scene, and none of the novel scene's nouns or the naming evaluation's, so that those stay unseen.
SWAP_COLORS: tuple[str, ...] = ("orange", "purple", "black", "gray", "white", "brown", "red", "yellow")
SWAP_NOUNS: tuple[str, ...] = ("bottle", "jar", "box", "toy", "sponge", "vase")


def swap_names() -> list[str]:
    """The :data:`SWAP_COLORS` x :data:`SWAP_NOUNS` names ("orange bottle", ...), in a fixed order."""
    return [f"{c} {n}" for c in SWAP_COLORS for n in SWAP_NOUNS]


def name_variants(name: str, kind: str) -> dict[str, str]:
    """The naming evaluation's forms of an object's scene name.

    ``short`` (noun only: "cup"), ``synonym`` (qualifier + another noun: "pink mug"), ``overspecified`` (an
    extra adjective never used in training: "shiny pink cup") and ``generic`` ("pink object", the paper's
    "black and white object").
    """
    prefix, noun, synonym = _name_parts(name, kind)
    return {
        "short": noun,
        "synonym": f"{prefix}{synonym}",
        "overspecified": f"{EVAL_ADJECTIVE} {name}",
        "generic": f"{prefix}object",
    }


def training_name_forms(name: str, kind: str | None = None) -> list[str]:
    """Every paraphrase of ``name`` that entity-level augmentation trains on (never the evaluation's adjective).

    The noun alone ("cup"), qualifier + synonym ("pink mug"), each of :data:`TRAIN_ADJECTIVES` + the name
    ("small pink cup"), qualifier + "object" ("pink object"); duplicates and the name itself removed.
    ``kind`` picks the synonym (defaults to the noun, which is the kind for most scene objects).
    """
    prefix, noun, synonym = _name_parts(name, kind)
    forms = [noun, f"{prefix}{synonym}", *(f"{adj} {name}" for adj in TRAIN_ADJECTIVES), f"{prefix}object"]
    return [f for f in dict.fromkeys(forms) if f != name]


# ---------------------------------------------------------------------------------------------------------
# Reading an instruction back: the inverse of primitive_instruction.


@dataclass(frozen=True)
class ParsedInstruction:
    """What an instruction says, by :func:`parse_instruction`.

    Attributes:
        primitive: ``grasp``, ``lift``, ``reorient``, ``place`` or ``move``; None for a text in no primitive's template
            (a coarse task such as "pick pink cup", a paraphrase that broke the template, an object name).
        obj: the object acted on: the first of the given object names the text mentions, the longest where
            names overlap; None when it mentions none. For any text, templated or not.
        near: the destination of "place the pink cup near the blue bowl" or "move the pink cup over the blue
            bowl" (the first object name after " near " / " over "), else None.
        approach: a grasp's approach (:data:`APPROACH_PHRASES`), else None.
        side: the side a side grasp names (:data:`SIDE_PHRASES`), else None.
        target: a reorientation's target (:data:`REORIENT_TARGETS`), else None.
    """

    primitive: str | None = None
    obj: str | None = None
    near: str | None = None
    approach: str | None = None
    side: str | None = None
    target: str | None = None


_GRASP_ENDINGS: dict[str, tuple[str, str | None]] = {
    **{phrase: (approach, None) for approach, phrase in APPROACH_PHRASES.items()},
    **{phrase: ("side", side) for side, phrase in SIDE_PHRASES.items()},
}
_PRIMITIVE_PATTERNS: dict[str, re.Pattern[str]] = {
    "grasp": re.compile(
        r"^grasp the .+ (?P<ending>" + "|".join(re.escape(e) for e in _GRASP_ENDINGS) + r")$"
    ),
    "lift": re.compile(r"^lift the .+$"),
    "reorient": re.compile(r"^reorient the .+ to be (?P<target>" + "|".join(REORIENT_TARGETS) + r")$"),
    "place": re.compile(r"^place the .+?(?: near (?P<near>.+))?$"),
    "move": re.compile(r"^move the .+? over (?P<near>.+)$"),
}


def parse_instruction(text: str, object_names: list[str]) -> ParsedInstruction:
    """Read the primitive, its objects and its argument back out of an instruction built by
    :func:`primitive_instruction` ("grasp the pink cup from the left side" -> grasp, "pink cup", approach
    "side", side "left"). Objects are found among ``object_names`` by whole words ("pink cup" is not in
    "pink cups"), so a paraphrased or made-up name in the text is no object.
    """

    def first_named(part: str) -> str | None:
        found = [
            (m.start(), -len(n), n) for n in object_names if (m := re.search(rf"\b{re.escape(n)}\b", part))
        ]
        return min(found)[2] if found else None

    obj = first_named(text)
    for primitive, pattern in _PRIMITIVE_PATTERNS.items():
        m = pattern.match(text)
        if m is None:
            continue
        fields = m.groupdict()
        approach, side = _GRASP_ENDINGS[fields["ending"]] if primitive == "grasp" else (None, None)
        near = first_named(fields["near"]) if fields.get("near") else None
        return ParsedInstruction(primitive, obj, near, approach, side, fields.get("target"))
    return ParsedInstruction(obj=obj)
