"""keep_freed_memory: a loop that frees and reallocates the same blocks stops page-faulting them back in."""

from __future__ import annotations

import subprocess
import sys

import pytest

from steer_common import memory

# Four blocks of 0.3-2.4 MB allocated and freed per step, as a training step's activations are; prints the
# minor page faults per step after a warm-up.
_LOOP = """
import resource, sys
import numpy as np
from steer_common.memory import keep_freed_memory
if sys.argv[1] == "keep":
    assert keep_freed_memory()
def step():
    blocks = [np.ones(n) for n in (150_000, 300_000, 40_000, 150_000)]
    del blocks
for _ in range(5):
    step()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(50):
    step()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 50)
"""


def _faults_per_step(mode: str) -> float:
    out = subprocess.run([sys.executable, "-c", _LOOP, mode], capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator only")
def test_freed_blocks_stay_mapped_for_the_next_step():
    plain, kept = _faults_per_step("plain"), _faults_per_step("keep")
    # By default glibc trims the freed blocks off its heap and maps their pages in again every step
    # (about 1200 faults a step here: all 4.8 MB of them); kept, the pages stay mapped.
    assert plain > 500
    assert kept < 5


def test_elsewhere_than_linux_it_changes_nothing(monkeypatch):
    monkeypatch.setattr(memory, "_applied", None)  # as in a process that has not called it yet
    monkeypatch.setattr(memory.sys, "platform", "darwin")
    assert memory.keep_freed_memory() is False
    assert memory.keep_freed_memory() is False  # the first call's outcome, remembered
