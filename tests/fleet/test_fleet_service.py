"""The fleet service's handlers in-process (no Zenoh): join, route, report, clearance, summary,
and bad requests answered with errors that name the field."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from test_coordinator import grid_problem

from auv_mission.common.bus import Bus
from auv_mission.common.fleet import own_problem, with_count
from auv_mission.common.messages import (
    ClearanceReply,
    ClearanceRequest,
    Error,
    FleetAnswer,
    FleetJoin,
    FleetJoined,
    FleetQuery,
    FleetReport,
    MissionSummary,
    RouteReply,
    RouteRequest,
    encode,
    message,
)
from auv_mission.common.scenario import Scenario
from auv_mission.common.scenario_reader import scenario_from_toml
from auv_mission.common.validation import InputError
from auv_mission.inprocess import planner_for
from auv_mission.services.fleet.service import FleetService

TOML = "[fleet]\ncount = 2\n"


def ask(service: FleetService, handler: str, vehicle: str, body: Any) -> Any:
    """The handler's reply body, as the bus would answer (an error reply: its ``Error``)."""
    handlers = service.handlers()
    fn, expect = handlers[handler]
    bus = Bus.__new__(Bus)  # only :meth:`Bus.answer`, which needs no session
    return bus.answer(encode(message(body, 0.0)), fn, expect, f"auv/{vehicle}/fleet/{handler}").body


@pytest.fixture
def service() -> FleetService:
    s = FleetService(bus=None)  # type: ignore[arg-type]  # the planner is replaced below
    problem = grid_problem()
    for vehicle in ("auv1", "auv2"):
        joined = ask(
            s, "join", vehicle, FleetJoin(mission="m", scenario_toml=TOML, problem=problem.to_dict())
        )
        assert isinstance(joined, FleetJoined)
        assert joined.vehicles == ["auv1", "auv2"]
    s.missions["m"].coordinator.solve = planner_for(Scenario(seed=3))
    return s


def route_request(vehicle: str) -> RouteRequest:
    problem = own_problem(with_count(Scenario(), 2), grid_problem(), vehicle)
    return RouteRequest(problem=problem.to_dict())


def test_the_first_route_request_allocates_the_team(service: FleetService) -> None:
    one = ask(service, "route", "auv1", route_request("auv1"))
    two = ask(service, "route", "auv2", route_request("auv2"))
    assert isinstance(one, RouteReply)
    assert isinstance(two, RouteReply)
    assert one.planner == two.planner == "fleet"
    assert one.feasible
    assert two.feasible
    assert service.missions["m"].coordinator.allocations == 1
    c = service.missions["m"].coordinator
    assert not c._tasks(one.nodes) & c._tasks(two.nodes)  # no task on both routes
    answer = ask(
        service, "report", "auv1", FleetReport(kind="waypoint", node=0, time_left_s=2000.0, route=one.nodes)
    )
    assert isinstance(answer, FleetAnswer)
    assert answer.route == one.nodes


def test_clearance_waits_for_every_vehicle_then_answers_in_turn(service: FleetService) -> None:
    path = np.array([[0.0, 0.0, 0.0], [400.0, 0.0, 0.0]])
    request = ClearanceRequest(edge=[0, 1], ready_s=0.0, points_m=path, offsets_s=np.array([0.0, 200.0]))
    first = ask(service, "clearance", "auv1", request)
    assert isinstance(first, ClearanceReply)
    assert not first.decided  # auv2 has not asked yet
    other = ClearanceRequest(
        edge=[0, 4],
        ready_s=0.0,
        points_m=np.array([[0.0, 0, 0], [0, 400.0, 0]]),
        offsets_s=np.array([0.0, 200.0]),
    )
    assert not ask(service, "clearance", "auv2", other).decided  # auv1 goes first (a tie: by name)
    decided = ask(service, "clearance", "auv1", request)
    assert decided.decided
    assert decided.depart_s == 0.0


def test_the_record_says_who_did_which_task(service: FleetService) -> None:
    route = ask(service, "route", "auv1", route_request("auv1")).nodes
    c = service.missions["m"].coordinator
    task = min(c._tasks(route))  # a task edge of auv1's route
    u, v = (int(x) for x in c.problem.edges[task])
    does = ask(service, "report", "auv1", FleetReport(kind="flying", edge=[u, v], edge_time_s=200.0))
    assert does.does_task
    ask(service, "report", "auv1", FleetReport(kind="edge-done", edge=[u, v]))
    ask(service, "report", "auv1", FleetReport(kind="finished"))
    record = ask(service, "summary", "auv1", FleetQuery(mission="m"))
    assert isinstance(record, MissionSummary)
    assert record.summary["tasks"] == {"auv1": [[u, v]], "auv2": []}
    assert record.summary["tasks_twice"] == []
    assert record.summary["weight"] == pytest.approx(float(c.problem.weights[task]))


def test_a_vehicle_counted_lost_that_reports_again_takes_part_again(service: FleetService) -> None:
    one = ask(service, "route", "auv1", route_request("auv1")).nodes
    two = ask(service, "route", "auv2", route_request("auv2")).nodes
    c = service.missions["m"].coordinator
    instance = service.missions["m"].instances["auv2"]
    service.bus = Outages(False)  # type: ignore[assignment]
    service._lose("auv2", instance, time.monotonic())
    assert not c.vehicles["auv2"].active
    assert c._tasks(two) <= c.free()  # its tasks are free for auv1
    taken = ask(
        service, "report", "auv1", FleetReport(kind="waypoint", node=0, time_left_s=2000.0, route=one)
    )
    assert c._tasks(two) & c._tasks(taken.route)  # auv1 takes some of them
    back = ask(service, "report", "auv2", FleetReport(kind="waypoint", node=0, time_left_s=2000.0, route=two))
    assert c.vehicles["auv2"].active
    assert back.route[:1] == [0]
    assert len(back.route) >= 2  # a route again
    assert not c._tasks(back.route) & c.owned("auv1")
    record = ask(service, "summary", "auv1", FleetQuery(mission="m")).summary
    assert record["lost"] == []
    assert record["back"] == ["auv2"]


@pytest.mark.parametrize(
    ("handler", "vehicle", "body", "field"),
    [
        ("route", "auv3", RouteRequest(problem=grid_problem().to_dict()), "vehicle"),  # never joined
        ("report", "auv1", FleetReport(kind="waypoint"), "node"),
        ("report", "auv1", FleetReport(kind="flying"), "edge"),
        ("summary", "auv1", FleetQuery(mission="other"), "mission"),
        (
            "clearance",
            "auv1",
            ClearanceRequest(edge=[0, 1], ready_s=0.0, points_m=np.zeros((3, 3)), offsets_s=np.zeros(2)),
            "offsets_s",
        ),
        (
            "join",
            "auv9",
            FleetJoin(mission="m", scenario_toml=TOML, problem=grid_problem().to_dict()),
            "vehicle",
        ),
    ],
)
def test_bad_requests_get_an_error_naming_the_field(
    service: FleetService, handler: str, vehicle: str, body: Any, field: str
) -> None:
    answer = ask(service, handler, vehicle, body)
    assert isinstance(answer, Error)
    assert answer.field == field


def test_run_vehicles_sets_the_count_unless_the_scenario_names_the_fleet() -> None:
    assert with_count(Scenario(), 3).fleet.names() == ["auv1", "auv2", "auv3"]
    assert with_count(Scenario(), None) == Scenario()
    with pytest.raises(InputError, match="vehicles = 0"):
        with_count(Scenario(), 0)
    named = scenario_from_toml('[[fleet.vehicles]]\nname = "a"\n[[fleet.vehicles]]\nname = "b"\n')
    with pytest.raises(InputError, match="name the fleet already"):
        with_count(named, 3)


@dataclass
class Outages:
    """What the fleet service asks its bus of the router: whether it was gone since a time."""

    gone: bool

    def outage_since(self, since_s: float) -> bool:
        return self.gone


def test_a_vehicle_whose_token_went_with_the_fleets_own_router_is_not_lost(service: FleetService) -> None:
    """Every token goes with a router that dies: the count starts again once it is back."""
    c = service.missions["m"].coordinator
    instance = service.missions["m"].instances["auv2"]
    service.bus = Outages(True)  # type: ignore[assignment]
    try:
        service._lose("auv2", instance, time.monotonic())
        assert c.vehicles["auv2"].active
        assert ("auv2", instance) in service._timers  # counted again from now
    finally:
        service.close()
