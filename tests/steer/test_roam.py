"""ROAM: stacked values, the cross-entropy critic fine-tuning, value-based selection, the single-life harness."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from steer.rl.buffer import Batch, ReplayBuffer
from steer.rl.networks import tanh_gaussian_action
from steer.rl.sac import SAC, SACConfig
from steer.roam.behaviors import Behavior, BehaviorSet
from steer.roam.deploy import METHODS, DeployConfig, prepare, run_life
from steer.roam.errors import BehaviorSetError, RoamError
from steer.roam.finetune import FinetuneConfig, finetune_critics, id_ood_values
from steer.roam.selection import BehaviorStack, FastValues

torch.set_num_threads(1)


def _cfg() -> SACConfig:
    return SACConfig(hidden=(32, 32), n_critics=2, n_min=2, batch_size=64)


def _region_buffer(center: tuple[float, float], n: int, seed: int, obs_dim: int = 2) -> ReplayBuffer:
    """Transitions around ``center`` with the same reward everywhere: Bellman alone cannot tell regions apart."""
    rng = np.random.default_rng(seed)
    obs = (np.asarray(center) + 0.2 * rng.standard_normal((n, obs_dim))).astype(np.float32)
    buf = ReplayBuffer(obs_dim, 1, n)
    buf.add_batch(
        Batch(
            obs,
            rng.uniform(-1, 1, (n, 1)).astype(np.float32),
            np.full(n, 0.5, np.float32),
            (obs + 0.01 * rng.standard_normal(obs.shape)).astype(np.float32),
            np.zeros(n, np.float32),
        )
    )
    return buf


@pytest.fixture(scope="module")
def two_behaviors():
    agents = [SAC(2, 1, _cfg(), seed=s) for s in (0, 1)]
    buffers = [_region_buffer((1.0, 0.0), 512, 0), _region_buffer((-1.0, 0.0), 512, 1)]
    return agents, buffers


@pytest.fixture(scope="module")
def finetuned(two_behaviors):
    agents, buffers = two_behaviors
    return finetune_critics(agents, buffers, FinetuneConfig(beta=0.5, steps=150, batch_size=64, seed=0))


def test_stack_values_match_each_agent(two_behaviors):
    agents, _ = two_behaviors
    stack = BehaviorStack(agents, n_actions=3, seed=7)
    obs = torch.randn(4, 2)
    v = stack.values(obs)
    assert v.shape == (2, 4)
    gen = torch.Generator().manual_seed(7)  # the same noise the stack drew, recomputed agent by agent
    rep = obs.repeat_interleave(3, 0)
    heads = torch.stack([a.actor(rep)[0] for a in agents])
    acts = tanh_gaussian_action(heads, generator=gen)
    for i, a in enumerate(agents):
        a.critic.eval()
        manual = a.q(rep, acts[i]).mean(0).reshape(4, 3).mean(1)
        torch.testing.assert_close(v[i], manual, rtol=1e-5, atol=1e-5)


def test_cross_entropy_raises_in_distribution_values(two_behaviors, finetuned):
    agents, buffers = two_behaviors
    bellman_only = finetune_critics(
        agents, buffers, FinetuneConfig(beta=0.0, steps=150, batch_size=64, seed=0)
    )
    before = id_ood_values(agents, buffers)
    plain = id_ood_values(bellman_only, buffers)
    after = id_ood_values(finetuned, buffers)
    gap = {k: v["id"] - v["ood"] for k, v in (("before", before), ("plain", plain), ("after", after))}
    # the same reward everywhere: without the classification term ID and OOD values stay alike
    assert abs(gap["plain"]) < 0.5 * gap["after"], gap
    assert gap["after"] > gap["before"] + 0.5, gap
    assert after["argmax_accuracy"] > 0.9
    # the sampled choice: p(own behavior) rises with the fine-tuning, and a lower temperature sharpens it
    assert after["softmax_own"] > plain["softmax_own"] + 0.05, (after, plain)
    sharp = id_ood_values(finetuned, buffers, temperature=0.1)
    assert (
        sharp["softmax_own"] > after["softmax_own"] and sharp["argmax_accuracy"] == after["argmax_accuracy"]
    )


def test_roam_selects_the_behavior_of_the_region(finetuned):
    """The production selection (``FastValues.select``) on the fine-tuned critics picks each region's behavior."""
    fast = FastValues(BehaviorStack(finetuned, seed=0), seed=0)
    rng = np.random.default_rng(3)
    for region, center in ((0, (1.0, 0.0)), (1, (-1.0, 0.0))):
        obs = (np.asarray(center) + 0.2 * rng.standard_normal((64, 2))).astype(np.float32)
        picks = np.array([fast.select(o)[0] for o in obs for _ in range(4)])
        assert np.mean(picks == region) > 0.8, (region, np.mean(picks == region))


# ---------------------------------------------------------------------- the harness on the real quadruped
@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    """Untrained 44-d behaviors for the friction suite with small buffers (harness plumbing, not skill)."""
    from sim_scenes.quadruped import ACT_DIM, OBS_DIM, SUITES

    rng = np.random.default_rng(0)
    behaviors = []
    for i, cond in enumerate([*SUITES["friction"].priors, None]):
        buf = ReplayBuffer(OBS_DIM, ACT_DIM, 64)
        o = rng.standard_normal((64, OBS_DIM)).astype(np.float32) + i
        buf.add_batch(
            Batch(
                o,
                rng.uniform(-1, 1, (64, ACT_DIM)).astype(np.float32),
                np.zeros(64, np.float32),
                o,
                np.zeros(64, np.float32),
            )
        )
        behaviors.append(
            Behavior(cond.name if cond else "walking", SAC(OBS_DIM, ACT_DIM, _cfg(), seed=i), buf)
        )
    walking = behaviors.pop()
    bset = BehaviorSet("friction", behaviors, {"budget": "test"}, walking)
    path = tmp_path_factory.mktemp("behaviors")
    bset.save(path, half=True)
    return BehaviorSet.load(path, "friction"), path, bset


def test_behavior_set_round_trip(tiny_set):
    loaded, path, original = tiny_set
    assert loaded.names == original.names and loaded.walking is not None and len(loaded) == 4
    obs = torch.randn(3, 44)
    act = torch.rand(3, 12) * 2 - 1
    for a, b in zip(loaded.behaviors, original.behaviors, strict=True):
        a.agent.critic.eval(), b.agent.critic.eval()
        torch.testing.assert_close(a.agent.q(obs, act), b.agent.q(obs, act), rtol=1e-2, atol=1e-2)  # float16
        np.testing.assert_allclose(a.buffer.all().obs, b.buffer.all().obs, rtol=1e-3, atol=1e-2)
    with pytest.raises(BehaviorSetError):
        BehaviorSet.load(path, "stiffness")
    with pytest.raises(BehaviorSetError):
        BehaviorSet.load(path / "nowhere")


@pytest.mark.parametrize("method", METHODS)
def test_single_life_harness_runs_every_method(tiny_set, method, tmp_path):
    bset = tiny_set[0]
    ft = FinetuneConfig(steps=2, batch_size=16)
    prepared = prepare(method, bset, ft, hlc_iters=50)
    res = run_life(prepared, "friction", DeployConfig(cap=60, min_online=8, batch_size=16), tmp_path / "rec")
    assert res.steps == 60 and not res.reached and len(res.chosen) == 60
    assert res.conditions[0] == 0 and res.conditions[55] == 1  # the schedule switched at step 50
    assert 0.0 <= res.max_heading_deg <= 180.0
    if method in ("roam", "roam_noft", "hlc"):
        from sim_scenes.quadruped import SUITES

        relevant = SUITES["friction"].relevant
        hits = [b in relevant[c] for b, c in zip(res.chosen, res.conditions, strict=True)]
        assert res.selection_accuracy == pytest.approx(np.mean(hits))
        assert res.switch_rate == pytest.approx(np.mean(np.diff(res.chosen) != 0))
        if method == "hlc":
            assert res.probs == []
        else:  # the selection's distribution at every step, and the choices spread over the behaviors
            assert len(res.probs) == 60 and all(
                len(p) == 4 and sum(p) == pytest.approx(1, abs=1e-3) for p in res.probs
            )
            assert len(set(res.chosen)) > 1
    else:
        assert set(res.chosen) == {0}
    summary = json.loads((tmp_path / "rec" / "summary.json").read_text())
    assert summary["steps"] == 60 and (tmp_path / "rec" / "steps.jsonl").is_file()
    # the prepared agents are not changed by a life's online fine-tuning
    assert prepared.agents[0].updates == (2 if method == "roam" else 0)


def test_a_radial_goal_ends_a_life_that_has_gone_its_distance_in_any_direction(tiny_set, monkeypatch):
    from sim_scenes.quadruped import QuadrupedEnv

    # A robot that walks backwards, 1 cm a step: the forward goal never comes, the radial one at step 50.
    monkeypatch.setattr(QuadrupedEnv, "distance", property(lambda env: -0.01 * env.life_step))
    monkeypatch.setattr(QuadrupedEnv, "radial_distance", property(lambda env: 0.01 * env.life_step))
    prepared = prepare("walking", tiny_set[0])
    cfg = DeployConfig(cap=80, goal_m=0.5, online_finetune=False)
    forward = run_life(prepared, "friction", cfg)
    radial = run_life(prepared, "friction", replace(cfg, goal_metric="radial"))
    assert (forward.steps, forward.reached) == (80, False)
    assert (radial.steps, radial.reached) == (50, True)
    assert radial.radial_distance == pytest.approx(0.5) and radial.distance == pytest.approx(-0.5)
    with pytest.raises(RoamError, match="goal_metric must be one of forward, radial"):
        run_life(prepared, "friction", replace(cfg, goal_metric="sideways"))


def test_the_cli_offers_the_goal_metrics_deploy_knows():
    from steer.commands.roam import GOAL_METRIC_NAMES
    from steer.roam.deploy import GOAL_METRICS

    assert GOAL_METRIC_NAMES == GOAL_METRICS


def test_unknown_method_is_a_typed_error(tiny_set):
    with pytest.raises(RoamError):
        prepare("magic", tiny_set[0])


def test_bench_reports_merge_across_invocations(tmp_path):
    from steer.roam.report import merge_into

    path = tmp_path / "r.json"
    roam = {"mean_steps": 3, "wall_s": 1.0, "prepare_s": 0.5}
    a = {"suite": "friction", "deploy": {"cap": 5}, "methods": {"roam": roam}, "wall_s": 1.0}
    path.write_text(json.dumps(a))
    b = {"suite": "friction", "deploy": {"cap": 5}, "methods": {"hlc": {"mean_steps": 4, "wall_s": 2.0}}}
    merged = merge_into(path, b)
    assert set(merged["methods"]) == {"roam", "hlc"} and merged["lives_wall_s"] == 3.5
    other = {**b, "deploy": {"cap": 6}}  # different settings: not mixed
    assert set(merge_into(path, other)["methods"]) == {"hlc"}


def test_pretrain_trains_every_behavior_from_scratch_resumes_and_writes_the_set(tmp_path):
    from steer.rl.loop import load_run
    from steer.roam.pretrain import PretrainConfig, pretrain

    cfg = PretrainConfig(
        steps=40,
        keep=16,
        episode_steps=20,
        checkpoint_every=20,
        select_every=20,
        select_from=20,
        start_steps=10,
        sac=SACConfig(hidden=(16, 16), n_critics=2, n_min=2, batch_size=8),
    )
    out = tmp_path / "out"
    assert pretrain("friction", out, cfg, only=[-1, 0], log=None) is None  # walking and 1 of 4: not yet a set
    assert not (out / "manifest.json").exists()
    agent0, buffer0, stats, _ = load_run(out / "runs" / "behavior_0")
    assert stats.step == 40 and len(buffer0) == 40
    walk, *_ = load_run(out / "runs" / "walk")
    # each from its own fresh network (seeded apart), not a copy of walking
    w0, ww = agent0.actor.state_dict(), walk.actor.state_dict()
    assert max((w0[k] - ww[k]).abs().max() for k in w0) > 0.05
    assert (out / "runs" / "behavior_0_best" / "score.json").is_file()
    bset = pretrain("friction", out, cfg, workers=2, log=None)  # the rest, two processes at once
    assert bset is not None and len(bset) == 4 and bset.walking is not None
    assert bset.setup == "authors" and bset.info["budget"]["from_scratch"] is True
    assert set(bset.info["scores"]) == {"walking", *bset.names}
    assert all(len(b.buffer) == 16 for b in bset.behaviors)
    loaded = BehaviorSet.load(out)
    assert loaded.setup == "authors" and loaded.names == bset.names
    # finished runs are loaded, not trained again
    assert pretrain("friction", out, cfg, log=None) is not None
    assert load_run(out / "runs" / "behavior_0")[2].step == 40
    with pytest.raises(BehaviorSetError, match="not a walking run"):
        pretrain("friction", tmp_path / "out3", cfg, walk_run=tmp_path / "nowhere", log=None)
    assert not (tmp_path / "out3").exists()


def test_a_life_runs_the_dynamics_its_behaviors_trained_with(tiny_set, tmp_path, monkeypatch):
    from sim_scenes.quadruped import SUITES
    from steer.roam import deploy

    loaded, path, original = tiny_set
    # a manifest without the fields: the sets saved before they existed
    assert loaded.spring_reference == "stand" and loaded.setup == "project"
    marked = tmp_path / "zero"
    info = {"spring_reference": "zero", "setup": "authors"}
    BehaviorSet("friction", original.behaviors, info, original.walking).save(marked)
    made = []
    real = deploy.make_life_env

    def spy(suite, ref="zero", setup="authors"):
        made.append((ref, setup))
        return real(suite, ref, setup)

    monkeypatch.setattr(deploy, "make_life_env", spy)
    for bset in (loaded, BehaviorSet.load(marked, "friction")):
        env_cfg = DeployConfig(cap=3, min_online=8, batch_size=16, online_finetune=False)
        run_life(prepare("walking", bset), "friction", env_cfg)
    assert made == [("stand", "project"), ("zero", "authors")]
    env = real(SUITES["stiffness"], "stand", "project")
    assert env.config.spring_reference == "stand" and env.setup.name == "project"


@pytest.mark.parametrize("online_values", [True, False])
def test_frozen_values_select_with_the_critics_from_before_the_life(tiny_set, online_values, monkeypatch):
    from steer.roam import deploy

    refreshed: list[int] = []
    monkeypatch.setattr(deploy.BehaviorStack, "refresh", lambda self, i: refreshed.append(i))
    prepared = prepare("roam_noft", tiny_set[0])
    cfg = DeployConfig(cap=30, min_online=4, batch_size=16, online_values=online_values)
    res = run_life(prepared, "friction", cfg)
    # the chosen behaviors fine-tune online either way; only the selection's copy of them stays put when frozen
    updated = {b for b in set(res.chosen) if res.chosen.count(b) >= cfg.min_online}
    assert updated and (sorted(set(refreshed)) == sorted(updated) if online_values else refreshed == [])


@pytest.mark.parametrize("online_beta", [0.0, 0.9])
def test_online_cross_entropy_keeps_a_behavior_from_taking_over_anothers_states(
    two_behaviors, finetuned, online_beta
):
    """Behavior 0 chosen and fine-tuned online in region 1 (the same reward as everywhere): plain Bellman
    updates lift V_0 over V_1 on region 1's states, so a refreshed selection would keep choosing 0 there;
    with the cross-entropy term kept online, V_1 still names them."""
    import copy

    from steer.roam.deploy import online_update

    _, priors = two_behaviors
    agents = [copy.deepcopy(a) for a in finetuned]
    stack = BehaviorStack(agents, seed=0)
    online = _region_buffer((-1.0, 0.0), 256, seed=5)
    cfg = DeployConfig(batch_size=64, online_beta=online_beta)
    rng = np.random.default_rng(0)
    region1 = torch.as_tensor(_region_buffer((-1.0, 0.0), 256, seed=9).all().obs)
    v = stack.values(region1)
    gap_before = float((v[1] - v[0]).mean())  # > 0: region 1's own behavior valued higher there
    for _ in range(300):
        online_update(agents[0], 0, online, priors, stack, cfg, rng, online_beta)
        stack.refresh(0)
    v = stack.values(region1)
    gap = float((v[1] - v[0]).mean())
    assert gap_before > 1.0
    if online_beta == 0.0:
        assert gap < 0, (gap_before, gap)  # measured -0.57 (from 2.47)
    else:
        assert gap > 0.4 * gap_before, (gap_before, gap)  # measured 1.38


@pytest.mark.parametrize("utd", [1, 3])
def test_utd_sets_the_critic_updates_of_each_online_step(two_behaviors, utd):
    import copy

    from steer.cli import build_parser
    from steer.commands.roam import _configs
    from steer.roam.deploy import online_update

    agents, priors = two_behaviors
    agent = copy.deepcopy(agents[0])
    online = _region_buffer((-1.0, 0.0), 64, seed=5)
    cfg = DeployConfig(batch_size=16, utd=utd)
    rng = np.random.default_rng(0)
    before = agent.updates
    for _ in range(4):
        online_update(agent, 0, online, priors, None, cfg, rng)
    assert agent.updates - before == 4 * utd
    args = build_parser().parse_args(["roam", "bench", "--suite", "friction", "--utd", str(utd)])
    assert _configs(args)[0].utd == utd


def test_a_utd_below_one_is_a_typed_error(tiny_set):
    with pytest.raises(RoamError, match="utd and update_every must be at least 1"):
        run_life(prepare("rlpd", tiny_set[0]), "friction", DeployConfig(cap=2, utd=0))


def test_online_cross_entropy_needs_the_value_stack(two_behaviors, tiny_set):
    from steer.roam.deploy import online_update

    agents, priors = two_behaviors
    online = _region_buffer((-1.0, 0.0), 64, seed=5)
    with pytest.raises(RoamError, match="value stack"):
        online_update(
            agents[0], 0, online, priors, None, DeployConfig(batch_size=16), np.random.default_rng(0), 0.5
        )
    with pytest.raises(RoamError, match="online_beta"):
        run_life(prepare("roam_noft", tiny_set[0]), "friction", DeployConfig(cap=2, online_beta=1.0))


def test_bench_split_by_first_seed_matches_one_run(tiny_set):
    from steer.roam.bench import run_bench

    loaded = tiny_set[0]
    # Critic dropout (DroQ's, as in the shipped behaviors) draws from torch's global generator: each life
    # must seed its own, or a bench's second life depends on the first.
    dropout = SACConfig(hidden=(32, 32), n_critics=2, n_min=2, batch_size=64, critic_dropout=0.1)
    walking = Behavior("walking", SAC(44, 12, dropout, seed=9), loaded.walking.buffer)
    bset = BehaviorSet("friction", loaded.behaviors, {}, walking)
    deploy = DeployConfig(cap=40, min_online=8, batch_size=16)
    state = torch.random.get_rng_state()
    whole = run_bench(bset, ("rlpd",), seeds=2, deploy=deploy, log=None)
    assert torch.equal(torch.random.get_rng_state(), state)  # the caller's generator is left as it was
    torch.rand(7)  # a different global state before the split run changes nothing either
    half = run_bench(bset, ("rlpd",), seeds=1, deploy=deploy, log=None, first_seed=1)
    whole, half = whole["methods"]["rlpd"]["lives"], half["methods"]["rlpd"]["lives"]
    assert [life["seed"] for life in whole] == [0, 1] and half[0]["seed"] == 1
    for key in ("steps", "falls", "distance", "reached"):
        assert half[0][key] == whole[1][key]
    assert whole[0]["distance"] != whole[1]["distance"]  # the seed matters, so the agreement is not trivial


def test_oracle_ceiling_uses_the_behavior_that_walks_under_each_condition(tiny_set):
    """Among untrained behaviors and one that walks (the shipped walking policy), the oracle's probe finds the
    walker under both friction conditions, and its life uses, at every step, its pick for the active one."""
    from steer.roam.behaviors import default_dir

    shipped = BehaviorSet.load(default_dir("friction"), "friction")
    bset = BehaviorSet(
        "friction",
        [*tiny_set[0].behaviors[:2], shipped.walking, tiny_set[0].behaviors[3]],
        {"budget": "test"},
    )
    prepared = prepare("oracle", bset, probe_steps=150)
    metres = np.asarray(prepared.probe["metres"])
    assert prepared.condition_map == [2, 2] and prepared.probe["choice"] == [bset.names[2]] * 2
    assert (metres[:, 2] > metres[:, [0, 1, 3]].max(axis=1) + 0.5).all()  # the walker is clearly ahead
    res = run_life(prepared, "friction", DeployConfig(cap=60, online_finetune=False))
    assert res.chosen == [prepared.condition_map[c] for c in res.conditions] and res.distance > 0.3


def test_bench_table_states_roams_ratio_to_the_best_baseline_and_leaves_the_oracle_out():
    from steer.roam.report import format_table, roam_ratio

    def row(steps: float) -> dict:
        return {
            "mean_steps": steps,
            "se_steps": 1.0,
            "median_steps": steps,
            "successes": 3,
            "seeds": 3,
            "mean_falls": 0.0,
            "selection_accuracy": None,
            "switch_rate": None,
            "turned_lives": 0,
        }

    report = {
        "suite": "friction",
        "deploy": {"cap": 10_000},
        "behaviors": ["a", "b"],
        "methods": {"roam": row(1500), "hlc": row(1000), "rlpd": row(3000), "oracle": row(500)},
    }
    assert roam_ratio(report) == {"ratio": 1.5, "baseline": "hlc", "baseline_steps": 1000}
    assert "ROAM needs 1.50x the mean steps of the best baseline in this report (hlc, 1000)" in format_table(
        report
    )
    del report["methods"]["hlc"], report["methods"]["rlpd"]
    assert roam_ratio(report) is None and "ROAM needs" not in format_table(report)


def test_behavior_matrix_runs_every_behavior_and_walking_under_every_condition(tiny_set, tmp_path):
    from steer.roam.ceiling import behavior_matrix, format_matrix, plot_matrix

    loaded = tiny_set[0]
    m = behavior_matrix(loaded, steps=4, seeds=(0,))
    assert m.metres.shape == (4 + 1 + 2, 4 + 1) and m.behaviors[-1] == "walking"
    assert m.kinds == ["prior"] * 4 + ["nominal"] + ["test"] * 2
    assert np.all(np.isfinite(m.metres)) and np.all(m.falls >= 0)
    assert "oracle needs" in format_matrix(m)
    assert plot_matrix(m, tmp_path / "m.png").stat().st_size > 1000
    with pytest.raises(RoamError, match="lacks"):
        behavior_matrix(BehaviorSet("friction", loaded.behaviors), steps=2, seeds=(0,))


def test_matrix_gate_needs_relevant_behaviors_to_beat_walking_and_a_twice_faster_oracle():
    from steer.roam.ceiling import Matrix

    def gate(test_rows):
        metres = np.array([[1.0, 1.0, 1.0], *test_rows])  # one prior row, then the two test conditions
        kinds = ["prior", "test", "test"]
        m = Matrix(
            ["p", "t0", "t1"],
            kinds,
            ["a", "b", "walking"],
            metres,
            np.zeros_like(metres),
            10,
            (0,),
            [[0], [1]],
        )
        return m.gate()

    good = gate([[2.0, 0.1, 0.9], [0.1, 2.2, 1.0]])
    assert good["passed"] and good["tests"][0]["best_relevant"] == "a"
    assert good["oracle_step_ratio"] == pytest.approx(0.95 / 2.1, abs=1e-3)
    assert not gate([[2.0, 0.1, 0.9], [2.0, 0.5, 1.0]])["passed"]  # t1's relevant behavior b loses to walking
    assert not gate([[1.5, 0.1, 0.9], [0.1, 1.5, 1.0]])["passed"]  # beats walking, but only 1.6x faster
