"""Team problems (the team orienteering problem): the format, team DE, the exact team planner."""

from __future__ import annotations

import itertools
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest
from conftest import random_problem
from hypothesis import given, settings
from hypothesis import strategies as st

from auv_mission.common.bus import Bus
from auv_mission.common.messages import Message, decode, encode
from auv_mission.common.route_problem import FleetVehicle, RouteProblem, route_problem_from_dict
from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.common.validation import InputError
from auv_mission.services.route_planner.planner import plan_route
from auv_mission.services.route_planner.service import handlers
from auv_mission.services.route_planner.team import TeamDE, TeamGraph, decode_team
from auv_mission.services.route_planner.team_exact import solve_team_exact


def team_of(problem: RouteProblem, count: int, budget_factor: float = 1.0, rng_seed: int = 0) -> RouteProblem:
    """``problem`` with ``count`` vehicles: the first from its start to its goal, the others
    between random nodes, each with the problem's budget times ``budget_factor``."""
    rng = np.random.default_rng(rng_seed)
    fleet = [FleetVehicle("auv1", problem.start, problem.goal, problem.time_budget_s * budget_factor)]
    while len(fleet) < count:
        a, b = (int(x) for x in rng.choice(problem.node_count, 2, replace=False))
        fleet.append(FleetVehicle(f"auv{len(fleet) + 1}", a, b, problem.time_budget_s * budget_factor))
    return replace(problem, vehicles=tuple(fleet))


def brute_force_team(problem: RouteProblem) -> float:
    """The best team weight by enumerating every combination of simple paths (tiny problems)."""
    graph = nx.Graph()
    for e, (u, v) in enumerate(problem.edges.tolist()):
        if not problem.excluded[e]:
            graph.add_edge(u, v, e=e, t=float(problem.times_s[e]))
    options = []
    for vehicle in problem.vehicles:
        paths: list[list[int]] = [[]] if vehicle.start == vehicle.goal else []
        for path in nx.all_simple_paths(graph, vehicle.start, vehicle.goal):
            edges = [graph.edges[s]["e"] for s in itertools.pairwise(path)]
            if sum(graph.edges[s]["t"] for s in itertools.pairwise(path)) <= vehicle.time_budget_s + 1e-6:
                paths.append(edges)
        options.append(paths)
    best = -np.inf
    for combo in itertools.product(*options):
        tasks = [e for edges in combo for e in edges if problem.has_task[e]]
        if len(tasks) != len(set(tasks)):
            continue
        best = max(best, float(problem.weights[sorted({e for edges in combo for e in edges})].sum()))
    return best


def check_team(routes: list[list[int]], problem: RouteProblem) -> None:
    """Each route a simple path of its vehicle within its budget; no task edge on two routes."""
    team = TeamGraph.from_problem(problem)
    tasks: list[int] = []
    for vehicle, graph, route in zip(problem.vehicles, team.graphs, routes, strict=True):
        assert route[0] == vehicle.start
        assert route[-1] == vehicle.goal
        assert len(set(route)) == len(route)
        a, b = np.array(route[:-1], dtype=int), np.array(route[1:], dtype=int)
        assert graph.time_s[a, b].sum() <= vehicle.time_budget_s + 1e-6
        edges = graph.edge_of[a, b]
        assert (edges >= 0).all()
        tasks += [int(e) for e in edges if problem.has_task[e]]
    assert len(tasks) == len(set(tasks)), "a task is on two routes"


def test_team_problem_round_trip_and_one_vehicle_format() -> None:
    problem = team_of(random_problem(3, nodes=8, extra_edges=6), 2)
    doc = problem.to_dict()
    assert "start" not in doc
    assert "time_budget_s" not in doc
    back = route_problem_from_dict(doc)
    assert [(v.name, v.start, v.goal, v.time_budget_s) for v in back.vehicles] == [
        (v.name, v.start, v.goal, v.time_budget_s) for v in problem.vehicles
    ]
    one = random_problem(3, nodes=8, extra_edges=6)
    assert "vehicles" not in one.to_dict()
    assert not route_problem_from_dict(one.to_dict()).team


@pytest.mark.parametrize(
    ("change", "field", "says"),
    [
        (lambda d: d | {"start": 0}, "start", "per vehicle"),
        (lambda d: d | {"vehicles": []}, "vehicles", "at least one"),
        (
            lambda d: d | {"vehicles": [d["vehicles"][0], d["vehicles"][0]]},
            "vehicles[1].name",
            "another vehicle",
        ),
        (lambda d: d | {"vehicles": [d["vehicles"][0] | {"name": "a/b"}]}, "vehicles[0].name", "plain name"),
        (lambda d: d | {"vehicles": [d["vehicles"][0] | {"goal": 99}]}, "vehicles[0].goal", "node index"),
        (
            lambda d: d | {"vehicles": [d["vehicles"][0] | {"time_budget_s": -1}]},
            "vehicles[0].time_budget_s",
            "",
        ),
        (lambda d: d | {"vehicles": [d["vehicles"][0] | {"speed": 1}]}, "vehicles[0].speed", "not a known"),
    ],
)
def test_bad_team_problems_name_the_field(change: object, field: str, says: str) -> None:
    doc = team_of(random_problem(3, nodes=8, extra_edges=6), 2).to_dict()
    with pytest.raises(InputError) as error:
        route_problem_from_dict(change(doc))  # type: ignore[operator]
    assert error.value.field == field
    assert says in str(error.value)


def test_decoded_teams_do_each_task_once() -> None:
    problem = team_of(random_problem(5, nodes=12, extra_edges=14, tasks=6, budget_factor=3.0), 3)
    team = TeamGraph.from_problem(problem)
    keys = np.random.default_rng(0).random((200, team.k * team.n))
    decoded = decode_team(keys, team, RoutePlannerConfig(), lookahead=False)
    for row in np.flatnonzero(decoded.ok):
        routes = decoded.team(int(row))
        check_team(routes, problem)
        assert team.value(routes)[0] == pytest.approx(decoded.weight[row])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), vehicles=st.integers(1, 3), factor=st.floats(1.0, 2.5))
def test_team_de_routes_keep_every_rule(seed: int, vehicles: int, factor: float) -> None:
    problem = team_of(random_problem(seed, nodes=9, extra_edges=8, tasks=4, budget_factor=factor), vehicles)
    result = plan_route(problem, "de", np.random.default_rng(seed))
    if not result.feasible:
        assert result.routes == []
        return
    routes = [r.nodes for r in result.routes]
    check_team(routes, problem)
    assert result.weight == pytest.approx(TeamGraph.from_problem(problem).value(routes)[0])
    assert [r.vehicle for r in result.routes] == [v.name for v in problem.vehicles]


@pytest.mark.parametrize("seed", range(10))
def test_exact_team_planner_matches_brute_force_and_de_comes_close(seed: int) -> None:
    problem = team_of(random_problem(seed, nodes=7, extra_edges=5, tasks=4, budget_factor=1.8), 2, 0.9, seed)
    best = brute_force_team(problem)
    exact = plan_route(problem, "exact")
    de = plan_route(problem, "de", np.random.default_rng(seed))
    if not np.isfinite(best):
        assert not exact.feasible
        assert not de.feasible
        return
    assert exact.optimal
    assert exact.feasible
    assert exact.weight == pytest.approx(best, abs=1e-6)
    check_team([r.nodes for r in exact.routes], problem)
    assert de.weight <= exact.weight + 1e-6
    assert de.weight >= 0.95 * exact.weight


@pytest.mark.parametrize("seed", range(4))
def test_a_team_of_one_is_the_one_vehicle_problem(seed: int) -> None:
    problem = random_problem(seed, nodes=12, extra_edges=12, tasks=5)
    single = plan_route(problem, "exact")
    team = plan_route(team_of(problem, 1), "exact")
    assert team.weight == pytest.approx(single.weight, abs=1e-6)
    assert team.routes[0].weight == pytest.approx(single.weight, abs=1e-6)


def test_a_second_vehicle_takes_other_tasks() -> None:
    """Two vehicles on one start and goal with room for everything: together they collect more
    than one alone, and no task twice (the weight of each edge counts once)."""
    problem = random_problem(2, nodes=12, extra_edges=14, tasks=6, budget_factor=2.0)
    alone = plan_route(problem, "exact")
    pair = team_of(problem, 1)
    pair = replace(pair, vehicles=(*pair.vehicles, replace(pair.vehicles[0], name="auv2")))
    both = solve_team_exact(TeamGraph.from_problem(pair), 60.0)
    assert both.optimal
    check_team(both.routes, pair)
    assert TeamGraph.from_problem(pair).value(both.routes)[0] > alone.weight + 1e-6


def test_the_route_planner_service_answers_a_team_request() -> None:
    problem = team_of(random_problem(2, nodes=10, extra_edges=10, tasks=4, budget_factor=2.0), 2)
    handler, expect = handlers()["plan"]
    bus = Bus(session=object())  # answer() needs no session: nothing is opened

    def ask(doc: dict[str, object]) -> Message:
        sent = Message("route.request", {"problem": doc, "seed": 3})
        return decode(encode(bus.answer(encode(sent), handler, expect, "auv/fleet/route_planner/plan")))

    reply = ask(problem.to_dict())
    assert reply.type == "route.reply", reply.body
    assert [r.vehicle for r in reply.body["routes"]] == ["auv1", "auv2"]
    check_team([r.nodes for r in reply.body["routes"]], problem)
    error = ask(problem.to_dict() | {"start": 0})
    assert error.type == "error"
    assert error.body["field"] == "body.problem.start"


def test_team_de_is_deterministic() -> None:
    problem = team_of(random_problem(4, nodes=12, extra_edges=12, tasks=5, budget_factor=2.0), 3)
    team = TeamGraph.from_problem(problem)
    first = TeamDE(team, RoutePlannerConfig(), np.random.default_rng(9)).solve()
    second = TeamDE(team, RoutePlannerConfig(), np.random.default_rng(9)).solve()
    assert first.routes == second.routes


@pytest.mark.parametrize("seed", range(6))
def test_the_exact_team_bound_holds_the_optimum(seed: int) -> None:
    """Proved, the bound is the optimum; stopped early (one round), it is still above it."""
    problem = team_of(random_problem(seed, nodes=7, extra_edges=5, tasks=4, budget_factor=1.8), 2, 0.9, seed)
    best = brute_force_team(problem)
    if not np.isfinite(best):
        return
    team = TeamGraph.from_problem(problem)
    proved = solve_team_exact(team, 60.0)
    assert proved.optimal
    assert proved.bound == pytest.approx(best, abs=1e-6)
    early = solve_team_exact(team, 60.0, max_rounds=1)
    assert early.bound >= best - 1e-6
