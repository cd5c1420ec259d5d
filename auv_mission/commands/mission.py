"""``auv-mission run``, ``up``, ``down`` and ``serve``: missions through the services, the
supervisor, and one service's process."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from auv_mission.commands.options import (
    PROG,
    endpoint_option,
    endpoints,
    replace_option,
    replacements,
    replicas_option,
    scenario_options,
    sigterm_unwinds,
)
from auv_mission.common.bus import SERVICES, BusOptions, add_bus_arguments
from auv_mission.common.validation import InputError


def register(commands: Any) -> None:
    """Add ``run``, ``up``, ``down`` and ``serve`` to the top-level ``commands``."""
    run = commands.add_parser("run", help="fly one mission through the services (bus, recording, figure)")
    scenario_options(run)
    run.add_argument("--out", type=Path, default=Path("out"), help="output folder (default out/)")
    endpoint_option(run, "the router (one of this run's own unless a supervisor serves there)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument(
        "--vehicles",
        type=int,
        metavar="N",
        help="fly a fleet of N vehicles ([fleet] count): the fleet service and one vehicle process each",
    )
    replace_option(run)
    replicas_option(run)
    foxglove_option(run)
    run.set_defaults(func=cmd_run)

    up = commands.add_parser("up", help="start the supervisor: router and the four services")
    endpoint_option(up, "where the router listens")
    up.add_argument(
        "--log-dir",
        type=Path,
        help="each service's output goes to LOG_DIR/<name>.log (default: under $XDG_STATE_HOME/auv-mission)",
    )
    replace_option(up)
    replicas_option(up)
    foxglove_option(up)
    up.add_argument(
        "--fleet",
        action="store_true",
        help="serve fleets too: the fleet service (run --vehicles N through it)",
    )
    up.add_argument(
        "--detach", action="store_true", help="run in the background (stop with auv-mission down)"
    )
    up.set_defaults(func=cmd_up)

    down = commands.add_parser("down", help="stop the supervisor started with up")
    endpoint_option(down, "its router endpoint")
    down.set_defaults(func=cmd_down)

    serve = commands.add_parser("serve", help="run one service (what the supervisor and compose start)")
    serve.add_argument("name", choices=(*SERVICES, "fleet", "recorder", "foxglove", "router"))
    add_bus_arguments(serve)
    serve.add_argument("--out", type=Path, help="recorder: the MCAP file to write")
    serve.add_argument("--scenario", type=Path, help="recorder: the scenario file to attach")
    serve.add_argument("--seed", type=int, help="recorder: the seed to note")
    serve.add_argument("--mission", default="", help="recorder: the mission id to note")
    serve.add_argument(
        "--piece-mb",
        type=float,
        default=256.0,
        help="recorder: go on in a new piece (FILE.1.mcap, ...) once a file holds this many MB (256)",
    )
    serve.add_argument("--port", type=int, default=8765, help="foxglove: the WebSocket port (default 8765)")
    serve.add_argument("--host", default="127.0.0.1", help="foxglove: the address to listen on (127.0.0.1)")
    serve.add_argument(
        "--only-vehicle",
        action="store_true",
        help=(
            "recorder: record only the keys of --vehicle (auv/<vehicle>/**), not every vehicle's; "
            "vehicle: serve --vehicle alone (one process per vehicle of a fleet)"
        ),
    )
    serve.set_defaults(func=cmd_serve)


def cmd_run(args: argparse.Namespace) -> int:
    from auv_mission.run import run_mission
    from auv_mission.supervisor import parse_replicas

    if args.seed is not None and args.seed < 0:
        raise InputError("--seed", args.seed, "must be >= 0")
    endpoint, listen, security = endpoints(args)
    with sigterm_unwinds():
        summary = run_mission(
            args.scenario,
            args.seed,
            args.out,
            endpoint,
            show_progress=not args.quiet,
            commands=replacements(args.replace),
            replicas=parse_replicas(args.replicas),
            vehicles=args.vehicles,
            foxglove_port=check_port(args.foxglove),
            security=security,
            listen=listen,
        )
    if "fleet" in summary:
        _print_fleet(summary)
    else:
        _print_mission(summary)
    print(f"wrote {args.out / 'mission.mcap'}, {args.out / 'summary.json'}, {args.out / 'mission.png'}")
    if summary.get("outcome") == "error":
        print(f"{PROG}: error: {summary.get('error')}", file=sys.stderr)
    if not summary.get("recording_complete", True):
        print(f"{PROG}: error: {summary.get('recording_warning')}", file=sys.stderr)
    elif summary.get("recording_warning"):
        print(f"{PROG}: warning: {summary['recording_warning']}", file=sys.stderr)
    return 0 if summary.get("success") and summary.get("recording_complete", True) else 1


def _print_fleet(summary: dict[str, Any]) -> None:
    """A fleet mission's result: the fleet's line, then one line per vehicle."""
    apart = summary.get("separation", {})
    least = apart.get("min_m")
    print(
        f"mission {summary.get('mission')}: {summary.get('outcome')}"
        f" ({'success' if summary.get('success') else 'failure'}), {len(summary['fleet'])} vehicles, "
        f"{summary.get('tasks_done', 0)} tasks ({len(summary.get('tasks_twice', []))} twice), "
        f"weight {summary.get('weight') or 0.0:.2f}, {apart.get('losses', 0)} separation losses"
        + (f" (least {least:.0f} m)" if least is not None else "")
        + f", wall {summary.get('wall_s_total', 0.0):.1f} s"
    )
    for row in summary["fleet"]:
        left = row.get("remaining_s")
        shown = f"{left:.0f} s left" if left is not None else "no summary"
        print(f"  {row['vehicle']}: {row.get('outcome')}, {len(row['tasks'])} tasks, {shown}")


def _print_mission(summary: dict[str, Any]) -> None:
    """One vehicle's mission result, one line."""
    calls = summary.get("planner_calls", [])
    print(
        f"mission {summary.get('mission')}: {summary.get('outcome')}"
        f" ({'success' if summary.get('success') else 'failure'}), "
        f"{summary.get('tasks_done', 0)} tasks, weight {summary.get('weight', 0.0):.2f}, "
        f"{summary.get('remaining_s', 0.0):.0f} s of {summary.get('time_budget_s', 0.0):.0f} s left, "
        f"{summary.get('reroutes', 0)} re-routes, {len(calls)} planner calls "
        f"({summary.get('route_cpu_s', 0.0) + summary.get('path_cpu_s', 0.0):.1f} s CPU), "
        f"wall {summary.get('wall_s_total', 0.0):.1f} s"
    )


def check_port(port: int | None) -> int | None:
    """A TCP port (``None``: none asked for); out of range: an error naming ``--foxglove``."""
    if port is not None and not 1 <= port <= 65535:
        raise InputError("--foxglove", port, "must be a TCP port, 1-65535")
    return port


def foxglove_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--foxglove",
        type=int,
        nargs="?",
        const=8765,
        metavar="PORT",
        help="serve the live mission to Foxglove over its WebSocket protocol (default port 8765)",
    )


def cmd_up(args: argparse.Namespace) -> int:
    import shlex
    import subprocess
    import time

    from auv_mission.supervisor import (
        Supervisor,
        default_log_dir,
        endpoint_reachable,
        parse_replicas,
        pid_file,
        read_pid_file,
        until_signalled,
    )

    commands = replacements(args.replace)
    replicas = parse_replicas(args.replicas)
    unknown = sorted(set(commands) - set(SERVICES))
    if unknown:  # said here, not only by a detached child whose output nobody reads
        raise InputError("--replace", unknown[0], f"is not a service ({', '.join(SERVICES)})")
    endpoint, listen, security = endpoints(args)
    if read_pid_file(endpoint) is not None or endpoint_reachable(endpoint):
        raise InputError("--endpoint", endpoint, "is in use (a supervisor runs there? auv-mission down)")
    log_dir = args.log_dir or default_log_dir(endpoint)
    if args.detach:
        command = [sys.executable, "-m", "auv_mission", "up", "--log-dir", str(log_dir)]
        command += ["--endpoint", args.endpoint] if args.endpoint else []
        command += ["--security", security] if security else []
        for name, argv in commands.items():
            command += ["--replace", f"{name}={shlex.join(argv)}"]
        for name, count in replicas.items():
            command += ["--replicas", f"{name}={count}"]
        if args.foxglove is not None:
            command += ["--foxglove", str(args.foxglove)]
        command += ["--fleet"] if args.fleet else []
        subprocess.Popen(
            command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        deadline = time.monotonic() + 60.0
        while not (read_pid_file(endpoint) or {}).get("ready"):
            if time.monotonic() > deadline:
                print(f"{PROG}: error: the supervisor did not come up within 60 s", file=sys.stderr)
                return 1
            time.sleep(0.1)
        print(f"supervisor up on {endpoint} ({pid_file(endpoint)}); logs in {log_dir}")
        return 0
    stop = until_signalled()

    def restarting(name: str, code: int, delay_s: float) -> None:
        print(f"{PROG}: {name} exited ({code}), restarting in {delay_s:g} s", file=sys.stderr)

    supervisor = Supervisor(
        endpoint,
        services=(*SERVICES, "fleet") if args.fleet else SERVICES,
        log_dir=log_dir,
        commands=commands,
        replicas=replicas,
        foxglove_port=check_port(args.foxglove),
        security=security,
        listen=listen,
        on_restart=restarting,
        kind="up",
    )
    try:
        supervisor.start()
        supervisor.wait_ready()
        alive = ", ".join(supervisor.alive())
        print(f"supervisor up on {endpoint}: {alive}; logs in {log_dir}", file=sys.stderr)
        stop.wait()
    finally:
        supervisor.stop()
    return 0


def cmd_down(args: argparse.Namespace) -> int:
    """Stop the supervisor of the endpoint (``up``'s, or a ``run``'s); after a crash, stop what
    its state file says it left running."""
    import signal
    import time

    from auv_mission.supervisor import left_behind, pid_file, read_pid_file, read_state

    endpoint = endpoints(args)[0]
    state, live = read_state(endpoint)
    if state is not None and not live:
        left = left_behind(endpoint, state)
        for pid in left:
            os.kill(pid, signal.SIGTERM)
        pid_file(endpoint).unlink(missing_ok=True)
        print(
            f"the supervisor on {endpoint} had died: stopped {len(left)} processes it left",
            file=sys.stderr,
        )
        return 0
    if state is None:
        print(f"no supervisor runs on {endpoint}", file=sys.stderr)
        return 0
    os.kill(int(state["pid"]), signal.SIGTERM)
    deadline = time.monotonic() + 20.0
    while read_pid_file(endpoint) is not None and time.monotonic() < deadline:
        time.sleep(0.1)
    if read_pid_file(endpoint) is not None:
        print(f"{PROG}: error: the supervisor (pid {state['pid']}) did not stop", file=sys.stderr)
        return 1
    print(f"supervisor on {endpoint} stopped", file=sys.stderr)
    return 0


def _serve_options(args: argparse.Namespace) -> BusOptions:
    """The session of ``serve NAME``: a router listens (by default where clients connect) and
    links to ``--connect``; the others connect; bad combinations are errors naming the option."""
    from auv_mission.common.bus import DEFAULT_ROUTER, options_from_args, security_from_args
    from auv_mission.common.security import role_of

    if args.name == "router":
        from auv_mission.router import options as router_options

        listen, links = tuple(args.listen or (DEFAULT_ROUTER,)), tuple(args.connect or ())
        return router_options(listen, links, security_from_args(args))
    options = options_from_args(args, role_of(args.name, args.vehicle))
    if options.security and args.name == "vehicle" and not args.only_vehicle:
        raise InputError(
            "--only-vehicle", None, "under --security a vehicle process flies its own vehicle alone"
        )
    if args.name == "recorder" and args.out is None:
        raise InputError("--out", None, "the recorder needs the MCAP file to write")
    if args.name == "recorder" and not args.piece_mb > 0:
        raise InputError("--piece-mb", args.piece_mb, "must be > 0")
    return options


def cmd_serve(args: argparse.Namespace) -> int:
    """One service (or the recorder, the router) until SIGINT/SIGTERM (or its supervisor is
    gone): its ``main(options, stop)``."""
    from auv_mission.supervisor import SUPERVISOR_ENV, keep_logging, until_signalled

    if os.environ.get(SUPERVISOR_ENV):  # its output goes to a log file: a full disk must not end it
        keep_logging()
    options = _serve_options(args)
    stop = until_signalled()
    if stop.is_set():  # started after its supervisor died: nothing to serve, no router to reach
        return 0
    try:
        if args.name == "router":
            from auv_mission import router

            return router.main(options, stop)
        if args.name == "foxglove":
            from auv_mission import live_view

            return live_view.main(options, stop, args.host, check_port(args.port) or args.port)
        if args.name == "recorder":
            from auv_mission import recorder

            return recorder.main(
                options,
                stop,
                args.out,
                args.scenario,
                args.seed,
                args.mission,
                args.only_vehicle,
                int(args.piece_mb * 2**20),
            )
        if args.name == "world":
            from auv_mission.services.world.service import main
        elif args.name == "route_planner":
            from auv_mission.services.route_planner.service import main
        elif args.name == "path_planner":
            from auv_mission.services.path_planner.service import main
        elif args.name == "fleet":
            from auv_mission.services.fleet.service import main
        else:
            from auv_mission.services.vehicle import service

            return service.main(options, stop, args.only_vehicle)
        return main(options, stop)
    finally:
        stop.set()  # also ends the watch of the supervisor
