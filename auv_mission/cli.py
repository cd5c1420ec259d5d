"""The ``auv-mission`` command (docs/contracts.md): the parser of every subcommand and the exit codes.

Exit codes: 0 success, 2 bad input (one line on stderr naming the field and the value), 1 any
other failure. ``--json`` prints one JSON document on stdout and nothing else there. Each
subcommand lives in :mod:`auv_mission.commands` (world, planners, mission, study, recordings).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn

from auv_mission.commands import mission, planners, recordings, security, status, study, world
from auv_mission.commands.options import PROG
from auv_mission.common.validation import InputError


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr (docs/contracts.md), exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Plan and fly AUV missions (DEFO).")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for part in (world, planners, mission, study, recordings, status, security):
        part.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run the command; returns the exit code."""
    from auv_mission.services.world.coastline import CoastlineDataError

    args = build_parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except InputError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except CoastlineDataError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the reader of stdout went away (`| head`): nothing left to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except (TimeoutError, RuntimeError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
