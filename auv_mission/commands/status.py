"""``auv-mission status``: the live service instances on a bus, as a table or JSON."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import msgspec

from auv_mission.commands.options import endpoint_option, endpoints

COLUMNS = (
    ("service", "service"),
    ("instance", "instance"),
    ("version", "version"),
    ("uptime_s", "up (s)"),
    ("requests", "requests"),
    ("errors", "errors"),
    ("in_flight", "in flight"),
    ("cpu_s_mean", "CPU/request (s)"),
)


def register(commands: Any) -> None:
    status = commands.add_parser(
        "status", help="list the live service instances on a bus (a table, or --json)"
    )
    endpoint_option(status, "the router")
    status.add_argument(
        "--role", default="operator", help="under --security: whose credentials (default operator)"
    )
    status.add_argument("--json", action="store_true", help="one JSON list of the instances' status messages")
    status.add_argument(
        "--timeout", type=float, default=2.0, help="how long to wait for answers (s, default 2)"
    )
    status.set_defaults(func=cmd_status)


def table(rows: list[dict[str, Any]]) -> str:
    """The instances as an aligned text table (numbers rounded)."""

    def cell(row: dict[str, Any], field: str) -> str:
        value = row[field]
        if field == "uptime_s":
            return f"{value:.0f}"
        if field == "cpu_s_mean":
            return f"{value:.3f}"
        return str(value)

    cells = [[title for _, title in COLUMNS]] + [[cell(r, f) for f, _ in COLUMNS] for r in rows]
    widths = [max(len(line[i]) for line in cells) for i in range(len(COLUMNS))]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip() for line in cells
    )


def cmd_status(args: argparse.Namespace) -> int:
    from auv_mission.common.bus import Bus, BusOptions
    from auv_mission.common.validation import InputError

    if args.timeout <= 0:
        raise InputError("--timeout", args.timeout, "must be > 0")
    endpoint, _, security = endpoints(args, args.role)
    options = BusOptions(connect=(endpoint,), security=security, role=args.role, patience_s=10.0)
    with Bus(options) as bus:
        rows = [msgspec.to_builtins(s) for s in bus.statuses(args.timeout)]
    if args.json:
        print(json.dumps(rows, indent=1))
    elif rows:
        print(table(rows))
    else:
        print(f"no service instance answered at {endpoint}", file=sys.stderr)
    return 0 if rows else 1
