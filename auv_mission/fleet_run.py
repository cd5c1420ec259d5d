"""A fleet's mission through the services (``auv-mission run --vehicles N``, issue 15).

Starts each vehicle's part of the mission (``auv/<vehicle>/vehicle/start``, one mission id for the
fleet), follows every vehicle's states, events and summary, takes a vehicle the fleet service
counts lost (its process gone ``fleet.lost_after_s``) as ended, then asks the fleet service for
its record and measures the separation on the states flown. The summary keeps one
vehicle's fields for the fleet as a whole (``success``: every vehicle that was not lost reached its
goal in time; ``tasks_done``, ``weight``) and adds the ``fleet`` list (docs/contracts.md):
per vehicle ``vehicle``, ``success``, ``remaining_s``, ``tasks`` (the task edges ``[u, v]`` it
completed), with each vehicle's own summary under ``vehicles``.
"""

from __future__ import annotations

import contextlib
import queue
import sys
import time
from typing import Any

from tqdm import tqdm

from auv_mission.common.bus import Bus, BusError, RemoteError, key
from auv_mission.common.messages import (
    FleetQuery,
    MessageError,
    MissionStart,
    MissionStarted,
    MissionSummary,
    decode,
)
from auv_mission.common.scenario import Scenario
from auv_mission.services.fleet.separation import measured

MISSION_TIMEOUT_S = 1800.0
CHECK_S = 2.0
"""How often ``run`` asks the fleet service which vehicles it counts lost."""


def fly_fleet(
    bus: Bus, scenario: Scenario, text: str, mission: str, vehicles: int | None, show_progress: bool
) -> dict[str, Any]:
    """Fly the fleet's mission (module docstring) and return its summary."""
    names = scenario.fleet.names()
    inbox: queue.Queue[tuple[str, bytes]] = queue.Queue()
    with contextlib.ExitStack() as subscribed:
        for topic in ("state", "events", "summary"):
            where = key("*", "vehicle", topic)
            subscribed.enter_context(bus.subscribe(where, lambda k, p: inbox.put((k, p))))
        time.sleep(0.2)  # let the subscriptions reach the router before the missions start
        start = MissionStart(scenario_toml=text, seed=scenario.seed, mission=mission, vehicles=vehicles)
        for name in names:
            bus.ask(key(name, "vehicle", "start"), start, MissionStarted, timeout_s=30.0)
        summaries, states, lost = _follow(bus, scenario, mission, names, inbox, show_progress)
    record = _record(bus, names[0], mission, scenario.mission.planner_timeout_s)
    return fleet_summary(scenario, mission, names, summaries, states, lost, record)


def _follow(
    bus: Bus,
    scenario: Scenario,
    mission: str,
    names: list[str],
    inbox: queue.Queue[tuple[str, bytes]],
    show_progress: bool,
) -> tuple[dict[str, dict[str, Any]], dict[str, list[tuple[float, list[float]]]], list[str]]:
    """Every vehicle's summary, states and the vehicles lost, as they come."""
    summaries: dict[str, dict[str, Any]] = {}
    states: dict[str, list[tuple[float, list[float]]]] = {n: [] for n in names}
    lost: list[str] = []
    deadline = time.monotonic() + MISSION_TIMEOUT_S
    next_check = time.monotonic() + CHECK_S
    with tqdm(
        total=scenario.mission.time_budget_s,
        unit="s",
        desc=f"fleet of {len(names)}",
        bar_format="{desc} {n:6.0f}/{total:.0f} s |{bar}| {postfix}",
        disable=not show_progress,
        mininterval=0.5,
        file=sys.stderr,
    ) as bar:
        while len(summaries) + len(lost) < len(names):
            if time.monotonic() > deadline:
                raise TimeoutError(f"fleet mission {mission} did not end within {MISSION_TIMEOUT_S:g} s")
            if time.monotonic() > next_check:
                next_check = time.monotonic() + CHECK_S
                _check_lost(bus, mission, names, summaries, lost)
            try:
                where, payload = inbox.get(timeout=0.5)
            except queue.Empty:
                continue
            try:
                message = decode(payload)
            except MessageError:
                continue
            vehicle = where.split("/")[1]
            if message.body.get("mission") != mission or vehicle not in states:
                continue
            if message.type == "vehicle.state":
                states[vehicle].append((float(message.time_s or 0.0), list(message.body["position_m"])))
                least = min((s[-1][0] for s in states.values() if s), default=0.0)
                bar.update(max(min(least, bar.total) - bar.n, 0.0))
                bar.set_postfix_str(f"{len(summaries)} at the end", refresh=False)
            elif message.type == "mission.summary":
                summaries[vehicle] = dict(message.body["summary"])
    return summaries, states, lost


def _check_lost(
    bus: Bus, mission: str, names: list[str], summaries: dict[str, dict[str, Any]], lost: list[str]
) -> None:
    """The vehicles the fleet service counts lost (their process gone ``fleet.lost_after_s``)
    that have sent no summary: none will come."""
    record = _record(bus, names[0], mission, 5.0)
    for name in record.get("lost", []):
        if name in names and name not in summaries and name not in lost:
            print(f"fleet: {name}'s process is gone: the vehicle is lost", file=sys.stderr)
            lost.append(name)


def _record(bus: Bus, vehicle: str, mission: str, timeout_s: float) -> dict[str, Any]:
    """The fleet service's record of the mission (``{}`` with the reason if it gave none)."""
    try:
        where = key(vehicle, "fleet", "summary")
        return dict(bus.ask(where, FleetQuery(mission=mission), MissionSummary, None, timeout_s).summary)
    except (BusError, RemoteError) as exc:
        return {"error": str(exc)}


def fleet_summary(
    scenario: Scenario,
    mission: str,
    names: list[str],
    summaries: dict[str, dict[str, Any]],
    states: dict[str, list[tuple[float, list[float]]]],
    lost: list[str],
    record: dict[str, Any],
) -> dict[str, Any]:
    """``summary.json`` of a fleet (module docstring)."""
    tasks = record.get("tasks", {})
    rows = []
    for name in names:
        own = summaries.get(name)
        if own is None:
            reason = "its process is gone: lost" if name in lost else "no summary came"
            own = {"success": False, "outcome": "lost", "error": reason, "remaining_s": None}
            summaries[name] = own
        rows.append(
            {
                "vehicle": name,
                "success": bool(own.get("success")),
                "outcome": own.get("outcome"),
                "remaining_s": own.get("remaining_s"),
                "tasks": tasks.get(name, []),
            }
        )
    flying = [r for r in rows if r["outcome"] != "lost"]
    return {
        "mission": mission,
        "success": bool(flying) and all(r["success"] for r in flying),
        "outcome": "goal" if flying and all(r["success"] for r in flying) else "fleet-failure",
        "scenario": scenario.name,
        "seed": scenario.seed,
        "time_budget_s": scenario.mission.time_budget_s,
        "tasks_done": sum(len(r["tasks"]) for r in rows),
        "weight": record.get("weight"),
        "remaining_s": min((r["remaining_s"] for r in flying if r["remaining_s"] is not None), default=None),
        "fleet": rows,
        "lost": lost,
        "tasks_twice": record.get("tasks_twice", []),
        "free_tasks": record.get("free_tasks", []),
        "holds": record.get("holds", {}),
        "allocations": record.get("allocations"),
        "coordinator": record,
        "separation": measured(states, scenario.fleet.separation_m, scenario.mission.state_period_s),
        "summaries_received": sum(1 for r in rows if r["outcome"] != "lost"),
        "vehicles": summaries,
    }
