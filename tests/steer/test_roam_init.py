"""The ``steer.roam`` package: its names resolve to the submodules' objects, without importing torch up front."""

from __future__ import annotations

import subprocess
import sys

import pytest


def test_importing_the_package_and_its_light_modules_leaves_torch_unloaded():
    code = "import sys, steer.roam, steer.roam.report, steer.roam.errors; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_every_public_name_is_the_submodules_object():
    import importlib

    import steer.roam as roam

    for name in roam.__all__:
        module = importlib.import_module(f"steer.roam.{roam._LAZY.get(name, 'errors')}")
        assert getattr(roam, name) is getattr(module, name), name
    with pytest.raises(AttributeError, match="no attribute 'walk_on_water'"):
        roam.walk_on_water  # noqa: B018
