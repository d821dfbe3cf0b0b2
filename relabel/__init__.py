"""STEER relabeling: densely annotate LeRobot datasets with grasp / lift / reorient / place instructions.

Import is light (numpy only); pyarrow, lerobot, matplotlib and mujoco load inside the functions that need them.

Public API::

    from relabel import relabel, RelabelConfig
    result = relabel("data/sim", "data/sim_steer", RelabelConfig(profile="steer-sim"))
"""

from relabel.anchors import ANCHORS, DEFAULT_ANCHOR_NAMES, LabelMap, nearest_anchor
from relabel.errors import (
    LabelMapError,
    NothingLabeledError,
    OutputPathError,
    ProfileError,
    RelabelError,
    ScoreError,
    SourceDatasetError,
)
from relabel.events import EpisodeLabels, EventConfig, Segment
from relabel.inspection import inspect_dataset
from relabel.pipeline import RelabelConfig, RelabelResult, label_dataset, relabel
from relabel.profiles import BUILTIN_PROFILES, Profile, load_profile, profile_from_dict
from relabel.score import Score, load_sidecar, score

__all__ = [
    "ANCHORS",
    "BUILTIN_PROFILES",
    "DEFAULT_ANCHOR_NAMES",
    "EpisodeLabels",
    "EventConfig",
    "LabelMap",
    "LabelMapError",
    "NothingLabeledError",
    "OutputPathError",
    "Profile",
    "ProfileError",
    "RelabelConfig",
    "RelabelError",
    "RelabelResult",
    "Score",
    "ScoreError",
    "Segment",
    "SourceDatasetError",
    "inspect_dataset",
    "label_dataset",
    "load_profile",
    "load_sidecar",
    "nearest_anchor",
    "profile_from_dict",
    "relabel",
    "score",
]
