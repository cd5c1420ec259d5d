"""The exact route planner: the route problem as a mixed-integer program (HiGHS).

Variables: ``y_a in {0, 1}`` for each direction ``a = (i, j)`` of each usable edge. Constraints:

- flow: ``out(v) - in(v)`` is 1 at the start, -1 at the goal, 0 elsewhere;
- each node entered at most once (``in(v) <= 1``; none into the start), so a node is not
  visited twice; each edge used in at most one direction;
- budget: ``sum t_a y_a <= T_budget`` (eq. 16-17);
- subtour elimination: a solution may close cycles apart from the path; such a cycle's node set
  ``S`` violates ``y(delta_in(S)) >= x_k`` for its nodes ``k`` (``x_k = in(k)``: a visited node
  must be entered from outside any set without the start), the generalised subtour elimination
  constraint. These rows are added as needed.

Objective: ``max sum w_a y_a + eps sum t_a y_a`` with ``eps = 1e-4 / T_budget``, so among routes
of equal weight the one using more of the budget wins (eq. 17's tie-break) while no weight
difference above ``1e-4`` can be traded for time.

:func:`solve_exact` solves it by :mod:`branch_cut` (highspy): cuts separated on the linear
relaxation first (minimum cuts), then MIP rounds started from Differential Evolution's route,
each cyclic solution cut and the MIP solved again. :func:`solve_exact_reference` is the first
formulation, kept to compare with: ``scipy.optimize.milp`` rounds with only the cycles of each
integer solution cut.

Under a time limit the planner returns the best route it has met (DE's, or the path part of a
solution: a subset of its arcs that still joins start and goal, so a feasible route) with
``optimal`` false.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import csr_matrix, vstack

from auv_mission.services.route_planner import branch_cut
from auv_mission.services.route_planner.cuts import split_arcs
from auv_mission.services.route_planner.routes import TIME_TOLERANCE_S, RouteGraph

TIE_BREAK = 1e-4
"""Weight the whole budget is worth in the objective: breaks ties towards using more of it."""
MIP_REL_GAP = 1e-7
"""HiGHS stops when its bound is within this relative gap of the route found: "proved optimal"."""


@dataclass(frozen=True)
class ExactResult:
    route: list[int]
    optimal: bool
    rounds: int
    cuts: int
    message: str


def _arcs(
    graph: RouteGraph, forward_s: NDArray[np.float64], backward_s: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Tails, heads, edge index and time of the arcs that can lie on a route within the budget.

    Arc ``i -> j`` of a usable edge is kept only if ``d(start, i) + t_ij + d(j, goal) <= budget``
    (shortest times): no route within the budget can use another. Both directions of an edge
    are kept together (the "each edge once" rows pair them). ``forward_s``/``backward_s``: each
    edge's time from ``u`` to ``v`` and back (the graph's own times must not exceed either, so
    that its shortest times stay lower bounds).
    """
    p = graph.problem
    usable = np.flatnonzero(~p.excluded)
    u, v = p.edges[usable, 0], p.edges[usable, 1]
    t_uv, t_vu = forward_s[usable], backward_s[usable]
    from_start = graph.from_start_s
    limit = p.time_budget_s + TIME_TOLERANCE_S
    forward = from_start[u] + t_uv + graph.to_goal_s[v] <= limit
    backward = from_start[v] + t_vu + graph.to_goal_s[u] <= limit
    keep = forward | backward
    u, v, usable = u[keep], v[keep], usable[keep]
    times = np.concatenate([t_uv[keep], t_vu[keep]])
    return np.concatenate([u, v]), np.concatenate([v, u]), np.concatenate([usable, usable]), times


def _base_constraints(
    graph: RouteGraph, tail: NDArray[np.int64], head: NDArray[np.int64], times: NDArray[np.float64]
) -> list[LinearConstraint]:
    p = graph.problem
    n, arcs = p.node_count, len(tail)
    cols = np.arange(arcs)
    out_m = csr_matrix((np.ones(arcs), (tail, cols)), shape=(n, arcs))
    in_m = csr_matrix((np.ones(arcs), (head, cols)), shape=(n, arcs))
    balance = np.zeros(n)
    balance[p.start] += 1.0
    balance[p.goal] -= 1.0
    in_cap = np.ones(n)
    in_cap[p.start] = 0.0
    out_cap = np.ones(n)
    out_cap[p.goal] = 0.0
    half = arcs // 2
    once = csr_matrix((np.ones(arcs), (np.concatenate([np.arange(half)] * 2), cols)), shape=(half, arcs))
    return [
        LinearConstraint(out_m - in_m, balance, balance),
        LinearConstraint(in_m, 0.0, in_cap),
        LinearConstraint(out_m, 0.0, out_cap),
        LinearConstraint(once, 0.0, 1.0),
        LinearConstraint(times[np.newaxis, :], -np.inf, p.time_budget_s + TIME_TOLERANCE_S),
    ]


_split = split_arcs


def _subtour_cuts(
    nodes: list[int], tail: NDArray[np.int64], head: NDArray[np.int64], start: int
) -> tuple[csr_matrix, NDArray[np.float64]]:
    """Subtour elimination rows ``A y <= b`` for the node set ``S``.

    Without the start: the generalised form, one row per ``k`` in ``S``,
    ``sum_{a inside S} y_a - sum_{v in S, v != k} in(v) <= 0`` (if ``k`` is visited, an arc must
    enter ``S`` from outside). With the start (only the triangles cut up front): the plain form
    ``sum_{a inside S} y_a <= |S| - 1``, as a path from the start may lie wholly inside ``S``.
    """
    members = np.asarray(nodes)
    inside = (np.isin(tail, members) & np.isin(head, members)).astype(float)
    if start in nodes:
        return csr_matrix(inside[np.newaxis, :]), np.array([len(nodes) - 1.0])
    rows = []
    for k in members:
        entering_others = (np.isin(head, members) & (head != k)).astype(float)
        rows.append(inside - entering_others)
    return csr_matrix(np.array(rows)), np.zeros(len(rows))


@contextmanager
def _native_stdout_silenced() -> Iterator[None]:
    """HiGHS sometimes writes debug lines straight to file descriptor 1 even with ``disp`` off;
    that would break ``--json`` (one document on stdout). Point fd 1 at /dev/null meanwhile."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _checked_times(
    graph: RouteGraph, directed_times_s: tuple[NDArray[np.float64], NDArray[np.float64]] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each edge's time from ``u`` to ``v`` and back: ``directed_times_s`` (checked against the
    problem's, which the graph's pruning bounds come from), else the problem's own (its
    ``travel_back_s`` where it gives one)."""
    p = graph.problem
    if directed_times_s is None:
        return p.times_s, p.times_back_s
    forward_s, backward_s = directed_times_s
    if np.any(np.maximum(p.times_s, p.times_back_s) > np.minimum(forward_s, backward_s) + 1e-9):
        raise ValueError("directed_times_s: the problem's edge times must not exceed either direction's")
    return forward_s, backward_s


def _unsolvable(graph: RouteGraph, arcs: int) -> ExactResult | None:
    """The answer when there is nothing to search: start at the goal, or the goal out of reach."""
    p = graph.problem
    if p.start == p.goal:
        return ExactResult([p.start], True, 0, 0, "start is the goal")
    if arcs == 0 or not np.isfinite(graph.to_goal_s[p.start]):
        return ExactResult([], True, 0, 0, "the goal cannot be reached")
    if graph.to_goal_s[p.start] > p.time_budget_s + TIME_TOLERANCE_S:
        return ExactResult([], True, 0, 0, "the goal cannot be reached within the budget")
    return None


def _warm_route(graph: RouteGraph, deadline_s: float | None = None) -> list[int]:
    """Differential Evolution's route (the default configuration, seed 0): the MIP's start; its
    best so far at ``deadline_s`` (a ``time.monotonic()`` instant)."""
    from auv_mission.common.scenario import RoutePlannerConfig
    from auv_mission.services.route_planner.de import DifferentialEvolution

    solver = DifferentialEvolution(graph, RoutePlannerConfig(), np.random.default_rng(0), deadline_s)
    return list(solver.solve().route)


def solve_exact(
    graph: RouteGraph,
    time_limit_s: float = 60.0,
    max_rounds: int = 1000,
    directed_times_s: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    warm_start: bool = True,
    deadline_s: float | None = None,
) -> ExactResult:
    """The optimal route (module docstring), or the best found within ``time_limit_s``.

    ``directed_times_s``: each edge's time (task included) from ``u`` to ``v`` and from ``v`` to
    ``u``, when they differ (a current); the problem's own times must be at most the smaller.
    ``warm_start``: start the MIP from Differential Evolution's route (only a start: the proof
    does not depend on it). ``rounds`` counts the relaxations solved, linear and MIP;
    ``max_rounds`` caps them (the best route so far is then returned, not proved).
    ``deadline_s`` (a ``time.monotonic()`` instant, ``None``: none) also stops the warm start's
    search (the caller caps ``time_limit_s`` by it).
    """
    started = time.monotonic()
    p = graph.problem
    if p.start == p.goal:
        return ExactResult([p.start], True, 0, 0, "start is the goal")
    forward_s, backward_s = _checked_times(graph, directed_times_s)
    tail, head, edge, arc_times = _arcs(graph, forward_s, backward_s)
    if (answer := _unsolvable(graph, len(tail))) is not None:
        return answer
    if time_limit_s <= 0.0 or max_rounds < 1:
        return ExactResult([], False, 0, 0, "stopped at the time or round limit: no route")
    cost = -(p.weights[edge] + (TIE_BREAK / p.time_budget_s) * arc_times)
    model = branch_cut.ArcModel(tail, head, arc_times, cost, p.start, p.goal, p.node_count)
    start_route = _warm_route(graph, deadline_s) if warm_start else None
    if start_route:
        y = model.route_vector(start_route)
        if y is None or arc_times @ y > p.time_budget_s + TIME_TOLERANCE_S:
            start_route = None  # over the directed times (or the pruned arcs): not a start
    left = time_limit_s - (time.monotonic() - started)
    with _native_stdout_silenced():
        outcome = branch_cut.solve(
            model, p.time_budget_s + TIME_TOLERANCE_S, left, max_rounds, start_route, MIP_REL_GAP
        )
    route = outcome.route or []
    if route and (route[0] != p.start or route[-1] != p.goal or len(set(route)) != len(route)):
        raise AssertionError(f"branch_cut returned no simple start-goal path: {route}")
    return ExactResult(route, outcome.optimal, outcome.rounds, outcome.cuts, outcome.message)


def solve_exact_reference(
    graph: RouteGraph,
    time_limit_s: float = 60.0,
    max_rounds: int = 500,
    directed_times_s: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> ExactResult:
    """The first formulation (module docstring), for comparison: the optimal route, or the path
    part of the last solution within ``time_limit_s``; ``rounds`` counts MIP solves.

    ``directed_times_s``: each edge's time (task included) from ``u`` to ``v`` and from ``v`` to
    ``u``, when they differ (a current); the problem's own times must be at most the smaller.
    """
    p = graph.problem
    if p.start == p.goal:
        return ExactResult([p.start], True, 0, 0, "start is the goal")
    forward_s, backward_s = _checked_times(graph, directed_times_s)
    tail, head, edge, arc_times = _arcs(graph, forward_s, backward_s)
    if len(tail) == 0 or not np.isfinite(graph.to_goal_s[p.start]):
        return ExactResult([], True, 0, 0, "the goal cannot be reached")
    if graph.to_goal_s[p.start] > p.time_budget_s + TIME_TOLERANCE_S:
        return ExactResult([], True, 0, 0, "the goal cannot be reached within the budget")
    arcs = len(tail)
    objective = -(p.weights[edge] + (TIE_BREAK / p.time_budget_s) * arc_times)
    constraints = _base_constraints(graph, tail, head, arc_times)

    cut_rows: list[tuple[csr_matrix, NDArray[np.float64]]] = []
    deadline = time.monotonic() + time_limit_s
    best_path: list[int] = []
    for rounds in range(1, max_rounds + 1):
        left = deadline - time.monotonic()
        if left <= 0.0:
            break
        cuts = list(constraints)
        if cut_rows:
            matrix = vstack([rows for rows, _ in cut_rows]).tocsr()
            cuts.append(LinearConstraint(matrix, -np.inf, np.concatenate([rhs for _, rhs in cut_rows])))
        with _native_stdout_silenced():
            result = milp(
                objective,
                constraints=cuts,
                integrality=np.ones(arcs),
                bounds=Bounds(0.0, 1.0),
                options={"time_limit": left, "disp": False, "mip_rel_gap": MIP_REL_GAP},
            )
        if result.x is None:
            if result.status == 2:  # infeasible: no route within the budget
                return ExactResult([], True, rounds, len(cut_rows), "no route within the budget")
            break
        chosen = np.flatnonzero(result.x > 0.5)
        path, cycles = _split(chosen, tail, head, p.start, p.goal)
        if path[-1] == p.goal:
            best_path = path
        if not cycles:
            return ExactResult(path, result.status == 0, rounds, len(cut_rows), str(result.message))
        cut_rows.extend(_subtour_cuts(cycle, tail, head, p.start) for cycle in cycles)
    return ExactResult(
        best_path, False, rounds, len(cut_rows), "stopped at the time or round limit: best route so far"
    )
