"""``steer collect``: record scripted tabletop demonstrations as a LeRobot v3 dataset.

Each episode performs one coarse RT-1-style task ("pick pink cup", "knock red can over", "place red can
upright", "move pink cup near blue bowl") with a grasp strategy and operator style chosen at random, so one
label covers several ways of doing it. Beside the data, ``groundtruth.jsonl`` records what the demonstrator
knew (grasp approach, primitive segments, grasp/release frames) for scoring the relabeler.

Examples::

    steer collect --episodes 8 --out data/sim
    steer collect --tasks "pick pink cup" "knock red can over" --episodes 40 --workers 2 --out data/sim
    steer collect --cameras agentview --image-size 96 --episodes 4 --out data/sim_video
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DEFAULT_TASKS = [
    "pick pink cup",
    "pick red can",
    "knock pink cup over",
    "knock red can over",
    "place pink cup upright",
    "place red can upright",
    "move red can near blue bowl",
    "move pink cup near blue bowl",
]


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "collect",
        help="record scripted demonstrations into a LeRobot dataset",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--scene", default="tabletop", help="scene preset: tabletop (default) or tabletop_novel")
    p.add_argument("--tasks", nargs="+", default=DEFAULT_TASKS, metavar="TASK", help="coarse task strings")
    p.add_argument("--episodes", type=int, default=16, help="successful episodes to record (default 16)")
    p.add_argument("--out", required=True, help="new dataset directory (refused if it exists)")
    p.add_argument("--seed", type=int, default=0, help="base seed; the same seed gives the same dataset")
    p.add_argument("--workers", type=int, default=1, help="parallel simulation processes (default 1)")
    p.add_argument("--cameras", nargs="*", default=[], help="cameras to record as video, e.g. agentview")
    p.add_argument("--image-size", type=int, default=84, help="camera resolution in pixels (default 84)")
    p.add_argument("--keep-failures", action="store_true", help="keep failed demos instead of retrying")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --out")
    p.add_argument("--repo-id", default="local/steer_sim", help="LeRobot repo id stored in the metadata")
    p.add_argument(
        "--press-prob",
        type=float,
        default=0.0,
        metavar="P",
        help="chance that a place pushes the held object onto the table for 3-8 steps before letting go, "
        "labeled 'open' (shows a policy that set an object down too low to let go); drawn from its own "
        "stream, so the rest of each demonstration is unchanged (default 0: never)",
    )
    p.add_argument(
        "--approach",
        choices=("top-down", "side", "diagonal"),
        help="grasp with this strategy in every episode instead of one drawn at random (every task must "
        "allow it: a knock-over is from the side, a stand-up from the top); e.g. more side grasps of a cup",
    )
    p.add_argument(
        "--lying-inward",
        type=float,
        default=0.0,
        metavar="P",
        help="chance that a 'place X upright' task's object lies with its top towards the robot's midline "
        "instead of away from it; standing it up then ends in a side grasp from the far side, the grasp "
        "of a cup tipped over in the hand after a side grasp from there (a pour's 'reorient vertical'); "
        "drawn from its own stream (default 0: always away)",
    )
    p.add_argument(
        "--other-side",
        type=float,
        default=0.0,
        metavar="P",
        help="chance that an episode's side and diagonal grasps come from the other side of the object than "
        "the demonstrator would choose (where that side is clear), so the side is not a function of the "
        "layout and an instruction naming it (relabel --name-sides) can steer it; own stream (default 0)",
    )
    p.add_argument(
        "--lower-blockers",
        action="store_true",
        help="where neighbours stand in the way of both sides of a side or diagonal grasp, come from the side "
        "whose tallest blocker is lower (default: the demonstrator's preferred side, where a hand coming in "
        "level with a cup can land on a can beside it and stall)",
    )
    return p


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from sim_scenes import SceneError
    from sim_scenes.collect import CollectConfig, collect

    for flag, value in (
        ("--press-prob", args.press_prob),
        ("--lying-inward", args.lying_inward),
        ("--other-side", args.other_side),
    ):
        if not 0.0 <= value <= 1.0:
            print(f"steer collect: error: {flag} must be in [0, 1], got {value}", file=sys.stderr)
            return 2
    cfg = CollectConfig(
        out=Path(args.out),
        tasks=list(args.tasks),
        episodes=args.episodes,
        scene=args.scene,
        seed=args.seed,
        workers=args.workers,
        cameras=tuple(args.cameras),
        image_size=args.image_size,
        keep_failures=args.keep_failures,
        overwrite=args.overwrite,
        repo_id=args.repo_id,
        press_prob=args.press_prob,
        lying_inward=args.lying_inward,
        approach=args.approach,
        other_side=args.other_side,
        lower_blockers=args.lower_blockers,
    )
    try:
        with tqdm(total=cfg.episodes, desc="collect", unit="episode") as bar:
            summary = collect(cfg, progress=bar.update)
    except SceneError as e:
        print(f"steer collect: error: {e}", file=sys.stderr)
        return 2
    print(summary.format())
    _save_viewer_geometry(cfg.out, cfg.scene)
    return 0


def _save_viewer_geometry(out: Path, scene: str) -> None:
    """Store the scene's viewer geometry in ``out/meta/`` so ``steer view`` of the dataset (or of its relabeled
    copies, which keep the file) never builds robosuite; ~4 s. A failure only costs that speed-up."""
    try:
        from sim_scenes.tabletop import TabletopEnv, scene_config
        from steer.viewer.geometry import save_rollout_geometry, warm_cache

        env = TabletopEnv(scene_config(scene, cameras=()))
        try:
            if save_rollout_geometry(out / "meta", scene, env) is not None:
                print(f"viewer geometry: {out / 'meta'}/scene_geometry.npz")
            warm_cache(scene, env)
        finally:
            env.close()
    except Exception as exc:  # noqa: BLE001 - the dataset is complete without it
        print(
            f"steer collect: note: viewer geometry not stored ({type(exc).__name__}: {exc})", file=sys.stderr
        )
