"""Options several commands share: the scenario, ``--replace``, and reading a JSON file."""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
from collections.abc import Iterator
from pathlib import Path

from auv_mission.common.validation import InputError

PROG = "auv-mission"


@contextlib.contextmanager
def sigterm_unwinds() -> Iterator[None]:
    """SIGTERM (what ``timeout``, systemd and ``docker stop`` send) raises ``SystemExit(143)``, so
    the ``finally`` blocks under way stop every process the command started; later SIGTERMs are
    ignored while they do (main thread only)."""

    def terminated(signum: int, frame: object) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def scenario_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", type=Path, help="scenario TOML file (default: the paper's setting)")
    parser.add_argument("--seed", type=int, help="override the scenario's seed")


def replace_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--replace",
        action="append",
        metavar="NAME=COMMAND",
        help="run COMMAND in the place of service NAME ({endpoint} in it: the router's endpoint); "
        "repeatable, e.g. path_planner='python examples/straight_planner/straight_planner.py "
        "--connect {endpoint}'",
    )


def replicas_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--replicas",
        action="append",
        metavar="NAME=N",
        help="run N processes of service NAME, sharing its queries (repeatable or comma-separated, "
        "e.g. path_planner=2,route_planner=2; not world or vehicle, which hold state)",
    )


def replacements(values: list[str] | None) -> dict[str, list[str]]:
    """``--replace NAME=COMMAND`` options as ``{name: argv}`` (the supervisor runs argv in NAME's place)."""
    import shlex

    out: dict[str, list[str]] = {}
    for value in values or []:
        name, sep, command = value.partition("=")
        try:
            argv = shlex.split(command)
        except ValueError as exc:
            raise InputError("--replace", value, f"cannot be split into words ({exc})") from None
        if not sep or not name or not argv:
            raise InputError("--replace", value, "must be NAME=COMMAND, e.g. path_planner='python p.py'")
        out[name] = argv
    return out


def read_json(path: Path, label: str) -> object:
    """A JSON file, or an :class:`InputError` that names it."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise InputError(label, str(path), "no such file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(label, str(path), f"cannot be read ({exc})") from exc
    except json.JSONDecodeError as exc:
        raise InputError(label, str(path), f"is not valid JSON ({exc})") from exc


def endpoint_option(parser: argparse.ArgumentParser, help_text: str) -> None:
    """``--endpoint`` and ``--security DIR`` (the router's endpoint: by default that of the
    security folder's operator config, else the loopback router)."""
    from auv_mission.common.bus import DEFAULT_ROUTER, security_option

    parser.add_argument(
        "--endpoint", help=f"{help_text} (default {DEFAULT_ROUTER}, or where --security's configs connect)"
    )
    security_option(parser)


def endpoints(args: argparse.Namespace, role: str = "operator") -> tuple[str, tuple[str, ...], str]:
    """The endpoint a command connects to, where its own router would listen (``()``: there),
    and the security folder (``""``: none). Under ``--security`` without ``--endpoint``: the
    endpoint ``role``'s config connects to, and the router's own listen endpoints."""
    from auv_mission.common.bus import DEFAULT_ROUTER, endpoints_in, security_from_args

    security = security_from_args(args)
    if args.endpoint:
        return args.endpoint, (), security
    if security:
        connect = endpoints_in(security, role)
        if not connect:
            raise InputError(
                "--endpoint", None, f"{security}/{role}.json5 names no endpoint: give --endpoint"
            )
        return connect[0], tuple(endpoints_in(security, "router")), security
    return DEFAULT_ROUTER, (), security
