"""Benchmark: `steer view` load time of a >=1000-step rollout, scrubbing cost, and the viser message sizes.

    python bench/viewer.py [--rollout DIR] [--steps 1000] [--port 8190]

Without ``--rollout`` a real rollout is recorded first with the scripted reference backend (the pour program,
then two pick-and-place calls), the same way ``steer run --record`` does, aiming at ``--steps`` steps (the length it got is printed).

Measured (all on a real viser server, no browser needed):

- load: ``open_viewer`` from the rollout directory to a ready scene + GUI, with the scene geometry from the
  cache (the normal case) and, once, built from robosuite (cold; the cache is then filled);
- scrub: wall time of ``ReplayViewer.show(frame)`` for random frames (what dragging the scrubber does: all pose
  updates of a frame in one ``server.atomic()`` block);
- message sizes: the initial scene a client receives (serialized by viser, compressed and raw), the bytes one
  frame update sends (msgpack + binary payloads, poses + trail + GUI text), and the exported ``.viser`` file.

Target (issue 7 §5): a 1000-step rollout loads in under 2 s. Prints the machine it ran on.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from steer_common.machine import describe_machine

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

POUR = """grasp("pink cup", "side")
lift("pink cup")
reorient("pink cup", "horizontal")
reorient("pink cup", "vertical")
place("pink cup")
grasp("red can", "side")
lift("red can")
place("red can")
grasp("green block", "top-down")
lift("green block")
place("green block")
"""


def record(out: Path, steps: int) -> Path:
    """Record a real rollout of at least ``steps`` steps (pour + pick) with the reference backend."""
    from skills_api import Session, SessionConfig, run_task

    session = Session(SessionConfig(scene="tabletop", seed=0, backend="reference"))
    t0 = time.perf_counter()
    outcome = run_task(
        session,
        task="pour the balls from the pink cup into the bowl",
        program=POUR,
        seed=0,
        record=out,
        stop_on_failure=False,  # a failed call still records its steps; the length is what matters here
    )
    import json

    manifest = json.loads((out / "manifest.json").read_text())
    n = manifest["n_steps"]
    calls = ", ".join(f"{c['primitive']}:{'ok' if c['success'] else 'failed'}" for c in manifest["calls"])
    print(
        f"recorded {out}: {n} steps in {time.perf_counter() - t0:.1f} s (task success={outcome.success}; {calls})"
    )
    if n < steps:
        print(f"note: the rollout has {n} < {steps} steps; numbers below are for {n} steps")
    session.env.close()
    return out


def message_bytes(serializer) -> tuple[int, int]:
    """(messages, bytes) recorded by a live viser serializer: msgpack of each message + its binary buffers."""
    import msgspec

    msgs = serializer._messages
    meta = sum(len(msgspec.msgpack.encode(d)) for _, d in msgs)
    return len(msgs), meta + sum(b.nbytes for b in serializer._binary_buffers)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rollout", type=Path, help="an existing rollout directory (else one is recorded)")
    ap.add_argument("--steps", type=int, default=1000, help="minimum rollout length to record (default 1000)")
    ap.add_argument("--port", type=int, default=8190)
    ap.add_argument("--scrubs", type=int, default=300, help="random frames to show for the scrub timing")
    args = ap.parse_args()

    import numpy as np

    tmp = Path(tempfile.mkdtemp(prefix="steer-bench-viewer-"))
    os.environ["STEER_CACHE_DIR"] = str(tmp / "cache")  # empty: the first load is cold
    rollout = args.rollout or record(tmp / "rollout", args.steps)

    from steer.viewer.serve import open_viewer

    print(describe_machine())
    # Fresh processes, as a user runs it: `steer view DIR --export F` (load, export, exit), without and with the
    # geometry cache. "loaded in" is the viewer's own timing; the wall time adds interpreter and import start-up.
    runs = (
        ("fresh process, --no-cache (cold)", ["--no-cache"]),
        ("fresh process, empty cache (cold, fills it)", []),
        ("fresh process, cached (warm)", []),
    )
    for label, extra in runs:
        cmd = [sys.executable, "-m", "steer.cli", "view", str(rollout), "--export", str(tmp / "cli.viser")]
        t0 = time.perf_counter()
        proc = subprocess.run(
            [*cmd, "--port", str(args.port), *extra], capture_output=True, text=True, env=os.environ.copy()
        )
        wall = time.perf_counter() - t0
        loaded = next(
            (ln for ln in proc.stdout.splitlines() if ln.startswith("loaded in")), proc.stderr[-300:]
        )
        print(f"{label}: wall {wall:.2f} s (rc {proc.returncode}); {loaded}")

    # In this process: the cache directory was filled above, so clear it for a cold in-process open.
    shutil.rmtree(Path(os.environ["STEER_CACHE_DIR"]), ignore_errors=True)
    # The first open builds robosuite (cold: robosuite is already imported here) and fills the cache; the second is warm.
    server, viewer, cold = open_viewer(rollout, port=args.port)
    print(f"cold (geometry built from robosuite): {viewer.episode.n_frames} frames, {cold.format()}")
    viewer.close()
    server.stop()
    server, viewer, warm = open_viewer(rollout, port=args.port)
    print(f"warm (geometry cache): {viewer.episode.n_frames} frames, {warm.format()}")

    ep = viewer.episode
    geo = viewer.geometry
    snap = server.get_scene_serializer()
    n_init, raw_init = message_bytes(snap)
    init_file = len(snap.serialize())
    print(
        f"initial scene: {len(viewer.node_names)} named nodes, {n_init} messages, {raw_init / 1e6:.2f} MB raw "
        f"({init_file / 1e6:.2f} MB zstd as .viser); meshes {geo.n_triangles} triangles"
    )

    # Per-frame update size: record everything (scene + GUI) a frame change sends.
    live = server._websock_server.get_message_serializer(filter=lambda m: True)
    frames = list(range(1, ep.n_frames))
    for f in frames:
        viewer.show(f)
    n_msgs, n_bytes = message_bytes(live)
    live.serialize()  # unregisters it
    print(
        f"playback updates: {n_msgs / len(frames):.1f} messages, {n_bytes / len(frames) / 1e3:.2f} kB per frame "
        f"({n_bytes / 1e6:.2f} MB for all {len(frames)} frames; GUI and scene together)"
    )

    # Scrub: random jumps, as dragging the slider does.
    rng = np.random.default_rng(0)
    times = []
    for f in rng.integers(0, ep.n_frames, args.scrubs):
        t0 = time.perf_counter()
        viewer.show(int(f))
        times.append(time.perf_counter() - t0)
    times_ms = sorted(1000 * t for t in times)
    print(
        f"scrub: show(frame) median {statistics.median(times_ms):.2f} ms, p95 {times_ms[int(0.95 * len(times_ms))]:.2f} ms, "
        f"max {times_ms[-1]:.2f} ms over {len(times_ms)} random frames"
    )

    stats = viewer.export(tmp / "rollout.viser")
    print(
        f"export: {stats.path.name} {stats.bytes / 1e6:.2f} MB for {stats.frames} frames "
        f"({stats.bytes / stats.frames / 1e3:.2f} kB/frame incl. the scene), {stats.seconds:.2f} s"
    )
    thin = viewer.export(tmp / "rollout_5fps.viser", fps=5)
    print(f"export at 5 fps: {thin.bytes / 1e6:.2f} MB for {thin.frames} frames, {thin.seconds:.2f} s")
    viewer.close()
    server.stop()
    verdict = "OK" if warm.total < 2.0 else "OVER"
    print(
        f"target: {ep.n_frames}-step rollout loads in < 2 s with the geometry cache: {warm.total:.2f} s {verdict}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
