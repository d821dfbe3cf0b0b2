"""Benchmark ``relabel`` on a synthetic dataset of at least 1M frames, against two references in the same run.

    python bench/relabel.py [--frames 1000000] [--shards 4] [--workers 1,2] [--naive-frames 2000] [--keep DIR]

Dataset: ``--seed-episodes`` episodes are recorded with lerobot's own writer (``LeRobotDataset.create`` /
``add_frame`` / ``save_episode`` / ``finalize``), then replicated column-wise (pyarrow) into ``--shards`` data
files up to ``--frames`` frames, with ``meta/episodes`` rows, ``info.json`` totals and indices rewritten to match
(``LeRobotDataset`` loads the result; recording 1M frames frame by frame would take hours on 2 cores).

Printed, all measured in this process on this machine:

* (a) read-only rate: reading the columns the profile needs from every shard into numpy (the limit);
* (b) naive rate: ``LeRobotDataset.__getitem__`` over the first ``--naive-frames`` frames;
* relabel rates, for each of ``--workers``: labeling only (phase 1) and end to end (labeling, language rows,
  writing the new dataset), with the ratios to (a) and (b). The one-time lerobot import is done before any timing;
* (c) the format's floor: reading the source data files whole and writing the relabeled tables, nothing else.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from steer_common.machine import describe_machine

# this file is named like the package it measures: keep its folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]


def cpu_s() -> float:
    """CPU seconds of this process (all its threads) plus its waited-for children (the worker pools).

    On a shared machine wall time is inflated by whatever else runs; CPU time is what the code itself costs.
    """
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def build(root: Path, frames: int, shards: int, seed_episodes: int) -> int:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from relabel.synthetic import write_dataset

    seed = root.parent / (root.name + "_seed")
    write_dataset(seed, n_episodes=seed_episodes, seed=0, repo_id="local/bench_seed")
    data = pq.read_table(sorted((seed / "data").rglob("*.parquet"))[0])
    eps = pq.read_table(sorted((seed / "meta" / "episodes").rglob("*.parquet"))[0])
    seed_len = data.num_rows
    reps = int(np.ceil(frames / seed_len))
    n_ep_seed = eps.num_rows
    shutil.copytree(seed / "meta", root / "meta")
    shutil.rmtree(root / "meta" / "episodes")
    per_shard = int(np.ceil(reps / shards))
    ep_rows = []
    total = 0
    ep_base = 0
    seed_ep = data.column("episode_index").to_numpy()
    for s in range(shards):
        k = min(per_shard, reps - s * per_shard)
        if k <= 0:
            break
        tables = []
        for r in range(k):
            t = data
            t = t.set_column(
                t.column_names.index("episode_index"), "episode_index", pa.array(seed_ep + ep_base)
            )
            t = t.set_column(
                t.column_names.index("index"), "index", pa.array(np.arange(total, total + seed_len))
            )
            tables.append(t)
            e = eps.to_pydict()
            for i in range(n_ep_seed):
                row = {c: e[c][i] for c in e}
                row["episode_index"] = ep_base + i
                row["data/file_index"] = s
                row["dataset_from_index"] = e["dataset_from_index"][i] + total
                row["dataset_to_index"] = e["dataset_to_index"][i] + total
                ep_rows.append(row)
            ep_base += n_ep_seed
            total += seed_len
            del r
        path = root / "data" / "chunk-000" / f"file-{s:03d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        from relabel.pipeline import write_table_one_row_group_per_episode

        write_table_one_row_group_per_episode(pa.concat_tables(tables), path)
    ep_path = root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
    ep_path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(ep_rows, schema=eps.schema), ep_path)
    info = json.loads((root / "meta" / "info.json").read_text())
    info["total_episodes"] = ep_base
    info["total_frames"] = total
    info["splits"] = {"train": f"0:{ep_base}"}
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    shutil.rmtree(seed)
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--shards", type=int, default=4)
    ap.add_argument("--seed-episodes", type=int, default=12)
    ap.add_argument(
        "--workers",
        default="1,2",
        help="comma-separated worker counts, each measured in this run (default 1,2)",
    )
    ap.add_argument("--naive-frames", type=int, default=2000)
    ap.add_argument("--keep", help="keep the bench dataset here (default: a temp dir, removed)")
    args = ap.parse_args()
    workers_list = [int(w) for w in str(args.workers).split(",") if w.strip()]

    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="steer-bench-"))
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("HF_HOME", str(work / "hf"))
    os.environ.setdefault("HF_DATASETS_CACHE", str(work / "hf" / "datasets"))
    import lerobot.annotations.steerable_pipeline.validator  # noqa: F401  (warm the one-time import)
    import pyarrow.parquet as pq
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from relabel import RelabelConfig, relabel
    from relabel.pipeline import label_dataset
    from relabel.profiles import BUILTIN_PROFILES
    from steer_common.lerobot_io import open_layout, read_columns

    src = work / "src"
    t = time.perf_counter()
    total = build(src, args.frames, args.shards, args.seed_episodes)
    print(f"machine: {describe_machine()}")
    print(f"dataset: {total:,} frames in {args.shards} shards, built in {time.perf_counter() - t:.1f} s")

    layout = open_layout(src)
    cols = ["episode_index", "task_index"] + BUILTIN_PROFILES["steer-sim"].needed_columns()
    t, c = time.perf_counter(), cpu_s()
    for p in layout.data_files:
        read_columns(p, cols)
    read_s, read_cpu = time.perf_counter() - t, cpu_s() - c
    read_rate = total / read_s

    ds = LeRobotDataset("local/bench", root=src)
    n_naive = min(args.naive_frames, total)
    t = time.perf_counter()
    for i in range(n_naive):
        item = ds[i]
        _ = item["observation.state"], item["action"]
    naive_rate = n_naive / (time.perf_counter() - t)

    print(
        f"(a) read needed parquet columns only: {read_rate:,.0f} frames/s ({read_s:.2f} s; {read_cpu:.2f} cpu-s)"
    )
    print(f"(b) naive LeRobotDataset[i] loop over {n_naive} frames: {naive_rate:,.0f} frames/s")
    out = work / "out"
    label_times: dict[int, float] = {}
    for workers in workers_list:
        cfg = RelabelConfig(workers=workers, report=False, overwrite=True)
        t, c = time.perf_counter(), cpu_s()
        _, _, eps = label_dataset(src, cfg)
        label_s, label_cpu = time.perf_counter() - t, cpu_s() - c
        label_times[workers] = label_s
        label_rate = total / label_s
        t, c = time.perf_counter(), cpu_s()
        res = relabel(src, out, cfg)
        e2e_s, e2e_cpu = time.perf_counter() - t, cpu_s() - c
        e2e_rate = total / e2e_s
        print(
            f"relabel workers={workers}, labeling only: {label_rate:,.0f} frames/s ({label_s:.2f} s) = "
            f"{label_rate / read_rate:.1%} of (a), {label_rate / naive_rate:.0f}x (b); {label_cpu:.2f} cpu-s = "
            f"{read_cpu / label_cpu:.1%} of (a) in cpu time"
        )
        print(
            f"relabel workers={workers}, end to end incl. writing the new dataset: {e2e_rate:,.0f} frames/s "
            f"({e2e_s:.2f} s) = {e2e_rate / read_rate:.1%} of (a), {e2e_rate / naive_rate:.0f}x (b); "
            f"{e2e_cpu:.2f} cpu-s = {read_cpu / e2e_cpu:.1%} of (a) in cpu time"
        )
        print("  phase timings (s): " + ", ".join(f"{k}={v:.2f}" for k, v in res.timings.items()))
    # the format's own floor: reading every source shard whole and writing the relabeled tables (built
    # beforehand, untimed), one process, no labeling at all: what any rewrite of the data files costs
    from relabel.pipeline import write_table_episode_row_groups

    floor_dir = work / "floor"
    floor_dir.mkdir(exist_ok=True)
    floor_s = 0.0
    for i, (p, q) in enumerate(
        zip(layout.data_files, sorted((out / "data").rglob("*.parquet")), strict=True)
    ):
        built = pq.ParquetFile(q).read()
        t = time.perf_counter()
        pq.ParquetFile(p).read()
        write_table_episode_row_groups(built, floor_dir / f"{i}.parquet")
        floor_s += time.perf_counter() - t
        del built
    print(
        f"(c) floor: read the source data files + write the relabeled tables, one process: "
        f"{total / floor_s:,.0f} frames/s ({floor_s:.2f} s) = {total / floor_s / read_rate:.1%} of (a)"
    )
    w0 = min(label_times)
    bound_s = floor_s + label_times[w0]
    print(
        f"ceiling of a sequential run, (c) + labeling (workers={w0}) and nothing else: {total / bound_s:,.0f} "
        f"frames/s = {total / bound_s / read_rate:.1%} of (a)"
    )
    print(f"labeled {len(res.labeled)}/{len(eps)} episodes")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
