"""Route problems with a time per direction (``travel_back_s``): the graph and DE time a route in
the direction it takes each edge."""

from __future__ import annotations

import itertools
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest
from conftest import random_problem
from hypothesis import given, settings
from hypothesis import strategies as st

from auv_mission.common.route_problem import RouteProblem, route_problem_from_dict
from auv_mission.services.route_planner import local_search
from auv_mission.services.route_planner.planner import plan_route
from auv_mission.services.route_planner.routes import RouteGraph


def directed(problem: RouteProblem, seed: int, skew: float) -> RouteProblem:
    """``problem`` with each edge up to ``skew`` faster one way and slower the other."""
    base = problem.times_s - problem.duration_s
    factor = 1.0 + skew * np.random.default_rng(seed).uniform(-1.0, 1.0, len(base))
    return replace(problem, travel_s=base * factor, travel_back_s=base / factor)


def arcs(problem: RouteProblem) -> nx.DiGraph:
    graph = nx.DiGraph()
    for e, (u, v) in enumerate(problem.edges.tolist()):
        graph.add_edge(u, v, time=float(problem.times_s[e]), edge=e)
        graph.add_edge(v, u, time=float(problem.times_back_s[e]), edge=e)
    return graph


def best_weight(problem: RouteProblem) -> float:
    """The best weight over every simple start-goal path, each edge at its direction's time."""
    graph = arcs(problem)
    best = 0.0
    for path in nx.all_simple_paths(graph, problem.start, problem.goal):
        if nx.path_weight(graph, path, "time") <= problem.time_budget_s + 1e-6:
            best = max(
                best, sum(float(problem.weights[graph[a][b]["edge"]]) for a, b in itertools.pairwise(path))
            )
    return best


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), skew=st.floats(0.0, 0.6))
def test_the_graph_holds_each_direction_and_its_shortest_times(seed: int, skew: float) -> None:
    problem = directed(random_problem(seed, nodes=9, extra_edges=8), seed, skew)
    graph = RouteGraph.from_problem(problem)
    u, v = problem.edges[:, 0], problem.edges[:, 1]
    np.testing.assert_array_equal(graph.time_s[u, v], problem.times_s)
    np.testing.assert_array_equal(graph.time_s[v, u], problem.times_back_s)
    g = arcs(problem)
    to_goal = nx.single_source_dijkstra_path_length(g.reverse(), problem.goal, weight="time")
    from_start = nx.single_source_dijkstra_path_length(g, problem.start, weight="time")
    for node in range(problem.node_count):
        assert graph.to_goal_s[node] == pytest.approx(to_goal[node], abs=1e-6)
        assert graph.from_start_s[node] == pytest.approx(from_start[node], abs=1e-6)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), skew=st.floats(0.1, 0.6))
def test_de_routes_fit_the_budget_in_the_directions_they_fly(seed: int, skew: float) -> None:
    problem = directed(random_problem(seed, nodes=8, extra_edges=7, tasks=4, budget_factor=1.4), seed, skew)
    result = plan_route(problem, "de", np.random.default_rng(seed))
    best = best_weight(problem)
    if not result.feasible:
        assert best == 0.0
        return
    g = arcs(problem)
    times = [g[a][b]["time"] for a, b in itertools.pairwise(result.nodes)]
    assert result.edge_times_s == pytest.approx(times)
    assert result.time_s == pytest.approx(sum(times))
    assert result.time_s <= problem.time_budget_s + 1e-6
    assert result.weight <= best + 1e-9
    assert result.weight == pytest.approx(best)  # DE finds these small optima


def test_a_route_takes_the_way_round_that_goes_with_the_current() -> None:
    """A ring 0-1-2-3-0 with the goal at 2: each way round is 2 edges, one way each edge takes 100 s
    and the other 300 s; within 250 s only the quick way round fits."""
    doc = {
        "nodes": [[0.0, 0.0, 0.0], [200.0, 0.0, 0.0], [200.0, 200.0, 0.0], [0.0, 200.0, 0.0]],
        "edges": [
            {"u": 0, "v": 1, "task": None, "travel_s": 300.0, "travel_back_s": 100.0},
            {"u": 1, "v": 2, "task": None, "travel_s": 300.0, "travel_back_s": 100.0},
            {"u": 2, "v": 3, "task": None, "travel_s": 300.0, "travel_back_s": 100.0},
            {"u": 3, "v": 0, "task": None, "travel_s": 300.0, "travel_back_s": 100.0},
        ],
        "start": 0,
        "goal": 2,
        "time_budget_s": 250.0,
        "speed_mps": 2.0,
    }
    result = plan_route(route_problem_from_dict(doc), "de", np.random.default_rng(0))
    assert result.nodes == [0, 3, 2]
    assert result.edge_times_s == [100.0, 100.0]


def complete_problem(seed: int, nodes: int, skew: float) -> RouteProblem:
    """A complete graph (every reordering of a route is a route), each direction its own time."""
    rng = np.random.default_rng(seed)
    xyz = np.column_stack([rng.uniform(0, 2000, (nodes, 2)), np.zeros(nodes)])
    edges = np.array([(i, j) for i in range(nodes) for j in range(i + 1, nodes)], dtype=np.int64)
    has_task = rng.random(len(edges)) < 0.3
    base = np.linalg.norm(xyz[edges[:, 0]] - xyz[edges[:, 1]], axis=1) / 2.0
    factor = 1.0 + skew * rng.uniform(-1.0, 1.0, len(edges))
    return RouteProblem(
        nodes_m=xyz,
        edges=edges,
        weights=np.where(has_task, 5.0, 1.0),
        has_task=has_task,
        priority=np.where(has_task, 5.0, 0.0),
        risk_pct=np.where(has_task, 50.0, 0.0),
        duration_s=np.where(has_task, 30.0, 0.0),
        start=0,
        goal=nodes - 1,
        time_budget_s=1e6,
        speed_mps=2.0,
        travel_s=base * factor,
        travel_back_s=base / factor,
    )


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), skew=st.floats(0.0, 0.6))
def test_reordering_moves_price_a_reversed_stretch_in_its_new_direction(seed: int, skew: float) -> None:
    """2-opt and or-opt: the time change each move claims is the new route's time less the old."""
    graph = RouteGraph.from_problem(complete_problem(seed, 9, skew))
    route = [0, *np.random.default_rng(seed).permutation(np.arange(1, 8)).tolist(), 8]

    def time_of(r: list[int]) -> float:
        return float(graph.time_s[r[:-1], r[1:]].sum())

    _, dt, _, i, j = local_search._two_opt_moves(route, graph)
    for k in range(len(dt)):
        moved = local_search._apply_reorder(route, "2-opt", [int(i[k]), int(j[k])])
        assert time_of(moved) - time_of(route) == pytest.approx(dt[k], abs=1e-6)
    _, dt, _, i, s, j, rev = local_search._or_opt_moves(route, graph)
    for k in range(len(dt)):
        moved = local_search._apply_reorder(route, "or-opt", [int(i[k]), int(s[k]), int(j[k]), int(rev[k])])
        assert time_of(moved) - time_of(route) == pytest.approx(dt[k], abs=1e-6)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), skew=st.floats(0.0, 0.6))
def test_the_exact_planner_solves_a_directed_problem_as_given(seed: int, skew: float) -> None:
    """A problem with ``travel_back_s``: the exact planner's optimum is the directed brute force's,
    as when the same times come as ``directed_times_s`` beside a lower-bound problem."""
    problem = directed(random_problem(seed, nodes=7, extra_edges=6, tasks=3, budget_factor=1.5), seed, skew)
    result = plan_route(problem, "exact")
    best = best_weight(problem)
    if best == 0.0 and not result.feasible:
        return
    assert result.optimal
    assert result.weight == pytest.approx(best)
    g = arcs(problem)
    assert result.edge_times_s == pytest.approx(
        [g[a][b]["time"] for a, b in itertools.pairwise(result.nodes)]
    )
    assert result.time_s <= problem.time_budget_s + 1e-6
