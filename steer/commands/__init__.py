"""The ``steer`` subcommands, one module each; shared argument helpers here (no heavy imports)."""

from __future__ import annotations

import argparse


def add_backend_arguments(p: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--checkpoint``, as ``steer run``, ``steer serve`` and ``steer demo`` take them."""
    p.add_argument(
        "--backend",
        default="auto",
        help="auto (default: the learned policy, shipped or --checkpoint; the scripted reference when there "
        "is none), reference (scripted) or policy",
    )
    p.add_argument("--checkpoint", help="policy checkpoint for the policy backend (or STEER_POLICY)")
