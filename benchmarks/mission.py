"""Mission system benchmark: the default mission through the bus against the same mission in-process.

    .venv/bin/python benchmarks/mission.py [--seed 1] [--queries 200]

Prints (wall time, this machine):
- the whole ``auv-mission run`` of the default 7200 s mission (supervisor start, services ready,
  the mission, the files), and the mission alone as the vehicle measured it;
- the same mission with the planners called in this process (no bus, no processes, no
  recording): the reference the bus is measured against, as a ratio;
- the planners' CPU time (route + path) and the share of the mission's wall time it is;
- query round-trip latency through the router: a small query (the current estimate) and a
  sonar ping, median and 90th percentile.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from auv_mission.common.bus import Bus, BusOptions, key
from auv_mission.common.messages import Message
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.inprocess import fly_in_process
from auv_mission.run import run_mission
from auv_mission.supervisor import Supervisor, free_endpoint


def latency(endpoint: str, queries: int) -> dict[str, list[float]]:
    """Round trips (ms) of small queries through a running supervisor's router."""
    out: dict[str, list[float]] = {"currents": [], "sonar": []}
    with Bus(BusOptions(connect=(endpoint,), vehicle="bench")) as bus:
        text = Path("scenarios/small.toml").read_text()
        bus.query(key("bench", "world", "load"), Message("world.load", {"scenario_toml": text}), timeout_s=60)
        for i in range(queries):
            t = time.perf_counter()
            bus.query(key("bench", "world", "currents"), Message("empty", {}))
            out["currents"].append((time.perf_counter() - t) * 1e3)
            t = time.perf_counter()
            bus.query(
                key("bench", "world", "sonar"),
                Message("sonar.ping", {"position_m": [500.0, 500.0, 10.0]}, float(i)),
            )
            out["sonar"].append((time.perf_counter() - t) * 1e3)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--queries", type=int, default=200)
    args = parser.parse_args()

    started = time.perf_counter()
    reference = fly_in_process(load_scenario(None, args.seed))
    in_process_s = time.perf_counter() - started

    with tempfile.TemporaryDirectory() as tmp:
        summary = run_mission(None, args.seed, Path(tmp), free_endpoint(), show_progress=False)
        mcap_mb = (Path(tmp) / "mission.mcap").stat().st_size / 2**20

    endpoint = free_endpoint()
    supervisor = Supervisor(endpoint)
    supervisor.start()
    try:
        supervisor.wait_ready()
        rtt = latency(endpoint, args.queries)
    finally:
        supervisor.stop()

    mission_s = float(summary["wall_s"])
    cpu_s = float(summary["route_cpu_s"] + summary["path_cpu_s"])
    same = reference["edges"] and [(e["u"], e["v"]) for e in reference["edges"]] == [
        (e["u"], e["v"]) for e in summary["edges"]
    ]
    print(
        f"default mission, seed {args.seed}: {summary['outcome']}, {summary['tasks_done']} tasks, "
        f"{summary['remaining_s']:.0f} s of {summary['time_budget_s']:.0f} s left, "
        f"{summary['reroutes']} re-routes"
    )
    print(
        f"  auv-mission run, all of it: {summary['wall_s_total']:.2f} s wall "
        f"(services ready after {summary['wall_s_startup']:.2f} s; goal <= 20 s); recording {mcap_mb:.2f} MB"
    )
    print(
        f"  the mission alone (vehicle's clock): {mission_s:.2f} s wall, "
        f"{len(summary['planner_calls'])} planner calls"
    )
    print(
        f"  in-process reference (no bus): {in_process_s:.2f} s wall -> bus mission / in-process = "
        f"{mission_s / in_process_s:.2f}x; same edges flown: {bool(same)}"
    )
    print(
        f"  planner CPU {cpu_s:.2f} s = {cpu_s / mission_s:.0%} of the mission's wall time; "
        f"the rest is the bus, (de)serialisation, the flight simulation and waiting"
    )
    for name, values in rtt.items():
        v = np.array(values)
        print(
            f"  query round trip ({name}, {len(v)}): median {statistics.median(values):.2f} ms, "
            f"p90 {np.percentile(v, 90):.2f} ms"
        )


if __name__ == "__main__":
    main()
