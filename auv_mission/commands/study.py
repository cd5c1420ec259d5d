"""``auv-mission montecarlo``: the paper's section 5 study through the services."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

from auv_mission.commands.options import PROG, replace_option, replacements
from auv_mission.common.bus import security_from_args, security_option
from auv_mission.common.validation import InputError


def register(commands: Any) -> None:
    """Add ``montecarlo`` to the top-level ``commands``."""
    mc = commands.add_parser(
        "montecarlo", help="the paper's section 5 study: N missions through the services"
    )
    mc.add_argument("--runs", type=int, default=50, help="missions (default 50)")
    mc.add_argument("--seed", type=int, default=1, help="seed of the first mission (default 1)")
    mc.add_argument("--jobs", type=int, default=2, help="missions flown at a time (default 2)")
    mc.add_argument("--scenario", type=Path, help="scenario of every mission (default: the paper's)")
    mc.add_argument("--out", type=Path, default=Path("out/montecarlo"), help="output folder")
    mc.add_argument(
        "--endpoint",
        help="fly every mission through the services already serving at this router (up, compose, "
        "other machines), each under its own vehicle name; default: a supervisor of its own per job",
    )
    mc.add_argument(
        "--vehicles",
        type=int,
        metavar="N",
        help="fly each mission with a fleet of N vehicles (issue 15): its own table and report",
    )
    replace_option(mc)
    security_option(mc)
    mc.set_defaults(func=cmd_montecarlo)


def cmd_montecarlo(args: argparse.Namespace) -> int:
    import shlex
    import time

    from tqdm import tqdm

    from auv_mission.montecarlo import done_seeds, read_rows, run_study
    from auv_mission.study_report import summary_line, write_all
    from auv_mission.supervisor import until_signalled

    for name, value, low in (("--runs", args.runs, 1), ("--jobs", args.jobs, 1), ("--seed", args.seed, 0)):
        if value < low:
            raise InputError(name, value, f"must be >= {low}")
    if args.vehicles is not None and args.vehicles > 1:
        return _fleet_study(args)
    already = done_seeds(args.out / "runs.csv") & set(range(args.seed, args.seed + args.runs))
    stop = until_signalled()  # SIGINT/SIGTERM: each job ends after its mission, every process stopped
    started = time.perf_counter()
    with tqdm(total=args.runs, initial=len(already), desc="missions", unit="mission", file=sys.stderr) as bar:

        def progress(row: dict[str, Any]) -> None:
            bar.update(1)
            bar.set_postfix_str(f"seed {row['seed']}: {row['outcome']}, {row['remaining_s']:.0f} s left")

        commands = replacements(args.replace)
        rows = run_study(
            args.runs,
            args.seed,
            args.jobs,
            args.out,
            args.scenario,
            progress,
            commands,
            stop,
            args.endpoint,
            security_from_args(args),
        )
    if stop.is_set():
        print(f"{PROG}: stopped after {len(rows)} missions; the same command flies the rest", file=sys.stderr)
        return 128 + signal.SIGTERM
    wall = time.perf_counter() - started if not already else None
    edges = [e for e in read_rows(args.out / "edges.csv") if int(e["seed"]) in {int(r["seed"]) for r in rows}]
    from auv_mission.common.scenario_reader import load_scenario

    words = ["auv-mission", "montecarlo", "--runs", str(args.runs), "--seed", str(args.seed)]
    words += ["--jobs", str(args.jobs)] + (["--scenario", str(args.scenario)] if args.scenario else [])
    words += ["--endpoint", args.endpoint] if args.endpoint else []
    command = shlex.join([*words, "--out", str(args.out)])
    for path in write_all(rows, edges, args.out, wall, command, load_scenario(args.scenario).name):
        print(f"wrote {path}")
    print(summary_line(rows) + (f"; study wall time {wall:.0f} s" if wall else " (resumed)"))
    return 0


def _fleet_study(args: argparse.Namespace) -> int:
    """``montecarlo --vehicles N``: :mod:`auv_mission.fleet_study`."""
    import shlex
    import time

    from tqdm import tqdm

    from auv_mission.fleet_study import fleet_report, run_fleet_study
    from auv_mission.supervisor import until_signalled

    if security_from_args(args):
        problem = "a fleet study flies on loopback supervisors of its own, without credentials"
        raise InputError("--security", security_from_args(args), problem)
    if args.endpoint or args.replace:
        name, value = ("--endpoint", args.endpoint) if args.endpoint else ("--replace", args.replace[0])
        raise InputError(name, value, "a fleet study runs supervisors of its own, with the standard services")
    stop = until_signalled()
    started = time.perf_counter()
    with tqdm(total=args.runs, desc="fleet missions", unit="mission", file=sys.stderr) as bar:

        def progress(row: dict[str, Any]) -> None:
            bar.update(1)
            bar.set_postfix_str(f"seed {row['seed']}: {row['on_time']}/{row['vehicles']} on time")

        rows = run_fleet_study(
            args.runs, args.seed, args.jobs, args.out, args.vehicles, args.scenario, progress, stop
        )
    if stop.is_set():
        print(f"{PROG}: stopped after {len(rows)} missions; the same command flies the rest", file=sys.stderr)
        return 128 + signal.SIGTERM
    words = ["auv-mission", "montecarlo", "--vehicles", str(args.vehicles), "--runs", str(args.runs)]
    words += ["--seed", str(args.seed), "--jobs", str(args.jobs)]
    words += (["--scenario", str(args.scenario)] if args.scenario else []) + ["--out", str(args.out)]
    path = fleet_report(rows, args.out, shlex.join(words), time.perf_counter() - started)
    print(f"wrote {path}")
    return 0
