"""The evaluation harness, measured on the scripted oracle (so the harness itself is tested), and its reports."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from steer.evaluation import EvalError, build_trials, run_trials
from steer.evaluation.executors import Command, CommandResult, OracleExecutor
from steer.evaluation.harness import SETTLE_STEPS, Trial, pouring_program
from steer.evaluation.report import format_table, summarize


def _pick(trials: list[Trial], case: str, n: int = 1) -> list[Trial]:
    chosen = [t for t in trials if t.case == case][:n]
    assert chosen, f"no trial {case!r}"
    return chosen


def test_build_trials_covers_every_suite_and_rejects_bad_names():
    steer_trials = build_trials("steerability", 2, 0)
    cases = {t.case for t in steer_trials}
    assert {"pink cup/side", "pink cup/top-down", "red can/top-down"} <= cases
    assert len(steer_trials) == 2 * len(cases)
    assert {t.case for t in build_trials("new_objects", 1, 0)} == {
        "white kettle",
        "potted plant",
        "red apple",
    }
    naming = {t.case.split(":")[1] for t in build_trials("naming", 1, 0) if t.case.startswith("white kettle")}
    assert {"white kettle", "kettle", "white teapot", "shiny white kettle", "white object"} == naming
    dense, original = pouring_program()["dense"], pouring_program()["original"]
    assert [c.primitive for c in dense] == ["grasp", "lift", "move", "reorient", "reorient", "place"]
    assert [c.instruction for c in original] == ["knock pink cup over", "place pink cup upright"]
    with pytest.raises(EvalError, match="valid: steerability"):
        build_trials("juggling", 1, 0)
    with pytest.raises(EvalError, match="language"):
        next(run_trials(OracleExecutor(), "klingon", steer_trials[:1]))


def test_oracle_steerability_measures_the_commanded_approach():
    trials = build_trials("steerability", 1, 3)
    chosen = _pick(trials, "pink cup/side") + _pick(trials, "red can/top-down")
    rows = list(run_trials(OracleExecutor(), "dense", chosen))
    assert [r["executed"] for r in rows] == ["side", "top-down"]
    assert all(r["match"] and r["grasped"] for r in rows)
    s = summarize(rows)["steerability"]
    assert s["match_rate"] == 1.0 and s["confusion"] == {"side": {"side": 1}, "top-down": {"top-down": 1}}


class _WrongApproachOracle(OracleExecutor):
    """A test double that always grasps top-down, whatever it is told: the harness must score it a mismatch."""

    def __init__(self):
        super().__init__(name="stubborn")

    def execute(self, env, command: Command, step):
        if command.primitive == "grasp":
            command = Command(command.instruction, "grasp", command.obj, "top-down", command.max_steps)
        return super().execute(env, command, step)


def test_harness_detects_a_wrong_approach():
    trial = _pick(build_trials("steerability", 1, 3), "pink cup/side")
    row = next(run_trials(_WrongApproachOracle(), "dense", trial))
    assert row["commanded"] == "side" and row["executed"] == "top-down" and not row["match"]


def test_oracle_pours_with_the_dense_program():
    trial = build_trials("pouring", 1, 100)
    dense = next(run_trials(OracleExecutor(), "dense", trial))
    assert dense["success"], dense
    assert dense["balls_left"] == 0 and dense["cup_upright"]
    assert [c["finished"] for c in dense["commands"]] == [True] * 6
    assert dense["into_bowl"] and dense["balls_in_bowl"] == 3  # carried over the bowl, poured into it
    assert dense["steps"] == sum(c["steps"] for c in dense["commands"]) + SETTLE_STEPS
    table = format_table({"oracle": summarize([dense])})
    assert "pouring" in table and "100%" in table
    json.dumps(summarize([dense]))  # the --json figures are plain data


POUR_TEXTS = [
    "grasp the pink cup from the side",
    "lift the pink cup",
    "reorient the pink cup to be horizontal",
    "reorient the pink cup to be vertical",
    "place the pink cup",
]


def test_pouring_report_says_where_each_program_breaks():
    from steer.evaluation.report import command_stages

    def row(finished: list[bool], program: str = "dense") -> dict:
        texts = POUR_TEXTS if program == "dense" else ["knock pink cup over", "place pink cup upright"]
        commands = [
            {"instruction": t, "steps": 5, "finished": f} for t, f in zip(texts, finished, strict=True)
        ]
        return {
            "suite": "pouring",
            "case": "pink cup",
            "success": all(finished) and program == "dense",
            "half": all(finished) and program == "original",
            "credit": 1.0 if all(finished) and program == "dense" else 0.5 if all(finished) else 0.0,
            "into_bowl": False,
            "knocked": program == "original",
            "balls_in_bowl": 1,
            "partial": True,
            "balls_left": 0,
            "commands": commands,
        }

    steer = [row([True] * 5), row([False] + [True] * 4), row([True, True, True, False, True])]
    stages = command_stages(steer)
    # a command after one that ran to its cap is not reached, even if it then "finished"
    assert [(s["reached"], s["finished"]) for s in stages] == [(3, 2), (2, 2), (2, 2), (2, 1), (1, 1)]
    assert [s["instruction"] for s in stages] == POUR_TEXTS
    baseline = [row([True, False], "original"), row([False, True], "original"), row([True, True], "original")]
    assert summarize(steer)["pouring"]["paper_score"] == pytest.approx(1 / 3, abs=1e-4)
    assert (summarize(baseline)["pouring"]["full"], summarize(baseline)["pouring"]["half"]) == (0, 1)
    assert summarize(baseline)["pouring"]["paper_score"] == pytest.approx(0.5 / 3, abs=1e-4)
    table = format_table({"steer": summarize(steer), "baseline": summarize(baseline)})
    assert "paper score (full + half/2)" in table and "into the bowl" in table
    assert "4. reorient the pink cup to be ver" in table and "1/2" in table
    # the coarse program gets its own block, not the dense program's labels
    assert "1. knock pink cup over" in table and table.count("where the program breaks") == 2
    json.dumps(summarize(steer))
    # a named pour's grasp says a different side per scene: still the program's first command
    named = [row([True] * 5), row([False] + [True] * 4)]
    for r, side in zip(named, ("left", "right"), strict=True):
        r["commands"][0]["instruction"] = f"grasp the pink cup from the {side} side"
    assert [(s["instruction"], s["reached"], s["finished"]) for s in command_stages(named)][0] == (
        "grasp the pink cup from the side",
        2,
        1,
    )


def test_executed_approach_is_none_without_a_close():
    class Idle:
        name = "idle"

        def execute(self, env, command, step):
            for _ in range(3):
                step(np.zeros(7) - np.r_[np.zeros(6), 1.0])
            return CommandResult(3, False)

    trial = _pick(build_trials("steerability", 1, 0), "red can/top-down")
    row = next(run_trials(Idle(), "dense", trial))
    assert row["executed"] == "none" and not row["match"] and not row["grasped"]
    assert row["steps"] == 3 + SETTLE_STEPS and row["commands"][0]["finished"] is False


class _ScriptReplayPolicy:
    """A test double of a learned policy: acts out the scripted grasp and its termination head always says
    "done", so only a success detector from state can keep it going until the object is held."""

    def __init__(self, env, obj: str, approach: str):
        from sim_scenes.scripted import Style, grasp

        self.actions = grasp(env, obj, approach, Style())

    def act(self, obs, instruction: str) -> np.ndarray:
        return next(self.actions, np.array([0, 0, 0, 0, 0, 0, 1.0]))

    def done(self, obs, instruction: str) -> bool:
        return True


def test_oracle_reports_a_command_its_script_refuses_with_the_reason():
    """The scripted executor does not raise on a situation its script refuses: the command is unfinished, and
    the script's message is the reason (the skill API reports it as the call's reason)."""
    steps = []
    result = OracleExecutor().execute(None, Command("wave at the pink cup", "wave", "pink cup"), steps.append)
    assert (result.steps, result.finished, steps) == (0, False, [])
    assert "unknown primitive 'wave'" in result.reason


def test_state_termination_runs_a_primitive_until_its_goal_holds():
    from sim_scenes.tabletop import TabletopEnv
    from steer.evaluation.executors import PolicyExecutor

    env = TabletopEnv()
    results = {}
    for termination in ("head", "state"):
        env.reset(seed=3)
        step = lambda a: env.step(a)[0]  # noqa: E731
        policy = _ScriptReplayPolicy(env, "red can", "top-down")
        grasp = Command("grasp the red can from the top", "grasp", "red can", "top-down", 450)
        results[termination] = PolicyExecutor(policy, termination=termination).execute(env, grasp, step)
        assert env.is_grasped("red can") == (termination == "state"), termination
    assert results["head"] == CommandResult(3, True)  # the (bad) head stops it at the first allowed step
    assert results["state"].finished and 30 < results["state"].steps < 450
    with pytest.raises(ValueError, match="valid: head, state"):
        PolicyExecutor(policy, termination="vibes")


class _LetGoPolicy:
    """A test double of a learned policy whose gripper head wants the hand open while it lifts."""

    def act(self, obs, instruction: str) -> np.ndarray:
        return np.array([0, 0, 0.5, 0, 0, 0, -1.0])


def test_gripper_hold_keeps_the_object_through_lift():
    from sim_scenes.tabletop import TabletopEnv
    from steer.evaluation.executors import PolicyExecutor

    env = TabletopEnv()
    step = lambda a: env.step(a)[0]  # noqa: E731
    held_after = {}
    for gripper in ("policy", "hold"):
        env.reset(seed=3)
        grasp = _ScriptReplayPolicy(env, "red can", "top-down")
        command = Command("grasp the red can from the top", "grasp", "red can", "top-down", 450)
        assert PolicyExecutor(grasp, gripper=gripper).execute(env, command, step).finished
        z0 = env.object_pose("red can")[2]
        lift = Command("lift the red can", "lift", "red can", None, 40)
        PolicyExecutor(_LetGoPolicy(), termination="head", gripper=gripper).execute(env, lift, step)
        held_after[gripper] = (env.is_grasped("red can"), env.object_pose("red can")[2] - z0)
    assert not held_after["policy"][0] and held_after["policy"][1] < 0.02  # the network's "open" dropped it
    assert held_after["hold"][0] and held_after["hold"][1] > 0.05  # held closed, the can rose with the hand
    with pytest.raises(ValueError, match="valid: policy, hold"):
        PolicyExecutor(_LetGoPolicy(), gripper="loose")


def test_named_pouring_program_says_the_side_the_oracle_grasps_from():
    """``pour_side="named"``: the first command names a side, read from the scene after the reset, and it is
    the side the scripted grasp comes from, as the relabeler would name it from the wrist at the close."""
    from relabel.templates import grasp_instruction
    from sim_scenes.scripted import side_with_room
    from sim_scenes.tabletop import TabletopEnv, scene_config
    from steer.evaluation.harness import run_episode
    from steer_common.rotations import approach_side

    env = TabletopEnv(scene_config("tabletop"))
    # 104: the cup left of the midline (y > 0), the hand comes from the midline, its right; 103: the cup
    # right of the midline, whose midline side a neighbour blocks, so the hand comes from its right too
    sides = {}
    for seed in (104, 103):
        (trial,) = build_trials("pouring", 1, seed, pour_side="named")
        env.reset(seed=seed)
        side = side_with_room(env, "pink cup")
        grasp_only = Trial(
            "pouring",
            "pink cup",
            "tabletop",
            seed,
            {"dense": trial.programs["dense"](env)[:1]},
            trial.scorer,
            judge=trial.judge,
        )
        log, _ = run_episode(env, OracleExecutor(), grasp_only, "dense")
        assert log.commands[0]["instruction"] == grasp_instruction("pink cup", "side", side)
        assert approach_side(log.close_approach) == side
        sides[seed] = side
    assert sides == {104: "right", 103: "right"}
    # 7016: neighbours in both corridors; the named side is the lower one's, not the script's default
    from sim_scenes.scripted import approach_vector, lower_blocked_side

    env.reset(seed=7016)
    own = approach_side(approach_vector(env, "pink cup", "side"))
    assert (
        side_with_room(env, "pink cup")
        == lower_blocked_side(env, "pink cup")
        == {"left": "right", "right": "left"}[own]
    )
    (plain,) = build_trials("pouring", 1, 104)
    assert plain.programs["dense"][0].instruction == "grasp the pink cup from the side"
    with pytest.raises(EvalError, match="valid: plain, named"):
        build_trials("pouring", 1, 0, pour_side="loud")


def test_oracle_grasps_from_the_side_it_is_told():
    """A named side overrides the demonstrator's own choice (seed 104: it would come from the cup's right)."""
    from relabel.templates import grasp_instruction
    from sim_scenes.errors import SceneError
    from sim_scenes.scripted import approach_vector
    from sim_scenes.tabletop import TabletopEnv, scene_config
    from steer.evaluation.harness import GRASP_STEPS, run_episode
    from steer_common.rotations import approach_side

    env = TabletopEnv(scene_config("tabletop"))
    cmd = Command(
        grasp_instruction("pink cup", "side", "left"), "grasp", "pink cup", "side", GRASP_STEPS, "left"
    )
    trial = Trial(
        "steerability",
        "pink cup/side",
        "tabletop",
        104,
        {"dense": [cmd]},
        lambda env, log: {},
        watch=("pink cup",),
    )
    log, _ = run_episode(env, OracleExecutor(), trial, "dense")
    assert approach_side(log.close_approach) == "left"
    assert "pink cup" in log.grasped
    with pytest.raises(SceneError, match="needs a side or diagonal approach"):
        approach_vector(env, "pink cup", "top-down", side="left")


def test_sides_suite_measures_the_executed_side_on_the_oracle():
    trials = build_trials("sides", 1, 104)
    assert {t.case for t in trials} == {"pink cup/left", "pink cup/right", "red can/left", "red can/right"}
    assert "sides" not in {t.suite for t in build_trials("all", 1, 0)}  # asked for by name only
    rows = list(
        run_trials(
            OracleExecutor(), "dense", _pick(trials, "pink cup/left") + _pick(trials, "pink cup/right")
        )
    )
    assert [(r["commanded"], r["executed"]) for r in rows] == [("left", "left"), ("right", "right")]
    s = summarize(rows)["sides"]
    assert s["match_rate"] == 1.0 and s["confusion"] == {"left": {"left": 1}, "right": {"right": 1}}
    assert "side matches command" in format_table({"oracle": summarize(rows)})


def test_move_near_suite_scores_the_oracle_carrying_each_object_to_the_bowl():
    trials = build_trials("move_near", 1, 0)
    assert {t.case for t in trials} == {"pink cup", "red can", "green block"}
    assert "move_near" not in {t.suite for t in build_trials("all", 1, 0)}  # asked for by name only
    block = _pick(trials, "green block")
    assert block[0].programs["dense"][-1].instruction == "place the green block near the blue bowl"
    assert [c.primitive for c in block[0].programs["original"]] == ["move_near"]
    (row,) = run_trials(OracleExecutor(), "dense", block)
    assert row["success"] and row["partial"] and row["moved_cm"] > 3 and row["gap_cm"] < 10
    # the same block lifted and set down where it stood is not near the bowl, nor any closer
    set_down = [*block[0].programs["dense"][:2], Command("place the green block", "place", "green block")]
    (row,) = run_trials(
        OracleExecutor(), "dense", [dataclasses.replace(block[0], programs={"dense": set_down})]
    )
    assert not row["success"] and row["partial"] and row["moved_cm"] < 3
    s = summarize([row])["move_near"]
    assert s["success_rate"] == 0.0 and s["partial_rate"] == 1.0 and s["mean_moved_cm"] == row["moved_cm"]
    assert "distance moved, cm (mean)" in format_table({"oracle": summarize([row])})


def test_auto_pour_side_is_named_for_a_checkpoint_with_a_side_code(tmp_path):
    """``steer eval --pour-side auto`` (the default): a checkpoint trained with ``--side-code`` is told the
    side with room, the others (and the oracle) the plain "from the side"."""
    from steer.commands.eval import _auto_pour_side
    from steer.policies.steer_policy import SteerPolicyConfig

    for name, code in (("coded", 1.0), ("plain", 0.0)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "config.json").write_text(SteerPolicyConfig(side_code=code).to_json())
    assert _auto_pour_side(str(tmp_path / "coded")) == "named"
    assert _auto_pour_side(str(tmp_path / "plain")) == "plain"
    assert _auto_pour_side("oracle") == "plain"


def test_eval_cli_writes_each_methods_pour_side(tmp_path, capsys):
    """``steer eval`` end to end on one oracle pour: the table names the pour side and the JSON records it
    per method (auto: plain for the oracle)."""
    import json

    from steer.cli import main

    out = tmp_path / "pour.json"
    args = ["eval", "--policy", "oracle", "--baseline", "none", "--suite", "pouring", "--episodes", "1"]
    assert main([*args, "--seed", "0", "--json", str(out), "--no-progress"]) == 0
    assert "pour side: plain" in capsys.readouterr().out
    payload = json.loads(out.read_text())
    assert payload["pour_side"] == "auto" and payload["pour_sides"] == {"oracle": "plain"}
    assert len(payload["rows"]["oracle"]) == 1


def test_eval_cli_refuses_a_checkpoint_whose_config_is_unreadable(tmp_path, capsys):
    """``--pour-side auto`` reads the checkpoint's config; a broken one is an error naming the file, exit 2."""
    from steer.cli import main

    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "model.safetensors").write_bytes(b"")
    (bad / "config.json").write_text("{not json")
    args = ["eval", "--policy", str(bad), "--baseline", "none", "--suite", "pouring", "--episodes", "1"]
    assert main([*args, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "config.json is not valid JSON" in err and "Traceback" not in err


def test_the_pour_carries_over_the_bowl_only_for_an_executor_that_knows_move(tmp_path) -> None:
    import json

    import steer
    from steer.commands.eval import knows_move

    assert knows_move("oracle")
    (tmp_path / "train_log.json").write_text(json.dumps({"vocabulary": ["lift the pink cup"]}))
    assert not knows_move(str(tmp_path)) and not knows_move(str(tmp_path / "nowhere"))
    (tmp_path / "train_log.json").write_text(
        json.dumps({"vocabulary": ["move the pink cup over the blue bowl"]})
    )
    assert knows_move(str(tmp_path))
    assert isinstance(knows_move(str(steer.DEFAULT_POLICY)), bool)
    plain = build_trials("pouring", 1, 0, pour_into=False)[0].programs["dense"]
    assert [c.primitive for c in plain] == ["grasp", "lift", "reorient", "reorient", "place"]
    assert plain[-1].arg is None  # set down where it was tipped


def test_an_oracle_command_whose_script_gives_up_is_unfinished_not_an_error(monkeypatch) -> None:
    """The demonstrator's place near found no free spot: that command failed, the evaluation goes on."""
    from sim_scenes import demonstrators
    from sim_scenes.errors import DemonstrationFailed

    def no_spot(*args, **kwargs):
        raise DemonstrationFailed("no free spot near blue bowl")

    monkeypatch.setattr(demonstrators, "near_spot", no_spot)
    result = OracleExecutor().execute(
        None,
        Command("place the pink cup near the blue bowl", "place", "pink cup", "blue bowl", 10),
        lambda a: None,
    )
    assert not result.finished and "no free spot" in result.reason
