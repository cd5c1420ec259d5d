"""``auv-mission replay`` and ``export``: a recorded mission as evidence, test case and picture."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from auv_mission.commands.options import PROG, endpoint_option, endpoints, read_json
from auv_mission.common.security import REPLAY as REPLAY_ROLE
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
    endpoint_option(replay, "--publish to this router")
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
    for name, what, suffix in (
        ("geojson", "GeoJSON (RFC 7946): routes, flown tracks with times, tasks, obstacles", "geojson"),
        ("kml", "KML for Google Earth: the same as geojson", "kml"),
        ("waypoints", "CSV of the flown route: latitude, longitude, depth_m, eta_s", "csv"),
    ):
        geo = export_to.add_parser(name, help=what)
        geo.add_argument(
            "input",
            type=Path,
            metavar="IN",
            help="a recorded mission (.mcap), or a route problem, path problem or path answer (.json)",
        )
        geo.add_argument("output", type=Path, metavar=f"OUT.{suffix}", help="the file to write")
        geo.add_argument("--scenario", type=Path, help="a .json input: the scenario whose map box places it")
        geo.add_argument("--route", type=Path, metavar="ROUTE.json", help="a route problem input: its answer")
        geo.add_argument("--vehicle", help="waypoints: the fleet vehicle whose route (default: the first)")
        geo.set_defaults(func=cmd_export_geo)


def _recording(path: Path) -> Any:
    """The recording at ``path`` (not MCAP: exit 2), with a warning when it was cut short."""
    from auv_mission.recording import read_recording

    recording = read_recording(path)
    if not recording.complete:
        print(f"{PROG}: warning: {recording.warning}", file=sys.stderr)
    return recording


def _replay_check(path: Path, recording: Any) -> int:
    """``replay --check``: 0 when every reply comes back as recorded, else 1 with the differences
    (planned again with the recording's numeric kernels; a note when this machine has others)."""
    from auv_mission.replay import check_as_recorded

    result = check_as_recorded(path, recording)
    if result.note:
        print(f"replay --check: note: {result.note}", file=sys.stderr)
    counts = ", ".join(f"{n} {s} requests" for s, n in result.checked.items())
    if result.child:
        counts += " (in a child process with the recording's numeric kernel environment)"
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
    code = _replay_check(args.file, recording) if args.check else 0
    if args.publish:
        from auv_mission.supervisor import endpoint_reachable

        endpoint, _, security = endpoints(args, REPLAY_ROLE)
        if endpoint.startswith(("tcp/", "tls/")) and not endpoint_reachable(endpoint):
            print(
                f"{PROG}: error: nothing listens on {endpoint} (start a router: auv-mission up)",
                file=sys.stderr,
            )
            return 1
        count = publish(recording, endpoint, args.speed, security=security)
        print(f"published {count} messages on {endpoint}", file=sys.stderr)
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


def _geo_layers(args: argparse.Namespace) -> Any:
    """What ``export geojson|kml|waypoints`` writes, from a recording or a JSON document."""
    from auv_mission import geo_export
    from auv_mission.common.geo import LocalFrame
    from auv_mission.common.path_problem import path_problem_from_dict
    from auv_mission.common.route_problem import route_problem_from_dict
    from auv_mission.common.scenario_reader import load_scenario

    if args.input.suffix.lower() != ".json":
        return geo_export.from_recording(_recording(args.input))
    document = read_json(args.input, "IN")
    m = load_scenario(args.scenario).map
    frame = LocalFrame(m.center_lat_deg, m.center_lon_deg, m.width_m, m.height_m)
    if not isinstance(document, dict):
        raise InputError(
            "IN", str(args.input), "must be a route problem, path problem or path answer (an object)"
        )
    if "nodes" in document and "edges" in document:
        routes = None
        if args.route is not None:
            answer = read_json(args.route, "--route")
            if not isinstance(answer, dict):
                raise InputError("--route", str(args.route), "must be a route answer (route --json)")
            team = answer.get("routes")
            answers = team if isinstance(team, list) else [answer]
            routes = [list(r.get("nodes", [])) if isinstance(r, dict) else [] for r in answers]
        return geo_export.from_route_problem(route_problem_from_dict(document), frame, routes)
    if "points" in document:
        keep = {k: document[k] for k in ("time_s", "length_m", "feasible", "planner") if k in document}
        return geo_export.from_path(document["points"], frame, keep)
    if "start" in document and "goal" in document:
        p = path_problem_from_dict(document)
        return geo_export.from_path([p.start_m, p.goal_m], frame, {"problem": "start to goal"})
    raise InputError(
        "IN",
        sorted(document)[:8],
        "is not a route problem (nodes, edges), path problem or path answer (points)",
    )


def cmd_export_geo(args: argparse.Namespace) -> int:
    from auv_mission import geo_export

    if args.output.resolve() == args.input.resolve():
        raise InputError("OUT", str(args.output), "must not be the input file")
    layers = _geo_layers(args)
    if args.export_format == "geojson":
        document = geo_export.geojson(layers)
        text = json.dumps(document, separators=(",", ":")) + "\n"
        what = f"{len(document['features'])} features"
    elif args.export_format == "kml":
        text = geo_export.kml(layers)
        what = f"{text.count('<Placemark')} placemarks"
    else:
        text = geo_export.waypoints_csv(layers, args.vehicle)
        what = f"{text.count(chr(10)) - 1} waypoints"
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text, encoding="utf-8")
    print(f"wrote {args.output}: {what}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from auv_mission.foxglove_export import export

    recording = _recording(args.input)
    if args.output.resolve() == args.input.resolve():
        raise InputError("OUT.mcap", str(args.output), "must not be the input file")
    counts = export(recording, args.output)
    print(f"wrote {args.output}: " + ", ".join(f"{t} {n}" for t, n in counts.items() if n))
    return 0
