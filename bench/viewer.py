"""Benchmark: `steer view` load time of a >=1000-step rollout (own geometry, cold, warm), scrubbing, message sizes.

    python bench/viewer.py [--rollout DIR] [--steps 1000] [--port 8190] [--repeats 3]

Without ``--rollout`` a real rollout is recorded first with the scripted reference backend (the pour program,
then two pick-and-place calls), the same way ``steer run --record`` does, aiming at ``--steps`` steps (the
length it got is printed). Recording fills the viewer cache; it is recorded into a cache of its own, so the
measurements below start from an empty one.

Measured (all on a real viser server, no browser needed), and printed with the machine and its load:

- baseline (same run): a fresh process that imports viser + the viewer, reads the rollout and starts a bare
  viser server: the floor any `steer view` pays; the loads are reported as ratios to it;
- load, fresh process: ``steer view DIR --for 0`` from start to the printed URL (a ready scene + GUI):
  *rollout's own geometry* = the recording as written (it carries ``scene_geometry.npz``), empty geometry
  cache: what a shared rollout gets on another machine; and the same rollout without that file (as older
  recordings are): *cold* = empty cache (builds the robosuite scene, then fills the cache), *warm* = cache
  filled;
- load, in process: ``open_viewer`` (read + geometry + server + per-frame poses + scene push), warm;
- scrub: wall time of ``ReplayViewer.show(frame)`` for random frames (what dragging the scrubber does);
- message sizes: the initial scene a client receives (raw and zstd), bytes per frame update, the export.

Target: a 1000-step rollout loads in under 2 s.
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


def time_to_ready(cmd: list[str]) -> tuple[float, str, int]:
    """Run ``cmd`` (a ``steer view ... --for 0``); seconds from start to its ``viewer at`` line, its timing line."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=os.environ.copy()
    )
    ready, loaded, tail = float("nan"), "", []
    assert proc.stdout is not None
    for line in proc.stdout:
        tail = [*tail[-5:], line.strip()]
        if line.startswith("loaded in"):
            loaded = line.strip()
        if line.startswith("viewer at"):
            ready = time.perf_counter() - t0
    proc.wait()
    return ready, loaded or " | ".join(tail), proc.returncode


FLOOR = """
import sys, time
t0 = time.perf_counter()
import viser
from steer.viewer import load_episode
ep = load_episode(sys.argv[1])
server = viser.ViserServer(port=int(sys.argv[2]), verbose=False)
print(f"ready {time.perf_counter() - t0:.3f}", flush=True)
server.stop()
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rollout", type=Path, help="an existing rollout directory (else one is recorded)")
    ap.add_argument("--steps", type=int, default=1000, help="minimum rollout length to record (default 1000)")
    ap.add_argument("--port", type=int, default=8190)
    ap.add_argument("--repeats", type=int, default=3, help="fresh-process runs per case (default 3)")
    ap.add_argument("--scrubs", type=int, default=300, help="random frames to show for the scrub timing")
    args = ap.parse_args()

    import numpy as np

    tmp = Path(tempfile.mkdtemp(prefix="steer-bench-viewer-"))
    cache = tmp / "cache"
    os.environ["STEER_CACHE_DIR"] = str(
        tmp / "record_cache"
    )  # recording warms this one, not the measured one
    rollout = args.rollout or record(tmp / "rollout", args.steps)
    os.environ["STEER_CACHE_DIR"] = str(cache)

    from steer.viewer import load_episode
    from steer.viewer.serve import open_viewer

    ep0 = load_episode(rollout)
    joints = "with joint_pos: arm links drawn" if ep0.joint_pos is not None else "no joint_pos: gripper only"
    print(describe_machine())
    print(f"rollout {rollout}: {ep0.n_frames} frames, {joints}")

    def run_case(label: str, cmd: list[str], clear: bool) -> list[float]:
        times = []
        for i in range(args.repeats if not clear else max(1, min(args.repeats, 2))):
            if clear:
                shutil.rmtree(cache, ignore_errors=True)
            t, line, rc = time_to_ready(cmd)
            times.append(t)
            print(f"  {label} #{i + 1}: {t:.2f} s to ready (rc {rc}); {line}")
        return times

    view = [sys.executable, "-m", "steer.cli", "view", str(rollout), "--port", str(args.port), "--for", "0"]
    floors = []
    for i in range(args.repeats):
        t0 = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-c", FLOOR, str(rollout), str(args.port)], capture_output=True, text=True
        )
        floors.append(time.perf_counter() - t0)
        ready = next((ln for ln in out.stdout.splitlines() if ln.startswith("ready")), out.stderr[-200:])
        print(f"  baseline #{i + 1}: {floors[-1]:.2f} s wall ({ready} s in the script, rc {out.returncode})")
    from steer.viewer.geometry import ROLLOUT_GEOMETRY_FILE

    # The same rollout without the geometry copy it carries: what older recordings (and datasets) get.
    bare = tmp / "rollout_without_geometry"
    shutil.copytree(rollout, bare, ignore=shutil.ignore_patterns(ROLLOUT_GEOMETRY_FILE))
    bare_view = [*view[:4], str(bare), *view[5:]]
    carried = (rollout / ROLLOUT_GEOMETRY_FILE).is_file()
    if carried:
        size = (rollout / ROLLOUT_GEOMETRY_FILE).stat().st_size
        print(f"the rollout carries its scene geometry ({ROLLOUT_GEOMETRY_FILE}, {size / 1e6:.2f} MB)")
    else:
        print(f"note: {rollout} has no {ROLLOUT_GEOMETRY_FILE} (recorded before it existed)")
    own = run_case("rollout's own geometry (empty cache)", view, clear=True) if carried else []
    cold = run_case("cold (no geometry copy, empty cache: builds robosuite)", bare_view, clear=True)
    warm = run_case("warm (no geometry copy, cache filled)", bare_view, clear=False)
    floor, c, w = statistics.median(floors), statistics.median(cold), statistics.median(warm)
    o = statistics.median(own) if own else float("nan")
    print(
        f"fresh process, median: baseline (python + viser + read + bare server) {floor:.2f} s; "
        f"rollout's own geometry {o:.2f} s ({o / floor:.1f}x baseline); "
        f"cold {c:.2f} s ({c / floor:.1f}x baseline); warm {w:.2f} s ({w / floor:.1f}x baseline)"
    )

    server, viewer, warm_in = open_viewer(rollout, port=args.port)
    print(f"in process, warm: {viewer.episode.n_frames} frames, {warm_in.format()}")

    ep = viewer.episode
    geo = viewer.geometry
    snap = server.get_scene_serializer()
    n_init, raw_init = message_bytes(snap)
    init_file = len(snap.serialize())
    links = sum(1 for n in viewer.node_names if n.startswith("/robot/links/"))
    print(
        f"initial scene: {len(viewer.node_names)} named nodes ({links} under /robot/links), {n_init} messages, "
        f"{raw_init / 1e6:.2f} MB raw ({init_file / 1e6:.2f} MB zstd as .viser); meshes {geo.n_triangles} triangles"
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
    for label, t in (("rollout's own geometry", o), ("warm cache", w), ("cold, no copy", c)):
        verdict = "OK" if t < 2.0 else "OVER"
        print(
            f"target: {ep.n_frames}-step rollout ready in < 2 s, fresh process, {label}: {t:.2f} s {verdict}"
        )
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
