"""Approach anchors, default names and label maps."""

from __future__ import annotations

import collections
import json
import re

import numpy as np
import pytest

from relabel.anchors import ANCHORS, ANCHORS_INT, DEFAULT_ANCHOR_NAMES, LabelMap, nearest_anchor
from relabel.errors import LabelMapError


def test_26_unit_anchors_with_components_in_minus1_0_1():
    assert ANCHORS.shape == (26, 3)
    assert set(np.unique(ANCHORS_INT)) == {-1, 0, 1}
    assert not (ANCHORS_INT == 0).all(axis=1).any()
    np.testing.assert_allclose(np.linalg.norm(ANCHORS, axis=1), 1.0)
    assert len({tuple(a) for a in ANCHORS_INT}) == 26


def test_nearest_by_cosine_and_default_names():
    lm = LabelMap()
    v = np.array([[0.05, 0.0, -1.0], [1.0, 0.1, 0.05], [0.7, 0.0, -0.7], [0.0, 0.0, 1.0]])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    assert list(lm.label(v)) == ["top-down", "side", "diagonal", "from-below"]
    assert ANCHORS_INT[nearest_anchor(v[:1])[0]].tolist() == [0, 0, -1]
    assert sum(n == "side" for n in DEFAULT_ANCHOR_NAMES.values()) == 8


def test_label_map_file_overrides_and_clusters(tmp_path):
    p = tmp_path / "map.json"
    p.write_text(json.dumps({"anchors": {"1, 0, -1": "side"}}))
    assert LabelMap.load(p).label(np.array([[0.7, 0.0, -0.7]]))[0] == "side"
    q = tmp_path / "clusters.json"
    q.write_text(
        json.dumps(
            {
                "clusters": [
                    {"centroid": [0, 0, -1], "name": "top-down"},
                    {"centroid": [1, 0, 0], "name": "side"},
                ]
            }
        )
    )
    lm = LabelMap.load(q)
    assert lm.label(np.array([[0.0, 0.0, -1.0]]))[0] == "top-down"
    assert lm.label(np.array([[0.9, 0.3, 0.0]]))[0] == "side"
    assert lm.label(np.array([[0.7, 0.0, -0.7]]))[0] in ("side", "top-down")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"anchors": {"2,0,0": "x"}}))
    with pytest.raises(LabelMapError, match="unknown anchor"):
        LabelMap.load(bad)
    with pytest.raises(LabelMapError, match="does not exist"):
        LabelMap.load(tmp_path / "missing.json")


def _direction(elevation_deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    e, a = np.radians(elevation_deg), np.radians(azimuth_deg)
    return np.array([[np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), -np.sin(e)]])


@pytest.mark.parametrize(
    ("elevation", "azimuth", "name"),
    [
        # along an axis: side | diagonal at 22.5 degrees below the horizon, diagonal | top-down at 67.5
        (22.4, 0.0, "side"),
        (22.6, 0.0, "diagonal"),
        (67.4, 0.0, "diagonal"),
        (67.6, 0.0, "top-down"),
        (22.4, 90.0, "side"),
        (22.6, -90.0, "diagonal"),
        # between axes, the corner anchors (1, 1, 0) and (1, 1, -1): boundaries at 17.63 and 62.63 degrees
        (17.5, 45.0, "side"),
        (17.8, 45.0, "diagonal"),
        (62.5, 45.0, "diagonal"),
        (62.8, 45.0, "top-down"),
        # above the horizon: side | from-below at 22.5 degrees up
        (-22.4, 0.0, "side"),
        (-22.6, 0.0, "from-below"),
    ],
)
def test_approach_names_change_at_the_bisectors_between_anchors(elevation, azimuth, name):
    assert LabelMap().label(_direction(elevation, azimuth))[0] == name


def test_default_names_per_anchor_row():
    names = {tuple(v): DEFAULT_ANCHOR_NAMES[",".join(map(str, v))] for v in ANCHORS_INT.tolist()}
    assert names[(0, 0, -1)] == "top-down"
    assert {n for v, n in names.items() if v[2] == 0} == {"side"}
    assert {n for v, n in names.items() if v[2] == -1 and v != (0, 0, -1)} == {"diagonal"}
    assert {n for v, n in names.items() if v[2] == 1} == {"from-below"}
    assert sorted(collections.Counter(names.values()).items()) == [
        ("diagonal", 8),
        ("from-below", 9),
        ("side", 8),
        ("top-down", 1),
    ]


def test_nearest_anchor_in_blocks_equals_one_matrix():
    from relabel.anchors import _ANCHOR_CHUNK

    rng = np.random.default_rng(0)
    for n in (_ANCHOR_CHUNK, _ANCHOR_CHUNK + 1, 2 * _ANCHOR_CHUNK + 5):
        v = rng.standard_normal((n, 3)).astype(np.float32)
        got = nearest_anchor(v)
        assert got.dtype == np.int64 and got.shape == (n,)
        np.testing.assert_array_equal(got, np.argmax(v.astype(np.float64) @ ANCHORS.T, axis=1))
    assert nearest_anchor(np.zeros((0, 3))).shape == (0,)


def test_label_map_keys_codes_and_round_trip(tmp_path):
    from relabel.anchors import anchor_key

    assert anchor_key((1, 0, -1)) == "1,0,-1" and anchor_key(np.array([-1.0, 1.0, 0.0])) == "-1,1,0"
    lm = LabelMap({" 1, 0, 0 ": "sideways", "0,0,-1": "side"})  # spaces ignored; a rename may merge names
    assert lm.mapping["1,0,0"] == "sideways" and lm.mapping["0,0,-1"] == "side"
    assert lm.to_dict() == {"version": 1, "anchors": lm.mapping}
    codes = dict(zip(lm.names.tolist(), lm.codes.tolist(), strict=True))
    assert len(set(codes.values())) == len(set(lm.names.tolist())) == 4  # top-down renamed away: 4 names
    for name, code in zip(lm.names.tolist(), lm.codes.tolist(), strict=True):
        assert codes[name] == code
    p = tmp_path / "map.json"
    p.write_text(json.dumps(lm.to_dict()))
    assert LabelMap.load(p).mapping == lm.mapping


def test_label_map_from_clusters_overrides_and_file_errors(tmp_path):
    lm = LabelMap.from_clusters(
        [{"centroid": [0, 0, -2], "name": "top-down"}, {"centroid": [1, 0, 0], "name": ""}],
        overrides={"1,0,0": "poke"},
    )
    # the unnamed cluster is ignored: every anchor goes to the one named centroid, but the override
    assert set(lm.names.tolist()) == {"top-down", "poke"} and lm.mapping["1,0,0"] == "poke"
    with pytest.raises(LabelMapError, match="none is named; fill in their 'name' fields"):
        LabelMap.from_clusters([{"centroid": [0, 0, -1], "name": ""}])
    y = tmp_path / "map.yaml"
    y.write_text("anchors:\n  '1,0,0': push\n")
    assert LabelMap.load(y).mapping["1,0,0"] == "push"
    with_overrides = tmp_path / "c.json"
    with_overrides.write_text(
        json.dumps({"clusters": [{"centroid": [0, 0, -1], "name": "down"}], "overrides": {"0,1,0": "y"}})
    )
    assert LabelMap.load(with_overrides).mapping["0,1,0"] == "y"
    for text, message in (
        ("[1, 2]", "must be a mapping with 'anchors' and/or 'clusters'"),
        ('{"anchors": [1]}', "'anchors' must map 'x,y,z' to a name"),
        ("{not json", "cannot read label map"),
    ):
        bad = tmp_path / "bad.json"
        bad.write_text(text)
        with pytest.raises(LabelMapError, match=re.escape(message)):
            LabelMap.load(bad)
    assert LabelMap.load(y).label(np.array([[1.0, 0, 0]]))[0] == "push"


def test_cluster_centroids_are_compared_by_direction_not_length(tmp_path):
    # a long centroid near +x and a short one at -z: every anchor goes to the nearer direction
    lm = LabelMap.from_clusters(
        [{"centroid": [10.0, 0.0, -1.0], "name": "side"}, {"centroid": [0.0, 0.0, -0.1], "name": "top-down"}]
    )
    assert lm.mapping["0,0,-1"] == "top-down" and lm.mapping["1,0,0"] == "side"
    assert lm.mapping["1,0,-1"] == "side"  # cos 0.77 to (10, 0, -1) against 0.71 to (0, 0, -1)
    yml = tmp_path / "map.yml"
    yml.write_text("anchors:\n  '0,1,0': slide\n")
    assert LabelMap.load(yml).mapping["0,1,0"] == "slide"
