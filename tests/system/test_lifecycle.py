"""The life of a service (docs/architecture.md): configure, declare, serve until stopped, drain,
undeclare, close; on a router in this process, and as a real process stopped with SIGTERM."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest

from auv_mission.common.bus import Bus, BusError, BusOptions, key
from auv_mission.common.messages import Message
from auv_mission.services.route_planner import service as route_planner
from auv_mission.services.vehicle.service import Flying, VehicleService
from auv_mission.supervisor import free_endpoint

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

HANG_S = 60.0
"""Only bounds a hang: the waits are on conditions."""
PROBLEM = {
    "nodes": [[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]],
    "edges": [{"u": 0, "v": 1, "task": None}],
    "start": 0,
    "goal": 1,
    "time_budget_s": 1000.0,
    "speed_mps": 2.0,
}


@pytest.fixture
def router() -> Iterator[Bus]:
    endpoint = free_endpoint()
    with Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))) as bus:
        yield bus


def endpoint_of(router: Bus) -> str:
    return router.options.listen[0]


def test_a_service_serves_while_announced_and_undeclares_everything_when_stopped(router: Bus) -> None:
    stop = threading.Event()
    options = BusOptions(connect=(endpoint_of(router),))
    result: list[int] = []
    life = threading.Thread(target=lambda: result.append(route_planner.main(options, stop)))
    life.start()
    try:
        router.wait_for({"route_planner"}, timeout_s=HANG_S)
        plan = key("auv1", "route_planner", "plan")
        reply = router.query(plan, Message("route.request", {"problem": PROBLEM}), timeout_s=HANG_S)
        assert reply.body["nodes"] == [0, 1]
    finally:
        stop.set()
        life.join(timeout=HANG_S)
    assert not life.is_alive()
    assert result == [0]
    # Its token went before its session closed; the router drops it from its view a moment later.
    deadline = time.monotonic() + HANG_S
    while "route_planner" in router.alive():
        assert time.monotonic() < deadline, "the service's token outlived it"
        time.sleep(0.05)
    with pytest.raises(BusError):  # its queryable is gone with it
        router.query(plan, Message("route.request", {"problem": PROBLEM}), timeout_s=0.5)


def test_answers_under_way_are_drained_before_the_session_closes(router: Bus) -> None:
    """Stopped while a slow handler runs: its querier still gets the answer."""
    started = threading.Event()

    def slow(request: Message, key_expr: str) -> Message:
        started.set()
        time.sleep(1.0)
        return request.reply("error", {"error": "slow but answered"})

    replies: list[str] = []

    def ask() -> None:
        with Bus(BusOptions(connect=(endpoint_of(router),))) as client:
            try:
                client.query(key("auv1", "route_planner", "plan"), Message("empty", {}), timeout_s=10.0)
            except Exception as exc:
                replies.append(str(exc))

    with Bus(BusOptions(connect=(endpoint_of(router),))) as service:
        with service.declared("route_planner", {"plan": (slow, ())}):
            asking = threading.Thread(target=ask)
            asking.start()
            assert started.wait(10.0)
        # Left the active phase while the handler sleeps: declared() waited for it to answer.
        asking.join(timeout=60.0)  # only bounds a hang
    assert replies == ["auv/auv1/route_planner/plan: slow but answered"]


def test_sigterm_stops_a_served_process_at_once_and_cleanly(router: Bus) -> None:
    command = [sys.executable, "-m", "auv_mission", "serve", "path_planner", "--connect", endpoint_of(router)]
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT) as child:
        try:
            router.wait_for({"path_planner"}, timeout_s=60.0)
            child.send_signal(signal.SIGTERM)
            assert child.wait(timeout=60.0) == 0  # only bounds a hang
        finally:
            if child.poll() is None:
                child.kill()
    assert "path_planner" not in router.alive()


def test_stopping_the_vehicle_joins_every_mission_thread(capsys: pytest.CaptureFixture[str]) -> None:
    service = VehicleService(Bus(session=object()))  # no session is opened: none is needed here
    polite, stubborn = threading.Event(), threading.Event()
    release = threading.Event()
    service.flying = {
        "auv1": Flying(threading.Thread(target=polite.wait), polite),
        "auv2": Flying(threading.Thread(target=release.wait), stubborn),  # ignores its stop
    }
    for flying in service.flying.values():
        flying.thread.start()
    try:
        assert service.stop_missions(0.5) is False
        assert not service.flying["auv1"].thread.is_alive()
        assert service.flying["auv2"].thread.is_alive()
        assert "missions of auv2 run on after 0.5 s" in capsys.readouterr().err
    finally:
        release.set()
    assert service.stop_missions(5.0) is True
