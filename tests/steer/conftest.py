"""Fixtures of the viewer tests: one real recorded rollout, its scene geometry, free ports and headless Chromium.

The rollout is recorded once per session by the real path ``steer run --record`` takes (``skills_api.run_task``
on a reference-backend ``Session``: scripted grasp + lift on the robosuite tabletop); its environment is reused
to extract the scene geometry into a per-session cache (``STEER_CACHE_DIR``), so nothing builds robosuite twice.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

PROGRAM = 'grasp("pink cup", "side")\nlift("pink cup")\n'
TASK = "pick up the pink cup"

#: The headless flags that work on these machines (docs: /work/shared/reference/stack.md).
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1",
]
WINDOW = (1280, 800)


@pytest.fixture(scope="session")
def viewer_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A private geometry cache directory (``STEER_CACHE_DIR``) for the whole session."""
    path = tmp_path_factory.mktemp("viewer_cache")
    old = os.environ.get("STEER_CACHE_DIR")
    os.environ["STEER_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("STEER_CACHE_DIR", None)
    else:
        os.environ["STEER_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def recorded(tmp_path_factory: pytest.TempPathFactory, viewer_cache: Path):
    """``(rollout_dir, outcome, geometry)``: a real scripted grasp + lift rollout and its scene geometry."""
    from skills_api import Session, SessionConfig, run_task
    from steer.viewer.geometry import scene_geometry

    out = tmp_path_factory.mktemp("rollouts") / "pick"
    session = Session(SessionConfig(scene="tabletop", seed=0, backend="reference"))
    try:
        outcome = run_task(session, task=TASK, program=PROGRAM, seed=0, record=out)
        geometry = scene_geometry("tabletop", env=session.env)  # fills the session cache
    finally:
        session.env.close()
    return out, outcome, geometry


@pytest.fixture()
def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def chromium_screenshot(url: str, out: Path, budget_ms: int = 10000, timeout_s: float = 90.0) -> np.ndarray:
    """Load ``url`` in real headless Chromium and return the screenshot as an ``(H, W, 3)`` uint8 array.

    ``budget_ms`` is Chromium's virtual-time budget: how long the page runs (websocket, WebGL) before the shot.
    """
    from PIL import Image

    exe = shutil.which("chromium")
    if exe is None:
        pytest.fail("Debian's chromium is not installed; run `bash scripts/setup.sh` (it installs it)")
    profile = tempfile.mkdtemp(prefix="steer-chromium-")
    try:
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={WINDOW[0]},{WINDOW[1]}",
            f"--virtual-time-budget={budget_ms}",
            f"--screenshot={out}",
            url,
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        assert out.is_file(), f"chromium wrote no screenshot (rc {proc.returncode}): {proc.stderr[-2000:]}"
        return np.asarray(Image.open(out).convert("RGB"))
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def scene_region(img: np.ndarray) -> np.ndarray:
    """The 3D canvas part of a screenshot: without the GUI panel (right), the WebGL notice and the axes gizmo."""
    h, w = img.shape[:2]
    region = img[:, : int(w * 0.72)].copy()
    region[: int(h * 0.2), : int(w * 0.26)] = 255  # the 'software WebGL' notice (top left)
    region[int(h * 0.88) :, : int(w * 0.08)] = 255  # the axes gizmo (bottom left)
    return region


def colored_pixels(img: np.ndarray) -> dict[str, int]:
    """Counts of clearly red, blue and pink pixels (the scene's can, bowl and cup), and all saturated ones."""
    rgb = img.astype(np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    sat = rgb.max(axis=-1) - rgb.min(axis=-1)
    return {
        "red": int(np.sum((r > 140) & (g < 90) & (b < 90))),
        "blue": int(np.sum((b > 140) & (r < 110) & (g < 150) & (b - r > 60))),
        "pink": int(np.sum((r > 170) & (b > 110) & (g < 140) & (r - g > 60))),
        "saturated": int(np.sum(sat > 60)),
    }
