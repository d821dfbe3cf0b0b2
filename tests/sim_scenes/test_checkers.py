"""The success checkers and the primitive detector on a stand-in scene: every rule just inside and just outside
its tolerance, objects tilted between upright and lying, and the detector's hold streak (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest
from stand_in_scene import LYING_Z, UPRIGHT_Z, FakeScene, H, R

from sim_scenes.checkers import (
    DETECTED_PRIMITIVES,
    INTO_BOWL_SHARE,
    PUT_DOWN_STEPS,
    PourJudge,
    PrimitiveDetector,
    balls_in,
    footprint_gap,
    is_lying,
    is_upright,
    lifted,
    lying_on_table,
    moved,
    near,
    on_table,
    poured,
    task_success,
    up_axis,
)
from sim_scenes.tabletop import TABLE_TOP_Z


def _scene(tilt_deg: float = 0.0, z: float | None = None) -> FakeScene:
    s = FakeScene()
    s.put("cup", (0.0, 0.0, UPRIGHT_Z if z is None else z), tilt_deg)
    return s


# ---------------------------------------------------------------------- orientation
@pytest.mark.parametrize("deg", [0.0, 37.0, 90.0, 160.0])
def test_up_axis_is_the_objects_z_axis_in_the_world(deg):
    t = np.deg2rad(deg)
    np.testing.assert_allclose(up_axis(_scene(deg), "cup"), [0.0, -np.sin(t), np.cos(t)], atol=1e-12)
    s = FakeScene()
    s.put("cup", (0, 0, 1), deg, axis=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(up_axis(s, "cup"), [np.sin(t), 0.0, np.cos(t)], atol=1e-12)


@pytest.mark.parametrize(
    "deg,upright,lying",
    [
        (0.0, True, False),
        (24.9, True, False),  # within 25 degrees of vertical
        (25.1, False, False),
        (40.0, False, False),  # tilted: neither upright nor lying
        (59.9, False, False),
        (60.1, False, True),  # within 30 degrees of horizontal
        (90.0, False, True),
        (119.9, False, True),  # the other way up: still lying
        (120.1, False, False),
        (150.0, False, False),
        (180.0, False, False),  # upside down is not upright
    ],
)
def test_upright_and_lying_at_their_angles(deg, upright, lying):
    s = _scene(deg)
    assert (is_upright(s, "cup"), is_lying(s, "cup")) == (upright, lying)


# ---------------------------------------------------------------------- resting, lifted, near, moved
@pytest.mark.parametrize(
    "tilt,z,expected",
    [
        (0.0, UPRIGHT_Z, True),
        (0.0, UPRIGHT_Z + 0.019, True),  # 2 cm tolerance
        (0.0, UPRIGHT_Z - 0.019, True),
        (0.0, UPRIGHT_Z + 0.021, False),
        (0.0, UPRIGHT_Z - 0.021, False),
        (0.0, LYING_Z, False),  # upright at the lying height: sunk into the table
        (90.0, LYING_Z, True),
        (90.0, LYING_Z + 0.019, True),
        (90.0, LYING_Z - 0.021, False),
        (90.0, UPRIGHT_Z, False),  # lying at the upright height: in the air
        (40.0, LYING_Z, True),  # tilted (not upright): its rest height is the lying one
        (40.0, UPRIGHT_Z, False),
    ],
)
def test_on_table_at_its_tolerance(tilt, z, expected):
    assert on_table(_scene(tilt, z), "cup") is expected


def test_on_table_needs_the_object_released_and_takes_a_tolerance():
    s = _scene(0.0, UPRIGHT_Z + 0.03)
    assert not on_table(s, "cup") and on_table(s, "cup", tol=0.031) and not on_table(s, "cup", tol=0.029)
    s = _scene()
    s.grasped.add("cup")
    assert not on_table(s, "cup")


def test_lifted_needs_a_grasp_and_the_height():
    s = _scene()
    for dz, held, expected in ((0.049, True, False), (0.051, True, True), (0.2, False, False)):
        s.put("cup", (0.3, 0.1, UPRIGHT_Z + dz))
        s.grasped = {"cup"} if held else set()
        assert lifted(s, "cup") is expected, (dz, held)
    s.put("cup", (0.3, 0.1, UPRIGHT_Z + 0.03))
    s.grasped = {"cup"}
    assert lifted(s, "cup", min_height=0.029) and not lifted(s, "cup", min_height=0.031)


def _pair(gap: float, dz: float = 0.0) -> FakeScene:
    s = FakeScene()
    s.put("cup", (0.1, 0.2, UPRIGHT_Z))
    s.put("bowl", (0.1 + 0.6 * (R + 0.05 + gap), 0.2 + 0.8 * (R + 0.05 + gap), UPRIGHT_Z + dz), radius=0.05)
    return s


def test_footprint_gap_is_the_horizontal_distance_less_both_radii():
    assert footprint_gap(_pair(0.07), "cup", "bowl") == pytest.approx(0.07, abs=1e-12)
    assert footprint_gap(_pair(0.07, dz=0.5), "bowl", "cup") == pytest.approx(0.07, abs=1e-12)  # z ignored
    assert footprint_gap(_pair(-0.02), "cup", "bowl") == pytest.approx(-0.02, abs=1e-12)


def test_near_at_its_gap():
    assert near(_pair(0.099), "cup", "bowl") and not near(_pair(0.101), "cup", "bowl")
    assert near(_pair(0.049), "cup", "bowl", max_gap=0.05) and not near(_pair(0.051), "cup", "bowl", 0.05)


def test_moved_is_the_distance_since_reset_in_position_only():
    s = _scene()
    s.put("cup", (0.03, 0.04, UPRIGHT_Z + 0.12), tilt_deg=80.0)
    assert moved(s, "cup") == pytest.approx(0.13, abs=1e-12)
    s.put("cup", (0.0, 0.0, UPRIGHT_Z), tilt_deg=80.0)  # turned in place
    assert moved(s, "cup") == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------------- balls and pouring
def test_balls_in_counts_inside_the_cylinder_in_the_cups_frame():
    s = _scene()
    c = np.array([0.0, 0.0, UPRIGHT_Z])
    inside = [(R - 0.001, 0, 0), (0, -(R - 0.001), 0), (0, 0, H / 2 - 0.001), (0, 0, -(H / 2 - 0.001))]
    outside = [(R + 0.001, 0, 0), (0, R + 0.001, 0), (0, 0, H / 2 + 0.001), (0, 0, -(H / 2 + 0.001))]
    s.balls = c + np.array(inside)
    assert balls_in(s, "cup") == 4
    s.balls = c + np.array(outside)
    assert balls_in(s, "cup") == 0
    s.balls = c + np.array([*inside[:3], *outside])
    assert balls_in(s, "cup") == 3
    # lying along the world's -y axis (90 degrees about x): its height now runs along y
    s = _scene(90.0, LYING_Z)
    c = np.array([0.0, 0.0, LYING_Z])
    s.balls = c + np.array([(0, -(H / 2 - 0.001), 0), (0, H / 2 - 0.001, 0), (0, 0, H / 2 - 0.001)])
    assert balls_in(s, "cup") == 2
    s.balls = np.zeros((0, 3))
    assert balls_in(s, "cup") == 0


def test_poured_needs_an_empty_cup_upright_on_the_table():
    s = _scene()
    assert poured(s, "cup")
    s.balls = np.array([[0.0, 0.0, UPRIGHT_Z]])
    assert not poured(s, "cup")
    for scene in (_scene(30.0, UPRIGHT_Z), _scene(0.0, UPRIGHT_Z + 0.05)):  # tilted; in the air
        assert not poured(scene, "cup")
    s = _scene()
    s.grasped.add("cup")
    assert not poured(s, "cup")


# ---------------------------------------------------------------------- the paper's pouring rule
CARRY_Z = UPRIGHT_Z + 0.10  # held 10 cm up


def _pour_scene(n_balls: int = 4) -> FakeScene:
    s = _scene()
    s.put("bowl", (0.3, 0.0, TABLE_TOP_Z + H / 2), radius=0.08)
    s.balls = np.tile([0.0, 0.0, UPRIGHT_Z], (n_balls, 1))  # in the cup
    return s


def _play(judge: PourJudge, s: FakeScene, frames: list[tuple[float, float, bool]]) -> None:
    """Feed the judge one step per ``(z, tilt_deg, held)``, the cup at the origin."""
    for z, tilt, held in frames:
        s.put("cup", (0.0, 0.0, z), tilt)
        s.grasped.discard("cup")
        if held:
            s.grasped.add("cup")
        judge(s)


def _clean_pour() -> list[tuple[float, float, bool]]:
    return (
        [(UPRIGHT_Z, 0.0, False)] * 3  # standing
        + [
            (UPRIGHT_Z, 0.0, True),
            (UPRIGHT_Z, 0.0, False),
            (UPRIGHT_Z, 0.0, True),
        ]  # the grasp's contacts flicker
        + [(CARRY_Z, 0.0, True)] * 3
        + [(CARRY_Z, 110.0, True)] * 5  # tipped while held: lying, but in the air
        + [(CARRY_Z, 0.0, True)] * 3
        + [(UPRIGHT_Z, 0.0, False)] * 10  # the final place
    )


def test_a_clean_pour_is_a_full_success():
    s, judge = _pour_scene(), PourJudge("cup", "bowl")
    _play(judge, s, _clean_pour())
    s.balls = np.array([[0.3, 0.0, TABLE_TOP_Z + 0.02]] * 3 + [[0.6, 0.0, TABLE_TOP_Z]])  # 3 of 4 in the bowl
    score = judge.score(s)
    assert score["full"] and not score["half"] and score["credit"] == 1.0
    assert not score["knocked"] and not score["set_down"] and judge.clean
    assert score["balls_left"] == 0 and score["balls"] == 4
    assert score["balls_in_bowl"] == 3 and score["into_bowl"]  # exactly 3/4: enough


def test_into_the_bowl_needs_three_quarters_of_the_balls_and_a_standing_cup():
    s, judge = _pour_scene(), PourJudge("cup", "bowl")
    _play(judge, s, _clean_pour())
    in_bowl, floor = [0.3, 0.0, TABLE_TOP_Z + 0.02], [0.6, 0.0, TABLE_TOP_Z]
    s.balls = np.array([in_bowl] * 2 + [floor] * 2)  # 2 of 4: under 3/4
    assert INTO_BOWL_SHARE == 0.75
    assert judge.score(s)["full"] and not judge.score(s)["into_bowl"]
    s.balls = np.array([in_bowl] * 3 + [[0.0, 0.0, UPRIGHT_Z]])  # 3 in the bowl, one still in the cup
    assert not judge.score(s)["full"] and judge.score(s)["into_bowl"]
    s.balls = np.array([in_bowl] * 4)
    s.put("cup", (0.0, 0.0, LYING_Z), 90.0)  # fell over at the very end
    assert not judge.score(s)["into_bowl"]
    assert "into_bowl" not in PourJudge("cup").score(s)  # no bowl named: no bowl figures


def test_knocking_the_cup_over_and_standing_it_up_is_half_a_success():
    s, judge = _pour_scene(), PourJudge("cup", "bowl")
    frames = (
        [(UPRIGHT_Z, 0.0, False)] * 3
        + [(UPRIGHT_Z, 50.0, False), (LYING_Z, 90.0, False)]  # knocked onto its side
        + [(LYING_Z, 90.0, True), (CARRY_Z, 0.0, True)]  # picked up and stood up
        + [(UPRIGHT_Z, 0.0, False)] * 10
    )
    _play(judge, s, frames)
    s.balls = np.zeros((4, 3)) + [0.6, 0.0, TABLE_TOP_Z]
    score = judge.score(s)
    assert score["knocked"] and not score["full"] and score["half"] and score["credit"] == 0.5
    assert not score["into_bowl"]
    # lying a centimetre above the table, held, counts as on its side as well (within 2 cm)
    s.put("cup", (0.0, 0.0, LYING_Z + 0.019), 90.0)
    s.grasped.add("cup")
    assert lying_on_table(s, "cup")
    s.put("cup", (0.0, 0.0, LYING_Z + 0.021), 90.0)
    assert not lying_on_table(s, "cup")


def test_setting_the_cup_down_between_the_carry_and_the_final_place_is_half_a_success():
    frames = _clean_pour()
    mid = 9  # after the first carry
    for rest, set_down in ((PUT_DOWN_STEPS, True), (PUT_DOWN_STEPS - 1, False)):
        s, judge = _pour_scene(), PourJudge("cup")
        put_down = [(UPRIGHT_Z, 0.0, False)] * rest + [(UPRIGHT_Z, 0.0, True)]
        _play(judge, s, frames[:mid] + put_down + frames[mid:])
        s.balls = np.zeros((0, 3))
        score = judge.score(s)
        assert score["set_down"] is set_down, rest
        assert score["full"] is not set_down and score["half"] is set_down, rest


def test_a_cup_not_emptied_scores_nothing():
    s, judge = _pour_scene(), PourJudge("cup", "bowl")
    _play(judge, s, _clean_pour())
    score = judge.score(s)  # the balls never left the cup
    assert (score["full"], score["half"], score["credit"], score["balls_left"]) == (False, False, 0.0, 4)


# ---------------------------------------------------------------------- task_success per kind
def test_task_success_per_kind():
    s = _scene()
    assert task_success(s, "place_upright", "cup") and not task_success(s, "knock_over", "cup")
    assert task_success(s, "pour", "cup") and not task_success(s, "pick", "cup")
    assert task_success(_scene(90.0, LYING_Z), "knock_over", "cup")
    assert not task_success(_scene(90.0, LYING_Z), "place_upright", "cup")
    tilted = _scene(40.0, LYING_Z)  # on the table, tilted between upright and lying
    assert on_table(tilted, "cup")
    assert not task_success(tilted, "knock_over", "cup") and not task_success(tilted, "place_upright", "cup")
    assert not task_success(_scene(90.0, LYING_Z + 0.05), "knock_over", "cup")  # lying, in the air
    s.put("cup", (0, 0, UPRIGHT_Z + 0.06))
    s.grasped.add("cup")
    assert task_success(s, "pick", "cup")


def test_move_near_needs_near_on_the_table_and_moved_3cm():
    s = _pair(0.05)
    start = s.poses["cup"].copy()
    for dx, expected in ((0.029, False), (0.031, True)):
        s.poses["cup"] = start + np.r_[dx, 0, 0, 0, 0, 0, 0]
        s.poses["bowl"] = s.initial_poses["bowl"] + np.r_[dx, 0, 0, 0, 0, 0, 0]  # the same gap
        assert task_success(s, "move_near", "cup", "bowl") is expected, dx
    s.poses["bowl"] = s.initial_poses["bowl"] + np.r_[0.2, 0, 0, 0, 0, 0, 0]  # far now
    assert not task_success(s, "move_near", "cup", "bowl")
    s.poses["bowl"] = s.initial_poses["bowl"] + np.r_[0.031, 0, 0, 0, 0, 0, 0]
    s.grasped.add("cup")
    assert not task_success(s, "move_near", "cup", "bowl")


def test_task_success_rejects_an_unknown_kind():
    with pytest.raises(ValueError, match="no checker for task kind 'stack'"):
        task_success(_scene(), "stack", "cup")


# ---------------------------------------------------------------------- PrimitiveDetector
def test_detector_rejects_unknown_primitives_and_targets():
    assert DETECTED_PRIMITIVES == ("grasp", "lift", "reorient", "place", "move")
    with pytest.raises(
        ValueError, match=r"no detector for primitive 'push'; valid: grasp, lift, reorient, place"
    ):
        PrimitiveDetector(_scene(), "push", "cup")
    for arg in (None, "sideways"):
        with pytest.raises(
            ValueError, match=f"unknown reorientation target {arg!r}; valid: horizontal, vertical"
        ):
            PrimitiveDetector(_scene(), "reorient", "cup", arg)
    PrimitiveDetector(_scene(), "lift", "cup", "sideways")  # the target matters to reorient only


def test_grasp_is_reached_when_held():
    s = _scene()
    d = PrimitiveDetector(s, "grasp", "cup")
    assert not d.goal_reached(s)
    s.grasped.add("cup")
    assert d.goal_reached(s)


def test_lift_is_measured_from_where_the_call_found_the_object():
    s = _scene()
    s.put("cup", (0, 0, UPRIGHT_Z + 0.03))  # already 3 cm up when the call begins
    s.grasped.add("cup")
    d = PrimitiveDetector(s, "lift", "cup")
    for dz, expected in ((0.079, False), (0.081, True)):
        s.put("cup", (0, 0, UPRIGHT_Z + 0.03 + dz))
        assert d.goal_reached(s) is expected, dz
    s.grasped.clear()
    assert not d.goal_reached(s)  # dropped


@pytest.mark.parametrize(
    "arg,deg,expected",
    [
        ("horizontal", 99.9, False),  # the top 9.9 degrees below the horizon
        ("horizontal", 100.1, True),  # past 10 degrees
        ("horizontal", 90.0, False),
        ("horizontal", 0.0, False),
        ("vertical", 19.9, True),  # within 20 degrees of vertical
        ("vertical", 20.1, False),
        ("vertical", 90.0, False),
        ("vertical", 180.0, False),
    ],
)
def test_reorient_is_reached_past_its_angle_while_held(arg, deg, expected):
    s = _scene(deg)
    d = PrimitiveDetector(s, "reorient", "cup", arg)
    assert not d.goal_reached(s)  # not held
    s.grasped.add("cup")
    assert d.goal_reached(s) is expected


def test_place_is_reached_released_on_the_table_with_the_hand_6cm_away():
    s = _scene()
    d = PrimitiveDetector(s, "place", "cup")
    cup = s.poses["cup"][:3]
    for away, expected in ((0.059, False), (0.061, True)):
        s.eef = cup + np.array([0.6, 0.0, 0.8]) * away
        assert d.goal_reached(s) is expected, away
    s.grasped.add("cup")  # still held: not placed, however far the hand reads
    assert not d.goal_reached(s)
    s.grasped.clear()
    s.put("cup", (0, 0, UPRIGHT_Z + 0.05))  # released in the air
    assert not d.goal_reached(s)


def test_the_detector_fires_after_hold_steps_consecutive_checks_and_a_break_resets_it():
    s = _scene()
    d = PrimitiveDetector(s, "grasp", "cup")  # hold_steps 5 by default
    s.grasped.add("cup")
    assert [d(s) for _ in range(6)] == [False] * 4 + [True, True]
    s.grasped.clear()
    assert not d(s) and d.streak == 0
    s.grasped.add("cup")
    assert [d(s) for _ in range(5)] == [False] * 4 + [True]
    quick = PrimitiveDetector(s, "grasp", "cup", hold_steps=2)
    assert [quick(s) for _ in range(3)] == [False, True, True]


def test_each_tolerance_is_strict_at_its_exact_value():
    """A value landing exactly on a tolerance is outside it (``<`` / ``>``, not ``<=`` / ``>=``)."""
    s = FakeScene()
    s.put("cup", (0.0, 0.0, 0.0))
    s.geometry["cup"].height = 0.12
    s.balls = np.array([[0.04, 0.0, 0.0], [0.0, 0.0, 0.06], [0.0, 0.0, -0.06], [0.0, 0.03, 0.0]])
    assert balls_in(s, "cup") == 1  # on the wall, on the rim, on the bottom: not inside
    z = s.poses["cup"][2]
    assert not on_table(s, "cup", tol=abs(z - (TABLE_TOP_Z + H / 2)))
    s.grasped.add("cup")
    s.put("cup", (0.0, 0.0, 0.05))
    assert not lifted(s, "cup", min_height=0.05)
    d = PrimitiveDetector(s, "lift", "cup")
    s.put("cup", (0.0, 0.0, 0.13))  # start 0.05 + 0.08: the difference rounds to exactly 0.08
    assert s.poses["cup"][2] - d.start_z == 0.08 and not d.goal_reached(s)
    p = _pair(0.07)
    assert not near(p, "cup", "bowl", max_gap=footprint_gap(p, "cup", "bowl"))
    m = FakeScene()
    m.put("cup", (0.0, 0.0, UPRIGHT_Z))
    m.put("bowl", (0.0, R + 0.05 + 0.05, UPRIGHT_Z), radius=0.05)
    m.poses["cup"][0] = 0.03  # moved exactly 3 cm
    assert moved(m, "cup") == 0.03 and not task_success(m, "move_near", "cup", "bowl")
    placed = _scene(0.0, UPRIGHT_Z)
    placed.poses["cup"][:3] = [0.0, 0.0, UPRIGHT_Z]
    placed.eef = np.array([0.06, 0.0, UPRIGHT_Z])
    assert not PrimitiveDetector(placed, "place", "cup").goal_reached(placed)


def test_over_needs_the_object_held_above_the_other_within_the_radius():
    from sim_scenes.checkers import OVER_RADIUS, over

    s = FakeScene()
    s.put("bowl", (0.0, 0.0, UPRIGHT_Z))
    above = UPRIGHT_Z + H + 0.01  # the held cup's bottom 1 cm above the bowl's top
    s.put("cup", (OVER_RADIUS - 0.001, 0.0, above))
    assert not over(s, "cup", "bowl")  # not held
    s.grasped = {"cup"}
    assert over(s, "cup", "bowl")
    s.put("cup", (OVER_RADIUS + 0.001, 0.0, above))
    assert not over(s, "cup", "bowl")  # too far out
    s.put("cup", (0.0, 0.0, UPRIGHT_Z + H - 0.01))
    assert not over(s, "cup", "bowl")  # its bottom below the bowl's top: beside or in it, not over


def test_move_is_reached_at_the_carry_spot_once_the_hand_slows():
    """A block hangs centred over the bowl (a cup or can short of it, scripted.pour_spot): over the bowl but
    5 cm off that spot is not there yet, even with the hand slowed down (a move just starting)."""
    s = FakeScene()
    s.put("bowl", (0.0, 0.0, UPRIGHT_Z), kind="bowl")
    s.put("cup", (0.05, 0.0, UPRIGHT_Z + H + 0.02), kind="block")
    s.grasped = {"cup"}
    d = PrimitiveDetector(s, "move", "cup", "bowl")
    s.eef = s.eef + np.array([0.002, 0.0, 0.0])
    assert not d.goal_reached(s)  # over the bowl, slow, but 5 cm from the spot
    s.put("cup", (0.02, 0.0, UPRIGHT_Z + H + 0.02))
    s.eef = s.eef + np.array([0.02, 0.0, 0.0])  # there, still moving 2 cm a step
    assert not d.goal_reached(s)
    s.eef = s.eef + np.array([0.002, 0.0, 0.0])
    assert d.goal_reached(s)
    assert task_success(s, "move_over", "cup", "bowl")
    s.grasped = set()
    assert not d.goal_reached(s) and not task_success(s, "move_over", "cup", "bowl")
