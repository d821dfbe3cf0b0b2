"""A Go1-class quadruped as MJCF: our own model from Unitree Go1's published dimensions and masses.

Primitive geoms only (box trunk, cylinder hips, capsule thighs and calves, sphere feet), explicit link inertias
from the Go1 URDF (trunk 5.204 kg, hip 0.68 kg, thigh 1.009 kg, calf 0.196 kg + foot 0.06 kg; hip offsets
±0.1881 m / ±0.04675 m, thigh offset ±0.08 m, thigh and calf 0.213 m, foot radius 0.023 m), Go1's joint ranges
and torque limits (23.7 N·m hip/thigh, 35.55 N·m calf). Total mass 12.6 kg.

:func:`build_spec` returns a :class:`mujoco.MjSpec` of the bare robot plus floor; :func:`finalize_spec` adds
what the locomotion scene needs to any Go1-like spec, ours or a user-supplied menagerie ``go1.xml``: a PD
position actuator per joint (``kp``, ``kd``, torque-limited), a touch sensor per foot, foot geoms that win the
friction mix against the floor (``priority``), and a floor when the file has none.

Joint order everywhere: FR, FL, RR, RL legs, each ``hip`` (abduction, x axis), ``thigh`` (y), ``calf`` (knee, y).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim_scenes.errors import SceneError

LEGS: tuple[str, ...] = ("FR", "FL", "RR", "RL")
PARTS: tuple[str, ...] = ("hip", "thigh", "calf")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{part}" for leg in LEGS for part in PARTS)
FOOT_NAMES: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEGS)

#: Go1 joint ranges (rad), per part.
JOINT_RANGE: dict[str, tuple[float, float]] = {
    "hip": (-0.863, 0.863),
    "thigh": (-0.686, 4.501),
    "calf": (-2.818, -0.888),
}
#: Go1 motor torque limits (N·m), per part.
TORQUE_LIMIT: dict[str, float] = {"hip": 23.7, "thigh": 23.7, "calf": 35.55}
#: Nominal standing pose (rad), per part (menagerie's "home" keyframe).
STAND_POSE: dict[str, float] = {"hip": 0.0, "thigh": 0.9, "calf": -1.8}

TRUNK_HALF = (0.1881, 0.04675, 0.057)
HIP_OFFSET = (0.1881, 0.04675)
THIGH_OFFSET = 0.08
LINK_LENGTH = 0.213
FOOT_RADIUS = 0.023
TRUNK_MASS = 5.204
HIP_MASS = 0.68
THIGH_MASS = 1.009
CALF_MASS = 0.196 + 0.06


def joint_limits() -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper joint limits, (12,) each, in :data:`JOINT_NAMES` order."""
    lo = np.array([JOINT_RANGE[p][0] for _ in LEGS for p in PARTS])
    hi = np.array([JOINT_RANGE[p][1] for _ in LEGS for p in PARTS])
    return lo, hi


def stand_pose() -> np.ndarray:
    """The nominal standing joint positions, (12,)."""
    return np.array([STAND_POSE[p] for _ in LEGS for p in PARTS])


def torque_limits() -> np.ndarray:
    """Per-joint torque limits (N·m), (12,)."""
    return np.array([TORQUE_LIMIT[p] for _ in LEGS for p in PARTS])


def standing_height() -> float:
    """Trunk height (m) at which the standing pose puts the feet on the floor."""
    q = STAND_POSE
    return LINK_LENGTH * (np.cos(q["thigh"]) + np.cos(q["thigh"] + q["calf"])) + FOOT_RADIUS


def _leg_xml(leg: str) -> str:
    sx = 1.0 if leg[0] == "F" else -1.0
    sy = -1.0 if leg[1] == "R" else 1.0
    hx, hy = HIP_OFFSET[0] * sx, HIP_OFFSET[1] * sy
    ty = THIGH_OFFSET * sy
    L = LINK_LENGTH
    r = {p: JOINT_RANGE[p] for p in PARTS}
    return f"""
      <body name="{leg}_hip" pos="{hx} {hy} 0">
        <inertial pos="{-0.0054 * sx} {0.0019 * sy} 0" mass="{HIP_MASS}" diaginertia="0.00047 0.00081 0.00055"/>
        <joint name="{leg}_hip" axis="1 0 0" range="{r["hip"][0]} {r["hip"][1]}"/>
        <geom type="cylinder" size="0.046 0.02" zaxis="0 1 0" rgba="0.3 0.3 0.3 1"/>
        <body name="{leg}_thigh" pos="0 {ty} 0">
          <inertial pos="-0.003 {-0.022 * sy} -0.027" mass="{THIGH_MASS}" diaginertia="0.0054 0.0053 0.0010"/>
          <joint name="{leg}_thigh" axis="0 1 0" range="{r["thigh"][0]} {r["thigh"][1]}"/>
          <geom type="capsule" fromto="0 0 0 0 0 {-L * 0.9}" size="0.0245" rgba="0.8 0.8 0.8 1"/>
          <body name="{leg}_calf" pos="0 0 {-L}">
            <inertial pos="0.0065 0 -0.120" mass="{CALF_MASS}" diaginertia="0.0016 0.0016 0.00004"/>
            <joint name="{leg}_calf" axis="0 1 0" range="{r["calf"][0]} {r["calf"][1]}"/>
            <geom type="capsule" fromto="0 0 0 0 0 {-L * 0.85}" size="0.012" rgba="0.3 0.3 0.3 1"/>
            <geom name="{leg}_foot" type="sphere" pos="0 0 {-L}" size="{FOOT_RADIUS}" rgba="0.1 0.1 0.1 1"/>
            <site name="{leg}_foot_site" pos="0 0 {-L}" size="{FOOT_RADIUS + 0.004}"/>
          </body>
        </body>
      </body>"""


def model_xml() -> str:
    """The bare Go1-class robot on a floor (no actuators or sensors: :func:`finalize_spec` adds them)."""
    legs = "".join(_leg_xml(leg) for leg in LEGS)
    z = standing_height() + 0.005
    tx, ty, tz = TRUNK_HALF
    return f"""<mujoco model="go1_class">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <default>
    <joint damping="0.1" armature="0.01" frictionloss="0.05"/>
    <geom contype="2" conaffinity="1" condim="3" friction="1 0.02 0.01"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="2" friction="1 0.005 0.0001"
          rgba="0.5 0.6 0.7 1"/>
    <body name="trunk" pos="0 0 {z:.4f}">
      <freejoint name="root"/>
      <inertial pos="0.0116 0.0007 0.0027" mass="{TRUNK_MASS}" diaginertia="0.0168 0.0630 0.0717"/>
      <geom name="trunk" type="box" size="{tx} {ty} {tz}" rgba="0.9 0.5 0.1 1"/>
      <site name="imu" pos="0 0 0"/>{legs}
    </body>
  </worldbody>
</mujoco>
"""


def build_spec(xml_path: str | Path | None = None):
    """Our own Go1-class spec, or a user-supplied Go1 MJCF (e.g. menagerie ``unitree_go1/go1.xml``) by path.

    Raises:
        SceneError: the file is missing or cannot be parsed by MuJoCo.
    """
    import mujoco

    if xml_path is None:
        return mujoco.MjSpec.from_string(model_xml())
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


def finalize_spec(spec, kp: float, kd: float):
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
        g.condim = 3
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
        lo, hi = JOINT_RANGE[part]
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
        t = TORQUE_LIMIT[part]
        a.forcerange = [-t, t]
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    try:
        model = spec.compile()
    except Exception as e:
        raise SceneError(f"the quadruped model does not compile: {e}") from e
    return model, {"joints": joints, "feet": feet}
