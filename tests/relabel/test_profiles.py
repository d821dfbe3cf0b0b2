"""Profiles: each built-in's orientation conversion against known rotations, custom files, fit checks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from relabel.errors import ProfileError
from relabel.profiles import BUILTIN_PROFILES, check_profile_fits, load_profile, profile_from_dict
from relabel.signals import approach_vectors, gripper_closedness, orientation_matrices

# A known rotation: 90 degrees about world y. It takes +z to +x... and x to -z.
RY90 = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
S = np.sqrt(0.5)


def encode(fmt: str) -> list[float]:
    return {
        "quat_xyzw": [0.0, S, 0.0, S],
        "quat_wxyz": [S, 0.0, S, 0.0],
        "axis_angle": [0.0, np.pi / 2, 0.0],
        "euler": [0.0, np.pi / 2, 0.0],
        "matrix": RY90.ravel().tolist(),
        "rot6d": RY90[:, 0].tolist() + RY90[:, 1].tolist(),
    }[fmt]


@pytest.mark.parametrize("name", sorted(BUILTIN_PROFILES))
def test_builtin_orientation_conversion_matches_known_rotation(name):
    prof = BUILTIN_PROFILES[name]
    spec = prof.orientation
    row = np.zeros((1, spec.stop + 2))
    row[0, spec.start : spec.stop] = encode(spec.format)
    m = orientation_matrices(row, spec)[0]
    np.testing.assert_allclose(m, RY90, atol=1e-9)
    axis = np.asarray(prof.approach_axis)
    np.testing.assert_allclose(approach_vectors(m[None], prof.approach_axis)[0], RY90 @ axis, atol=1e-9)


@pytest.mark.parametrize("fmt", ["quat_xyzw", "quat_wxyz", "axis_angle", "euler", "matrix", "rot6d"])
def test_every_format_converts(fmt):
    prof = profile_from_dict(
        {
            "gripper": {"feature": "a", "indices": [0], "open_value": 0, "closed_value": 1},
            "orientation": {"feature": "s", "start": 1, "format": fmt},
        }
    )
    row = np.zeros((1, 1 + len(encode(fmt))))
    row[0, 1:] = encode(fmt)
    np.testing.assert_allclose(orientation_matrices(row, prof.orientation)[0], RY90, atol=1e-9)


def test_gripper_ranges_normalize():
    act = np.zeros((2, 7))
    act[:, 6] = [-1.0, 1.0]
    assert gripper_closedness(act, BUILTIN_PROFILES["steer-sim"].gripper).tolist() == [0, 1]
    fingers = np.zeros((2, 9))
    fingers[0, 7:9] = [0.04, -0.04]
    np.testing.assert_allclose(
        gripper_closedness(fingers, BUILTIN_PROFILES["robosuite-panda"].gripper), [0, 1]
    )
    bridge = np.zeros((2, 7))
    bridge[:, 6] = [1.0, 0.0]
    assert gripper_closedness(bridge, BUILTIN_PROFILES["bridge"].gripper).tolist() == [0, 1]


def test_custom_yaml_and_json_profiles(tmp_path):
    y = tmp_path / "p.yaml"
    y.write_text(
        "base: robosuite-panda\nname: mine\ngripper: {feature: action, indices: [6], open_value: -1, closed_value: 1, reduce: first}\n"
    )
    p = load_profile(y)
    assert p.name == "mine" and p.gripper.feature == "action" and p.orientation.format == "quat_xyzw"
    j = tmp_path / "p.json"
    j.write_text(json.dumps(p.to_dict()))
    assert load_profile(j) == p


def test_bad_profiles_name_the_problem(tmp_path):
    with pytest.raises(ProfileError, match="unknown profile 'nope'"):
        load_profile("nope")
    with pytest.raises(ProfileError, match="orientation.format"):
        profile_from_dict(
            {
                "gripper": {"feature": "a", "indices": [0], "open_value": 0, "closed_value": 1},
                "orientation": {"feature": "s", "start": 0, "format": "quat_zyxw"},
            }
        )
    with pytest.raises(ProfileError, match="unknown profile field"):
        profile_from_dict({"base": "bridge", "colour": 1})
    with pytest.raises(ProfileError, match="'orientation'"):
        profile_from_dict({"gripper": {"feature": "a", "indices": [0], "open_value": 0, "closed_value": 1}})


def test_fit_check_lists_missing_features_and_widths():
    feats = {
        "observation.state": {"dtype": "float32", "shape": [6]},
        "action": {"dtype": "float32", "shape": [7]},
    }
    problems = check_profile_fits(BUILTIN_PROFILES["steer-sim"], feats)
    assert any("width 6" in p for p in problems)
    problems = check_profile_fits(BUILTIN_PROFILES["droid"], feats)
    assert any("observation.state.cartesian_position" in p for p in problems)
