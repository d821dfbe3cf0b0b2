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
from pathlib import Path

import numpy as np
import torch

from sim_scenes.quadruped import Perturbation, QuadrupedConfig, QuadrupedEnv, get_suite
from steer.roam.behaviors import BehaviorSet
from steer.roam.errors import RoamError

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


def _walk_each(
    bset: BehaviorSet,
    agents: list,
    conditions: list[Perturbation | None],
    steps: int,
    seeds: tuple[int, ...],
    radial: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Mean metres and falls, ``(len(conditions), len(agents))``, each agent alone under each condition held."""
    metres = np.zeros((len(conditions), len(agents)))
    falls = np.zeros_like(metres)
    with torch.random.fork_rng(devices=[]):
        for c, cond in enumerate(conditions):
            env = QuadrupedEnv(
                QuadrupedConfig(
                    perturbation=cond,
                    max_episode_steps=0,
                    spring_reference=bset.spring_reference,
                    setup=bset.setup,
                )
            )
            for b, agent0 in enumerate(agents):
                for seed in seeds:
                    agent = copy.deepcopy(agent0)
                    agent.gen.manual_seed(seed)
                    torch.manual_seed(seed)
                    obs, _ = env.reset(seed=seed)
                    for _ in range(steps):
                        obs, _, term, _, _ = env.step(agent.act(obs))
                        if term:
                            falls[c, b] += 1
                            obs = env.recover()
                    metres[c, b] += env.radial_distance if radial else env.distance
    return metres / len(seeds), falls / len(seeds)


def probe_behaviors(bset: BehaviorSet, steps: int = 400, seeds: tuple[int, ...] = PROBE_SEEDS) -> Probe:
    """Run every behavior of ``bset`` alone, without adaptation, under each test condition of its suite held
    for ``steps`` control steps (a fall gets the life's get-up), once per seed; sampled actions, as in a life.

    Costs ``conditions x behaviors x seeds x steps`` control steps (stiffness: 3 x 9 x 2 x 400, about a minute
    on one core). The agents are copied; ``bset`` is unchanged.
    """
    conds = list(get_suite(bset.suite).test.conditions)
    agents = [b.agent for b in bset.behaviors]
    metres, falls = _walk_each(bset, agents, conds, steps, seeds, radial=False)
    return Probe([p.name for p in conds], bset.names, metres, falls, steps, tuple(seeds))


@dataclass
class Matrix:
    """Every behavior (walking last) under every prior condition, the nominal robot and every test condition.

    ``metres``/``falls``: ``(len(conditions), len(behaviors))``, radial metres in ``steps`` control steps.
    ``kinds[c]`` is "prior", "nominal" or "test"; ``relevant[t]`` the behaviors relevant to test condition t.
    """

    conditions: list[str]
    kinds: list[str]
    behaviors: list[str]
    metres: np.ndarray
    falls: np.ndarray
    steps: int
    seeds: tuple[int, ...]
    relevant: list[list[int]]

    def gate(self) -> dict:
        """The matrix gate: under each test condition a relevant behavior walks further than walking, and the
        oracle (the best behavior per test condition) needs at most half walking's steps over the schedule.

        Steps to a goal scale as 1 / speed, so the oracle's predicted step ratio is walking's mean metres per
        condition over the oracle's. Walking stands in for the best baseline here; the bench measures the rest.
        """
        tests = [i for i, k in enumerate(self.kinds) if k == "test"]
        walking = len(self.behaviors) - 1
        rows = []
        for t, c in enumerate(tests):
            rel = self.relevant[t]
            best_rel = max(rel, key=lambda b: self.metres[c, b])
            rows.append(
                {
                    "condition": self.conditions[c],
                    "walking_m": round(float(self.metres[c, walking]), 3),
                    "best_relevant": self.behaviors[best_rel],
                    "best_relevant_m": round(float(self.metres[c, best_rel]), 3),
                    "oracle": self.behaviors[int(self.metres[c].argmax())],
                    "oracle_m": round(float(self.metres[c].max()), 3),
                    "relevant_beats_walking": bool(self.metres[c, best_rel] > self.metres[c, walking]),
                }
            )
        walk_speed = float(np.mean([r["walking_m"] for r in rows]))
        oracle_speed = float(np.mean([r["oracle_m"] for r in rows]))
        ratio = walk_speed / oracle_speed if oracle_speed > 0 else float("inf")
        return {
            "tests": rows,
            "oracle_step_ratio": round(ratio, 3),
            "passed": all(r["relevant_beats_walking"] for r in rows) and ratio <= 0.5,
        }

    def summary(self) -> dict:
        return {
            "conditions": self.conditions,
            "kinds": self.kinds,
            "behaviors": self.behaviors,
            "metres": np.round(self.metres, 3).tolist(),
            "falls": np.round(self.falls, 2).tolist(),
            "steps": self.steps,
            "seeds": list(self.seeds),
            "gate": self.gate(),
        }


def behavior_matrix(bset: BehaviorSet, steps: int = 300, seeds: tuple[int, ...] = PROBE_SEEDS) -> Matrix:
    """Each behavior and walking under each prior condition, the nominal robot and each test condition held for
    ``steps`` control steps, once per seed (sampled actions; a fall gets the life's get-up).

    Costs ``conditions x (behaviors + 1) x seeds x steps`` control steps (friction: 7 x 5 x 2 x 300, a few
    minutes on one core; stiffness 13 x 10 x 2 x 300).

    Raises:
        RoamError: the set has no walking policy to compare with.
    """
    if bset.walking is None:
        raise RoamError("the behavior matrix compares with walking, which this behavior set lacks")
    suite = get_suite(bset.suite)
    conds: list[Perturbation | None] = [*suite.priors, None, *suite.test.conditions]
    kinds = ["prior"] * len(suite.priors) + ["nominal"] + ["test"] * len(suite.test.conditions)
    agents = [b.agent for b in bset.behaviors] + [bset.walking.agent]
    metres, falls = _walk_each(bset, agents, conds, steps, seeds, radial=True)
    names = [c.name if c is not None else "nominal" for c in conds]
    relevant = [list(r) for r in suite.relevant]
    return Matrix(names, kinds, [*bset.names, "walking"], metres, falls, steps, tuple(seeds), relevant)


def format_matrix(m: Matrix) -> str:
    """The matrix as a text table (metres, falls in brackets) and the gate's verdict."""
    width = max(len(c) for c in m.conditions) + 2
    cols = [b[:14] for b in m.behaviors]
    lines = [f"metres in {m.steps} steps (falls), mean of {len(m.seeds)} seeds; rows: condition held"]
    lines.append(" " * width + "".join(f"{c:>16}" for c in cols))
    for c, name in enumerate(m.conditions):
        row = "".join(f"{m.metres[c, b]:>10.2f} ({m.falls[c, b]:>3.1f})" for b in range(len(cols)))
        lines.append(f"{name:<{width}}{row}  [{m.kinds[c]}]")
    g = m.gate()
    for r in g["tests"]:
        verdict = "beats" if r["relevant_beats_walking"] else "does NOT beat"
        lines.append(
            f"{r['condition']}: best relevant {r['best_relevant']} {r['best_relevant_m']:.2f} m {verdict} walking "
            f"{r['walking_m']:.2f} m; oracle {r['oracle']} {r['oracle_m']:.2f} m"
        )
    lines.append(
        f"oracle needs {g['oracle_step_ratio']:.2f}x walking's steps (gate: <= 0.5, and every test condition's "
        f"relevant behavior beats walking): {'PASSED' if g['passed'] else 'NOT PASSED'}"
    )
    return "\n".join(lines)


def plot_matrix(m: Matrix, path: str | Path) -> Path:
    """A heat map of metres per condition (rows) and behavior (columns), falls written in each cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(1.1 * len(m.behaviors) + 3, 0.5 * len(m.conditions) + 1.5))
    im = ax.imshow(m.metres, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(m.behaviors)), m.behaviors, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(
        range(len(m.conditions)),
        [f"{c} [{k}]" for c, k in zip(m.conditions, m.kinds, strict=True)],
        fontsize=8,
    )
    for c in range(len(m.conditions)):
        for b in range(len(m.behaviors)):
            ax.text(
                b,
                c,
                f"{m.metres[c, b]:.1f}\n{m.falls[c, b]:.0f} f",
                ha="center",
                va="center",
                fontsize=6,
                color="w",
            )
    fig.colorbar(im, ax=ax, label=f"radial metres in {m.steps} steps")
    ax.set_title(f"behavior matrix: oracle at {m.gate()['oracle_step_ratio']:.2f}x walking's steps")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
