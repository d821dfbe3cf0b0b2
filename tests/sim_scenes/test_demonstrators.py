"""Every scripted demonstrator succeeds in at least 90% of 20 seeded episodes; pick varies its strategy."""

from __future__ import annotations

import numpy as np
import pytest

from sim_scenes import SceneError
from sim_scenes.demonstrators import Task, parse_task, run_demo
from sim_scenes.tabletop import TabletopEnv

SEEDS = range(20)


@pytest.fixture(scope="module")
def env():
    e = TabletopEnv()
    yield e
    e.close()


def _sweep(env, kind: str, obj2: str | None = None):
    results = []
    for seed in SEEDS:
        obj = "pink cup" if seed % 2 else "red can"
        demo = run_demo(env, Task(kind, obj, obj2), seed=seed, record=False)
        results.append(demo.truth)
    return results


@pytest.mark.parametrize(
    "kind,obj2", [("pick", None), ("knock_over", None), ("place_upright", None), ("move_near", "blue bowl")]
)
def test_demonstrator_success_rate(env, kind, obj2):
    truths = _sweep(env, kind, obj2)
    successes = sum(t.success for t in truths)
    assert successes >= 18, f"{kind}: {successes}/20 succeeded"
    if kind == "pick":
        assert len({t.approach for t in truths}) >= 3
    # Ground truth is consistent: segments tile the episode and the grasp happens inside the grasp segment.
    for t in truths:
        if not t.success:
            continue
        assert t.segments[0].start == 0 and t.segments[-1].end == t.length
        for a, b in zip(t.segments, t.segments[1:], strict=False):
            assert a.end == b.start
        assert t.segments[0].label == "grasp"
        assert t.segments[0].start <= t.grasp_frames[0] < t.segments[0].end
        if kind in ("knock_over", "place_upright"):
            labels = [s.label for s in t.segments]
            assert labels == ["grasp", "reorient", "place"]
            expected = "horizontal" if kind == "knock_over" else "vertical"
            assert t.segments[1].direction == expected
            assert len(t.release_frames) == 1


def test_a_bowl_wider_than_the_gripper_is_picked_by_its_rim(env):
    # the bowl (15 cm across) cannot be closed around: the top-down grasp pinches the wall nearest the robot
    from sim_scenes.scripted import grasp_pose
    from sim_scenes.tabletop import ROBOT_BASE_XY

    successes = 0
    for seed in range(6):
        demo = run_demo(env, Task("pick", "blue bowl"), seed=seed, record=False)
        successes += demo.truth.success
    assert successes >= 5, f"pick blue bowl: {successes}/6"
    env.reset(seed=0)
    point, rot = grasp_pose(env, "blue bowl", "top-down")
    base = env.object_pose("blue bowl")[:2]
    to_point, to_robot = point[:2] - base, ROBOT_BASE_XY - base
    radius = env.geometry["blue bowl"].radius
    assert radius - 0.01 < np.linalg.norm(to_point) < radius  # on the wall, not over the middle
    assert np.dot(to_point, to_robot) / np.linalg.norm(to_point) / np.linalg.norm(to_robot) > 0.99
    assert abs(np.dot(rot[:2, 1], to_robot)) / np.linalg.norm(to_robot) > 0.99  # fingers across the wall


def test_parse_task_rejects_unknown_objects_and_forms():
    names = ["pink cup", "red can"]
    assert parse_task("knock pink cup over", names) == Task("knock_over", "pink cup")
    assert parse_task("move red can near pink cup", names) == Task("move_near", "red can", "pink cup")
    with pytest.raises(SceneError, match="scene objects: pink cup, red can"):
        parse_task("pick teapot", names)
    with pytest.raises(SceneError, match="valid forms"):
        parse_task("juggle the cup", names)


def test_demonstrator_refuses_tasks_it_cannot_do(env):
    with pytest.raises(SceneError, match="valid tasks"):
        run_demo(env, Task("knock_over", "blue bowl"), seed=0)


def test_noisy_servo_records_the_clean_action_as_its_label(env):
    """DART labels: the executed action carries the operator's noise, the recorded one is the noise-free law."""

    from sim_scenes.scripted import Style, _current_rot, servo, take_label

    env.reset(seed=0)
    target = env.last_obs["eef_pos"] + np.array([0.06, -0.03, 0.02])
    rot = _current_rot(env)
    noisy = Style(noise=0.1, rng=np.random.default_rng(1))
    executed = next(servo(env, target, rot, -1.0, noisy))
    label = take_label(noisy, executed)
    clean = next(servo(env, target, rot, -1.0, Style()))  # same observation, no noise
    np.testing.assert_allclose(label, clean)
    assert np.abs(executed[:6] - label[:6]).max() > 0.01
    assert take_label(noisy, executed) is executed  # read once; a hold() step records itself

    # A deliberate detour is labeled with the way to the real target.
    style = Style()
    detour = next(servo(env, target + 0.05, rot, -1.0, style, label_target=lambda obs: (target, rot)))
    assert not np.allclose(detour, clean)
    np.testing.assert_allclose(take_label(style, detour), clean)


def test_a_demo_the_script_gives_up_on_is_a_failed_attempt_not_an_error(env, monkeypatch):
    """The collector retries failed attempts; a script refusing its situation mid-way must not crash it."""
    from sim_scenes import scripted

    real_grasp = scripted.grasp

    def grasp_that_gives_up(env, name, approach, style):
        for i, action in enumerate(real_grasp(env, name, approach, style)):
            if i == 20:
                raise SceneError(f"{name} is lying down: only a top-down grasp is scripted for it")
            yield action

    monkeypatch.setattr(scripted, "grasp", grasp_that_gives_up)
    demo = run_demo(env, Task("pick", "red can"), seed=0)
    assert not demo.truth.success
    assert len(demo.actions) == 20 and [s.label for s in demo.truth.segments] == ["grasp"]


def test_a_lined_up_hand_at_the_pre_grasp_pose_is_labeled_to_go_in(env):
    """The grasp's memoryless labels: at the pre-grasp pose the label advances along the approach."""

    from sim_scenes.scripted import approach_label, grasp_pose
    from steer_common.rotations import matrix_to_quat

    env.reset(seed=0)
    point, rot = grasp_pose(env, "pink cup", "side")
    a = rot[:, 2]
    pre = point - a * 0.12
    label = approach_label(point, rot, pre)
    obs = {"eef_pos": pre.copy(), "eef_quat": matrix_to_quat(rot)}
    target, _ = label(obs)
    assert np.dot(target - pre, a) == pytest.approx(0.015)  # one waypoint in, along the approach
    obs["eef_pos"] = pre + np.cross(a, [0, 0, 1]) * 0.03  # 3 cm off the line: back to the pre-grasp pose
    np.testing.assert_allclose(label(obs)[0], pre)


def test_a_pressed_place_is_labeled_open_while_the_closed_hand_pushes_down(env):
    """Style.press_prob: the executed hand pushes the set-down object onto the table, the label opens."""

    from sim_scenes import scripted

    style = scripted.Style(press_prob=1.0)
    demo = run_demo(env, Task("knock_over", "pink cup"), seed=1, style=style)
    assert demo.truth.success
    release = demo.truth.release_frames[0]
    grip = np.array([a[6] for a in demo.actions])
    assert grip[release - 1] > 0 and (grip[release : release + 3] < 0).all()
    # at the labeled release the fingers are still closed: the press frames (executed closed, labeled open)
    widths = [abs(o["gripper_qpos"][0]) + abs(o["gripper_qpos"][1]) for o in demo.observations]
    assert widths[release + 1] < widths[-1] - 0.005
    moves = np.array([a[:6] for a in demo.actions[release : release + 3]])
    assert np.abs(moves).max() == 0.0  # labeled: stay and open


def test_press_prob_presses_places_on_their_own_stream(env):
    """run_demo(press_prob=1): the pressed place's demonstration equals the plain one up to the release."""
    task = Task("place_upright", "pink cup")
    plain = run_demo(env, task, seed=5)
    pressed = run_demo(env, task, seed=5, press_prob=1.0)
    assert plain.truth.success and pressed.truth.success
    a, b = np.array(plain.actions), np.array(pressed.actions)
    release = plain.truth.release_frames[0]
    assert pressed.truth.release_frames[0] == release  # the label opens where the plain script let go ...
    assert np.array_equal(a[:release], b[:release])  # ... and everything before is the same demonstration
    # ... and the press is labeled "stay and open" while the executed hand pushes on (the test above)
    assert np.abs(b[release : release + 3, :6]).max() == 0.0 and (b[release : release + 3, 6] < 0).all()
    assert len(b) > len(a)


def test_lying_inward_stands_up_a_cup_lying_with_its_top_towards_the_midline(env):
    """run_demo(lying_inward=1): the cup starts with its top towards y = 0, and the script still stands it up."""
    from steer_common.rotations import quat_to_matrix

    task = Task("place_upright", "pink cup")
    for seed in (5, 6):
        for lying_inward, side in ((1.0, -1), (0.0, 1)):
            demo = run_demo(env, task, seed=seed, lying_inward=lying_inward)
            assert demo.truth.success, (seed, lying_inward)
            start = demo.observations[0]["objects"]["pink cup"]
            away = np.sign(start[1])  # the direction away from the midline
            assert quat_to_matrix(start[3:])[1, 2] * away * side > 0.5, (seed, lying_inward)
            # Stood up, the cup is held in a side grasp: from the midline outwards when it lay pointing away
            # from it, from the far side inwards (the hand pointing back across) when it lay pointing in.
            stood = demo.observations[demo.truth.segments[2].start]
            assert quat_to_matrix(stood["eef_quat"])[1, 2] * away * side > 0.5, (seed, lying_inward)


def test_other_side_grasps_from_the_side_the_script_would_not_take(env):
    """run_demo(other_side=1): a side pick comes from the other side of the object where that side is clear
    (the truth's approach vector says so too); other_side=0 is the demonstration as before."""
    from sim_scenes import scripted
    from steer_common.rotations import approach_side

    task = Task("pick", "pink cup")
    seen = 0
    for seed in (5, 1):  # 5: the other side is clear; 1: neighbours block it (the layouts are crowded)
        plain = run_demo(env, task, seed=seed, approach="side", record=False)
        other = run_demo(env, task, seed=seed, approach="side", record=False, other_side=1.0)
        again = run_demo(env, task, seed=seed, approach="side", record=False, other_side=0.0)
        assert np.array_equal(np.array(plain.actions), np.array(again.actions))
        env.reset(seed=seed)
        flip = scripted.other_side(env, "pink cup")
        own, got = approach_side(plain.truth.approach_vector), approach_side(other.truth.approach_vector)
        assert got == (flip or own), seed
        if flip is not None:
            seen += 1
            assert got != own and other.truth.success, seed
    assert seen >= 1


def test_lower_blockers_takes_the_side_whose_neighbours_are_lower_when_both_are_blocked(env):
    """Where neighbours stand in both corridors, ``lower_blockers`` comes from the side with the lower tallest
    blocker; where one corridor is clear the rule says nothing and the demonstration is as before."""
    from sim_scenes import scripted
    from steer_common.rotations import approach_side

    task = Task("pick", "pink cup")
    env.reset(seed=20)  # both sides blocked; the script prefers the left, the lower blockers are on the right
    assert approach_side(scripted.approach_vector(env, "pink cup", "side")) == "left"
    assert scripted.lower_blocked_side(env, "pink cup") == "right"
    tops = {
        side: max(
            scripted.object_top(env, b)
            for b in scripted._corridor_blockers(
                env, "pink cup", scripted.approach_vector(env, "pink cup", "side", side)[:2]
            )
        )
        for side in ("left", "right")
    }
    assert tops["right"] < tops["left"] - 0.01
    demo = run_demo(env, task, seed=20, approach="side", record=False, lower_blockers=True)
    assert approach_side(demo.truth.approach_vector) == "right" and demo.truth.success
    plain = run_demo(env, task, seed=20, approach="side", record=False)
    assert approach_side(plain.truth.approach_vector) == "left"
    env.reset(seed=5)  # the other side is clear here: no rule, the same demonstration either way
    assert scripted.lower_blocked_side(env, "pink cup") is None
    a = run_demo(env, task, seed=5, approach="side", record=False, lower_blockers=True)
    b = run_demo(env, task, seed=5, approach="side", record=False)
    assert np.array_equal(np.array(a.actions), np.array(b.actions))


def test_primitive_detector_follows_the_scripted_pour(env):
    """The state-based termination on the scripted pour: each primitive's goal is first reached late in its
    script and then holds to the script's end, and the detector fires exactly ``hold_steps`` checks after it
    was first reached (not before, and at every check after)."""
    from sim_scenes.checkers import (
        HORIZONTAL_DONE_Z,
        LIFT_DONE_M,
        VERTICAL_DONE_Z,
        PrimitiveDetector,
        on_table,
        up_axis,
    )
    from sim_scenes.demonstrators import primitive_actions

    env.reset(seed=1)
    done = {
        "grasp": lambda d: env.is_grasped("pink cup"),
        "lift": lambda d: (
            env.is_grasped("pink cup") and env.object_pose("pink cup")[2] - d.start_z > LIFT_DONE_M
        ),
        "horizontal": lambda d: (
            env.is_grasped("pink cup") and up_axis(env, "pink cup")[2] < HORIZONTAL_DONE_Z
        ),
        "vertical": lambda d: env.is_grasped("pink cup") and up_axis(env, "pink cup")[2] > VERTICAL_DONE_Z,
        "place": lambda d: on_table(env, "pink cup") and not env.is_grasped("pink cup"),
    }
    for primitive, arg in (
        ("grasp", "side"),
        ("lift", None),
        ("reorient", "horizontal"),
        ("reorient", "vertical"),
        ("place", None),
    ):
        detector = PrimitiveDetector(env, primitive, "pink cup", arg)
        assert not detector.goal_reached(env), primitive
        reached, fired = [], []
        for _ in map(env.step, primitive_actions(env, primitive, "pink cup", arg)):
            reached.append(detector.goal_reached(env))
            fired.append(detector(env))
        n, first = len(reached), reached.index(True) if any(reached) else None
        assert first is not None and first >= n // 2, (primitive, arg, first, n)
        assert all(reached[first:]), (primitive, arg)  # once reached, the goal holds to the script's end
        hold = detector.hold_steps
        assert fired == [False] * (first + hold - 1) + [True] * (n - first - hold + 1), (primitive, arg)
        assert done[arg if primitive == "reorient" else primitive](detector), (primitive, arg)
    with pytest.raises(ValueError, match="valid: horizontal, vertical"):
        PrimitiveDetector(env, "reorient", "pink cup", "sideways")
