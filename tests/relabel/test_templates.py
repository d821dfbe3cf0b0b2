"""The instruction templates word by word: every builder's exact output, its refusals, and the name forms
that training and the naming evaluation use (a changed word changes what the policy was trained on)."""

from __future__ import annotations

import pytest

from relabel import templates as t


def test_every_instruction_exactly():
    assert t.grasp_instruction("pink cup", "top-down") == "grasp the pink cup from the top"
    assert t.grasp_instruction("pink cup", "side") == "grasp the pink cup from the side"
    assert t.grasp_instruction("pink cup", "diagonal") == "grasp the pink cup diagonally"
    assert t.grasp_instruction("pink cup", "side", "left") == "grasp the pink cup from the left side"
    assert t.grasp_instruction("red can", "side", "right") == "grasp the red can from the right side"
    assert t.lift_instruction("red can") == "lift the red can"
    assert t.reorient_instruction("red can", "horizontal") == "reorient the red can to be horizontal"
    assert t.reorient_instruction("red can", "vertical") == "reorient the red can to be vertical"
    assert t.place_instruction("red can") == "place the red can"
    assert t.place_instruction("red can", "blue bowl") == "place the red can near the blue bowl"
    assert t.primitive_instruction("grasp", "cup", "side", "left") == "grasp the cup from the left side"
    assert t.primitive_instruction("reorient", "cup", "vertical") == "reorient the cup to be vertical"
    assert t.primitive_instruction("lift", "cup") == "lift the cup"
    assert t.primitive_instruction("place", "cup", "bowl") == "place the cup near the bowl"
    assert t.primitive_instruction("place", "cup") == "place the cup"


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: t.grasp_instruction("cup", "sideways"),
            "unknown approach 'sideways'; valid: top-down, side, diagonal",
        ),
        (
            lambda: t.grasp_instruction("cup", "top-down", "left"),
            "a side ('left') is named only for the 'side' approach, not 'top-down'",
        ),
        (lambda: t.grasp_instruction("cup", "side", "up"), "unknown side 'up'; valid: left, right"),
        (
            lambda: t.reorient_instruction("cup", "upside"),
            "unknown reorientation target 'upside'; valid: horizontal, vertical",
        ),
        (lambda: t.place_instruction("cup", "cup"), "place target 'cup' must name another object than 'cup'"),
        (lambda: t.place_instruction("cup", ""), "place target '' must name another object than 'cup'"),
        (
            lambda: t.primitive_instruction("push", "cup"),
            "unknown primitive 'push'; valid: grasp, lift, reorient, place",
        ),
        (lambda: t.primitive_instruction("grasp", "cup"), "unknown approach ''"),
        (lambda: t.primitive_instruction("reorient", "cup"), "unknown reorientation target ''"),
        (
            lambda: t.original_task("stack", "cup"),
            "unknown task 'stack'; valid: pick, knock_over, place_upright, move_near",
        ),
        (lambda: t.original_task("move_near", "cup"), "move_near needs a second object (obj2)"),
    ],
)
def test_refusals_name_the_valid_values(call, message):
    with pytest.raises(t.TemplateError) as info:
        call()
    assert str(info.value).startswith(message), str(info.value)


def test_original_tasks_and_named_sides():
    assert t.original_task("pick", "pink cup") == "pick pink cup"
    assert t.original_task("knock_over", "red can") == "knock red can over"
    assert t.original_task("place_upright", "red can") == "place red can upright"
    assert t.original_task("move_near", "red can", "blue bowl") == "move red can near blue bowl"
    left = "grasp the pink cup from the left side"
    assert t.without_side(left) == "grasp the pink cup from the side"
    assert t.without_side("grasp the pink cup from the right side") == "grasp the pink cup from the side"
    assert t.without_side("lift the left side cup") == "lift the left side cup"  # only at the end
    assert t.named_side(left) == "left" and t.named_side("grasp the cup from the right side") == "right"
    assert t.named_side("grasp the pink cup from the side") is None
    assert t.named_side("grasp the left side thing from the top") is None


def test_name_forms_for_evaluation_and_training():
    assert t.name_variants("pink cup", "cup") == {
        "short": "cup",
        "synonym": "pink mug",
        "overspecified": "shiny pink cup",
        "generic": "pink object",
    }
    assert t.name_variants("kettle", "kettle") == {
        "short": "kettle",
        "synonym": "teapot",
        "overspecified": "shiny kettle",
        "generic": "object",
    }
    assert t.training_name_forms("pink cup") == [
        "cup",
        "pink mug",
        "small pink cup",
        "plastic pink cup",
        "round pink cup",
        "big pink cup",
        "pink object",
    ]
    assert t.training_name_forms("green cube block", "block") == [
        "block",
        "green cube cube",
        "small green cube block",
        "plastic green cube block",
        "round green cube block",
        "big green cube block",
        "green cube object",
    ]
    # a one-word name: its noun is the name itself and drops out; the kind picks the synonym
    assert t.training_name_forms("apple", "fruit") == [
        "fruit",
        "small apple",
        "plastic apple",
        "round apple",
        "big apple",
        "object",
    ]
    assert t.EVAL_ADJECTIVE not in " ".join(t.training_name_forms("pink cup"))
    names = t.swap_names()
    assert len(names) == 48 and names[:2] == ["orange bottle", "orange jar"] and names[-1] == "yellow vase"


def test_move_over_instruction_reads_back_and_its_coarse_task_parses():
    from steer_common.tasks import parse_original_task

    text = t.primitive_instruction("move", "pink cup", "blue bowl")
    assert text == t.move_instruction("pink cup", "blue bowl") == "move the pink cup over the blue bowl"
    p = t.parse_instruction(text, ["pink cup", "blue bowl"])
    assert (p.primitive, p.obj, p.near) == ("move", "pink cup", "blue bowl")
    with pytest.raises(t.TemplateError, match="another object"):
        t.move_instruction("pink cup", "pink cup")
    task = parse_original_task("move the red can over the blue bowl")
    assert (task.kind, task.obj, task.obj2) == ("move_over", "red can", "blue bowl")
    assert task.text == t.original_task("move_over", "red can", "blue bowl") == "move red can over blue bowl"
    near = parse_original_task("move red can near blue bowl")
    assert near.kind == "move_near"  # "near" and "over" stay apart
