"""Shared test setup: keep every test offline and away from the user's Hugging Face cache.

The environment is set at import time, before any test imports lerobot or datasets (they read it once).
"""

from __future__ import annotations

import os
import tempfile

_HF_TMP = tempfile.mkdtemp(prefix="steer-tests-hf-")
os.environ["HF_HUB_OFFLINE"] = "1"
os.environ.setdefault("HF_HOME", os.path.join(_HF_TMP, "hf_home"))
os.environ.setdefault("HF_DATASETS_CACHE", os.path.join(_HF_TMP, "datasets_cache"))
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MUJOCO_GL", "egl")
