"""Fuzzing at volume: N payloads to every queryable of a running set of services, through the
router (``auv_mission.fuzz`` makes them). Prints, per queryable, the payloads sent, the error
replies, the valid replies, the slowest reply, and the restarts of the services (goal 0).

    .venv/bin/python benchmarks/fuzz.py [--per-queryable 10000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from auv_mission.common.bus import QUERIES, Bus, BusOptions
from auv_mission.fuzz import fuzz
from auv_mission.supervisor import Supervisor, free_endpoint

VEHICLE = "fuzz"
ROW = "{:<22} {:>8} {:>7} {:>6} {:>18} {:>7}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-queryable", type=int, default=10_000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as logs:
        own = Supervisor(free_endpoint(), log_dir=Path(logs))
        try:
            own.start()
            own.wait_ready(60.0)
            print(ROW.format("queryable", "payloads", "errors", "valid", "slowest s (error)", "wall s"))
            with Bus(BusOptions(connect=(own.endpoint,), vehicle=VEHICLE)) as bus:
                for service, topic in QUERIES:
                    started = time.perf_counter()
                    t = fuzz(bus, VEHICLE, service, topic, args.per_queryable)
                    wall = time.perf_counter() - started
                    slowest = f"{t.slowest_s:.3f} ({t.slowest_error_s:.3f})"
                    print(
                        ROW.format(
                            f"{service}/{topic}", t.payloads, t.errors, t.valid, slowest, f"{wall:.1f}"
                        )
                    )
            print("restarts:", ", ".join(f"{c.name} {c.restarts}" for c in own.children))
        finally:
            own.stop()


if __name__ == "__main__":
    main()
