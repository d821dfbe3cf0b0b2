"""``relabel.templates.parse_instruction``: the instructions the templates build, read back."""

from __future__ import annotations

import pytest

from relabel.templates import ParsedInstruction, parse_instruction, primitive_instruction

NAMES = ["pink cup", "blue bowl", "red can", "cup"]


@pytest.mark.parametrize(
    ("call", "parsed"),
    [
        (
            ("grasp", "pink cup", "side", "left"),
            ParsedInstruction("grasp", "pink cup", approach="side", side="left"),
        ),
        (("grasp", "red can", "side"), ParsedInstruction("grasp", "red can", approach="side")),
        (("grasp", "pink cup", "top-down"), ParsedInstruction("grasp", "pink cup", approach="top-down")),
        (("grasp", "red can", "diagonal"), ParsedInstruction("grasp", "red can", approach="diagonal")),
        (("lift", "red can"), ParsedInstruction("lift", "red can")),
        (("reorient", "pink cup", "vertical"), ParsedInstruction("reorient", "pink cup", target="vertical")),
        (("place", "red can"), ParsedInstruction("place", "red can")),
        (("place", "pink cup", "blue bowl"), ParsedInstruction("place", "pink cup", near="blue bowl")),
    ],
)
def test_every_template_is_read_back(call, parsed):
    assert parse_instruction(primitive_instruction(*call), NAMES) == parsed


def test_names_are_whole_words_and_the_first_mentioned_is_acted_on():
    # the longest name where names overlap ("pink cup" holds "cup"); "cups" is no cup
    assert parse_instruction("lift the pink cup", NAMES).obj == "pink cup"
    assert parse_instruction("lift the cups", NAMES) == ParsedInstruction("lift")
    # a paraphrase names no scene object; the place's destination still is one
    assert parse_instruction("place the pink mug near the blue bowl", NAMES) == ParsedInstruction(
        "place", "blue bowl", near="blue bowl"
    )
    assert parse_instruction("place the red can near the teal kettle", NAMES).near is None
    # coarse tasks and other texts are in no primitive's template, but name their object
    assert parse_instruction("move pink cup near blue bowl", NAMES) == ParsedInstruction(obj="pink cup")
    assert parse_instruction("grasp the red can sideways", NAMES) == ParsedInstruction(obj="red can")
    assert parse_instruction("wait", NAMES) == ParsedInstruction()
