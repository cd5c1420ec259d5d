"""DE and the exact planner: optimality, re-routing, determinism, infeasible problems."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import brute_force_best, random_problem
from hypothesis import given, settings
from hypothesis import strategies as st
from test_routes import assert_simple_usable_path

from auv_mission.common.route_problem import route_problem_from_dict
from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.services.route_planner.de import (
    LOOKAHEAD_DENSITY,
    DifferentialEvolution,
    _evaluate,
    edge_density,
    uses_lookahead,
)
from auv_mission.services.route_planner.exact import solve_exact
from auv_mission.services.route_planner.orienteering import Orienteering, orienteering_route_problem
from auv_mission.services.route_planner.planner import RoutePlannerError, plan_route, route_result
from auv_mission.services.route_planner.routes import RouteGraph, strictly_better


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    nodes=st.integers(2, 9),
    extra=st.integers(0, 12),
    factor=st.floats(0.8, 2.5),
)
def test_exact_matches_brute_force(seed: int, nodes: int, extra: int, factor: float) -> None:
    problem = random_problem(seed, nodes, extra, tasks=min(3, nodes - 1), budget_factor=factor)
    best_w, _ = brute_force_best(problem)
    result = plan_route(problem, "exact")
    if not np.isfinite(best_w):
        assert not result.feasible
        assert result.nodes == []
        return
    assert result.feasible
    assert result.optimal
    assert result.weight == pytest.approx(best_w, abs=1e-6)
    assert_simple_usable_path(result.nodes, problem)
    assert result.time_s <= problem.time_budget_s + 1e-6


@pytest.mark.parametrize("seed", range(12))
def test_de_finds_the_optimum_of_small_problems(seed: int) -> None:
    problem = random_problem(seed, nodes=10, extra_edges=12, tasks=4, budget_factor=1.7)
    best_w, _ = brute_force_best(problem)
    result = plan_route(problem, "de", np.random.default_rng(seed))
    assert result.weight == pytest.approx(best_w, abs=1e-6)
    assert not result.optimal


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), used=st.integers(1, 6), planner=st.sampled_from(["de", "exact"]))
def test_rerouting_never_reuses_an_excluded_edge(seed: int, used: int, planner: str) -> None:
    problem = random_problem(seed, nodes=12, extra_edges=14, tasks=4, budget_factor=2.0)
    rng = np.random.default_rng(seed)
    pairs = [
        tuple(int(v) for v in problem.edges[e]) for e in rng.choice(problem.edge_count, used, replace=False)
    ]
    start = int(rng.integers(0, problem.node_count - 1))
    again = problem.rerouted(start, pairs, problem.time_budget_s * 0.8)  # type: ignore[arg-type]
    result = plan_route(again, planner, np.random.default_rng(seed))
    if not result.feasible:
        assert result.nodes == []
        return
    used_keys = {(min(p), max(p)) for p in pairs}
    route_keys = {(min(a, b), max(a, b)) for a, b in zip(result.nodes[:-1], result.nodes[1:], strict=True)}
    assert not used_keys & route_keys
    assert result.nodes[0] == start
    assert_simple_usable_path(result.nodes, again)
    assert result.time_s <= again.time_budget_s + 1e-6


def test_same_seed_same_route() -> None:
    problem = random_problem(7, nodes=30, extra_edges=40, tasks=8, budget_factor=1.6)
    a = plan_route(problem, "de", np.random.default_rng(11))
    b = plan_route(problem, "de", np.random.default_rng(11))
    assert (a.nodes, a.weight, a.time_s, a.generations, a.evaluations) == (
        b.nodes,
        b.weight,
        b.time_s,
        b.generations,
        b.evaluations,
    )


def test_unreachable_goal_and_tiny_budget_are_infeasible_not_errors() -> None:
    problem = random_problem(1, nodes=8, extra_edges=4, budget_factor=1.5)
    tiny = replace(problem, time_budget_s=1.0)
    every_edge = [(int(u), int(v)) for u, v in problem.edges]
    cut = problem.rerouted(problem.start, every_edge, problem.time_budget_s)
    for p in (tiny, cut):
        for planner in ("de", "exact"):
            result = plan_route(p, planner, np.random.default_rng(0))
            assert not result.feasible
            assert result.nodes == []
            assert result.weight == 0.0


def test_start_at_the_goal_is_the_empty_route() -> None:
    problem = replace(random_problem(2, nodes=6), start=5)
    for planner in ("de", "exact"):
        result = plan_route(problem, planner)
        assert result.nodes == [5]
        assert result.feasible
        assert result.time_s == 0.0


def test_exact_stopped_early_returns_the_path_of_its_last_solution_without_proof() -> None:
    problem = random_problem(0, nodes=30, extra_edges=60, tasks=10, budget_factor=3.0)
    graph = RouteGraph.from_problem(problem)
    stopped = solve_exact(graph, max_rounds=1)
    assert stopped.cuts > 0  # the first solution had a subtour: the proof needs another round
    assert not stopped.optimal
    assert_simple_usable_path(stopped.route, problem)
    full = solve_exact(graph)
    assert full.optimal
    assert full.rounds > 1
    assert plan_route(problem, "exact", time_limit_s=0.0).nodes == []


def test_mutation_partners_and_crossover_follow_eq_18_to_20() -> None:
    problem = random_problem(0, nodes=12, extra_edges=10)
    config = replace(RoutePlannerConfig(), population=30, crossover_rate=0.0)
    solver = DifferentialEvolution(RouteGraph.from_problem(problem), config, np.random.default_rng(0))
    partners = solver._others()
    assert partners.shape == (30, 3)
    assert all(len(set(row)) == 3 and i not in row for i, row in enumerate(partners.tolist()))
    mutant, trial = solver._offspring()
    # CR = 0: the trial takes exactly one key (the forced index) from the mutant (eq. 20).
    assert ((trial != solver.keys).sum(axis=1) <= 1).all()
    assert ((trial == mutant) | (trial == solver.keys)).all()


def test_de_never_loses_its_best_and_stops_early() -> None:
    problem = random_problem(9, nodes=25, extra_edges=30, tasks=6)
    config = replace(RoutePlannerConfig(), generations=400, patience=10)
    solver = DifferentialEvolution(RouteGraph.from_problem(problem), config, np.random.default_rng(3))
    history = [g.best_primary for g in solver]
    assert history == sorted(history)  # selection (eq. 21) keeps the best
    assert len(history) < 400


def test_exact_counts_its_cuts() -> None:
    problem = random_problem(8, nodes=20, extra_edges=30, tasks=6, budget_factor=2.0)
    result = solve_exact(RouteGraph.from_problem(problem))
    assert result.optimal
    assert result.rounds >= 1
    assert result.cuts >= 0


def test_a_route_that_is_no_simple_path_is_a_planner_error_not_an_assertion() -> None:
    """Before: ``AssertionError``, what a failed check of the code itself raises."""
    problem = route_problem_from_dict(
        {
            "nodes": [[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [100.0, 100.0, 0.0]],
            "edges": [{"u": 0, "v": 1, "task": None}, {"u": 1, "v": 2, "task": None}, {"u": 0, "v": 2}],
            "start": 0,
            "goal": 2,
            "time_budget_s": 1000.0,
            "speed_mps": 2.0,
            "excluded_edges": [[0, 2]],
        }
    )
    graph = RouteGraph.from_problem(problem)
    assert route_result([0, 1, 2], problem, graph, "de", 0.0, optimal=False).feasible
    for route in ([0, 1, 0, 1, 2], [0, 2], [0, 1], [1, 2]):  # a node twice, excluded, short, wrong start
        with pytest.raises(RoutePlannerError, match=r"planner de returned a route that is not a simple"):
            route_result(route, problem, graph, "de", 0.0, optimal=False)


def test_lookahead_auto_follows_the_graph_density() -> None:
    sparse = RouteGraph.from_problem(random_problem(4, nodes=30, extra_edges=10, tasks=6))
    instance = Orienteering(np.random.default_rng(0).uniform(0, 10, (8, 2)), np.arange(8.0), 20.0)
    dense = RouteGraph.from_problem(orienteering_route_problem(instance))
    auto = RoutePlannerConfig()
    assert auto.lookahead == "auto"
    assert edge_density(dense) == pytest.approx(1.0)
    assert edge_density(sparse) < LOOKAHEAD_DENSITY
    assert uses_lookahead(dense, auto)
    assert not uses_lookahead(sparse, auto)
    assert uses_lookahead(sparse, replace(auto, lookahead=True))
    assert not uses_lookahead(dense, replace(auto, lookahead=False))


def test_restarts_draw_a_wholly_new_population_and_keep_each_epochs_best() -> None:
    problem = random_problem(9, nodes=25, extra_edges=30, tasks=6)
    config = replace(RoutePlannerConfig(), generations=400, patience=5, restarts=3)
    solver = DifferentialEvolution(RouteGraph.from_problem(problem), config, np.random.default_rng(3))
    for _ in range(3):
        solver.step()
    keys = solver.keys.copy()
    solver._restart()
    assert len(solver.epoch_best) == 1
    assert not (solver.keys == keys).all(axis=1).any()  # no individual kept
    result = solver.solve()
    assert result.route
    value = _evaluate(result.route, solver.graph, config)
    for route in solver.epoch_best:  # the polish starts from each epoch's best: never worse
        assert not strictly_better(_evaluate(route, solver.graph, config), value)
