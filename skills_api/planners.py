"""Planners: turn a task description into a program for the skill API, behind one interface, chosen by name.

- ``stub`` (the default): offline and deterministic; maps task descriptions to programs by rules
  (:mod:`skills_api.tasks`); its pour names the cup's side with room where the backend follows named sides.
- ``human``: an interactive REPL that shows the API and the scene; the person types the program.
- ``openai``: any OpenAI-compatible chat-completions endpoint, configured by the environment variables
  ``STEER_OPENAI_BASE_URL`` (e.g. ``http://127.0.0.1:8000/v1``), ``STEER_OPENAI_MODEL`` and
  ``STEER_OPENAI_API_KEY`` (optional for local servers). It sends the system prompt generated from the API,
  the task, the scene and optionally the scene image, and extracts the code from the reply. Its system prompt
  also lists the quadruped's locomotion API (:func:`skills_api.locomotion.locomotion_api_description`).

Example::

    planner = make_planner("stub")
    plan = planner.plan(PlanContext(task="pour the balls into the bowl", objects=[...], api=api_description()))
    print(plan.program)
"""

from __future__ import annotations

import json
import os
import re
import sys
import urllib.error
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, Any, Protocol

from skills_api.errors import PlannerError
from skills_api.tasks import TaskSpec, parse_task

PLANNER_NAMES: tuple[str, ...] = ("stub", "human", "openai")


@dataclass
class PlanContext:
    """What a planner sees.

    Attributes:
        task: the task in plain English.
        objects: scene objects as dicts (``name``, ``kind``, ``position``, ``upright``, ``lying``...).
        api: the API description (:func:`skills_api.session.api_description`).
        image_png: the scene image as PNG bytes, if the planner should see it.
        named_sides: whether the backend follows ``grasp(obj, "side", side=...)``
            (:meth:`skills_api.session.Session.names_sides`); the stub planner then names the side of its
            pour's grasp (the object's ``side_room``).
        carries_over: whether the backend can ``move(obj, over)``
            (:meth:`skills_api.session.Session.carries_over`); the stub planner's pour into a bowl then carries
            the cup over it first, else tips it where it was lifted.
    """

    task: str
    objects: list[dict[str, Any]]
    api: list[dict[str, Any]] = field(default_factory=list)
    image_png: bytes | None = None
    named_sides: bool = False
    carries_over: bool = True


@dataclass
class Plan:
    """A planner's answer: the program, which planner made it, and the raw reply (for LLM planners)."""

    program: str
    planner: str
    raw_reply: str | None = None
    spec: TaskSpec | None = None


class Planner(Protocol):
    """Anything with a ``name`` and ``plan(context) -> Plan``."""

    name: str

    def plan(self, context: PlanContext) -> Plan: ...


# ---------------------------------------------------------------------------------------------------------
def _q(s: str) -> str:
    return json.dumps(s)


def program_for(
    spec: TaskSpec, kinds: dict[str, str], sides: dict[str, str | None] | None = None, carry: bool = True
) -> str:
    """The stub planner's program for a parsed task, every part in order (``kinds``: object name -> kind;
    ``sides``: per object, the side to name in a pour's grasp, or None for the plain "side"; ``carry``: a
    pour into a bowl carries the cup over it first, else it is tipped where it was lifted)."""
    lines = [f"# task: {spec.text or spec.kind}"]
    for i, part in enumerate(spec.parts, 1):
        if len(spec.parts) > 1:
            lines.append(
                f"# part {i}: {part.kind.replace('_', ' ')} {part.obj}"
                + (f", {part.obj2}" if part.obj2 else "")
            )
        lines += _part_program(part, kinds, (sides or {}).get(part.obj), carry)
    return "\n".join(lines) + "\n"


def _part_program(spec: TaskSpec, kinds: dict[str, str], pour_side: str | None, carry: bool) -> list[str]:
    from sim_scenes.objects import default_grasp

    o = _q(spec.obj)
    kind = kinds.get(spec.obj, "")
    grip = _q(default_grasp(kind))
    lines: list[str] = []
    if spec.kind == "pour":
        side = f", side={_q(pour_side)}" if pour_side else ""
        into = spec.obj2 if carry else None
        lines += [
            f'grasp({o}, "side"{side})',
            f"lift({o})",
            *([f"move({o}, over={_q(into)})"] if into else []),
            f'reorient({o}, "horizontal")',
            f'reorient({o}, "vertical")',
            # set down beside the bowl: straight down from over it, the cup would land on its rim
            f"place({o}, near={_q(into)})" if into else f"place({o})",
        ]
    elif spec.kind == "pick":
        lines += [f"grasp({o}, {grip})", f"lift({o})"]
    elif spec.kind == "knock_over":
        lines += [f'grasp({o}, "side")', f'reorient({o}, "horizontal")', f"place({o})"]
    elif spec.kind == "place_upright":
        lines += [f'grasp({o}, "top-down")', f'reorient({o}, "vertical")', f"place({o})"]
    elif spec.kind == "move_near":
        lines += [f"grasp({o}, {grip})", f"lift({o})", f"place({o}, near={_q(spec.obj2 or '')})"]
    else:
        raise PlannerError(f"no stub program for task kind {spec.kind!r}")
    return lines


class StubPlanner:
    """Offline, deterministic rule-based planner: the same task text always gives the same program."""

    name = "stub"

    def plan(self, context: PlanContext) -> Plan:
        kinds = {o["name"]: o.get("kind", "") for o in context.objects}
        spec = parse_task(context.task, kinds)
        # where the backend follows a named side, say the one with room: a learned policy left to choose
        # sometimes comes in on a neighbour's side and stalls there (docs/experiments.md)
        rooms = {o["name"]: o.get("side_room") for o in context.objects}
        sides = rooms if context.named_sides else None
        return Plan(program_for(spec, kinds, sides, context.carries_over), self.name, spec=spec)


# ---------------------------------------------------------------------------------------------------------
class HumanPlanner:
    """An interactive REPL: shows the API and the scene, reads program lines until ``run`` (or EOF).

    Commands: ``:api`` shows the API, ``:scene`` the objects, ``:show`` the program so far, ``:undo`` drops
    the last line, ``:clear`` starts over, ``run`` (or an empty line after some code, or EOF) finishes, ``:quit``
    aborts. Each line is checked by the sandbox as it is typed, so mistakes are caught early.
    """

    name = "human"

    def __init__(self, stdin: IO[str] | None = None, stdout: IO[str] | None = None):
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stdout

    def _print(self, text: str = "") -> None:
        self.stdout.write(text + "\n")
        self.stdout.flush()

    def plan(self, context: PlanContext) -> Plan:
        from planner_prompts import render_api, render_scene
        from skills_api.errors import ProgramRejected
        from skills_api.sandbox import validate

        self._print(f"Task: {context.task}")
        self._print("API:\n" + render_api(context.api))
        self._print("Scene:\n" + render_scene(context.objects))
        self._print("Type the program one line at a time; 'run' to execute, ':help' for commands.")
        lines: list[str] = []
        while True:
            self.stdout.write("... " if lines and lines[-1].rstrip().endswith(":") else ">>> ")
            self.stdout.flush()
            raw = self.stdin.readline()
            if raw == "":
                break
            line = raw.rstrip("\n")
            cmd = line.strip()
            if cmd in ("run", ":run") or (cmd == "" and lines and not lines[-1].startswith((" ", "\t"))):
                break
            if cmd == "":
                continue
            if cmd in (":quit", ":q"):
                raise PlannerError("the human planner was aborted (:quit)")
            if cmd == ":api":
                self._print(render_api(context.api))
            elif cmd == ":scene":
                self._print(render_scene(context.objects))
            elif cmd == ":show":
                self._print("\n".join(lines) or "(empty)")
            elif cmd == ":undo":
                if lines:
                    lines.pop()
            elif cmd == ":clear":
                lines = []
            elif cmd == ":help":
                self._print(self.__doc__ or "")
            else:
                lines.append(line)
                try:
                    validate("\n".join(lines) + ("\n    pass" if line.rstrip().endswith(":") else ""))
                except ProgramRejected as err:
                    if "syntax error" not in str(err):
                        self._print(str(err))
                        lines.pop()
        if not lines:
            raise PlannerError(
                'the human planner got no program (type calls such as grasp("pink cup", "side"))'
            )
        return Plan("\n".join(lines) + "\n", self.name)


# ---------------------------------------------------------------------------------------------------------
_FENCE = re.compile(r"```[ \t]*([A-Za-z0-9_+-]*)[^\n]*\n(.*?)```", re.S)


def extract_code(reply: str) -> str:
    """The program in an LLM reply: the first ```python (or unlabeled) fenced block, else the whole reply.

    Raises :class:`PlannerError` when the reply is empty.
    """
    if not reply or not reply.strip():
        raise PlannerError("the planner's reply was empty; no program to run")
    blocks = _FENCE.findall(reply)
    for lang, body in blocks:
        if lang.lower() in ("python", "py", "python3"):
            return body.strip() + "\n"
    for lang, body in blocks:
        if lang == "":
            return body.strip() + "\n"
    if blocks:
        return blocks[0][1].strip() + "\n"
    return reply.strip() + "\n"


@dataclass
class OpenAIConfig:
    """An OpenAI-compatible endpoint.

    Attributes:
        base_url: API root including ``/v1`` (``STEER_OPENAI_BASE_URL``); ``/chat/completions`` is appended.
        model: model name (``STEER_OPENAI_MODEL``).
        api_key: bearer token (``STEER_OPENAI_API_KEY``; empty for local servers without auth).
        timeout_s: request timeout.
        temperature: sampling temperature (0 for repeatable plans).
        send_image: include the scene image in the request.
        max_tokens: reply length cap.
    """

    base_url: str
    model: str
    api_key: str = ""
    timeout_s: float = 120.0
    temperature: float = 0.0
    send_image: bool = False
    max_tokens: int = 1024

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None, **overrides: Any) -> OpenAIConfig:
        """Read ``STEER_OPENAI_BASE_URL``, ``STEER_OPENAI_MODEL`` and ``STEER_OPENAI_API_KEY``."""
        env = dict(os.environ if env is None else env)
        base = env.get("STEER_OPENAI_BASE_URL", "").strip()
        model = env.get("STEER_OPENAI_MODEL", "").strip()
        missing = [n for n, v in (("STEER_OPENAI_BASE_URL", base), ("STEER_OPENAI_MODEL", model)) if not v]
        if missing:
            raise PlannerError(
                f"the openai planner needs {' and '.join(missing)} set, e.g. "
                "STEER_OPENAI_BASE_URL=http://127.0.0.1:8000/v1 STEER_OPENAI_MODEL=my-model "
                "(STEER_OPENAI_API_KEY if the server needs one)"
            )
        if not base.startswith(("http://", "https://")):
            raise PlannerError(f"STEER_OPENAI_BASE_URL must start with http:// or https://, got {base!r}")
        return cls(
            base_url=base.rstrip("/"), model=model, api_key=env.get("STEER_OPENAI_API_KEY", ""), **overrides
        )


class OpenAIPlanner:
    """Code-writing planner over an OpenAI-compatible chat-completions endpoint (standard library HTTP).

    Args:
        config: the endpoint (default: from the environment).
        store: a :class:`planner_prompts.ProgramStore` whose successful programs are added as examples.
        examples: built-in examples (default: :func:`planner_prompts.load_examples`).
        locomotion_api: the quadruped's locomotion API listed in the system prompt after the tabletop API
            (default: :func:`skills_api.locomotion.locomotion_api_description`; ``[]`` leaves it out).
    """

    name = "openai"

    def __init__(
        self,
        config: OpenAIConfig | None = None,
        store: Any = None,
        examples: list[Any] | None = None,
        locomotion_api: list[dict[str, Any]] | None = None,
    ):
        from planner_prompts import load_examples
        from skills_api.locomotion import locomotion_api_description

        self.config = config or OpenAIConfig.from_env()
        self.store = store
        self.examples = load_examples() if examples is None else examples
        self.locomotion_api = locomotion_api_description() if locomotion_api is None else locomotion_api
        self.last_request: dict[str, Any] | None = None

    def system_prompt(self, api: list[dict[str, Any]]) -> str:
        from planner_prompts import render_system_prompt, select_examples

        examples = select_examples(self.examples, self.store)
        return render_system_prompt(api, examples, self.locomotion_api)

    def plan(self, context: PlanContext) -> Plan:
        from planner_prompts import build_messages, render_scene
        from skills_api.imaging import png_data_url

        image = png_data_url(context.image_png) if (self.config.send_image and context.image_png) else None
        messages = build_messages(
            self.system_prompt(context.api), context.task, render_scene(context.objects), image
        )
        body = {
            "model": self.config.model,
            "messages": messages,
            "temperature": self.config.temperature,
            "max_tokens": self.config.max_tokens,
        }
        self.last_request = body
        reply = self._post(body)
        return Plan(extract_code(reply), self.name, raw_reply=reply)

    def _post(self, body: dict[str, Any]) -> str:
        url = self.config.base_url + "/chat/completions"
        headers = {"Content-Type": "application/json"}
        if self.config.api_key:
            headers["Authorization"] = f"Bearer {self.config.api_key}"
        req = urllib.request.Request(url, json.dumps(body).encode(), headers, method="POST")
        try:
            with urllib.request.urlopen(req, timeout=self.config.timeout_s) as resp:
                data = json.loads(resp.read().decode())
        except urllib.error.HTTPError as err:
            detail = err.read().decode(errors="replace")[:500]
            raise PlannerError(f"{url} answered HTTP {err.code}: {detail}") from None
        except (urllib.error.URLError, TimeoutError, OSError) as err:
            raise PlannerError(
                f"cannot reach {url}: {err}; check STEER_OPENAI_BASE_URL and that the server runs"
            ) from None
        except json.JSONDecodeError:
            raise PlannerError(f"{url} did not answer JSON; is it an OpenAI-compatible endpoint?") from None
        try:
            content = data["choices"][0]["message"]["content"]
        except (KeyError, IndexError, TypeError):
            raise PlannerError(
                f"{url} answered without choices[0].message.content: {str(data)[:300]}"
            ) from None
        if isinstance(content, list):  # content parts
            content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
        return str(content or "")


# ---------------------------------------------------------------------------------------------------------
_FACTORIES: dict[str, Callable[..., Planner]] = {
    "stub": lambda **kw: StubPlanner(),
    "human": lambda **kw: HumanPlanner(kw.get("stdin"), kw.get("stdout")),
    "openai": lambda **kw: OpenAIPlanner(
        kw.get("config"), kw.get("store"), kw.get("examples"), kw.get("locomotion_api")
    ),
}


def make_planner(name: str = "stub", **kwargs: Any) -> Planner:
    """A planner by name (``stub``, ``human``, ``openai``); keyword arguments go to its constructor."""
    if name not in _FACTORIES:
        raise PlannerError(f"unknown planner {name!r}; valid: {', '.join(PLANNER_NAMES)}")
    return _FACTORIES[name](**kwargs)
