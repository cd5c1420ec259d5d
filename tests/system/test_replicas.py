"""Replicas of a planner share its queries (docs/architecture.md, "Replicas"): real processes."""

from __future__ import annotations

import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from auv_mission.common.bus import Bus, BusOptions, RemoteError, key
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
    assert sum(served.values()) == REQUESTS  # each computed once
    assert min(served.values()) >= 1  # ties go in turn: the second query goes to the other one
    print(f"served: {sorted(served.values())}")  # pytest -s; measured here: 10 and 10


def test_a_replica_killed_mid_stream_loses_no_request(tmp_path: Path) -> None:
    supervisor = started(tmp_path)
    try:
        with Bus(BusOptions(connect=(supervisor.endpoint,))) as bus:
            second = supervisor.child("path_planner.2")
            assert second.process is not None
            pid = second.process.pid

            def kill_one() -> None:  # while it works on a request: its query must go to the other
                deadline = time.monotonic() + 120.0  # only bounds a hang
                while not any(s.in_flight for s in bus.statuses() if s.instance.endswith(f"-{pid}")):
                    assert time.monotonic() < deadline, "the second replica never held a request"
                    time.sleep(0.02)
                second.signal(signal.SIGKILL)

            killer = threading.Thread(target=kill_one)
            answers = plans(bus, 4, during=killer.start)
            killer.join()
    finally:
        supervisor.stop()
    assert answers == ["path.reply"] * REQUESTS


def peak_rss_bytes(pid: int) -> int:
    """The process's peak resident memory (``VmHWM`` of /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmHWM for pid {pid}")


def test_an_oversized_request_is_refused_at_once_and_the_planner_serves_on(tmp_path: Path) -> None:
    """Before: a 200 km x 200 km path box grew the planner to 10 GB with no answer after 120 s."""
    supervisor = Supervisor(free_endpoint(), services=("path_planner",), log_dir=tmp_path / "logs")
    huge = {**PROBLEM, "bounds": {"x_m": [0.0, 200_000.0], "y_m": [0.0, 200_000.0], "z_m": [0.0, 100.0]}}
    try:
        supervisor.start()
        supervisor.wait_ready(60.0)
        process = supervisor.child("path_planner").process
        assert process is not None
        with Bus(BusOptions(connect=(supervisor.endpoint,))) as bus:
            plan = key("auv1", "path_planner", "plan")
            with pytest.raises(RemoteError, match="at most") as refused:
                bus.query(plan, Message("path.request", {"problem": huge}), 30.0)
            answer = bus.query(plan, Message("path.request", {"problem": PROBLEM, "alternatives": 0}), 60.0)
        peak = peak_rss_bytes(process.pid)
    finally:
        supervisor.stop()
    assert refused.value.body["field"] == "body.problem.bounds"
    assert peak < 2**30  # refused before anything was allocated for it (benchmarks/refusals.py times it)
    assert answer.type == "path.reply"
