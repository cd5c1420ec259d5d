"""Orienteering instances as route problems, and DE on the Tsiligirides (1984) sets."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_routes import assert_simple_usable_path

from auv_mission.services.route_planner.orienteering import (
    Orienteering,
    orienteering_route_problem,
    orienteering_score,
    read_orienteering,
    twin_sources,
    visited,
)
from auv_mission.services.route_planner.planner import plan_route
from auv_mission.services.route_planner.routes import RouteGraph

DATA = Path(__file__).parents[2] / "benchmarks" / "data" / "orienteering"
BEST_KNOWN = json.loads((DATA / "best_known.json").read_text())


def test_the_instance_files_read_as_documented() -> None:
    sizes = {"1": 32, "2": 21, "3": 33}
    for name, size in sizes.items():
        instance = read_orienteering(DATA / f"tsiligirides_{name}.txt")
        assert instance.node_count == size
        assert instance.scores[0] == instance.scores[-1] == 0
        assert instance.budget == max(float(b) for b in BEST_KNOWN[name])


def instances() -> st.SearchStrategy[Orienteering]:
    def build(xy: list[tuple[float, float]], scores: list[int], budget: float) -> Orienteering:
        s = np.array([0, *scores[: len(xy) - 2], 0], dtype=float)
        return Orienteering(np.array(xy, dtype=float), s, budget)

    point = st.tuples(st.floats(0, 20), st.floats(0, 20))
    return st.builds(
        build,
        st.lists(point, min_size=2, max_size=9),
        st.lists(st.integers(0, 30), min_size=7, max_size=7),
        st.floats(1, 60),
    )


@settings(max_examples=40, deadline=None)
@given(instance=instances())
def test_conversion_keeps_scores_and_distances(instance: Orienteering) -> None:
    problem = orienteering_route_problem(instance)
    m, scored = instance.node_count, twin_sources(instance)
    assert problem.node_count == m + len(scored)
    assert problem.edge_count == problem.node_count * (problem.node_count - 1) // 2  # complete
    assert (problem.start, problem.goal, problem.speed_mps) == (0, m - 1, 1.0)
    assert problem.time_budget_s == instance.budget
    graph = RouteGraph.from_problem(problem)
    xy = problem.nodes_m[:, :2]
    # Times are the Euclidean distances (no task time), twins sit on their node.
    distance = np.linalg.norm(xy[:, None] - xy[None, :], axis=2)
    off = ~np.eye(problem.node_count, dtype=bool)
    np.testing.assert_allclose(graph.time_s[off], distance[off])
    np.testing.assert_allclose(xy[m:], instance.xy[scored])
    # The only weights are the task edges node - twin, worth the node's score.
    assert problem.has_task.sum() == len(scored)
    np.testing.assert_array_equal(graph.weight[scored, m + np.arange(len(scored))], instance.scores[scored])
    assert graph.weight.sum() == pytest.approx(2 * instance.scores[scored].sum())


@settings(max_examples=25, deadline=None)
@given(instance=instances(), seed=st.integers(0, 2**31 - 1))
def test_a_route_scores_what_it_collects(instance: Orienteering, seed: int) -> None:
    """DE's route is feasible; its weight is the score of the nodes it collects, each once, and
    flying the collected nodes in route order, directly, fits the budget."""
    problem = orienteering_route_problem(instance)
    result = plan_route(problem, "de", np.random.default_rng(seed))
    if not result.feasible:
        assert np.linalg.norm(instance.xy[0] - instance.xy[-1]) > instance.budget + 1e-6
        return
    assert_simple_usable_path(result.nodes, problem)
    got = visited(result.nodes, instance)
    assert len(set(got)) == len(got)
    assert orienteering_score(result.nodes, instance) == pytest.approx(result.weight)
    tour = instance.xy[[0, *got, instance.node_count - 1]]
    assert np.linalg.norm(np.diff(tour, axis=0), axis=1).sum() <= instance.budget + 1e-6


def brute_force_orienteering(instance: Orienteering) -> float:
    """The best score by trying every ordered subset of the scored nodes (tiny instances)."""
    d = np.linalg.norm(instance.xy[:, None] - instance.xy[None, :], axis=2)
    end, best = instance.node_count - 1, 0.0
    scored = list(twin_sources(instance))
    for k in range(1, len(scored) + 1):
        for order in itertools.permutations(scored, k):
            path = [0, *order, end]
            if sum(d[a, b] for a, b in itertools.pairwise(path)) <= instance.budget + 1e-6:
                best = max(best, float(instance.scores[list(order)].sum()))
    return best


@settings(max_examples=15, deadline=None)
@given(instance=instances(), seed=st.integers(0, 2**31 - 1))
def test_de_finds_the_optimum_of_tiny_orienteering_problems(instance: Orienteering, seed: int) -> None:
    if np.linalg.norm(instance.xy[0] - instance.xy[-1]) > instance.budget:
        return
    result = plan_route(orienteering_route_problem(instance), "de", np.random.default_rng(seed))
    assert orienteering_score(result.nodes, instance) == pytest.approx(brute_force_orienteering(instance))


@pytest.mark.parametrize(("name", "budget"), [("2", 15), ("2", 20), ("2", 45), ("1", 25), ("3", 30)])
def test_de_reaches_the_best_known_score(name: str, budget: int) -> None:
    instance = read_orienteering(DATA / f"tsiligirides_{name}.txt")
    result = plan_route(orienteering_route_problem(instance, budget), "de", np.random.default_rng(0))
    assert result.feasible
    assert orienteering_score(result.nodes, instance) == BEST_KNOWN[name][str(budget)]
