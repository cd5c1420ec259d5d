"""A fleet through the bus (issue 15): three vehicle processes, the fleet service and the shared
planners fly ``scenarios/fleet.toml`` (with 4800 s of budget: the same ways in less time); and
one vehicle process killed mid-mission (real processes on loopback)."""

from __future__ import annotations

import json
import os
import queue
import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from auv_mission import replay
from auv_mission.common.bus import Bus, BusOptions, key
from auv_mission.common.messages import decode
from auv_mission.recording import read_recording
from auv_mission.run import run_mission
from auv_mission.supervisor import free_endpoint

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

FLEET = Path(__file__).parents[2] / "scenarios" / "fleet.toml"


def shorter(tmp_path: Path, budget_s: float) -> Path:
    """``scenarios/fleet.toml`` with a shorter budget (the fleet's ways are the same, in half
    the processes' time)."""
    text = FLEET.read_text().replace("time_budget_s = 7200.0", f"time_budget_s = {budget_s}")
    assert f"time_budget_s = {budget_s}" in text
    path = tmp_path / "fleet.toml"
    path.write_text(text)
    return path


def test_three_vehicles_through_the_bus_share_the_tasks_and_keep_apart(tmp_path: Path) -> None:
    out = tmp_path / "run"
    summary = run_mission(shorter(tmp_path, 4800.0), None, out, free_endpoint(), show_progress=False)
    assert [r["vehicle"] for r in summary["fleet"]] == ["auv1", "auv2", "auv3"]
    assert summary["success"] is True, [
        (r["vehicle"], r["outcome"], r["remaining_s"]) for r in summary["fleet"]
    ]
    assert summary["tasks_twice"] == []
    done = [tuple(t) for r in summary["fleet"] for t in r["tasks"]]
    assert len(done) == len(set(done)) == summary["tasks_done"] > 0
    assert summary["separation"]["losses"] == 0
    assert summary["separation"]["min_m"] >= 50.0
    assert summary["recording_complete"] is True
    written = json.loads((out / "summary.json").read_text())
    assert written["fleet"] == summary["fleet"]
    # Each vehicle's own process flew it: one log per vehicle, each with its own mission.
    assert all((out / "logs" / f"vehicle.{v}.log").exists() for v in ("auv1", "auv2", "auv3"))
    assert set(summary["vehicles"]) == {"auv1", "auv2", "auv3"}
    # One recording holds the fleet: replay draws every vehicle and re-plans every planner query.
    recording = read_recording(out / "mission.mcap")
    assert replay.vehicles(recording) == ["auv1", "auv2", "auv3"]
    assert (out / "mission.png").stat().st_size > 0
    checked = replay.check(recording)
    assert checked.ok, checked.differences[:3]
    assert checked.checked["route_planner"] > 0
    assert checked.checked["path_planner"] > 0


def test_a_vehicle_killed_mid_mission_leaves_its_tasks_to_the_others(tmp_path: Path) -> None:
    """SIGKILL of auv2's process at its first edge: the fleet service counts it lost after
    ``fleet.lost_after_s``; auv1 and auv3 end the mission, and the tasks auv2 had not done are
    done by them or listed as still free (the summary says which)."""
    endpoint = free_endpoint()
    result: list[dict[str, Any]] = []
    flying = threading.Thread(
        target=lambda: result.append(
            run_mission(shorter(tmp_path, 4800.0), None, tmp_path / "run", endpoint, show_progress=False)
        )
    )
    flying.start()
    edges: queue.Queue[bytes] = queue.Queue()
    deadline = time.monotonic() + 120.0
    with Bus(BusOptions(connect=(endpoint,))) as bus:
        bus.subscribe(key("auv2", "vehicle", "events"), lambda k, p: edges.put(p))
        while time.monotonic() < deadline:
            try:
                event = decode(edges.get(timeout=1.0))
            except queue.Empty:
                continue
            if event.body["kind"] == "edge":
                break
        pids = {
            int(name.rpartition("-")[2])
            for name in bus.instances()
            if name.startswith("vehicle/") and "auv2" in name
        }
    assert len(pids) == 1, pids
    os.kill(pids.pop(), signal.SIGKILL)
    flying.join(timeout=300.0)
    assert result, "run_mission did not return"
    summary = result[0]
    rows = {r["vehicle"]: r for r in summary["fleet"]}
    assert rows["auv2"]["outcome"] == "lost"
    assert summary["lost"] == ["auv2"]
    assert rows["auv1"]["outcome"] != "lost"
    assert rows["auv3"]["outcome"] != "lost"
    assert summary["tasks_twice"] == []
    done = [tuple(t) for r in summary["fleet"] for t in r["tasks"]]
    assert len(done) == len(set(done))
    # Every task is done once, or the summary lists it as free (no vehicle could take it).
    record = summary["coordinator"]
    assert "auv2" in record["lost"]
    assert set(map(tuple, record["free_tasks"])).isdisjoint(done)
