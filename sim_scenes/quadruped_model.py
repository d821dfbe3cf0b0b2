"""A Go1-class quadruped as MJCF: our own model from Unitree Go1's published dimensions.

Primitive geoms only (box trunk, cylinder hips, capsule thighs and calves, sphere feet) with explicit link
inertias from the Go1 URDF (hip offsets ±0.1881 m / ±0.04675 m, thigh offset ±0.08 m, thigh and calf 0.213 m,
foot radius 0.023 m). What differs between set-ups (joint ranges, masses, damping, contacts, motor limits, the
standing pose) is a :class:`Go1Params`: :data:`AUTHORS`, the ROAM authors' simulated Go1 (the default), or
:data:`PROJECT`, the set-up the first shipped behaviors trained on.

:func:`build_spec` returns a :class:`mujoco.MjSpec` of the bare robot plus floor; :func:`finalize_spec` adds
what the locomotion scene needs to any Go1-like spec, ours or a user-supplied menagerie ``go1.xml``: a PD
position actuator per joint (``kp``, ``kd``, torque-limited), a touch sensor per foot, foot geoms that win the
friction mix against the floor (``priority``), and a floor when the file has none.

Joint order everywhere: FR, FL, RR, RL legs, each ``hip`` (abduction, x axis), ``thigh`` (y), ``calf`` (knee, y).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim_scenes.errors import SceneError

LEGS: tuple[str, ...] = ("FR", "FL", "RR", "RL")
PARTS: tuple[str, ...] = ("hip", "thigh", "calf")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{part}" for leg in LEGS for part in PARTS)
FOOT_NAMES: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEGS)

TRUNK_HALF = (0.1881, 0.04675, 0.057)
HIP_OFFSET = (0.1881, 0.04675)
THIGH_OFFSET = 0.08
LINK_LENGTH = 0.213
FOOT_RADIUS = 0.023


@dataclass(frozen=True)
class Go1Params:
    """The physical parameters of one Go1 set-up: joints, masses, contacts, motors, standing pose.

    ``stand_pose`` is per part; ``hip_splay`` is added to the right legs' abduction and subtracted from
    the left legs' (the authors' stand pose spreads the legs 0.1 rad outwards). ``torque_limit`` is per part.
    """

    joint_range: dict[str, tuple[float, float]]
    torque_limit: dict[str, float]
    stand_pose: dict[str, float]
    hip_splay: float
    masses: tuple[float, float, float, float]  # trunk, hip, thigh, calf (with foot)
    damping: dict[str, float]
    frictionloss: float
    armature: float
    foot_friction: float
    foot_condim: int
    foot_solimp: tuple[float, ...] | None
    link_friction: float
    link_condim: int
    cone: str  # "pyramidal" or "elliptic"
    impratio: float
    integrator: str


#: The ROAM authors' simulated Go1 (their ``go1.xml`` and control code, gchada/ROAM ``sim/``): Unitree SDK
#: joint ranges, their masses, damping 2 (abduction 1) and frictionloss 0.2, feet with friction 0.8, condim 6
#: and soft contacts under elliptic cones (impratio 100), and every motor clipped at 0.6 x 33.5 N·m (their
#: ``power_protect_factor`` times the fallback limit their code reads). Euler integration, as their XML.
AUTHORS = Go1Params(
    joint_range={"hip": (-1.047, 1.047), "thigh": (-0.663, 2.966), "calf": (-2.721, -0.837)},
    torque_limit={"hip": 20.1, "thigh": 20.1, "calf": 20.1},
    stand_pose={"hip": 0.0, "thigh": 0.7854, "calf": -1.6708},
    hip_splay=-0.1,
    masses=(4.801, 0.679, 0.899, 0.218),
    damping={"hip": 1.0, "thigh": 2.0, "calf": 2.0},
    frictionloss=0.2,
    armature=0.01,
    foot_friction=0.8,
    foot_condim=6,
    foot_solimp=(0.015, 1.0, 0.031, 0.5, 2.0),
    link_friction=0.6,
    link_condim=1,
    cone="elliptic",
    impratio=100.0,
    integrator="Euler",
)

#: The project's first Go1 (menagerie's ranges and masses, light joint damping, the motors' own limits).
#: The behaviors shipped before the authors' set-up trained on it.
PROJECT = Go1Params(
    joint_range={"hip": (-0.863, 0.863), "thigh": (-0.686, 4.501), "calf": (-2.818, -0.888)},
    torque_limit={"hip": 23.7, "thigh": 23.7, "calf": 35.55},
    stand_pose={"hip": 0.0, "thigh": 0.9, "calf": -1.8},
    hip_splay=0.0,
    masses=(5.204, 0.68, 1.009, 0.196 + 0.06),
    damping={"hip": 0.1, "thigh": 0.1, "calf": 0.1},
    frictionloss=0.05,
    armature=0.01,
    foot_friction=1.0,
    foot_condim=3,
    foot_solimp=None,
    link_friction=1.0,
    link_condim=3,
    cone="pyramidal",
    impratio=1.0,
    integrator="implicitfast",
)

#: Set-ups by name (``QuadrupedConfig.setup``).
MODELS: dict[str, Go1Params] = {"authors": AUTHORS, "project": PROJECT}


def _per_joint(values: dict[str, float]) -> np.ndarray:
    return np.array([values[p] for _ in LEGS for p in PARTS], dtype=float)


def joint_limits(params: Go1Params = AUTHORS) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper joint limits, (12,) each, in :data:`JOINT_NAMES` order."""
    lo = np.array([params.joint_range[p][0] for _ in LEGS for p in PARTS])
    hi = np.array([params.joint_range[p][1] for _ in LEGS for p in PARTS])
    return lo, hi


def stand_pose(params: Go1Params = AUTHORS) -> np.ndarray:
    """The nominal standing joint positions, (12,): right legs' abduction + ``hip_splay``, left legs' -."""
    q = _per_joint(params.stand_pose)
    for i, leg in enumerate(LEGS):
        q[3 * i] += params.hip_splay if leg[1] == "R" else -params.hip_splay
    return q


def torque_limits(params: Go1Params = AUTHORS) -> np.ndarray:
    """Per-joint torque limits (N·m), (12,)."""
    return _per_joint(params.torque_limit)


def standing_height(params: Go1Params = AUTHORS) -> float:
    """Trunk height (m) at which the standing pose puts the feet on the floor."""
    q = params.stand_pose
    return LINK_LENGTH * (np.cos(q["thigh"]) + np.cos(q["thigh"] + q["calf"])) + FOOT_RADIUS


def _leg_xml(leg: str, params: Go1Params) -> str:
    sx = 1.0 if leg[0] == "F" else -1.0
    sy = -1.0 if leg[1] == "R" else 1.0
    hx, hy = HIP_OFFSET[0] * sx, HIP_OFFSET[1] * sy
    ty = THIGH_OFFSET * sy
    L = LINK_LENGTH
    r = params.joint_range
    _, hip_mass, thigh_mass, calf_mass = params.masses
    return f"""
      <body name="{leg}_hip" pos="{hx} {hy} 0">
        <inertial pos="{-0.0054 * sx} {0.0019 * sy} 0" mass="{hip_mass}" diaginertia="0.00047 0.00081 0.00055"/>
        <joint name="{leg}_hip" damping="{params.damping["hip"]}" axis="1 0 0" range="{r["hip"][0]} {r["hip"][1]}"/>
        <geom type="cylinder" size="0.046 0.02" zaxis="0 1 0" rgba="0.3 0.3 0.3 1"/>
        <body name="{leg}_thigh" pos="0 {ty} 0">
          <inertial pos="-0.003 {-0.022 * sy} -0.027" mass="{thigh_mass}" diaginertia="0.0054 0.0053 0.0010"/>
          <joint name="{leg}_thigh" damping="{params.damping["thigh"]}" axis="0 1 0" range="{r["thigh"][0]} {r["thigh"][1]}"/>
          <geom type="capsule" fromto="0 0 0 0 0 {-L * 0.9}" size="0.0245" rgba="0.8 0.8 0.8 1"/>
          <body name="{leg}_calf" pos="0 0 {-L}">
            <inertial pos="0.0065 0 -0.120" mass="{calf_mass}" diaginertia="0.0016 0.0016 0.00004"/>
            <joint name="{leg}_calf" damping="{params.damping["calf"]}" axis="0 1 0" range="{r["calf"][0]} {r["calf"][1]}"/>
            <geom type="capsule" fromto="0 0 0 0 0 {-L * 0.85}" size="0.012" rgba="0.3 0.3 0.3 1"/>
            <geom name="{leg}_foot" type="sphere" pos="0 0 {-L}" size="{FOOT_RADIUS}" rgba="0.1 0.1 0.1 1"/>
            <site name="{leg}_foot_site" pos="0 0 {-L}" size="{FOOT_RADIUS + 0.004}"/>
          </body>
        </body>
      </body>"""


def model_xml(params: Go1Params = AUTHORS) -> str:
    """The bare Go1-class robot on a floor (no actuators or sensors: :func:`finalize_spec` adds them).

    Joint damping is per part (set on each joint); the feet's contact parameters come from ``params``.
    """
    legs = "".join(_leg_xml(leg, params) for leg in LEGS)
    z = standing_height(params) + 0.005
    tx, ty, tz = TRUNK_HALF
    p = params
    return f"""<mujoco model="go1_class">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="{p.integrator}" cone="{p.cone}" impratio="{p.impratio}"/>
  <default>
    <joint armature="{p.armature}" frictionloss="{p.frictionloss}"/>
    <geom contype="2" conaffinity="1" condim="{p.link_condim}" friction="{p.link_friction} 0.02 0.01"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="2" friction="1 0.005 0.0001"
          rgba="0.5 0.6 0.7 1"/>
    <body name="trunk" pos="0 0 {z:.4f}">
      <freejoint name="root"/>
      <inertial pos="0.0116 0.0007 0.0027" mass="{p.masses[0]}" diaginertia="0.0168 0.0630 0.0717"/>
      <geom name="trunk" type="box" size="{tx} {ty} {tz}" rgba="0.9 0.5 0.1 1"/>
      <site name="imu" pos="0 0 0"/>{legs}
    </body>
  </worldbody>
</mujoco>
"""


def build_spec(xml_path: str | Path | None = None, params: Go1Params = AUTHORS):
    """Our own Go1-class spec with ``params``, or a user-supplied Go1 MJCF (e.g. menagerie's) by path.

    Raises:
        SceneError: the file is missing or cannot be parsed by MuJoCo.
    """
    import mujoco

    if xml_path is None:
        return mujoco.MjSpec.from_string(model_xml(params))
    path = Path(xml_path)
    if not path.is_file():
        raise SceneError(f"quadruped model file {path} does not exist; pass a Go1 MJCF path or omit it")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # mujoco raises ValueError with the parser message
        raise SceneError(f"MuJoCo cannot parse {path}: {e}") from e


def _find(names: set[str], candidates: list[str]) -> str | None:
    for c in candidates:
        if c in names:
            return c
    return None


def finalize_spec(spec, kp: float, kd: float, params: Go1Params = AUTHORS):
    """Add PD actuators, foot touch sensors, foot friction priority and (if absent) a floor; compile.

    Joints are matched as ``FR_hip`` or menagerie's ``FR_hip_joint``; feet as ``FR_foot`` or menagerie's
    ``FR`` geom. Existing actuators and sensors are removed (the scene owns control).

    Returns:
        ``(model, names)`` where ``names`` maps ``"joints"`` and ``"feet"`` to the names found, in order.

    Raises:
        SceneError: a joint or foot geom is missing (the message lists what was looked for).
    """
    import mujoco

    for a in list(spec.actuators):
        spec.delete(a)
    for s in list(spec.sensors):
        spec.delete(s)
    joint_names = {j.name for j in spec.joints}
    geoms = {g.name: g for g in spec.geoms}
    joints, feet = [], []
    for name in JOINT_NAMES:
        found = _find(joint_names, [name, f"{name}_joint"])
        if found is None:
            raise SceneError(
                f"joint {name!r} (or {name}_joint) not in the model; found {sorted(joint_names)[:16]}; "
                "a Go1 MJCF with Unitree joint names is required"
            )
        joints.append(found)
    for leg in LEGS:
        found = _find(set(geoms), [f"{leg}_foot", leg])
        if found is None:
            raise SceneError(f"foot geom {leg}_foot (or {leg}) not in the model; name the foot spheres so")
        feet.append(found)
    if not any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.geoms):
        floor = spec.worldbody.add_geom()
        floor.name = "floor"
        floor.type = mujoco.mjtGeom.mjGEOM_PLANE
        floor.size = [0, 0, 0.05]
        floor.friction = [1.0, 0.005, 0.0001]
    for name in feet:
        g = geoms[name]
        g.priority = 1
        g.condim = params.foot_condim
        g.friction[0] = params.foot_friction
        if params.foot_solimp is not None:
            g.solimp = list(params.foot_solimp)
    sites = {s.name for s in spec.sites}
    for leg, foot in zip(LEGS, feet, strict=True):
        site = f"{leg}_foot_site"
        if site not in sites:
            g = geoms[foot]
            body = g.parent
            s = body.add_site()
            s.name = site
            s.pos = list(g.pos)
            s.size = [float(g.size[0]) + 0.004, 0, 0]
        sens = spec.add_sensor()
        sens.name = f"{leg}_touch"
        sens.type = mujoco.mjtSensor.mjSENS_TOUCH
        sens.objtype = mujoco.mjtObj.mjOBJ_SITE
        sens.objname = site
    for name, jn in zip(JOINT_NAMES, joints, strict=True):
        part = name.split("_")[1]
        lo, hi = params.joint_range[part]
        a = spec.add_actuator()
        a.name = name
        a.target = jn
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        gain = np.zeros(10)
        gain[0] = kp
        bias = np.zeros(10)
        bias[1], bias[2] = -kp, -kd
        a.gainprm = gain
        a.biasprm = bias
        a.ctrlrange = [lo, hi]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        t = params.torque_limit[part]
        a.forcerange = [-t, t]
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    try:
        model = spec.compile()
    except Exception as e:
        raise SceneError(f"the quadruped model does not compile: {e}") from e
    return model, {"joints": joints, "feet": feet}
