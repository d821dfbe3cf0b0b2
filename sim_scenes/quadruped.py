"""Go1-class quadruped locomotion scene in pure MuJoCo, after ROAM's simulated Go1 (Gymnasium-style API).

- **Control**: actions ``a`` in ``[-1, 1]^12`` are PD position targets around standing,
  ``q* = q_stand + a * action_fraction * (q_hi - q_lo) / 2`` (``action_fraction`` 0.3: the targets span 30% of
  each joint's range), clipped to the limits. 20 Hz control over 0.002 s physics: each control step runs 25
  physics steps of MuJoCo PD actuators (``Kp`` 40, ``Kd`` 5, torque-limited to Go1's motors) whose target is
  linearly interpolated from the joint positions at the start of the step to ``q*``.
- **Observation** (44,): joint positions (12), joint velocities (12), joint torques normalized by the motor
  limits (12), IMU roll, pitch, roll rate, pitch rate (4), foot contact normal forces normalized by the robot's
  weight and clipped to [0, 2] (4).
- **Reward** (ROAM appendix A.4/table 4): ``r_v * r_ori`` with ``r_v = 1 - |(v_x - v_t) / v_t|^1.6``
  (``v_x``: local forward velocity projected on the ground, target 1 m/s) and
  ``r_ori = (0.5 cos + 0.5)^2`` (``cos``: body-up versus world-up), minus penalties integrated over the control
  step (``dt`` = 0.05 s times the rate): energy ``sum |tau * qdot|`` (0.008), nominal pose
  ``1 - prod_j max(0, 1 - (dq_j / m_j)^2)`` with ``m_j`` half of joint j's physical range (the robot's
  action limits before the 30% clip; 10.0), torque change
  ``sum (tau - tau_prev)^2`` (0.005), pitch rate² (0.6), roll rate² (0.6), diagonal legs' thigh and calf
  difference² (0.1), abduction ("shoulder") deviation² (0.15). Each term is in ``info["reward_terms"]``.
- **Termination**: ``|roll|`` or ``|pitch|`` above 30° (optionally trunk height below ``min_height``);
  truncation after ``max_episode_steps``.
- **Perturbations** (:class:`Perturbation`): per-joint stiffness (a MuJoCo joint spring pulling toward the
  joint's zero, the leg straight, as MuJoCo's default spring reference does in the ROAM authors' code; or
  toward the standing pose, ``QuadrupedConfig.spring_reference``) and per-foot sliding friction (foot geoms
  have priority over the floor, so their friction is the contact's); a :class:`PerturbationSchedule` cycles
  conditions every K control steps of the *life* (the counter survives :meth:`QuadrupedEnv.recover` after a
  fall). :data:`SUITES` holds ROAM's stiffness
  and friction suites: prior conditions, the single-life schedule, the goal and the relevant priors.

Example::

    env = QuadrupedEnv(QuadrupedConfig(perturbation=Perturbation(stiffness={"FR_calf": 10.0})))
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.zeros(12))
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sim_scenes.errors import SceneError
from sim_scenes.quadruped_model import (
    AUTHORS,
    JOINT_NAMES,
    LEGS,
    PROJECT,
    Go1Params,
    build_spec,
    finalize_spec,
    joint_limits,
    stand_pose,
    standing_height,
    torque_limits,
)
from sim_scenes.quadruped_reward import AuthorsReward, AuthorsRewardWeights, RewardWeights

OBS_DIM = 44
ACT_DIM = 12
#: Where a stiff joint's spring pulls (:attr:`QuadrupedConfig.spring_reference`).
SPRING_REFERENCES: tuple[str, ...] = ("zero", "stand")
_JOINT_ALIASES = {"knee": "calf", "body": "hip", "abduction": "hip"}


def canonical_joint(name: str) -> str:
    """``"FR_knee"`` -> ``"FR_calf"``; raises :class:`SceneError` naming the valid joints when unknown."""
    leg, _, part = name.partition("_")
    full = f"{leg}_{_JOINT_ALIASES.get(part, part)}"
    if full not in JOINT_NAMES:
        raise SceneError(f"unknown joint {name!r}; use one of {', '.join(JOINT_NAMES)} (knee = calf)")
    return full


def canonical_foot(name: str) -> str:
    """``"FR"`` or ``"FR_foot"`` -> ``"FR"``; raises :class:`SceneError` for anything else."""
    leg = name.removesuffix("_foot")
    if leg not in LEGS:
        raise SceneError(f"unknown foot {name!r}; use one of {', '.join(LEGS)}")
    return leg


@dataclass(frozen=True)
class Perturbation:
    """A dynamics condition: joint spring stiffness (N·m/rad) per joint, sliding friction per foot.

    Joints and feet not named keep the nominal values (stiffness 0, friction ``QuadrupedConfig.foot_friction``).
    """

    stiffness: dict[str, float] = field(default_factory=dict)
    friction: dict[str, float] = field(default_factory=dict)
    name: str = ""

    def __post_init__(self) -> None:
        stiff = {canonical_joint(k): float(v) for k, v in self.stiffness.items()}
        fric = {canonical_foot(k): float(v) for k, v in self.friction.items()}
        for k, v in stiff.items():
            if not np.isfinite(v) or v < 0:
                raise SceneError(f"stiffness of {k} must be a finite number >= 0, got {v}")
        for k, v in fric.items():
            if not np.isfinite(v) or v < 0:
                raise SceneError(f"friction of foot {k} must be a finite number >= 0, got {v}")
        object.__setattr__(self, "stiffness", stiff)
        object.__setattr__(self, "friction", fric)
        if not self.name:
            parts = [f"{k} stiffness {v:g}" for k, v in stiff.items()]
            parts += [f"{k} friction {v:g}" for k, v in fric.items()]
            object.__setattr__(self, "name", ", ".join(parts) or "nominal")


@dataclass(frozen=True)
class PerturbationSchedule:
    """Conditions cycled every ``every`` control steps of a life: condition ``(t // every) % len``."""

    conditions: tuple[Perturbation, ...]
    every: int

    def __post_init__(self) -> None:
        if not self.conditions:
            raise SceneError("a perturbation schedule needs at least one condition")
        if self.every < 1:
            raise SceneError(f"schedule period must be >= 1 control step, got {self.every}")

    def index_at(self, life_step: int) -> int:
        """Index of the condition active at ``life_step``."""
        return (life_step // self.every) % len(self.conditions)


@dataclass(frozen=True)
class Suite:
    """A ROAM evaluation suite: prior conditions (one behavior each), the single-life schedule, the goal.

    ``relevant[c]`` lists the prior indices counted as relevant while test condition ``c`` is active (for
    behavior-selection accuracy).
    """

    name: str
    priors: tuple[Perturbation, ...]
    test: PerturbationSchedule
    goal_m: float
    relevant: tuple[tuple[int, ...], ...]


def _stiffness_suite() -> Suite:
    joints = ("FR_hip", "FR_calf", "FL_hip", "FL_calf", "RR_hip", "RR_calf", "RL_hip", "RL_thigh", "RL_calf")
    priors = tuple(Perturbation(stiffness={j: 10.0}, name=f"stiff {j}") for j in joints)
    test_joints = ("RR_thigh", "FL_thigh", "FR_thigh")
    adjacent = {"FR": ("FL", "RR"), "FL": ("FR", "RL"), "RR": ("RL", "FR"), "RL": ("RR", "FL")}
    relevant = []
    for tj in test_joints:
        leg, part = tj.split("_")
        rel = [
            i
            for i, j in enumerate(joints)
            if (j.split("_")[0] == leg) or (j.split("_")[1] == part and j.split("_")[0] in adjacent[leg])
        ]
        relevant.append(tuple(rel))
    test = PerturbationSchedule(
        tuple(Perturbation(stiffness={j: 15.0}, name=f"stiff {j}") for j in test_joints), every=100
    )
    return Suite("stiffness", priors, test, goal_m=10.0, relevant=tuple(relevant))


def _friction_suite() -> Suite:
    priors = tuple(Perturbation(friction={leg: 0.4}, name=f"slippery {leg}") for leg in LEGS)
    a = Perturbation(friction={"RR": 0.1}, name="RR friction 0.1")
    b = Perturbation(friction={"FL": 0.01, "RR": 0.1}, name="FL friction 0.01, RR 0.1")
    relevant = ((LEGS.index("RR"),), (LEGS.index("FL"), LEGS.index("RR")))
    return Suite("friction", priors, PerturbationSchedule((a, b), every=50), goal_m=10.0, relevant=relevant)


#: ROAM's simulated suites. Goal 10 m for both (the paper; the authors' code uses 5 m for friction).
SUITES: dict[str, Suite] = {"stiffness": _stiffness_suite(), "friction": _friction_suite()}


def get_suite(name: str) -> Suite:
    """The suite called ``name``; raises :class:`SceneError` listing the suites otherwise."""
    if name not in SUITES:
        raise SceneError(f"unknown suite {name!r}; choose from {', '.join(SUITES)}")
    return SUITES[name]


@dataclass(frozen=True)
class Setup:
    """How the scene turns actions into torques and states into observations, rewards and falls.

    ``model``: the robot's physical parameters. ``action_map``: "asymmetric" maps ``a`` in [-1, 1] to 30% of
    the way from the standing pose to each joint limit (the authors' ``RescaleActionAsymmetric``),
    "symmetric" to ±30% of the half-range about it. ``interpolate_from``: the PD target ramps to the new one
    from the previous "target" (the authors' code) or the "measured" joint positions. ``obs_delay_substeps``:
    observation, reward and fall checks read the state this many physics steps before the control step ends
    (the authors' 10-deep observation queue leaves it 9 substeps, 18 ms, old). ``foot_force_scale``: foot
    contact forces are divided by these (N, FR FL RR RL), or by the robot's weight and clipped to [0, 2]
    when ``None``. ``pitch_limits``: a fall is a pitch below the first or above the second (radians).
    ``get_up_keeps_heading``: a get-up after a fall stands the robot facing where it faced (the authors'
    resetter), else facing +x again.
    """

    name: str
    model: Go1Params
    action_map: str
    interpolate_from: str
    obs_delay_substeps: int
    foot_force_scale: tuple[float, float, float, float] | None
    reward: str
    velocity_noise: float
    roll_limit: float
    pitch_limits: tuple[float, float]
    reset_noise: float
    prior_episode_steps: int
    get_up_keeps_heading: bool


#: The ROAM authors' simulated Go1 (gchada/ROAM ``sim/``; docs/roam.md lists what still differs).
AUTHORS_SETUP = Setup(
    name="authors",
    model=AUTHORS,
    action_map="asymmetric",
    interpolate_from="target",
    obs_delay_substeps=9,
    foot_force_scale=(100.0, 100.0, 60.0, 60.0),
    reward="authors",
    velocity_noise=0.05,
    roll_limit=float(np.deg2rad(30.0)),
    pitch_limits=(float(np.deg2rad(-25.0)), float(np.deg2rad(20.0))),
    reset_noise=0.0,
    prior_episode_steps=600,
    get_up_keeps_heading=True,
)
#: The set-up the first shipped behaviors trained on (kept to run them).
PROJECT_SETUP = Setup(
    name="project",
    model=PROJECT,
    action_map="symmetric",
    interpolate_from="measured",
    obs_delay_substeps=0,
    foot_force_scale=None,
    reward="project",
    velocity_noise=0.0,
    roll_limit=float(np.deg2rad(30.0)),
    pitch_limits=(float(np.deg2rad(-30.0)), float(np.deg2rad(30.0))),
    reset_noise=0.05,
    prior_episode_steps=400,
    get_up_keeps_heading=False,
)
SETUPS: dict[str, Setup] = {"authors": AUTHORS_SETUP, "project": PROJECT_SETUP}


def get_setup(name: str) -> Setup:
    """The set-up called ``name``; raises :class:`SceneError` listing them otherwise."""
    if name not in SETUPS:
        raise SceneError(f"unknown quadruped set-up {name!r}; choose from {', '.join(SETUPS)}")
    return SETUPS[name]


@dataclass
class RobotState:
    """What observation, reward and fall checks read, captured at one physics step."""

    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    touch: np.ndarray
    rot: np.ndarray  # trunk orientation, world from body
    lin_vel: np.ndarray  # trunk linear velocity, world frame
    ang_vel: np.ndarray  # trunk angular velocity, body frame
    roll: float
    pitch: float
    yaw: float


@dataclass
class QuadrupedConfig:
    """Scene options. ``setup``: a name in :data:`SETUPS` ("authors", the default, or "project").

    ``foot_friction`` and ``reset_noise`` left ``None`` take the set-up's values (0.8 and none for the
    authors'). ``reward``: table 4's weights, for either set-up's reward. ``xml_path``: a user-supplied Go1 MJCF (menagerie names) instead of our own model; the
    set-up's contacts and motor limits still apply to it.
    """

    setup: str = "authors"
    xml_path: str | Path | None = None
    kp: float = 40.0
    kd: float = 5.0
    control_dt: float = 0.05
    physics_dt: float = 0.002
    action_fraction: float = 0.3
    foot_friction: float | None = None
    reward: RewardWeights = field(default_factory=RewardWeights)
    min_height: float | None = None
    max_episode_steps: int = 1000
    reset_noise: float | None = None
    perturbation: Perturbation | None = None
    schedule: PerturbationSchedule | None = None
    # "zero": a stiff joint's spring pulls toward the joint's zero (thigh and calf straight), MuJoCo's default
    # spring reference and what the ROAM authors' code gets by setting only the stiffness; at the standing
    # pose a thigh spring of 15 N·m/rad then pulls with 11.8 N·m and a calf spring of 10 with 16.7 N·m, which
    # the paper calls a frozen joint. "stand": toward the standing pose, which only adds to the PD's stiffness
    # about the same pose (the first shipped behavior sets trained with it).
    spring_reference: str = "zero"

    def __post_init__(self) -> None:
        get_setup(self.setup)
        if self.spring_reference not in SPRING_REFERENCES:
            raise SceneError(
                f"spring_reference must be one of {', '.join(SPRING_REFERENCES)}, got {self.spring_reference!r}"
            )
        if self.physics_dt <= 0 or self.control_dt < self.physics_dt:
            raise SceneError(
                f"need 0 < physics_dt <= control_dt, got {self.physics_dt} and {self.control_dt}"
            )
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6:
            raise SceneError(
                f"control_dt {self.control_dt} must be a multiple of physics_dt {self.physics_dt}"
            )
        if not 0 < self.action_fraction <= 1:
            raise SceneError(f"action_fraction must be in (0, 1], got {self.action_fraction}")
        if self.perturbation is not None and self.schedule is not None:
            raise SceneError("give either a fixed perturbation or a schedule, not both")


@dataclass(frozen=True)
class Box:
    """A Gymnasium-style box space (``low``, ``high``, ``shape``, ``sample``) without the dependency."""

    low: np.ndarray
    high: np.ndarray

    @property
    def shape(self) -> tuple[int, ...]:
        return self.low.shape

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.low, self.high).astype(np.float32)


class QuadrupedEnv:
    """The Go1-class locomotion environment (see the module docstring for control, observation, reward)."""

    def __init__(self, config: QuadrupedConfig | None = None) -> None:
        import mujoco

        self._mj = mujoco
        self.config = cfg = config or QuadrupedConfig()
        self.setup = setup = get_setup(cfg.setup)
        params = setup.model
        spec = build_spec(cfg.xml_path, params)
        spec.option.timestep = cfg.physics_dt
        self.model, names = finalize_spec(spec, cfg.kp, cfg.kd, params)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.n_sub = int(round(cfg.control_dt / cfg.physics_dt))
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names["joints"]]
        self._qadr = np.array([m.jnt_qposadr[j] for j in jids])
        self._dadr = np.array([m.jnt_dofadr[j] for j in jids])
        self._jids = np.array(jids)
        self._foot_geoms = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names["feet"]]
        )
        self._foot_sites = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot_site") for leg in LEGS]
        )
        self._touch_adr = np.array(
            [m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"{leg}_touch")] for leg in LEGS]
        )
        root = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if not root:
            raise SceneError("the quadruped model has no free joint on its trunk")
        self._root_q = int(m.jnt_qposadr[root[0]])
        self._root_d = int(m.jnt_dofadr[root[0]])
        self._trunk = int(m.jnt_bodyid[root[0]])
        self.q_stand = stand_pose(params)
        self.q_lo, self.q_hi = joint_limits(params)
        self.tau_max = torque_limits(params)
        # a = +1 / -1: this fraction of the way to the upper / lower limit, or of the half-range either way
        if setup.action_map == "asymmetric":
            self.action_up = cfg.action_fraction * (self.q_hi - self.q_stand)
            self.action_down = cfg.action_fraction * (self.q_stand - self.q_lo)
        else:
            self.action_up = self.action_down = cfg.action_fraction * (self.q_hi - self.q_lo) / 2.0
        self._qpos_margin = (self.q_hi - self.q_lo) / 2.0
        self.weight = float(np.sum(m.body_mass) * 9.81)
        self._base_friction = m.geom_friction[self._foot_geoms].copy()
        self._base_friction[:, 0] = params.foot_friction if cfg.foot_friction is None else cfg.foot_friction
        self.reset_noise = setup.reset_noise if cfg.reset_noise is None else cfg.reset_noise
        self.stand_height = standing_height(params) + 0.005
        self._authors_reward = (
            AuthorsReward(
                self.q_stand, cfg.control_dt, cfg.kp, cfg.kd, AuthorsRewardWeights(**asdict(cfg.reward))
            )
            if setup.reward == "authors"
            else None
        )
        self._prev_target = self.q_stand.copy()
        self._state: RobotState | None = None
        self.action_space = Box(-np.ones(ACT_DIM, np.float32), np.ones(ACT_DIM, np.float32))
        self.observation_space = Box(
            -np.full(OBS_DIM, np.inf, np.float32), np.full(OBS_DIM, np.inf, np.float32)
        )
        self._rng = np.random.default_rng()
        self._active: Perturbation | None = None
        self._condition = -1
        self.life_step = 0
        self.episode_step = 0
        self._tau_prev = np.zeros(ACT_DIM)
        self._x0 = 0.0

    # ----------------------------------------------------------------- perturbations
    def apply_perturbation(self, p: Perturbation | None) -> None:
        """Set joint stiffness and foot friction to ``p`` (``None``: nominal).

        Springs pull toward the joint's zero or the standing pose (``QuadrupedConfig.spring_reference``).
        """
        m = self.model
        m.jnt_stiffness[self._jids] = 0.0
        m.qpos_spring[self._qadr] = 0.0 if self.config.spring_reference == "zero" else self.q_stand
        m.geom_friction[self._foot_geoms] = self._base_friction
        if p is not None:
            for name, k in p.stiffness.items():
                m.jnt_stiffness[self._jids[JOINT_NAMES.index(name)]] = k
            for leg, mu in p.friction.items():
                m.geom_friction[self._foot_geoms[LEGS.index(leg)], 0] = mu
        self._active = p

    @property
    def active_perturbation(self) -> Perturbation | None:
        """The condition in force now."""
        return self._active

    @property
    def condition_index(self) -> int:
        """Index of the schedule's active condition (-1 without a schedule)."""
        return self._condition

    def _update_schedule(self) -> None:
        sched = self.config.schedule
        if sched is None:
            return
        c = sched.index_at(self.life_step)
        if c != self._condition:
            self._condition = c
            self.apply_perturbation(sched.conditions[c])

    # ----------------------------------------------------------------- state
    def _place_standing(self, x: float, y: float, noise: float, yaw: float = 0.0) -> None:
        d = self.data
        d.qpos[:] = self.model.qpos0
        d.qvel[:] = 0.0
        d.qpos[self._root_q : self._root_q + 3] = (x, y, self.stand_height)
        d.qpos[self._root_q + 3 : self._root_q + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
        q = self.q_stand + (self._rng.uniform(-noise, noise, ACT_DIM) if noise > 0 else 0.0)
        d.qpos[self._qadr] = np.clip(q, self.q_lo, self.q_hi)
        d.ctrl[:] = self.q_stand
        self._mj.mj_forward(self.model, d)
        self._tau_prev = np.zeros(ACT_DIM)
        self._prev_target = self.q_stand.copy()
        self._state = self._read_state()
        if self._authors_reward is not None:
            self._authors_reward.reset(self._state.tau, self._state.yaw)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Start a new life: standing at the origin (joint noise ``reset_noise``), life counter 0."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.life_step = 0
        self.episode_step = 0
        self._condition = -1
        if self.config.schedule is not None:
            self._update_schedule()
        else:
            self.apply_perturbation(self.config.perturbation)
        self._place_standing(0.0, 0.0, self.reset_noise)
        self._x0 = 0.0
        return self._obs(self._state), self._info()

    def recover(self) -> np.ndarray:
        """After a fall in a single life: stand up again where the trunk is (a get-up controller).

        The authors' set-up keeps the heading (their resetter restores the last position and yaw); the
        project's faces +x again. The life counter, the schedule and the distance covered are kept; the
        episode counter restarts.
        """
        x, y = self.data.qpos[self._root_q], self.data.qpos[self._root_q + 1]
        yaw = self.heading if self.setup.get_up_keeps_heading else 0.0
        self.episode_step = 0
        self._place_standing(float(x), float(y), 0.0, yaw)
        return self._obs(self._state)

    @property
    def x_position(self) -> float:
        """Trunk x (m) in the world."""
        return float(self.data.qpos[self._root_q])

    @property
    def distance(self) -> float:
        """Forward distance (m) covered since :meth:`reset`."""
        return self.x_position - self._x0

    @property
    def radial_distance(self) -> float:
        """Straight-line distance (m) in the ground plane from where :meth:`reset` stood the robot.

        The ROAM authors' code tests its goal with this (``sqrt(x^2 + y^2)``), so a robot that has turned
        (its reward pays for walking in its own forward direction, whichever way that points) still gets there.
        """
        x, y = self.data.qpos[self._root_q], self.data.qpos[self._root_q + 1]
        return float(np.hypot(x - self._x0, y))  # reset stands it at (x0, 0)

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self._qadr].copy()

    def foot_positions(self) -> np.ndarray:
        """World positions of the four foot sites, (4, 3), FR FL RR RL."""
        return self.data.site_xpos[self._foot_sites].copy()

    def roll_pitch(self) -> tuple[float, float]:
        w, x, y, z = self.data.qpos[self._root_q + 3 : self._root_q + 7]
        roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
        return float(roll), float(pitch)

    @property
    def heading(self) -> float:
        """The trunk's yaw in the world (radians, 0 = facing +x, the goal's direction; in ``(-pi, pi]``).

        Not in the observation (nor in ROAM's): a policy cannot see that it has turned, and its reward (forward
        velocity in its own frame) pays as well for walking the wrong way once it has.
        """
        w, x, y, z = self.data.qpos[self._root_q + 3 : self._root_q + 7]
        return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))

    def _read_state(self) -> RobotState:
        d = self.data
        rot = np.empty(9)
        self._mj.mju_quat2Mat(rot, d.qpos[self._root_q + 3 : self._root_q + 7])
        roll, pitch = self.roll_pitch()
        return RobotState(
            q=d.qpos[self._qadr].copy(),
            qd=d.qvel[self._dadr].copy(),
            tau=d.actuator_force.copy(),
            touch=d.sensordata[self._touch_adr].copy(),
            rot=rot.reshape(3, 3),
            lin_vel=d.qvel[self._root_d : self._root_d + 3].copy(),
            ang_vel=d.qvel[self._root_d + 3 : self._root_d + 6].copy(),
            roll=roll,
            pitch=pitch,
            yaw=self.heading,
        )

    def _obs(self, s: RobotState) -> np.ndarray:
        scale = self.setup.foot_force_scale
        feet = s.touch / np.array(scale) if scale else np.clip(s.touch / self.weight, 0.0, 2.0)
        return np.concatenate(
            [s.q, s.qd, s.tau / self.tau_max, (s.roll, s.pitch, s.ang_vel[0], s.ang_vel[1]), feet]
        ).astype(np.float32)

    def _info(self) -> dict:
        return {
            "x": self.x_position,
            "distance": self.distance,
            "life_step": self.life_step,
            "condition": self._condition,
            "perturbation": self._active.name if self._active else "nominal",
        }

    # ----------------------------------------------------------------- step
    def targets(self, action: np.ndarray) -> np.ndarray:
        """Joint position targets for ``action`` (clipped to [-1, 1], then to the joint limits)."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(ACT_DIM), -1.0, 1.0)
        delta = np.where(a >= 0, a * self.action_up, a * self.action_down)
        return np.clip(self.q_stand + delta, self.q_lo, self.q_hi)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One 20 Hz control step; returns ``(obs, reward, terminated, truncated, info)``.

        Raises:
            SceneError: the action is not 12 finite numbers.
        """
        a = np.asarray(action, dtype=np.float64)
        if a.size != ACT_DIM or not np.all(np.isfinite(a)):
            raise SceneError(f"action must be {ACT_DIM} finite numbers in [-1, 1], got shape {a.shape}")
        self._update_schedule()
        m, d, mj = self.model, self.data, self._mj
        target = self.targets(a)
        setup = self.setup
        start = self._prev_target if setup.interpolate_from == "target" else d.qpos[self._qadr].copy()
        n = self.n_sub
        read_at = max(n - setup.obs_delay_substeps, 1)
        for k in range(1, n + 1):
            d.ctrl[:] = start + (target - start) * (k / n)
            mj.mj_step(m, d)
            if k == read_at:
                self._state = s = self._read_state()
        self._prev_target = target
        self.life_step += 1
        self.episode_step += 1
        reward, terms = self._reward(s, target)
        cfg = self.config
        down, up = setup.pitch_limits
        terminated = abs(s.roll) > setup.roll_limit or not down <= s.pitch <= up
        if cfg.min_height is not None and d.qpos[self._root_q + 2] < cfg.min_height:
            terminated = True
        truncated = bool(cfg.max_episode_steps and self.episode_step >= cfg.max_episode_steps)
        info = self._info()
        info["reward_terms"] = terms
        return self._obs(s), float(reward), bool(terminated), truncated and not terminated, info

    def reward_terms(self) -> dict[str, float]:
        """The reward's terms at the current state, without velocity noise (:meth:`step` puts the terms of
        each step in ``info["reward_terms"]``)."""
        return self._reward(self._read_state(), self._prev_target, update=False)[1]

    def _reward(
        self, s: RobotState, target: np.ndarray, update: bool = True
    ) -> tuple[float, dict[str, float]]:
        v_local = s.rot.T @ s.lin_vel
        vx = float(v_local[0] * np.cos(s.pitch))
        if self._authors_reward is not None:
            if update and self.setup.velocity_noise > 0:
                vx += float(self._rng.normal(0.0, self.setup.velocity_noise))
            return self._authors_reward(s, target, vx, update)
        return self._project_reward(s, vx, update)

    def _project_reward(self, s: RobotState, vx: float, update: bool) -> tuple[float, dict[str, float]]:
        w, dt = self.config.reward, self.config.control_dt
        R = s.rot
        vt = w.target_velocity
        r_v = 1.0 - abs((vx - vt) / vt) ** 1.6
        cos_up = float(R[2, 2])
        r_ori = (0.5 * cos_up + 0.5) ** 2
        q, qd, tau = s.q, s.qd, s.tau
        close = np.clip(1.0 - ((q - self.q_stand) / self._qpos_margin) ** 2, 0.0, 1.0)
        qpos_pen = 1.0 - float(np.prod(close))
        ang = s.ang_vel
        qq = q.reshape(4, 3)  # FR FL RR RL x hip thigh calf
        diag = float(np.sum((qq[0, 1:] - qq[3, 1:]) ** 2) + np.sum((qq[1, 1:] - qq[2, 1:]) ** 2))
        shoulder = float(np.sum((qq[:, 0] - self.q_stand[0]) ** 2))
        terms = {
            "forward_velocity": vx,
            "velocity": r_v,
            "upright": r_ori,
            "energy": -dt * w.energy * float(np.sum(np.abs(tau * qd))),
            "qpos": -dt * w.qpos * qpos_pen,
            "smooth_torque": -dt * w.smooth_torque * float(np.sum((tau - self._tau_prev) ** 2)),
            "pitch_rate": -dt * w.pitch_rate * float(ang[1] ** 2),
            "roll_rate": -dt * w.roll_rate * float(ang[0] ** 2),
            "joint_diagonal": -dt * w.joint_diagonal * diag,
            "joint_shoulder": -dt * w.joint_shoulder * shoulder,
        }
        if update:
            self._tau_prev = tau
        reward = r_v * r_ori + sum(
            v for k, v in terms.items() if k not in ("forward_velocity", "velocity", "upright")
        )
        return reward, terms


def raw_step_rate(env: QuadrupedEnv, n: int = 2000) -> float:
    """``mj_step`` calls per second on ``env``'s model with constant controls (the floor for :meth:`step`)."""
    import time

    mj = env._mj
    t = time.perf_counter()
    for _ in range(n):
        mj.mj_step(env.model, env.data)
    return n / (time.perf_counter() - t)
