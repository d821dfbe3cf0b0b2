"""The tabletop scene builds, steps, places objects by seed and reports named state."""

from __future__ import annotations

import numpy as np
import pytest

from sim_scenes import SceneError
from sim_scenes.tabletop import TABLE_TOP_Z, TabletopConfig, TabletopEnv, scene_config


@pytest.fixture(scope="module")
def env():
    e = TabletopEnv()
    yield e
    e.close()


def test_reset_places_every_named_object_on_the_table(env):
    obs = env.reset(seed=3)
    assert set(obs["objects"]) == {"pink cup", "blue bowl", "red can", "green block"}
    for name, pose in obs["objects"].items():
        assert pose.shape == (7,)
        assert abs(np.linalg.norm(pose[3:]) - 1) < 1e-6
        # Resting on the table at its half height, upright.
        assert pose[2] == pytest.approx(TABLE_TOP_Z + env.geometry[name].height / 2, abs=0.01), name
    # The balls start inside the cup.
    assert obs["balls"].shape == (3, 3)
    from sim_scenes.checkers import balls_in

    assert balls_in(env, "pink cup") == 3


def test_same_seed_same_layout_and_different_seed_differs(env):
    a = env.reset(seed=11)["objects"]["red can"].copy()
    b = env.reset(seed=11)["objects"]["red can"].copy()
    c = env.reset(seed=12)["objects"]["red can"].copy()
    np.testing.assert_allclose(a, b, atol=1e-9)
    assert np.linalg.norm(a[:2] - c[:2]) > 1e-3


def test_step_moves_the_end_effector_as_commanded(env):
    obs = env.reset(seed=0)
    z0 = obs["eef_pos"][2]
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(np.array([0, 0, 0.5, 0, 0, 0, -1.0]))
    assert obs["eef_pos"][2] > z0 + 0.05
    assert not terminated and not truncated


def test_bad_action_shape_and_unknown_object_are_clear_errors(env):
    env.reset(seed=0)
    with pytest.raises(SceneError, match="shape"):
        env.step(np.zeros(6))
    with pytest.raises(SceneError, match="scene objects: pink cup"):
        env.object_pose("purple teapot")
    with pytest.raises(SceneError, match="valid scenes"):
        scene_config("kitchen")


def test_lying_option_lays_the_object_down(env):
    from sim_scenes.checkers import is_lying

    env.reset(seed=5, options={"lying": ["red can"]})
    assert is_lying(env, "red can")


@pytest.mark.parametrize("seed", [5, 6, 7])
def test_lying_top_points_away_from_or_towards_the_midline(env, seed):
    from sim_scenes.scripted import object_axis

    tops = {}
    for lying_top in ("outward", "inward"):
        obs = env.reset(seed=seed, options={"lying": ["pink cup"], "lying_top": lying_top})
        y = obs["objects"]["pink cup"][1]
        # The top's sideways component, signed so that positive is away from the midline (y = 0).
        tops[lying_top] = object_axis(env, "pink cup")[1] * np.sign(y)
    assert tops["outward"] > 0.5 and tops["inward"] < -0.5
    with pytest.raises(SceneError, match="valid: outward, inward"):
        env.reset(seed=seed, options={"lying": ["pink cup"], "lying_top": "up"})


def test_camera_images_are_upright_rgb():
    env = TabletopEnv(TabletopConfig(cameras=("agentview",), image_size=64))
    obs = env.reset(seed=0)
    img = obs["images"]["agentview"]
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
    # Upright: the (grey) floor/table is in the lower half, the darker background wall on top.
    assert img[48:].mean() > img[:8].mean() - 40
    assert img.std() > 5
    env.close()


def test_novel_scene_has_the_strategy_objects_with_clutter_near_the_fruit():
    env = TabletopEnv(scene_config("tabletop_novel"))
    obs = env.reset(seed=2)
    assert {"white kettle", "potted plant", "red apple"} <= set(obs["objects"])
    apple = obs["objects"]["red apple"][:2]
    for block in ("green block", "yellow block"):
        assert np.linalg.norm(obs["objects"][block][:2] - apple) < 0.1
    env.close()
