"""Fixtures of the viewer tests: one real recorded rollout, its scene geometry and free ports.

The rollout is recorded once per session by the real path ``steer run --record`` takes (``skills_api.run_task``
on a reference-backend ``Session``: scripted grasp + lift on the robosuite tabletop); its environment is reused
to extract the scene geometry into a per-session cache (``STEER_CACHE_DIR``), so nothing builds robosuite twice.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest

PROGRAM = 'grasp("pink cup", "side")\nlift("pink cup")\n'
TASK = "pick up the pink cup"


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
