"""The route planners behind one call: ``plan_route(problem, "de" | "exact", ...)``.

This is what the command line (``auv-mission route``) and, later, the route planner service call.
Both planners answer the same :class:`RouteResult`, so either can stand in for the other.

A team problem (``vehicles``: :mod:`team`) is solved for all vehicles at once by team DE or the
exact team planner (:mod:`team_exact`, started from team DE's team); the result's ``routes``
hold one :class:`VehicleRoute` each, its totals are the team's (the weight of the union of the
routes' edges, the sum of their times, the tasks done) and its ``nodes`` are empty.

Given a deadline (``deadline_s``, the bus request's, an instant on the clock of
:mod:`auv_mission.common.deadlines`: ``now_s``, the monotonic clock), DE returns its best route so
far when it passes (its message says "stopped at the deadline") and the exact planner's time
limit is capped by it (the time left read on that clock too); a plan whose deadline has passed
before it starts, or an exact plan with no route by then, raises :class:`DeadlineError`.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auv_mission.common import deadlines
from auv_mission.common.deadlines import DeadlineError, passed
from auv_mission.common.route_problem import RouteProblem
from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.services.route_planner.de import STOPPED, DifferentialEvolution
from auv_mission.services.route_planner.exact import solve_exact
from auv_mission.services.route_planner.routes import TIME_TOLERANCE_S, RouteGraph
from auv_mission.services.route_planner.team import Team, TeamDE, TeamGraph
from auv_mission.services.route_planner.team_exact import solve_team_exact

PLANNERS = ("de", "exact")


class RoutePlannerError(RuntimeError):
    """A planner produced a route that cannot be used (a bug in that planner, reported as such)."""


@dataclass(frozen=True)
class VehicleRoute:
    """One vehicle's route of a team result: its edges' weight (shared plain edges count for
    each vehicle here, once in the team's total) and time, and each edge's expected time."""

    vehicle: str
    nodes: list[int]
    weight: float
    time_s: float
    tasks: int
    feasible: bool
    edge_times_s: list[float]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class RouteResult:
    """A planned route and how it was found (the output of docs/contracts.md, plus diagnostics).

    ``edge_times_s`` are the expected times of the route's edges (eq. 3): the vehicle's ``T_exp``.
    """

    nodes: list[int]
    weight: float
    time_s: float
    tasks: int
    feasible: bool
    optimal: bool
    cpu_s: float
    planner: str
    edge_times_s: list[float] = field(default_factory=list)
    generations: int = 0
    evaluations: int = 0
    message: str = ""
    routes: list[VehicleRoute] = field(default_factory=list)
    """A team problem's routes, one per vehicle (empty for one vehicle)."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of docs/contracts.md (``auv-mission route --json``)."""
        team = {"routes": [r.to_dict() for r in self.routes]} if self.routes else {}
        return team | {
            "nodes": self.nodes,
            "weight": self.weight,
            "time_s": self.time_s,
            "tasks": self.tasks,
            "feasible": self.feasible,
            "cpu_s": self.cpu_s,
            "optimal": self.optimal,
        }


def route_result(
    route: list[int], problem: RouteProblem, graph: RouteGraph, planner: str, cpu_s: float, **extra: Any
) -> RouteResult:
    """Totals of ``route`` (empty: no feasible route) as a :class:`RouteResult`."""
    if not route:
        return RouteResult([], 0.0, 0.0, 0, False, bool(extra.pop("optimal", False)), cpu_s, planner, **extra)
    a, b = np.array(route[:-1], dtype=np.int64), np.array(route[1:], dtype=np.int64)
    edges = graph.edge_of[a, b]
    if (
        (edges < 0).any()
        or problem.excluded[np.maximum(edges, 0)].any()
        or len(set(route)) != len(route)
        or route[0] != problem.start
        or route[-1] != problem.goal
    ):
        raise RoutePlannerError(
            f"planner {planner} returned a route that is not a simple path from {problem.start} to "
            f"{problem.goal} over the problem's edges: {route}"
        )
    times = graph.time_s[a, b]
    total = float(times.sum())
    return RouteResult(
        nodes=[int(v) for v in route],
        weight=float(graph.weight[a, b].sum()),
        time_s=total,
        tasks=int(problem.has_task[edges].sum()),
        feasible=total <= problem.time_budget_s + TIME_TOLERANCE_S,
        cpu_s=cpu_s,
        planner=planner,
        edge_times_s=[float(t) for t in times],
        **extra,
    )


def plan_route(
    problem: RouteProblem,
    planner: str = "de",
    rng: np.random.Generator | None = None,
    options: RoutePlannerConfig | None = None,
    time_limit_s: float = 60.0,
    deadline_s: float | None = None,
) -> RouteResult:
    """Plan one route. ``rng`` drives DE (default: seed 0); the exact planner needs none.
    ``deadline_s``: the module docstring."""
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}: use one of {', '.join(PLANNERS)}")
    if passed(deadline_s):
        raise DeadlineError("the deadline passed before the route planner could start")
    start = time.process_time()
    if problem.team:
        return _plan_team(problem, planner, rng, options, time_limit_s, deadline_s, start)
    graph = RouteGraph.from_problem(problem)
    if planner == "de":
        solver = DifferentialEvolution(
            graph, options or RoutePlannerConfig(), rng or np.random.default_rng(0), deadline_s
        )
        result = solver.solve()
        return route_result(
            result.route,
            problem,
            graph,
            "de",
            time.process_time() - start,
            optimal=False,
            generations=result.generations,
            evaluations=result.evaluations,
            message=result.message,
        )
    if planner == "exact":
        limit_s, capped = time_limit_s, False
        if deadline_s is not None and deadline_s - deadlines.now_s() < time_limit_s:
            limit_s, capped = max(deadline_s - deadlines.now_s(), 0.0), True
        exact = solve_exact(graph, limit_s, deadline_s=deadline_s)
        if capped and not exact.route and not exact.optimal:
            raise DeadlineError(
                f"the deadline passed before the exact planner found a route ({exact.message})"
            )
        return route_result(
            exact.route,
            problem,
            graph,
            "exact",
            time.process_time() - start,
            optimal=exact.optimal,
            generations=exact.rounds,
            message=exact.message + (f" ({STOPPED}: time limit capped to {limit_s:.2f} s)" if capped else ""),
        )
    raise AssertionError(planner)  # checked above


def _plan_team(
    problem: RouteProblem,
    planner: str,
    rng: np.random.Generator | None,
    options: RoutePlannerConfig | None,
    time_limit_s: float,
    deadline_s: float | None,
    started_s: float,
) -> RouteResult:
    """A team problem (module docstring): team DE, then for ``"exact"`` the exact team planner
    started from its team, its time limit capped by the deadline."""
    team = TeamGraph.from_problem(problem)
    de = TeamDE(team, options or RoutePlannerConfig(), rng or np.random.default_rng(0), deadline_s).solve()
    if planner == "de":
        return team_result(de.routes, team, "de", time.process_time() - started_s, de.generations, de.message)
    limit_s, capped = time_limit_s, False
    if deadline_s is not None and deadline_s - deadlines.now_s() < time_limit_s:
        limit_s, capped = max(deadline_s - deadlines.now_s(), 0.0), True
    exact = solve_team_exact(team, limit_s, start=de.routes)
    if capped and not exact.routes and not exact.optimal:
        raise DeadlineError(
            f"the deadline passed before the exact team planner found a team ({exact.message})"
        )
    suffix = f" ({STOPPED}: time limit capped to {limit_s:.2f} s)" if capped else ""
    return team_result(
        exact.routes,
        team,
        "exact",
        time.process_time() - started_s,
        exact.rounds,
        exact.message + suffix,
        optimal=exact.optimal,
    )


def team_result(
    routes: Team,
    team: TeamGraph,
    planner: str,
    cpu_s: float,
    generations: int,
    message: str,
    optimal: bool = False,
) -> RouteResult:
    """Totals of a team of routes (empty: no feasible team) as a :class:`RouteResult`."""
    p = team.problem
    if not routes:
        return RouteResult(
            [], 0.0, 0.0, 0, False, optimal, cpu_s, planner, generations=generations, message=message
        )
    weight, minus_s = team.value(routes)
    if weight == -np.inf:
        raise RoutePlannerError(f"planner {planner} returned a team that breaks the team problem: {routes}")
    per_vehicle, taken = [], np.zeros(p.edge_count, dtype=bool)
    for vehicle, graph, route in zip(p.vehicles, team.graphs, routes, strict=True):
        one = route_result(route, graph.problem, graph, planner, 0.0, optimal=optimal)
        taken[team.edges_of(route)] = True
        per_vehicle.append(
            VehicleRoute(
                vehicle.name, one.nodes, one.weight, one.time_s, one.tasks, one.feasible, one.edge_times_s
            )
        )
    return RouteResult(
        nodes=[],
        weight=weight,
        time_s=-minus_s,
        tasks=int((taken & p.has_task).sum()),
        feasible=all(r.feasible for r in per_vehicle),
        optimal=optimal,
        cpu_s=cpu_s,
        planner=planner,
        generations=generations,
        message=message,
        routes=per_vehicle,
    )
