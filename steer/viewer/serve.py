"""Open a viewer: read the episode, get its scene geometry, start a viser server and push everything.

:func:`open_viewer` is what ``steer view`` and ``bench/viewer.py`` call; it returns the running server, the
:class:`~steer.viewer.app.ReplayViewer` and a :class:`LoadTimings` with where the load time went.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from steer.viewer.episode import Episode, load_episode
from steer.viewer.errors import SceneGeometryError
from steer.viewer.geometry import SceneGeometry, guess_scene, known_scenes, rollout_geometry, scene_geometry


@dataclass
class LoadTimings:
    """Seconds spent in each part of opening a viewer.

    Attributes:
        read: reading the rollout or dataset episode.
        geometry: getting the scene geometry (``geometry_source`` says from where).
        server: starting the viser server.
        poses: precomputing every frame's poses (arm forward kinematics included); part of ``scene``.
        scene: precomputing the poses, pushing scene nodes and GUI and showing frame 0.
        total: everything.
        geometry_source: ``rollout`` (the copy the recording carries), ``dataset`` (the copy in a
            ``steer collect`` dataset's ``meta/``), ``cache``, ``built`` (robosuite was built: the slow path)
            or ``none`` (no scene: frames and trail only).
    """

    read: float = 0.0
    geometry: float = 0.0
    server: float = 0.0
    poses: float = 0.0
    scene: float = 0.0
    total: float = 0.0
    geometry_source: str = "none"

    def format(self) -> str:
        return (
            f"loaded in {self.total:.2f} s (read {self.read:.2f} s, "
            f"scene geometry {self.geometry:.2f} s [{self.geometry_source}], "
            f"server {self.server:.2f} s, poses {self.poses:.3f} s + push {self.scene - self.poses:.2f} s)"
        )


def resolve_scene(episode: Episode) -> str | None:
    """The scene preset to draw ``episode`` in: its own when known, else guessed from its object names."""
    if episode.scene in known_scenes():
        return episode.scene
    return guess_scene(episode.object_names)


def episode_geometry(episode: Episode, use_cache: bool = True) -> SceneGeometry | None:
    """Scene geometry for ``episode``, or ``None`` (unknown scene or build failure: a warning is printed).

    In order: the copy a recorded rollout (or a ``steer collect`` dataset, under ``meta/``) carries
    (:func:`~steer.viewer.geometry.rollout_geometry`), the on-disk cache, a robosuite build (seconds); ``use_cache=False`` skips both stored copies and builds.
    """
    if use_cache:
        # a rollout carries it beside its manifest; a `steer collect` dataset (and its relabeled copies) in meta/
        if episode.source == "rollout":
            embedded = rollout_geometry(episode.path)
        else:
            embedded = rollout_geometry(episode.path / "meta", source="dataset")
        if embedded is not None:
            return embedded
    scene = resolve_scene(episode)
    if scene is None:
        print(
            f"steer view: scene of {episode.path} unknown (objects {episode.object_names}); "
            "drawing frames and the end-effector trail",
            file=sys.stderr,
        )
        return None
    try:
        return scene_geometry(scene, use_cache=use_cache)
    except SceneGeometryError as exc:
        print(f"steer view: {exc}; drawing frames and the end-effector trail", file=sys.stderr)
        return None


def open_viewer(
    path: str | Path | Episode,
    *,
    episode: int = 0,
    host: str = "127.0.0.1",
    port: int = 8080,
    use_cache: bool = True,
    gui: bool = True,
    geometry: SceneGeometry | None | bool = True,
    lite: bool = False,
) -> tuple[Any, Any, LoadTimings]:
    """Read ``path`` (or take an :class:`Episode`), start a viser server on ``host:port`` and replay it.

    Args:
        path: rollout directory, directory of rollouts, LeRobot dataset root, or an already read episode.
        episode: which episode of a dataset or demo directory.
        host: interface to listen on (``127.0.0.1`` keeps it local).
        port: port; viser moves to the next free port when it is taken (see ``server.get_port()``).
        use_cache: read stored geometry (the rollout's own copy, then the on-disk cache); ``False`` builds it.
        gui: build the GUI panel.
        geometry: ``True`` to look it up, ``False``/``None`` to draw without the scene, or a geometry to use.
        lite: light rendering for software-WebGL browsers (no shadows, no environment map).

    Returns:
        ``(server, viewer, timings)``; stop with ``viewer.close(); server.stop()``.

    Raises:
        EpisodeFormatError, EpisodeNotFoundError: ``path`` cannot be read.
    """
    import viser

    from steer.viewer.app import ReplayViewer

    timings = LoadTimings()
    t0 = time.perf_counter()
    ep = path if isinstance(path, Episode) else load_episode(path, episode)
    t1 = time.perf_counter()
    timings.read = t1 - t0
    geo = episode_geometry(ep, use_cache=use_cache) if geometry is True else (geometry or None)
    t2 = time.perf_counter()
    timings.geometry = t2 - t1
    timings.geometry_source = geo.source if geo is not None else "none"
    server = viser.ViserServer(host=host, port=port, verbose=False)
    t3 = time.perf_counter()
    timings.server = t3 - t2
    try:
        viewer = ReplayViewer(server, ep, geo, gui=gui, lite=lite)
    except BaseException:
        server.stop()
        raise
    t4 = time.perf_counter()
    timings.scene = t4 - t3
    timings.poses = viewer.poses.seconds
    timings.total = t4 - t0
    return server, viewer, timings
