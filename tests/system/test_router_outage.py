"""The router may die (real processes on loopback): the supervisor starts its router again like
any child, and under compose's semantics (a router in a process of its own, started again by
someone else after a while) every service, the recorder, ``run`` and a flying vehicle come back
by themselves; a mission in flight when the router is killed with ``kill -9`` reaches its goal,
for one vehicle and for a fleet of three, and the recording says how long the router was gone."""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from auv_mission.common.bus import SERVICES, Bus, BusOptions, key
from auv_mission.recording import read_recording
from auv_mission.run import run_mission
from auv_mission.supervisor import (
    Child,
    Supervisor,
    free_endpoint,
    router_command,
    serve_command,
    wait_for_children,
)

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

ROOT = Path(__file__).resolve().parents[2]
OUTAGE_S = 5.0
"""How long the router stays dead in the compose tests (what the issue asks to survive)."""
HANG_S = 300.0
"""Only bounds a hang: every wait here is on a condition."""


def fly(
    result: list[dict[str, Any]], scenario: Path, seed: int | None, out: Path, endpoint: str
) -> threading.Thread:
    """``run_mission`` in a thread; its summary lands in ``result``."""
    flying = threading.Thread(
        target=lambda: result.append(run_mission(scenario, seed, out, endpoint, show_progress=False))
    )
    flying.start()
    return flying


@contextlib.contextmanager
def first_state(endpoint: str, vehicle: str = "*") -> Iterator[queue.Queue[bytes]]:
    """A queue of the vehicles' states, subscribed through ``endpoint``."""
    with Bus(BusOptions(connect=(endpoint,))) as bus:
        states: queue.Queue[bytes] = queue.Queue()
        with bus.subscribe(key(vehicle, "vehicle", "state"), lambda k, p: states.put(p)):
            yield states


def link_events(recording: Path, vehicle: str) -> list[dict[str, Any]]:
    """The ``link`` events the vehicle published (and the recorder recorded)."""
    found = []
    for m in read_recording(recording).messages:
        message = m.message
        if (
            m.key == key(vehicle, "vehicle", "events")
            and message is not None
            and message.body["kind"] == "link"
        ):
            found.append(dict(message.body["detail"]))
    return found


def recorder_events(recording: Path, vehicle: str = "auv1") -> list[dict[str, Any]]:
    """The recorder's events the recording holds (its own: it records them too)."""
    found = []
    for m in read_recording(recording).messages:
        message = m.message
        if m.key == key(vehicle, "recorder", "events") and message is not None:
            found.append({"kind": message.body["kind"], **message.body["detail"]})
    return found


def states_recorded(recording: Path, vehicle: str) -> int:
    return sum(m.key == key(vehicle, "vehicle", "state") for m in read_recording(recording).messages)


def test_a_router_killed_mid_mission_is_started_again_by_the_supervisor(tmp_path: Path) -> None:
    """Before: the router lived in the supervisor's own process; nothing could restart it."""
    out = tmp_path / "out"
    own = Supervisor(free_endpoint(), log_dir=tmp_path / "logs")
    result: list[dict[str, Any]] = []
    try:
        own.start()
        own.wait_ready(HANG_S)
        with first_state(own.endpoint) as states:
            flying = fly(result, ROOT / "scenarios" / "small.toml", 7, out, own.endpoint)
            states.get(timeout=HANG_S)
            router = own.child("router").process
            assert router is not None
            os.kill(router.pid, signal.SIGKILL)
            flying.join(HANG_S)
        assert own.child("router").restarts >= 1
        assert own.bus is not None
        wait_for_children(own.bus, own.children, HANG_S)  # the same services, back on the new router
        assert all(c.restarts == 0 for c in own.children if c.name != "router")
    finally:
        own.stop()
    assert result, "run_mission did not return"
    summary = result[0]
    assert summary["success"] is True, (summary["outcome"], summary.get("error"))
    assert summary["recording_complete"] is True
    assert link_events(out / "mission.mcap", "auv1"), "the vehicle did not say the router was gone"
    assert states_recorded(out / "mission.mcap", "auv1") == len(summary["track_m"])


@contextlib.contextmanager
def compose(tmp_path: Path, services: list[tuple[str, list[str]]]) -> Iterator[tuple[str, list[Child]]]:
    """compose.yaml's layout: a router process of its own and each service connected to it, no
    supervisor; stopped (the router last) on exit."""
    endpoint = free_endpoint()
    logs = tmp_path / "logs"
    router = Child("router", router_command((endpoint,)), logs / "router.log")
    children = [
        Child(n, serve_command(n.partition(".")[0], endpoint, extra), logs / f"{n}.log")
        for n, extra in services
    ]
    try:
        router.start()
        for child in children:
            child.start()
        with Bus(BusOptions(connect=(endpoint,))) as bus:
            wait_for_children(bus, children, HANG_S)
        yield endpoint, [router, *children]
    finally:
        for child in children:
            child.stop()
        router.stop()


def outage(router: Child) -> None:
    """``kill -9`` of the router; another started on the same endpoint :data:`OUTAGE_S` later
    (what compose's restart policy, or an operator, does)."""
    assert router.process is not None
    os.kill(router.process.pid, signal.SIGKILL)
    router.process.wait(timeout=HANG_S)
    time.sleep(OUTAGE_S)  # the outage itself: nothing listens on the endpoint meanwhile
    router.start()


def test_under_compose_a_5_s_router_outage_mid_mission_is_survived(tmp_path: Path) -> None:
    """Before: nothing said the services would come back to a restarted zenohd."""
    out = tmp_path / "out"
    result: list[dict[str, Any]] = []
    with compose(tmp_path, [(name, []) for name in SERVICES]) as (endpoint, (router, *services)):
        with first_state(endpoint) as states:
            flying = fly(result, ROOT / "scenarios" / "small.toml", 7, out, endpoint)
            states.get(timeout=HANG_S)
            outage(router)
            flying.join(HANG_S)
        # The same processes, never restarted, are back on the new router by themselves.
        assert all(c.alive() for c in services)
        with Bus(BusOptions(connect=(endpoint,))) as bus:
            wait_for_children(bus, services, HANG_S)
    assert result, "run_mission did not return"
    summary = result[0]
    assert summary["success"] is True, (summary["outcome"], summary.get("error"))
    assert summary["recording_complete"] is True  # run's own recorder came back too
    (gap,) = link_events(out / "mission.mcap", "auv1")
    print(f"the vehicle's outage: {gap}")  # pytest -s
    assert gap["gap_s"] >= OUTAGE_S - 0.5  # the vehicle saw the whole outage
    assert gap["dropped"] == 0
    assert gap["recorders_back"] is True  # what it held waited for run's recorder
    assert states_recorded(out / "mission.mcap", "auv1") == len(summary["track_m"])  # none lost
    assert "the router was gone" in (tmp_path / "logs" / "vehicle.log").read_text()
    said = [e for e in recorder_events(out / "mission.mcap") if e["kind"] == "link"]
    assert said, "run's recorder did not say the router was gone"
    assert said[0]["source"] == "recorder"
    assert said[0]["gap_s"] >= OUTAGE_S - 0.5


def test_under_compose_a_fleet_of_three_survives_a_5_s_router_outage(tmp_path: Path) -> None:
    """The fleet service does not count a vehicle lost because its token went with the router."""
    fleet = (
        (ROOT / "scenarios" / "fleet.toml")
        .read_text()
        .replace("time_budget_s = 7200.0", "time_budget_s = 4800.0")
    )
    scenario = tmp_path / "fleet.toml"
    scenario.write_text(fleet)
    names = ("auv1", "auv2", "auv3")
    services: list[tuple[str, list[str]]] = [(n, []) for n in (*SERVICES, "fleet") if n != "vehicle"]
    services += [(f"vehicle.{v}", ["--vehicle", v, "--only-vehicle"]) for v in names]
    out = tmp_path / "out"
    result: list[dict[str, Any]] = []
    with compose(tmp_path, services) as (endpoint, (router, *children)):
        with first_state(endpoint) as states:
            flying = fly(result, scenario, None, out, endpoint)
            states.get(timeout=HANG_S)
            outage(router)
            flying.join(HANG_S)
        assert all(c.alive() for c in children)
    assert result, "run_mission did not return"
    summary = result[0]
    assert summary["success"] is True, [(r["vehicle"], r["outcome"]) for r in summary["fleet"]]
    assert [r["vehicle"] for r in summary["fleet"]] == list(names)
    assert summary["lost"] == []
    assert summary["tasks_twice"] == []
    assert summary["recording_complete"] is True
    for vehicle in names:
        gaps = link_events(out / "mission.mcap", vehicle)
        print(f"{vehicle}'s outage: {gaps}")  # pytest -s
        assert gaps, f"{vehicle} did not say the router was gone"
        assert all(g["dropped"] == 0 for g in gaps)
        assert states_recorded(out / "mission.mcap", vehicle) == len(summary["vehicles"][vehicle]["track_m"])
