"""``auv-mission security init DIR``: credentials, access rules and session configs per role
(:mod:`auv_mission.security`, docs/security.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(commands: Any) -> None:
    """Add ``security`` (``security init``) to the top-level ``commands``."""
    security = commands.add_parser("security", help="who may talk on the bus: credentials and access rules")
    actions = security.add_subparsers(dest="action", required=True, metavar="ACTION")
    init = actions.add_parser(
        "init", help="write the router's config, its access rules and one session config per role into DIR"
    )
    init.add_argument(
        "dir", type=Path, metavar="DIR", help="the folder to write (made if missing; must be empty)"
    )
    init.add_argument(
        "--vehicles",
        action="append",
        metavar="NAMES",
        help="the vehicles, one role each (comma-separated or repeated; default auv1)",
    )
    init.add_argument("--listen", default="", help="where the router listens (default tcp/127.0.0.1:7447)")
    init.add_argument("--connect", default="", help="where the roles connect (default: where it listens)")
    init.add_argument(
        "--tls",
        action="store_true",
        help="TLS with mutual authentication: an authority, the router's certificate, one per role",
    )
    init.add_argument(
        "--host",
        action="append",
        metavar="NAME",
        help="with --tls: a name or address the router's certificate is valid for (repeatable)",
    )
    init.add_argument(
        "--mount",
        default="",
        metavar="PATH",
        help="where the services will read DIR (a container's mount point), as the files name it",
    )
    init.add_argument(
        "--with-replay",
        action="store_true",
        help="also the replay role, which may publish anything (for a bus of viewers only)",
    )
    init.add_argument("--force", action="store_true", help="write new credentials over a folder's")
    init.set_defaults(func=cmd_init)


def cmd_init(args: argparse.Namespace) -> int:
    from auv_mission import security

    vehicles = [v.strip() for value in (args.vehicles or ["auv1"]) for v in value.split(",") if v.strip()]
    written = security.init(
        args.dir,
        vehicles,
        args.listen,
        args.connect,
        args.tls,
        args.host,
        args.mount,
        args.with_replay,
        args.force,
    )
    print(
        f"wrote {written.folder}: router.json5, passwords.txt{', tls/' if written.tls else ''} and the roles"
    )
    print("  " + ", ".join(written.roles))
    print(f"start with: auv-mission up --security {written.folder}")
    return 0
