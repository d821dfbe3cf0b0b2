"""Planners: the stub on several phrasings of each task, the human REPL, and the openai planner against a
local test-double server speaking the chat-completions protocol."""

from __future__ import annotations

import io
import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from skills_api import (
    OpenAIConfig,
    PlanContext,
    PlannerError,
    api_description,
    extract_code,
    make_planner,
    parse_task,
    validate,
)

KINDS = {"pink cup": "cup", "blue bowl": "bowl", "red can": "can", "green block": "block"}
OBJECTS = [{"name": n, "kind": k, "position": (0.0, 0.0, 0.85), "upright": True} for n, k in KINDS.items()]
POUR_TASK = "pour the balls from the pink cup into the bowl"
POUR = [
    'grasp("pink cup", "side")',
    'lift("pink cup")',
    'move("pink cup", over="blue bowl")',
    'reorient("pink cup", "horizontal")',
    'reorient("pink cup", "vertical")',
    'place("pink cup", near="blue bowl")',
]
#: Poured out where it was lifted when no bowl is named: no carry, set down where it is.
POUR_OUT = [POUR[0], POUR[1], POUR[3], POUR[4], 'place("pink cup")']

PHRASINGS = {
    ("pour", "pink cup"): [
        "pour the balls from the pink cup into the bowl",
        "Pour the balls out of the cup.",
        "empty the pink cup into the blue bowl",
        "dump the balls from the cup",
    ],
    ("pick", "red can"): ["pick up the red can", "pick red can", "grab the can", "lift the red can"],
    ("knock_over", "red can"): [
        "knock the red can over",
        "knock over the can",
        "tip the red can over",
        "topple the can",
    ],
    ("place_upright", "red can"): [
        "place the red can upright",
        "stand the can up",
        "set the red can upright",
    ],
    ("move_near", "red can"): [
        "move the red can near the blue bowl",
        "put the can next to the bowl",
        "bring the red can close to the blue bowl",
        "place the can beside the bowl",
    ],
}


def _plan(task: str) -> str:
    return make_planner("stub").plan(PlanContext(task, OBJECTS, api_description())).program


@pytest.mark.parametrize(
    ("kind", "obj", "text"), [(k, o, t) for (k, o), texts in PHRASINGS.items() for t in texts]
)
def test_stub_parses_phrasings(kind: str, obj: str, text: str) -> None:
    spec = parse_task(text, KINDS)
    assert (spec.kind, spec.obj) == (kind, obj)
    if kind == "move_near":
        assert spec.obj2 == "blue bowl"
    program = _plan(text)
    validate(program)
    assert program == _plan(text)  # deterministic


def test_stub_pour_carries_the_cup_over_the_bowl_it_is_poured_into() -> None:
    for text in PHRASINGS[("pour", "pink cup")]:
        body = [ln for ln in _plan(text).splitlines() if not ln.startswith("#")]
        assert body == (POUR if "bowl" in text else POUR_OUT), text


def test_stub_pour_names_the_side_with_room_only_where_the_backend_follows_it() -> None:
    """``named_sides``: the pour's grasp names the cup's ``side_room``; without it, or without a side_room,
    the plain "side" (a checkpoint trained before named sides would refuse the named one)."""
    objs = [o | ({"side_room": "left"} if o["name"] == "pink cup" else {}) for o in OBJECTS]
    stub = make_planner("stub")
    named = stub.plan(PlanContext(POUR_TASK, objs, api_description(), named_sides=True)).program
    assert 'grasp("pink cup", "side", side="left")' in named.splitlines()
    assert [ln for ln in named.splitlines() if not ln.startswith("#")][1:] == POUR[1:]
    validate(named)
    for ctx in (
        PlanContext(POUR_TASK, objs, api_description()),
        PlanContext(POUR_TASK, OBJECTS, [], named_sides=True),
    ):
        assert [ln for ln in stub.plan(ctx).program.splitlines() if not ln.startswith("#")] == POUR


def test_stub_programs_per_kind() -> None:
    assert 'reorient("red can", "horizontal")' in _plan("knock the red can over")
    assert 'grasp("red can", "top-down")' in _plan("place the red can upright")
    assert 'place("red can", near="blue bowl")' in _plan("move the red can near the blue bowl")
    assert 'grasp("green block", "top-down")' in _plan("pick up the green block")


def test_stub_errors_name_the_fix() -> None:
    with pytest.raises(PlannerError, match="knows tasks like"):
        _plan("sing a song")
    with pytest.raises(PlannerError, match="objects in the scene: 'pink cup'"):
        _plan("pick up the kettle")
    kinds = dict(KINDS, **{"yellow block": "block"})
    with pytest.raises(PlannerError, match="ambiguous"):
        parse_task("pick up the block", kinds)
    with pytest.raises(PlannerError, match="valid: stub, human, openai"):
        make_planner("gpt")


def test_extract_code_from_fences() -> None:
    assert extract_code("Here:\n```python\nlift('a')\n```\nDone.") == "lift('a')\n"
    assert extract_code("```\nlift('a')\n```") == "lift('a')\n"
    assert extract_code("```text\nno\n```\n```py\nlift('b')\n```") == "lift('b')\n"
    assert extract_code("lift('c')") == "lift('c')\n"
    with pytest.raises(PlannerError, match="empty"):
        extract_code("  ")


def test_human_repl_shows_api_and_scene_and_rejects_bad_lines() -> None:
    typed = 'import os\ngrasp("pink cup", "side")\n:scene\nlift("pink cup")\nrun\n'
    out = io.StringIO()
    plan = make_planner("human", stdin=io.StringIO(typed), stdout=out).plan(
        PlanContext("pick up the cup", OBJECTS, api_description())
    )
    assert plan.program == 'grasp("pink cup", "side")\nlift("pink cup")\n'
    text = out.getvalue()
    assert "grasp(obj: str, approach: str = 'top-down', side: str | None = None)" in text
    assert "'pink cup' (cup)" in text
    assert "imports are not allowed" in text
    with pytest.raises(PlannerError, match="no program"):
        make_planner("human", stdin=io.StringIO(""), stdout=io.StringIO()).plan(PlanContext("x", OBJECTS, []))


class _ChatCompletionsDouble(BaseHTTPRequestHandler):
    """Test double of an OpenAI-compatible server: records requests, answers a canned fenced program."""

    requests: list[dict] = []
    reply = "Sure.\n```python\n" + "\n".join(POUR) + "\n```\n"

    def do_POST(self) -> None:  # noqa: N802 (http.server API)
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        type(self).requests.append(
            {"path": self.path, "auth": self.headers.get("Authorization"), "body": body}
        )
        if self.headers.get("Authorization") != "Bearer sk-test":
            self.send_response(401)
            self.end_headers()
            self.wfile.write(b'{"error": "bad key"}')
            return
        data = json.dumps(
            {
                "id": "x",
                "object": "chat.completion",
                "choices": [{"index": 0, "message": {"role": "assistant", "content": self.reply}}],
            }
        ).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args) -> None:
        pass


@pytest.fixture(scope="module")
def chat_server():
    server = ThreadingHTTPServer(("127.0.0.1", 0), _ChatCompletionsDouble)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/v1"
    server.shutdown()


def test_openai_planner_against_local_double(chat_server: str, tmp_path) -> None:
    from planner_prompts import ProgramStore

    env = {
        "STEER_OPENAI_BASE_URL": chat_server,
        "STEER_OPENAI_MODEL": "test-model",
        "STEER_OPENAI_API_KEY": "sk-test",
    }
    store = ProgramStore(tmp_path / "store.jsonl")
    store.add("pour the cup", "\n".join(POUR))
    config = OpenAIConfig.from_env(env, send_image=True)
    planner = make_planner("openai", config=config, store=store)
    plan = planner.plan(
        PlanContext("pour the balls into the bowl", OBJECTS, api_description(), image_png=b"\x89PNG")
    )
    assert plan.program.splitlines() == POUR and plan.planner == "openai"
    req = _ChatCompletionsDouble.requests[-1]
    assert req["path"] == "/v1/chat/completions" and req["auth"] == "Bearer sk-test"
    body = req["body"]
    assert body["model"] == "test-model"
    system, user = body["messages"]
    assert system["role"] == "system"
    assert "reorient(obj: str, to: str) -> CallResult" in system["content"]
    assert (
        "walk_forward(meters: float, seed: int = 0, max_steps: int = 2000) -> WalkResult" in system["content"]
    )
    assert "Task: pour the cup" in system["content"]  # the stored success is fed back
    assert user["content"][0]["text"].startswith("Task: pour the balls into the bowl")
    assert user["content"][1]["image_url"]["url"].startswith("data:image/png;base64,")


def test_openai_planner_errors(chat_server: str) -> None:
    with pytest.raises(PlannerError, match="STEER_OPENAI_BASE_URL and STEER_OPENAI_MODEL"):
        OpenAIConfig.from_env({})
    bad = OpenAIConfig(base_url=chat_server, model="m", api_key="wrong")
    with pytest.raises(PlannerError, match="HTTP 401"):
        make_planner("openai", config=bad).plan(PlanContext("pour", OBJECTS, api_description()))
    down = OpenAIConfig(base_url="http://127.0.0.1:9/v1", model="m", timeout_s=2)
    with pytest.raises(PlannerError, match="cannot reach"):
        make_planner("openai", config=down).plan(PlanContext("pour", OBJECTS, api_description()))


def test_stub_pour_tips_where_lifted_for_a_backend_that_cannot_move_over() -> None:
    ctx = PlanContext(POUR_TASK, OBJECTS, api_description(), carries_over=False)
    body = [ln for ln in make_planner("stub").plan(ctx).program.splitlines() if not ln.startswith("#")]
    assert body == POUR_OUT
