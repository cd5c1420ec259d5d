"""The mission without the bus: the same :class:`auv_mission.services.vehicle.mission.Mission`, with the world
and the planners called in this process. For tests, benchmarks (the reference the bus is measured
against) and studies that need no recording.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np

from auv_mission.common.bus import Handler
from auv_mission.common.fleet import fleet_vehicles, own_problem
from auv_mission.common.messages import (
    B,
    Body,
    Error,
    PathReply,
    PathRequest,
    RouteReply,
    RouteRequest,
    SonarContacts,
    SonarPing,
    message,
)
from auv_mission.common.route_problem import RouteProblem, route_problem_from_dict
from auv_mission.common.scenario import Scenario
from auv_mission.services.fleet.coordinator import Coordinator
from auv_mission.services.fleet.deconflict import Piece, margins_for
from auv_mission.services.fleet.separation import measured
from auv_mission.services.fleet.service import route_reply
from auv_mission.services.path_planner.service import PathPlannerService
from auv_mission.services.route_planner.planner import plan_route
from auv_mission.services.route_planner.service import RoutePlannerService
from auv_mission.services.vehicle.flight import Terrain
from auv_mission.services.vehicle.mission import Cleared, Leg, Mission, Planners
from auv_mission.services.vehicle.requests import MissionSetup
from auv_mission.services.world.model import World, build_world
from auv_mission.services.world.service import WorldService

VEHICLE = "inprocess"


class InProcessPlanners:
    """:class:`~auv_mission.services.vehicle.mission.Planners` calling the services' handlers in-process.

    The same request and reply bodies as over the bus (``route.request`` -> ``route.reply``, ...),
    answered by the same code (:class:`RoutePlannerService`, :class:`PathPlannerService` and
    :class:`WorldService`'s sonar, with ``world`` put in as the vehicle's), without encoding them.
    An error reply raises :class:`RuntimeError`, as a bus query would.
    """

    def __init__(self, world: World) -> None:
        self.world_service = WorldService()
        self.world_service.put(VEHICLE, world)
        self.route_service = RoutePlannerService()
        self.path_service = PathPlannerService()

    def route(self, request: RouteRequest, time_s: float) -> Future[RouteReply]:
        return _done(
            lambda: _call(self.route_service.plan, request, RouteReply, time_s, "route_planner/plan")
        )

    def path(self, request: PathRequest, time_s: float) -> Future[PathReply]:
        return _done(lambda: _call(self.path_service.plan, request, PathReply, time_s, "path_planner/plan"))

    def sonar(self, position_m: list[float], time_s: float) -> SonarContacts:
        ping = SonarPing(position_m=position_m)
        return _call(self.world_service.sonar, ping, SonarContacts, time_s, "world/sonar")


def _call(handler: Handler, request: Body, reply: type[B], time_s: float, topic: str) -> B:
    """The handler's answer to ``request`` as ``reply``; an error reply raises, as over the bus."""
    answer = handler(message(request, time_s), f"auv/{VEHICLE}/{topic}")
    if isinstance(answer.body, Error):
        raise RuntimeError(answer.body.error)
    return answer.of(reply)


def _done(compute: Callable[[], B]) -> Future[B]:
    """A future already holding ``compute()``'s value, or the exception it raised."""
    future: Future[B] = Future()
    try:
        future.set_result(compute())
    except Exception as exc:
        future.set_exception(exc)
    return future


def setup_of(world: World) -> MissionSetup:
    """What the vehicle service asks the world for, taken from ``world`` directly."""
    terrain = Terrain(
        world.currents,
        world.seamap.navigable,
        world.seamap.cell_m,
        world.obstacles.centers_m,
        world.obstacles.radii_m,
        world.obstacles.appear_time_s,
        world.seamap.seabed_m,
    )
    return MissionSetup(
        scenario=world.scenario,
        problem=world.route_problem(),
        land=[ring for level, ring in world.coastline.to_local(world.frame) if level == 1],
        size_m=(world.frame.width_m, world.frame.height_m),
        currents_known=world.currents_known.to_dict(),
        terrain=terrain,
        navigable=world.seamap.navigable,
        cell_m=world.seamap.cell_m,
        seabed_m=world.seamap.seabed_m,
    )


def fly_in_process(scenario: Scenario, emit: Any = None) -> dict[str, Any]:
    """One whole mission in this process; returns the summary (as the vehicle service's)."""
    world = build_world(scenario)
    mission = Mission(setup_of(world), InProcessPlanners(world))
    if emit is not None:
        mission.emit = emit
    return mission.run()


class CoordinatorLink:
    """One vehicle's link to an in-process :class:`Coordinator`: its route requests (as the route
    planner's, :class:`~auv_mission.services.vehicle.mission.Planners`) and its waypoints, edges and
    end (:class:`~auv_mission.services.vehicle.mission.FleetLink`), one call at a time."""

    def __init__(self, coordinator: Coordinator, name: str, lock: threading.Condition) -> None:
        self.coordinator, self.name, self.lock = coordinator, name, lock

    def route(self, request: RouteRequest) -> RouteReply:
        """The coordinator's route, answered as the fleet service answers it."""
        problem = route_problem_from_dict(request.problem)
        started = time.process_time()
        with self.lock:
            nodes = self.coordinator.route_request(self.name, problem)
        return route_reply(
            problem, nodes, time.process_time() - started, "the fleet coordinator's allocation"
        )

    def begin(self) -> None:
        with self.lock:
            while not self.coordinator.may_start(self.name):
                self.lock.wait()

    def at_waypoint(self, node: int, time_left_s: float, route: list[int]) -> list[int]:
        with self.lock:
            return self.coordinator.at_waypoint(self.name, node, time_left_s, route)

    def flying(self, u: int, v: int, edge_time_s: float) -> bool:
        with self.lock:
            return self.coordinator.flying(self.name, u, v, edge_time_s)

    def clearance(
        self, u: int, v: int, ready_s: float, piece: Leg, flown: Leg | None, latest_s: float
    ) -> Cleared:
        """Ask, then wait (the lock released) until the coordinator has decided this vehicle's
        departure: each decision comes when some vehicle asks or leaves."""
        with self.lock:
            self.coordinator.request_clearance(self.name, ready_s, Piece(*piece), flown, latest_s)
            self.lock.notify_all()
            while (decided := self.coordinator.decision(self.name)) is None:
                self.lock.wait()
        return decided.depart_s, list(decided.ignored), decided.aside

    def edge_done(self, u: int, v: int) -> None:
        with self.lock:
            self.coordinator.edge_done(self.name, u, v)

    def finished(self) -> None:
        with self.lock:
            self.coordinator.finished(self.name)
            self.lock.notify_all()


class FleetPlanners(InProcessPlanners):
    """:class:`InProcessPlanners` of one vehicle of a fleet: its routes come from the coordinator."""

    def __init__(self, world: World, link: CoordinatorLink) -> None:
        super().__init__(world)
        self.link = link

    def route(self, request: RouteRequest, time_s: float) -> Future[RouteReply]:
        return _done(lambda: self.link.route(request))


def planner_for(scenario: Scenario) -> Callable[[RouteProblem], list[list[int]]]:
    """The coordinator's planner (:data:`~auv_mission.services.fleet.coordinator.Solve`): team DE
    for a team problem, DE for one vehicle, seeded from the scenario and a count of calls."""
    calls = itertools.count(1)

    def solve(problem: RouteProblem) -> list[list[int]]:
        seed = np.random.SeedSequence([scenario.seed, 15, next(calls)]).generate_state(1)[0]
        result = plan_route(problem, "de", np.random.default_rng(int(seed)), scenario.route_planner)
        if problem.team:
            return [r.nodes if r.feasible else [] for r in result.routes] if result.routes else []
        return [result.nodes if result.feasible else []]

    return solve


def fly_fleet_in_process(
    scenario: Scenario, wrap: Callable[[FleetPlanners], Planners] | None = None
) -> dict[str, Any]:
    """A whole fleet mission in this process, one thread per vehicle (``[fleet]``): each vehicle's
    summary under ``vehicles``, the ``fleet`` list of ``summary.json`` and the coordinator's
    record of which vehicle did each task (``done_by``). ``wrap``: each vehicle's planners
    wrapped (tests: fixed CPU times)."""
    worlds = {name: build_world(scenario) for name in scenario.fleet.names()}
    problem = next(iter(worlds.values())).route_problem()
    fleet = fleet_vehicles(scenario, problem)
    coordinator = Coordinator(problem, fleet, planner_for(scenario), margins_for(scenario, problem, fleet))
    lock = threading.Condition()
    summaries: dict[str, dict[str, Any]] = {}
    missions: dict[str, Mission] = {}
    states: dict[str, list[tuple[float, list[float]]]] = {v.name: [] for v in fleet}
    for vehicle in fleet:
        link = CoordinatorLink(coordinator, vehicle.name, lock)
        setup = setup_of(worlds[vehicle.name])
        setup = dataclasses.replace(setup, problem=own_problem(scenario, setup.problem, vehicle.name))
        planners: Planners = FleetPlanners(worlds[vehicle.name], link)
        if wrap is not None:
            planners = wrap(FleetPlanners(worlds[vehicle.name], link))
        missions[vehicle.name] = Mission(setup, planners, fleet=link)
        missions[vehicle.name].state = _logger(states[vehicle.name])

    def fly(name: str) -> None:
        try:
            summaries[name] = missions[name].run()
        finally:  # a mission that raised leaves the fleet too: no one waits for it
            CoordinatorLink(coordinator, name, lock).finished()

    threads = [threading.Thread(target=fly, args=(name,), name=f"fleet-{name}") for name in missions]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    ends = np.array([problem.nodes_m[n] for v in fleet for n in (v.start, v.goal)])
    return fleet_summary(summaries, coordinator) | {
        "holds": coordinator.hold_totals(),
        "separation": measured(states, scenario.fleet.separation_m, scenario.mission.state_period_s, ends),
    }


def _logger(log: list[tuple[float, list[float]]]) -> Callable[[float, Any, Any, float], None]:
    """A mission's ``state`` callback that keeps ``(time_s, position_m)``."""

    def keep(time_s: float, position_m: Any, edge: Any, remaining_s: float) -> None:
        log.append((time_s, [float(x) for x in position_m]))

    return keep


def fleet_summary(summaries: dict[str, dict[str, Any]], coordinator: Coordinator) -> dict[str, Any]:
    """``summary.json``'s ``fleet`` list (per vehicle ``vehicle``, ``success``, ``remaining_s``,
    ``tasks``: the task edges it completed) with the vehicles' summaries and the team's totals
    (:meth:`Coordinator.record`): ``weight`` is that of the edges the fleet flew, each once (the
    team objective: a task edge counts only if its task was done)."""
    record = coordinator.record()
    rows = [
        {
            "vehicle": name,
            "success": summary["success"],
            "remaining_s": summary["remaining_s"],
            "tasks": record["tasks"][name],
        }
        for name, summary in summaries.items()
    ]
    return {
        "success": all(r["success"] for r in rows),
        "tasks_done": len(coordinator.done),
        "weight": record["weight"],
        "allocations": record["allocations"],
        "tasks_twice": record["tasks_twice"],
        "fleet": rows,
        "vehicles": summaries,
        "done_by": record["done_by"],
    }
