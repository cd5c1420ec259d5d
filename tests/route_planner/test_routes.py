"""The decoder, the scores and the local search: every route is a feasible simple path."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import random_problem
from hypothesis import given, settings
from hypothesis import strategies as st

from auv_mission.common.route_problem import RouteProblem
from auv_mission.services.route_planner.local_search import improve
from auv_mission.services.route_planner.routes import RouteGraph, decode, feasible, route_totals, scores


def assert_simple_usable_path(route: list[int], problem: RouteProblem) -> None:
    graph = RouteGraph.from_problem(problem)
    assert route[0] == problem.start
    assert route[-1] == problem.goal
    assert len(set(route)) == len(route), f"a node twice: {route}"
    for a, b in itertools.pairwise(route):
        edge = graph.edge_of[a, b]
        assert edge >= 0, f"no usable edge {a}-{b}"
        assert not problem.excluded[edge]


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    nodes=st.integers(2, 25),
    extra=st.integers(0, 30),
    factor=st.floats(0.5, 3.0),
    greed=st.sampled_from([0.0, 1.0]),
)
def test_budget_aware_decoding_gives_feasible_simple_paths(
    seed: int, nodes: int, extra: int, factor: float, greed: float
) -> None:
    problem = random_problem(seed, nodes, extra, tasks=min(3, nodes - 1), budget_factor=factor)
    graph = RouteGraph.from_problem(problem)
    keys = np.random.default_rng(seed).random((40, nodes))
    decoded = decode(keys, graph, budget_aware=True, greed=greed)
    ok = feasible(decoded, graph)
    for i in np.flatnonzero(decoded.reached):
        route = decoded.routes[i, : decoded.length[i]].tolist()
        assert_simple_usable_path(route, problem)
        assert decoded.time_s[i] <= problem.time_budget_s + 1e-6  # budget-aware: never over
        assert ok[i]
    weight, time_s = route_totals(decoded.routes, graph)
    np.testing.assert_allclose(weight, decoded.weight_sum)
    np.testing.assert_allclose(time_s, decoded.time_s)
    assert (decoded.routes[:, decoded.length.max() :] == -1).all()


def test_without_budget_awareness_routes_may_overrun_and_are_then_infeasible() -> None:
    problem = random_problem(3, nodes=20, extra_edges=25, budget_factor=1.05)
    graph = RouteGraph.from_problem(problem)
    keys = np.random.default_rng(0).random((300, 20))
    decoded = decode(keys, graph, budget_aware=False)
    over = decoded.reached & (decoded.time_s > problem.time_budget_s)
    assert over.any()
    assert not feasible(decoded, graph)[over].any()
    primary, _ = scores(decoded, graph)
    assert np.isneginf(primary[over]).all()


def test_highest_key_neighbour_is_taken() -> None:
    problem = random_problem(0, nodes=6, extra_edges=15, tasks=0, budget_factor=50.0)
    graph = RouteGraph.from_problem(problem)
    keys = np.zeros((1, 6))
    neighbours = graph.neighbours(problem.start)
    first = int(neighbours[neighbours != problem.goal][0])
    keys[0, first] = 1.0
    decoded = decode(keys, graph)
    assert decoded.routes[0, 1] == first


def test_paper_cost_matches_eq23_by_hand() -> None:
    problem = random_problem(5, nodes=6, extra_edges=8, tasks=3, budget_factor=3.0)
    graph = RouteGraph.from_problem(problem)
    keys = np.random.default_rng(1).random((20, 6))
    decoded = decode(keys, graph)
    primary, _ = scores(decoded, graph, "paper-cost", phi=(2.0, 3.0))
    for i in np.flatnonzero(feasible(decoded, graph)):
        route = decoded.routes[i, : decoded.length[i]]
        edges = graph.edge_of[route[:-1], route[1:]]
        risk = sum(problem.risk_pct[e] / problem.priority[e] for e in edges if problem.has_task[e])
        expected = 2.0 * abs(decoded.time_s[i] - problem.time_budget_s) + 3.0 * risk
        assert primary[i] == pytest.approx(-expected)
    with pytest.raises(ValueError, match="unknown objective"):
        scores(decoded, graph, "nope")


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    nodes=st.integers(3, 30),
    objective=st.sampled_from(["weight", "paper-cost"]),
)
def test_local_search_keeps_routes_feasible_and_never_worsens(seed: int, nodes: int, objective: str) -> None:
    problem = random_problem(seed, nodes, extra_edges=2 * nodes, tasks=min(5, nodes), budget_factor=1.8)
    graph = RouteGraph.from_problem(problem)
    decoded = decode(np.random.default_rng(seed).random((10, nodes)), graph)
    primary, _secondary = scores(decoded, graph, objective)
    for i in np.flatnonzero(feasible(decoded, graph)):
        route = decoded.routes[i, : decoded.length[i]].tolist()
        better_route, _ = improve(route, graph, objective)
        assert_simple_usable_path(better_route, problem)
        padded = np.full((1, nodes), -1)
        padded[0, : len(better_route)] = better_route
        weight, time_s = route_totals(padded, graph)
        assert time_s[0] <= problem.time_budget_s + 1e-6
        if objective == "weight":
            assert weight[0] >= primary[i] - 1e-9
