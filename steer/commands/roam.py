"""``steer roam``: prior locomotion behaviors on the Go1-class quadruped, ROAM selection, baselines.

Subcommands::

    steer roam pretrain --suite stiffness --out outputs/roam/stiffness          # walking + 9 behaviors
    steer roam pretrain --suite friction --walk-run outputs/roam/stiffness/runs/walk   # reuse walking
    steer roam matrix --suite friction --plot matrix.png      # each behavior under each condition: the gate
    steer roam bench --suite stiffness --seeds 10 --json roam_stiffness.json    # every method, the paper's table
    steer roam deploy --suite friction --seed 0 --record runs/roam_friction     # one single life with ROAM
    steer roam report a.json b.json --plot lives.png    # bench reports (split by seed or method) as one table

``pretrain`` trains walking and one behavior per prior condition, each from scratch under its own condition
on the ROAM authors' quadruped set-up, two at a time (``--workers``), keeping each behavior's best snapshot and
its last transitions as its buffer, then caches ROAM's cross-entropy fine-tuned critics beside the set. Runs
checkpoint under ``<out>/runs`` and resume after a kill, so a budget can be spread over several invocations
(``--only`` trains some behaviors now, the rest later). Budgets default to what 2 CPU cores allow, far below
the paper's 250k (stiffness) / 50k (friction) steps per behavior at UTD 20.

``bench`` and ``deploy`` use the shipped behaviors (``steer/assets/roam/<suite>``) unless ``--behaviors DIR``.
A life ends at the goal distance or the step cap; falls trigger a get-up and the life goes on. ``report``
pools the lives of bench reports made with the same suite and settings (e.g. ``--first-seed`` halves run in
two processes), recomputes the table, and plots every life.

Exit status: 0 ok (whatever the numbers), 2 usage error or unusable behavior directory.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

METHOD_NAMES = ("roam", "roam_noft", "hlc", "rlpd", "walking")  # steer.roam.deploy.METHODS, kept light
CEILING_NAMES = ("oracle",)  # steer.roam.deploy.CEILINGS: asked for by name, never in the default set
GOAL_METRIC_NAMES = ("forward", "radial")  # steer.roam.deploy.GOAL_METRICS


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--suite", required=True, choices=("stiffness", "friction"), help="ROAM suite")
    p.add_argument("--behaviors", default=None, help="behavior directory (default: the shipped behaviors)")
    p.add_argument("--cap", type=int, default=10_000, help="step cap of a life (default 10000, the paper's)")
    p.add_argument("--goal", type=float, default=None, help="goal distance in m (default: the suite's, 10)")
    p.add_argument(
        "--goal-metric",
        choices=GOAL_METRIC_NAMES,
        default="forward",
        help="how the goal distance is measured: forward, along +x, the heading the robot starts with (the "
        "paper's words; default), or radial, the straight-line distance from the start in any direction "
        "(the authors' code: a robot that has turned still gets there)",
    )
    p.add_argument("--update-every", type=int, default=1, help="online fine-tuning every N steps (default 1)")
    p.add_argument(
        "--utd",
        type=int,
        default=1,
        help="critic updates per online fine-tuning step (default 1; the paper uses a high update-to-data "
        "ratio, RLPD's 20, which costs about that many times the CPU per step)",
    )
    p.add_argument("--no-online-finetune", action="store_true", help="select only, never fine-tune online")
    p.add_argument("--beta", type=float, default=0.5, help="ROAM's cross-entropy weight (default 0.5)")
    p.add_argument("--ft-steps", type=int, default=300, help="critic fine-tuning steps (default 300)")
    p.add_argument(
        "--temperature",
        type=float,
        default=1.0,
        help="ROAM's selection temperature: b ~ softmax(V / T) (default 1, the paper's; its values are near "
        "780 where this robot's are near 17, so the same gaps in value give a flatter choice here)",
    )
    p.add_argument(
        "--frozen-values",
        action="store_true",
        help="ROAM selects with the critics from before the life (they still fine-tune online for the "
        "policies); default: the selection sees the online updates, as in the paper",
    )
    p.add_argument(
        "--online-beta",
        type=float,
        default=0.0,
        help="keep ROAM's cross-entropy term in the online updates with this weight: (1 - b) * Bellman + b * "
        "CE over states of the prior buffers (default 0, the paper's: plain RLPD updates online)",
    )
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "roam",
        help="quadruped locomotion: pretrain behaviors, deploy ROAM for a single life, benchmark baselines",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="roam_command", metavar="SUBCOMMAND")
    pre = sub.add_parser("pretrain", help="train walking and the suite's prior behaviors")
    pre.add_argument("--suite", required=True, choices=("stiffness", "friction"))
    pre.add_argument("--out", default=None, help="output directory (default outputs/roam/<suite>)")
    pre.add_argument(
        "--steps", type=int, default=150_000, help="steps per behavior, each from scratch (default 150000)"
    )
    pre.add_argument(
        "--select-every",
        type=int,
        default=10_000,
        help="score each run every N steps from --select-from on and keep its best snapshot (default 10000)",
    )
    pre.add_argument("--select-from", type=int, default=50_000, help="(default 50000)")
    pre.add_argument("--keep", type=int, default=5_000, help="transitions kept per behavior (default 5000)")
    pre.add_argument(
        "--walk-run",
        default=None,
        help="reuse this walking run (e.g. outputs/roam/stiffness/runs/walk) instead of training walking here",
    )
    pre.add_argument(
        "--only", default=None, help="comma-separated behavior indices to train now (-1: walking)"
    )
    pre.add_argument("--workers", type=int, default=2, help="behaviors trained at once (default 2)")
    pre.add_argument(
        "--utd",
        type=int,
        default=1,
        help="critic updates per environment step (default 1; the paper's 20 costs 20x the time)",
    )
    pre.add_argument(
        "--export", default=None, help="also write a float16 copy here (e.g. steer/assets/roam/<suite>)"
    )
    pre.add_argument("--ft-steps", type=int, default=300, help="ROAM critic fine-tuning steps (default 300)")
    pre.add_argument(
        "--export-keep",
        type=int,
        default=500,
        help="transitions per behavior in the --export copy (default 500)",
    )
    pre.add_argument("--seed", type=int, default=0)
    pre.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    bench = sub.add_parser("bench", help="every method over several single lives (the paper's table)")
    _common(bench)
    bench.add_argument("--seeds", type=int, default=10, help="lives per method (default 10)")
    bench.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="seed of the first life (default 0): split a long bench over processes, e.g. 0 and 5 with --seeds 5",
    )
    bench.add_argument(
        "--methods",
        default=",".join(METHOD_NAMES),
        help=f"comma-separated methods (default {','.join(METHOD_NAMES)}); also 'oracle', a ceiling that is "
        "told the active test condition and uses the behavior that walks fastest under it",
    )
    bench.add_argument("--betas", default="", help="beta sensitivity, e.g. 0.01,0.1,0.5,0.9 (default none)")
    bench.add_argument("--json", default=None, help="write the report here")
    bench.add_argument("--record", default=None, help="record every life under this directory")
    bench.add_argument("--plot", default=None, help="plot every life's steps per method to this PNG")
    rep = sub.add_parser(
        "report",
        help="bench reports as one table: lives pooled by seed, figures recomputed, optional plot",
        description="Pool the lives of `steer roam bench --json` reports of the same suite and settings (a "
        "bench split over processes by --first-seed, or methods run in separate invocations), print the "
        "table with ROAM's ratio to the best baseline, and optionally write the pooled report and a plot "
        "of every life. The input files are only read.",
    )
    rep.add_argument("reports", nargs="+", help="bench report JSON files")
    rep.add_argument("--json", default=None, help="write the pooled report here")
    rep.add_argument("--plot", default=None, help="plot every life's steps per method to this PNG")
    dep = sub.add_parser("deploy", help="one single life with ROAM (or another method)")
    _common(dep)
    dep.add_argument("--seed", type=int, default=0)
    dep.add_argument("--method", default="roam", choices=METHOD_NAMES + CEILING_NAMES)
    dep.add_argument("--record", default=None, help="write summary.json, steps.jsonl, behaviors.png here")
    mat = sub.add_parser(
        "matrix",
        help="each behavior and walking under each prior, nominal and test condition: the gate before a bench",
    )
    mat.add_argument("--suite", required=True, choices=("stiffness", "friction"), help="ROAM suite")
    mat.add_argument("--behaviors", default=None, help="behavior directory (default: the shipped behaviors)")
    mat.add_argument("--steps", type=int, default=300, help="control steps per condition held (default 300)")
    mat.add_argument("--seeds", type=int, default=2, help="runs per behavior and condition (default 2)")
    mat.add_argument("--json", default=None, help="write the matrix here")
    mat.add_argument("--plot", default=None, help="draw the matrix as a heat map to this PNG")
    mat.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    return p


def _load_set(args: argparse.Namespace):
    from steer.roam.behaviors import BehaviorSet, default_dir

    path = Path(args.behaviors) if args.behaviors else default_dir(args.suite)
    return BehaviorSet.load(path, args.suite), path


def _configs(args: argparse.Namespace):
    from steer.roam.deploy import DeployConfig
    from steer.roam.finetune import FinetuneConfig

    deploy = DeployConfig(
        cap=args.cap,
        goal_m=args.goal,
        goal_metric=args.goal_metric,
        update_every=args.update_every,
        utd=args.utd,
        online_finetune=not args.no_online_finetune,
        temperature=args.temperature,
        online_values=not args.frozen_values,
        online_beta=args.online_beta,
    )
    return deploy, FinetuneConfig(beta=args.beta, steps=args.ft_steps)


def _pretrain(args: argparse.Namespace) -> int:
    from steer.roam.finetune import FinetuneConfig, finetuned_dir, roam_agents, save_finetuned
    from steer.roam.pretrain import PretrainConfig, pretrain

    out = Path(args.out or f"outputs/roam/{args.suite}")
    from dataclasses import replace

    from steer.roam.pretrain import default_sac_config

    if args.utd < 1 or args.workers < 1:
        print("steer roam pretrain: --utd and --workers must be at least 1", file=sys.stderr)
        return 2
    cfg = PretrainConfig(
        sac=replace(default_sac_config(), utd=args.utd),
        steps=args.steps,
        keep=args.keep,
        seed=args.seed,
        select_every=args.select_every,
        select_from=args.select_from,
    )
    try:
        only = [int(x) for x in args.only.split(",")] if args.only else None
    except ValueError:
        print(
            f"steer roam pretrain: --only {args.only!r}: give behavior indices separated by commas, e.g. -1,0,1 "
            "(-1: walking)",
            file=sys.stderr,
        )
        return 2
    bset = pretrain(args.suite, out, cfg, args.walk_run, only=only, workers=args.workers)
    if bset is None:
        print("steer roam pretrain: some behaviors are still to train; run again (without --only) to finish")
        return 0
    ft = FinetuneConfig(steps=args.ft_steps)
    agents = roam_agents(bset, None, ft, print)
    save_finetuned(bset, agents, ft, finetuned_dir(out), half=False)
    print(f"behaviors written to {out}")
    if args.export:
        bset.save(args.export, half=True, keep=args.export_keep)
        save_finetuned(bset, agents, ft, finetuned_dir(args.export), half=True)
        print(f"float16 copy written to {args.export}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from steer.roam.bench import run_bench
    from steer.roam.report import format_table, plot_report

    bset, path = _load_set(args)
    deploy, ft = _configs(args)
    methods = tuple(m for m in args.methods.split(",") if m)
    valid = METHOD_NAMES + CEILING_NAMES
    bad = [m for m in methods if m not in valid]
    if bad:
        print(f"steer roam bench: unknown methods {bad}; choose from {', '.join(valid)}", file=sys.stderr)
        return 2
    if args.seeds < 1 or args.first_seed < 0:
        print(
            f"steer roam bench: --seeds {args.seeds} --first-seed {args.first_seed}: "
            "need at least one life and a seed of 0 or more",
            file=sys.stderr,
        )
        return 2
    betas = tuple(float(b) for b in args.betas.split(",") if b)
    report = run_bench(
        bset,
        methods,
        args.seeds,
        deploy,
        ft,
        betas,
        args.json,
        args.record,
        behaviors_dir=path,
        first_seed=args.first_seed,
    )
    print(format_table(report))
    if args.json:
        print(f"report written to {args.json}")
    if args.plot:
        print(f"plot written to {plot_report(report, args.plot)}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from steer.rl.checkpoint import atomic_write_bytes
    from steer.roam.errors import ReportError
    from steer.roam.report import combine_reports, format_table, plot_report

    if args.json and any(Path(args.json).resolve() == Path(f).resolve() for f in args.reports):
        raise ReportError(f"--json {args.json} is one of the inputs; write the pooled report to a new file")
    reports = []
    for f in args.reports:
        try:
            reports.append(json.loads(Path(f).read_text()))
        except (OSError, json.JSONDecodeError) as e:
            raise ReportError(
                f"cannot read {f} as a JSON report ({e}); give files from steer roam bench --json"
            ) from e
    report = combine_reports(reports, list(args.reports))
    print(format_table(report))
    if args.json:
        atomic_write_bytes(args.json, json.dumps(report, indent=1).encode())
        print(f"pooled report written to {args.json}")
    if args.plot:
        print(f"plot written to {plot_report(report, args.plot)}")
    return 0


def _deploy(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from steer.roam.deploy import prepare, run_life
    from steer.roam.finetune import roam_agents

    bset, path = _load_set(args)
    deploy, ft = _configs(args)
    finetuned = roam_agents(bset, path, ft, print) if args.method == "roam" else None
    prepared = prepare(args.method, bset, ft, finetuned)
    if prepared.probe is not None:
        picks = zip(prepared.probe["conditions"], prepared.probe["choice"], strict=True)
        print(
            "oracle (a ceiling, told the active condition) uses " + ", ".join(f"{c} -> {b}" for c, b in picks)
        )
    res = run_life(prepared, args.suite, replace(deploy, seed=args.seed), args.record, log=print)
    goal = (
        f"reached the goal in {res.steps} steps"
        if res.reached
        else f"did not reach the goal in {res.steps} steps"
    )
    print(
        f"{args.method} on {args.suite}, seed {args.seed}: {goal}, {res.falls} falls, "
        f"{res.distance:.2f} m forward ({res.radial_distance:.2f} m from the start), "
        f"turned up to {res.max_heading_deg:.0f} deg from the goal's direction, "
        f"selection accuracy {res.selection_accuracy}, switch rate {res.switch_rate}, {res.wall_s:.1f} s"
    )
    if args.record:
        print(f"recorded to {args.record}")
    print(json.dumps(res.summary()))
    return 0


def _matrix(args: argparse.Namespace) -> int:
    from steer.rl.checkpoint import atomic_write_bytes
    from steer.roam.ceiling import PROBE_SEEDS, behavior_matrix, format_matrix, plot_matrix

    if args.steps < 1 or args.seeds < 1:
        print("steer roam matrix: --steps and --seeds must be at least 1", file=sys.stderr)
        return 2
    bset, path = _load_set(args)
    seeds = tuple(PROBE_SEEDS[0] + i for i in range(args.seeds))
    m = behavior_matrix(bset, args.steps, seeds)
    print(f"behaviors: {path} (set-up {bset.setup})")
    print(format_matrix(m))
    if args.json:
        atomic_write_bytes(Path(args.json), json.dumps(m.summary(), indent=1).encode())
        print(f"matrix written to {args.json}")
    if args.plot:
        print(f"plot written to {plot_matrix(m, args.plot)}")
    return 0


def run(args: argparse.Namespace) -> int:
    if not args.roam_command:
        print(
            "steer roam: choose a subcommand: pretrain, matrix, bench, deploy or report (see steer roam --help)",
            file=sys.stderr,
        )
        return 2
    from steer.roam.errors import RoamError

    if args.roam_command != "report":  # reading reports needs no learner
        import torch

        torch.set_num_threads(max(1, args.threads))
    commands = {
        "pretrain": _pretrain,
        "matrix": _matrix,
        "bench": _bench,
        "deploy": _deploy,
        "report": _report,
    }
    try:
        return commands[args.roam_command](args)
    except RoamError as e:
        print(f"steer roam {args.roam_command}: {e}", file=sys.stderr)
        return 2
