"""The fleet coordinator (pure): allocation, ownership, re-allocation when a vehicle is lost."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np

from auv_mission.common.route_problem import FleetVehicle, RouteProblem, route_problem_from_dict
from auv_mission.common.scenario import FleetConfig, Scenario
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.inprocess import fly_fleet_in_process, planner_for
from auv_mission.services.fleet.coordinator import Coordinator

NODES = [[x * 400.0, y * 400.0, 0.0] for y in range(3) for x in range(4)]


def grid_problem() -> RouteProblem:
    """A 4 x 3 grid of waypoints 400 m apart, a task on every horizontal edge of the middle and
    top rows, start 0 and goal 3 (the bottom corners): one vehicle has time for 5 of the 6 tasks."""
    edges = []
    for y, x in itertools.product(range(3), range(4)):
        n = 4 * y + x
        if x < 3:
            task = {"priority": 5.0, "risk": 1.0, "duration_s": 30.0} if y > 0 else None
            edges.append({"u": n, "v": n + 1, "task": task})
        if y < 2:
            edges.append({"u": n, "v": n + 4})
    return route_problem_from_dict(
        {"nodes": NODES, "edges": edges, "start": 0, "goal": 3, "time_budget_s": 2400.0, "speed_mps": 2.0}
    )


def coordinator(count: int) -> Coordinator:
    problem = grid_problem()
    fleet = [FleetVehicle(f"auv{i + 1}", 0, 3, 2400.0) for i in range(count)]
    return Coordinator(problem, fleet, planner_for(Scenario(seed=3)))


def tasks_of(c: Coordinator, route: list[int]) -> set[int]:
    return c._tasks(route)


def fly(c: Coordinator, name: str, route: list[int]) -> None:
    """Fly ``route`` to its end as a vehicle would (waypoint, edge, done), taking the routes the
    coordinator hands out at the waypoints."""
    time_left = c.vehicles[name].time_left_s
    while len(route) > 1:
        route = c.at_waypoint(name, route[0], time_left, route)
        if len(route) < 2:
            break
        u, v = route[0], route[1]
        t = c.problem.time_of_s(u, v)
        c.flying(name, u, v, t)
        c.edge_done(name, u, v)
        time_left -= t
        route = route[1:]


def test_the_first_requests_share_the_tasks_out() -> None:
    c = coordinator(2)
    problem = grid_problem()
    first = c.route_request("auv1", problem)
    second = c.route_request("auv2", problem)
    assert c.allocations == 1
    assert first[0] == 0
    assert first[-1] == 3
    assert second[0] == 0
    assert second[-1] == 3
    assert tasks_of(c, first)
    assert tasks_of(c, second)
    assert not tasks_of(c, first) & tasks_of(c, second)


def test_a_re_route_never_takes_another_vehicles_tasks() -> None:
    c = coordinator(2)
    problem = grid_problem()
    first = c.route_request("auv1", problem)
    second = c.route_request("auv2", problem)
    later = c.route_request("auv1", replace(problem, start=first[0]))  # e.g. late at its start
    theirs = tasks_of(c, second)
    for u, v in itertools.pairwise(later):  # it may fly through them, not do them
        e = int(np.flatnonzero(problem.edge_mask([(u, v)]))[0])
        assert c.flying("auv1", u, v, 100.0) == (bool(problem.has_task[e]) and e not in theirs)


def test_a_lost_vehicles_tasks_go_to_the_others() -> None:
    c = coordinator(2)
    problem = grid_problem()
    first = c.route_request("auv1", problem)
    second = c.route_request("auv2", problem)
    lost_tasks = tasks_of(c, second)
    c.lost("auv2")
    assert lost_tasks <= c.free()
    # At its next waypoint auv1 is handed a route that takes some of them.
    rest = c.at_waypoint("auv1", first[0], c.vehicles["auv1"].time_left_s, first)
    assert c.allocations == 2
    assert tasks_of(c, rest) & lost_tasks
    assert c.owned("auv2") == set()


def test_no_task_is_done_twice_and_edges_in_flight_are_closed() -> None:
    c = coordinator(3)
    problem = grid_problem()
    routes = {name: c.route_request(name, problem) for name in ("auv1", "auv2", "auv3")}
    # auv1 sets off on its first edge; a re-allocation meanwhile may not give that edge away.
    u, v = routes["auv1"][:2]
    c.flying("auv1", u, v, problem.time_of_s(u, v))
    c.lost("auv3")
    team, names = c.team_problem()
    e = int(np.flatnonzero(problem.edge_mask([(u, v)]))[0])
    assert team.excluded[e]
    assert names == ["auv1", "auv2"]
    assert team.vehicles[0].start == v
    c.edge_done("auv1", u, v)
    fly(c, "auv1", c.vehicles["auv1"].route)
    fly(c, "auv2", routes["auv2"])
    assert set(c.done.values()) <= {"auv1", "auv2"}
    assert c.twice == []
    # A vehicle that sets off on a task edge another vehicle did flies through it.
    task = next(iter(c.done))
    other = "auv2" if c.done[task] == "auv1" else "auv1"
    u, v = (int(x) for x in problem.edges[task])
    assert not c.flying(other, u, v, 100.0)
    c.edge_done(other, u, v)
    assert c.twice == []


def test_a_fleet_of_three_in_process_shares_the_tasks() -> None:
    small = load_scenario(Path(__file__).parents[2] / "scenarios" / "small.toml")
    scenario = replace(small, seed=1, fleet=replace(FleetConfig(), count=3))
    out = fly_fleet_in_process(scenario)
    rows = {r["vehicle"]: r for r in out["fleet"]}
    assert set(rows) == {"auv1", "auv2", "auv3"}
    assert out["success"]
    every = [tuple(sorted(t)) for r in rows.values() for t in r["tasks"]]
    assert len(every) == len(set(every)), "a task done twice"
    assert len(every) == out["tasks_done"]
    assert out["tasks_twice"] == []
    assert sum(1 for r in rows.values() if r["tasks"]) >= 2  # the work is shared
