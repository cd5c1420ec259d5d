"""The vehicle on the bus: ``auv/<vehicle>/vehicle/start`` starts a mission; it then publishes
its state, every mission event and the summary.

A ``mission.start`` request carries the scenario (TOML text; empty for the paper's defaults) and
optionally a seed and a mission id. The vehicle answers ``mission.started`` at once and flies the
mission in a thread of its own (one at a time: a second start while one flies is an error reply):
it asks the world to build the scenario's world, takes the map, the current estimate, the graph
and the truth its simulator flies through, and runs
:class:`auv_mission.services.vehicle.mission.Mission` with the planners reached over the bus
(queries with one deadline each, sent again while nobody answers; paths planned ahead in a
second thread). Events go to ``vehicle/events``, states to ``vehicle/state`` and the summary
to ``vehicle/summary``; a mission that cannot go on ends with outcome ``"error"`` and the reason.
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import threading
import time
import traceback
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.bus import DRAIN_S, QUERIES, Bus, BusOptions, Handlers, RemoteError, key
from auv_mission.common.fleet import is_fleet, own_problem, with_count
from auv_mission.common.link import Outage, link_detail
from auv_mission.common.messages import (
    B,
    Body,
    ClearanceReply,
    ClearanceRequest,
    Empty,
    FleetAnswer,
    FleetJoin,
    FleetJoined,
    FleetReport,
    Message,
    MissionEvent,
    MissionStart,
    MissionStarted,
    MissionSummary,
    PathReply,
    PathRequest,
    RouteReply,
    RouteRequest,
    SonarContacts,
    SonarPing,
    VehicleState,
    WorldCurrents,
    WorldGraph,
    WorldLoad,
    WorldLoaded,
    WorldMap,
    WorldTruth,
    message,
)
from auv_mission.common.path_problem import currents_from_dict
from auv_mission.common.route_problem import route_problem_from_dict
from auv_mission.common.scenario import Scenario
from auv_mission.common.scenario_reader import scenario_from_toml
from auv_mission.common.validation import InputError
from auv_mission.services.vehicle.flight import Terrain
from auv_mission.services.vehicle.mission import Cleared, Leg, Mission
from auv_mission.services.vehicle.requests import MissionSetup

SERVICE = "vehicle"


class BusPlanners:
    """:class:`auv_mission.services.vehicle.mission.Planners` over the bus for one vehicle (a
    fleet's vehicle asks the fleet service for its routes, ``fleet/route``)."""

    def __init__(
        self, bus: Bus, vehicle: str, timeout_s: float, mission: str, world: WorldLoad, in_fleet: bool = False
    ) -> None:
        self.bus, self.vehicle, self.timeout_s, self.mission = bus, vehicle, timeout_s, mission
        self.world = world
        """How the mission's world was loaded: loaded again if the world service lost it."""
        self.routes: tuple[str, str] = ("fleet", "route") if in_fleet else ("route_planner", "plan")
        self.pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="planner-query")

    def _ask(self, service: str, topic: str, request: Body, reply: type[B], time_s: float) -> B:
        return self.bus.ask(key(self.vehicle, service, topic), request, reply, time_s, self.timeout_s)

    def route(self, request: RouteRequest, time_s: float) -> Future[RouteReply]:
        service, topic = self.routes
        return self.pool.submit(self._ask, service, topic, request, RouteReply, time_s)

    def path(self, request: PathRequest, time_s: float) -> Future[PathReply]:
        return self.pool.submit(self._ask, "path_planner", "plan", request, PathReply, time_s)

    def sonar(self, position_m: list[float], time_s: float) -> SonarContacts:
        """A ping; a world service restarted since (it holds no world) gets the mission's world
        loaded again (the same scenario and seed build the same world), then the ping again."""
        ping = SonarPing(position_m=position_m)
        try:
            return self._ask("world", "sonar", ping, SonarContacts, time_s)
        except RemoteError as exc:
            if exc.body.get("field") != "vehicle" or "no world loaded" not in str(exc):
                raise
            print(
                f"vehicle {self.vehicle}: the world service lost its world; loading it again", file=sys.stderr
            )
            self._ask("world", "load", self.world, WorldLoaded, time_s)
            return self._ask("world", "sonar", ping, SonarContacts, time_s)

    def close(self) -> None:
        """Cancel the queries not started; wait for those under way (each has its deadline)."""
        self.pool.shutdown(wait=True, cancel_futures=True)


class BusFleetLink:
    """:class:`auv_mission.services.vehicle.mission.FleetLink` over the bus: the vehicle's
    reports and clearance requests to the fleet service (``auv/<vehicle>/fleet/*``)."""

    POLL_S = (0.02, 0.5)
    """A clearance not yet decided is asked again after a pause growing from the first to the
    second (the other vehicles are still on their way to their next waypoints)."""

    def __init__(self, bus: Bus, vehicle: str, timeout_s: float) -> None:
        self.bus, self.vehicle, self.timeout_s = bus, vehicle, timeout_s
        self.over = False

    def _report(self, body: FleetReport) -> FleetAnswer:
        return self.bus.ask(key(self.vehicle, "fleet", "report"), body, FleetAnswer, None, self.timeout_s)

    def begin(self) -> None:
        pause = self.POLL_S[0]
        while not self._report(FleetReport(kind="begin")).go:
            time.sleep(pause)
            pause = min(2.0 * pause, self.POLL_S[1])

    def at_waypoint(self, node: int, time_left_s: float, route: list[int]) -> list[int]:
        return self._report(
            FleetReport(kind="waypoint", node=node, time_left_s=time_left_s, route=route)
        ).route

    def flying(self, u: int, v: int, edge_time_s: float) -> bool:
        return self._report(FleetReport(kind="flying", edge=[u, v], edge_time_s=edge_time_s)).does_task

    def edge_done(self, u: int, v: int) -> None:
        self._report(FleetReport(kind="edge-done", edge=[u, v]))

    def finished(self) -> None:
        if not self.over:
            self.over = True
            self._report(FleetReport(kind="finished"))

    def clearance(
        self, u: int, v: int, ready_s: float, piece: Leg, flown: Leg | None, latest_s: float
    ) -> Cleared:
        request = ClearanceRequest(
            edge=[u, v],
            ready_s=ready_s,
            points_m=piece[0],
            offsets_s=piece[1],
            flown_points_m=None if flown is None else flown[0],
            flown_times_s=None if flown is None else flown[1],
            latest_s=None if not np.isfinite(latest_s) else latest_s,
        )
        where, pause = key(self.vehicle, "fleet", "clearance"), self.POLL_S[0]
        while not (reply := self.bus.ask(where, request, ClearanceReply, ready_s, self.timeout_s)).decided:
            time.sleep(pause)
            pause = min(2.0 * pause, self.POLL_S[1])
        aside = None
        if reply.aside_points_m is not None and reply.aside_times_s is not None:
            aside = (
                np.asarray(reply.aside_points_m, dtype=float).reshape(-1, 3),
                np.asarray(reply.aside_times_s),
            )
        return (np.inf if reply.blocked else reply.depart_s), reply.ignored, aside


def mission_setup(bus: Bus, vehicle: str, scenario_toml: str, scenario: Scenario) -> MissionSetup:
    """Ask the world for the scenario's world and what the vehicle may know of it (and the truth)."""

    def ask(topic: str, request: Body, reply: type[B]) -> B:
        return bus.ask(key(vehicle, "world", topic), request, reply, 0.0, scenario.mission.planner_timeout_s)

    ask("load", WorldLoad(scenario_toml=scenario_toml, seed=scenario.seed), WorldLoaded)
    world_map = ask("map", Empty(), WorldMap)
    currents, graph = ask("currents", Empty(), WorldCurrents), ask("graph", Empty(), WorldGraph)
    truth = ask("truth", Empty(), WorldTruth)
    terrain = Terrain(
        currents=currents_from_dict(truth.currents),
        navigable=np.asarray(truth.navigable, dtype=bool),
        cell_m=truth.cell_m,
        obstacle_centers_m=np.asarray(truth.obstacle_centers_m, dtype=np.float64),
        obstacle_radii_m=np.asarray(truth.obstacle_radii_m, dtype=np.float64),
        obstacle_appear_s=np.asarray(truth.obstacle_appear_s, dtype=np.float64),
        seabed_m=None if truth.seabed_m is None else np.asarray(truth.seabed_m, dtype=np.float32),
    )
    land: list[NDArray[np.float64]] = [np.asarray(r, dtype=np.float64) for r in world_map.land]
    return MissionSetup(
        scenario=scenario,
        problem=route_problem_from_dict(graph.problem),
        land=land,
        size_m=(world_map.width_m, world_map.height_m),
        currents_known=currents.currents,
        terrain=terrain,
        navigable=None if world_map.navigable is None else np.asarray(world_map.navigable, dtype=bool),
        cell_m=world_map.cell_m,
        seabed_m=None if world_map.seabed_m is None else np.asarray(world_map.seabed_m, dtype=np.float32),
    )


@dataclass(frozen=True)
class Flying:
    """A mission in flight: its thread and the event that stops it."""

    thread: threading.Thread
    stop: threading.Event


class VehicleService:
    """The ``start`` handler and the mission threads (module docstring)."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.lock = threading.Lock()
        self.flying: dict[str, Flying] = {}

    def handlers(self) -> Handlers:
        """The service's one topic, ``start``, and the request type it accepts."""
        return {"start": (self.start, (QUERIES[(SERVICE, "start")][0],))}

    def stop_missions(self, timeout_s: float) -> bool:
        """Stop every mission in flight and join its thread (each ends ``"stopped"`` and publishes
        its summary); ``False``, and said on stderr, if one did not end within ``timeout_s``."""
        with self.lock:
            flying = list(self.flying.items())
        for _, mission in flying:
            mission.stop.set()
        deadline = time.monotonic() + timeout_s
        stuck = []
        for vehicle, mission in flying:
            mission.thread.join(max(deadline - time.monotonic(), 0.0))
            if mission.thread.is_alive():
                stuck.append(vehicle)
        if stuck:
            print(f"vehicle: missions of {', '.join(stuck)} run on after {timeout_s:g} s", file=sys.stderr)
        return not stuck

    def start(self, request: Message, key_expr: str) -> Message:
        """mission.start -> mission.started; the mission flies in a thread."""
        vehicle = key_expr.split("/")[1] if key_expr.count("/") >= 3 else self.bus.options.vehicle
        body = request.of(MissionStart)
        text = body.scenario_toml
        scenario = with_count(scenario_from_toml(text, body.seed), body.vehicles)
        if is_fleet(scenario) and vehicle not in scenario.fleet.names():
            names = ", ".join(scenario.fleet.names())
            raise InputError("vehicle", vehicle, f"is not one of the scenario's fleet ({names})")
        mission = body.mission or f"{scenario.name}-{scenario.seed}-{int(time.time())}"
        with self.lock:
            running = self.flying.get(vehicle)
            if running is not None and running.thread.is_alive():
                raise InputError("vehicle", vehicle, "is flying a mission already")
            stop = threading.Event()
            # Joined by stop_missions; a daemon only so that a mission stuck past that deadline
            # cannot keep a stopping process alive.
            thread = threading.Thread(
                target=self.fly,
                args=(vehicle, text, scenario, mission, stop, body.vehicles),
                name=f"mission-{vehicle}",
                daemon=True,
            )
            self.flying[vehicle] = Flying(thread, stop)
            thread.start()
        return request.answer(MissionStarted(mission=mission))

    def fly(
        self,
        vehicle: str,
        text: str,
        scenario: Scenario,
        mission: str,
        stop: threading.Event,
        vehicles: int | None = None,
    ) -> None:
        """Run one mission and publish it (module docstring) until it ends or ``stop``; never raises.
        A fleet's vehicle (``vehicles`` sets the fleet's count) joins the fleet service first and
        flies from its own start to its own goal."""
        events, states = key(vehicle, "vehicle", "events"), key(vehicle, "vehicle", "state")

        def emit(kind: str, time_s: float, detail: dict[str, Any]) -> None:
            self.bus.publish(events, message(MissionEvent(kind=kind, mission=mission, detail=detail), time_s))

        def state(
            time_s: float, position: NDArray[np.float64], edge: tuple[int, int], remaining_s: float
        ) -> None:
            body = VehicleState(
                position_m=position.tolist(), edge=list(edge), remaining_s=remaining_s, mission=mission
            )
            self.bus.publish(states, message(body, time_s))

        world = WorldLoad(scenario_toml=text, seed=scenario.seed)
        timeout_s, in_fleet = scenario.mission.planner_timeout_s, is_fleet(scenario)
        planners = BusPlanners(self.bus, vehicle, timeout_s, mission, world, in_fleet)
        link = BusFleetLink(self.bus, vehicle, timeout_s) if in_fleet else None
        started = time.perf_counter()
        flown: Mission | None = None

        def relinked(outage: Outage) -> None:
            """The router was gone: say for how long and what was held (the recording's gap)."""
            at_s = flown.clock_s if flown is not None else 0.0
            print(f"vehicle {vehicle}: the router was gone {outage.gap_s:.1f} s; flying on", file=sys.stderr)
            emit("link", at_s, link_detail(outage))

        unlisten = self.bus.on_outage(relinked)
        try:
            setup = mission_setup(self.bus, vehicle, text, scenario)
            if link is not None:
                join = FleetJoin(
                    mission=mission,
                    scenario_toml=text,
                    seed=scenario.seed,
                    vehicles=vehicles,
                    problem=setup.problem.to_dict(),
                    instance=self.bus.instance,
                )
                self.bus.ask(key(vehicle, "fleet", "join"), join, FleetJoined, 0.0, timeout_s)
                setup = dataclasses.replace(setup, problem=own_problem(scenario, setup.problem, vehicle))
            flown = Mission(setup, planners, emit, state, stop=stop, fleet=link)
            summary = flown.run()
        except Exception as exc:  # the mission ends; the service keeps serving
            traceback.print_exc()
            at_s = flown.clock_s if flown is not None else 0.0
            emit("fault", at_s, {"error": f"{type(exc).__name__}: {exc}"})
            error = f"{type(exc).__name__}: {exc}"
            summary = {"success": False, "outcome": "error", "error": error, "end_time_s": at_s}
            if link is not None:  # the others stop waiting for it
                with contextlib.suppress(Exception):
                    link.finished()
        finally:
            planners.close()
            unlisten()
        summary["mission"] = mission
        summary["wall_s"] = time.perf_counter() - started
        self.bus.publish(
            key(vehicle, "vehicle", "summary"),
            message(MissionSummary(mission=mission, summary=summary), summary.get("end_time_s")),
        )


def main(options: BusOptions, stop: threading.Event, only: bool = False) -> int:
    """The service's life (docs/architecture.md): configure, declare, serve until ``stop``, drain
    (every mission in flight stops and publishes its summary), undeclare, close. ``only``: serve
    ``options.vehicle`` alone (``auv/<vehicle>/vehicle/start``: one process per vehicle of a
    fleet, announced by its token ``auv/@fleet/<vehicle>/<instance>``), else every vehicle."""
    with Bus(options) as bus:
        service = VehicleService(bus)  # configure
        vehicle = options.vehicle if only else "*"
        with bus.declared(SERVICE, service.handlers(), exclusive=True, vehicle=vehicle):  # declare, announce
            stop.wait()  # active
        service.stop_missions(DRAIN_S)  # drain: the missions end while their session is still open
    return 0
