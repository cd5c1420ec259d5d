"""The route-reordering moves of the local search (2-opt, or-opt) and its kick."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_problem
from hypothesis import given, settings
from hypothesis import strategies as st
from test_routes import assert_simple_usable_path

from auv_mission.services.route_planner.local_search import (
    _apply_reorder,
    _or_opt_moves,
    _shorten,
    _two_opt_moves,
    kick,
)
from auv_mission.services.route_planner.orienteering import Orienteering, orienteering_route_problem
from auv_mission.services.route_planner.planner import plan_route
from auv_mission.services.route_planner.routes import RouteGraph, route_totals


def _random_route(graph: RouteGraph, rng: np.random.Generator, inner: int) -> list[int]:
    others = [
        v for v in rng.permutation(graph.n).tolist() if v not in (graph.problem.start, graph.problem.goal)
    ]
    return [graph.problem.start, *others[:inner], graph.problem.goal]


def _totals(route: list[int], graph: RouteGraph) -> tuple[float, float]:
    w, t = route_totals(np.array([route]), graph)
    return float(w[0]), float(t[0])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nodes=st.integers(4, 14), inner=st.integers(1, 12))
def test_reordering_moves_say_what_they_change(seed: int, nodes: int, inner: int) -> None:
    """On a complete graph (orienteering form), each 2-opt and or-opt move's weight and time
    change are those of the route it makes, which keeps the route's nodes."""
    rng = np.random.default_rng(seed)
    instance = Orienteering(rng.uniform(0, 10, (nodes, 2)), np.r_[0, rng.integers(1, 9, nodes - 2), 0], 1e9)
    graph = RouteGraph.from_problem(orienteering_route_problem(instance))
    route = _random_route(graph, rng, inner)
    w0, t0 = _totals(route, graph)
    checked = 0
    for kind, (dw, dt, _dr, *where) in (
        ("2-opt", _two_opt_moves(route, graph)),
        ("or-opt", _or_opt_moves(route, graph)),
    ):
        for k in np.flatnonzero(np.isfinite(dt)):
            moved = _apply_reorder(route, kind, [int(v[k]) for v in where])
            assert sorted(moved) == sorted(route)
            assert (moved[0], moved[-1]) == (route[0], route[-1])
            w, t = _totals(moved, graph)
            assert w == pytest.approx(w0 + dw[k], abs=1e-9)
            assert t == pytest.approx(t0 + dt[k], abs=1e-9)
            checked += 1
    if len(route) >= 5:  # some 2-opt move always exists on a complete graph
        assert checked > 0


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), nodes=st.integers(4, 14), inner=st.integers(1, 12))
def test_shorten_never_lengthens_nor_loses_weight(seed: int, nodes: int, inner: int) -> None:
    rng = np.random.default_rng(seed)
    instance = Orienteering(rng.uniform(0, 10, (nodes, 2)), np.r_[0, rng.integers(1, 9, nodes - 2), 0], 1e9)
    graph = RouteGraph.from_problem(orienteering_route_problem(instance))
    route = _random_route(graph, rng, inner)
    short = _shorten(route, graph, "weight", (1.0, 1.0))
    (w0, t0), (w1, t1) = _totals(route, graph), _totals(short, graph)
    assert sorted(short) == sorted(route)
    assert w1 >= w0 - 1e-9
    assert t1 <= t0 + 1e-9


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), drops=st.integers(1, 4))
def test_a_kick_keeps_a_simple_path_over_edges(seed: int, drops: int) -> None:
    problem = random_problem(seed, nodes=12, extra_edges=20, tasks=4, budget_factor=3.0)
    graph = RouteGraph.from_problem(problem)
    rng = np.random.default_rng(seed)
    route = plan_route(problem, "de", rng).nodes
    if not route:
        return
    kicked = kick(route, graph, rng, drops)
    assert_simple_usable_path(kicked, problem)
    assert set(kicked) <= set(route)
