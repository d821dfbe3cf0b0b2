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


def port(text: str) -> int:
    """An argparse type: a TCP port, 1-65535 (argparse turns the error into a usage line, exit 2)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number; give 1-65535") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port {value} is out of range; give 1-65535")
    return value


def port_in_use(host: str, number: int) -> bool:
    """Whether ``host:number`` is already bound by another process (checked by binding it for a moment)."""
    import socket

    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, number))
        except OSError:
            return True
    return False
