"""The exact planner over directed arcs: each edge's time depends on the way it is flown."""

from __future__ import annotations

import itertools
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest
from conftest import random_problem
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from auv_mission.common.route_problem import RouteProblem
from auv_mission.services.route_planner.exact import solve_exact
from auv_mission.services.route_planner.routes import RouteGraph


def directed_brute_force(
    problem: RouteProblem, there: NDArray[np.float64], back: NDArray[np.float64]
) -> float:
    """The best weight over every simple start-goal path, each step at its own direction's time."""
    graph = nx.Graph()
    index: dict[tuple[int, int], tuple[int, float]] = {}
    for e, (u, v) in enumerate(problem.edges):
        graph.add_edge(int(u), int(v))
        index[(int(u), int(v))] = (e, float(there[e]))
        index[(int(v), int(u))] = (e, float(back[e]))
    best = -np.inf
    for path in nx.all_simple_paths(graph, problem.start, problem.goal):
        steps = [index[s] for s in itertools.pairwise(path)]
        if sum(t for _, t in steps) <= problem.time_budget_s + 1e-6:
            best = max(best, float(sum(problem.weights[e] for e, _ in steps)))
    return best


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), skew=st.floats(0.0, 0.6))
def test_directed_exact_equals_brute_force(seed: int, skew: float) -> None:
    problem = random_problem(seed, nodes=7, extra_edges=6, tasks=3, budget_factor=1.5)
    rng = np.random.default_rng(seed)
    base = problem.times_s - problem.duration_s
    # One direction with the current, the other against it: up to `skew` faster or slower.
    factor = 1.0 + skew * rng.uniform(-1.0, 1.0, len(base))
    there = base * factor + problem.duration_s
    back = base / factor + problem.duration_s
    low = replace(problem, travel_s=np.minimum(there, back) - problem.duration_s)
    graph = RouteGraph.from_problem(low)
    result = solve_exact(graph, 30.0, directed_times_s=(there, back))
    expected = directed_brute_force(problem, there, back)
    if not np.isfinite(expected):
        assert result.route == []
        return
    assert result.optimal
    route = np.asarray(result.route)
    weight = float(graph.weight[route[:-1], route[1:]].sum())
    assert weight == pytest.approx(expected)
    times = {(int(u), int(v)): t for (u, v), t in zip(problem.edges, there, strict=True)}
    times |= {(int(v), int(u)): t for (u, v), t in zip(problem.edges, back, strict=True)}
    assert sum(times[s] for s in itertools.pairwise(result.route)) <= problem.time_budget_s + 1e-6


def test_directed_times_below_the_graph_times_are_refused() -> None:
    problem = random_problem(1)
    graph = RouteGraph.from_problem(problem)
    with pytest.raises(ValueError, match="directed_times_s"):
        solve_exact(graph, 5.0, directed_times_s=(problem.times_s * 0.5, problem.times_s))
