"""Keep the memory a training loop frees for its next step, instead of returning it to the kernel.

A training step allocates and frees the same megabytes of activations and gradients every step. glibc's
allocator hands the free top of its heap back to the kernel once more than its trim threshold lies there,
and gives blocks above its mmap threshold mappings of their own, unmapped when freed; so step after step
the kernel maps those pages in again. Raising both thresholds, and the padding the heap grows by, keeps the
pages mapped. What is computed does not change (the same weights bit for bit, tested on the recipe's first
stage), only the memory the process keeps (its peak, which it reached anyway). Measured on a 2-core VM:
a SAC update of the 10-critic ensemble (batch 256) page-faulted about 4,000 times and ran
8.3-11.1 updates/s, kept 10.8-13.9; ``steer train``'s 10,000 steps of the recipe's first stage 785.6 s,
kept 772.5 s (run side by side: its step faults less, as its data loading has already raised the
thresholds glibc adjusts by itself).
"""

from __future__ import annotations

import ctypes
import sys

# mallopt(3) parameter numbers, from glibc's malloc.h
_M_TRIM_THRESHOLD = -1
_M_TOP_PAD = -2
_M_MMAP_THRESHOLD = -3

TRIM_THRESHOLD_BYTES = 1 << 30  # free heap top kept before any is trimmed
TOP_PAD_BYTES = 64 << 20  # extra heap requested whenever it grows, so it grows rarely
# Blocks above this get a mapping of their own, unmapped again when freed. glibc raises it as large blocks are
# freed, but stops doing so once any threshold is set by hand: so it is set too, to its largest (64-bit).
MMAP_THRESHOLD_BYTES = 32 << 20

_applied: bool | None = None  # the first call's outcome: later calls return it without asking glibc again


def keep_freed_memory() -> bool:
    """Tell glibc's allocator to keep freed memory mapped (module docstring), process-wide, from now on.

    Called before every loop that allocates the same tensors over and over (``steer train``, the RL
    learners' online training, ROAM's critic fine-tuning and single lives); only the first call does
    anything. Elsewhere than Linux with glibc (macOS, musl) it does nothing.

    Returns:
        True if the three settings were applied, False where the allocator is not glibc's.
    """
    global _applied
    if _applied is None:
        _applied = _apply()
    return _applied


def _apply() -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library this Python runs on
    except (OSError, AttributeError):  # one without mallopt (musl)
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    settings = (
        (_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
        (_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES),
        (_M_TOP_PAD, TOP_PAD_BYTES),
    )
    return all([bool(mallopt(param, value)) for param, value in settings])  # a list: all three are set
