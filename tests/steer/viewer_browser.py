"""Real headless Chromium for the viewer tests, driven over the DevTools protocol (stdlib + ``websockets``).

``--screenshot`` with ``--virtual-time-budget`` is not used: virtual time fast-forwards the client's 5 s
websocket-open timeout, so on a loaded machine the page disconnects (and dims the scene) before the shot.
Instead Chromium runs with ``--remote-debugging-port``; :func:`screenshot` navigates, waits in real time until a
JavaScript condition holds (or a deadline), and captures the page with ``Page.captureScreenshot``.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: The headless flags that work on these machines (/work/shared/reference/stack.md).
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


class ChromiumMissing(RuntimeError):
    """Debian's ``chromium`` is not installed (``bash scripts/setup.sh`` installs it)."""


@dataclass
class Shot:
    """A screenshot and what the page said when it was taken."""

    image: np.ndarray  # (H, W, 3) uint8
    text: str  # document.body.innerText
    waited_s: float
    condition_met: bool


CALL_GRACE_S = 30.0  # how long past the shot's deadline one DevTools call may take before the test gives up
SESSION_GRACE_S = 90.0  # how long past it the whole session may run before the browser is killed and retried


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def screenshot(
    url: str,
    wait_js: str = "true",
    settle_s: float = 1.0,
    timeout_s: float = 40.0,
    until: Callable[[np.ndarray], bool] | None = None,
    attempts: int = 2,
) -> Shot:
    """Open ``url`` in headless Chromium, wait until ``wait_js`` is truthy (polled), ``settle_s`` more, and shoot.

    With ``until``, shots are retaken (software WebGL fades the scene in over a few seconds) until
    ``until(image)`` holds or ``timeout_s`` is reached; the last shot is returned either way.

    A session that stops answering (a renderer starved of CPU on a loaded 2-core machine once held a CI run
    for its whole time limit) is abandoned after ``timeout_s + SESSION_GRACE_S``: the whole Chromium process
    group is killed and a fresh browser tries again, up to ``attempts`` times in all.

    Raises:
        ChromiumMissing: no ``chromium`` on PATH.
        RuntimeError: every attempt hung or failed (the message names the last reason).
    """
    exe = shutil.which("chromium")
    if exe is None:
        raise ChromiumMissing("Debian's chromium is not installed; run `bash scripts/setup.sh`")
    reasons = []
    for _ in range(attempts):
        try:
            return _one_session(exe, url, wait_js, settle_s, timeout_s, until)
        except RuntimeError as err:
            reasons.append(str(err))
    raise RuntimeError(f"chromium failed {attempts} times: {'; '.join(reasons)}")


def _one_session(exe: str, url: str, wait_js: str, settle_s: float, timeout_s: float, until) -> Shot:
    from PIL import Image

    profile = tempfile.mkdtemp(prefix="steer-chromium-")
    port = _free_port()
    # Its own process group, so the renderer, GPU and zygote children die with the browser.
    proc = subprocess.Popen(
        [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={WINDOW[0]},{WINDOW[1]}",
            f"--remote-debugging-port={port}",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + timeout_s
        ws_url = None
        while time.monotonic() < deadline and ws_url is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                    pages = [p for p in json.loads(r.read()) if p.get("type") == "page"]
                    ws_url = pages[0]["webSocketDebuggerUrl"] if pages else None
            except OSError:
                time.sleep(0.2)
        if ws_url is None:
            raise RuntimeError(f"chromium's DevTools endpoint on port {port} never came up")
        # The DevTools session runs in a daemon thread joined with a hard limit: whatever blocks in it (a
        # call, the websocket's close, the event loop's shutdown) cannot hold the test past that limit.
        result: dict = {}

        def drive() -> None:
            try:
                result["shot"] = asyncio.run(_drive(ws_url, url, wait_js, settle_s, deadline, until, Image))
            except BaseException as err:  # handed to the caller's thread below
                result["error"] = err

        worker = threading.Thread(target=drive, name="chromium-devtools", daemon=True)
        worker.start()
        worker.join(timeout_s + SESSION_GRACE_S)
        if worker.is_alive():
            raise RuntimeError(f"the chromium session hung for {timeout_s + SESSION_GRACE_S:.0f} s")
        if "error" in result:
            err = result["error"]
            raise err if isinstance(err, RuntimeError) else RuntimeError(f"chromium session: {err!r}")
        return result["shot"]
    finally:
        _kill_group(proc)
        shutil.rmtree(profile, ignore_errors=True)


def _kill_group(proc: subprocess.Popen) -> None:
    """Terminate Chromium's whole process group; kill whatever is left (the browser after 10 s, its children)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=5)


async def _drive(ws_url, url, wait_js, settle_s, deadline, until, Image) -> Shot:
    import websockets

    async with websockets.connect(ws_url, max_size=64 * 1024 * 1024) as ws:
        counter = 0

        async def call(method: str, **params):
            nonlocal counter
            counter += 1
            my_id = counter
            await ws.send(json.dumps({"id": my_id, "method": method, "params": params}))
            # A renderer starved of CPU can stop answering; bound every call so the test fails with a
            # reason instead of holding a pytest worker forever.
            limit = max(deadline - time.monotonic(), 0.0) + CALL_GRACE_S
            try:
                return await asyncio.wait_for(_reply(my_id, method), timeout=limit)
            except TimeoutError:
                raise RuntimeError(f"chromium did not answer {method} within {limit:.0f} s") from None

        async def _reply(my_id: int, method: str):
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == my_id:
                    if "error" in msg:
                        raise RuntimeError(f"{method}: {msg['error']}")
                    return msg.get("result", {})

        async def evaluate(expr: str):
            res = await call("Runtime.evaluate", expression=expr, returnByValue=True)
            return res.get("result", {}).get("value")

        t0 = time.monotonic()
        await call("Page.enable")
        await call(
            "Emulation.setDeviceMetricsOverride",
            width=WINDOW[0],
            height=WINDOW[1],
            deviceScaleFactor=1,
            mobile=False,
        )
        await call("Page.navigate", url=url)
        met = False
        while time.monotonic() < deadline:
            try:
                met = bool(await evaluate(f"Boolean({wait_js})"))
            except RuntimeError:
                met = False
            if met:
                break
            await asyncio.sleep(0.25)
        await asyncio.sleep(settle_s)
        while True:
            shot = await call("Page.captureScreenshot", format="png")
            img = np.asarray(Image.open(io.BytesIO(base64.b64decode(shot["data"]))).convert("RGB"))
            if until is None or until(img) or time.monotonic() > deadline:
                break
            await asyncio.sleep(0.5)
        text = await evaluate("document.body ? document.body.innerText : ''") or ""
        return Shot(image=img, text=text, waited_s=time.monotonic() - t0, condition_met=met)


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
