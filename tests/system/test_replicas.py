"""Replicas of a planner share its queries (docs/architecture.md, "Replicas"): real processes."""

from __future__ import annotations

import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from auv_mission.common.bus import Bus, BusOptions, key
from auv_mission.common.messages import Message
from auv_mission.supervisor import Supervisor, free_endpoint

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

PROBLEM: dict[str, Any] = {  # open water, as tests/system/test_mission_system.py's PATH_PROBLEM
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
}
REQUESTS = 20


def plans(bus: Bus, vehicles: int, during: Any = None) -> list[str]:
    """``REQUESTS`` Firefly plans asked by ``vehicles`` threads at once, each under its own
    vehicle name; the reply types (``during()`` is called from another thread meanwhile)."""

    def ask(i: int) -> str:
        request = Message("path.request", {"problem": PROBLEM, "seed": i, "alternatives": 0})
        return bus.query(key(f"auv{i % vehicles}", "path_planner", "plan"), request, 60.0).type

    with ThreadPoolExecutor(vehicles) as pool:
        answers = pool.map(ask, range(REQUESTS))
        if during is not None:
            during()
        return list(answers)


def started(tmp_path: Path) -> Supervisor:
    supervisor = Supervisor(
        free_endpoint(), services=("path_planner",), log_dir=tmp_path / "logs", replicas={"path_planner": 2}
    )
    supervisor.start()
    supervisor.wait_ready(60.0)
    return supervisor


def test_two_replicas_each_serve_some_and_together_exactly_every_request(tmp_path: Path) -> None:
    """Before: both processes computed every query (20 queries, 40 plans)."""
    supervisor = started(tmp_path)
    try:
        with Bus(BusOptions(connect=(supervisor.endpoint,))) as bus:
            assert plans(bus, 4) == ["path.reply"] * REQUESTS
            served = {s.instance: s.requests for s in bus.statuses()}
    finally:
        supervisor.stop()
    assert len(served) == 2
    assert sum(served.values()) == REQUESTS
    assert min(served.values()) >= 5  # measured here: 10 and 10


def test_a_replica_killed_mid_stream_loses_no_request(tmp_path: Path) -> None:
    supervisor = started(tmp_path)
    try:
        with Bus(BusOptions(connect=(supervisor.endpoint,))) as bus:

            def kill_one() -> None:
                time.sleep(1.5)
                supervisor.child("path_planner.2").signal(signal.SIGKILL)

            killer = threading.Thread(target=kill_one)
            answers = plans(bus, 4, during=killer.start)
            killer.join()
    finally:
        supervisor.stop()
    assert answers == ["path.reply"] * REQUESTS
