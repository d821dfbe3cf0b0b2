"""Naming the side of a side grasp: the template, the rule that reads it from an approach vector, and the
relabel option that writes it."""

from __future__ import annotations

import math

import pytest

from relabel import templates
from relabel.events import EpisodeLabels, GraspInfo, Segment, name_grasp_sides
from steer_common.rotations import approach_side


def test_grasp_instruction_names_a_side_only_for_side_grasps():
    assert templates.grasp_instruction("pink cup", "side", "left") == "grasp the pink cup from the left side"
    assert templates.grasp_instruction("red can", "side", "right") == "grasp the red can from the right side"
    assert templates.grasp_instruction("pink cup", "side") == "grasp the pink cup from the side"
    with pytest.raises(templates.TemplateError, match="only for the 'side' approach"):
        templates.grasp_instruction("pink cup", "top-down", "left")
    with pytest.raises(templates.TemplateError, match="valid: left, right"):
        templates.grasp_instruction("pink cup", "side", "back")
    assert templates.primitive_instruction("grasp", "pink cup", "side", "left").endswith("from the left side")


def test_approach_side_reads_the_direction_of_travel():
    tilt = math.radians(10)
    # a hand travelling towards -y (the robot's right) started on the object's left
    assert approach_side((0.0, -math.cos(tilt), -math.sin(tilt))) == "left"
    assert approach_side((0.1, 0.9, -0.2)) == "right"
    assert approach_side((0.0, 0.0, -1.0)) is None  # top-down: no side
    assert approach_side((1.0, 0.2, 0.0)) is None  # straight ahead
    # the robot's left given as another axis (and not unit length)
    assert approach_side((-1.0, 0.0, 0.0), left_axis=(2.0, 0.0, 0.0)) == "left"


def test_without_side_gives_the_plain_form():
    assert (
        templates.without_side("grasp the pink cup from the left side") == "grasp the pink cup from the side"
    )
    assert (
        templates.without_side("grasp the pink cup from the right side") == "grasp the pink cup from the side"
    )
    for same in ("grasp the pink cup from the side", "lift the pink cup", "grasp the red can from the top"):
        assert templates.without_side(same) == same


def test_named_side_reads_the_side_an_instruction_names():
    assert templates.named_side("grasp the pink cup from the left side") == "left"
    assert templates.named_side("grasp the red can from the right side") == "right"
    for plain in ("grasp the pink cup from the side", "lift the pink cup", "place the left side cup"):
        assert templates.named_side(plain) is None


def _labels() -> EpisodeLabels:
    segs = [
        Segment("grasp", 0, 10, "grasp the pink cup from the side", approach="side"),
        Segment("lift", 10, 20, "lift the pink cup"),
        Segment("place", 20, 30, "place the pink cup"),
        Segment("grasp", 30, 40, "grasp the pink cup from the top", approach="top-down"),
        Segment("grasp", 40, 50, "grasp the pink cup from the side", approach="side"),
    ]
    grasps = [
        GraspInfo(frame=9, vector=[0.0, 0.98, -0.17], anchor="0,1,0", approach="side"),
        GraspInfo(frame=39, vector=[0.0, 0.0, -1.0], anchor="0,0,-1", approach="top-down"),
        GraspInfo(frame=49, vector=[0.99, 0.1, 0.0], anchor="1,0,0", approach="side"),
    ]
    return EpisodeLabels(0, 50, "pick pink cup", object="pink cup", segments=segs, grasps=grasps)


def test_name_grasp_sides_rewrites_only_side_grasps_with_a_clear_side():
    labels = _labels()
    assert name_grasp_sides(labels) == 1
    texts = [s.instruction for s in labels.segments]
    assert texts == [
        "grasp the pink cup from the right side",
        "lift the pink cup",
        "place the pink cup",
        "grasp the pink cup from the top",
        "grasp the pink cup from the side",  # its approach points ahead: no side to name
    ]
    assert [s.approach for s in labels.segments if s.label == "grasp"] == ["side", "top-down", "side"]
    flipped = _labels()
    name_grasp_sides(flipped, left_axis=(0.0, -1.0, 0.0))  # a robot whose left is world -y
    assert flipped.segments[0].instruction == "grasp the pink cup from the left side"


def _write_sided_dataset(root):
    """A real LeRobot dataset of side picks from the robot's left and right, and a top-down pick."""
    from relabel.synthetic import Cycle, write_dataset

    # the synthetic approach is +x turned by ``yaw``: +90 degrees travels to +y (from the right)
    picks = (("side", math.pi / 2), ("side", -math.pi / 2), ("top-down", 0.0), ("side", 0.1))
    write_dataset(root, [[Cycle("pick", a)] for a, _ in picks], yaws=[y for _, y in picks], seed=5)


def test_relabel_with_name_sides_changes_only_the_side_grasps(tmp_path):
    import json

    from relabel import RelabelConfig, label_dataset, relabel

    src = tmp_path / "sides"
    _write_sided_dataset(src)
    _, _, plain = label_dataset(src, RelabelConfig(profile="steer-sim"))
    _, _, named = label_dataset(src, RelabelConfig(profile="steer-sim", name_sides=True))
    grasp_texts = []
    for p, n in zip(plain, named, strict=True):
        for sp, sn in zip(p.segments, n.segments, strict=True):
            assert (sp.label, sp.start, sp.end, sp.approach) == (sn.label, sn.start, sn.end, sn.approach)
            if sp.label == "grasp":
                grasp_texts.append(sn.instruction)
            else:
                assert sn.instruction == sp.instruction
    assert grasp_texts == [
        "grasp the pink cup from the right side",
        "grasp the pink cup from the left side",
        "grasp the pink cup from the top",
        "grasp the pink cup from the side",  # pointing ahead: no side to name
    ]
    # the written dataset carries them as frame tasks and in the segments file
    out = tmp_path / "sides_steer"
    res = relabel(src, out, RelabelConfig(profile="steer-sim", name_sides=True, report=False))
    assert len(res.labeled) == 4
    rows = [json.loads(line) for line in (out / "steer" / "segments.jsonl").read_text().splitlines()]
    texts = {s["instruction"] for r in rows for s in r["segments"]}
    assert {"grasp the pink cup from the left side", "grasp the pink cup from the right side"} <= texts
