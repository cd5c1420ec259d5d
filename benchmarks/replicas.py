"""Planner replicas on the bus: throughput with 1 and 2 path planners, computations per request,
and recovery when a replica is killed (docs/architecture.md, "Replicas").

    .venv/bin/python benchmarks/replicas.py [--requests 40] [--vehicles 4]

Each setting starts a supervisor with the path planner alone (N replicas), then ``--vehicles``
threads, each under its own vehicle name, ask Firefly plans of one open-water problem (seeds
0, 1, ...) one after another until ``--requests`` are answered. Prints, per N: plans per second
(wall) and the ratio to N = 1, the computations per request (every instance's served count,
from its status, over the requests), and, with N = 2, the same stream with one replica killed
(SIGKILL) a third of the way in: requests lost, the longest request, and the slowest request
that was under way at the kill against the median of the others.
"""

from __future__ import annotations

import argparse
import signal
import statistics
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from auv_mission.common.bus import Bus, BusError, BusOptions, RemoteError, key
from auv_mission.common.messages import Message
from auv_mission.supervisor import Supervisor, free_endpoint

PROBLEM: dict[str, Any] = {
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
}


def stream(bus: Bus, requests: int, vehicles: int, kill: Any = None) -> dict[str, Any]:
    """The requests from ``vehicles`` threads; ``kill(started_s)`` runs a third of the way in."""
    spans: list[tuple[float, float]] = []
    lost = 0
    lock = threading.Lock()
    counter = iter(range(requests))

    def vehicle(v: int) -> None:
        nonlocal lost
        while True:
            with lock:
                i = next(counter, None)
            if i is None:
                return
            request = Message("path.request", {"problem": PROBLEM, "seed": i, "alternatives": 0})
            t0 = time.perf_counter()
            try:
                bus.query(key(f"bench{v}", "path_planner", "plan"), request, 60.0, ("path.reply",))
            except (BusError, RemoteError):
                with lock:
                    lost += 1
            with lock:
                spans.append((t0, time.perf_counter()))

    started = time.perf_counter()
    killed_at: float | None = None
    with ThreadPoolExecutor(vehicles) as pool:
        futures = [pool.submit(vehicle, v) for v in range(vehicles)]
        if kill is not None:
            while len(spans) < requests // 3:
                time.sleep(0.01)
            killed_at = time.perf_counter()
            kill()
        for f in futures:
            f.result()
    wall = time.perf_counter() - started
    durations = [b - a for a, b in spans]
    out = {"wall_s": wall, "per_s": requests / wall, "lost": lost, "longest_s": max(durations)}
    if killed_at is not None:
        under_way = [b - a for a, b in spans if a <= killed_at <= b]
        others = [b - a for a, b in spans if not a <= killed_at <= b]
        out["at_kill_s"] = max(under_way, default=0.0)
        out["median_s"] = statistics.median(others)
    return out


def setting(replicas: int, requests: int, vehicles: int, kill: bool = False) -> dict[str, Any]:
    logs = Path(tempfile.mkdtemp(prefix="replicas-bench-"))
    supervisor = Supervisor(
        free_endpoint(), services=("path_planner",), log_dir=logs, replicas={"path_planner": replicas}
    )
    try:
        supervisor.start()
        supervisor.wait_ready(60.0)
        with Bus(BusOptions(connect=(supervisor.endpoint,))) as bus:
            victim = supervisor.child("path_planner.2") if kill else None
            result = stream(
                bus, requests, vehicles, (lambda: victim.signal(signal.SIGKILL)) if victim else None
            )
            served = sum(s.requests for s in bus.statuses())
    finally:
        supervisor.stop()
    result["computations_per_request"] = served / requests
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=40)
    parser.add_argument("--vehicles", type=int, default=4)
    args = parser.parse_args()
    one = setting(1, args.requests, args.vehicles)
    two = setting(2, args.requests, args.vehicles)
    print(f"{args.requests} Firefly plans from {args.vehicles} vehicles at once")
    for n, r in ((1, one), (2, two)):
        print(
            f"  {n} replica(s): {r['per_s']:.2f} plans/s ({r['per_s'] / one['per_s']:.2f}x),"
            f" {r['computations_per_request']:.2f} computations per request, {r['lost']} lost"
        )
    killed = setting(2, args.requests, args.vehicles, kill=True)
    print(
        f"  2 replicas, one killed (SIGKILL) after {args.requests // 3} answers: {killed['lost']} lost,"
        f" {killed['per_s']:.2f} plans/s, the slowest request under way at the kill"
        f" {killed['at_kill_s']:.2f} s against a median {killed['median_s']:.2f} s"
        f" (longest {killed['longest_s']:.2f} s)"
    )
    print("  (the killed replica's own count is gone with it, so computations are not counted there)")


if __name__ == "__main__":
    main()
