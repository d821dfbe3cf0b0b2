"""Collection throughput: demos per minute with 1 and 2 workers beside the raw environment step rate.

    python bench/collect.py [--episodes 8]

All three numbers are measured in the same run on this machine; ratios are printed against the raw
``TabletopEnv.step`` rate (steps/s of the simulation alone, no scripting or dataset writing).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from steer_common.machine import describe_machine


def raw_step_rate(steps: int = 200) -> float:
    from sim_scenes.tabletop import TabletopEnv

    env = TabletopEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(rng.uniform(-0.3, 0.3, 7))
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=8)
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from sim_scenes.collect import CollectConfig, collect

    tasks = ["pick pink cup", "knock red can over", "place pink cup upright", "move red can near blue bowl"]
    print(f"machine: {describe_machine()}")
    rate = raw_step_rate()
    print(f"raw env: {rate:.1f} steps/s")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            t0 = time.perf_counter()
            s = collect(
                CollectConfig(
                    out=Path(tmp) / f"w{workers}", tasks=tasks, episodes=args.episodes, workers=workers
                )
            )
            dt = time.perf_counter() - t0
            results[workers] = (s.episodes / dt * 60, s.frames / dt)
            print(
                f"{workers} worker(s): {results[workers][0]:.1f} demos/min, {results[workers][1]:.1f} frames/s "
                f"({results[workers][1] / rate:.2f}x raw step rate; {s.attempts} attempts for {s.episodes} demos)"
            )
    print(f"speed-up 2 vs 1 workers: {results[2][0] / results[1][0]:.2f}x")


if __name__ == "__main__":
    main()
