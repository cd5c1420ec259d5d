"""Security benchmark: what authentication and the router's access rules cost on the bus.

    .venv/bin/python benchmarks/security.py [--queries N] [--puts N] [--repeats R] [--tls]

In one process, a router and three client sessions on loopback, once without security and once
under ``security init``'s configs (default-deny rules, the roles' credentials): a ``world``
session answers ``auv/*/world/map`` and a ``vehicle-auv1`` session asks it ``--queries`` times
one after another (round trips); then the vehicle puts ``--puts`` states that a ``recorder``
session receives (throughput). Each figure is printed with its ratio to the run without security
in the same process: the reference that travels between machines. Best of ``--repeats``.
``--tls``: the secured run over mutual TLS (``security init --tls``), the plain one over TCP.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

from auv_mission import security
from auv_mission.common.bus import Bus, BusOptions
from auv_mission.supervisor import free_endpoint

PAYLOAD = bytes(200)
"""About a vehicle state's size on the wire."""


def measure(folder: str, queries: int, puts: int, scheme: str = "tcp") -> tuple[float, float]:
    """Median query round trip (s) and puts delivered per second, on a fresh router."""
    endpoint = free_endpoint(scheme)
    router = Bus(BusOptions(mode="router", connect=(), listen=(endpoint,), security=folder, role="router"))

    def client(role: str) -> Bus:
        return Bus(BusOptions(connect=(endpoint,), security=folder, role=role, patience_s=10.0))

    with router, client("world") as world, client("vehicle-auv1") as vehicle, client("recorder") as recorder:
        queryable = world.session.declare_queryable("auv/*/world/map", lambda q: q.reply(q.key_expr, PAYLOAD))
        got = 0
        done = threading.Event()

        def on_put(key: str, payload: bytes) -> None:
            nonlocal got
            got += 1
            if got == puts:
                done.set()

        subscriber = recorder.subscribe("auv/auv1/vehicle/state", on_put)
        time.sleep(0.5)
        trips = []
        for _ in range(queries):
            started = time.perf_counter()
            replies = [r for r in vehicle.session.get("auv/auv1/world/map", timeout=5.0) if r.ok is not None]
            trips.append(time.perf_counter() - started)
            assert len(replies) == 1
        vehicle.subscribed("auv/auv1/vehicle/state", 5.0)
        started = time.perf_counter()
        for _ in range(puts):
            vehicle.publish_bytes("auv/auv1/vehicle/state", PAYLOAD)
        if not done.wait(60.0):
            raise RuntimeError(f"only {got} of {puts} puts arrived")
        rate = puts / (time.perf_counter() - started)
        subscriber.undeclare()
        queryable.undeclare()
    trips.sort()
    return trips[len(trips) // 2], rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=2000)
    parser.add_argument("--puts", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tls", action="store_true", help="the secured run over mutual TLS")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = str(Path(tmp) / "security")
        security.init(Path(folder), ["auv1"], tls=args.tls)
        best: dict[str, tuple[float, float]] = {}
        for _ in range(args.repeats):
            for name, used, scheme in (
                ("plain", "", "tcp"),
                ("secured", folder, "tls" if args.tls else "tcp"),
            ):
                trip, rate = measure(used, args.queries, args.puts, scheme)
                old = best.get(name, (float("inf"), 0.0))
                best[name] = (min(old[0], trip), max(old[1], rate))
    (trip0, rate0), (trip1, rate1) = best["plain"], best["secured"]
    trips = f"{1e6 * trip0:.0f} us plain, {1e6 * trip1:.0f} us secured ({trip1 / trip0:.2f}x)"
    print(f"query round trip, median: {trips}")
    print(f"puts delivered: {rate0:,.0f}/s plain, {rate1:,.0f}/s secured ({rate1 / rate0:.2f}x)")


if __name__ == "__main__":
    main()
