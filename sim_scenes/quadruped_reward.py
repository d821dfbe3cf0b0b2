"""The ROAM authors' walking reward (their ``JoystickPolicySeperateRewardProvider``, gchada/ROAM ``sim/``).

Per control step, from the (delayed) robot state ``s`` and the new joint targets ``q*``::

    r = 15 * r_v * up - P_qpos - P_energy - P_torque - P_roll - P_pitch - P_diagonal - P_shoulder + 5 * r_yaw

- ``r_v = 1 - |clip(v_x - 1, -1, 1)|^1.6`` with ``v_x`` the forward velocity projected on the ground (plus
  N(0, ``velocity_noise``), as the authors' velocity estimate), target 1 m/s; ``up = (0.5 cos + 0.5)^2`` of
  the trunk's tilt.
- ``P_qpos = 10 (1 - prod_j tol(q_j))``: dm_control's Gaussian tolerance, 1 within ``q_stand ± m_j`` and
  0.6 at another ``m_j`` beyond (``m`` = 0.2 abduction, 0.4 thigh and calf).
- ``P_roll = 0.6 |w_x|^1.4 - 0.5`` and ``P_pitch`` likewise (body rates); ``P_energy = 0.008 (sum |qd tau| - 50)``;
  ``P_torque = 0.005 (|tau_pd - tau_pd_prev|^1.5 - 150)`` with ``tau_pd = 40 (q* - q) - 5 qd``. The offsets
  make a still robot earn +0.5, +0.5, +0.4 and +0.75 from them.
- ``P_diagonal = 0.1 (|FR - RL| + |FL - RR|) (0.5 + |v|)`` and ``P_shoulder = -0.15 (|FR - FL| + 2 |RR - RL|)
  (0.5 + |v|)`` over thigh and calf velocities: diagonal legs moving alike and left and right legs apart, a
  trot. (The authors' sign makes the shoulder term a bonus; it is kept, since it is what trained their gait.)
- ``r_yaw``: a near-quadratic bound on the mean absolute yaw change of the last 5 steps (1.1 at none, 0.2 at
  45°/s and beyond), which keeps the robot walking straight.

A still, upright robot earns about 7.65 per step; walking at 1 m/s about 22. With a discount of 0.99 the
values of good states come out near the paper's ~780.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RewardWeights:
    """ROAM's simulated reward weights (table 4). The project's reward multiplies its penalties by the
    control period; the authors' (:class:`AuthorsRewardWeights`) applies them per step, with offsets."""

    target_velocity: float = 1.0
    energy: float = 0.008
    qpos: float = 10.0
    smooth_torque: float = 0.005
    pitch_rate: float = 0.6
    roll_rate: float = 0.6
    joint_diagonal: float = 0.1
    joint_shoulder: float = 0.15


@dataclass(frozen=True)
class AuthorsRewardWeights(RewardWeights):
    """Table 4's weights plus what the authors' code adds: the velocity scale and the yaw term."""

    velocity_scale: float = 15.0
    yaw: float = 5.0
    yaw_steps: int = 5


#: Half-width of the qpos tolerance per part (abduction, thigh, calf), the authors' ``joint_qpos_offset``.
QPOS_MARGIN = np.array([0.2, 0.4, 0.4] * 4)
_TOLERANCE_SCALE = np.sqrt(-2.0 * np.log(0.6))  # dm_control's Gaussian sigmoid, 0.6 at the margin


def near_quadratic_bound(x: float, margin: float, power: float, value_at_margin: float, tail: bool) -> float:
    """The authors' ``near_quadratic_bound`` about a target of 0: ``1 - (1 - v) |x/m|^p`` inside the margin.

    ``tail`` adds their "gaussian" out-of-margin activation, ``v exp(-(|x/m| - 1)^2 / 0.25)`` beyond it.
    """
    fract = abs(x) / margin
    inside = min(fract, 1.0)
    r = 1.0 - (1.0 - value_at_margin) * inside**power
    if tail:
        r += value_at_margin * np.exp(-((fract - inside) ** 2) / 0.25)
    return float(r)


class AuthorsReward:
    """The reward with its memory (the previous PD torque, recent yaw changes); :meth:`reset` per life.

    ``kp``, ``kd``: the scene's PD gains (the torque-change term is of the PD torque toward the new target).
    """

    def __init__(
        self,
        q_stand: np.ndarray,
        control_dt: float,
        kp: float,
        kd: float,
        weights: AuthorsRewardWeights | None = None,
    ):
        self.w = weights or AuthorsRewardWeights()
        self.kp, self.kd = kp, kd
        self.q_stand = q_stand
        self.yaw_margin = np.pi / 4 * control_dt  # 45°/s over one control step
        self._yaw_changes: deque[float] = deque(maxlen=self.w.yaw_steps)
        self._tau_prev = np.zeros(12)
        self._yaw_prev = 0.0

    def reset(self, tau: np.ndarray, yaw: float) -> None:
        self._yaw_changes.clear()
        self._tau_prev = np.asarray(tau, dtype=float).copy()
        self._yaw_prev = yaw

    def __call__(
        self, s, target: np.ndarray, vx: float, update: bool = True
    ) -> tuple[float, dict[str, float]]:
        """``s``: a :class:`sim_scenes.quadruped.RobotState`; ``vx``: the ground-projected forward velocity."""
        w = self.w
        r_v = 1.0 - abs(float(np.clip((vx - w.target_velocity) / w.target_velocity, -1.0, 1.0))) ** 1.6
        up = (0.5 * float(s.rot[2, 2]) + 0.5) ** 2
        out = np.maximum(np.abs(s.q - self.q_stand) - QPOS_MARGIN, 0.0) / QPOS_MARGIN
        qpos_ok = float(np.prod(np.exp(-0.5 * (out * _TOLERANCE_SCALE) ** 2)))
        tau_pd = self.kp * (target - s.q) - self.kd * s.qd
        qd = s.qd.reshape(4, 3)[:, 1:]  # FR FL RR RL x (thigh, calf)
        speed = 0.5 + float(np.linalg.norm(s.lin_vel))
        diagonal = float(np.linalg.norm(qd[0] - qd[3]) + np.linalg.norm(qd[1] - qd[2]))
        shoulder = float(np.linalg.norm(qd[0] - qd[1]) + 2 * np.linalg.norm(qd[2] - qd[3]))
        dyaw = abs(float(np.angle(np.exp(1j * (s.yaw - self._yaw_prev)))))
        mean_change = float(np.mean([*self._yaw_changes, dyaw][-w.yaw_steps :]))
        torque_change = float(np.linalg.norm(tau_pd - self._tau_prev))
        terms = {
            "forward_velocity": vx,
            "velocity": w.velocity_scale * r_v,
            "upright": up,
            "qpos": -w.qpos * (1.0 - qpos_ok),
            "energy": -w.energy * (float(np.sum(np.abs(s.qd * s.tau))) - 50.0),
            "smooth_torque": -w.smooth_torque * (torque_change**1.5 - 150.0),
            "roll_rate": -(w.roll_rate * abs(float(s.ang_vel[0])) ** 1.4 - 0.5),
            "pitch_rate": -(w.pitch_rate * abs(float(s.ang_vel[1])) ** 1.4 - 0.5),
            "joint_diagonal": -w.joint_diagonal * diagonal * speed,
            "joint_shoulder": w.joint_shoulder * shoulder * speed,
            "yaw": w.yaw * near_quadratic_bound(mean_change, self.yaw_margin, 1.6, 0.1, tail=True),
        }
        if update:
            self._yaw_changes.append(dyaw)
            self._tau_prev, self._yaw_prev = tau_pd, s.yaw
        reward = terms["velocity"] * up + sum(
            v for k, v in terms.items() if k not in ("forward_velocity", "velocity", "upright")
        )
        return float(reward), terms
