"""The mission without the bus: the same :class:`auv_mission.services.vehicle.mission.Mission`, with the world
and the planners called in this process. For tests, benchmarks (the reference the bus is measured
against) and studies that need no recording.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from auv_mission.common.bus import Handler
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
from auv_mission.common.scenario import Scenario
from auv_mission.services.path_planner.service import PathPlannerService
from auv_mission.services.route_planner.service import RoutePlannerService
from auv_mission.services.vehicle.flight import Terrain
from auv_mission.services.vehicle.mission import Mission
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
    )


def fly_in_process(scenario: Scenario, emit: Any = None) -> dict[str, Any]:
    """One whole mission in this process; returns the summary (as the vehicle service's)."""
    world = build_world(scenario)
    mission = Mission(setup_of(world), InProcessPlanners(world))
    if emit is not None:
        mission.emit = emit
    return mission.run()
