"""``steer relabel``: densely annotate a LeRobot dataset with STEER primitives (see :mod:`relabel`).

Examples::

    steer relabel data/sim --inspect                       # features, suggested profile, sanity checks
    steer relabel data/sim data/sim_steer                  # write a NEW relabeled dataset
    steer relabel data/sim data/sim_steer --score data/sim/groundtruth.jsonl
    steer relabel data/sim --review review/                # cluster grasps, write label_map.json to edit
    steer relabel data/sim data/sim_steer --label-map review/label_map.json

Exit status: 0 when at least one episode was labeled (skips are listed in the report), 1 when nothing could be
labeled or the input is unusable (the message names the problem and the fix), 2 on usage errors.
"""

from __future__ import annotations

import argparse
import json
import sys


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "relabel",
        help="relabel a LeRobot dataset with dense STEER instructions (grasp/lift/reorient/place)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("src", help="source LeRobot v3 dataset root (never modified)")
    p.add_argument("out", nargs="?", help="NEW output dataset directory")
    p.add_argument(
        "--profile", default="steer-sim", help="built-in profile name or YAML/JSON file (default steer-sim)"
    )
    p.add_argument(
        "--inspect", action="store_true", help="print features, a suggested profile and sanity checks"
    )
    p.add_argument(
        "--review", metavar="DIR", help="cluster grasp approaches and write DIR/label_map.json + plots"
    )
    p.add_argument("--clusters", type=int, default=20, help="clusters for --review (default 20)")
    p.add_argument("--label-map", metavar="FILE", help="anchor/cluster -> approach-name map from --review")
    p.add_argument(
        "--object", dest="object_name", help="object name for every episode (else parsed from the task)"
    )
    p.add_argument(
        "--name-sides",
        action="store_true",
        help="name the side of each side grasp ('grasp the pink cup from the left side', the robot's left "
        "along the profile's left_axis) instead of the plain 'from the side'",
    )
    p.add_argument("--score", metavar="SIDECAR", help="compare with a ground-truth groundtruth.jsonl")
    p.add_argument("--tolerance", type=int, default=3, help="event matching tolerance in frames for --score")
    p.add_argument("--workers", type=int, default=1, help="processes over data shards (default 1)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing OUT (never the source)")
    p.add_argument("--copy", action="store_true", help="copy videos instead of hard-linking them")
    p.add_argument("--no-report", action="store_true", help="skip the HTML/PNG report")
    p.add_argument("--json", action="store_true", help="print machine-readable results")
    return p


def run(args: argparse.Namespace) -> int:
    from relabel import RelabelConfig, RelabelError, inspect_dataset, label_dataset, relabel
    from relabel.inspection import format_inspection
    from relabel.profiles import load_profile
    from steer_common.errors import DatasetIOError
    from steer_common.lerobot_io import open_layout

    try:
        if args.inspect:
            layout = open_layout(args.src)
            prof = load_profile(args.profile) if args.profile != "steer-sim" else None
            rep = inspect_dataset(layout, prof)
            print(json.dumps(rep, indent=2, default=str) if args.json else format_inspection(rep))
            return 0 if not rep.get("problems") else 1
        cfg = RelabelConfig(
            profile=args.profile,
            label_map=args.label_map,
            object_name=args.object_name,
            workers=args.workers,
            overwrite=args.overwrite,
            link_files=not args.copy,
            report=not args.no_report,
            name_sides=args.name_sides,
        )
        if args.review:
            from relabel.cluster import review

            _, _, episodes = label_dataset(args.src, cfg)
            path = review(episodes, args.review, k=args.clusters, dataset=args.src)
            print(f"wrote {path} (edit cluster names, then pass --label-map {path})")
            if not args.out:
                return 0
        if args.out:
            res = relabel(args.src, args.out, cfg)
            episodes = res.episodes
            fps = res.total_frames / max(res.timings["total"], 1e-9)
            print(
                f"relabeled {len(res.labeled)}/{len(episodes)} episodes ({res.total_frames} frames, "
                f"{fps:,.0f} frames/s) into {res.output}"
            )
            for e in res.skipped:
                print(f"  skipped episode {e.episode_index}: {e.skipped}")
            print(
                f"segments: {res.segments_path}" + (f"\nreport: {res.report_path}" if res.report_path else "")
            )
        elif args.score:
            _, _, episodes = label_dataset(args.src, cfg)
        elif not args.review:
            print(
                "steer relabel: give OUT (a new directory), --inspect, --review DIR or --score SIDECAR",
                file=sys.stderr,
            )
            return 2
        if args.score:
            from relabel.score import load_sidecar, score

            sc = score(episodes, load_sidecar(args.score), tolerance=args.tolerance)
            print(json.dumps(sc.to_dict(), indent=2) if args.json else sc.format())
        return 0
    except (RelabelError, DatasetIOError) as exc:
        print(f"steer relabel: error: {exc}", file=sys.stderr)
        return 1
