"""The fleet coordinator on the bus: ``auv/<vehicle>/fleet/*`` for every vehicle of a fleet.

One process serves every fleet mission on the bus, one :class:`Coordinator` per mission id:

- ``join`` (``fleet.join`` -> ``fleet.joined``): a vehicle starting its part of a mission; the
  first to join sets the mission's coordinator up from the scenario and the route problem;
- ``route`` (``route.request`` -> ``route.reply``): the vehicle's route requests, answered by
  the coordinator's allocation (:meth:`Coordinator.route_request`), whose team and one-vehicle
  problems go to the route planner service (``route_planner/plan``, DE, seeded from the
  scenario and a count of calls): any route planner on the bus serves the fleet;
- ``report`` (``fleet.report`` -> ``fleet.answer``): at a waypoint, setting off, edge flown,
  mission over;
- ``clearance`` (``clearance.request`` -> ``clearance.reply``): when the vehicle may set off
  (:mod:`auv_mission.services.fleet.deconflict`); ``decided`` false until its turn comes, the
  vehicle asks again;
- ``summary`` (``fleet.query`` -> ``mission.summary``): the mission's fleet record: who did which
  task, tasks done twice, allocations, holds, vehicles lost.

A vehicle is **lost** when the liveliness token its process declares
(``auv/@fleet/<vehicle>/<instance>``, :func:`member_key`) has been gone ``fleet.lost_after_s``
wall seconds (a process killed, a machine cut off); its tasks go to the others
(:meth:`Coordinator.lost`). A vehicle counted lost that reports again (its link was cut, its
process lived on) takes part again from where it is (:meth:`Coordinator.back`). Handlers of
different topics run in their own threads; one lock keeps each mission's coordinator to one call
at a time.
"""

from __future__ import annotations

import itertools
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh

from auv_mission.common.bus import DRAIN_S, QUERIES, Bus, BusOptions, Handlers, key, member_key
from auv_mission.common.fleet import fleet_vehicles, with_count
from auv_mission.common.messages import (
    ClearanceReply,
    ClearanceRequest,
    FleetAnswer,
    FleetJoin,
    FleetJoined,
    FleetQuery,
    FleetReport,
    Message,
    MissionSummary,
    RouteReply,
    RouteRequest,
)
from auv_mission.common.route_problem import RouteProblem, route_problem_from_dict
from auv_mission.common.scenario import Scenario, config_table
from auv_mission.common.scenario_reader import scenario_from_toml
from auv_mission.common.validation import InputError
from auv_mission.services.fleet.coordinator import Coordinator
from auv_mission.services.fleet.deconflict import Piece, margins_for

SERVICE = "fleet"


def route_reply(problem: RouteProblem, nodes: list[int], cpu_s: float, message: str) -> RouteReply:
    """The ``route.reply`` of the coordinator's route ``nodes`` on ``problem`` (the vehicle's)."""
    pairs = list(itertools.pairwise(nodes))
    times = [problem.time_of_s(a, b) for a, b in pairs]
    mask = problem.edge_mask(pairs) if pairs else np.zeros(problem.edge_count, dtype=bool)
    total = float(sum(times))
    return RouteReply(
        nodes=list(nodes),
        weight=float(problem.weights[mask].sum()),
        time_s=total,
        tasks=int((mask & problem.has_task).sum()),
        feasible=bool(nodes) and total <= problem.time_budget_s + 1e-6,
        optimal=False,
        cpu_s=cpu_s,
        planner="fleet",
        message=message,
        edge_times_s=[float(t) for t in times],
    )


Solve = Callable[[RouteProblem], list[list[int]]]


def bus_planner(bus: Bus, vehicle: str, scenario: Scenario) -> Solve:
    """The coordinator's planner over the bus: ``route_planner/plan`` (DE), seeded from the
    scenario and a count of calls, the scenario's ``[route_planner]`` table."""
    calls = itertools.count(1)
    config = config_table(scenario.route_planner)

    def solve(problem: RouteProblem) -> list[list[int]]:
        seed = int(np.random.SeedSequence([scenario.seed, 15, next(calls)]).generate_state(1)[0])
        request = RouteRequest(problem=problem.to_dict(), planner="de", seed=seed, config=config)
        where, timeout_s = key(vehicle, "route_planner", "plan"), scenario.mission.planner_timeout_s
        reply = bus.ask(where, request, RouteReply, None, timeout_s)
        if problem.team:
            return [r.nodes if r.feasible else [] for r in reply.routes] if reply.routes else []
        return [reply.nodes if reply.feasible else []]

    return solve


@dataclass
class FleetMission:
    """One mission's coordinator, its scenario and the processes of its vehicles."""

    coordinator: Coordinator
    scenario: Scenario
    instances: dict[str, str] = field(default_factory=dict)
    """Vehicle -> the process instance that joined for it."""
    lost: list[str] = field(default_factory=list)
    back: list[str] = field(default_factory=list)
    """Vehicles counted lost that reported again (each time)."""


class FleetService:
    """The handlers and the watch of the vehicles' processes (module docstring)."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.lock = threading.RLock()
        self.missions: dict[str, FleetMission] = {}
        self.member_of: dict[str, str] = {}
        """Vehicle -> the mission it flies now."""
        self._timers: dict[tuple[str, str], threading.Timer] = {}

    def handlers(self) -> Handlers:
        return {
            topic: (handler, (QUERIES[(SERVICE, topic)][0],))
            for topic, handler in (
                ("join", self.join),
                ("route", self.route),
                ("report", self.report),
                ("clearance", self.clearance),
                ("summary", self.summary),
            )
        }

    @staticmethod
    def _vehicle(key_expr: str) -> str:
        parts = key_expr.split("/")
        if len(parts) < 4 or parts[1] in ("", "*"):
            raise InputError("key", key_expr, "must name the vehicle: auv/<vehicle>/fleet/<topic>")
        return parts[1]

    def _mission(self, vehicle: str) -> FleetMission:
        mission = self.member_of.get(vehicle)
        if mission is None or mission not in self.missions:
            raise InputError("vehicle", vehicle, "has not joined a fleet mission (fleet/join first)")
        return self.missions[mission]

    def join(self, request: Message, key_expr: str) -> Message:
        """fleet.join -> fleet.joined: the mission's coordinator, set up by its first vehicle."""
        vehicle, body = self._vehicle(key_expr), request.of(FleetJoin)
        with self.lock:
            fleet = self.missions.get(body.mission)
            if fleet is None:
                scenario = with_count(scenario_from_toml(body.scenario_toml, body.seed), body.vehicles)
                problem = route_problem_from_dict(body.problem)
                members = fleet_vehicles(scenario, problem)
                coordinator = Coordinator(
                    problem,
                    members,
                    bus_planner(self.bus, vehicle, scenario),
                    margins_for(scenario, problem, members),
                )
                fleet = FleetMission(coordinator, scenario)
                self.missions[body.mission] = fleet
            if vehicle not in fleet.coordinator.vehicles:
                names = ", ".join(fleet.coordinator.vehicles)
                raise InputError(
                    "vehicle", vehicle, f"is not one of mission {body.mission}'s fleet ({names})"
                )
            fleet.instances[vehicle] = body.instance
            self.member_of[vehicle] = body.mission
            return request.answer(
                FleetJoined(mission=body.mission, vehicles=list(fleet.coordinator.vehicles))
            )

    def route(self, request: Message, key_expr: str) -> Message:
        """route.request -> route.reply: the vehicle's route from the fleet's allocation."""
        vehicle = self._vehicle(key_expr)
        problem = route_problem_from_dict(request.of(RouteRequest).problem)
        started = time.process_time()
        with self.lock:
            c = self._mission(vehicle).coordinator
            if (problem.node_count, problem.edge_count) != (c.problem.node_count, c.problem.edge_count):
                shape = f"{problem.node_count} nodes, {problem.edge_count} edges"
                raise InputError("problem", shape, "is not the fleet mission's graph")
            nodes = c.route_request(vehicle, problem)
        reply = route_reply(
            problem, nodes, time.process_time() - started, "the fleet coordinator's allocation"
        )
        return request.answer(reply)

    def report(self, request: Message, key_expr: str) -> Message:
        """fleet.report -> fleet.answer (module docstring)."""
        vehicle, body = self._vehicle(key_expr), request.of(FleetReport)
        with self.lock:
            c = self._mission(vehicle).coordinator
            _check_graph(c, body.node, body.route, body.edge)
            if body.kind == "begin":
                return request.answer(FleetAnswer(go=c.may_start(vehicle)))
            if body.kind == "finished":
                c.finished(vehicle)
                return request.answer(FleetAnswer())
            if body.kind == "waypoint":
                if body.node is None or body.time_left_s is None:
                    raise InputError("node", body.node, "a waypoint report needs node and time_left_s")
                self._back(vehicle, body.node, body.time_left_s)
                return request.answer(
                    FleetAnswer(route=c.at_waypoint(vehicle, body.node, body.time_left_s, body.route))
                )
            if body.edge is None:
                raise InputError("edge", None, f"a {body.kind} report needs the edge")
            u, v = body.edge
            if body.kind == "flying":
                return request.answer(FleetAnswer(does_task=c.flying(vehicle, u, v, body.edge_time_s or 0.0)))
            c.edge_done(vehicle, u, v)
            return request.answer(FleetAnswer())

    def clearance(self, request: Message, key_expr: str) -> Message:
        """clearance.request -> clearance.reply (module docstring)."""
        vehicle, body = self._vehicle(key_expr), request.of(ClearanceRequest)
        points = np.asarray(body.points_m, dtype=float).reshape(-1, 3)
        offsets = np.asarray(body.offsets_s, dtype=float).reshape(-1)
        if len(points) != len(offsets) or not len(points):
            raise InputError(
                "offsets_s", len(offsets), f"must give one time for each of the {len(points)} points"
            )
        flown = None
        if body.flown_points_m is not None and body.flown_times_s is not None:
            flown = (
                np.asarray(body.flown_points_m, dtype=float).reshape(-1, 3),
                np.asarray(body.flown_times_s),
            )
        latest = np.inf if body.latest_s is None else body.latest_s
        with self.lock:
            c = self._mission(vehicle).coordinator
            _check_graph(c, None, [], body.edge)
            self._back(vehicle, body.edge[0], c.vehicles[vehicle].time_left_s)
            c.request_clearance(vehicle, body.ready_s, Piece(points, offsets), flown, latest)
            decided = c.decision(vehicle)
        if decided is None:
            return request.answer(ClearanceReply(decided=False))
        blocked = not np.isfinite(decided.depart_s)
        depart_s = body.ready_s if blocked else decided.depart_s
        aside_points, aside_times = (None, None) if decided.aside is None else decided.aside
        answer = ClearanceReply(
            decided=True,
            depart_s=depart_s,
            ignored=list(decided.ignored),
            blocked=blocked,
            aside_points_m=aside_points,
            aside_times_s=aside_times,
        )
        return request.answer(answer)

    def summary(self, request: Message, key_expr: str) -> Message:
        """fleet.query -> mission.summary: the mission's fleet record (module docstring)."""
        body = request.of(FleetQuery)
        with self.lock:
            fleet = self.missions.get(body.mission)
            if fleet is None:
                raise InputError("mission", body.mission, "is not a fleet mission of this service")
            return request.answer(MissionSummary(mission=body.mission, summary=fleet_record(fleet)))

    def _back(self, vehicle: str, node: int, time_left_s: float) -> None:
        """A vehicle counted lost that reports again (its link was cut, not its process) takes
        part again from ``node`` (:meth:`Coordinator.back`); the caller holds the lock."""
        fleet = self._mission(vehicle)
        if vehicle in fleet.lost and not fleet.coordinator.vehicles[vehicle].active:
            print(f"fleet: {vehicle} is back at waypoint {node}", file=sys.stderr)
            fleet.coordinator.back(vehicle, node, time_left_s)
            fleet.lost.remove(vehicle)
            fleet.back.append(vehicle)

    # -- the vehicles' processes --------------------------------------------------------------
    def on_member(self, sample: zenoh.Sample) -> None:
        """A vehicle process's token came or went: a vehicle whose process has been gone
        ``lost_after_s`` is lost (module docstring)."""
        parts = str(sample.key_expr).split("/")
        if len(parts) != 4:
            return
        vehicle, instance = parts[2], parts[3]
        with self.lock:
            mission = self.member_of.get(vehicle)
            fleet = self.missions.get(mission) if mission is not None else None
            if fleet is None or fleet.instances.get(vehicle) != instance:
                return
            timer = self._timers.pop((vehicle, instance), None)
            if timer is not None:
                timer.cancel()
            if sample.kind == zenoh.SampleKind.DELETE:
                self._arm(vehicle, instance, fleet.scenario.fleet.lost_after_s)

    def _arm(self, vehicle: str, instance: str, after_s: float) -> None:
        """Count ``vehicle`` lost ``after_s`` from now unless its token comes back (lock held)."""
        timer = threading.Timer(after_s, self._lose, (vehicle, instance, time.monotonic()))
        timer.daemon = True
        self._timers[(vehicle, instance)] = timer
        timer.start()

    def _lose(self, vehicle: str, instance: str, since_s: float) -> None:
        """The vehicle's token has been gone since ``since_s``: it is lost, unless this service's
        own router was gone meanwhile (every token goes with a router): then the count starts
        again, from when the router is back."""
        with self.lock:
            self._timers.pop((vehicle, instance), None)
            mission = self.member_of.get(vehicle)
            fleet = self.missions.get(mission) if mission is not None else None
            if fleet is None or not fleet.coordinator.vehicles[vehicle].active:
                return
            if self.bus.outage_since(since_s):
                self._arm(vehicle, instance, fleet.scenario.fleet.lost_after_s)
                return
            print(f"fleet: {vehicle} ({instance}) is lost: its tasks go to the others", file=sys.stderr)
            fleet.coordinator.lost(vehicle)
            fleet.lost.append(vehicle)

    def close(self) -> None:
        with self.lock:
            for timer in self._timers.values():
                timer.cancel()


def _check_graph(c: Coordinator, node: int | None, route: list[int], edge: list[int] | None) -> None:
    """A report's waypoints and edge are the mission's (else an error naming the field)."""
    n = c.problem.node_count
    if node is not None and not 0 <= node < n:
        raise InputError("node", node, f"must be a waypoint of the mission (0..{n - 1})")
    if any(not 0 <= k < n for k in route):
        raise InputError("route", route, f"must list waypoints of the mission (0..{n - 1})")
    if edge is not None and not c.has_edge(*edge):
        raise InputError("edge", edge, "is not an edge of the mission")


def fleet_record(fleet: FleetMission) -> dict[str, Any]:
    """The coordinator's record of the mission (:meth:`Coordinator.record`) and the vehicles
    lost, and lost and back."""
    return fleet.coordinator.record() | {"lost": list(fleet.lost), "back": list(fleet.back)}


def main(options: BusOptions, stop: threading.Event) -> int:
    """The service's life (docs/architecture.md): configure, declare (and watch the vehicles'
    processes), serve until ``stop``, drain, undeclare, close."""
    with Bus(options) as bus:
        service = FleetService(bus)
        watch = bus.session.liveliness().declare_subscriber(member_key("*"), service.on_member, history=True)
        with watch, bus.declared(SERVICE, service.handlers(), DRAIN_S, exclusive=True):
            stop.wait()
        service.close()
    return 0
