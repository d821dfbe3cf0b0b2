"""The live viewer on a real viser server: client HTML, scene node names, per-frame poses and GUI, playback,
a real headless Chromium screenshot of the scene, the `.viser` export (decoded, and played in Chromium), and
the `steer view` command line."""

from __future__ import annotations

import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from viewer_browser import colored_pixels, scene_region, screenshot

from steer.viewer import ExportError
from steer.viewer.app import read_viser_file, scene_node_names
from steer_common.rotations import quat_xyzw_to_wxyz


@pytest.fixture()
def live(recorded, free_port):
    """A running viewer of the recorded rollout: ``(server, viewer)``."""
    from steer.viewer.serve import open_viewer

    path, _, geometry = recorded
    # lite: headless Chromium renders with software WebGL, where the environment map alone takes ~20 s.
    server, viewer, timings = open_viewer(path, port=free_port, geometry=geometry, lite=True)
    assert timings.total < 5.0  # the 1000-step target is measured in bench/viewer.py
    yield server, viewer
    viewer.close()
    server.stop()


def _expected_nodes(viewer) -> set[str]:
    return {
        "/floor",
        "/static/g0_table_visual",
        "/objects/pink_cup",
        "/objects/blue_bowl",
        "/objects/red_can",
        "/objects/green_block",
        "/balls/ball0",
        "/robot/eef",
        "/robot/eef/finger0",
        "/robot/eef/finger1",
        *(f"/robot/links/robot0_link{i}" for i in range(1, 8)),
        "/trail/path",
        "/trail/recent",
        "/hud/instruction",
    }


def _objects_visible(img: np.ndarray) -> bool:
    counts = colored_pixels(scene_region(img))
    return counts["red"] > 150 and counts["blue"] > 150 and counts["pink"] > 100


def test_server_serves_client_and_scene(live):
    server, viewer = live
    url = f"http://127.0.0.1:{server.get_port()}/"
    with urllib.request.urlopen(url, timeout=10) as resp:
        html = resp.read().decode()
        assert resp.status == 200
    assert "<html" in html.lower() and "<script" in html.lower()
    # Scene node names, as the server holds them ...
    held = set(server.scene._handle_from_node_name)
    assert _expected_nodes(viewer) <= held
    assert set(viewer.node_names) <= held
    assert any(n.startswith("/objects/pink_cup/g") for n in held)  # the cup's own geoms
    assert any(n.startswith("/robot/eef/hand/g") for n in held)
    for i in range(1, 8):  # every arm link has its geoms under its frame
        assert any(n.startswith(f"/robot/links/robot0_link{i}/g") for n in held), i
    # ... and as the server's scene serializer (what a newly connecting client gets) sends them.
    snap = server.get_scene_serializer()
    path = Path(viewer.episode.path).parent / "snapshot.viser"
    path.write_bytes(snap.serialize())
    assert _expected_nodes(viewer) <= scene_node_names(read_viser_file(path))


def test_show_poses_every_node_and_updates_gui(live):
    server, viewer = live
    ep, geo = viewer.episode, viewer.geometry
    lift = ep.segments[1]
    k = lift.start + 5
    viewer.show(k)
    cup = ep.object_names.index("pink cup")
    node = server.scene._handle_from_node_name["/objects/pink_cup"]
    np.testing.assert_allclose(node.position, ep.object_poses[k, cup, :3], atol=1e-6)
    np.testing.assert_allclose(node.wxyz, quat_xyzw_to_wxyz(ep.object_poses[k, cup, 3:]), atol=1e-6)
    eef = server.scene._handle_from_node_name["/robot/eef"]
    np.testing.assert_allclose(eef.position, ep.eef_pos[k], atol=1e-6)
    np.testing.assert_allclose(eef.wxyz, quat_xyzw_to_wxyz(ep.eef_quat[k]), atol=1e-6)
    finger = server.scene._handle_from_node_name["/robot/eef/finger0"]
    expected = geo.finger_axes[0] * (ep.gripper_qpos[k, 0] - geo.finger_q0[0])
    np.testing.assert_allclose(finger.position, expected, atol=1e-6)
    ball = server.scene._handle_from_node_name["/balls/ball0"]
    np.testing.assert_allclose(ball.position, ep.balls[k, 0], atol=1e-6)
    # Arm links: posed by forward kinematics of the recorded joints; the last link sits next to the hand.
    link7 = server.scene._handle_from_node_name["/robot/links/robot0_link7"]
    np.testing.assert_allclose(link7.position, viewer.poses.link_pos[k, 6], atol=1e-6)
    np.testing.assert_allclose(link7.wxyz, viewer.poses.link_wxyz[k, 6], atol=1e-6)
    assert 0.05 < np.linalg.norm(link7.position - ep.eef_pos[k]) < 0.3
    link2 = server.scene._handle_from_node_name["/robot/links/robot0_link2"]
    before = np.array(link2.wxyz)
    viewer.show(ep.n_frames - 1)
    assert not np.allclose(link2.wxyz, before, atol=1e-3)  # the shoulder moved between the two frames
    viewer.show(k)
    trail = server.scene._handle_from_node_name["/trail/recent"]
    np.testing.assert_allclose(trail.points[-1, 1], ep.eef_pos[k], atol=1e-6)
    # GUI: scrubber, instruction, program line marker and timeline cursor follow the frame.
    gui = viewer._gui
    assert gui["frame"].value == k
    assert "lift the pink cup" in gui["now"].content and "`lift`" in gui["now"].content
    assert '▶  2 lift("pink cup")' in gui["program"].content
    assert f"left:{100.0 * k / ep.n_frames:.2f}%" in gui["timeline"].content
    assert server.scene._handle_from_node_name["/hud/instruction"].text == "lift the pink cup"
    # The scrubber drives the scene (what a user dragging it does).
    gui["frame"].value = 3
    assert viewer.frame == 3
    np.testing.assert_allclose(eef.position, ep.eef_pos[3], atol=1e-6)
    assert '▶  1 grasp("pink cup", "side")' in gui["program"].content
    # Playback advances frames in the background; pause stops it.
    gui["speed"].value = "4x"
    viewer.play()
    time.sleep(0.6)
    viewer.pause()
    stopped = viewer.frame
    assert stopped > 3 + 10  # 4x of 20 Hz for 0.6 s is ~48 frames; allow a slow machine
    time.sleep(0.2)
    assert viewer.frame == stopped and gui["play"].label == "Play"


def test_without_joints_the_gripper_is_drawn_alone(recorded, free_port):
    """An episode without joint_pos (a LeRobot dataset) gets the gripper but no arm link nodes."""
    from steer.viewer import load_episode
    from steer.viewer.serve import open_viewer

    path, _, geometry = recorded
    ep = load_episode(path)
    ep.joint_pos = None
    server, viewer, _ = open_viewer(ep, port=free_port, geometry=geometry, gui=False)
    try:
        held = set(server.scene._handle_from_node_name)
        assert not any(n.startswith("/robot/links") for n in held)
        assert {"/robot/eef", "/robot/eef/finger0", "/static/g0_table_visual"} <= held
        assert viewer.poses.link_pos is None
        viewer.show(10)
    finally:
        viewer.close()
        server.stop()


LOAD_SCRIPT = """
import json, sys, time
t0 = time.perf_counter()
from steer.viewer.serve import open_viewer
server, viewer, timings = open_viewer(sys.argv[1], port=int(sys.argv[2]))
ready = time.perf_counter() - t0
links = sum(n.startswith("/robot/links/") for n in viewer.node_names)
viewer.close()
server.stop()
print(json.dumps({"total": timings.total, "ready": ready, "source": timings.geometry_source,
                  "robosuite": "robosuite" in sys.modules, "links": links}))
"""


def _load_in_fresh_process(path, port: int, cache_dir) -> dict:
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "STEER_CACHE_DIR": str(cache_dir)}
    proc = subprocess.run(
        [sys.executable, "-c", LOAD_SCRIPT, str(path), str(port)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_recorded_rollout_opens_without_cache_or_robosuite(recorded, free_port, tmp_path):
    """A rollout carries its scene geometry: a fresh process with an EMPTY cache (another machine, say) opens
    it without importing robosuite, well under 2 s, from the rollout's own copy.

    Measured on a loaded 2-core machine: ~0.5 s (docs/viewer.md); building robosuite instead costs 3.5-5 s,
    and the old first load was ~7 s, so the bound catches a regression while leaving CI slack.
    """
    from steer.viewer.geometry import ROLLOUT_GEOMETRY_FILE

    path, _, _ = recorded
    assert (path / ROLLOUT_GEOMETRY_FILE).is_file()
    empty = tmp_path / "empty_cache"
    got = _load_in_fresh_process(path, free_port, empty)
    assert got["source"] == "rollout" and not got["robosuite"], got
    assert got["links"] > 7, got  # the arm is drawn (link frames + their geoms)
    assert got["total"] < 2.0, got
    assert not empty.exists()  # reading the rollout's copy does not touch the cache


def test_rollout_without_its_geometry_uses_the_warm_cache(recorded, viewer_cache, free_port, tmp_path):
    """An older rollout (no geometry file) on a machine whose cache holds the scene: cache, no robosuite."""
    import shutil

    from steer.viewer.geometry import ROLLOUT_GEOMETRY_FILE

    path, _, _ = recorded
    old = tmp_path / "old_rollout"
    shutil.copytree(path, old)
    (old / ROLLOUT_GEOMETRY_FILE).unlink()
    got = _load_in_fresh_process(old, free_port, viewer_cache)
    assert got["source"] == "cache" and not got["robosuite"], got
    assert got["links"] > 7 and got["total"] < 2.0, got


def test_chromium_screenshot_shows_the_scene(live):
    """Real headless Chromium loads the page; the 3D canvas shows the colored objects and the GUI is there."""
    server, viewer = live
    viewer.show(0)
    task = viewer.episode.task
    shot = screenshot(
        f"http://127.0.0.1:{server.get_port()}/",
        wait_js=f"document.body && document.body.innerText.includes({task!r})",
        until=_objects_visible,
    )
    assert shot.condition_met, f"the GUI never showed the task; page text: {shot.text[:500]!r}"
    assert "grasp the pink cup from the side" in shot.text  # current instruction panel
    assert shot.image.shape[:2] == (800, 1280)
    counts = colored_pixels(scene_region(shot.image))
    assert counts["red"] > 150, counts  # the red can
    assert counts["blue"] > 150, counts  # the blue bowl
    assert counts["pink"] > 100, counts  # the pink cup
    assert counts["saturated"] > 2000, counts


def test_export_decodes_and_plays_in_chromium(live, tmp_path: Path):
    from steer.viewer.playback import playback_url, serve_recording

    server, viewer = live
    ep = viewer.episode
    with pytest.raises(ExportError, match=".viser"):
        viewer.export(tmp_path / "rec.html")
    stats = viewer.export(tmp_path / "rec.viser")
    assert stats.frames == ep.n_frames and stats.bytes == (tmp_path / "rec.viser").stat().st_size
    rec = read_viser_file(stats.path)
    assert rec["durationSeconds"] == pytest.approx(ep.n_frames / ep.fps, rel=1e-6)
    assert _expected_nodes(viewer) <= scene_node_names(rec)
    # Per-frame pose updates are in the file, at increasing times.
    times = [t for t, m in rec["messages"]]
    assert times == sorted(times) and times[-1] > 0.8 * rec["durationSeconds"]
    # A thinner export has fewer frames and is smaller.
    thin = viewer.export(tmp_path / "thin.viser", fps=5)
    assert thin.frames == len(range(0, ep.n_frames, 4)) and thin.bytes < stats.bytes
    # It plays in the client without the live server: a static server for the client + file, real Chromium.
    httpd, url = serve_recording(stats.path)
    try:
        host, port = httpd.server_address[:2]
        assert url == playback_url(f"http://{host}:{port}") and "initialCameraLookAt=-0.12,0,0.85" in url
        with urllib.request.urlopen(f"http://{host}:{port}/recording.viser", timeout=10) as resp:
            assert resp.read() == stats.path.read_bytes()
        shot = screenshot(url, wait_js="document.querySelector('canvas')", until=_objects_visible)
    finally:
        httpd.shutdown()
    counts = colored_pixels(scene_region(shot.image))
    assert counts["blue"] > 150 and counts["red"] > 150, counts


def test_cli_view_export(recorded, free_port, tmp_path: Path, capsys):
    from steer.cli import main

    path, _, _ = recorded
    out = tmp_path / "cli.viser"
    assert main(["view", str(path), "--port", str(free_port), "--export", str(out)]) == 0
    text = capsys.readouterr().out
    assert "[rollout]" in text and f"exported {out}" in text  # the geometry the recording carries
    assert read_viser_file(out)["durationSeconds"] > 1.0
    assert main(["view", str(tmp_path / "nothing"), "--port", str(free_port)]) == 2
    assert "does not exist" in capsys.readouterr().err
