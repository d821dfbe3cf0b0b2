"""``steer view``: watch a recorded rollout or a (relabeled) LeRobot dataset episode in the browser (viser).

Examples::

    steer view out/pick                              # a `steer run --record out/pick` rollout
    steer view data/sim --episode 3                  # episode 3 of a `steer collect` dataset
    steer view data/sim_steer --episode 3            # a `steer relabel` output: colored segment timeline
    steer view out/pick --export pick.viser          # write a self-contained recording and exit
    steer view pick.viser                            # play an exported recording (no live scene server)

Opens http://127.0.0.1:8080 (viser moves to the next free port if it is taken; the URL is printed). The page
has play/pause, a frame scrubber, speed, the current instruction and program line, the segment timeline and
the end-effector trail. The scene (table, robot base, arm links, gripper at the end-effector pose, objects,
balls) is rebuilt from the MuJoCo model of the recording's scene; the arm links are posed from the recorded
joint angles (LeRobot datasets, which lack them, show the gripper alone). Scene geometry is cached
under ~/.cache/steer/viewer ($STEER_CACHE_DIR); recording a rollout fills it, otherwise the first view of a
scene builds robosuite once (seconds).
In a browser without a GPU (software WebGL) use --lite: the environment map alone takes it tens of seconds.

Exit status: 0 ok, 2 the path cannot be read or the export failed.
"""

from __future__ import annotations

import argparse
import sys
import time

from steer.commands import port


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "view",
        help="watch a rollout or a (relabeled) LeRobot dataset episode in the browser (viser)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "path", metavar="PATH", help="rollout dir, demo dir, LeRobot dataset root, or a .viser file"
    )
    p.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1; viser has no auth)")
    p.add_argument("--port", type=port, default=8080, help="port (default 8080)")
    p.add_argument(
        "--episode", type=int, default=0, help="episode of a dataset or demo directory (default 0)"
    )
    p.add_argument("--export", metavar="FILE.viser", help="write a self-contained .viser recording and exit")
    p.add_argument(
        "--export-fps", type=float, default=None, help="frames per second to export (default: all)"
    )
    p.add_argument("--play", action="store_true", help="start playing when opened")
    p.add_argument(
        "--lite",
        action="store_true",
        help="light rendering for browsers without a GPU (no shadows, no environment map)",
    )
    p.add_argument("--no-cache", action="store_true", help="rebuild the scene geometry instead of the cache")
    p.add_argument(
        "--for", dest="duration", type=float, default=None, metavar="SECONDS", help="exit after SECONDS"
    )
    return p


def _wait(duration: float | None) -> None:
    try:
        if duration is None:
            while True:
                time.sleep(3600)
        time.sleep(max(0.0, duration))
    except KeyboardInterrupt:
        pass


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from steer.viewer.errors import ViewerError

    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(
            f"steer view: warning: serving on {args.host}; anyone who can reach it can watch", file=sys.stderr
        )
    if Path(args.path).suffix == ".viser":
        from steer.viewer.playback import serve_recording

        try:
            httpd, url = serve_recording(args.path, host=args.host, port=args.port)
        except (ViewerError, OSError) as exc:
            print(f"steer view: {exc}", file=sys.stderr)
            return 2
        print(f"playing {args.path}: {url}", flush=True)
        _wait(args.duration)
        httpd.shutdown()
        return 0

    from steer.viewer.serve import open_viewer

    try:
        server, viewer, timings = open_viewer(
            args.path,
            episode=args.episode,
            host=args.host,
            port=args.port,
            use_cache=not args.no_cache,
            gui=not args.export,
            lite=args.lite,
        )
    except ViewerError as exc:
        print(f"steer view: {exc}", file=sys.stderr)
        return 2
    ep = viewer.episode
    print(
        f"{ep.source} {ep.path} (episode {ep.episode_index}): {ep.n_frames} frames, {len(ep.segments)} segments"
    )
    print(timings.format(), flush=True)
    try:
        if args.export:
            try:
                stats = viewer.export(args.export, fps=args.export_fps)
            except ViewerError as exc:
                print(f"steer view: {exc}", file=sys.stderr)
                return 2
            print(
                f"exported {stats.path}: {stats.bytes / 1e6:.2f} MB, {stats.frames} frames, "
                f"{stats.duration_s:.1f} s of playback, in {stats.seconds:.2f} s; play it with `steer view {stats.path}`"
            )
            return 0
        print(f"viewer at http://{server.get_host()}:{server.get_port()}  (Ctrl-C to stop)", flush=True)
        if args.play:
            viewer.play()
        _wait(args.duration)
        return 0
    finally:
        viewer.close()
        server.stop()
