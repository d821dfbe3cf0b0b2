"""Tasks of several parts: how they split, what "it" names, the stub's program for every part, and the
judge that checks each part (on a stand-in scene, no simulator)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from stand_in_scene import LYING_Z, UPRIGHT_Z, FakeScene

from sim_scenes.tabletop import TABLE_TOP_Z
from skills_api import PlannerError, TaskJudge, parse_task
from skills_api.planners import program_for

KINDS = {"cup": "cup", "bowl": "bowl", "can": "can"}
POUR_THEN_TIDY = "pour the balls from the cup into the bowl, then move the can near the bowl"


@pytest.mark.parametrize(
    ("text", "parts"),
    [
        ("pour the balls from the cup into the bowl", [("pour", "cup", "bowl")]),
        (POUR_THEN_TIDY, [("pour", "cup", "bowl"), ("move_near", "can", "bowl")]),
        (
            "knock the can over and then stand it up",
            [("knock_over", "can", None), ("place_upright", "can", None)],
        ),
        ("pick up the can; place it near the bowl", [("pick", "can", None), ("move_near", "can", "bowl")]),
        (
            "knock the can over, and then pick up the cup",
            [("knock_over", "can", None), ("pick", "cup", None)],
        ),
        ("put the can next to the bowl", [("move_near", "can", "bowl")]),  # "next to" has no "then"
    ],
)
def test_a_task_splits_into_its_parts_in_order(text, parts):
    spec = parse_task(text, KINDS)
    assert [(p.kind, p.obj, p.obj2) for p in spec.parts] == parts
    assert (spec.kind, spec.obj, spec.obj2) == parts[0] and spec.text == text
    assert all(p.then == () for p in spec.parts)


def test_a_bad_part_is_named_in_the_error():
    with pytest.raises(PlannerError, match="does not know the task 'juggle the can'"):
        parse_task("pick up the cup, then juggle the can", KINDS)


def test_reset_options_lay_down_only_an_object_whose_first_part_stands_it_up():
    assert parse_task("stand the can up", KINDS).reset_options() == {"lying": ["can"]}
    assert parse_task("knock the can over, then stand it up", KINDS).reset_options() == {}
    assert parse_task("pour the balls from the cup", KINDS).reset_options() == {}


def test_the_stub_program_has_every_part_in_order():
    program = program_for(parse_task(POUR_THEN_TIDY, KINDS), KINDS)
    calls = [line for line in program.splitlines() if not line.startswith("#")]
    assert calls == [
        'grasp("cup", "side")',
        'lift("cup")',
        'move("cup", over="bowl")',
        'reorient("cup", "horizontal")',
        'reorient("cup", "vertical")',
        'place("cup", near="bowl")',
        'grasp("can", "side")',
        'lift("can")',
        'place("can", near="bowl")',
    ]
    assert "# part 1: pour cup, bowl" in program and "# part 2: move near can, bowl" in program
    assert "# part" not in program_for(parse_task("pick up the can", KINDS), KINDS)


# ---------------------------------------------------------------------- the judge
def _scene() -> FakeScene:
    s = FakeScene()
    s.put("cup", (0.0, 0.0, UPRIGHT_Z))
    s.put("bowl", (0.3, 0.0, UPRIGHT_Z), radius=0.08)
    s.put("can", (-0.3, 0.0, UPRIGHT_Z))
    s.balls = np.array([[0.3, 0.0, TABLE_TOP_Z + 0.02]] * 3)  # all in the bowl
    return s


def _carry_cup(judge: TaskJudge, s: FakeScene) -> None:
    """A clean pour's cup path: held, carried 10 cm up, set back upright."""
    for z, held in [(UPRIGHT_Z, True), (UPRIGHT_Z + 0.1, True), (UPRIGHT_Z, False)]:
        s.put("cup", (0.0, 0.0, z))
        s.grasped.discard("cup")
        if held:
            s.grasped.add("cup")
        judge(s)


def test_a_pour_into_the_bowl_then_an_untidied_can_is_a_failure():
    s = _scene()
    judge = TaskJudge(parse_task(POUR_THEN_TIDY, KINDS))
    _carry_cup(judge, s)
    report = judge.report(s)
    assert [r["success"] for r in report] == [True, False]  # the can never moved
    assert report[0]["balls_in_bowl"] == 3 and report[0]["into_bowl"] and "balls_in_bowl" not in report[1]
    assert not judge.success(s)
    s.put("can", (0.3 - 0.08 - 0.04 - 0.05, 0.0, UPRIGHT_Z))  # set down 5 cm from the bowl
    assert judge.success(s)


def test_a_pour_into_a_named_bowl_needs_the_balls_in_it():
    s = _scene()
    judge = TaskJudge(parse_task("pour the balls from the cup into the bowl", KINDS))
    _carry_cup(judge, s)
    assert judge.success(s)
    s.balls = np.array([[0.9, 0.0, TABLE_TOP_Z]] * 3)  # on the floor
    assert not judge.success(s)
    assert TaskJudge(parse_task("pour the balls from the cup", KINDS)).success(
        s
    )  # no bowl: emptied is enough


def test_a_part_undone_by_a_later_part_on_its_object_counts_if_it_held_once():
    s = _scene()
    judge = TaskJudge(parse_task("knock the can over, then stand it up", KINDS))
    judge(s)
    assert [r["success"] for r in judge.report(s)] == [False, True]  # standing: not knocked over yet
    s.put("can", (-0.3, 0.0, LYING_Z), 90.0)
    judge(s)  # knocked over: the first part holds once
    s.put("can", (-0.3, 0.0, UPRIGHT_Z))
    judge(s)
    assert judge.success(s)
    # the last part is judged at the end: lying again, it fails
    s.put("can", (-0.3, 0.0, LYING_Z), 90.0)
    assert [r["success"] for r in judge.report(s)] == [True, False]


def test_a_part_on_another_object_must_still_hold_at_the_end():
    s = _scene()
    judge = TaskJudge(parse_task("knock the can over, then pick up the cup", KINDS))
    s.put("can", (-0.3, 0.0, LYING_Z), 90.0)
    judge(s)
    s.put("can", (-0.3, 0.0, UPRIGHT_Z))  # stood up again by accident: the first part is undone
    s.put("cup", (0.0, 0.0, UPRIGHT_Z + 0.06))
    s.grasped.add("cup")
    judge(s)
    assert [r["success"] for r in judge.report(s)] == [False, True]


def test_a_task_over_1000_characters_is_refused_at_once():
    long = "pick up the can " + "and the cup " * 100
    t0 = time.perf_counter()
    with pytest.raises(PlannerError, match=r"the task is 1216 characters; describe it in at most 1000"):
        parse_task(long, KINDS)
    assert time.perf_counter() - t0 < 0.01
    parse_task(("pick up the can" + " " * 1000)[:1000], KINDS)  # at the limit
