"""Locomotion as a skill: ``walk_forward(meters)`` on the quadruped, with ROAM behavior selection.

A :class:`LocomotionSkill` holds one ROAM-prepared behavior set (the shipped behaviors of a ROAM suite,
``steer/assets/roam/<suite>``, with their ROAM-fine-tuned critics) and walks the quadruped of that suite's
single-life test schedule (joint stiffness or foot friction changing every K steps) forward, choosing a
behavior at every step by a softmax over their values and fine-tuning the chosen one online
(``steer.roam.deploy.run_life``). :meth:`LocomotionSkill.values` gives the behaviors' values of the current
state: a planner's feasibility signal (all low: the robot is unlikely to make progress).
:func:`locomotion_api_description` gives ``walk_forward`` and ``values`` as data for planner system prompts
(generated from the signatures and docstrings below, like :func:`skills_api.session.api_description`).

Example::

    skill = LocomotionSkill("friction")
    result = skill.walk_forward(1.0, seed=0)
    print(result.reached, result.steps, result.falls, result.distance)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

from skills_api.errors import LocomotionError
from skills_api.session import describe_api

#: The ROAM suites a locomotion skill can run on (``sim_scenes.quadruped.SUITES``).
LOCOMOTION_SUITES: tuple[str, ...] = ("stiffness", "friction")

#: The locomotion functions a planner is told about, in the order the system prompt lists them.
LOCOMOTION_API: tuple[str, ...] = ("walk_forward", "values")


@dataclass
class WalkResult:
    """What one ``walk_forward`` call did.

    Attributes:
        reached: the robot covered ``meters`` within ``max_steps``.
        steps: control steps taken (20 Hz).
        falls: falls (each followed by a recovery to standing).
        distance: metres covered along the walking direction.
        behaviors: behavior names, in the order of ``probabilities``' columns.
        probabilities: per step, the selection softmax over the behaviors.
        chosen: per step, the index of the behavior that acted.
    """

    reached: bool
    steps: int
    falls: int
    distance: float
    behaviors: list[str] = field(default_factory=list)
    probabilities: list[list[float]] = field(default_factory=list)
    chosen: list[int] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "distance": round(self.distance, 4)}


class LocomotionSkill:
    """ROAM locomotion on one suite's quadruped (loads torch and the behaviors on first use).

    Args:
        suite: ``stiffness`` or ``friction``.
        behaviors_dir: a behavior set from ``steer roam pretrain`` (default: the shipped one).
        online_finetune: fine-tune the chosen behavior online while walking (ROAM's deployment).

    Raises:
        LocomotionError: unknown suite (the message lists the valid ones).
    """

    def __init__(
        self, suite: str = "friction", behaviors_dir: str | None = None, online_finetune: bool = True
    ):
        if suite not in LOCOMOTION_SUITES:
            raise LocomotionError(
                f"unknown locomotion suite {suite!r}; valid: {', '.join(LOCOMOTION_SUITES)}"
            )
        self.suite = suite
        self.behaviors_dir = behaviors_dir
        self.online_finetune = online_finetune
        self._prepared: Any = None

    def _prepare(self) -> Any:
        if self._prepared is None:
            from pathlib import Path

            from steer.roam.behaviors import BehaviorSet, default_dir
            from steer.roam.deploy import prepare
            from steer.roam.finetune import FinetuneConfig, roam_agents

            path = Path(self.behaviors_dir) if self.behaviors_dir else default_dir(self.suite)
            bset = BehaviorSet.load(path, self.suite)
            ft = FinetuneConfig()
            self._prepared = prepare("roam", bset, ft, roam_agents(bset, path, ft))
        return self._prepared

    def values(self, seed: int = 0) -> dict[str, float]:
        """Each behavior's value (name -> its critic ensemble's estimate over 5 sampled actions) at the start of a walk from scene seed `seed`: a feasibility signal, the higher the better; if all are low the robot is unlikely to make progress."""
        from sim_scenes.quadruped import get_suite
        from steer.roam.deploy import make_life_env
        from steer.roam.selection import BehaviorStack

        prepared = self._prepare()
        env = make_life_env(get_suite(self.suite), prepared.spring_reference, prepared.setup)
        obs, _ = env.reset(seed=seed)
        v = BehaviorStack(prepared.agents, seed=seed).values(obs)[:, 0]
        return {name: round(float(x), 4) for name, x in zip(prepared.names, v.tolist(), strict=True)}

    def walk_forward(self, meters: float, seed: int = 0, max_steps: int = 2000) -> WalkResult:
        """Walk the quadruped `meters` forward from a fresh start (scene seed `seed`) in at most `max_steps` control steps (20 Hz): every step ROAM picks a behavior by a softmax over their values and (unless the skill was made with `online_finetune=False`) fine-tunes it online. Returns whether it got there, the steps, falls and distance, and the behavior probabilities over time.

        Raises:
            LocomotionError: `meters` not positive or `max_steps` below 1.
        """
        if not meters > 0:
            raise LocomotionError(f"walk_forward: meters must be positive, got {meters}")
        if max_steps < 1:
            raise LocomotionError(f"walk_forward: max_steps must be at least 1, got {max_steps}")
        from steer.roam.deploy import DeployConfig, run_life

        prepared = self._prepare()
        cfg = DeployConfig(cap=int(max_steps), goal_m=float(meters), online_finetune=self.online_finetune)
        res = run_life(prepared, self.suite, replace(cfg, seed=seed))
        return WalkResult(
            reached=res.reached,
            steps=res.steps,
            falls=res.falls,
            distance=res.distance,
            behaviors=list(prepared.names),
            probabilities=res.probs,
            chosen=res.chosen,
        )


def locomotion_api_description() -> list[dict[str, Any]]:
    """The locomotion API generated from :class:`LocomotionSkill`'s own signatures and docstrings.

    Returns ``{"name", "signature", "doc", "choices"}`` for ``walk_forward`` and ``values``
    (:data:`LOCOMOTION_API`), then the fields of :class:`WalkResult` under a doc-less pseudo-entry; pass it to
    :func:`planner_prompts.render_system_prompt` as ``locomotion_api``.
    """
    return describe_api(LocomotionSkill, LOCOMOTION_API, (WalkResult,))
