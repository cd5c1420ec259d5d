"""``auv-mission replay`` and ``export``: a recorded mission as evidence, test case and picture."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from auv_mission.commands.options import PROG
from auv_mission.common.bus import DEFAULT_ROUTER
from auv_mission.common.validation import InputError


def register(commands: Any) -> None:
    """Add ``replay`` and ``export`` to the top-level ``commands``."""
    replay = commands.add_parser("replay", help="a recorded mission: summary, --check, --publish")
    replay.add_argument("file", type=Path, metavar="FILE.mcap", help="the recording")
    replay.add_argument(
        "--check", action="store_true", help="plan the recorded requests again, fail on a difference"
    )
    replay.add_argument("--publish", action="store_true", help="publish the recording on the bus at its pace")
    replay.add_argument(
        "--speed", type=float, default=1.0, help="--publish this many times faster (default 1)"
    )
    replay.add_argument(
        "--endpoint", default=DEFAULT_ROUTER, help=f"--publish to this router ({DEFAULT_ROUTER})"
    )
    replay.add_argument("--summary", type=Path, help="write the mission's summary.json here")
    replay.add_argument("--figure", type=Path, metavar="OUT.png", help="draw the mission (paper Fig. 12)")
    replay.add_argument("--json", action="store_true", help="print the summary as one JSON document")
    replay.set_defaults(func=cmd_replay)

    export = commands.add_parser("export", help="a recording in another tool's format")
    export_to = export.add_subparsers(dest="export_format", required=True, metavar="FORMAT")
    fox = export_to.add_parser("foxglove", help="Foxglove schemas (map, currents, obstacles, paths, pose)")
    fox.add_argument("input", type=Path, metavar="IN.mcap", help="a recorded mission")
    fox.add_argument("output", type=Path, metavar="OUT.mcap", help="the MCAP file to write")
    fox.set_defaults(func=cmd_export)


def _recording(path: Path) -> Any:
    """The recording at ``path`` (not MCAP: exit 2), with a warning when it was cut short."""
    from auv_mission.recording import read_recording

    recording = read_recording(path)
    if not recording.complete:
        print(f"{PROG}: warning: {recording.warning}", file=sys.stderr)
    return recording


def _replay_check(recording: Any) -> int:
    """``replay --check``: 0 when every reply comes back as recorded, else 1 with the differences."""
    from auv_mission.replay import check

    result = check(recording)
    counts = ", ".join(f"{n} {s} requests" for s, n in result.checked.items())
    if result.ok:
        print(f"replay --check: {counts} planned again: every reply as recorded", file=sys.stderr)
        return 0
    print(f"replay --check: {counts} planned again; differences (first ones):", file=sys.stderr)
    for difference in result.differences:
        print(f"  {difference}", file=sys.stderr)
    return 1


def cmd_replay(args: argparse.Namespace) -> int:
    from auv_mission.replay import mission_summary, publish

    recording = _recording(args.file)
    if args.speed <= 0:
        raise InputError("--speed", args.speed, "must be > 0")
    summary = mission_summary(recording)
    if args.summary:
        args.summary.write_text(json.dumps(summary, indent=1) + "\n")
    if args.figure:
        from auv_mission.replay import figure

        print(f"wrote {figure(recording, args.figure)}", file=sys.stderr)
    code = _replay_check(recording) if args.check else 0
    if args.publish:
        from auv_mission.supervisor import endpoint_reachable

        if args.endpoint.startswith("tcp/") and not endpoint_reachable(args.endpoint):
            print(
                f"{PROG}: error: nothing listens on {args.endpoint} (start a router: auv-mission up)",
                file=sys.stderr,
            )
            return 1
        count = publish(recording, args.endpoint, args.speed)
        print(f"published {count} messages on {args.endpoint}", file=sys.stderr)
    if args.json:
        print(json.dumps(summary))
    elif not args.check and not args.publish:
        keys = (
            "mission",
            "outcome",
            "success",
            "tasks_done",
            "weight",
            "remaining_s",
            "reroutes",
            "complete",
        )
        for key in keys:
            if key in summary:
                print(f"{key}: {summary[key]}")
    return code


def cmd_export(args: argparse.Namespace) -> int:
    from auv_mission.foxglove_export import export

    recording = _recording(args.input)
    if args.output.resolve() == args.input.resolve():
        raise InputError("OUT.mcap", str(args.output), "must not be the input file")
    counts = export(recording, args.output)
    print(f"wrote {args.output}: " + ", ".join(f"{t} {n}" for t, n in counts.items() if n))
    return 0
