"""Simulated scenes and scripted demonstrators.

- :mod:`sim_scenes.tabletop`: a robosuite Panda (OSC_POSE) tabletop with named objects (``TabletopEnv``).
- :mod:`sim_scenes.scripted`: scripted primitives (grasp, lift, reorient, place, carry_over) as action generators.
- :mod:`sim_scenes.demonstrators`: RT-1-style original tasks with ground truth of how they were done.
- :mod:`sim_scenes.checkers`: success checks from simulator state (including pouring).
- :mod:`sim_scenes.collect`: recording demonstrations as LeRobot datasets.

Importing this package is cheap; robosuite is imported when a scene is built.
"""

from sim_scenes.errors import DemonstrationFailed, PlacementError, SceneError

__all__ = ["DemonstrationFailed", "PlacementError", "SceneError"]
