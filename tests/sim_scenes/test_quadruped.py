"""The Go1-class quadruped scene: control, observation, reward terms, perturbations, schedules, model loading."""

from __future__ import annotations

import re

import numpy as np
import pytest

from sim_scenes.errors import SceneError
from sim_scenes.quadruped import (
    OBS_DIM,
    SUITES,
    Perturbation,
    PerturbationSchedule,
    QuadrupedConfig,
    QuadrupedEnv,
    get_suite,
)
from sim_scenes.quadruped_model import JOINT_NAMES, model_xml


def _settle_then(
    p: Perturbation | None, action: np.ndarray, steps: int = 20, spring_reference: str = "zero"
) -> QuadrupedEnv:
    env = QuadrupedEnv(QuadrupedConfig(reset_noise=0.0, perturbation=p, spring_reference=spring_reference))
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.zeros(12))
    env._q_before = env.joint_positions()
    env._feet_before = env.foot_positions()
    for _ in range(steps):
        env.step(action)
    return env


def test_reset_step_shapes_and_standing():
    env = QuadrupedEnv()
    obs, info = env.reset(seed=3)
    assert obs.shape == (OBS_DIM,) and obs.dtype == np.float32
    assert env.action_space.shape == (12,)
    for _ in range(20):
        obs, r, term, trunc, info = env.step(np.zeros(12))
    assert not term and not trunc
    assert 0.15 < env.data.qpos[2] < 0.32  # standing, sagging a little under Kp 40
    assert np.all(obs[-4:] > 0.05)  # every foot carries load
    assert np.isfinite(r)


def test_authors_actions_go_thirty_percent_of_the_way_to_each_limit():
    env = QuadrupedEnv()
    lo, hi, stand = env.q_lo, env.q_hi, env.q_stand
    np.testing.assert_allclose(env.targets(np.ones(12)), stand + 0.3 * (hi - stand))
    np.testing.assert_allclose(env.targets(-np.ones(12)), stand - 0.3 * (stand - lo))
    np.testing.assert_allclose(env.targets(0.5 * np.ones(12)), stand + 0.15 * (hi - stand))
    np.testing.assert_allclose(env.targets(np.zeros(12)), stand)
    np.testing.assert_allclose(env.targets(5 * np.ones(12)), env.targets(np.ones(12)))  # clipped to [-1, 1]
    # the authors' stand pose: legs splayed 0.1 rad outwards, thigh 45°, calf -90° - 0.1
    np.testing.assert_allclose(stand[:6], [-0.1, 0.7854, -1.6708, 0.1, 0.7854, -1.6708])


def test_project_actions_span_thirty_percent_of_the_range_about_standing():
    env = QuadrupedEnv(QuadrupedConfig(setup="project"))
    lo, hi = env.q_lo, env.q_hi
    width = env.targets(np.ones(12)) - env.targets(-np.ones(12))
    half = 0.3 * (hi - lo) / 2
    clipped = (env.q_stand + half > hi) | (env.q_stand - half < lo)
    np.testing.assert_allclose(width[~clipped], 0.3 * (hi - lo)[~clipped])
    np.testing.assert_allclose(env.targets(np.zeros(12)), env.q_stand)


def test_setups_differ_where_the_authors_code_does():
    authors, project = QuadrupedEnv(), QuadrupedEnv(QuadrupedConfig(setup="project"))
    assert np.all(authors.tau_max == pytest.approx(20.1))  # 0.6 x 33.5 N·m on every motor
    assert authors.model.actuator_forcerange[:, 1] == pytest.approx(20.1)
    assert project.model.actuator_forcerange[2, 1] == pytest.approx(35.55)
    assert list(authors.model.dof_damping[6:9]) == [1.0, 2.0, 2.0]
    assert authors.model.geom_condim[authors._foot_geoms].tolist() == [6] * 4
    assert authors.model.geom_friction[authors._foot_geoms, 0] == pytest.approx(0.8)
    assert authors.model.opt.impratio == 100.0
    assert float(np.sum(authors.model.body_mass)) == pytest.approx(11.985, abs=1e-3)
    with pytest.raises(SceneError, match="choose from authors, project"):
        QuadrupedConfig(setup="real")


def test_authors_targets_ramp_from_the_previous_target():
    env = QuadrupedEnv()
    env.reset(seed=0)
    a = np.zeros(12)
    a[1] = 1.0
    env.step(a)
    # the last substep's command is the new target itself; the next step ramps from it, not from the joint
    assert env.data.ctrl[1] == pytest.approx(env.targets(a)[1])
    env.step(np.zeros(12))
    assert env.data.ctrl[1] == pytest.approx(env.q_stand[1])
    first = env.q_stand[1] + (env.targets(a)[1] - env.q_stand[1]) * (1 - 1 / env.n_sub)
    assert env._prev_target[1] == pytest.approx(env.q_stand[1]) and first != pytest.approx(env.data.ctrl[1])


def test_stiff_joint_moves_less_under_same_target():
    a = np.zeros(12)
    a[JOINT_NAMES.index("FR_thigh")] = 1.0
    free = _settle_then(None, a)
    stiff = _settle_then(Perturbation(stiffness={"FR_thigh": 10.0}), a)
    j = JOINT_NAMES.index("FR_thigh")
    d_free = free.joint_positions()[j] - free._q_before[j]
    d_stiff = stiff.joint_positions()[j] - stiff._q_before[j]
    assert d_free > 0.3
    assert d_stiff < 0.85 * d_free


def test_spring_reference_sets_where_a_stiff_joint_is_pulled():
    """Toward the joint's zero (the leg straight) a thigh spring bends the standing thigh; toward standing not."""
    j = JOINT_NAMES.index("FR_thigh")
    p = Perturbation(stiffness={"FR_thigh": 15.0})
    free = _settle_then(None, np.zeros(12)).joint_positions()[j]
    to_zero = _settle_then(p, np.zeros(12), spring_reference="zero").joint_positions()[j]
    to_stand = _settle_then(p, np.zeros(12), spring_reference="stand").joint_positions()[j]
    assert free > 0.6  # the standing thigh angle (0.785 rad), sagging a little under load
    assert to_zero < free - 0.1  # pulled toward 0 by ~15 * 0.785 N·m against the PD's 40 N·m/rad
    assert abs(to_stand - free) < 0.05
    with pytest.raises(SceneError, match="spring_reference must be one of zero, stand"):
        QuadrupedConfig(spring_reference="standing")


def test_low_friction_foot_slips_more():
    a = np.zeros(12)
    a[[1, 4, 7, 10]] = 0.6  # swing every thigh: feet push along the ground
    normal = _settle_then(None, a)
    slippery = _settle_then(Perturbation(friction={"FR": 0.01}), a)
    slip_n = np.linalg.norm((normal.foot_positions() - normal._feet_before)[0, :2])
    slip_s = np.linalg.norm((slippery.foot_positions() - slippery._feet_before)[0, :2])
    assert slip_s > 2.0 * slip_n
    assert slippery.model.geom_friction[slippery._foot_geoms[0], 0] == pytest.approx(0.01)


def test_project_reward_terms():
    env = QuadrupedEnv(QuadrupedConfig(setup="project", reset_noise=0.0))
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(12))
    t = info["reward_terms"]
    penalties = [k for k in t if k not in ("forward_velocity", "velocity", "upright")]
    assert r == pytest.approx(t["velocity"] * t["upright"] + sum(t[k] for k in penalties))
    assert all(t[k] <= 0 for k in penalties)
    assert t["upright"] == pytest.approx(1.0, abs=0.05)
    # velocity term: 1 at the target speed, 0 standing still, r_ori from the body's tilt
    d = env.data
    d.qvel[:] = 0
    d.qvel[0] = 1.0
    assert env.reward_terms()["velocity"] == pytest.approx(1.0, abs=0.05)
    d.qvel[0] = 0.0
    assert env.reward_terms()["velocity"] == pytest.approx(0.0, abs=1e-6)
    d.qpos[3:7] = (np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0)  # rolled 90 degrees
    import mujoco

    mujoco.mj_forward(env.model, d)
    assert env.reward_terms()["upright"] == pytest.approx(0.25, abs=1e-6)
    # a pose away from standing costs more than standing; rolling terminates
    d.qpos[7:19] = env.q_stand + 0.4
    mujoco.mj_forward(env.model, d)
    assert env.reward_terms()["qpos"] < t["qpos"]
    _, _, term, _, _ = env.step(np.zeros(12))
    assert term


def test_schedule_cycles_conditions_and_survives_recover():
    suite = get_suite("friction")
    env = QuadrupedEnv(QuadrupedConfig(schedule=PerturbationSchedule(suite.test.conditions, every=3)))
    env.reset(seed=0)
    seen = []
    for i in range(9):
        env.step(np.zeros(12))
        seen.append(env.condition_index)
        if i == 4:
            env.recover()
    assert seen == [0, 0, 0, 1, 1, 1, 0, 0, 0]
    assert env.life_step == 9
    fl = env._foot_geoms[1]
    env.step(np.zeros(12))  # life step 9 -> condition 1 (FL 0.01, RR 0.1)
    assert env.model.geom_friction[fl, 0] == pytest.approx(0.01)


def test_heading_is_the_trunk_yaw_and_a_project_get_up_faces_the_goal_again():
    env = QuadrupedEnv(QuadrupedConfig(setup="project", reset_noise=0.0))
    env.reset(seed=0)
    assert env.heading == pytest.approx(0.0, abs=1e-9)
    q = env._root_q + 3
    for yaw in (0.5, -2.0, 3.0):  # the trunk turned about world z, level
        env.data.qpos[q : q + 4] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        assert env.heading == pytest.approx(yaw, abs=1e-6)
        assert env.roll_pitch() == pytest.approx((0.0, 0.0), abs=1e-6)  # yaw is not roll or pitch
    env.recover()
    assert env.heading == pytest.approx(0.0, abs=1e-9)
    authors = QuadrupedEnv()
    authors.reset(seed=0)
    authors.data.qpos[q : q + 4] = (np.cos(1.0), 0.0, 0.0, np.sin(1.0))
    authors.recover()  # the authors' resetter keeps the heading
    assert authors.heading == pytest.approx(2.0, abs=1e-6)


def test_radial_distance_is_the_straight_line_from_the_start_and_survives_a_get_up():
    env = QuadrupedEnv(QuadrupedConfig(reset_noise=0.0))
    env.reset(seed=0)
    assert env.radial_distance == pytest.approx(0.0, abs=1e-9)
    env.data.qpos[env._root_q : env._root_q + 2] = (-3.0, 4.0)  # walked back and sideways
    assert env.distance == pytest.approx(-3.0) and env.radial_distance == pytest.approx(5.0)
    env.recover()  # stands up where it lies: still 5 m from the start
    assert env.radial_distance == pytest.approx(5.0, abs=1e-6)


def test_suites_match_the_protocol():
    st, fr = SUITES["stiffness"], SUITES["friction"]
    assert len(st.priors) == 9 and all(list(p.stiffness.values()) == [10.0] for p in st.priors)
    assert st.test.every == 100 and [list(c.stiffness) for c in st.test.conditions] == [
        ["RR_thigh"],
        ["FL_thigh"],
        ["FR_thigh"],
    ]
    assert len(fr.priors) == 4 and fr.test.every == 50
    assert all(len(r) >= 1 for r in st.relevant + fr.relevant)


def test_bad_input_is_named():
    with pytest.raises(SceneError, match="unknown joint"):
        Perturbation(stiffness={"FR_elbow": 1.0})
    with pytest.raises(SceneError, match="unknown foot"):
        Perturbation(friction={"XX": 0.1})
    with pytest.raises(SceneError, match=">= 0"):
        Perturbation(friction={"FR": -1})
    with pytest.raises(SceneError, match="unknown suite"):
        get_suite("ice")
    env = QuadrupedEnv()
    env.reset(seed=0)
    with pytest.raises(SceneError, match="12 finite"):
        env.step(np.zeros(3))
    with pytest.raises(SceneError, match="does not exist"):
        QuadrupedEnv(QuadrupedConfig(xml_path="/nonexistent/go1.xml"))
    assert Perturbation(stiffness={"RL_knee": 10}).stiffness == {"RL_calf": 10.0}


def test_user_supplied_model_with_menagerie_names(tmp_path):
    xml = re.sub(r'<joint name="(\w\w_\w+)"', r'<joint name="\1_joint"', model_xml())
    xml = re.sub(r'geom name="(\w\w)_foot"', r'geom name="\1"', xml)
    xml = re.sub(r'<site name="\w\w_foot_site"[^>]*/>', "", xml)
    xml = xml.replace("</worldbody>", '</worldbody><actuator><motor joint="FR_hip_joint"/></actuator>')
    path = tmp_path / "go1.xml"
    path.write_text(xml)
    env = QuadrupedEnv(QuadrupedConfig(xml_path=path, reset_noise=0.0))
    obs, _ = env.reset(seed=0)
    assert env.model.nu == 12 and obs.shape == (OBS_DIM,)
    for _ in range(10):
        obs, *_ = env.step(np.zeros(12))
    assert np.all(obs[-4:] > 0.05)
    bad = tmp_path / "bad.xml"
    bad.write_text(xml.replace("FR_calf_joint", "FR_knee_joint_x"))
    with pytest.raises(SceneError, match="FR_calf"):
        QuadrupedEnv(QuadrupedConfig(xml_path=bad))


def test_authors_reward_terms():
    """The authors' reward: 15 x the velocity term at 1 m/s, offsets that pay a still robot, a yaw term."""
    import mujoco

    env = QuadrupedEnv()
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.zeros(12))
    t = info["reward_terms"]
    rest = [k for k in t if k not in ("forward_velocity", "velocity", "upright")]
    assert r == pytest.approx(t["velocity"] * t["upright"] + sum(t[k] for k in rest))
    assert t["yaw"] == pytest.approx(5.5, abs=1e-6)  # no turning: the bound's top, 1.1 x 5
    assert t["roll_rate"] == pytest.approx(0.5, abs=0.05) and t["pitch_rate"] == pytest.approx(0.5, abs=0.05)
    d = env.data
    d.qvel[:] = 0
    d.qvel[0] = 1.0
    mujoco.mj_forward(env.model, d)
    terms = env.reward_terms()
    assert terms["velocity"] == pytest.approx(15.0, abs=0.5)
    assert terms["smooth_torque"] == pytest.approx(0.75, abs=0.2)  # little torque change
    d.qvel[0] = 3.0  # past the target: clipped, never negative
    assert env.reward_terms()["velocity"] == pytest.approx(0.0, abs=1e-6)
    d.qvel[0] = 0.0
    d.qvel[5] = 2.0  # turning at 2 rad/s (100 mrad per step, past the 45°/s margin)
    env.step(np.zeros(12))
    _, _, _, _, info = env.step(np.zeros(12))
    assert info["reward_terms"]["yaw"] < 4.0
    # trotting legs (diagonals together, left and right apart) earn the shoulder term, pacing pays for it
    q = d.qvel[6:18].reshape(4, 3)
    q[:] = 0
    q[[0, 3], 1:] = 1.0
    q[[1, 2], 1:] = -1.0
    trot = env.reward_terms()
    assert trot["joint_shoulder"] > 0 and trot["joint_diagonal"] == pytest.approx(0.0)
    q[[0, 2], 1:] = 1.0
    q[[1, 3], 1:] = -1.0
    assert env.reward_terms()["joint_diagonal"] < 0
