"""Event detection on synthetic trajectories with known events (numpy only, no dataset)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from segmentation_oracle import reference_segment_episode

from relabel import templates
from relabel.anchors import ANCHORS_INT, LabelMap, nearest_anchor
from relabel.events import EventConfig, gripper_state, segment_episodes
from relabel.profiles import BUILTIN_PROFILES
from relabel.signals import approach_vectors, gripper_closedness, orientation_matrices
from relabel.synthetic import Cycle, make_episode

PROFILE = BUILTIN_PROFILES["steer-sim"]


def segment_one(
    *,
    state,
    height,
    approach=None,
    anchor_idx=None,
    cfg=None,
    fps=20.0,
    task="pick pink cup",
    near=None,
    over=None,
    label_map=None,
    episode_index=0,
):
    """:func:`segment_episodes` of one episode (approach default: side, (1, 0, 0)), checked against the oracle."""
    state = np.asarray(state, dtype=np.int8)
    n = state.size
    approach = np.tile([1.0, 0.0, 0.0], (n, 1)) if approach is None else np.asarray(approach, dtype=float)
    anchor_idx = nearest_anchor(approach) if anchor_idx is None else np.asarray(anchor_idx)
    kwargs = dict(
        approach=approach,
        anchor_idx=anchor_idx,
        height=np.asarray(height, dtype=float),
        fps=fps,
        label_map=label_map or LabelMap(),
        cfg=cfg or EventConfig(),
    )
    [ep] = segment_episodes(
        episode_index=np.array([episode_index]),
        starts=np.array([0]),
        stops=np.array([n]),
        tasks=[task],
        objs=["pink cup"],
        nears=[near],
        overs=[over],
        state=state,
        **kwargs,
    )
    ref = reference_segment_episode(
        episode_index=episode_index, task=task, obj="pink cup", near=near, over=over, state=state, **kwargs
    )
    assert ep.to_dict() == ref.to_dict()
    return ep


def spans(ep):
    return [(s.label, s.start, s.end) for s in ep.segments]


def label(cycles, flicker=False, seed=0, near=None):
    arrays, gt = make_episode(cycles, rng=np.random.default_rng(seed), flicker=flicker)
    n = arrays["state"].shape[0]
    starts, stops = np.array([0]), np.array([n])
    closed = gripper_closedness(arrays["action"], PROFILE.gripper)
    state = gripper_state(closed, starts, stops, 0.75, 0.3, 3)
    approach = approach_vectors(
        orientation_matrices(arrays["state"], PROFILE.orientation), PROFILE.approach_axis
    )
    ep = segment_one(
        task=gt["task"],
        near=near,
        state=state,
        approach=approach,
        height=arrays["state"][:, 2].astype(float),
    )
    return ep, gt


@pytest.mark.parametrize("approach", ["top-down", "side", "diagonal"])
def test_pick_grasp_frame_approach_and_final_lift(approach):
    ep, gt = label([Cycle("pick", approach)])
    assert ep.skipped is None
    assert ep.grasp_frames == gt["grasp_frames"]
    assert ep.release_frames == []
    assert [s.label for s in ep.segments] == ["grasp", "lift"]
    assert ep.grasps[0].approach == approach
    assert ep.segments[0].instruction.startswith("grasp the pink cup")
    assert ep.segments[-1].end == gt["length"]


def test_segments_cover_every_frame_contiguously():
    ep, gt = label([Cycle("knock_over"), Cycle("place_upright")])
    assert ep.segments[0].start == 0 and ep.segments[-1].end == gt["length"]
    for a, b in zip(ep.segments[:-1], ep.segments[1:], strict=True):
        assert a.end == b.start
    assert len(ep.frame_instructions()) == gt["length"]


@pytest.mark.parametrize(("kind", "direction"), [("knock_over", "horizontal"), ("place_upright", "vertical")])
def test_reorientation_direction(kind, direction):
    ep, gt = label([Cycle(kind)])
    assert [s.label for s in ep.segments] == ["grasp", "lift", "reorient", "place"]
    reo = [s for s in ep.segments if s.label == "reorient"]
    assert len(reo) == 1 and reo[0].direction == direction
    assert reo[0].instruction == f"reorient the pink cup to be {direction}"
    true = next(s for s in gt["segments"] if s["label"] == "reorient")
    assert abs(reo[0].start - true["start"]) <= 3 and abs(reo[0].end - true["end"]) <= 3


def test_move_near_is_lift_then_place_with_release():
    ep, gt = label([Cycle("move_near", "side")])
    assert [s.label for s in ep.segments] == ["grasp", "lift", "place"]
    assert ep.release_frames == gt["release_frames"]


def test_every_grasp_release_cycle_is_segmented():
    ep, gt = label([Cycle("move_near", "side"), Cycle("pick", "top-down")])
    assert ep.grasp_frames == gt["grasp_frames"] and len(ep.grasp_frames) == 2
    assert [s.label for s in ep.segments] == ["grasp", "lift", "place", "grasp", "lift"]
    assert [g.approach for g in ep.grasps] == ["side", "top-down"]


def test_gripper_flicker_is_debounced():
    ep, gt = label([Cycle("pick", "side")], flicker=True)
    assert ep.grasp_frames == gt["grasp_frames"]


def test_hysteresis_and_debounce_vectorized_across_episodes():
    c = np.array([0, 0, 1, 0, 0, 0.6, 0.6, 1, 1, 1, 0.4, 1, 1, 0, 0, 1, 1, 1], dtype=float)
    starts, stops = np.array([0, 15]), np.array([15, 18])
    s = gripper_state(c, starts, stops, 0.75, 0.3, 2)
    # frame 2 blip removed; 0.6 holds previous (open); 0.4 holds closed; second episode starts closed
    assert s.tolist() == [0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 1, 1, 1]


def test_length_one_and_no_grasp_are_skipped_with_reasons():
    ep, _ = label([Cycle("pick", "side")])
    one = segment_one(
        state=np.zeros(1), approach=np.zeros((1, 3)), anchor_idx=np.zeros(1, dtype=int), height=[0.0]
    )
    assert "1 frame" in one.skipped
    none = segment_one(
        state=np.zeros(30),
        approach=np.zeros((30, 3)),
        anchor_idx=np.zeros(30, dtype=int),
        height=np.zeros(30),
    )
    closed = segment_one(state=np.ones(30), height=np.zeros(30))
    assert "closed from the first frame" in closed.skipped and "closed from" not in none.skipped
    assert none.skipped.startswith("no grasp")
    assert ep.skipped is None


def test_unnamed_approach_skips_with_label_map_hint():
    arrays, gt = make_episode([Cycle("pick", "top-down")])
    n = arrays["state"].shape[0]
    up = np.tile([0.0, 0.0, 1.0], (n, 1))  # gripper pointing up: "from-below"
    ep = segment_one(
        task=gt["task"],
        state=gripper_state(
            gripper_closedness(arrays["action"], PROFILE.gripper), np.array([0]), np.array([n]), 0.75, 0.3, 3
        ),
        approach=up,
        height=arrays["state"][:, 2].astype(float),
    )
    assert ep.skipped and "from-below" in ep.skipped and "--label-map" in ep.skipped
    renamed = LabelMap({"0,0,1": "top-down"})
    assert renamed.label(up[:1])[0] == "top-down"


def test_place_of_move_near_names_the_target():
    ep, _ = label([Cycle("move_near", "side")], near="blue bowl")
    assert ep.segments[-1].instruction == "place the pink cup near the blue bowl"
    ep, _ = label([Cycle("move_near", "side")])
    assert ep.segments[-1].instruction == "place the pink cup"


# ---------------------------------------------------------------------------------------------------------
# The boundaries of every rule: each test sits on a threshold and one step past it, so a flipped comparison
# or a moved split point fails. Heights are multiples of powers of two (exact in floating point) with
# thresholds to match, so "exactly at" really is exactly at.

EXACT = EventConfig(lift_start_m=0.125, min_lift_m=0.25)  # the other thresholds at their defaults
TINY = 2.0**-20
SIDE = int(np.flatnonzero((ANCHORS_INT == [1, 0, 0]).all(axis=1))[0])
TOP_DOWN = int(np.flatnonzero((ANCHORS_INT == [0, 0, -1]).all(axis=1))[0])
DIAGONAL = int(np.flatnonzero((ANCHORS_INT == [1, 0, -1]).all(axis=1))[0])


def cycle_state(*runs):
    """Gripper state from alternating (open, closed, open, ...) run lengths."""
    return np.concatenate([np.full(n, i % 2, dtype=np.int8) for i, n in enumerate(runs)])


@pytest.mark.parametrize("polarity", [1.0, 0.0])
@pytest.mark.parametrize(("run", "kept"), [(2, False), (3, True), (4, True)])
def test_debounce_flips_interior_runs_shorter_than_min_run(polarity, run, kept):
    # min_run 3 = the steer-sim profile's debounce_s 0.15 at 20 fps
    assert max(1, round(PROFILE.gripper.debounce_s * 20)) == 3
    c = np.full(20, 1.0 - polarity)
    c[8 : 8 + run] = polarity
    s = gripper_state(c, np.array([0]), np.array([20]), 0.75, 0.3, 3)
    want = c if kept else np.full(20, 1.0 - polarity)
    assert s.tolist() == want.astype(int).tolist()


def test_debounce_keeps_short_runs_at_either_episode_end():
    # episodes [0, 7) and [7, 15): closed runs of 2 at the first one's start, at its end, and at the second's start
    c = np.array([1, 1, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0], dtype=float)
    s = gripper_state(c, np.array([0, 7]), np.array([7, 15]), 0.75, 0.3, 3)
    assert s.tolist() == c.astype(int).tolist()


def test_hysteresis_closes_at_and_opens_at_the_thresholds_inclusive():
    c = np.array([0.0, 0.7499, 0.75, 0.5, 0.3001, 0.3, 0.5, 0.7499, 0.75])
    s = gripper_state(c, np.array([0]), np.array([c.size]), 0.75, 0.3, 1)
    assert s.tolist() == [0, 0, 1, 1, 1, 0, 0, 0, 1]


@pytest.mark.parametrize(("step", "grasp_end"), [(0.0, 9), (TINY, 8)])
def test_grasp_segment_ends_at_the_first_frame_strictly_above_lift_start(step, grasp_end):
    h = np.zeros(30)
    h[8] = EXACT.lift_start_m + step  # exactly lift_start_m above the grasp height is not a rise
    h[9:20] = 0.5
    h[20:] = 1.0
    ep = segment_one(state=cycle_state(5, 25), height=h, cfg=EXACT)
    assert spans(ep) == [("grasp", 0, grasp_end), ("lift", grasp_end, 30)]
    assert ep.grasp_frames == [5] and ep.warnings == []


def test_grasp_segment_without_rise_lasts_the_settle_time_or_until_the_release():
    held = segment_one(state=cycle_state(5, 25), height=np.zeros(30))
    assert spans(held) == [("grasp", 0, 15), ("lift", 15, 30)]  # 0.5 s at 20 fps after the grasp at 5
    assert held.warnings == ["held from frame 5 to the end without lifting by 0.03 m"]
    released = segment_one(state=cycle_state(5, 6, 9), height=np.zeros(20))
    assert spans(released) == [("grasp", 0, 11), ("place", 11, 20)]
    assert released.release_frames == [11]


@pytest.mark.parametrize(("peak", "warned"), [(0.5, False), (0.5 - TINY, True)])
def test_held_to_the_end_warns_below_min_lift_only(peak, warned):
    h = np.zeros(30)
    h[9:20] = 0.25  # the grasp segment ends at 9, at height 0.25
    h[20] = peak  # min_lift_m (0.25) above it, or just short of that
    ep = segment_one(state=cycle_state(5, 25), height=h, cfg=EXACT)
    assert spans(ep) == [("grasp", 0, 9), ("lift", 9, 30)]
    assert bool(ep.warnings) == warned


def _lift_then_release_heights(at_threshold: float, before: float, peak: float = 0.5) -> np.ndarray:
    h = np.zeros(45)
    h[9] = 0.25  # the rise: the grasp segment ends here, h0 = 0.25
    h[10:19] = 0.3
    h[19] = before
    h[20] = at_threshold
    h[21:30] = peak
    h[30:35] = 0.3
    h[35:] = 0.1
    return h


def test_lift_place_split_is_the_first_frame_at_95_percent_of_the_peak():
    threshold = 0.25 + 0.95 * (0.5 - 0.25)
    state = cycle_state(5, 30, 10)  # grasp at 5, release at 35
    ep = segment_one(state=state, height=_lift_then_release_heights(threshold, threshold - TINY), cfg=EXACT)
    assert spans(ep) == [("grasp", 0, 9), ("lift", 9, 20), ("place", 20, 45)]
    # just below the 95% height at 20: the split moves to the peak
    ep = segment_one(state=state, height=_lift_then_release_heights(threshold - TINY, 0.3), cfg=EXACT)
    assert spans(ep) == [("grasp", 0, 9), ("lift", 9, 21), ("place", 21, 45)]


@pytest.mark.parametrize(("peak", "lifted"), [(0.5, True), (0.5 - TINY, False)])
def test_released_cycle_has_a_lift_only_from_min_lift_up(peak, lifted):
    threshold = 0.25 + 0.95 * (peak - 0.25)
    h = _lift_then_release_heights(threshold, 0.3, peak)
    ep = segment_one(state=cycle_state(5, 30, 10), height=h, cfg=EXACT)
    want = (
        [("grasp", 0, 9), ("lift", 9, 20), ("place", 20, 45)]
        if lifted
        else [("grasp", 0, 9), ("place", 9, 45)]
    )
    assert spans(ep) == want


@pytest.mark.parametrize(("gap", "place_end"), [(10, 29), (4, 29), (3, 28)])
def test_non_final_place_ends_release_settle_after_the_release_or_at_the_next_grasp(gap, place_end):
    # release at 25; the next grasp `gap` frames later; release_settle_s 0.2 s = 4 frames at 20 fps
    ep = segment_one(state=cycle_state(5, 20, gap, 15), height=np.zeros(40 + gap))
    assert ep.release_frames == [25] and ep.grasp_frames == [5, 25 + gap]
    assert spans(ep)[:3] == [("grasp", 0, 15), ("place", 15, place_end), ("grasp", place_end, 25 + gap + 10)]


def _turn(old=(1.0, 0.0, 0.0), new=(0.0, 0.0, -1.0), old_code=SIDE, new_code=TOP_DOWN):
    """A 60-frame episode: grasp at 5, lift to 10, a turn from ``old`` to ``new`` over frames 20-27 (codes
    switch at 23), release at 50. Returns ``(state, approach, anchor_idx, height)``, all to edit."""
    approach = np.empty((60, 3))
    approach[:20] = old
    mid = np.add(old, new)
    approach[20:28] = mid / np.linalg.norm(mid)
    approach[28:] = new
    anchor_idx = np.where(np.arange(60) < 23, old_code, new_code)
    h = np.zeros(60)
    h[7:50] = 0.25
    h[10:50] = 0.5
    return cycle_state(5, 45, 10), approach, anchor_idx, h


@pytest.mark.parametrize(
    ("old", "new", "old_code", "new_code", "direction"),
    [
        ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0), SIDE, TOP_DOWN, "horizontal"),
        ((0.0, 0.0, -1.0), (1.0, 0.0, 0.0), TOP_DOWN, SIDE, "vertical"),
    ],
)
def test_reorientation_spans_last_settled_old_to_first_settled_new(old, new, old_code, new_code, direction):
    state, approach, anchor_idx, h = _turn(old, new, old_code, new_code)
    ep = segment_one(state=state, approach=approach, anchor_idx=anchor_idx, height=h, cfg=EXACT)
    assert spans(ep) == [("grasp", 0, 7), ("lift", 7, 19), ("reorient", 19, 29), ("place", 29, 60)]
    assert ep.reorientations == [{"start": 19, "end": 29, "direction": direction}]


@pytest.mark.parametrize(("min_deg", "turns"), [(90.0, True), (np.nextafter(90.0, 91.0), False)])
def test_reorientation_needs_an_elevation_change_of_at_least_reorient_min_deg(min_deg, turns):
    # side (elevation 0) -> top-down (90): a change of exactly 90 degrees
    state, approach, anchor_idx, h = _turn()
    cfg = EventConfig(lift_start_m=0.125, min_lift_m=0.25, reorient_min_deg=float(min_deg))
    ep = segment_one(state=state, approach=approach, anchor_idx=anchor_idx, height=h, cfg=cfg)
    assert [s.label for s in ep.segments] == (
        ["grasp", "lift", "reorient", "place"] if turns else ["grasp", "lift", "place"]
    )


@pytest.mark.parametrize(("elevation", "turns"), [(29.9, False), (30.1, True)])
def test_default_reorientation_threshold_is_30_degrees(elevation, turns):
    e = np.radians(elevation)
    state, approach, anchor_idx, h = _turn(new=(np.cos(e), 0.0, -np.sin(e)), new_code=DIAGONAL)
    ep = segment_one(state=state, approach=approach, anchor_idx=anchor_idx, height=h)
    assert ("reorient" in [s.label for s in ep.segments]) == turns


@pytest.mark.parametrize(("nudge", "start"), [(0.0, 19), (1.0, 20)])
def test_turn_starts_at_the_last_frame_strictly_within_the_settle_angle(nudge, start):
    c = math.cos(math.radians(EventConfig().reorient_settle_deg))
    c = np.nextafter(c, 2.0) if nudge else c  # exactly at 3 degrees from the old direction is not settled
    state, approach, anchor_idx, h = _turn()
    approach[20] = (c, 0.0, -math.sqrt(1 - c * c))
    ep = segment_one(state=state, approach=approach, anchor_idx=anchor_idx, height=h, cfg=EXACT)
    assert ep.reorientations == [{"start": start, "end": 29, "direction": "horizontal"}]


@pytest.mark.parametrize(("nudge", "end"), [(0.0, 29), (1.0, 28)])
def test_turn_ends_after_the_first_frame_strictly_within_the_settle_angle(nudge, end):
    c = math.cos(math.radians(EventConfig().reorient_settle_deg))
    c = np.nextafter(c, 2.0) if nudge else c
    state, approach, anchor_idx, h = _turn()
    approach[27] = (math.sqrt(1 - c * c), 0.0, -c)
    ep = segment_one(state=state, approach=approach, anchor_idx=anchor_idx, height=h, cfg=EXACT)
    assert ep.reorientations == [{"start": 19, "end": end, "direction": "horizontal"}]


@pytest.mark.parametrize(("run", "turns"), [(4, False), (5, True), (6, True)])
def test_mode_runs_shorter_than_mode_min_s_are_merged_away(run, turns):
    # the held window ends with `run` top-down frames; mode_min_s 0.25 s = 5 frames at 20 fps
    n = 25 + run + 10
    state = cycle_state(5, 20 + run, 10)
    approach = np.tile([1.0, 0.0, 0.0], (n, 1))
    approach[25 : 25 + run] = (0.0, 0.0, -1.0)
    anchor_idx = nearest_anchor(approach)
    h = np.zeros(n)
    h[7:] = 0.25
    h[10:] = 0.5  # lifted by min_lift_m before the turn
    ep = segment_one(state=state, approach=approach, anchor_idx=anchor_idx, height=h, cfg=EXACT)
    assert [r["start"] for r in ep.reorientations] == ([24] if turns else [])


@pytest.mark.parametrize(("diagonal_frames", "turns"), [(7, 1), (8, 2)])
def test_turns_in_one_direction_at_most_mode_min_s_apart_are_one_reorientation(diagonal_frames, turns):
    # side -> diagonal -> top-down: the second turn starts diagonal_frames - 2 frames after the first ends
    d = diagonal_frames
    n = 45 + d
    approach = np.tile([1.0, 0.0, 0.0], (n, 1))
    approach[20 : 20 + d] = np.array([1.0, 0.0, -1.0]) / math.sqrt(2.0)
    approach[20 + d :] = (0.0, 0.0, -1.0)
    h = np.zeros(n)
    h[7:] = 0.25
    h[10:] = 0.5  # lifted by min_lift_m before the turn
    ep = segment_one(state=cycle_state(5, 35 + d, 5), approach=approach, height=h, cfg=EXACT)
    assert len(ep.reorientations) == turns
    assert ep.reorientations[0]["start"] == 19 and ep.reorientations[-1]["end"] == 21 + d


@pytest.mark.parametrize(
    ("elevation", "approach"),
    [(22.4, "side"), (22.6, "diagonal"), (67.4, "diagonal"), (67.6, "top-down")],
)
def test_grasp_instruction_takes_the_nearest_anchor_of_the_grasp_frame(elevation, approach):
    e = np.radians(elevation)
    vectors = np.tile([np.cos(e), 0.0, -np.sin(e)], (30, 1))
    ep = segment_one(state=cycle_state(5, 25), approach=vectors, height=np.zeros(30))
    assert ep.grasps[0].approach == approach
    assert ep.segments[0].instruction == templates.grasp_instruction("pink cup", approach)


def test_the_sidecar_record_has_exactly_these_fields():
    """``to_dict`` is what ``labels.jsonl`` holds: every key and value pinned, optional fields only when set."""
    from relabel.events import EpisodeLabels, GraspInfo, Segment

    grasp = Segment("grasp", 0, 10, "grasp the pink cup from the side", approach="side")
    turn = Segment("reorient", 12, 20, "reorient the pink cup to be horizontal", direction="horizontal")
    lift = Segment("lift", 10, 12, "lift the pink cup")
    assert grasp.to_dict() == {
        "label": "grasp",
        "start": 0,
        "end": 10,
        "instruction": "grasp the pink cup from the side",
        "approach": "side",
    }
    assert turn.to_dict() == {
        "label": "reorient",
        "start": 12,
        "end": 20,
        "instruction": "reorient the pink cup to be horizontal",
        "direction": "horizontal",
    }
    assert lift.to_dict() == {"label": "lift", "start": 10, "end": 12, "instruction": "lift the pink cup"}
    ep = EpisodeLabels(
        episode_index=3,
        length=25,
        task="pick pink cup",
        object="pink cup",
        segments=[grasp, lift, turn],
        grasps=[GraspInfo(9, [1.0, 0.0, 0.0], "+x", "side")],
        release_frames=[22],
        reorientations=[{"start": 12, "end": 20, "direction": "horizontal"}],
        skipped=None,
        warnings=["w"],
    )
    assert ep.to_dict() == {
        "episode_index": 3,
        "length": 25,
        "task": "pick pink cup",
        "object": "pink cup",
        "segments": [grasp.to_dict(), lift.to_dict(), turn.to_dict()],
        "grasp_frames": [9],
        "release_frames": [22],
        "grasps": [{"frame": 9, "vector": [1.0, 0.0, 0.0], "anchor": "+x", "approach": "side"}],
        "reorientations": [{"start": 12, "end": 20, "direction": "horizontal"}],
        "skipped": None,
        "warnings": ["w"],
    }
    frames = ep.frame_instructions()
    assert frames[:10] == [grasp.instruction] * 10 and frames[10:12] == [lift.instruction] * 2
    assert frames[12:20] == [turn.instruction] * 8 and frames[20:] == ["pick pink cup"] * 5


def test_gripper_state_starts_open_on_an_undecided_first_frame_and_holds_through_nan():
    starts, stops = np.array([0, 5]), np.array([5, 10])
    # episode 1 begins between the thresholds (undecided: open), episode 2 begins closed
    c = np.array([0.5, 0.9, np.nan, 0.5, 0.1, 0.9, 0.5, np.nan, 0.1, 0.1])
    state = gripper_state(c, starts, stops, close_threshold=0.8, open_threshold=0.2, min_run=1)
    assert state.dtype == np.int8
    np.testing.assert_array_equal(state, [0, 1, 1, 1, 0, 1, 1, 1, 0, 0])
    # at the thresholds exactly: closed at close_threshold, open at open_threshold
    at = gripper_state(np.array([0.8, 0.2, 0.8]), np.array([0]), np.array([3]), 0.8, 0.2, 1)
    np.testing.assert_array_equal(at, [1, 0, 1])
    # min_run 1 flips nothing; min_run 2 flips the lone closed frame inside the episode, not at its ends
    c2 = np.array([0.1, 0.9, 0.1, 0.1, 0.9])
    one = np.array([0])
    np.testing.assert_array_equal(gripper_state(c2, one, np.array([5]), 0.8, 0.2, 1), [0, 1, 0, 0, 1])
    np.testing.assert_array_equal(gripper_state(c2, one, np.array([5]), 0.8, 0.2, 2), [0, 0, 0, 0, 1])
    assert gripper_state(np.zeros(0), np.zeros(0, int), np.zeros(0, int), 0.8, 0.2, 3).size == 0


def test_mode_runs_merge_short_runs_and_equal_neighbours_at_the_boundary():
    from relabel.events import _merge_mode_runs

    def merge(runs, min_len=3):
        return _merge_mode_runs([list(r) for r in runs], min_len)

    # a run of exactly min_len frames stands; one frame shorter joins its predecessor
    assert merge([(0, 0, 5), (1, 5, 8), (0, 8, 12)]) == [[0, 0, 5], [1, 5, 8], [0, 8, 12]]
    assert merge([(0, 0, 5), (1, 5, 7), (0, 7, 12)]) == [[0, 0, 12]]
    # equal neighbours join whatever their length
    assert merge([(2, 0, 4), (2, 4, 10)]) == [[2, 0, 10]]
    # a short first run joins its successor (which keeps its own code), at min_len it stands
    assert merge([(1, 0, 2), (0, 2, 9)]) == [[0, 0, 9]]
    assert merge([(1, 0, 3), (0, 3, 9)]) == [[1, 0, 3], [0, 3, 9]]
    # ... and that can make the new first run equal to the next: they join too
    assert merge([(1, 0, 2), (0, 2, 6), (1, 6, 7), (0, 7, 12)]) == [[0, 0, 12]]
    assert merge([(1, 0, 2), (0, 2, 6), (0, 6, 12)]) == [[0, 0, 12]]
    assert merge([(4, 0, 1)]) == [[4, 0, 1]] and merge([]) == []


def test_a_move_over_episode_splits_its_held_tail_at_the_lift_peak():
    """ "move X over Y": the rise is the lift, the carry after its 95% peak "move the pink cup over the blue bowl";
    without a rise, or a peak at the very end, the tail stays one lift."""
    h = np.zeros(40)
    h[9] = 0.2  # the grasp segment ends at the first frame 0.125 above the grasp height
    h[10:15] = np.linspace(0.3, 0.5, 5)  # the lift: 0.3 up, its 95% at frame 14
    h[15:] = 0.45  # the carry, a little lower than the peak
    task = "move pink cup over blue bowl"
    ep = segment_one(state=cycle_state(5, 35), height=h, task=task, over="blue bowl", cfg=EXACT)
    assert spans(ep) == [("grasp", 0, 9), ("lift", 9, 14), ("move", 14, 40)]
    assert ep.segments[-1].instruction == "move the pink cup over the blue bowl"
    plain = segment_one(state=cycle_state(5, 35), height=h, cfg=EXACT)  # a pick: held and lifted to the end
    assert [s.label for s in plain.segments] == ["grasp", "lift"]
    rising = 0.5 * (np.arange(40) / 39) ** 20  # at 95% of its rise only in the last frame: no carry to label
    ep = segment_one(state=cycle_state(5, 35), height=rising, task=task, over="blue bowl", cfg=EXACT)
    assert [s.label for s in ep.segments] == ["grasp", "lift"]
