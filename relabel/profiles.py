"""Profiles: where a dataset keeps the signals the relabeler needs, and in which format.

Field names alone do not tell a rotation format or quaternion order (``../shared/reference/dataset_layouts.md``),
so every layout gets an explicit, named profile:

* ``position``: end-effector position (for lift detection: the world up axis is ``up_axis``);
* ``orientation``: the wrist orientation and its format (``quat_xyzw``, ``quat_wxyz``, ``axis_angle``,
  ``euler`` with an ``euler_order``, ``matrix`` (9 numbers, row-major) or ``rot6d``), *or* ``fk``: joint
  positions plus an MJCF file and the wrist body name, from which forward kinematics gives the orientation;
* ``gripper``: the feature and indices of the gripper signal, how several indices reduce to one number, its
  open and closed values (any range: ``-1/+1`` commands, ``0/1`` states, finger widths in metres) and the
  hysteresis thresholds on the normalized closedness ``(x - open) / (closed - open)``;
* ``approach_axis``: the gripper's approach direction in the wrist frame (robosuite Panda: ``+z``, pointing from
  the wrist to the fingertips; the STEER paper's robot: ``[0, 1, 0]``);
* ``left_axis``: the robot's left in the world frame of the orientations (default ``+y``: x forward, z up),
  which names the side of a side grasp when relabeling with ``name_sides``;
* ``object_source``: ``"task"`` (parse the object from the original coarse task string).

Built-in profiles: ``steer-sim`` (our collector), ``robosuite-panda``, ``rt1-fractal``, ``libero``, ``droid``,
``bridge``. A custom profile is a small YAML or JSON file with the same fields (see :func:`load_profile`); it
may ``base:`` a built-in and override only what differs.
"""

from __future__ import annotations

import copy
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from relabel.errors import ProfileError

ORIENTATION_FORMATS: dict[str, int] = {
    "quat_xyzw": 4,
    "quat_wxyz": 4,
    "axis_angle": 3,
    "euler": 3,
    "matrix": 9,
    "rot6d": 6,
}
GRIPPER_REDUCE = ("mean", "width", "first")


@dataclass(frozen=True)
class SliceSpec:
    """``feature[start:stop]`` of a vector feature (``stop`` exclusive)."""

    feature: str
    start: int
    stop: int

    @property
    def width(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class OrientationSpec:
    """Where the wrist orientation lives and how it is encoded.

    ``euler_order`` follows scipy: lowercase ``"xyz"`` = extrinsic roll-pitch-yaw about fixed axes (DROID,
    Bridge), uppercase = intrinsic.
    """

    feature: str
    start: int
    format: str
    euler_order: str = "xyz"

    @property
    def stop(self) -> int:
        return self.start + ORIENTATION_FORMATS[self.format]


@dataclass(frozen=True)
class FKSpec:
    """Orientation (and position) by forward kinematics for joint-space datasets.

    ``feature[start:stop]`` holds joint positions in the order of ``joints`` (MJCF joint names); when
    ``joints`` is empty the first ``stop - start`` hinge/slide joints of the model are used in model order.
    ``mjcf`` is a path to the robot's MJCF and ``wrist_body`` the body whose frame carries ``approach_axis``.
    """

    mjcf: str
    wrist_body: str
    feature: str
    start: int
    stop: int
    joints: tuple[str, ...] = ()


@dataclass(frozen=True)
class GripperSpec:
    """The gripper signal, reduced to a normalized closedness in ``[0, 1]`` (0 open, 1 closed).

    ``reduce``: ``first`` (one index), ``mean`` of the indices, or ``width`` (sum of absolute values: finger
    qpos pairs like robosuite's ``+0.04 / -0.04``). ``close_threshold`` / ``open_threshold`` form a hysteresis:
    the gripper counts as closed once closedness reaches ``close_threshold`` and as open again only once it is
    at or below ``open_threshold``; ``debounce_s`` (``round(debounce_s * fps)`` frames) removes open or closed
    runs shorter than that which touch neither end of their episode (flicker).
    """

    feature: str
    indices: tuple[int, ...]
    open_value: float
    closed_value: float
    reduce: str = "first"
    close_threshold: float = 0.5
    open_threshold: float = 0.3
    debounce_s: float = 0.15


@dataclass(frozen=True)
class Profile:
    """A dataset layout: where every signal the relabeler reads lives (see the module docstring)."""

    name: str
    gripper: GripperSpec
    orientation: OrientationSpec | None = None
    fk: FKSpec | None = None
    position: SliceSpec | None = None
    approach_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    up_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    left_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    object_source: str = "task"
    description: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)

    def needed_columns(self) -> list[str]:
        """Parquet columns the relabeler reads for this profile (besides the index columns)."""
        cols: list[str] = []
        for part in (self.position, self.orientation, self.fk, self.gripper):
            if part is not None and part.feature not in cols:
                cols.append(part.feature)
        return cols

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (what :func:`profile_from_dict` reads back; YAML/JSON-serializable)."""
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v is not None}


def _state(start: int, stop: int) -> SliceSpec:
    return SliceSpec("observation.state", start, stop)


BUILTIN_PROFILES: dict[str, Profile] = {
    "steer-sim": Profile(
        name="steer-sim",
        description="Our robosuite Panda collector: state = eef_pos(3) + eef_quat xyzw(4) + finger qpos(2); "
        "gripper from the action command (-1 open, +1 close).",
        position=_state(0, 3),
        orientation=OrientationSpec("observation.state", 3, "quat_xyzw"),
        gripper=GripperSpec("action", (6,), open_value=-1.0, closed_value=1.0, close_threshold=0.75),
        approach_axis=(0.0, 0.0, 1.0),
    ),
    "robosuite-panda": Profile(
        name="robosuite-panda",
        description="robosuite-style Panda data: robot0_eef_pos, robot0_eef_quat (xyzw), robot0_gripper_qpos "
        "(two fingers, about +/-0.04 m open); gripper from the finger width.",
        position=_state(0, 3),
        orientation=OrientationSpec("observation.state", 3, "quat_xyzw"),
        gripper=GripperSpec(
            "observation.state",
            (7, 8),
            reduce="width",
            open_value=0.08,
            closed_value=0.0,
            close_threshold=0.2,
            open_threshold=0.1,
        ),
        approach_axis=(0.0, 0.0, 1.0),
    ),
    "rt1-fractal": Profile(
        name="rt1-fractal",
        description="RT-1 fractal20220817_data (IPEC-COMMUNITY conversion): [0:3] xyz, [3:7] quaternion named "
        "rx, ry, rz, rw (xyzw), [7] gripper_closed (0 open, 1 closed); 3 fps.",
        position=_state(0, 3),
        orientation=OrientationSpec("observation.state", 3, "quat_xyzw"),
        gripper=GripperSpec("observation.state", (7,), open_value=0.0, closed_value=1.0, debounce_s=0.0),
        approach_axis=(0.0, 1.0, 0.0),
        notes=("approach axis [0, 1, 0] as in the STEER paper's robot; verify with --inspect",),
    ),
    "libero": Profile(
        name="libero",
        description="LIBERO (lerobot env-processor convention): [0:3] eef_pos, [3:6] axis-angle (from "
        "robot0_eef_quat), [6:8] two finger positions; 10 fps.",
        position=_state(0, 3),
        orientation=OrientationSpec("observation.state", 3, "axis_angle"),
        gripper=GripperSpec(
            "observation.state",
            (6, 7),
            reduce="width",
            open_value=0.08,
            closed_value=0.0,
            close_threshold=0.2,
            open_threshold=0.1,
        ),
        approach_axis=(0.0, 0.0, 1.0),
        notes=("community LIBERO conversions disagree (quaternion or roll/pitch/yaw): run --inspect",),
    ),
    "droid": Profile(
        name="droid",
        description="DROID: observation.state.cartesian_position [0:3] xyz, [3:6] roll/pitch/yaw (extrinsic "
        "xyz), observation.state.gripper_position (0 open, 1 closed); 15 fps.",
        position=SliceSpec("observation.state.cartesian_position", 0, 3),
        orientation=OrientationSpec("observation.state.cartesian_position", 3, "euler", "xyz"),
        gripper=GripperSpec("observation.state.gripper_position", (0,), open_value=0.0, closed_value=1.0),
        approach_axis=(0.0, 0.0, 1.0),
    ),
    "bridge": Profile(
        name="bridge",
        description="BridgeData v2: [0:3] xyz, [3:6] roll/pitch/yaw (extrinsic xyz), [6] gripper (1 open, "
        "0 closed); 5 fps; WidowX gripper points along its wrist x axis.",
        position=_state(0, 3),
        orientation=OrientationSpec("observation.state", 3, "euler", "xyz"),
        gripper=GripperSpec("observation.state", (6,), open_value=1.0, closed_value=0.0, debounce_s=0.0),
        approach_axis=(1.0, 0.0, 0.0),
    ),
}


def _tuple(v: Any) -> tuple:
    return tuple(v) if isinstance(v, list | tuple) else (v,)


def profile_from_dict(data: dict[str, Any], *, source: str = "profile") -> Profile:
    """Build a :class:`Profile` from plain data (YAML/JSON), validating every field.

    ``base: <built-in name>`` starts from a built-in and deep-merges the given fields over it.

    Raises:
        ProfileError: unknown keys, unknown formats, missing required parts; the message names the field.
    """
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: a profile must be a mapping, got {type(data).__name__}")
    data = copy.deepcopy(data)
    if "base" in data:
        base_name = data.pop("base")
        base = get_builtin(str(base_name)).to_dict()
        for k, v in data.items():
            if isinstance(v, dict) and isinstance(base.get(k), dict):
                base[k] = {**base[k], **v}
            else:
                base[k] = v
        data = base
    known = {f for f in Profile.__dataclass_fields__}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ProfileError(f"{source}: unknown profile field(s) {unknown}; valid: {sorted(known)}")

    def part(key: str, cls: type, required: tuple[str, ...]) -> Any:
        raw = data.get(key)
        if raw is None:
            return None
        if not isinstance(raw, dict):
            raise ProfileError(f"{source}: '{key}' must be a mapping with {list(required)}")
        missing = [r for r in required if r not in raw]
        if missing:
            raise ProfileError(f"{source}: '{key}' is missing {missing}")
        fields = set(cls.__dataclass_fields__)
        extra = sorted(set(raw) - fields)
        if extra:
            raise ProfileError(f"{source}: unknown field(s) {extra} in '{key}'; valid: {sorted(fields)}")
        kw = dict(raw)
        for tkey in ("indices", "joints"):
            if tkey in kw:
                kw[tkey] = _tuple(kw[tkey])
        try:
            return cls(**kw)
        except TypeError as exc:
            raise ProfileError(f"{source}: bad '{key}': {exc}") from exc

    gripper = part("gripper", GripperSpec, ("feature", "indices", "open_value", "closed_value"))
    if gripper is None:
        raise ProfileError(
            f"{source}: a profile needs a 'gripper' section (feature, indices, open/closed values)"
        )
    if gripper.reduce not in GRIPPER_REDUCE:
        raise ProfileError(
            f"{source}: gripper.reduce {gripper.reduce!r} unknown; valid: {list(GRIPPER_REDUCE)}"
        )
    if gripper.open_value == gripper.closed_value:
        raise ProfileError(f"{source}: gripper open_value and closed_value are equal ({gripper.open_value})")
    if not 0.0 <= gripper.open_threshold <= gripper.close_threshold <= 1.0:
        raise ProfileError(
            f"{source}: need 0 <= gripper.open_threshold <= close_threshold <= 1, got "
            f"{gripper.open_threshold}, {gripper.close_threshold}"
        )
    orientation = part("orientation", OrientationSpec, ("feature", "start", "format"))
    if orientation is not None and orientation.format not in ORIENTATION_FORMATS:
        raise ProfileError(
            f"{source}: orientation.format {orientation.format!r} unknown; valid: {list(ORIENTATION_FORMATS)}"
        )
    fk = part("fk", FKSpec, ("mjcf", "wrist_body", "feature", "start", "stop"))
    if orientation is None and fk is None:
        raise ProfileError(
            f"{source}: give either 'orientation' (feature, start, format) or 'fk' (MJCF + joints)"
        )
    position = part("position", SliceSpec, ("feature", "start", "stop"))
    axis = tuple(float(x) for x in data.get("approach_axis", (0.0, 0.0, 1.0)))
    up = tuple(float(x) for x in data.get("up_axis", (0.0, 0.0, 1.0)))
    left = tuple(float(x) for x in data.get("left_axis", (0.0, 1.0, 0.0)))
    for nm, vec in (("approach_axis", axis), ("up_axis", up), ("left_axis", left)):
        if len(vec) != 3 or sum(v * v for v in vec) < 1e-12:
            raise ProfileError(f"{source}: {nm} must be a non-zero 3-vector, got {list(vec)}")
    return Profile(
        name=str(data.get("name", source)),
        gripper=gripper,
        orientation=orientation,
        fk=fk,
        position=position,
        approach_axis=axis,  # type: ignore[arg-type]
        up_axis=up,  # type: ignore[arg-type]
        left_axis=left,  # type: ignore[arg-type]
        object_source=str(data.get("object_source", "task")),
        description=str(data.get("description", "")),
        notes=tuple(data.get("notes", ())),
    )


def get_builtin(name: str) -> Profile:
    """A built-in profile by name.

    Raises:
        ProfileError: unknown name (the message lists the built-ins).
    """
    try:
        return BUILTIN_PROFILES[name]
    except KeyError:
        raise ProfileError(
            f"unknown profile {name!r}; built-ins: {', '.join(BUILTIN_PROFILES)} "
            "(or pass a path to a YAML/JSON profile file)"
        ) from None


def load_profile(spec: str | Path | Profile) -> Profile:
    """A built-in name, a path to a ``.yaml``/``.yml``/``.json`` profile file, or a :class:`Profile`.

    Example file::

        base: robosuite-panda          # optional: start from a built-in
        name: my-panda
        gripper: {feature: action, indices: [6], open_value: -1, closed_value: 1}
        approach_axis: [0, 0, 1]

    Raises:
        ProfileError: unknown name, unreadable file, or invalid content.
    """
    if isinstance(spec, Profile):
        return spec
    text = str(spec)
    if text in BUILTIN_PROFILES:
        return BUILTIN_PROFILES[text]
    path = Path(text)
    if path.suffix.lower() not in (".yaml", ".yml", ".json"):
        return get_builtin(text)
    if not path.is_file():
        raise ProfileError(f"profile file {path} does not exist")
    try:
        raw = path.read_text()
        if path.suffix.lower() == ".json":
            data = json.loads(raw)
        else:
            import yaml

            data = yaml.safe_load(raw)
    except (OSError, ValueError) as exc:
        raise ProfileError(f"cannot read profile {path}: {exc}") from exc
    return profile_from_dict(data, source=str(path))


def check_profile_fits(profile: Profile, features: dict[str, dict[str, Any]]) -> list[str]:
    """Problems that make ``profile`` unusable on a dataset with these ``features`` (empty: it fits)."""
    problems: list[str] = []

    def need(feature: str, stop: int, what: str) -> None:
        spec = features.get(feature)
        if spec is None:
            problems.append(
                f"{what}: feature {feature!r} is not in the dataset (it has: {', '.join(features)})"
            )
            return
        shape = spec.get("shape") or [1]
        width = int(shape[0]) if len(shape) else 1
        if stop > width:
            problems.append(f"{what}: needs {feature}[..{stop}] but {feature} has width {width}")

    if profile.position is not None:
        need(profile.position.feature, profile.position.stop, "position")
    if profile.orientation is not None:
        need(
            profile.orientation.feature,
            profile.orientation.stop,
            f"orientation ({profile.orientation.format})",
        )
    if profile.fk is not None:
        need(profile.fk.feature, profile.fk.stop, "fk joint positions")
        if not Path(profile.fk.mjcf).is_file():
            problems.append(f"fk: MJCF file {profile.fk.mjcf} does not exist")
    need(profile.gripper.feature, max(profile.gripper.indices) + 1, "gripper")
    return problems
