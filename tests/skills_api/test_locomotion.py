"""``walk_forward`` on the quadruped with the shipped ROAM behaviors: the skill, its planner-prompt entry, HTTP."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import threading
import time

import numpy as np
import pytest

from skills_api import (
    LOCOMOTION_API,
    LocomotionError,
    LocomotionSkill,
    OpenAIConfig,
    OpenAIPlanner,
    WalkResult,
    api_description,
    locomotion_api_description,
)


def test_bad_locomotion_input_is_named():
    with pytest.raises(LocomotionError, match="valid: stiffness, friction"):
        LocomotionSkill("ice")
    skill = LocomotionSkill("friction")
    with pytest.raises(LocomotionError, match="positive"):
        skill.walk_forward(0)
    with pytest.raises(LocomotionError, match="max_steps"):
        skill.walk_forward(1.0, max_steps=0)


def test_walk_forward_selects_behaviors_and_moves():
    skill = LocomotionSkill("friction", online_finetune=False)
    values = skill.values(seed=0)
    assert len(values) >= 2 and all(np.isfinite(v) for v in values.values())
    res = skill.walk_forward(0.3, seed=0, max_steps=150)
    names = res.behaviors
    assert list(values) == names
    assert res.steps == len(res.chosen) == len(res.probabilities) <= 150
    assert all(0 <= c < len(names) for c in res.chosen)
    np.testing.assert_allclose(np.sum(res.probabilities, axis=1), 1.0, atol=1e-3)
    # the shipped walking behaviors cover ~0.4 m/s: 0.3 m within 150 steps (7.5 s) unless something broke
    assert res.reached and res.distance >= 0.3, res.to_dict() | {"probabilities": "..."}


def test_locomotion_api_is_generated_from_the_signatures():
    api = {e["name"]: e for e in locomotion_api_description()}
    assert list(api) == [*LOCOMOTION_API, "WalkResult"]
    for name in LOCOMOTION_API:
        fn = getattr(LocomotionSkill, name)
        real = inspect.signature(fn)
        listed = ast.parse(f"def {api[name]['signature']}: pass").body[0]  # the listed signature, parsed
        assert listed.name == name
        assert [a.arg for a in listed.args.args] == list(real.parameters)[1:]  # names, without self
        assert [ast.literal_eval(d) for d in listed.args.defaults] == [
            p.default for p in real.parameters.values() if p.default is not inspect.Parameter.empty
        ]
        assert ast.unparse(listed.returns) == real.return_annotation
        assert api[name]["doc"] == inspect.getdoc(fn)
    assert api["walk_forward"]["signature"] == (
        "walk_forward(meters: float, seed: int = 0, max_steps: int = 2000) -> WalkResult"
    )
    fields = ", ".join(f"{f.name}: {f.type}" for f in dataclasses.fields(WalkResult))
    assert api["WalkResult"] == {
        "name": "WalkResult",
        "signature": f"WalkResult({fields})",
        "doc": "",
        "choices": {},
    }


def test_system_prompt_lists_locomotion_and_keeps_the_tabletop_prompt():
    from planner_prompts import load_examples, render_system_prompt

    api, examples, loco = api_description(), load_examples(), locomotion_api_description()
    tabletop = render_system_prompt(api, examples)
    prompt = render_system_prompt(api, examples, loco)
    assert "walk_forward(" not in tabletop
    walk_doc = " ".join(inspect.getdoc(LocomotionSkill.walk_forward).split())
    values_doc = " ".join(inspect.getdoc(LocomotionSkill.values).split())
    section = (
        "\nQuadruped locomotion API:\n"
        + prompt.split("\nQuadruped locomotion API:\n")[1].split("\n\nRules:")[0]
        + "\n"
    )
    assert (
        "walk_forward(meters: float, seed: int = 0, max_steps: int = 2000) -> WalkResult\n    " + walk_doc
        in section
    )
    assert "values(seed: int = 0) -> dict[str, float]\n    " + values_doc in section
    assert "WalkResult(reached: bool, steps: int, falls: int, distance: float" in section
    assert prompt.replace(section, "", 1) == tabletop  # the tabletop prompt is otherwise unchanged
    planner = OpenAIPlanner(OpenAIConfig("http://127.0.0.1:9/v1", "m"), examples=examples)
    assert planner.system_prompt(api) == prompt
    assert (
        OpenAIPlanner(
            OpenAIConfig("http://127.0.0.1:9/v1", "m"), examples=examples, locomotion_api=[]
        ).system_prompt(api)
        == tabletop
    )


def test_walk_forward_over_http_matches_the_direct_call():
    import httpx

    from skills_api.server import BackgroundServer, create_app

    app = create_app(token="t")  # default locomotion: LocomotionSkill(suite), online fine-tuning on
    service = app.state.service
    direct_skill = LocomotionSkill("friction")
    direct = direct_skill.walk_forward(0.2, seed=3, max_steps=60)
    with (
        BackgroundServer(app) as url,
        httpx.Client(base_url=url, headers={"Authorization": "Bearer t"}, timeout=120) as client,
    ):
        body = {"meters": 0.2, "seed": 3, "max_steps": 60}
        assert httpx.post(f"{url}/locomotion/walk_forward", json=body).status_code == 401
        r = client.post("/locomotion/walk_forward", json=body)
        assert r.status_code == 200, r.text
        walk = r.json()
        assert walk == direct.to_dict()  # steps, falls, distance, probabilities: the same walk
        assert walk["steps"] == len(walk["probabilities"]) <= 60 and walk["reached"]
        status = client.get("/status").json()
        assert (status["walks"], status["walk_steps"], status["calls"]) == (1, walk["steps"], 0)
        values = client.get("/locomotion/values", params={"seed": 3}).json()
        assert values == {"suite": "friction", "seed": 3, "values": direct_skill.values(seed=3)}
        # the schema refuses what the skill would: an unknown suite, a distance that is not positive, a seed
        # the simulator cannot take, a step cap of 0 or past a life (one walk cannot hold the lock for long)
        for field, body_bad in [
            ("suite", {"meters": 1.0, "suite": "ice"}),
            ("meters", {"meters": 0}),
            ("seed", {"meters": 1.0, "seed": -1}),
            ("seed", {"meters": 1.0, "seed": 2**64}),
            ("max_steps", {"meters": 1.0, "max_steps": 0}),
            ("max_steps", {"meters": 1.0, "max_steps": 10_001}),
        ]:
            bad = client.post("/locomotion/walk_forward", json=body_bad)
            assert bad.status_code == 422 and bad.json()["error"] == "InvalidRequest", body_bad
            assert bad.json()["problems"][0].startswith(f"body.{field}:"), bad.json()
        for params in ({"seed": -1}, {"seed": 2**64}, {"suite": "ice"}):
            assert client.get("/locomotion/values", params=params).status_code == 422, params
        # the quadruped shares the robot lock: a walk while another command runs is refused with 409
        release = threading.Event()
        holder = threading.Thread(target=lambda: service.exclusive("hold", lambda: release.wait(30)))
        holder.start()
        deadline = time.monotonic() + 20
        while not client.get("/status").json()["busy"]:
            assert time.monotonic() < deadline, "the holding command never started"
            time.sleep(0.005)
        busy = client.post("/locomotion/walk_forward", json=body)
        release.set()
        holder.join()
        assert busy.status_code == 409 and "busy with 'hold'" in busy.json()["detail"]
    assert service._session is None  # locomotion never built the tabletop session
