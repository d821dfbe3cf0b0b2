"""Browser viewer for rollouts and (relabeled) LeRobot datasets, on viser (``steer view PATH``).

- :mod:`steer.viewer.episode`: read a ``steer-rollout`` directory or a LeRobot v3 episode into an ``Episode``
  (numpy/json/pyarrow only; never imports ``skills_api``).
- :mod:`steer.viewer.geometry`: the scene's MuJoCo visual geoms, grouped by owner, cached on disk and
  carried by recorded rollouts and collected datasets (``scene_geometry.npz``).
- :mod:`steer.viewer.app`: ``ReplayViewer`` (scene nodes, timeline GUI, playback, ``.viser`` export).
- :mod:`steer.viewer.serve`: ``open_viewer`` (load + server + viewer, with timings) for the CLI and the bench.

Importing this package is cheap: viser, robosuite and pyarrow are imported when used.
"""

from steer.viewer.episode import Episode, Segment, load_episode
from steer.viewer.errors import (
    EpisodeFormatError,
    EpisodeNotFoundError,
    ExportError,
    SceneGeometryError,
    ViewerError,
)

__all__ = [
    "Episode",
    "EpisodeFormatError",
    "EpisodeNotFoundError",
    "ExportError",
    "SceneGeometryError",
    "Segment",
    "ViewerError",
    "load_episode",
]
