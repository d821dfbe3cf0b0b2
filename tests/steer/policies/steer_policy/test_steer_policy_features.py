"""Object-centric token features (:mod:`steer.policies.steer_policy.features`)."""

from __future__ import annotations

import numpy as np
import pytest


def test_token_features_are_the_separate_features_exactly():
    from steer.policies.steer_policy.features import object_features, robot_features, token_features

    rng = np.random.default_rng(1)
    state = np.concatenate(
        [rng.normal(size=(4, 3)), rng.normal(size=(4, 4)), rng.normal(size=(4, 2))], axis=1
    )
    objs = np.concatenate([rng.normal(size=(4, 3, 3)), rng.normal(size=(4, 3, 4))], axis=2)
    robot, objects = token_features(state, objs, 0.0)
    np.testing.assert_array_equal(robot, robot_features(state))
    np.testing.assert_array_equal(objects, object_features(state, objs, 0.0))


def test_midline_side_feature_says_which_side_and_must_fit_the_config():
    from steer.policies.steer_policy import SteerPolicyConfig
    from steer.policies.steer_policy.errors import CheckpointError
    from steer.policies.steer_policy.features import object_feature_dim, object_features

    state = np.array([[0.0, 0.0, 1.0, 0, 0, 0, 1, 0.02, -0.02]] * 2)
    objs = np.zeros((2, 2, 7))
    objs[..., 6] = 1.0
    objs[:, 0, 1], objs[:, 1, 1] = 0.2, -0.2  # left and right of the midline
    objs[1, :, 1] -= 0.4  # everything moved right: the left object now stands on the right too
    feats = object_features(state, objs, midline_y=0.0)
    assert feats.shape == (2, 2, object_feature_dim(0.0)) == (2, 2, 18)
    assert feats[0, 0, -1] > 0.99 and feats[0, 1, -1] < -0.99 and feats[1, 0, -1] < -0.99
    np.testing.assert_allclose(feats[..., :17], object_features(state, objs))  # the other features unchanged
    with pytest.raises(CheckpointError, match="midline"):
        SteerPolicyConfig(midline_y=0.0, object_feature_dim=17)  # 17 object features do not fit a midline
    assert SteerPolicyConfig(midline_y=0.0).object_feature_dim == 18  # filled in to fit
    assert SteerPolicyConfig().object_feature_dim == 17
