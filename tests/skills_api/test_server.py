"""``steer serve``'s app over real HTTP: a uvicorn server on 127.0.0.1 with the real tabletop session."""

from __future__ import annotations

import threading
import time

import httpx
import pytest

from skills_api import Session, SessionConfig, SkillsApiError
from skills_api.server import BackgroundServer, check_bind, create_app, serve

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


UNAUTHORIZED = {
    "error": "Unauthorized",
    "detail": "missing or wrong token: send 'Authorization: Bearer <token>'",
    "problems": None,
}
IDLE_STATUS = {
    "busy": False,
    "command": None,
    "busy_for_s": None,
    "calls": 0,
    "total_steps": 0,
    "recording": False,
    "last_error": None,
    "walks": 0,
    "walk_steps": 0,
}
PUBLIC_PATHS = ("/health", "/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc")


def _no_session() -> Session:
    raise AssertionError("the tabletop session was built: a request got past the token check")


@pytest.fixture(scope="module")
def bare_url():
    """A token-protected app over real HTTP whose session must never be built (no simulation needed)."""
    with BackgroundServer(create_app(_no_session, token=TOKEN)) as url:
        yield url


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "::1"])
def test_loopback_binds_without_a_token(host: str) -> None:
    check_bind(host, None)
    check_bind(host, "")


# Only these three names count as loopback: anything else (all interfaces, a LAN address, another 127.x
# address, a hostname) needs a token.
@pytest.mark.parametrize("host", ["0.0.0.0", "", "::", "192.168.1.10", "127.0.0.2", "example.org"])
def test_other_binds_need_a_token(host: str) -> None:
    for token in (None, ""):
        with pytest.raises(SkillsApiError) as info:
            check_bind(host, token)
        assert str(info.value) == (
            f"binding {host!r} exposes the robot to the network; pass --token TOKEN (or set STEER_TOKEN), "
            "or bind 127.0.0.1"
        )
    check_bind(host, "secret")


def test_servers_bind_loopback_by_default_and_check_the_bind_first(monkeypatch) -> None:
    import uvicorn

    runs: list[dict] = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: runs.append(kw))
    app = create_app(_no_session)
    with pytest.raises(SkillsApiError, match="exposes the robot"):
        serve(app, host="0.0.0.0")
    with pytest.raises(SkillsApiError, match="exposes the robot"):
        BackgroundServer(app, host="0.0.0.0")
    assert runs == []
    serve(app)
    serve(app, host="0.0.0.0", port=9000, token="secret")
    assert runs == [
        {"host": "127.0.0.1", "port": 8765, "log_level": "info"},
        {"host": "0.0.0.0", "port": 9000, "log_level": "info"},
    ]
    assert BackgroundServer(app).config.host == "127.0.0.1"


def test_every_endpoint_but_health_and_the_docs_needs_the_token(bare_url: str) -> None:
    paths = httpx.get(f"{bare_url}/openapi.json").json()["paths"]
    gets = {"/health", "/status", "/scene", "/scene/image", "/locomotion/values"}
    posts = {"/reset", "/grasp", "/lift", "/reorient", "/move", "/place", "/validate", "/program", "/task"}
    posts |= {"/recording/start", "/recording/stop", "/locomotion/walk_forward"}
    assert {(p, m) for p, ms in paths.items() for m in ms} == {(p, "get") for p in gets} | {
        (p, "post") for p in posts
    }
    for path, methods in paths.items():
        for method in methods:
            r = httpx.request(method, f"{bare_url}{path}", json={})
            if path == "/health":
                assert (r.status_code, r.json()) == (200, {"ok": True})
            else:  # refused before the body is validated and before the session is built
                assert (r.status_code, r.json()) == (401, UNAUTHORIZED), (method, path)
    for path in PUBLIC_PATHS:
        assert httpx.get(f"{bare_url}{path}").status_code == 200, path


@pytest.mark.parametrize(
    ("headers", "params", "status"),
    [
        ({"Authorization": f"Bearer {TOKEN}"}, {}, 200),
        ({}, {}, 401),
        ({"Authorization": ""}, {}, 401),
        ({"Authorization": "Bearer"}, {}, 401),
        ({"Authorization": "Bearer wrong"}, {}, 401),
        ({"Authorization": f"Bearer {TOKEN[:-1]}"}, {}, 401),  # a prefix of the token
        ({"Authorization": f"Bearer {TOKEN}x"}, {}, 401),  # the token and more
        ({"Authorization": f"Bearer {TOKEN.upper()}"}, {}, 401),
        ({"Authorization": TOKEN}, {}, 401),  # no scheme
        ({"Authorization": f"bearer {TOKEN}"}, {}, 401),  # the scheme is compared exactly
        ({"Authorization": f"Bearer  {TOKEN}"}, {}, 401),
        ({"Authorization": f"Basic {TOKEN}"}, {}, 401),
        ({"X-Token": TOKEN}, {}, 401),  # the right token in the wrong header
        ({"Token": f"Bearer {TOKEN}"}, {}, 401),
        ({"Cookie": f"Authorization=Bearer {TOKEN}"}, {}, 401),
        ({}, {"token": TOKEN, "authorization": f"Bearer {TOKEN}"}, 401),  # or in the query
    ],
)
def test_token_check_boundaries(bare_url: str, headers: dict, params: dict, status: int) -> None:
    r = httpx.get(f"{bare_url}/status", headers=headers, params=params)
    assert (r.status_code, r.json()) == (status, IDLE_STATUS if status == 200 else UNAUTHORIZED)
    r = httpx.post(f"{bare_url}/validate", headers=headers, params=params, json={"source": "import os"})
    expected = {
        "ok": False,
        "problems": ["line 1: imports are not allowed: the API functions are already available"],
    }
    assert (r.status_code, r.json()) == (status, expected if status == 200 else UNAUTHORIZED)


def test_without_a_token_nothing_is_asked() -> None:
    with BackgroundServer(create_app(_no_session)) as url:
        for headers in ({}, {"Authorization": "Bearer anything"}):
            r = httpx.get(f"{url}/status", headers=headers)
            assert (r.status_code, r.json()) == (200, IDLE_STATUS)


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
    # every operation documents the one error body for each refusal it can give, the 422 included
    for path, ops in schema["paths"].items():
        for op in ops.values():
            for code in ("400", "401", "409", "422", "503"):
                ref = op["responses"][code]["content"]["application/json"]["schema"]["$ref"]
                assert ref == "#/components/schemas/ErrorModel", (path, code)
    assert "HTTPValidationError" not in schema["components"]["schemas"]
    assert server.get("/health").json() == {"ok": True}
    assert server.base_url.host == "127.0.0.1"
    anon = httpx.get(f"{server.base_url}/scene")
    assert (anon.status_code, anon.json()) == (401, UNAUTHORIZED)
    wrong = httpx.get(f"{server.base_url}/scene", headers={"Authorization": "Bearer nope"})
    assert (wrong.status_code, wrong.json()) == (401, UNAUTHORIZED)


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
    lift = server.post("/lift", json={"object": "red can"})
    if call["success"]:
        assert lift.json()["instruction"] == "lift the red can" and lift.json()["index"] == 1
    else:  # the grasp was cut off by the 300-step limit: lifting an empty hand is refused before it moves
        assert lift.status_code == 400 and "the red can is not held" in lift.json()["detail"]
    stop = server.post("/recording/stop", json={"success": call["success"]}).json()
    assert stop["manifest"].endswith("http-grasp/manifest.json")
    status = server.get("/status").json()
    calls = 2 if call["success"] else 1
    assert status["busy"] is False and status["calls"] == calls and status["recording"] is False


def test_program_runs_through_the_sandbox(server: httpx.Client) -> None:
    server.post("/reset", json={"seed": 0})
    r = server.post(
        "/program",
        json={"source": 'x = objects()\nprint(len(x), x[0].name)\ngrasp("red can", "side")\nlift("red can")'},
    )
    body = r.json()
    assert r.status_code == 200
    assert body["output"] == ["4 pink cup"]
    assert body["calls"][0]["instruction"] == "grasp the red can from the side"
    assert body["calls"][0]["line"] == 3
    # a call whose precondition fails stops the program on its line, naming the state
    r = server.post("/program", json={"source": 'x = 1\nplace("pink cup", near="blue bowl")'})
    assert r.status_code == 200 and r.json()["calls"] == []
    assert r.json()["error"].startswith("line 2: InvalidCall: the pink cup is not held")


def test_bad_inputs_are_4xx_with_the_error_body(server: httpx.Client) -> None:
    """Each of these answered 500 (or 200) before: bad seeds, unknown names, a path as a camera, recording
    names the old pattern let through, a second recording, a rollout that would be overwritten."""

    def refused(r: httpx.Response, status: int, error: str, fragment: str = "") -> None:
        body = r.json()
        assert (r.status_code, body["error"]) == (status, error), body
        assert fragment in body["detail"], body["detail"]

    refused(server.post("/reset", json={"seed": -1}), 422, "InvalidRequest", "seed: Input should be greater")
    refused(server.post("/reset", json={"lying": ["unicorn"]}), 400, "UnknownObjectError", "'pink cup'")
    path = server.get("/scene/image", params={"camera": "../../etc/passwd"})
    refused(path, 422, "InvalidRequest", "camera: Input should be 'frontview', 'birdview', 'agentview'")
    refused(server.get("/scene/image", params={"size": 8}), 422, "InvalidRequest", "size: Input should be")
    refused(server.post("/reset", json={"seed": False}), 422, "InvalidRequest", "seed: Input should be")
    refused(server.post("/task", json={"task": "pick up the red can", "record": 0}), 422, "InvalidRequest")
    not_json = server.post("/lift", content=b"{not json", headers={"Content-Type": "application/json"})
    refused(not_json, 422, "InvalidRequest", "JSON")
    refused(server.get("/no/such/path"), 404, "NotFound")
    for name in ("...", "rollout\n", "a" * 101, ""):
        refused(server.post("/recording/start", json={"name": name}), 422, "InvalidName", "not only dots")
    server.post("/reset", json={"seed": 0})
    assert server.post("/recording/start", json={"name": "twice"}).status_code == 200
    refused(
        server.post("/recording/start", json={"name": "other"}), 409, "AlreadyRecording", "/recording/stop"
    )
    server.post("/recording/stop", json={"success": None})
    refused(server.post("/recording/start", json={"name": "twice"}), 409, "RecordingExists", "'twice' exists")


def test_huge_strings_are_refused_before_work_and_never_echoed(server: httpx.Client) -> None:
    huge = "x" * 5_000_000
    for route, body in (
        ("/grasp", {"object": huge}),
        ("/task", {"task": huge}),
        ("/program", {"source": "print(1)", "task": huge}),
    ):
        r = server.post(route, json=body)
        assert r.status_code == 422 and r.json()["error"] == "InvalidRequest", route
        assert len(r.content) < 2000, route
    long_name = "y" * 100  # at the limit: accepted by the schema, refused as unknown, echoed in full
    r = server.post("/grasp", json={"object": long_name})
    assert r.status_code == 400 and long_name in r.json()["detail"]
    assert len(server.get("/status").json()["last_error"]) <= 300


def test_a_token_less_server_answers_only_its_loopback_names() -> None:
    """DNS rebinding: a page on evil.example resolved to 127.0.0.1 sends ``Host: evil.example``."""
    with BackgroundServer(create_app(_no_session)) as url:
        port = url.rsplit(":", 1)[1]
        for host, status in (
            (f"127.0.0.1:{port}", 200),
            (f"localhost:{port}", 200),
            (f"[::1]:{port}", 200),
            ("localhost", 200),
            (f"evil.example:{port}", 400),
            ("127.0.0.1.evil.example", 400),
            ("", 400),
        ):
            r = httpx.get(f"{url}/health", headers={"Host": host})
            assert r.status_code == status, host
            if status == 400:
                assert r.json()["error"] == "UntrustedHost" and "127.0.0.1" in r.json()["detail"]
    # with a token, or with hosts named, the names are the caller's to choose
    with BackgroundServer(create_app(_no_session, token=TOKEN)) as url:
        assert httpx.get(f"{url}/health", headers={"Host": "robot.lab"}).status_code == 200
    with BackgroundServer(create_app(_no_session, allowed_hosts=("robot.lab",))) as url:
        assert httpx.get(f"{url}/health", headers={"Host": "robot.lab:80"}).status_code == 200
        assert httpx.get(f"{url}/health").status_code == 400
