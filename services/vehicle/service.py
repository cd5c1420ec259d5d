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
from auv_mission.common.messages import (
    B,
    Body,
    Empty,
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
from auv_mission.services.vehicle.mission import Mission
from auv_mission.services.vehicle.requests import MissionSetup

SERVICE = "vehicle"


class BusPlanners:
    """:class:`auv_mission.services.vehicle.mission.Planners` over the bus for one vehicle."""

    def __init__(self, bus: Bus, vehicle: str, timeout_s: float, mission: str, world: WorldLoad) -> None:
        self.bus, self.vehicle, self.timeout_s, self.mission = bus, vehicle, timeout_s, mission
        self.world = world
        """How the mission's world was loaded: loaded again if the world service lost it."""
        self.pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="planner-query")

    def _ask(self, service: str, topic: str, request: Body, reply: type[B], time_s: float) -> B:
        return self.bus.ask(key(self.vehicle, service, topic), request, reply, time_s, self.timeout_s)

    def route(self, request: RouteRequest, time_s: float) -> Future[RouteReply]:
        return self.pool.submit(self._ask, "route_planner", "plan", request, RouteReply, time_s)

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
        scenario = scenario_from_toml(text, body.seed)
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
                args=(vehicle, text, scenario, mission, stop),
                name=f"mission-{vehicle}",
                daemon=True,
            )
            self.flying[vehicle] = Flying(thread, stop)
            thread.start()
        return request.answer(MissionStarted(mission=mission))

    def fly(self, vehicle: str, text: str, scenario: Scenario, mission: str, stop: threading.Event) -> None:
        """Run one mission and publish it (module docstring) until it ends or ``stop``; never raises."""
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
        planners = BusPlanners(self.bus, vehicle, scenario.mission.planner_timeout_s, mission, world)
        started = time.perf_counter()
        flown: Mission | None = None
        try:
            setup = mission_setup(self.bus, vehicle, text, scenario)
            flown = Mission(setup, planners, emit, state, stop=stop)
            summary = flown.run()
        except Exception as exc:  # the mission ends; the service keeps serving
            traceback.print_exc()
            at_s = flown.clock_s if flown is not None else 0.0
            emit("fault", at_s, {"error": f"{type(exc).__name__}: {exc}"})
            error = f"{type(exc).__name__}: {exc}"
            summary = {"success": False, "outcome": "error", "error": error, "end_time_s": at_s}
        finally:
            planners.close()
        summary["mission"] = mission
        summary["wall_s"] = time.perf_counter() - started
        self.bus.publish(
            key(vehicle, "vehicle", "summary"),
            message(MissionSummary(mission=mission, summary=summary), summary.get("end_time_s")),
        )


def main(options: BusOptions, stop: threading.Event) -> int:
    """The service's life (docs/architecture.md): configure, declare, serve until ``stop``, drain
    (every mission in flight stops and publishes its summary), undeclare, close."""
    with Bus(options) as bus:
        service = VehicleService(bus)  # configure
        with bus.declared(SERVICE, service.handlers(), exclusive=True):  # declare ``start``, then announce
            stop.wait()  # active
        service.stop_missions(DRAIN_S)  # drain: the missions end while their session is still open
    return 0
