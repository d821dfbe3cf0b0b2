"""Play an exported ``.viser`` recording without a viser server: a static HTTP server for the client + file.

viser's web client (shipped prebuilt in the wheel, ``viser/client/build``) plays a recording when opened with
``?playbackPath=<url>``. :func:`serve_recording` serves that client and the recording from one local static
HTTP server (standard library only) and returns the URL to open; ``steer view FILE.viser`` uses it. The same
two pieces (the client build directory and the file) are all a static web host needs for sharing.
"""

from __future__ import annotations

import functools
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import quote

from steer.viewer.errors import ExportError

RECORDING_URL = "/recording.viser"


def client_build_dir() -> Path:
    """The viser web client's prebuilt directory inside the installed wheel."""
    import viser

    build = Path(viser.__file__).parent / "client" / "build"
    if not (build / "index.html").is_file():
        raise ExportError(f"viser's prebuilt client is missing ({build}/index.html); reinstall viser")
    return build


class _Handler(SimpleHTTPRequestHandler):
    recording: Path = Path()

    def translate_path(self, path: str) -> str:
        if path.split("?", 1)[0] == RECORDING_URL:
            return str(self.recording)
        return super().translate_path(path)

    def log_message(self, format: str, *args: object) -> None:  # quiet
        pass


def playback_url(base: str) -> str:
    """The client URL under ``base`` that plays the served recording, from the live viewer's initial camera."""
    from steer.viewer.app import CAMERA_LOOK_AT, CAMERA_POSITION

    return (
        f"{base}/?playbackPath={quote(RECORDING_URL)}"
        + "&initialCameraPosition="
        + ",".join(f"{v:g}" for v in CAMERA_POSITION)
        + "&initialCameraLookAt="
        + ",".join(f"{v:g}" for v in CAMERA_LOOK_AT)
    )


def serve_recording(
    recording: str | Path, host: str = "127.0.0.1", port: int = 0
) -> tuple[ThreadingHTTPServer, str]:
    """Serve viser's client and ``recording`` on ``host:port`` (0 = any free port) in a daemon thread.

    Returns:
        ``(httpd, url)``: the server (``httpd.shutdown()`` stops it) and the URL that plays the recording.

    Raises:
        ExportError: the recording does not exist or is not a ``.viser`` file.
    """
    rec = Path(recording)
    if rec.suffix != ".viser" or not rec.is_file():
        raise ExportError(
            f"{rec} is not a .viser recording (write one with `steer view PATH --export F.viser`)"
        )
    handler = type("RecordingHandler", (_Handler,), {"recording": rec.resolve()})
    httpd = ThreadingHTTPServer((host, port), functools.partial(handler, directory=str(client_build_dir())))
    threading.Thread(target=httpd.serve_forever, name="steer-viewer-playback", daemon=True).start()
    h, p = httpd.server_address[:2]
    return httpd, playback_url(f"http://{h}:{p}")
