"""``steer serve``: the skill API over HTTP (FastAPI + uvicorn; OpenAPI schema at /openapi.json, docs at /docs).

Examples::

    steer serve                                  # http://127.0.0.1:8765, tabletop scene, seed 0
    steer serve --host 0.0.0.0 --token SECRET    # other hosts must send "Authorization: Bearer SECRET"
    curl -s -X POST localhost:8765/grasp -H 'content-type: application/json' \\
         -d '{"object": "pink cup", "approach": "side"}'
    curl -s -X POST localhost:8765/locomotion/walk_forward -H 'content-type: application/json' \\
         -d '{"meters": 1.0, "suite": "friction"}'   # the quadruped, ROAM selection (loads torch once)

Binding an address other than loopback requires a token (--token or STEER_TOKEN). One command runs at a time;
others get HTTP 409 until it finishes.
"""

from __future__ import annotations

import argparse
import os
import sys

from steer.commands import add_backend_arguments, port, port_in_use


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "serve",
        help="serve the skill API over HTTP (127.0.0.1 by default; token required elsewhere)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=port, default=8765, help="port (default 8765)")
    p.add_argument("--token", default=None, help="bearer token clients must send (default: STEER_TOKEN)")
    p.add_argument(
        "--allowed-host",
        action="append",
        metavar="NAME",
        help="a host name clients may address the server by (repeatable; default: without a token only "
        "127.0.0.1, localhost and ::1, against DNS rebinding; with a token any)",
    )
    p.add_argument("--scene", default="tabletop", help="scene preset (default tabletop)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first reset (default 0)")
    add_backend_arguments(p)
    p.add_argument(
        "--record-dir", default="rollouts", help="where recordings are written (default rollouts/)"
    )
    return p


def run(args: argparse.Namespace) -> int:
    from skills_api import Session, SessionConfig, SkillsApiError
    from skills_api.server import check_bind, create_app, serve

    token = args.token or os.environ.get("STEER_TOKEN") or None
    try:
        check_bind(args.host, token)
        config = SessionConfig(
            scene=args.scene, seed=args.seed, backend=args.backend, checkpoint=args.checkpoint
        )
        hosts = tuple(args.allowed_host) if args.allowed_host else None
        app = create_app(
            lambda: Session(config), token=token, record_dir=args.record_dir, allowed_hosts=hosts
        )
    except SkillsApiError as err:
        print(f"steer serve: {err}", file=sys.stderr)
        return 2
    if port_in_use(args.host, args.port):
        print(
            f"steer serve: port {args.port} on {args.host} is in use; pick another with --port",
            file=sys.stderr,
        )
        return 2
    print(f"serving the skill API on http://{args.host}:{args.port} (docs at /docs)", flush=True)
    serve(app, args.host, args.port, token)
    return 0
