"""Two machines, simulated on loopback: two linked Zenoh routers, a path planner behind each
(docs/deployment.md). Queries from a client of the first router reach both planners, each
computed once, and a mission flies through them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from auv_mission.common.bus import Bus, BusOptions, key
from auv_mission.common.messages import Message
from auv_mission.run import run_mission
from auv_mission.supervisor import Supervisor, free_endpoint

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
