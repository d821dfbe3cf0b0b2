"""The skill API session on the real robosuite tabletop: instructions, typed results, errors, limits,
recording and the demo's pieces (one environment for the whole module)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from relabel import templates
from skills_api import (
    BackendUnavailable,
    InvalidCall,
    PolicyBackend,
    Session,
    SessionConfig,
    StepBudgetExceeded,
    UnknownApproachError,
    UnknownObjectError,
    WorkspaceError,
    load_rollout,
    make_backend,
    make_planner,
    run_task,
)
from skills_api.demo import run_demo

POUR_TASK = "pour the balls from the pink cup into the bowl"


@pytest.fixture(scope="module")
def env():
    from sim_scenes.tabletop import TabletopEnv, scene_config

    e = TabletopEnv(scene_config("tabletop"))
    yield e
    e.close()


@pytest.fixture
def session(env) -> Session:
    s = Session(SessionConfig(backend="reference"), env=env)
    s.reset(0)
    return s


def test_objects_and_api_errors_list_the_valid_choices(session: Session) -> None:
    objs = {o.name: o for o in session.objects()}
    assert set(objs) == {"pink cup", "blue bowl", "red can", "green block"}
    assert objs["pink cup"].kind == "cup" and objs["pink cup"].upright and not objs["pink cup"].held
    with pytest.raises(UnknownObjectError, match="'pink cup', 'blue bowl', 'red can', 'green block'"):
        session.grasp("kettle", "side")
    with pytest.raises(UnknownObjectError, match="did you mean 'pink cup'"):
        session.lift("cup")
    with pytest.raises(UnknownApproachError, match="valid approaches: 'top-down', 'side', 'diagonal'"):
        session.grasp("pink cup", "from the side")
    with pytest.raises(UnknownApproachError, match="valid for it: 'top-down'"):
        session.grasp("blue bowl", "side")
    with pytest.raises(UnknownApproachError, match="valid: 'horizontal', 'vertical'"):
        session.reorient("pink cup", "upside down")
    with pytest.raises(InvalidCall, match="reorientable kinds: cup, can"):
        session.reorient("green block", "horizontal")
    with pytest.raises(InvalidCall, match="near itself"):
        session.place("red can", near="red can")
    with pytest.raises(InvalidCall, match="over itself"):
        session.move("red can", over="red can")
    with pytest.raises(UnknownObjectError, match="object to move over"):
        session.move("red can", over="plate")
    assert session.history == [] and session.total_steps == 0


def test_each_primitive_needs_the_state_its_docstring_states(session: Session, monkeypatch) -> None:
    """Before: place of an object not held returned success=True, grasp while holding moved anyway (dropping
    what it held), lift before a grasp moved an empty hand and returned only a reason."""
    session.reset(0)
    for call in (session.lift, session.place):
        with pytest.raises(
            InvalidCall, match=r"the red can is not held \(the gripper is empty\); grasp it first"
        ):
            call("red can")
    with pytest.raises(InvalidCall, match="the pink cup is not held"):
        session.reorient("pink cup", "horizontal")
    assert session.history == [] and session.total_steps == 0  # refused before any motion
    monkeypatch.setattr(session.env, "is_grasped", lambda name: name == "red can")  # as if the can were held
    with pytest.raises(InvalidCall, match="already holds the red can; place it before grasping the pink cup"):
        session.grasp("pink cup", "side")
    with pytest.raises(InvalidCall, match=r"the pink cup is not held \(the gripper holds the red can\)"):
        session.lift("pink cup")
    assert session.total_steps == 0


def test_workspace_and_step_limits(env) -> None:
    narrow = Session(SessionConfig(backend="reference", workspace_x=(0.5, 0.6)), env=env)
    narrow.reset(0)
    assert not any(o.in_workspace for o in narrow.objects())
    with pytest.raises(WorkspaceError, match="outside the workspace"):
        narrow.grasp("red can", "side")
    short = Session(SessionConfig(backend="reference", max_steps_per_call=5, max_total_steps=8), env=env)
    short.reset(0)
    r = short.grasp("red can", "side")
    assert (r.steps, r.terminated, r.success) == (5, False, False)
    assert "step limit (5)" in r.reason
    r2 = short.grasp("red can", "side")
    assert r2.steps == 3  # the session budget caps the second call
    with pytest.raises(StepBudgetExceeded, match="reset"):
        short.grasp("red can", "side")
    short.reset(0)
    assert short.total_steps == 0


def test_any_executor_is_a_backend_and_its_refusal_reason_is_the_calls(env) -> None:
    from steer.evaluation.executors import CommandResult, Executor, OracleExecutor

    class Refuses:
        name = "refuses"

        def execute(self, env, command, step):
            step(np.zeros(7))
            return CommandResult(1, False, f"cannot {command.instruction}")

    s = Session(SessionConfig(), env=env, backend=Refuses())
    s.reset(0)
    r = s.grasp("red can", "side")
    assert (r.steps, r.terminated, r.success) == (1, False, False)
    assert r.reason == "cannot grasp the red can from the side"
    reference = make_backend("reference")
    assert isinstance(reference, OracleExecutor) and isinstance(reference, Executor)
    assert reference.name == "reference"


def test_policy_backend_is_lazy_and_explains_what_is_missing(env, tmp_path, monkeypatch) -> None:
    import steer

    monkeypatch.delenv("STEER_POLICY", raising=False)
    if (steer.DEFAULT_POLICY / "model.safetensors").is_file():  # the shipped checkpoint is the default
        assert make_backend("policy").checkpoint == str(steer.DEFAULT_POLICY)
        assert make_backend("auto").name == "policy" and make_backend("auto").termination == "state"
        shipped = make_backend("policy")
        shipped.load()
        assert shipped.knows_place_near  # trained on "place X near Y" (the relabeled move-near demos)
    monkeypatch.setattr(steer, "DEFAULT_POLICY", tmp_path / "nothing_shipped")
    assert make_backend("auto").name == "reference"  # nothing shipped, nothing given: the scripted reference
    with pytest.raises(BackendUnavailable, match="needs a checkpoint"):
        make_backend("policy")
    ckpt = tmp_path / "policy.pt"
    ckpt.write_bytes(b"")
    s = Session(SessionConfig(), env=env, backend=PolicyBackend(ckpt))
    s.reset(0)
    if not hasattr(steer, "load_policy"):
        with pytest.raises(BackendUnavailable, match="steer.load_policy"):
            s.grasp("pink cup", "side")


def test_policy_backend_refuses_place_near_for_a_checkpoint_that_never_saw_it(
    env, tmp_path, monkeypatch
) -> None:
    import types

    import steer

    class OldCheckpointDouble:  # test double: the vocabulary of a checkpoint trained before targeted place
        embedder = types.SimpleNamespace(vocabulary={"place the pink cup": None, "lift the pink cup": None})

    monkeypatch.setattr(steer, "load_policy", lambda path: OldCheckpointDouble(), raising=False)
    (tmp_path / "old").mkdir()
    s = Session(SessionConfig(), env=env, backend=PolicyBackend(tmp_path / "old"))
    s.reset(0)
    monkeypatch.setattr(env, "is_grasped", lambda name: name == "pink cup")  # as if the cup were held
    with pytest.raises(BackendUnavailable, match="trained without targeted place"):
        s.place("pink cup", near="blue bowl")
    with pytest.raises(BackendUnavailable, match="without 'move X over Y'"):
        s.move("pink cup", over="blue bowl")


def test_reference_move_carries_the_held_cup_over_the_bowl(session: Session) -> None:
    assert session.grasp("pink cup", "side").success and session.lift("pink cup").success
    r = session.move("pink cup", over="blue bowl")
    assert r.success and r.terminated and r.call_text() == 'move("pink cup", over="blue bowl")'
    assert r.instruction == "move the pink cup over the blue bowl"


def test_objects_say_the_side_with_room_and_the_stub_pour_names_it(session: Session, env) -> None:
    """``SceneObject.side_room`` is the scene's side with room for a side grasp (upright cups and cans
    only); the reference backend follows named sides, so the stub's pour names it (pouring seed 7016: both
    corridors blocked, the lower side's)."""
    from sim_scenes.scripted import lower_blocked_side

    session.reset(7016)
    objs = {o.name: o for o in session.objects()}
    assert objs["pink cup"].side_room == lower_blocked_side(env, "pink cup") is not None
    assert objs["blue bowl"].side_room is None and objs["green block"].side_room is None
    assert session.names_sides()
    outcome = run_task(session, POUR_TASK, make_planner("stub"), seed=7016)
    assert f'grasp("pink cup", "side", side="{objs["pink cup"].side_room}")' in outcome.program
    session.reset(0, {"lying": ["pink cup"]})
    assert next(o for o in session.objects() if o.name == "pink cup").side_room is None


def test_grasp_from_a_named_side(session: Session, env, tmp_path, monkeypatch) -> None:
    """``grasp(obj, "side", side=...)``: validated, said in the policy language, and honoured by the
    reference backend; a checkpoint that never saw named sides refuses it with the fix."""
    import types

    import steer
    from steer_common.rotations import approach_side, quat_to_matrix

    with pytest.raises(
        UnknownApproachError, match="only for the 'side' approach, and is one of 'left', 'right'"
    ):
        session.grasp("pink cup", "top-down", side="left")
    with pytest.raises(UnknownApproachError, match="one of 'left', 'right'"):
        session.grasp("pink cup", "side", side="behind")
    assert session.history == []
    closes = []
    real_step = env.step

    def spy(action):  # the wrist's approach at the frame the gripper is commanded closed
        if action[6] > 0 and not closes:
            closes.append(quat_to_matrix(env.last_obs["eef_quat"])[:, 2].copy())
        return real_step(action)

    monkeypatch.setattr(env, "step", spy)
    r = session.grasp("red can", "side", side="left")
    assert r.instruction == "grasp the red can from the left side"
    assert r.side == "left" and r.call_text() == 'grasp("red can", "side", side="left")'
    assert r.success and approach_side(closes[0]) == "left"
    monkeypatch.setattr(env, "step", real_step)

    class PlainCheckpointDouble:  # test double: a checkpoint trained before named sides
        embedder = types.SimpleNamespace(vocabulary={"grasp the red can from the side": None})

    monkeypatch.setattr(steer, "load_policy", lambda path: PlainCheckpointDouble(), raising=False)
    (tmp_path / "plain").mkdir()
    s = Session(SessionConfig(), env=env, backend=PolicyBackend(tmp_path / "plain"))
    s.reset(0)
    with pytest.raises(BackendUnavailable, match="trained without named sides"):
        s.grasp("red can", "side", side="right")


def test_pour_translates_each_call_and_records_the_rollout(session: Session, tmp_path) -> None:
    out = tmp_path / "pour"
    outcome = run_task(session, POUR_TASK, make_planner("stub"), seed=1, record=out)
    calls = outcome.run.calls
    # the reference backend follows named sides, so the stub names the cup's side with room (its left here)
    assert [c.instruction for c in calls] == [
        templates.grasp_instruction("pink cup", "side", "left"),
        templates.lift_instruction("pink cup"),
        templates.move_instruction("pink cup", "blue bowl"),
        templates.reorient_instruction("pink cup", "horizontal"),
        templates.reorient_instruction("pink cup", "vertical"),
        templates.place_instruction("pink cup", "blue bowl"),
    ]
    assert calls[0].instruction == "grasp the pink cup from the left side" and calls[0].side == "left"
    assert [c.line for c in calls] == [2, 3, 4, 5, 6, 7]
    assert all(c.success for c in calls), [c.reason for c in calls]
    (check,) = outcome.checks
    assert check["full"] and not check["knocked"], "the scripted pour on seed 1 empties the cup cleanly"
    # carried over the bowl first, the balls land in it
    assert check["balls_in_bowl"] == check["balls"] == 3 and outcome.success
    manifest, arrays = load_rollout(out)
    assert manifest["format"] == "steer-rollout" and manifest["success"] is True
    assert (
        manifest["task"] == POUR_TASK and manifest["planner"] == "stub" and manifest["backend"] == "reference"
    )
    assert [o["name"] for o in manifest["objects"]] == session.object_names
    t = manifest["n_steps"]
    assert t == sum(c.steps for c in calls) == outcome.steps
    assert arrays["eef_pos"].shape == (t, 3) and arrays["object_poses"].shape == (t, 4, 7)
    assert arrays["gripper_qpos"].shape == (t, 2) and arrays["instruction"].shape == (t,)
    first = manifest["calls"][0]
    assert set(arrays["instruction"][first["start_step"] : first["end_step"]]) == {first["instruction"]}
    assert list(np.unique(arrays["program_line"])) == [2, 3, 4, 5, 6, 7]
    json.dumps(manifest)


def test_demo_pieces_on_a_short_budget(env, tmp_path) -> None:
    s = Session(SessionConfig(backend="reference", max_steps_per_call=40), env=env)
    lines: list[str] = []
    result = run_demo(
        s, tmp_path / "demo", ["pick up the red can", "knock the red can over"], [0], echo=lines.append
    )
    assert len(result.outcomes) == 2
    summary = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert summary["tasks"] == 2
    dirs = sorted(p.name for p in (tmp_path / "demo").iterdir() if p.is_dir())
    assert dirs == ["01_pick-up-the-red-can_seed0", "02_knock-the-red-can-over_seed0"]
    manifest, _ = load_rollout(tmp_path / "demo" / dirs[0])
    assert manifest["calls"][0]["instruction"] == "grasp the red can from the side"
    assert any('grasp("red can", "side")' in ln for ln in lines)
