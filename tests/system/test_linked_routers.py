"""Two machines, simulated on loopback: two linked Zenoh routers, a path planner behind each
(docs/deployment.md). Queries from a client of the first router reach both planners, each
computed once, and a mission flies through them; the link cut and restored mid-study loses no
mission."""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from support import until

from auv_mission.common.bus import Bus, BusOptions, key
from auv_mission.common.messages import Message
from auv_mission.montecarlo import run_study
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
PROBLEM = {
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
}


def test_planners_behind_two_linked_routers_share_the_work_and_fly_a_mission(tmp_path: Path) -> None:
    # Machine A: the supervisor's router and the four services.
    machine_a = Supervisor(free_endpoint(), log_dir=tmp_path / "a")
    # Machine B: its own router, linked to A's, and a second path planner that knows only B.
    endpoint_b = free_endpoint()
    planner_b: subprocess.Popen[bytes] | None = None
    try:
        machine_a.start()
        machine_a.wait_ready(60.0)
        with (
            Bus(BusOptions(mode="router", connect=(machine_a.endpoint,), listen=(endpoint_b,))),
            (tmp_path / "planner-b.log").open("wb") as log,
        ):
            planner_b = subprocess.Popen(
                [sys.executable, "-m", "auv_mission", "serve", "path_planner", "--connect", endpoint_b],
                stdout=log,
                stderr=subprocess.STDOUT,
            )
            with Bus(BusOptions(connect=(machine_a.endpoint,))) as client:
                client.wait_for({"path_planner": 2}, 60.0)
                for i in range(8):
                    request = Message("path.request", {"problem": PROBLEM, "seed": i, "alternatives": 0})
                    assert (
                        client.query(key(f"auv{i}", "path_planner", "plan"), request, 60.0).type
                        == "path.reply"
                    )
                statuses = [s for s in client.statuses() if s.service == "path_planner"]
            summary = run_mission(
                ROOT / "scenarios/small.toml",
                None,
                tmp_path / "mission",
                machine_a.endpoint,
                figure=False,
                show_progress=False,
            )
            with Bus(BusOptions(connect=(endpoint_b,))) as seen_from_b:
                after = {
                    s.instance: s.requests for s in seen_from_b.statuses() if s.service == "path_planner"
                }
    finally:
        if planner_b is not None:
            planner_b.terminate()
            planner_b.wait(timeout=20.0)
        machine_a.stop()
    assert len(statuses) == 2
    assert sum(s.requests for s in statuses) == 8  # each query computed once, by one of them
    assert min(s.requests for s in statuses) >= 1
    assert summary["success"], summary.get("outcome")
    assert min(after.values()) > min(s.requests for s in statuses)  # both planned for the mission too


class Link:
    """A TCP link between two routers that the test can cut and restore: a forwarder on
    loopback between router B and router A's endpoint (what a cable or a VPN is to two
    machines). Cut, it closes every connection and stops listening (B's connection is reset and
    a new one refused); restored, it listens on the same port again."""

    def __init__(self, target: str) -> None:
        host, _, port = target.partition("/")[2].rpartition(":")
        self.target = (host, int(port))
        self.endpoint = free_endpoint()
        self.port = int(self.endpoint.rpartition(":")[2])
        self.sockets: list[socket.socket] = []
        self.listener: socket.socket | None = None
        self.lock = threading.Lock()

    def restore(self) -> None:
        listener = socket.socket()
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", self.port))
        listener.listen()
        self.listener = listener
        threading.Thread(target=self._accept, args=(listener,), daemon=True).start()

    def cut(self) -> None:
        with self.lock:
            closing = [s for s in (self.listener, *self.sockets) if s is not None]
            self.listener, self.sockets = None, []
        for s in closing:
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            s.close()

    def _accept(self, listener: socket.socket) -> None:
        while True:
            try:
                near, _ = listener.accept()
            except OSError:
                return  # cut
            far = socket.create_connection(self.target)
            with self.lock:
                self.sockets += [near, far]
            for a, b in ((near, far), (far, near)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    @staticmethod
    def _pump(source: socket.socket, sink: socket.socket) -> None:
        with contextlib.suppress(OSError):
            while data := source.recv(65536):
                sink.sendall(data)
        for s in (source, sink):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)


def requests_of(bus: Bus, instance: str) -> int:
    """How many requests ``instance`` of the path planner has answered (its status; -1 if it
    does not answer)."""
    found = [s.requests for s in bus.statuses() if s.instance == instance]
    return found[0] if found else -1


def holding(bus: Bus, instance: str) -> bool:
    """Whether ``instance`` holds a request now (one under way or queued)."""
    return any(s.in_flight for s in bus.statuses() if s.instance == instance)


def test_a_link_between_routers_cut_and_restored_mid_study_loses_no_mission(tmp_path: Path) -> None:
    """Machine B (its router and a path planner replica) is cut off from machine A in the middle
    of a study through A's services, then linked again: the queries go to A's replica within
    their deadline, every mission ends at its goal, and B's replica serves again after."""
    machine_a = Supervisor(free_endpoint(), log_dir=tmp_path / "a")
    rows: list[dict[str, Any]] = []
    try:
        machine_a.start()
        machine_a.wait_ready(60.0)
        link = Link(machine_a.endpoint)
        link.restore()
        endpoint_b = free_endpoint()
        router_b = Child(
            "router-b",
            [*router_command((endpoint_b,)), "--connect", link.endpoint],
            tmp_path / "b" / "router.log",
        )
        planner_b = Child(
            "path_planner", serve_command("path_planner", endpoint_b), tmp_path / "b" / "path_planner.log"
        )
        router_b.start()
        planner_b.start()
        with Bus(BusOptions(connect=(machine_a.endpoint,))) as client:
            wait_for_children(client, [planner_b], 60.0)
            assert planner_b.process is not None
            b = next(
                n.partition("/")[2] for n in client.instances() if n.endswith(f"-{planner_b.process.pid}")
            )
            studying = threading.Thread(
                target=lambda: rows.extend(
                    run_study(
                        3,
                        1,
                        1,
                        tmp_path / "study",
                        ROOT / "scenarios" / "small.toml",
                        endpoint=machine_a.endpoint,
                    )
                )
            )
            studying.start()
            # Cut while B's replica works on a request: its answer cannot come back that way.
            until(lambda: requests_of(client, b) >= 1 and holding(client, b), "B's replica never served")
            link.cut()
            until(lambda: f"path_planner/{b}" not in client.instances(), "A still sees B's replica")
            time.sleep(3.0)  # the cut itself: A's services plan alone meanwhile
            link.restore()
            until(lambda: f"path_planner/{b}" in client.instances(), "B's replica did not come back")
            studying.join(600.0)
            served = requests_of(client, b)
            for i in range(6):  # ties go in turn: B's replica gets some of these
                request = Message("path.request", {"problem": PROBLEM, "seed": i, "alternatives": 0})
                assert client.query(key("after", "path_planner", "plan"), request, 60.0).type == "path.reply"
            assert requests_of(client, b) > served, "B's replica did not serve again after the link came back"
        router_b.stop()
        planner_b.stop()
    finally:
        machine_a.stop()
    assert sorted(int(r["seed"]) for r in rows) == [1, 2, 3]
    # No mission lost: each flew to its end (small.toml's seed 2 ends late with or without a cut).
    assert all(r["outcome"] in ("goal", "late") for r in rows), [(r["seed"], r["outcome"]) for r in rows]
    for seed in (1, 2, 3):  # and no query failed: a planner that did not answer is a fault event
        recording = read_recording(tmp_path / "study" / "missions" / f"seed-{seed}" / "mission.mcap")
        faults = [
            m.message.body
            for m in recording.messages
            if m.type == "mission.event" and m.message is not None and m.message.body["kind"] == "fault"
        ]
        assert faults == [], (seed, faults)
