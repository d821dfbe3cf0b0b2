"""Approach anchors, default names and label maps."""

from __future__ import annotations

import json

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
