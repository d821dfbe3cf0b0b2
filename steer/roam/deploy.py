"""Single-life deployment of ROAM and its baselines in one harness.

A *life* is one run of the suite's test schedule (conditions cycling every K steps) until the robot has walked
``goal_m`` forward (or, with ``goal_metric="radial"``, as the ROAM authors' code measures it, ``goal_m`` in a
straight line from the start in any direction) or ``cap`` control steps have passed. A fall (roll or pitch
past 30 degrees) counts, and a get-up controller stands the robot up where it lies
(:meth:`QuadrupedEnv.recover`); the life goes on.

Methods (:data:`METHODS`), all from the same prior behaviors and data:

- ``roam``: each step ``b ~ softmax([V_1(s) ... V_n(s)])`` with the cross-entropy fine-tuned critics, act with
  ``pi_b``, store the transition in ``b``'s online buffer, fine-tune ``Q_b`` and ``pi_b`` with 50/50 online/``D_b``
  minibatches (RLPD).
  With ``DeployConfig.online_beta`` > 0 these updates keep the cross-entropy term of the critic fine-tuning.
- ``roam_noft``: the same selection and online fine-tuning with the behaviors' original critics.
- ``hlc``: a classifier trained on the buffers (state -> which buffer) picks ``argmax``; the chosen behavior is
  fine-tuned online as above.
- ``rlpd``: one policy (the walking policy) fine-tuned online with all prior data as the prior half.
- ``walking``: the walking policy as is, no adaptation.

And one ceiling, not a method (:data:`CEILINGS`, never in the default set): ``oracle`` is told the active test
condition and uses the behavior that walked fastest under it (:mod:`steer.roam.ceiling`), fine-tuned online
as above; it bounds what any selection among these behaviors could reach.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from sim_scenes.quadruped import QuadrupedConfig, QuadrupedEnv, Suite, get_suite
from steer.rl.buffer import Batch, ReplayBuffer, sample_symmetric
from steer.rl.sac import SAC, UpdateInfo
from steer.roam.behaviors import BehaviorSet
from steer.roam.errors import RoamError
from steer.roam.finetune import FinetuneConfig, cross_entropy_term, finetune_critics, labelled_states
from steer.roam.selection import BehaviorStack, FastValues
from steer_common.memory import keep_freed_memory

METHODS = ("roam", "roam_noft", "hlc", "rlpd", "walking")
CEILINGS = ("oracle",)
# How a life's progress towards its goal is measured: "forward", the paper's words (x covered along the
# starting heading, +x), or "radial", the authors' code (straight-line distance from the start).
GOAL_METRICS = ("forward", "radial")


@dataclass
class DeployConfig:
    """One single life."""

    cap: int = 10_000  # control steps (the paper's cap)
    online_finetune: bool = True
    utd: int = 1  # online updates per step of the chosen behavior
    update_every: int = 1  # fine-tune every this many steps (>1 trades adaptation for CPU time)
    batch_size: int = 256  # 128 online + 128 prior (the paper's online batch of 128)
    min_online: int = 16  # online transitions a behavior needs before it is fine-tuned
    online_capacity: int = 20_000
    temperature: float = 1.0  # softmax temperature over values (ROAM: 1)
    # False: select with the critics as they were before the life (each chosen behavior's critic and policy
    # still fine-tune online); True, the paper's: the selection sees the online updates.
    online_values: bool = True
    # ROAM only: each online update of the chosen behavior b becomes (1 - beta) * Bellman +
    # beta * cross-entropy over states from the prior buffers D_j (labelled j), as in the critic
    # fine-tuning, so that online Bellman updates cannot lift V_b over the others' on their states
    # unchecked. 0 (the paper's): plain RLPD updates online.
    online_beta: float = 0.0
    online_ce_states: int = 16  # states per prior buffer in each online cross-entropy batch
    goal_m: float | None = None  # None: the suite's goal
    goal_metric: str = "forward"  # one of GOAL_METRICS
    seed: int = 0


@dataclass
class LifeResult:
    """What one life did. ``steps`` equals ``cap`` when the goal was not reached."""

    method: str
    suite: str
    seed: int
    steps: int
    reached: bool
    falls: int
    distance: float  # forward (+x) distance at the end
    wall_s: float
    chosen: list[int] = field(default_factory=list)  # behavior index per step
    conditions: list[int] = field(default_factory=list)  # test condition per step
    probs: list[list[float]] = field(default_factory=list)  # selection distribution per step (value methods)
    selection_accuracy: float | None = None
    switch_rate: float | None = None
    # the largest |heading| (degrees from +x) the robot reached in the life: the observation holds no yaw, so
    # a robot that has turned around walks "forward" away from the goal (a get-up faces it to +x again)
    max_heading_deg: float = 0.0
    radial_distance: float = 0.0  # straight-line distance from the start at the end

    def summary(self) -> dict:
        d = asdict(self)
        for k in ("chosen", "conditions", "probs"):
            d.pop(k)
        return d


class HLC(nn.Module):
    """The high-level classifier baseline: an MLP (3x256 ReLU, paper) from state to behavior index."""

    def __init__(self, obs_dim: int, n: int, hidden: int = 256) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(obs_dim, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, n),
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


def train_hlc(buffers: list[ReplayBuffer], iters: int = 3000, batch: int = 256, seed: int = 0) -> HLC:
    """Train the classifier on the buffers (paper: batch 256, lr 3e-4, 3,000 iterations)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = HLC(buffers[0].obs_dim, len(buffers))
    opt = torch.optim.Adam(model.parameters(), lr=3e-4)
    per = max(1, batch // len(buffers))
    labels = torch.as_tensor(np.repeat(np.arange(len(buffers)), per))
    for _ in range(iters):
        x = torch.as_tensor(np.concatenate([b.sample(per, rng).obs for b in buffers]))
        loss = nn.functional.cross_entropy(model(x), labels)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return model.eval()


def merged_buffer(buffers: list[ReplayBuffer]) -> ReplayBuffer:
    """All transitions of ``buffers`` in one buffer (RLPD's prior data)."""
    out = ReplayBuffer(buffers[0].obs_dim, buffers[0].act_dim, sum(len(b) for b in buffers))
    out.add_batch(Batch.concat([b.all() for b in buffers]))
    return out


@dataclass
class Prepared:
    """A method ready to deploy: its agents, their prior buffers, and how it picks among them."""

    method: str
    agents: list[SAC]
    priors: list[ReplayBuffer]
    select: str  # "values", "classifier", "condition" (the oracle) or "single"
    classifier: HLC | None = None
    condition_map: list[int] | None = None  # the oracle's behavior per test condition
    probe: dict | None = None  # the oracle's probe (steer.roam.ceiling.Probe.summary)
    finetune: bool = True
    prep_s: float = 0.0
    names: list[str] = field(default_factory=list)
    spring_reference: str = "zero"  # the behavior set's, so a life runs the dynamics the behaviors knew
    setup: str = "authors"  # likewise


def prepare(
    method: str,
    bset: BehaviorSet,
    ft: FinetuneConfig | None = None,
    finetuned: list[SAC] | None = None,
    log: Callable[[str], None] | None = None,
    hlc_iters: int = 3000,
    probe_steps: int = 400,
) -> Prepared:
    """Build ``method`` from the prior behaviors (ROAM fine-tunes the critics here unless given ``finetuned``;
    the oracle probes every behavior under every test condition for ``probe_steps`` steps).

    Raises:
        RoamError: unknown method, or a baseline that needs the walking policy and the set has none.
    """
    t0 = time.perf_counter()
    buffers = [b.buffer for b in bset.behaviors]
    agents = [b.agent for b in bset.behaviors]
    if method == "roam":
        agents = (
            finetuned
            if finetuned is not None
            else finetune_critics(agents, buffers, ft or FinetuneConfig(), log)
        )
        p = Prepared(method, agents, buffers, "values")
    elif method == "roam_noft":
        p = Prepared(method, agents, buffers, "values")
    elif method == "hlc":
        p = Prepared(method, agents, buffers, "classifier", classifier=train_hlc(buffers, hlc_iters))
    elif method in ("rlpd", "walking"):
        if bset.walking is None:
            raise RoamError(f"method {method!r} needs the walking policy, which this behavior set lacks")
        prior = merged_buffer(buffers) if method == "rlpd" else bset.walking.buffer
        p = Prepared(method, [bset.walking.agent], [prior], "single", finetune=method == "rlpd")
    elif method == "oracle":
        from steer.roam.ceiling import probe_behaviors

        probe = probe_behaviors(bset, probe_steps)
        p = Prepared(method, agents, buffers, "condition", condition_map=probe.choice, probe=probe.summary())
    else:
        raise RoamError(f"unknown method {method!r}; choose from {', '.join(METHODS + CEILINGS)}")
    p.prep_s = time.perf_counter() - t0
    p.names = ["walking"] if p.select == "single" else bset.names
    p.spring_reference = bset.spring_reference
    p.setup = bset.setup
    return p


def online_update(
    agent: SAC,
    b: int,
    online: ReplayBuffer,
    priors: list[ReplayBuffer],
    stack: BehaviorStack | None,
    cfg: DeployConfig,
    rng: np.random.Generator,
    ce_beta: float = 0.0,
) -> UpdateInfo:
    """One online fine-tuning step of behavior ``b`` (``agent``): ``cfg.utd`` RLPD critic steps on 50/50
    online/``priors[b]`` minibatches, then the actor.

    With ``ce_beta`` > 0 (needs the ``stack`` of every behavior's critics) each critic step's loss is
    ``(1 - ce_beta) * Bellman + ce_beta * CE``, the cross-entropy over ``cfg.online_ce_states`` states from
    each prior buffer labelled with their buffer, the other behaviors' values from ``stack``.
    """
    ce_term = None
    if ce_beta > 0:
        if stack is None:
            raise RoamError("the online cross-entropy term needs the behaviors' value stack")
        states, labels = labelled_states(priors, cfg.online_ce_states, rng)
        ce_term = cross_entropy_term(b, states, labels, stack.values(states), ce_beta, stack.n_actions)
    batches = [sample_symmetric(online, priors[b], cfg.batch_size, rng) for _ in range(cfg.utd)]
    return agent.update(batches, critic_extra_loss=ce_term, critic_weight=1.0 - ce_beta)


def make_life_env(suite: Suite, spring_reference: str = "zero", setup: str = "authors") -> QuadrupedEnv:
    """The suite's single-life env on ``setup``: its test schedule, no time limit, springs toward
    ``spring_reference``."""
    return QuadrupedEnv(
        QuadrupedConfig(
            setup=setup, schedule=suite.test, max_episode_steps=0, spring_reference=spring_reference
        )
    )


def run_life(
    prepared: Prepared,
    suite_name: str,
    cfg: DeployConfig | None = None,
    record: str | Path | None = None,
    log: Callable[[str], None] | None = None,
) -> LifeResult:
    """One single life of ``prepared`` on the suite's test schedule; the agents are copied, not changed.

    The life depends only on ``cfg.seed``: the critics' dropout draws from torch's global generator, so the
    life runs on a fork of it seeded with ``cfg.seed`` (the caller's generator is left as it was). Without
    that, a bench's second life depended on the first, and ``--first-seed`` splits did not match one run.
    """
    cfg = cfg or DeployConfig()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        return _run_life(prepared, suite_name, cfg, record, log)


def _run_life(
    prepared: Prepared,
    suite_name: str,
    cfg: DeployConfig,
    record: str | Path | None,
    log: Callable[[str], None] | None,
) -> LifeResult:
    suite = get_suite(suite_name)
    goal = cfg.goal_m if cfg.goal_m is not None else suite.goal_m
    if cfg.goal_metric not in GOAL_METRICS:
        raise RoamError(f"goal_metric must be one of {', '.join(GOAL_METRICS)}, got {cfg.goal_metric!r}")
    radial = cfg.goal_metric == "radial"
    agents = [copy.deepcopy(a) for a in prepared.agents]
    for a in agents:
        a.gen.manual_seed(cfg.seed)
    n = len(agents)
    online = [ReplayBuffer(agents[0].obs_dim, agents[0].act_dim, cfg.online_capacity) for _ in range(n)]
    stack = BehaviorStack(agents, seed=cfg.seed) if prepared.select == "values" else None
    fast = FastValues(stack, seed=cfg.seed) if stack is not None else None  # shares the stack's weights
    rng = np.random.default_rng(cfg.seed)
    env = make_life_env(suite, prepared.spring_reference, prepared.setup)
    keep_freed_memory()  # online fine-tuning frees and allocates the same tensors every step: keep them mapped
    obs, _ = env.reset(seed=cfg.seed)
    res = LifeResult(prepared.method, suite_name, cfg.seed, cfg.cap, False, 0, 0.0, 0.0)
    finetune = cfg.online_finetune and prepared.finetune
    if not 0.0 <= cfg.online_beta < 1.0:
        raise RoamError(f"online_beta must be in [0, 1), got {cfg.online_beta}")
    if cfg.utd < 1 or cfg.update_every < 1:
        raise RoamError(
            f"utd and update_every must be at least 1, got {cfg.utd} and {cfg.update_every}: "
            "pass --utd / --update-every 1 or more"
        )
    ce_beta = (
        cfg.online_beta if prepared.method == "roam" else 0.0
    )  # ROAM's own loss; the ablations stay plain
    t0 = time.perf_counter()
    max_heading = 0.0  # radians; the result holds degrees
    for t in range(cfg.cap):
        if fast is not None:
            b, p = fast.select(obs, cfg.temperature)
            res.probs.append([round(float(x), 4) for x in p])
        elif prepared.classifier is not None:
            with torch.no_grad():
                b = int(prepared.classifier(torch.as_tensor(obs)[None]).argmax())
        elif prepared.condition_map is not None:
            b = prepared.condition_map[env.condition_index]
        else:
            b = 0
        cond = env.condition_index
        action = agents[b].act(obs)
        nxt, rew, term, _, info = env.step(action)
        online[b].add(obs, action, rew, nxt, term)
        res.chosen.append(b)
        res.conditions.append(cond)
        if finetune and len(online[b]) >= cfg.min_online and t % cfg.update_every == 0:
            online_update(agents[b], b, online[b], prepared.priors, stack, cfg, rng, ce_beta)
            if stack is not None and cfg.online_values:
                stack.refresh(b)
        obs = nxt
        max_heading = max(max_heading, abs(env.heading))
        if term:
            res.falls += 1
            obs = env.recover()
        if (env.radial_distance if radial else env.distance) >= goal:
            res.steps, res.reached = t + 1, True
            break
        if log and (t + 1) % 1000 == 0:
            log(f"{prepared.method} step {t + 1}: distance {env.distance:.2f} m, falls {res.falls}")
    res.distance = float(env.distance)
    res.radial_distance = round(env.radial_distance, 3)
    res.max_heading_deg = round(float(np.degrees(max_heading)), 1)
    res.wall_s = time.perf_counter() - t0
    if n > 1:
        rel = suite.relevant
        res.selection_accuracy = float(
            np.mean([c in rel[k] for c, k in zip(res.chosen, res.conditions, strict=True)])
        )
        ch = np.asarray(res.chosen)
        res.switch_rate = float(np.mean(ch[1:] != ch[:-1])) if len(ch) > 1 else 0.0
    if record is not None:
        write_record(res, Path(record), prepared.names or [f"behavior {i}" for i in range(n)])
    return res


def write_record(res: LifeResult, out: Path, names: list[str]) -> None:
    """``summary.json``, ``steps.jsonl`` (per step: behavior, condition, probabilities) and ``behaviors.png``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps({**res.summary(), "behavior_names": names}, indent=1))
    with open(out / "steps.jsonl", "w") as f:
        for t, (b, c) in enumerate(zip(res.chosen, res.conditions, strict=True)):
            row = {"t": t, "behavior": b, "condition": c}
            if res.probs:
                row["probs"] = res.probs[t]
            f.write(json.dumps(row) + "\n")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # the plot is a convenience; the jsonl holds the same data
        return
    fig, ax = plt.subplots(figsize=(10, 3))
    ax.scatter(np.arange(len(res.chosen)), res.chosen, s=2, label="behavior chosen")
    ax.set_yticks(range(len(names)), names, fontsize=6)
    ax2 = ax.twinx()
    ax2.plot(res.conditions, color="tab:red", lw=0.8, alpha=0.6, label="test condition")
    ax2.set_ylabel("test condition")
    ax.set_xlabel("control step")
    ax.set_title(f"{res.method} on {res.suite}, seed {res.seed}: {res.steps} steps, {res.falls} falls")
    fig.tight_layout()
    fig.savefig(out / "behaviors.png", dpi=120)
    plt.close(fig)
