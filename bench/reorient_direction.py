"""Diagnostic: does the instruction set which way the policy turns the cup in the pour's reorientations?

    python bench/reorient_direction.py [--policy CKPT] [--seed 1000] [--episodes 4] [--json PATH]

Runs the pouring suite (grasp side, lift, reorient horizontal, reorient vertical, place) with the policy,
and at every step of the two reorient calls also asks the network, on the same observation, what it would do
under the *other* reorientation ("... to be horizontal" against "... to be vertical"). Per band of the cup's
tilt from vertical it prints:

- ``TV``: the total-variation distance between the two instructions' arm-bin distributions (mean over the six
  arm dimensions; 0 = the instruction changes nothing, 1 = disjoint);
- ``cos``: the cosine between the two instructions' decoded rotation actions (dimensions 3-5). Turning a cup
  towards horizontal and back towards vertical are opposite rotations, so a policy that reads the instruction
  for the direction gives ``cos`` near -1; near +1 means both instructions turn the same way;
- ``opposite``: the share of steps with ``cos < 0``.

The baseline in the same run is the band below the horizon (tilt 30-90 degrees), where the demonstrations hold
both instructions. Prints the machine it ran on.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from steer_common.machine import describe_machine  # noqa: E402
from steer_common.rotations import quat_to_matrix  # noqa: E402

BANDS = ((0, 30), (30, 60), (60, 90), (90, 105), (105, 120), (120, 180))


class ReorientProbe:
    """Wraps a policy: acts as it does, and records the counterfactual reorientation at every reorient step."""

    def __init__(self, policy: Any, cup: str) -> None:
        self.policy, self.cup, self.rows = policy, cup, []
        self.instructions = {arg: f"reorient the {cup} to be {arg}" for arg in ("horizontal", "vertical")}

    def reset(self) -> None:
        self.policy.reset()

    def done(self, obs: dict, instruction: str) -> bool:
        return self.policy.done(obs, instruction)

    def act(self, obs: dict, instruction: str) -> np.ndarray:
        if instruction in self.instructions.values():
            # The counterfactual runs on a shallow copy: the network is shared, but the copy's cached step
            # and gripper state are its own, so the rollout stays the unprobed policy's.
            commanded = "vertical" if instruction == self.instructions["vertical"] else "horizontal"
            other = self.instructions["horizontal" if commanded == "vertical" else "vertical"]
            alt = copy.copy(self.policy).predict(obs, other)
            out = self.policy.predict(obs, instruction)
            h, v = (
                (out.action[3:6], alt.action[3:6])
                if commanded == "horizontal"
                else (alt.action[3:6], out.action[3:6])
            )
            norm = np.linalg.norm(h) * np.linalg.norm(v)
            up = quat_to_matrix(np.asarray(obs["objects"][self.cup][3:7]))[2, 2]
            self.rows.append(
                {
                    "commanded": commanded,
                    "tilt_deg": float(np.degrees(np.arccos(np.clip(up, -1.0, 1.0)))),
                    "tv": float(0.5 * np.abs(out.arm_probs - alt.arm_probs).sum(axis=1).mean()),
                    "cos": float(h @ v / norm) if norm > 1e-9 else None,
                }
            )
        return self.policy.act(obs, instruction)


def summarize(rows: list[dict]) -> list[dict]:
    """Per commanded reorientation and tilt band: steps, mean TV, mean cosine, share of opposite turns."""
    out = []
    for commanded in ("horizontal", "vertical"):
        for lo, hi in BANDS:
            sel = [r for r in rows if r["commanded"] == commanded and lo <= r["tilt_deg"] < hi]
            cos = np.array([r["cos"] for r in sel if r["cos"] is not None])
            if len(cos) == 0:
                continue
            out.append(
                {
                    "commanded": commanded,
                    "band": [lo, hi],
                    "steps": len(sel),
                    "tv": float(np.mean([r["tv"] for r in sel])),
                    "cos": float(cos.mean()),
                    "opposite": float(np.mean(cos < 0)),
                }
            )
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default=None, help="checkpoint directory (default: the shipped STEER policy)")
    p.add_argument("--seed", type=int, default=1000, help="first pouring seed (default 1000)")
    p.add_argument("--episodes", type=int, default=4, help="pouring episodes (default 4)")
    p.add_argument("--json", default=None, help="write the per-step rows and the summary here")
    args = p.parse_args()

    import torch

    torch.set_num_threads(1)
    import steer
    from steer.evaluation.executors import PolicyExecutor
    from steer.evaluation.harness import build_trials, run_trials

    path = args.policy or str(Path(steer.__file__).parent / "assets" / "policies" / "steer")
    probe = ReorientProbe(steer.load_policy(path), "pink cup")
    trials = build_trials("pouring", args.episodes, args.seed)
    episodes = [
        {"seed": r["seed"], "success": r["success"], "commands": r["commands"]}
        for r in run_trials(PolicyExecutor(probe, "steer"), "dense", trials)
    ]
    table = summarize(probe.rows)
    print(f"machine: {describe_machine()}")
    print(
        f"policy {path}, pouring seeds {args.seed}-{args.seed + args.episodes - 1}: "
        f"{sum(e['success'] for e in episodes)}/{len(episodes)} poured"
    )
    print(f"{'commanded':<11}{'tilt':>9}{'steps':>7}{'TV':>7}{'cos':>7}{'opposite':>10}")
    for r in table:
        lo, hi = r["band"]
        print(
            f"{r['commanded']:<11}{lo:>4}-{hi:<4}{r['steps']:>7}{r['tv']:>7.2f}{r['cos']:>+7.2f}{r['opposite']:>10.2f}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps({"episodes": episodes, "summary": table, "rows": probe.rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
