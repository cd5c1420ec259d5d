"""Routes on a route problem as arrays: the graph, the random-key decoder and the scores.

A route (section 4, eq. 15) is a simple path from the start to the goal: no node twice, hence no
edge twice, only existing and not-excluded edges. Routes travel as ``(P, N)`` integer arrays of
node indices padded with -1 (``N`` nodes: no simple path is longer).

The objective (eq. 16-17): the largest total weight with total time within the budget, ties
broken by the smaller ``|T_route - T_budget|``. The paper's route cost (eq. 22-23) can be chosen
instead: ``C = phi1 * |T_route - T_budget| + phi2 * sum(risk / priority)`` over the route's task
edges, minimised (its ``sum T_compute`` term is the same for every candidate route and drops out).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from auv_mission.common.route_problem import RouteProblem

TIME_TOLERANCE_S = 1e-6
"""Route times within this of the budget count as within it (float sums)."""

OBJECTIVES = ("weight", "paper-cost")


@dataclass(frozen=True, eq=False)
class RouteGraph:
    """Dense ``(N, N)`` views of a problem's usable (not excluded) edges.

    ``edge_of[i, j]`` is the edge index or -1; ``time_s``/``weight``/``risk_per_priority`` hold
    the edge's values (``inf``/0/0 where there is no edge), ``time_s[i, j]`` its time from ``i``
    to ``j`` (the problem's ``travel_back_s`` makes it differ from ``time_s[j, i]``: a route is
    then timed in the direction it takes each edge); ``to_goal_s[v]`` and
    ``from_start_s[v]`` are the shortest times from ``v`` to the goal and from the start to ``v``
    (``inf`` where there is no way).
    """

    problem: RouteProblem
    edge_of: NDArray[np.int64]
    time_s: NDArray[np.float64]
    weight: NDArray[np.float64]
    risk_per_priority: NDArray[np.float64]
    to_goal_s: NDArray[np.float64]
    from_start_s: NDArray[np.float64]
    rate: NDArray[np.float64]
    """Weight per second of each edge, scaled to [0, 1] (0 where there is no edge)."""
    lookahead_rate: NDArray[np.float64]
    """Per step ``c -> v``: the better of its own weight per second and that of ``c -> v -> u``
    over ``v``'s best next steps ``u``, scaled per ``c`` so that ``c``'s best step is 1
    (:func:`lookahead_rate`)."""

    @classmethod
    def from_problem(cls, problem: RouteProblem) -> RouteGraph:
        n = problem.node_count
        usable = np.flatnonzero(~problem.excluded)
        u, v = problem.edges[usable, 0], problem.edges[usable, 1]
        edge_of = np.full((n, n), -1, dtype=np.int64)
        edge_of[u, v] = usable
        edge_of[v, u] = usable
        forward, backward = problem.times_s[usable], problem.times_back_s[usable]
        time_s = np.full((n, n), np.inf)
        time_s[u, v] = forward  # from u to v; the same both ways unless the problem is directed
        time_s[v, u] = backward
        weight = np.zeros((n, n))
        weight[u, v] = weight[v, u] = problem.weights[usable]
        rp = np.where(
            problem.has_task, problem.risk_pct / np.where(problem.has_task, problem.priority, 1.0), 0.0
        )
        risk_per_priority = np.zeros((n, n))
        risk_per_priority[u, v] = risk_per_priority[v, u] = rp[usable]
        # Dijkstra wants explicit zero-time edges kept: shift by a tiny epsilon, then remove it.
        graph = csr_matrix(
            (
                np.concatenate([forward, backward]) + 1e-12,
                (np.concatenate([u, v]), np.concatenate([v, u])),
            ),
            shape=(n, n),
        )
        # Directed: from the start along the arcs, to the goal against them (the reversed graph).
        to_goal = np.asarray(dijkstra(graph.T.tocsr(), directed=True, indices=problem.goal), dtype=float)
        from_start = np.asarray(dijkstra(graph, directed=True, indices=problem.start), dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            rate = np.where(np.isfinite(time_s), weight / np.maximum(time_s, 1e-9), 0.0)
        top = rate.max(initial=0.0)
        rate = rate / top if top > 0 else rate
        return cls(
            problem,
            edge_of,
            time_s,
            weight,
            risk_per_priority,
            to_goal,
            from_start,
            rate,
            lookahead_rate(time_s, weight),
        )

    @property
    def n(self) -> int:
        return self.problem.node_count

    @property
    def budget_s(self) -> float:
        return self.problem.time_budget_s

    def neighbours(self, node: int) -> NDArray[np.int64]:
        return np.flatnonzero(self.edge_of[node] >= 0)


def lookahead_rate(
    time_s: NDArray[np.float64], weight: NDArray[np.float64], branches: int = 8
) -> NDArray[np.float64]:
    """Weight per second of each step ``c -> v`` looking one step further: the larger of
    ``w_cv / t_cv`` and ``(w_cv + w_vu) / (t_cv + t_vu)`` over the ``branches`` steps ``v -> u``
    (``u != c``) of most weight per second (times of eq. 16; a zero time counts as a thousandth
    of the median step). Scaled per row ``c`` to [0, 1]: the decoder compares the steps out of
    one node, so each node's best step gets 1 wherever it lies. A step onto a node that opens onto
    a task edge is then worth taking too, even when that step itself carries nothing."""
    n = len(time_s)
    finite = np.isfinite(time_s)
    positive = time_s[finite & (time_s > 0)]
    floor = 1e-3 * float(np.median(positive)) if positive.size else 1e-9
    t = np.where(finite, np.maximum(time_s, floor), np.inf)
    one = np.where(finite, weight / t, 0.0)
    if n < 3:
        best = one
    else:
        k = min(branches, n - 1)
        top = np.argpartition(-one, k - 1, axis=1)[:, :k]  # (v, k): v's best next steps u
        rows = np.arange(n)[:, np.newaxis]
        w_vu, t_vu = weight[rows, top], t[rows, top]
        with np.errstate(invalid="ignore"):
            two = (weight[:, :, np.newaxis] + w_vu[np.newaxis]) / (t[:, :, np.newaxis] + t_vu[np.newaxis])
        ok = (
            finite[:, :, np.newaxis]
            & np.isfinite(t_vu)[np.newaxis]
            & (top[np.newaxis] != rows[:, :, np.newaxis])
        )
        best = np.maximum(one, np.where(ok, two, 0.0).max(axis=2))
    top_of_row = best.max(axis=1, keepdims=True)
    return np.where(top_of_row > 0, best / np.where(top_of_row > 0, top_of_row, 1.0), 0.0)


@dataclass(frozen=True, eq=False)
class Decoded:
    """A decoded population: ``routes (P, N)`` padded with -1, and per route its ``length``
    (nodes), whether it ends at the goal (``reached``), ``weight_sum`` and ``time_s``."""

    routes: NDArray[np.int64]
    length: NDArray[np.int64]
    reached: NDArray[np.bool_]
    weight_sum: NDArray[np.float64]
    time_s: NDArray[np.float64]

    def rows(self, which: slice) -> Decoded:
        return Decoded(
            self.routes[which],
            self.length[which],
            self.reached[which],
            self.weight_sum[which],
            self.time_s[which],
        )

    def where(self, take: NDArray[np.bool_], other: Decoded) -> Decoded:
        """Row by row: ``other``'s route where ``take``, else this one's."""
        return Decoded(
            np.where(take[:, np.newaxis], other.routes, self.routes),
            np.where(take, other.length, self.length),
            np.where(take, other.reached, self.reached),
            np.where(take, other.weight_sum, self.weight_sum),
            np.where(take, other.time_s, self.time_s),
        )


def decode(
    keys: NDArray[np.float64],
    graph: RouteGraph,
    budget_aware: bool = True,
    greed: float = 0.0,
    lookahead: bool = False,
    closed: NDArray[np.bool_] | None = None,
) -> Decoded:
    """Random keys ``(P, N)`` to routes, the whole population at once (section 4.1 i).

    From the start, each route steps to the not yet visited neighbour with the highest key, until
    it steps onto the goal. ``budget_aware`` (the default, our decoder) only offers neighbours
    ``v`` with ``time + t(cur, v) + shortest_time(v, goal) <= budget``, so every route that
    reaches the goal is within the budget. Without it (the paper's decoder, for comparison) a
    route may overrun the budget and is then infeasible. A route that runs into a dead end (no
    neighbour left) does not reach the goal and is infeasible. ``greed`` adds that much of each
    edge's scaled weight per second (:attr:`RouteGraph.rate`, or with ``lookahead``
    :attr:`RouteGraph.lookahead_rate`) to the keys when choosing. ``closed`` ``(P, E)``: edges
    each route may not take (a team's task edges another vehicle of the row has taken already).
    """
    pop, n = keys.shape
    start, goal, budget = graph.problem.start, graph.problem.goal, graph.budget_s
    routes = np.full((pop, n), -1, dtype=np.int64)
    routes[:, 0] = start
    cur = np.full(pop, start, dtype=np.int64)
    # The keys with visited nodes at -inf: one array says both "preferred" and "still free".
    open_keys = np.array(keys, dtype=float)
    open_keys[:, start] = -np.inf
    bias = greed * (graph.lookahead_rate if lookahead else graph.rate) if greed != 0.0 else None
    time_s = np.zeros(pop)
    weight_sum = np.zeros(pop)
    idx = np.flatnonzero(np.full(pop, start != goal))
    # A step c -> v must exist and (budget-aware) leave time to reach the goal:
    # time + t(c, v) + shortest_time(v, goal) <= budget.
    through = graph.time_s + graph.to_goal_s[np.newaxis, :] if budget_aware else graph.time_s
    room = budget + TIME_TOLERANCE_S if budget_aware else np.finfo(float).max  # inf <= room: no edge
    for step in range(1, n):
        if idx.size == 0:
            break
        c = cur[idx]
        preference = open_keys[idx] if bias is None else open_keys[idx] + bias[c]
        preference = np.where(through[c] <= (room - time_s[idx])[:, np.newaxis], preference, -np.inf)
        if closed is not None:
            edge = graph.edge_of[c]
            shut = closed[idx[:, np.newaxis], np.maximum(edge, 0)] & (edge >= 0)
            preference = np.where(shut, -np.inf, preference)
        choice = np.argmax(preference, axis=1)
        moves = preference[np.arange(idx.size), choice] > -np.inf
        if not moves.all():  # the others: a dead end, short of the goal
            idx, c, choice = idx[moves], c[moves], choice[moves]
        time_s[idx] += graph.time_s[c, choice]
        weight_sum[idx] += graph.weight[c, choice]
        cur[idx] = choice
        open_keys[idx, choice] = -np.inf
        routes[idx, step] = choice
        idx = idx[choice != goal]
    length = (routes >= 0).sum(axis=1)
    reached = cur == goal
    return Decoded(routes, length, reached, weight_sum, time_s)


def route_edges(decoded: Decoded, graph: RouteGraph) -> NDArray[np.bool_]:
    """``(P, E)``: the edges each decoded route takes."""
    pop = len(decoded.routes)
    a, b = decoded.routes[:, :-1], decoded.routes[:, 1:]
    step = (a >= 0) & (b >= 0)
    rows = np.broadcast_to(np.arange(pop)[:, np.newaxis], a.shape)[step]
    taken = np.zeros((pop, graph.problem.edge_count), dtype=bool)
    taken[rows, graph.edge_of[a[step], b[step]]] = True
    return taken


def feasible(decoded: Decoded, graph: RouteGraph) -> NDArray[np.bool_]:
    """Routes that end at the goal within the budget."""
    return decoded.reached & (decoded.time_s <= graph.budget_s + TIME_TOLERANCE_S)


def route_totals(
    routes: NDArray[np.int64], graph: RouteGraph
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(weight, time_s)`` sums of padded routes ``(P, L)``."""
    a, b = routes[:, :-1], routes[:, 1:]
    step = (a >= 0) & (b >= 0)
    a, b = np.where(step, a, 0), np.where(step, b, 0)
    weight = np.where(step, graph.weight[a, b], 0.0).sum(axis=1)
    time_s = np.where(step, graph.time_s[a, b], 0.0).sum(axis=1)
    return weight, time_s


def scores(
    decoded: Decoded, graph: RouteGraph, objective: str = "weight", phi: tuple[float, float] = (1.0, 1.0)
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(primary, secondary)`` to maximise lexicographically; infeasible routes get ``-inf``.

    ``"weight"``: (total weight, total time): the weight, then the time closest to the budget.
    ``"paper-cost"``: (-C of eq. 23, total time).
    """
    ok = feasible(decoded, graph)
    a, b = decoded.routes[:, :-1], decoded.routes[:, 1:]
    step = (a >= 0) & (b >= 0)
    risk = np.where(step, graph.risk_per_priority[np.where(step, a, 0), np.where(step, b, 0)], 0.0)
    primary = objective_value(decoded.weight_sum, decoded.time_s, risk.sum(axis=1), graph, objective, phi)
    return np.where(ok, primary, -np.inf), np.where(ok, decoded.time_s, -np.inf)


def objective_value(
    weight: NDArray[np.float64] | float,
    time_s: NDArray[np.float64] | float,
    risk_per_priority: NDArray[np.float64] | float,
    graph: RouteGraph,
    objective: str,
    phi: tuple[float, float],
) -> NDArray[np.float64]:
    """The primary score of routes with these totals: the weight (eq. 17), or -C (eq. 23)."""
    if objective == "weight":
        return np.array(weight, dtype=float)
    if objective == "paper-cost":
        cost = phi[0] * np.abs(np.asarray(time_s) - graph.budget_s) + phi[1] * np.asarray(risk_per_priority)
        return np.asarray(-cost, dtype=float)
    raise ValueError(f"unknown objective {objective!r}: use one of {', '.join(OBJECTIVES)}")


def better(
    primary: NDArray[np.float64],
    secondary: NDArray[np.float64],
    than_primary: NDArray[np.float64],
    than_secondary: NDArray[np.float64],
    or_equal: bool = True,
) -> NDArray[np.bool_]:
    """Lexicographic comparison with a relative tolerance on the primary score."""
    tol = 1e-9 * np.maximum(np.abs(than_primary), 1.0)
    tol = np.where(np.isfinite(tol), tol, 0.0)
    up = primary > than_primary + tol
    with np.errstate(invalid="ignore"):  # -inf - -inf: two infeasible routes, not a tie
        tie = np.abs(primary - than_primary) <= tol
    if or_equal:
        return np.asarray(up | (tie & (secondary >= than_secondary)) | (primary == than_primary), dtype=bool)
    return np.asarray(up | (tie & (secondary > than_secondary)), dtype=bool)


def strictly_better(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """``(primary, secondary)`` pair ``a`` beats ``b`` (the scalar form of :func:`better`)."""
    return bool(
        better(np.array([a[0]]), np.array([a[1]]), np.array([b[0]]), np.array([b[1]]), or_equal=False)[0]
    )
