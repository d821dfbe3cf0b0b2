"""A ceiling for behavior selection: the oracle that is told which test condition is active.

No deployed method knows the active condition; each infers it from the state (ROAM from the behaviors' values,
HLC from a classifier). The oracle is told: for every test condition it uses the behavior that walks fastest
while that condition is held, measured beforehand by :func:`probe_behaviors` on seeds apart from the bench's.
Its steps to the goal bound what a better selection among *these* behaviors could buy, so a gap between the
oracle and the best baseline smaller than the target's (ROAM: 2x fewer steps) says the behaviors, not the
selection, are what stands in the way. It is a measuring device, not a method a robot could run.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from sim_scenes.quadruped import PerturbationSchedule, QuadrupedConfig, QuadrupedEnv, get_suite
from steer.roam.behaviors import BehaviorSet

#: Probe seeds: apart from the bench's lives (seeds 0, 1, ...), so the oracle is not chosen on them.
PROBE_SEEDS: tuple[int, ...] = (1000, 1001)


@dataclass
class Probe:
    """Each behavior's forward progress with each test condition held.

    Attributes:
        conditions: the suite's test conditions, in schedule order.
        behaviors: the set's behavior names.
        metres: ``(len(conditions), len(behaviors))`` mean distance walked in ``steps`` control steps.
        falls: same shape, mean falls in those steps.
        steps: control steps per probe run.
        seeds: the runs' seeds (one run per seed, condition and behavior).
    """

    conditions: list[str]
    behaviors: list[str]
    metres: np.ndarray
    falls: np.ndarray
    steps: int
    seeds: tuple[int, ...]

    @property
    def choice(self) -> list[int]:
        """The oracle's behavior per test condition: the one that walked furthest."""
        return [int(i) for i in self.metres.argmax(axis=1)]

    def summary(self) -> dict:
        return {
            "conditions": self.conditions,
            "behaviors": self.behaviors,
            "metres": np.round(self.metres, 3).tolist(),
            "falls": np.round(self.falls, 2).tolist(),
            "steps": self.steps,
            "seeds": list(self.seeds),
            "choice": [self.behaviors[i] for i in self.choice],
        }


def probe_behaviors(bset: BehaviorSet, steps: int = 400, seeds: tuple[int, ...] = PROBE_SEEDS) -> Probe:
    """Run every behavior of ``bset`` alone, without adaptation, under each test condition of its suite held
    for ``steps`` control steps (a fall gets the life's get-up), once per seed; sampled actions, as in a life.

    Costs ``conditions x behaviors x seeds x steps`` control steps (stiffness: 3 x 9 x 2 x 400, about a minute
    on one core). The agents are copied; ``bset`` is unchanged.
    """
    suite = get_suite(bset.suite)
    conds = suite.test.conditions
    metres = np.zeros((len(conds), len(bset)))
    falls = np.zeros_like(metres)
    with torch.random.fork_rng(devices=[]):
        for c, cond in enumerate(conds):
            env = QuadrupedEnv(
                QuadrupedConfig(
                    schedule=PerturbationSchedule((cond,), every=steps + 1),
                    max_episode_steps=0,
                    spring_reference=bset.spring_reference,
                    setup=bset.setup,
                )
            )
            for b, beh in enumerate(bset.behaviors):
                for seed in seeds:
                    agent = copy.deepcopy(beh.agent)
                    agent.gen.manual_seed(seed)
                    torch.manual_seed(seed)
                    obs, _ = env.reset(seed=seed)
                    for _ in range(steps):
                        obs, _, term, _, _ = env.step(agent.act(obs))
                        if term:
                            falls[c, b] += 1
                            obs = env.recover()
                    metres[c, b] += env.distance
    n = len(seeds)
    return Probe([p.name for p in conds], bset.names, metres / n, falls / n, steps, tuple(seeds))
