"""Event detection on synthetic trajectories with known events (numpy only, no dataset)."""

from __future__ import annotations

import numpy as np
import pytest
from segmentation_oracle import reference_segment_episode

from relabel.anchors import LabelMap, nearest_anchor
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
        state=state,
        **kwargs,
    )
    ref = reference_segment_episode(
        episode_index=episode_index, task=task, obj="pink cup", near=near, state=state, **kwargs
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
