"""``steer serve``'s app over real HTTP: a uvicorn server on 127.0.0.1 with the real tabletop session."""

from __future__ import annotations

import threading
import time

import httpx
import pytest

from skills_api import Session, SessionConfig, SkillsApiError
from skills_api.server import BackgroundServer, check_bind, create_app

TOKEN = "test-token"
SERVICE: dict = {}  # the server's RobotService, so a test can hold the robot lock deterministically


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from sim_scenes.tabletop import TabletopEnv, scene_config

    env = TabletopEnv(scene_config("tabletop"))
    session = Session(SessionConfig(backend="reference", max_steps_per_call=300), env=env)
    app = create_app(session, token=TOKEN, record_dir=tmp_path_factory.mktemp("rec"))
    SERVICE["service"] = app.state.service
    with (
        BackgroundServer(app) as url,
        httpx.Client(base_url=url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=120) as client,
    ):
        yield client
    env.close()


def test_bind_rules() -> None:
    check_bind("127.0.0.1", None)
    with pytest.raises(SkillsApiError, match="--token"):
        check_bind("0.0.0.0", None)
    check_bind("0.0.0.0", "secret")


def test_openapi_schema_and_auth(server: httpx.Client) -> None:
    schema = server.get("/openapi.json").json()
    for path in (
        "/scene",
        "/grasp",
        "/lift",
        "/reorient",
        "/place",
        "/program",
        "/task",
        "/status",
        "/recording/start",
    ):
        assert path in schema["paths"], path
    assert "GraspRequest" in schema["components"]["schemas"]
    # Each primitive endpoint documents itself with the Session method's docstring.
    assert "approach" in schema["paths"]["/grasp"]["post"]["description"]
    assert "typed result" in schema["paths"]["/place"]["post"]["description"]
    assert server.get("/health").json() == {"ok": True}
    anon = httpx.get(f"{server.base_url}/scene")
    assert anon.status_code == 401 and "Bearer" in anon.json()["detail"]
    wrong = httpx.get(f"{server.base_url}/scene", headers={"Authorization": "Bearer nope"})
    assert wrong.status_code == 401


def test_scene_reset_and_errors(server: httpx.Client) -> None:
    scene = server.post("/reset", json={"seed": 0}).json()
    assert [o["name"] for o in scene["objects"]] == ["pink cup", "blue bowl", "red can", "green block"]
    assert scene["backend"] == "reference" and scene["total_steps"] == 0
    rooms = {o["name"]: o["side_room"] for o in scene["objects"]}
    assert rooms["pink cup"] in ("left", "right") and rooms["blue bowl"] is None
    r = server.post("/grasp", json={"object": "kettle", "approach": "side"})
    assert (
        r.status_code == 400
        and r.json()["error"] == "UnknownObjectError"
        and "'pink cup'" in r.json()["detail"]
    )
    r = server.post("/grasp", json={"object": "pink cup", "approach": "sideways"})
    assert r.status_code == 400 and "'top-down', 'side', 'diagonal'" in r.json()["detail"]
    r = server.post("/program", json={"source": "import os"})
    assert r.status_code == 400 and r.json()["error"] == "ProgramRejected"
    assert r.json()["problems"] == [
        "line 1: imports are not allowed: the API functions are already available"
    ]
    assert server.post("/validate", json={"source": 'lift("pink cup")'}).json() == {
        "ok": True,
        "problems": [],
    }
    png = server.get("/scene/image", params={"size": 64})
    assert png.status_code == 200 and png.content[:4] == b"\x89PNG"


def test_primitive_call_lock_and_recording(server: httpx.Client) -> None:
    server.post("/reset", json={"seed": 1})
    assert server.post("/recording/start", json={"name": "../x"}).status_code == 422
    assert server.post("/recording/start", json={"name": "http-grasp", "task": "pick up the red can"}).json()[
        "recording"
    ]
    # Hold the robot with a command that runs until released, then try a second one over HTTP.
    release = threading.Event()
    service = SERVICE["service"]
    holder = threading.Thread(target=lambda: service.run("grasp red can", lambda s: release.wait(30)))
    holder.start()
    deadline = time.monotonic() + 20
    while not server.get("/status").json()["busy"]:
        assert time.monotonic() < deadline, "the holding command never started"
        time.sleep(0.005)
    busy = server.post("/lift", json={"object": "red can"})
    assert busy.status_code == 409 and "busy with 'grasp red can'" in busy.json()["detail"]
    assert server.get("/scene").status_code == 409
    release.set()
    holder.join()
    results = {"grasp": server.post("/grasp", json={"object": "red can", "approach": "side"})}
    call = results["grasp"].json()
    assert results["grasp"].status_code == 200
    assert call["instruction"] == "grasp the red can from the side" and call["steps"] > 0
    assert call["state"]["name"] == "red can"
    lift = server.post("/lift", json={"object": "red can"}).json()
    assert lift["instruction"] == "lift the red can" and lift["index"] == 1
    stop = server.post("/recording/stop", json={"success": lift["success"]}).json()
    assert stop["manifest"].endswith("http-grasp/manifest.json")
    status = server.get("/status").json()
    assert status["busy"] is False and status["calls"] == 2 and status["recording"] is False


def test_program_runs_through_the_sandbox(server: httpx.Client) -> None:
    server.post("/reset", json={"seed": 0})
    r = server.post(
        "/program",
        json={"source": 'x = objects()\nprint(len(x), x[0].name)\nplace("pink cup", near="blue bowl")'},
    )
    body = r.json()
    assert r.status_code == 200
    assert body["output"] == ["4 pink cup"]
    assert body["calls"][0]["instruction"] == "place the pink cup near the blue bowl"
    assert body["calls"][0]["line"] == 3
