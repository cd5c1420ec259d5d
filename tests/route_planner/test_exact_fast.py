"""The branch-and-cut exact planner: the same optima as brute force and as the first formulation,
and cuts that no route violates."""

from __future__ import annotations

import itertools
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest
from conftest import brute_force_best, random_problem
from hypothesis import given, settings
from hypothesis import strategies as st
from test_routes import assert_simple_usable_path

from auv_mission.common.route_problem import RouteProblem
from auv_mission.common.scenario import GraphConfig, Scenario
from auv_mission.services.route_planner.cuts import (
    component_cuts,
    cut_row,
    min_cut_cuts,
    violated_cuts,
    visits,
)
from auv_mission.services.route_planner.exact import _arcs, solve_exact, solve_exact_reference
from auv_mission.services.route_planner.routes import RouteGraph
from auv_mission.services.world.model import build_world


def weight_of(route: list[int], graph: RouteGraph) -> float:
    r = np.asarray(route)
    return float(graph.weight[r[:-1], r[1:]].sum())


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    nodes=st.integers(3, 9),
    extra=st.integers(0, 14),
    factor=st.floats(0.9, 3.0),
    warm=st.booleans(),
)
def test_optimum_equals_brute_force(seed: int, nodes: int, extra: int, factor: float, warm: bool) -> None:
    problem = random_problem(seed, nodes, extra, tasks=min(3, nodes - 1), budget_factor=factor)
    graph = RouteGraph.from_problem(problem)
    best_w, _best_t = brute_force_best(problem)
    result = solve_exact(graph, 30.0, warm_start=warm)
    assert result.optimal
    if not np.isfinite(best_w):
        assert result.route == []
        return
    assert_simple_usable_path(result.route, problem)
    assert weight_of(result.route, graph) == pytest.approx(best_w, abs=1e-6)
    r = np.asarray(result.route)
    assert graph.time_s[r[:-1], r[1:]].sum() <= problem.time_budget_s + 1e-6


@pytest.mark.parametrize("seed", range(6))
def test_same_optimum_as_the_first_formulation_on_random_problems(seed: int) -> None:
    problem = random_problem(seed, nodes=24, extra_edges=40, tasks=8, budget_factor=2.5)
    graph = RouteGraph.from_problem(problem)
    new, old = solve_exact(graph, 60.0), solve_exact_reference(graph, 60.0)
    assert new.optimal
    assert old.optimal
    assert weight_of(new.route, graph) == pytest.approx(weight_of(old.route, graph), abs=1e-6)
    assert_simple_usable_path(new.route, problem)


def world_problem(seed: int, waypoints: int) -> RouteProblem:
    scenario = replace(Scenario(seed=seed), graph=replace(GraphConfig(), waypoints=(waypoints, waypoints)))
    return build_world(scenario).route_problem()


@pytest.mark.parametrize(("seed", "waypoints"), [(1000, 30), (1001, 40), (1002, 50)])
def test_same_optimum_as_the_first_formulation_on_paper_size_problems(seed: int, waypoints: int) -> None:
    problem = world_problem(seed, waypoints)
    graph = RouteGraph.from_problem(problem)
    new, old = solve_exact(graph, 120.0), solve_exact_reference(graph, 120.0)
    assert new.optimal
    assert old.optimal
    assert weight_of(new.route, graph) == pytest.approx(weight_of(old.route, graph), abs=1e-6)


def test_without_warm_start_and_with_it_the_same_weight() -> None:
    problem = random_problem(3, nodes=20, extra_edges=30, tasks=6, budget_factor=2.2)
    graph = RouteGraph.from_problem(problem)
    warm, cold = solve_exact(graph, 60.0), solve_exact(graph, 60.0, warm_start=False)
    assert warm.optimal
    assert cold.optimal
    assert weight_of(warm.route, graph) == pytest.approx(weight_of(cold.route, graph), abs=1e-6)


def test_stopped_after_one_round_returns_a_feasible_route_without_proof() -> None:
    problem = random_problem(0, nodes=30, extra_edges=60, tasks=10, budget_factor=3.0)
    graph = RouteGraph.from_problem(problem)
    stopped = solve_exact(graph, max_rounds=1)
    assert not stopped.optimal
    assert stopped.rounds == 1
    assert_simple_usable_path(stopped.route, problem)  # DE's route, the warm start
    assert solve_exact(graph, time_limit_s=0.0).route == []


# --- the cuts ---------------------------------------------------------------------------------


def simple_path_vectors(
    problem: RouteProblem, tail: np.ndarray, head: np.ndarray, limit: int = 400
) -> list[np.ndarray]:
    """``y`` of simple start-goal paths over the program's arcs (any time)."""
    index = {(int(t), int(h)): a for a, (t, h) in enumerate(zip(tail, head, strict=True))}
    g = nx.Graph()
    g.add_edges_from((int(t), int(h)) for t, h in zip(tail, head, strict=True))
    out: list[np.ndarray] = []
    if problem.start not in g or problem.goal not in g:
        return out
    for path in itertools.islice(nx.all_simple_paths(g, problem.start, problem.goal), limit):
        y = np.zeros(len(tail))
        for step in itertools.pairwise(path):
            y[index[step]] = 1.0
        out.append(y)
    return out


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nodes=st.integers(4, 10), extra=st.integers(2, 14))
def test_separated_cuts_are_violated_and_no_route_violates_them(seed: int, nodes: int, extra: int) -> None:
    """On a random fractional point every cut found is violated there, and holds for every
    simple start-goal path (a cut that removed a route would break the proof)."""
    problem = random_problem(seed, nodes, extra, tasks=2, budget_factor=10.0)
    graph = RouteGraph.from_problem(problem)
    tail, head, _, _ = _arcs(graph, problem.times_s, problem.times_s)
    rng = np.random.default_rng(seed)
    y = rng.uniform(0, 1, len(tail)) * (rng.uniform(0, 1, len(tail)) < 0.5)
    paths = simple_path_vectors(problem, tail, head)
    x = visits(head, y, problem.node_count)
    for cut in component_cuts(tail, head, y, problem.start, problem.node_count) + min_cut_cuts(
        tail, head, y, problem.start, problem.node_count
    ):
        inside, k = cut
        assert inside[k]
        assert not inside[problem.start]
        cols, coefs = cut_row(cut, tail, head)
        assert coefs @ y[cols] > 0.0  # violated: in(k) > y(delta_in(S))
        entering = ~inside[tail] & inside[head]
        assert coefs @ y[cols] == pytest.approx(x[k] - y[entering].sum())
        for path in paths:
            assert coefs @ path[cols] <= 1e-9


def test_a_cycle_apart_from_the_path_is_cut_at_each_of_its_nodes() -> None:
    # 0 -> 1 -> 5 is the path; 2 -> 3 -> 4 -> 2 a cycle apart from it.
    tail = np.array([0, 1, 2, 3, 4])
    head = np.array([1, 5, 3, 4, 2])
    y = np.ones(5)
    cuts = violated_cuts(tail, head, y, start=0, n=6)
    assert sorted(k for _, k in cuts) == [2, 3, 4]
    assert all(np.flatnonzero(inside).tolist() == [2, 3, 4] for inside, _ in cuts)


def test_a_fractional_point_without_cycles_apart_gets_its_minimum_cut() -> None:
    # Half an arc from the start 0 into 1, then 1 -> 2 in full and half back 2 -> 1: nodes 1 and
    # 2 are visited 1 each, but the set {1, 2, 3} is entered by only 0.5.
    tail = np.array([0, 1, 2, 2])
    head = np.array([1, 2, 1, 3])
    y = np.array([0.5, 1.0, 0.5, 0.5])
    assert component_cuts(tail, head, y, 0, 4) == []
    cuts = min_cut_cuts(tail, head, y, 0, 4)
    assert cuts
    inside, k = cuts[0]
    assert k in (1, 2)
    assert np.flatnonzero(inside).tolist() == [1, 2, 3]
