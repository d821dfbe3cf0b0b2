"""The skill API session: one robot, one scene, one backend, driven one primitive call at a time.

Every call is translated into the exact instruction the policy was trained on (:mod:`relabel.templates`, the
one source of truth), executed by a backend until the primitive terminates or hits its step limit, and
reported as a typed :class:`CallResult` whose ``success`` is estimated from the simulator state.

Example::

    from skills_api import Session
    s = Session()                     # tabletop scene, the shipped learned policy (backend auto)
    s.reset(seed=0)
    r = s.grasp("pink cup", "side")   # instruction "grasp the pink cup from the side"
    print(r.success, r.steps, r.state.position)
"""

from __future__ import annotations

import inspect
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from relabel.templates import APPROACH_PHRASES, REORIENT_TARGETS, SIDE_PHRASES, primitive_instruction
from sim_scenes.tabletop import SCENE_NAMES, TABLE_TOP_Z
from skills_api.backends import StopCall, make_backend
from skills_api.errors import (
    InvalidCall,
    StepBudgetExceeded,
    UnknownApproachError,
    UnknownObjectError,
    WorkspaceError,
)
from skills_api.recording import Recorder
from steer.evaluation.executors import Command, Executor

#: The functions a program (or planner) may call, in the order the system prompt lists them.
PROGRAM_API: tuple[str, ...] = ("grasp", "lift", "reorient", "move", "place", "objects")


@dataclass
class SessionConfig:
    """How a session runs.

    Attributes:
        scene: ``sim_scenes.tabletop.scene_config`` preset (``tabletop`` or ``tabletop_novel``).
        seed: seed of the first reset (placement of the objects).
        backend: ``auto`` (the learned policy: the checkpoint set, else the shipped one; the scripted reference
            when there is neither), ``reference`` or ``policy``.
        checkpoint: policy checkpoint for the policy backend (or the ``STEER_POLICY`` environment variable).
        max_steps_per_call: a call stops after this many control steps (its result has ``terminated=False``).
        max_total_steps: the whole session stops accepting calls after this many steps until ``reset()``.
        workspace_x, workspace_y, workspace_z: world-frame box the gripper must stay in and objects must be in
            to be grasped (metres; the table top is at z = 0.8).
        camera: camera for :meth:`Session.image`.
        image_size: side of :meth:`Session.image` in pixels.
    """

    scene: str = "tabletop"
    seed: int | None = 0
    backend: str = "auto"
    checkpoint: str | None = None
    max_steps_per_call: int = 600
    max_total_steps: int = 6000
    workspace_x: tuple[float, float] = (-0.35, 0.35)
    workspace_y: tuple[float, float] = (-0.42, 0.42)
    workspace_z: tuple[float, float] = (TABLE_TOP_Z - 0.01, TABLE_TOP_Z + 0.6)
    camera: str = "agentview"
    image_size: int = 256

    def __post_init__(self) -> None:
        if self.scene not in SCENE_NAMES:
            raise InvalidCall(f"unknown scene {self.scene!r}; scenes: {', '.join(SCENE_NAMES)}")
        if self.max_steps_per_call < 1 or self.max_total_steps < 1:
            raise InvalidCall(
                f"max steps per call and per session must be at least 1, got {self.max_steps_per_call} and "
                f"{self.max_total_steps}"
            )


@dataclass
class SceneObject:
    """One object as perception reports it.

    Attributes:
        name: the name to use in calls (``"pink cup"``).
        kind: ``cup``, ``bowl``, ``can``, ``block``...
        position: centre (x, y, z) in metres, world frame.
        quat: orientation quaternion (x, y, z, w).
        upright: standing within 25 degrees of vertical.
        lying: lying on its side.
        held: both fingers touch it.
        in_workspace: inside the allowed workspace (graspable).
        side_room: for an upright object that can be grasped "side": the side ("left"/"right") a side
            grasp has room to come from (away from a neighbour in the way; where both sides have one, the
            side of the lower), the value to pass as ``grasp(obj, "side", side=...)``; else None.
    """

    name: str
    kind: str
    position: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    upright: bool
    lying: bool
    held: bool
    in_workspace: bool
    side_room: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class CallResult:
    """The outcome of one skill call.

    Attributes:
        index: position of the call in the session's history.
        primitive: ``grasp``, ``lift``, ``reorient`` or ``place``.
        object: the object's name.
        arg: approach (grasp), target (reorient), object placed near (place), else None.
        instruction: the exact policy instruction it was translated to.
        success: success estimate from the simulator state (grasped, lifted, reoriented, placed).
        steps: control steps used.
        terminated: the primitive ended by itself (False: cut off by a step or workspace limit).
        reason: why it stopped early or failed, else None.
        duration_s: wall time of the call.
        line: program line the call came from (None outside programs).
        state: the object's state after the call.
        eef_pos: gripper position after the call.
        gripper_closed: the gripper is closed after the call.
        side: the side a side grasp was told to come from (``grasp(obj, "side", side=...)``), else None.
    """

    index: int
    primitive: str
    object: str
    arg: str | None
    instruction: str
    success: bool
    steps: int
    terminated: bool
    reason: str | None
    duration_s: float
    line: int | None
    state: SceneObject
    eef_pos: tuple[float, float, float]
    gripper_closed: bool
    side: str | None = None

    def __bool__(self) -> bool:
        return self.success

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def call_text(self) -> str:
        """The call as code, e.g. ``grasp("pink cup", "side")``."""
        args = [json.dumps(self.object)] + ([] if self.arg is None else [json.dumps(self.arg)])
        if self.primitive == "place" and self.arg is not None:
            args[-1] = f"near={json.dumps(self.arg)}"
        if self.primitive == "move":
            args[-1] = f"over={json.dumps(self.arg)}"
        if self.side is not None:
            args.append(f"side={json.dumps(self.side)}")
        return f"{self.primitive}({', '.join(args)})"


class Session:
    """A robot session over a tabletop scene and an execution backend.

    Args:
        config: session settings (scene, backend, limits).
        env: an existing :class:`sim_scenes.tabletop.TabletopEnv` to drive (else one is built lazily).
        backend: an existing backend (else built from ``config.backend``).
    """

    def __init__(self, config: SessionConfig | None = None, env: Any = None, backend: Executor | None = None):
        self.config = config or SessionConfig()
        self._env = env
        self.backend: Executor = backend or make_backend(self.config.backend, self.config.checkpoint)
        self.history: list[CallResult] = []
        self.total_steps = 0
        self.current_line: int | None = None
        self.seed: int | None = self.config.seed
        self._recorder: Recorder | None = None
        self._watchers: list[Callable[[Any], None]] = []
        self._needs_reset = env is None or env.last_obs is None

    # ------------------------------------------------------------------------------------------------
    @property
    def env(self) -> Any:
        """The simulation (built and reset on first use; importing robosuite happens here)."""
        if self._env is None:
            from sim_scenes.tabletop import TabletopEnv, scene_config

            self._env = TabletopEnv(scene_config(self.config.scene))
        if self._needs_reset:
            self._needs_reset = False
            self.reset(self.config.seed)
        return self._env

    @property
    def object_names(self) -> list[str]:
        return list(self.env.object_names)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> list[SceneObject]:
        """Reset the scene (objects re-placed from ``seed``) and the step budget; returns the objects.

        ``options``: ``{"lying": [names]}`` lays objects down, ``{"positions": {name: (x, y)}}`` pins them.
        """
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise InvalidCall(f"seed must be a non-negative whole number or None, got {seed!r}")
        if self._env is None:
            self._needs_reset = False
            _ = self.env
        for name in (options or {}).get("lying", []):
            self._check_object(name, "object to lay down")
        self._needs_reset = False
        self.seed = seed
        self._env.reset(seed=seed, options=options)
        self.total_steps = 0
        self.history = []
        self._watchers = []
        return self.objects()

    def watch(self, watcher: Callable[[Any], None]) -> Callable[[], None]:
        """Call ``watcher(env)`` after every control step from now until the next :meth:`reset` or until the
        returned function is called (a task's judge, :class:`~skills_api.tasks.TaskJudge`, follows a run
        this way)."""
        self._watchers.append(watcher)
        return lambda: self._watchers.remove(watcher) if watcher in self._watchers else None

    def objects(self) -> list[SceneObject]:
        """Every object in the scene with its name, kind, position, orientation and whether it is held."""
        from sim_scenes import checkers
        from sim_scenes.objects import KIND_APPROACHES
        from sim_scenes.scripted import side_with_room

        env = self.env
        out = []
        for name in env.object_names:
            pose = env.object_pose(name)
            upright = checkers.is_upright(env, name)
            sideways = upright and "side" in KIND_APPROACHES[env.specs[name].kind]
            out.append(
                SceneObject(
                    name=name,
                    kind=env.specs[name].kind,
                    position=tuple(round(float(v), 4) for v in pose[:3]),
                    quat=tuple(round(float(v), 4) for v in pose[3:]),
                    upright=upright,
                    lying=checkers.is_lying(env, name),
                    held=bool(env.is_grasped(name)),
                    in_workspace=self._in_workspace(pose[:2]),
                    side_room=side_with_room(env, name) if sideways else None,
                )
            )
        return out

    def _backend_knows(self, flag: str) -> bool:
        """A capability of the backend: the scripted reference has them all; a learned policy's ``flag``
        (``knows_sides``, ``knows_move``) is read from its checkpoint (loads it)."""
        load = getattr(self.backend, "load", None)
        if load is None:
            return True
        load()
        return bool(getattr(self.backend, flag, True))

    def names_sides(self) -> bool:
        """Whether this session's backend follows a named side, ``grasp(obj, "side", side=...)``: the
        scripted reference does; a learned policy does when its checkpoint was trained on named sides."""
        return self._backend_knows("knows_sides")

    def carries_over(self) -> bool:
        """Whether this session's backend can ``move(obj, over)``: the scripted reference can; a learned
        policy can when its checkpoint was trained on "move X over Y"."""
        return self._backend_knows("knows_move")

    def image(self, camera: str | None = None, size: int | None = None) -> np.ndarray:
        """An RGB image (H, W, 3 uint8) of the scene from ``camera`` (default the config's)."""
        env = self.env
        cameras = env.sim.model.camera_names
        if camera is not None and camera not in cameras:
            raise InvalidCall(f"unknown camera {camera!r}; cameras: {', '.join(cameras)}")
        if getattr(env.sim, "_render_context_offscreen", None) is None:
            from robosuite.utils.binding_utils import MjRenderContextOffscreen

            MjRenderContextOffscreen(env.sim, device_id=-1)  # registers itself with the sim
        return env.render(camera or self.config.camera, size or self.config.image_size)

    def image_png(self, camera: str | None = None, size: int | None = None) -> bytes:
        """:meth:`image` encoded as PNG bytes."""
        from skills_api.imaging import encode_png

        return encode_png(self.image(camera, size))

    # ------------------------------------------------------------------------------------------------
    def grasp(self, obj: str, approach: str = "top-down", side: str | None = None) -> CallResult:
        """Grasp object `obj` with the gripper, approaching it `approach`: "top-down" (from the top), "side" (from the side) or "diagonal" (diagonally). A "side" grasp may name its `side`: "left" or "right", the side of the object the hand comes from as the robot sees the table (e.g. the side away from a neighbour); without it the side is left to the robot. The gripper must be empty. Lying objects can only be grasped "top-down"."""
        return self._call("grasp", obj, approach, side)

    def lift(self, obj: str) -> CallResult:
        """Lift the held object `obj` about 12 cm, keeping its orientation. Call after a successful grasp."""
        return self._call("lift", obj, None)

    def reorient(self, obj: str, to: str) -> CallResult:
        """Rotate the held object `obj` by 90 degrees so that it ends `to` = "horizontal" (lying, its top tipped away from the robot; a cup's contents pour out) or "vertical" (standing upright). Only cups and cans can be reoriented."""
        return self._call("reorient", obj, to)

    def move(self, obj: str, over: str) -> CallResult:
        """Carry the held object `obj` until it hangs over the object `over` (e.g. a bowl), ready to pour into it: a cup or can hangs a little short of the middle, on the side it will tip away from, so that reorient(obj, "horizontal") then empties it into `over`. Call after lift."""
        return self._call("move", obj, over)

    def place(self, obj: str, near: str | None = None) -> CallResult:
        """Set the held object `obj` down on the table in its current orientation and open the gripper. With `near` (another object's name) it is carried next to that object first."""
        return self._call("place", obj, near)

    # ------------------------------------------------------------------------------------------------
    def api_description(self) -> list[dict[str, Any]]:
        """The program API as data (name, signature, docstring, valid string values) for system prompts."""
        return api_description()

    def start_recording(self, path: str | Path, **meta: Any) -> None:
        """Record every following step into the rollout directory ``path`` (see :mod:`skills_api.recording`)."""
        env = self.env
        meta.setdefault("backend", self.backend.name)
        meta.setdefault("scene", self.config.scene)
        meta.setdefault("seed", self.seed)
        meta.setdefault("control_freq", env.config.control_freq)
        meta.setdefault("objects", [{"name": n, "kind": env.specs[n].kind} for n in env.object_names])
        self._recorder = Recorder(Path(path), list(env.object_names), meta)
        self._recorder.start(env.last_obs)

    @property
    def recording(self) -> bool:
        return self._recorder is not None

    def stop_recording(self, success: bool | None = None, **meta: Any) -> Path | None:
        """Write the rollout being recorded; returns its manifest path (None if nothing was recorded).

        Also writes the scene's viewer geometry into the rollout directory from this session's environment
        (:func:`steer.viewer.geometry.save_rollout_geometry`, ~2 MB, ~0.2 s) and fills the local geometry
        cache when it lacks the scene (:func:`~steer.viewer.geometry.warm_cache`), so ``steer view`` of the
        rollout never builds robosuite, here or on another machine; a geometry failure never fails the
        recording.
        """
        rec, self._recorder = self._recorder, None
        if rec is None:
            return None
        out = rec.save(success=success, **meta)
        from steer.viewer.geometry import save_rollout_geometry, warm_cache

        save_rollout_geometry(rec.path, self.config.scene, self.env)
        warm_cache(self.config.scene, self.env)
        return out

    # ------------------------------------------------------------------------------------------------
    def _in_workspace(self, xy: np.ndarray) -> bool:
        c = self.config
        return bool(
            c.workspace_x[0] <= xy[0] <= c.workspace_x[1] and c.workspace_y[0] <= xy[1] <= c.workspace_y[1]
        )

    def _eef_in_workspace(self, p: np.ndarray) -> bool:
        return self._in_workspace(p[:2]) and self.config.workspace_z[0] <= p[2] <= self.config.workspace_z[1]

    def _check_object(self, obj: Any, what: str = "object") -> str:
        names = self.env.object_names
        if not isinstance(obj, str) or obj not in names:
            hint = ""
            if isinstance(obj, str):
                close = [n for n in names if set(obj.lower().split()) & set(n.split())]
                hint = f" (did you mean {' or '.join(repr(n) for n in close)}?)" if close else ""
            raise UnknownObjectError(
                f"unknown {what} {obj!r}{hint}; objects in the scene: {', '.join(repr(n) for n in names)}"
            )
        return obj

    def _validate(self, primitive: str, obj: str, arg: str | None, side: str | None = None) -> None:
        from sim_scenes import checkers
        from sim_scenes.objects import KIND_APPROACHES, REORIENTABLE

        env = self.env
        kind = env.specs[obj].kind
        if primitive == "grasp":
            if arg not in APPROACH_PHRASES:
                raise UnknownApproachError(
                    f"unknown approach {arg!r}; valid approaches: {', '.join(repr(a) for a in APPROACH_PHRASES)}"
                )
            if side is not None and (arg != "side" or side not in SIDE_PHRASES):
                raise UnknownApproachError(
                    f"side={side!r}: a side is named only for the 'side' approach, and is one of "
                    f"{', '.join(repr(s) for s in SIDE_PHRASES)}"
                )
            allowed = ("top-down",) if checkers.is_lying(env, obj) else KIND_APPROACHES[kind]
            if arg not in allowed:
                state = "lying " if checkers.is_lying(env, obj) else ""
                raise UnknownApproachError(
                    f"the {state}{obj} ({kind}) cannot be grasped {arg!r}; valid for it: "
                    f"{', '.join(repr(a) for a in allowed)}"
                )
            if not self._in_workspace(env.object_pose(obj)[:2]):
                c = self.config
                raise WorkspaceError(
                    f"{obj} at x={env.object_pose(obj)[0]:.2f}, y={env.object_pose(obj)[1]:.2f} is outside the "
                    f"workspace x in {c.workspace_x}, y in {c.workspace_y}; move it closer or widen the workspace"
                )
        elif primitive == "reorient":
            if arg not in REORIENT_TARGETS:
                raise UnknownApproachError(
                    f"unknown reorientation target {arg!r}; valid: {', '.join(repr(t) for t in REORIENT_TARGETS)}"
                )
            if kind not in REORIENTABLE:
                raise InvalidCall(
                    f"the {obj} ({kind}) cannot be reoriented; reorientable kinds: {', '.join(REORIENTABLE)}"
                )
        elif primitive == "place" and arg is not None:
            self._check_object(arg, "object to place near")
            if arg == obj:
                raise InvalidCall(f"cannot place the {obj} near itself; name another object or omit near")
        elif primitive == "move":
            self._check_object(arg, "object to move over")
            if arg == obj:
                raise InvalidCall(f"cannot move the {obj} over itself; name another object")
        # the state each call needs, checked after its arguments and before any motion
        held = [n for n in env.object_names if env.is_grasped(n)]
        if primitive == "grasp" and held:
            raise InvalidCall(f"the gripper already holds the {held[0]}; place it before grasping the {obj}")
        if primitive != "grasp" and obj not in held:
            holding = f"the gripper holds the {held[0]}" if held else "the gripper is empty"
            raise InvalidCall(f"the {obj} is not held ({holding}); grasp it first: grasp({obj!r}, ...)")

    def _call(self, primitive: str, obj: str, arg: str | None, side: str | None = None) -> CallResult:
        from sim_scenes.errors import SceneError

        env = self.env
        self._check_object(obj)
        self._validate(primitive, obj, arg, side)
        instruction = primitive_instruction(primitive, obj, arg, side)
        remaining = self.config.max_total_steps - self.total_steps
        if remaining <= 0:
            raise StepBudgetExceeded(
                f"the session used its {self.config.max_total_steps}-step budget; call reset() or raise "
                "max_total_steps"
            )
        budget = min(self.config.max_steps_per_call, remaining)
        index = len(self.history)
        line = self.current_line
        start_z = float(env.object_pose(obj)[2])
        counter = [0]

        def step(action: np.ndarray) -> dict[str, Any]:
            if counter[0] >= budget:
                raise StopCall(f"step limit ({budget}) reached")
            obs, *_ = env.step(action)
            counter[0] += 1
            self.total_steps += 1
            if self._recorder is not None:
                self._recorder.add_step(obs, action, index, line, instruction)
            for watcher in self._watchers:
                watcher(env)
            if not self._eef_in_workspace(obs["eef_pos"]):
                raise StopCall("the gripper left the workspace; the call was stopped")
            return obs

        t0 = time.perf_counter()
        reason = None
        try:
            res = self.backend.execute(env, Command(instruction, primitive, obj, arg, budget, side), step)
            terminated = res.finished
            if not terminated:
                reason = res.reason or f"step limit ({budget}) reached"
        except StopCall as stop:
            terminated, reason = False, stop.reason
        except SceneError as err:  # the backend refused the situation (e.g. an action of the wrong shape)
            terminated, reason = False, str(err)
        duration = time.perf_counter() - t0
        success = terminated and self._estimate(primitive, obj, arg, start_z)
        if terminated and not success:
            reason = _FAILURE_REASONS[primitive].format(obj=obj, arg=arg)
        state = next(o for o in self.objects() if o.name == obj)
        result = CallResult(
            index=index,
            primitive=primitive,
            object=obj,
            arg=arg,
            instruction=instruction,
            success=bool(success),
            steps=counter[0],
            terminated=terminated,
            reason=reason,
            duration_s=round(duration, 4),
            line=line,
            state=state,
            eef_pos=tuple(round(float(v), 4) for v in env.last_obs["eef_pos"]),
            gripper_closed=bool(np.mean(np.abs(env.last_obs["gripper_qpos"])) < 0.02),
            side=side,
        )
        self.history.append(result)
        if self._recorder is not None:
            end = self._recorder.n_steps
            self._recorder.add_call(
                {
                    "index": index,
                    "line": line,
                    "primitive": primitive,
                    "object": obj,
                    "arg": arg,
                    "instruction": instruction,
                    "success": result.success,
                    "steps": result.steps,
                    "start_step": end - result.steps,
                    "end_step": end,
                    "reason": reason,
                }
            )
        return result

    def _estimate(self, primitive: str, obj: str, arg: str | None, start_z: float) -> bool:
        from sim_scenes import checkers

        env = self.env
        if primitive == "grasp":
            return bool(env.is_grasped(obj))
        if primitive == "lift":
            return bool(env.is_grasped(obj) and env.object_pose(obj)[2] - start_z > 0.04)
        if primitive == "reorient":
            ok = checkers.is_lying(env, obj) if arg == "horizontal" else checkers.is_upright(env, obj)
            return bool(ok and env.is_grasped(obj))
        if primitive == "place":
            ok = checkers.on_table(env, obj)
            return bool(ok and (arg is None or checkers.near(env, obj, arg)))
        if primitive == "move":
            return checkers.over(env, obj, str(arg))
        return False


_FAILURE_REASONS = {
    "grasp": "the {obj} is not held after the grasp",
    "lift": "the {obj} is not held and raised",
    "reorient": "the {obj} is not {arg} in the gripper",
    "place": "the {obj} is not resting on the table",
    "move": "the {obj} is not held over the {arg}",
}


def _signature(fn: Any) -> str:
    sig = inspect.signature(fn)
    parts = []
    for p in list(sig.parameters.values())[1:]:
        text = p.name if p.annotation is inspect.Parameter.empty else f"{p.name}: {p.annotation}"
        if p.default is not inspect.Parameter.empty:
            text += f" = {p.default!r}"
        parts.append(text)
    ret = "" if sig.return_annotation is inspect.Signature.empty else f" -> {sig.return_annotation}"
    return f"{fn.__name__}({', '.join(parts)}){ret}"


def describe_api(
    cls: type,
    names: tuple[str, ...],
    result_types: tuple[type, ...] = (),
    choices: dict[str, dict[str, list[str]]] | None = None,
) -> list[dict[str, Any]]:
    """API entries generated from ``cls``'s own methods: the format :mod:`planner_prompts` renders.

    Returns one ``{"name", "signature", "doc", "choices"}`` per method in ``names`` (signature without
    ``self``, the docstring, ``choices[name]``: valid string values per parameter), then one doc-less entry
    per dataclass in ``result_types`` whose signature lists its fields.
    """
    choices = choices or {}
    out: list[dict[str, Any]] = []
    for name in names:
        fn = getattr(cls, name)
        out.append(
            {
                "name": name,
                "signature": _signature(fn),
                "doc": inspect.getdoc(fn) or "",
                "choices": choices.get(name, {}),
            }
        )
    for rt in result_types:
        fields = [f"{f.name}: {f.type}" for f in rt.__dataclass_fields__.values()]
        out.append(
            {
                "name": rt.__name__,
                "signature": f"{rt.__name__}({', '.join(fields)})",
                "doc": "",
                "choices": {},
            }
        )
    return out


def api_description() -> list[dict[str, Any]]:
    """The program API generated from :class:`Session`'s own signatures and docstrings.

    Returns a list of ``{"name", "signature", "doc", "choices"}`` (``choices``: valid string values per
    parameter), plus the fields of the result types under the pseudo-entries ``CallResult`` and
    ``SceneObject``. :mod:`planner_prompts` renders it into the system prompt.
    """
    choices = {
        "grasp": {"approach": list(APPROACH_PHRASES), "side": list(SIDE_PHRASES)},
        "reorient": {"to": list(REORIENT_TARGETS)},
    }
    return describe_api(Session, PROGRAM_API, (CallResult, SceneObject), choices)


#: Attributes programs may read on API results (everything else is refused by the sandbox).
RESULT_ATTRIBUTES: frozenset[str] = frozenset(CallResult.__dataclass_fields__) | frozenset(
    SceneObject.__dataclass_fields__
)
RESULT_TYPES: tuple[type, ...] = (CallResult, SceneObject)
