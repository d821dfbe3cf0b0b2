"""Fixtures of the viewer tests: one real recorded rollout, its scene geometry and free ports.

The rollout is recorded once per run by the real path ``steer run --record`` takes (``skills_api.run_task`` on
a reference-backend ``Session``: scripted grasp + lift on the robosuite tabletop); stopping the recording fills
the run's geometry cache (``STEER_CACHE_DIR``) from the session's environment, so nothing builds robosuite
twice, even with pytest-xdist workers.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
from pathlib import Path

import pytest

PROGRAM = 'grasp("pink cup", "side")\nlift("pink cup")\n'
TASK = "pick up the pink cup"


def _shared_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory shared by all pytest-xdist workers of this run (the parent of the per-worker base)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(scope="session")
def viewer_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A private geometry cache directory (``STEER_CACHE_DIR``) for the whole run (shared by xdist workers)."""
    path = _shared_dir(tmp_path_factory) / "viewer_cache"
    path.mkdir(exist_ok=True)
    old = os.environ.get("STEER_CACHE_DIR")
    os.environ["STEER_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("STEER_CACHE_DIR", None)
    else:
        os.environ["STEER_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def recorded(tmp_path_factory: pytest.TempPathFactory, viewer_cache: Path):
    """``(rollout_dir, outcome, geometry)``: a real scripted grasp + lift rollout and its scene geometry.

    Recorded once per run: the first xdist worker records it under a lock, the others wait and reuse it (and
    the geometry it cached). ``outcome`` is the ``TaskOutcome`` of the recording worker, else its saved summary.
    """
    from steer.viewer.geometry import scene_geometry

    shared = _shared_dir(tmp_path_factory)
    out = shared / "viewer_rollout" / "pick"
    with open(shared / "viewer_rollout.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (out / "manifest.json").is_file():
                from skills_api import Session, SessionConfig, run_task

                session = Session(SessionConfig(scene="tabletop", seed=0, backend="reference"))
                try:
                    run_task(session, task=TASK, program=PROGRAM, seed=0, record=out)  # also fills the cache
                finally:
                    session.env.close()
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    manifest = json.loads((out / "manifest.json").read_text())
    geometry = scene_geometry("tabletop")
    assert geometry.from_cache, "stopping the recording should have filled the viewer's geometry cache"
    return out, manifest, geometry


@pytest.fixture()
def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
