"""The skill API over HTTP (``steer serve``): FastAPI + uvicorn, pydantic models, an OpenAPI schema.

Endpoints (JSON; the schema is at ``/openapi.json``, interactive docs at ``/docs``):

- ``GET /health``; ``GET /status`` (busy?, current command, calls so far, steps, recording, quadruped walks
  and their steps; never blocks)
- ``GET /scene`` objects and state; ``GET /scene/image`` a PNG; ``POST /reset``
- ``POST /grasp``, ``/lift``, ``/reorient``, ``/place``: one primitive each, answering a ``CallResult``
- ``POST /validate`` check a program; ``POST /program`` run one through the sandbox; ``POST /task`` plan and
  run a task with the ``stub`` or ``openai`` planner
- ``POST /recording/start`` and ``/recording/stop``: record rollouts under the server's record directory
- ``POST /locomotion/walk_forward`` walk the quadruped with ROAM selection, answering a ``WalkResult``;
  ``GET /locomotion/values`` the behaviors' values (a feasibility signal). The suite's
  :class:`~skills_api.locomotion.LocomotionSkill` is built, and torch loaded, on the first locomotion call.

Safety: binds 127.0.0.1 by default; binding anywhere else requires a token, which clients then send as
``Authorization: Bearer <token>`` (401 otherwise). One command at a time per robot: a command that arrives
while another runs gets 409 with the running command's name (the quadruped shares the lock and the thread).
All simulation work happens on one worker thread (MuJoCo and its GL context stay on one thread).
"""

from __future__ import annotations

import contextlib
import re
import secrets
import threading
import time
from collections.abc import AsyncIterator, Callable
from concurrent.futures import ThreadPoolExecutor
from http import HTTPStatus
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, FastAPI, Header, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from skills_api.errors import (
    BackendUnavailable,
    ProgramRejected,
    SessionBusy,
    SkillsApiError,
)
from skills_api.locomotion import LocomotionSkill, WalkResult
from skills_api.session import Session
from skills_api.tasks import MAX_TASK_CHARS

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")


# --------------------------------------------------------------------------------------------------------
# Models


#: Longest object name (or other short word) the server accepts; a longer one, or a task over
#: :data:`skills_api.tasks.MAX_TASK_CHARS`, is a 422, never echoed.
MAX_NAME_CHARS = 100
Name = Annotated[str, Field(max_length=MAX_NAME_CHARS)]
TaskText = Annotated[str, Field(max_length=MAX_TASK_CHARS)]


class StrictRequest(BaseModel):
    """A request body read strictly: a number where text is due, ``false`` for a seed or ``0`` for a flag is
    refused (422), not converted."""

    model_config = ConfigDict(strict=True)


class ObjectModel(BaseModel):
    name: str
    kind: str
    position: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    upright: bool
    lying: bool
    held: bool
    in_workspace: bool
    side_room: str | None = Field(None, description="the side a side grasp has room to come from")


class SceneModel(BaseModel):
    objects: list[ObjectModel]
    seed: int | None
    total_steps: int
    backend: str


class CallResultModel(BaseModel):
    index: int
    primitive: str
    object: str
    arg: str | None
    instruction: str = Field(description="the exact instruction the policy received")
    success: bool = Field(description="success estimate from the simulator state")
    steps: int
    terminated: bool
    reason: str | None
    duration_s: float
    line: int | None
    state: ObjectModel
    eef_pos: tuple[float, float, float]
    gripper_closed: bool
    side: str | None = Field(None, description="the side a side grasp was told to come from")


class ResetRequest(StrictRequest):
    seed: int | None = Field(0, ge=0, le=2**32 - 1)
    lying: list[Name] = Field(default_factory=list, max_length=16, description="objects to lay on their side")


class GraspRequest(StrictRequest):
    object: Name = Field(examples=["pink cup"])
    approach: Name = Field("top-down", examples=["side"])
    side: Name | None = Field(None, examples=["left"])


class ObjectRequest(StrictRequest):
    object: Name = Field(examples=["pink cup"])


class ReorientRequest(StrictRequest):
    object: Name = Field(examples=["pink cup"])
    to: Name = Field(examples=["horizontal"])


class PlaceRequest(StrictRequest):
    object: Name = Field(examples=["pink cup"])
    near: Name | None = None


class MoveRequest(StrictRequest):
    object: Name = Field(examples=["pink cup"])
    over: Name = Field(examples=["blue bowl"])


class ProgramRequest(StrictRequest):
    source: str = Field(description="program text (checked by the sandbox before anything runs)")
    task: TaskText | None = Field(
        None, description="task description, for the success check and the recording"
    )
    stop_on_failure: bool = True


class ValidateResponse(BaseModel):
    ok: bool
    problems: list[str]


class ProgramResponse(BaseModel):
    completed: bool
    error: str | None
    calls: list[CallResultModel]
    output: list[str]
    success: bool
    duration_s: float


class TaskRequest(StrictRequest):
    task: TaskText = Field(examples=["pour the balls from the pink cup into the bowl"])
    planner: Name = Field("stub", description="stub or openai")
    seed: int | None = Field(0, ge=0, le=2**32 - 1)
    record: bool = False


class TaskResponse(BaseModel):
    task: str | None
    planner: str
    program: str
    success: bool
    completed: bool
    error: str | None
    calls: list[CallResultModel]
    steps: int
    duration_s: float
    record: str | None


class RecordingStart(StrictRequest):
    name: str = Field(
        description="rollout directory name under the server's record directory ([A-Za-z0-9_.-])"
    )
    task: TaskText | None = None


class RecordingStop(StrictRequest):
    success: bool | None = None


class RecordingResponse(BaseModel):
    recording: bool
    manifest: str | None = None


class StatusModel(BaseModel):
    busy: bool
    command: str | None
    busy_for_s: float | None
    calls: int
    total_steps: int
    recording: bool
    last_error: str | None
    walks: int = Field(
        0, description="locomotion walk_forward calls so far (the quadruped's, not in `calls`)"
    )
    walk_steps: int = Field(0, description="control steps the quadruped walked in all")


#: A seed as the simulators take it.
Seed = Annotated[int, Field(ge=0, le=2**32 - 1)]
SuiteName = Literal["stiffness", "friction"]


class WalkRequest(StrictRequest):
    meters: float = Field(examples=[1.0], gt=0, le=100, description="distance to walk forward (m)")
    seed: Seed = Field(0, description="scene seed of the fresh start (same seed, same walk)")
    # Capped so that one request cannot hold the robot lock indefinitely (10,000 steps is ROAM's single life).
    max_steps: int = Field(
        2000, ge=1, le=10_000, description="control steps (20 Hz) before giving up, at most 10000"
    )
    suite: SuiteName = Field("friction", description="ROAM suite")


class WalkResultModel(BaseModel):
    reached: bool = Field(description="covered `meters` within `max_steps`")
    steps: int
    falls: int
    distance: float = Field(description="metres covered along the walking direction")
    behaviors: list[str] = Field(description="behavior names, the columns of `probabilities`")
    probabilities: list[list[float]] = Field(description="per step, the selection softmax over the behaviors")
    chosen: list[int] = Field(description="per step, the index of the behavior that acted")


class LocomotionValuesModel(BaseModel):
    suite: str
    seed: int
    values: dict[str, float] = Field(description="behavior name -> value at the start of a walk from `seed`")


class ErrorModel(BaseModel):
    error: str
    detail: str
    problems: list[str] | None = None


# --------------------------------------------------------------------------------------------------------


class RobotService:
    """One robot session behind a lock and a single worker thread.

    Args:
        session_factory: builds the :class:`Session` (called once, on the worker thread).
        record_dir: where ``/recording/start`` and ``/task`` with ``record`` write rollouts.
        locomotion_factory: builds the quadruped's :class:`LocomotionSkill` of a suite (called once per suite,
            on the worker thread; default ``LocomotionSkill(suite)``).
    """

    def __init__(
        self,
        session_factory: Callable[[], Session],
        record_dir: str | Path = "rollouts",
        locomotion_factory: Callable[[str], LocomotionSkill] | None = None,
    ):
        self._factory = session_factory
        self._session: Session | None = None
        self._locomotion_factory = locomotion_factory or LocomotionSkill
        self._skills: dict[str, LocomotionSkill] = {}
        self._executor: ThreadPoolExecutor | None = None  # made on first use, again after a close()
        self._lock = threading.Lock()
        self.command: str | None = None
        self.since: float | None = None
        self.last_error: str | None = None
        self.record_dir = Path(record_dir)
        self.walk_steps: list[int] = []  # per walk_forward call, for /status

    @property
    def session(self) -> Session:
        if self._session is None:
            self._session = self._factory()
        return self._session

    def locomotion(self, suite: str) -> LocomotionSkill:
        """The suite's locomotion skill, built on first use (call it inside :meth:`exclusive`)."""
        if suite not in self._skills:
            self._skills[suite] = self._locomotion_factory(suite)
        return self._skills[suite]

    def walk_forward(self, suite: str, meters: float, seed: int, max_steps: int) -> WalkResult:
        """Walk the suite's quadruped under the robot lock and log the walk for :meth:`status`."""

        def fn() -> WalkResult:
            result = self.locomotion(suite).walk_forward(meters, seed=seed, max_steps=max_steps)
            self.walk_steps.append(result.steps)
            return result

        return self.exclusive(f"walk_forward {meters} m ({suite})", fn)

    def run(self, command: str, fn: Callable[[Session], Any]) -> Any:
        """Run ``fn(session)`` on the worker thread, or raise :class:`SessionBusy` if a command is running."""
        return self.exclusive(command, lambda: fn(self.session))

    def exclusive(self, command: str, fn: Callable[[], Any]) -> Any:
        """Run ``fn()`` on the worker thread under the robot lock (:class:`SessionBusy` if a command is
        running), without building the tabletop session: what :meth:`run` and the locomotion endpoints use."""
        if not self._lock.acquire(blocking=False):
            busy_for = time.monotonic() - (self.since or time.monotonic())
            raise SessionBusy(
                f"the robot is busy with {self.command!r} (for {busy_for:.1f} s); one command at a time: "
                "retry when GET /status shows busy=false"
            )
        self.command, self.since = command, time.monotonic()
        try:
            if self._executor is None:
                self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="robot")
            return self._executor.submit(fn).result()
        except Exception as err:
            self.last_error = f"{type(err).__name__}: {err}"[:300]
            raise
        finally:
            self.command, self.since = None, None
            self._lock.release()

    def status(self) -> StatusModel:
        s = self._session
        return StatusModel(
            busy=self._lock.locked(),
            command=self.command,
            busy_for_s=None if self.since is None else round(time.monotonic() - self.since, 3),
            calls=len(s.history) if s else 0,
            total_steps=s.total_steps if s else 0,
            recording=bool(s and s.recording),
            last_error=self.last_error,
            walks=len(self.walk_steps),
            walk_steps=sum(self.walk_steps),
        )

    def close(self) -> None:
        """Stop the worker thread (the app's shutdown); a later command starts a new one."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None


def _scene(session: Session) -> SceneModel:
    return SceneModel(
        objects=[ObjectModel(**o.to_dict()) for o in session.objects()],
        seed=session.seed,
        total_steps=session.total_steps,
        backend=session.backend.name,
    )


def _call_model(result: Any) -> CallResultModel:
    return CallResultModel.model_validate(result.to_dict())


_SAFE_NAME = re.compile(r"[A-Za-z0-9_.-]{1,100}")  # fullmatch: no trailing newline


class _HTTPError(Exception):
    def __init__(self, status: int, error: str, detail: str):
        self.status, self.error, self.detail = status, error, detail
        super().__init__(detail)


# --------------------------------------------------------------------------------------------------------
# Routes: module-level handlers; the app's state (``service``, ``token``, ``planner_kwargs``) reaches them
# through the request, so one set of routes serves every app that create_app builds.


def robot_service(request: Request) -> RobotService:
    """The :class:`RobotService` of the app serving ``request``."""
    return request.app.state.service


ServiceDep = Annotated[RobotService, Depends(robot_service)]


def check_token(request: Request, authorization: str | None = Header(None)) -> None:
    """Refuse (401) a request without ``Authorization: Bearer <token>`` when the app has a token."""
    token = request.app.state.token
    if token is None:
        return
    expected = f"Bearer {token}"
    if authorization is None or not secrets.compare_digest(authorization.encode(), expected.encode()):
        raise _HTTPError(401, "Unauthorized", "missing or wrong token: send 'Authorization: Bearer <token>'")


async def _skills_error(request: Request, err: SkillsApiError) -> JSONResponse:
    code = 409 if isinstance(err, SessionBusy) else 503 if isinstance(err, BackendUnavailable) else 400
    problems = err.problems if isinstance(err, ProgramRejected) else None
    return JSONResponse(
        ErrorModel(error=type(err).__name__, detail=str(err), problems=problems).model_dump(), code
    )


async def _http_error(request: Request, err: _HTTPError) -> JSONResponse:
    return JSONResponse(ErrorModel(error=err.error, detail=err.detail).model_dump(), err.status)


async def _framework_error(request: Request, err: StarletteHTTPException) -> JSONResponse:
    """What the framework refuses before a route runs (a body that is not JSON, an unknown path or method),
    with the documented error body."""
    name = (
        HTTPStatus(err.status_code).phrase.replace(" ", "") if err.status_code in HTTPStatus else "HTTPError"
    )
    return JSONResponse(
        ErrorModel(error=name, detail=str(err.detail)[:300]).model_dump(),
        err.status_code,
        headers=err.headers,
    )


async def _invalid_request(request: Request, err: RequestValidationError) -> JSONResponse:
    """A request the schema refuses: 422 with the documented error body, naming each field (the input itself
    is not echoed: it may be megabytes)."""
    problems = [f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in err.errors()]
    return JSONResponse(
        ErrorModel(
            error="InvalidRequest", detail="; ".join(problems)[:1000], problems=problems[:20]
        ).model_dump(),
        422,
    )


@contextlib.asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    yield
    app.state.service.close()


public_routes = APIRouter()
robot_routes = APIRouter(dependencies=[Depends(check_token)])


@public_routes.get("/health")
def health() -> dict[str, bool]:
    return {"ok": True}


@robot_routes.get("/status")
def status(service: ServiceDep) -> StatusModel:
    """Whether a command runs, which, and progress so far (never blocks)."""
    return service.status()


@robot_routes.get("/scene")
def scene(service: ServiceDep) -> SceneModel:
    """Objects with poses and state, the seed, steps used and the backend."""
    return service.run("scene", _scene)


#: The cameras of the tabletop scenes (robosuite's table arena and Panda), as the schema lists them.
CameraName = Literal[
    "frontview", "birdview", "agentview", "sideview", "robot0_robotview", "robot0_eye_in_hand"
]


@robot_routes.get("/scene/image", response_class=Response)
def image(
    service: ServiceDep,
    camera: CameraName = "agentview",
    size: Annotated[int, Query(ge=16, le=1024, description="image side in pixels")] = 256,
) -> Response:
    """PNG image of the scene."""
    png = service.run("image", lambda s: s.image_png(camera, size))
    return Response(png, media_type="image/png")


@robot_routes.post("/reset")
def reset(req: ResetRequest, service: ServiceDep) -> SceneModel:
    """Reset the scene from ``seed`` (optionally with objects lying) and the step budget."""

    def fn(s: Session) -> SceneModel:
        s.reset(req.seed, {"lying": req.lying} if req.lying else None)
        return _scene(s)

    return service.run("reset", fn)


def _primitive_doc(name: str) -> str:
    # Passed to the decorator: FastAPI reads an endpoint's description when it registers it.
    return (getattr(Session, name).__doc__ or "") + " Answers the call's typed result."


@robot_routes.post("/grasp", description=_primitive_doc("grasp"))
def grasp(req: GraspRequest, service: ServiceDep) -> CallResultModel:
    return _call_model(
        service.run(f"grasp {req.object}", lambda s: s.grasp(req.object, req.approach, req.side))
    )


@robot_routes.post("/lift", description=_primitive_doc("lift"))
def lift(req: ObjectRequest, service: ServiceDep) -> CallResultModel:
    return _call_model(service.run(f"lift {req.object}", lambda s: s.lift(req.object)))


@robot_routes.post("/reorient", description=_primitive_doc("reorient"))
def reorient(req: ReorientRequest, service: ServiceDep) -> CallResultModel:
    return _call_model(service.run(f"reorient {req.object}", lambda s: s.reorient(req.object, req.to)))


@robot_routes.post("/move", description=_primitive_doc("move"))
def move(req: MoveRequest, service: ServiceDep) -> CallResultModel:
    return _call_model(service.run(f"move {req.object}", lambda s: s.move(req.object, req.over)))


@robot_routes.post("/place", description=_primitive_doc("place"))
def place(req: PlaceRequest, service: ServiceDep) -> CallResultModel:
    return _call_model(service.run(f"place {req.object}", lambda s: s.place(req.object, req.near)))


@robot_routes.post("/validate")
def validate_program(req: ProgramRequest) -> ValidateResponse:
    """Check a program with the sandbox without running it."""
    from skills_api.sandbox import validate

    try:
        validate(req.source)
    except ProgramRejected as err:
        return ValidateResponse(ok=False, problems=err.problems)
    return ValidateResponse(ok=True, problems=[])


@robot_routes.post("/program")
def program(req: ProgramRequest, service: ServiceDep) -> ProgramResponse:
    """Run a program through the sandbox on the current scene (400 with the refusals if refused)."""
    from skills_api.sandbox import run_in_session, validate
    from skills_api.tasks import TaskJudge, parse_task

    validate(req.source)

    def fn(s: Session) -> ProgramResponse:
        judge, unwatch = None, None
        if req.task:
            kinds = {n: s.env.specs[n].kind for n in s.env.object_names}
            with contextlib.suppress(SkillsApiError):
                judge = TaskJudge(parse_task(req.task, kinds))
                unwatch = s.watch(judge)
        try:
            run = run_in_session(s, req.source, stop_on_failure=req.stop_on_failure)
        finally:
            if unwatch is not None:
                unwatch()
        success = judge.success(s.env) if judge is not None else run.all_succeeded
        return ProgramResponse(
            completed=run.completed,
            error=run.error,
            calls=[_call_model(c) for c in run.calls],
            output=run.output,
            success=success,
            duration_s=run.duration_s,
        )

    return service.run("program", fn)


@robot_routes.post("/task")
def task(req: TaskRequest, request: Request, service: ServiceDep) -> TaskResponse:
    """Plan a task with the ``stub`` or ``openai`` planner on a fresh scene, then run it."""
    from skills_api.orchestrate import run_task
    from skills_api.planners import make_planner

    if req.planner not in ("stub", "openai"):
        raise _HTTPError(
            422, "InvalidPlanner", f"planner must be 'stub' or 'openai' over HTTP, got {req.planner!r}"
        )
    planner = make_planner(req.planner, **request.app.state.planner_kwargs)

    def fn(s: Session) -> TaskResponse:
        record = service.record_dir / f"task-{int(time.time() * 1000)}" if req.record else None
        o = run_task(s, req.task, planner, seed=req.seed, record=record)
        return TaskResponse(
            task=o.task,
            planner=o.planner,
            program=o.program,
            success=o.success,
            completed=bool(o.run and o.run.completed),
            error=o.run.error if o.run else None,
            calls=[_call_model(c) for c in (o.run.calls if o.run else [])],
            steps=o.steps,
            duration_s=round(o.duration_s, 3),
            record=o.record,
        )

    return service.run(f"task {req.task}", fn)


@robot_routes.post("/recording/start")
def recording_start(req: RecordingStart, service: ServiceDep) -> RecordingResponse:
    """Record the following calls into ``<record_dir>/<name>``."""
    if not _SAFE_NAME.fullmatch(req.name) or not req.name.strip("."):
        shown = req.name if len(req.name) <= MAX_NAME_CHARS else req.name[:MAX_NAME_CHARS] + "..."
        raise _HTTPError(
            422,
            "InvalidName",
            f"recording name {shown!r} must be 1-100 of A-Z a-z 0-9 _ . - and not only dots",
        )
    path = service.record_dir / req.name
    if path.exists():
        raise _HTTPError(409, "RecordingExists", f"a rollout named {req.name!r} exists; pick another name")

    def start(s: Session) -> None:
        if s.recording:
            raise _HTTPError(409, "AlreadyRecording", "a recording is running; POST /recording/stop first")
        s.start_recording(path, task=req.task, planner="http")

    service.run("recording/start", start)
    return RecordingResponse(recording=True)


@robot_routes.post("/recording/stop")
def recording_stop(req: RecordingStop, service: ServiceDep) -> RecordingResponse:
    """Write the rollout being recorded; answers its manifest path."""
    path = service.run("recording/stop", lambda s: s.stop_recording(success=req.success))
    return RecordingResponse(recording=False, manifest=str(path) if path else None)


_WALK_DOC = (LocomotionSkill.walk_forward.__doc__ or "").split("\n\n")[0] + (
    " Answers the walk's typed result (400 for a bad suite, distance or step limit)."
)


@robot_routes.post("/locomotion/walk_forward", description=_WALK_DOC)
def walk_forward(req: WalkRequest, service: ServiceDep) -> WalkResultModel:
    result = service.walk_forward(req.suite, req.meters, req.seed, req.max_steps)
    return WalkResultModel.model_validate(result.to_dict())


@robot_routes.get("/locomotion/values")
def locomotion_values(
    service: ServiceDep,
    suite: SuiteName = "friction",
    seed: Annotated[int, Query(ge=0, le=2**32 - 1)] = 0,
) -> LocomotionValuesModel:
    """Each behavior's value at the start of a walk from ``seed``: a feasibility signal (all low: the
    quadruped is unlikely to make progress)."""
    values = service.exclusive(
        f"locomotion values ({suite})", lambda: service.locomotion(suite).values(seed=seed)
    )
    return LocomotionValuesModel(suite=suite, seed=seed, values=values)


def create_app(
    session_factory: Callable[[], Session] | Session | None = None,
    token: str | None = None,
    record_dir: str | Path = "rollouts",
    planner_kwargs: dict[str, Any] | None = None,
    locomotion_factory: Callable[[str], LocomotionSkill] | None = None,
    allowed_hosts: tuple[str, ...] | None = None,
) -> FastAPI:
    """The FastAPI app over one robot session.

    Args:
        session_factory: a :class:`Session`, or a callable building one (default ``Session()``).
        token: when set, every endpoint but ``/health`` and the docs requires ``Authorization: Bearer <token>``.
        record_dir: root of recorded rollouts.
        planner_kwargs: keyword arguments for planners made by ``/task`` (e.g. an OpenAI config).
        locomotion_factory: builds the :class:`LocomotionSkill` of a suite for ``/locomotion/*`` (once per
            suite, on first use; default ``LocomotionSkill(suite)``, the shipped behaviors).
        allowed_hosts: host names requests may address (the ``Host`` header, port aside); others get a 400.
            Default: without a token only the loopback names (:data:`LOOPBACK_HOSTS`), so a web page
            cannot reach a token-less server by DNS rebinding; with a token any host.
    """
    if isinstance(session_factory, Session):
        existing = session_factory
        factory: Callable[[], Session] = lambda: existing  # noqa: E731
    else:
        factory = session_factory or Session
    app = FastAPI(
        lifespan=_lifespan,
        title="steer skill API",
        version="1",
        description="Steer a robot through language-steerable skills: grasp, lift, reorient, move, place; and a "
        "quadruped: walk_forward.",
        # every refusal has the one error body, the schema's own 422 included (see _invalid_request)
        responses={code: {"model": ErrorModel} for code in (400, 401, 409, 422, 503)},
    )
    app.state.service = RobotService(factory, record_dir, locomotion_factory)
    app.state.token = token
    app.state.planner_kwargs = planner_kwargs or {}
    app.add_exception_handler(SkillsApiError, _skills_error)
    app.add_exception_handler(_HTTPError, _http_error)
    app.add_exception_handler(RequestValidationError, _invalid_request)
    app.add_exception_handler(StarletteHTTPException, _framework_error)
    if allowed_hosts is None and token is None:
        allowed_hosts = LOOPBACK_HOSTS
    if allowed_hosts is not None:
        app.middleware("http")(_host_check(frozenset(allowed_hosts)))
    app.include_router(public_routes)
    app.include_router(robot_routes)
    return app


def _host_name(host: str) -> str:
    """``[::1]:8765`` -> ``::1``, ``localhost:8765`` -> ``localhost``."""
    if host.startswith("["):
        return host[1 : host.find("]")]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def _host_check(allowed: frozenset[str]) -> Callable[..., Any]:
    async def check(request: Request, call_next: Callable[..., Any]) -> Any:
        name = _host_name(request.headers.get("host", ""))
        if name not in allowed:
            shown = name[:MAX_NAME_CHARS]
            detail = (
                f"host {shown!r} is not served here; address the server as {' or '.join(sorted(allowed))}"
            )
            return JSONResponse(ErrorModel(error="UntrustedHost", detail=detail).model_dump(), 400)
        return await call_next(request)

    return check


def check_bind(host: str, token: str | None) -> None:
    """Refuse to bind a non-loopback address without a token (the robot would be open to the network)."""
    if host not in LOOPBACK_HOSTS and not token:
        raise SkillsApiError(
            f"binding {host!r} exposes the robot to the network; pass --token TOKEN (or set STEER_TOKEN), "
            "or bind 127.0.0.1"
        )


def serve(app: FastAPI, host: str = "127.0.0.1", port: int = 8765, token: str | None = None) -> None:
    """Run the app with uvicorn in the foreground (after :func:`check_bind`)."""
    import uvicorn

    check_bind(host, token)
    uvicorn.run(app, host=host, port=port, log_level="info")


class BackgroundServer:
    """A real uvicorn server on a background thread (tests and benchmarks): ``with BackgroundServer(app) as url``."""

    def __init__(self, app: FastAPI, host: str = "127.0.0.1", port: int = 0, token: str | None = None):
        import uvicorn

        check_bind(host, token)
        self.config = uvicorn.Config(app, host=host, port=port, log_level="warning", lifespan="on")
        self.server = uvicorn.Server(self.config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.url = ""

    def __enter__(self) -> str:
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("uvicorn did not start within 20 s")
            time.sleep(0.02)
        sock = self.server.servers[0].sockets[0]
        host, port = sock.getsockname()[:2]
        self.url = f"http://{host}:{port}"
        return self.url

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)
