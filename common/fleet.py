"""A fleet's vehicles from a scenario (issue 15): what the vehicle and the fleet services both need.

``[fleet]`` names the vehicles (``count``, or ``[[fleet.vehicles]]`` with a start and goal each);
each flies the mission's route problem from its own start to its own goal, planning for the time
left less the fleet's reserve (:meth:`auv_mission.common.scenario.FleetConfig.reserve`).
"""

from __future__ import annotations

import dataclasses

from auv_mission.common.route_problem import FleetVehicle, RouteProblem
from auv_mission.common.scenario import Scenario
from auv_mission.common.validation import InputError


def with_count(scenario: Scenario, vehicles: int | None) -> Scenario:
    """``scenario`` flown by ``vehicles`` vehicles (``auv-mission run --vehicles N``: ``[fleet]``
    ``count``); ``None`` leaves it as it is. Refused where ``[[fleet.vehicles]]`` names them."""
    if vehicles is None or (vehicles == scenario.fleet.count and not scenario.fleet.vehicles):
        return scenario
    if scenario.fleet.vehicles:
        problem = "the scenario's [[fleet.vehicles]] name the fleet already"
        raise InputError("vehicles", vehicles, problem)
    if not 1 <= vehicles <= 64:
        raise InputError("vehicles", vehicles, "must be between 1 and 64")
    return dataclasses.replace(scenario, fleet=dataclasses.replace(scenario.fleet, count=vehicles))


def is_fleet(scenario: Scenario) -> bool:
    """Whether the scenario is flown by more than one vehicle, or names its vehicles."""
    return len(scenario.fleet.names()) > 1 or bool(scenario.fleet.vehicles)


def fleet_vehicles(scenario: Scenario, problem: RouteProblem) -> list[FleetVehicle]:
    """The fleet of ``scenario`` on the mission's ``problem``: names, starts and goals (the
    mission's unless given), each with the time a route may take."""
    plannable = scenario.mission.time_budget_s * (1.0 - scenario.fleet.reserve(scenario.mission))
    specs = {v.name: v for v in scenario.fleet.vehicles}
    out = []
    for name in scenario.fleet.names():
        spec = specs.get(name)
        start = problem.start if spec is None or spec.start is None else spec.start
        goal = problem.goal if spec is None or spec.goal is None else spec.goal
        out.append(FleetVehicle(name, start, goal, plannable))
    return out


def own_problem(scenario: Scenario, problem: RouteProblem, vehicle: str) -> RouteProblem:
    """The mission's ``problem`` as ``vehicle`` of the fleet flies it (its start and goal)."""
    for member in fleet_vehicles(scenario, problem):
        if member.name == vehicle:
            return dataclasses.replace(problem, start=member.start, goal=member.goal)
    raise InputError("vehicle", vehicle, f"is not one of the fleet ({', '.join(scenario.fleet.names())})")
