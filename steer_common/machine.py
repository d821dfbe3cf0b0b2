"""One line naming the machine a benchmark ran on (CPU model, cores, load, Python), for bench/ scripts."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def describe_machine() -> str:
    """``host: CPU model, N CPUs (load L), Python X, OS`` — load matters on shared machines."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{platform.node()}: {cpu}, {os.cpu_count()} CPUs (load {load:.1f}), "
        f"Python {platform.python_version()}, {platform.system()} {platform.release()}"
    )
