"""Differential Evolution for a fleet: the team orienteering problem over the paper's edges.

A team problem (:class:`auv_mission.common.route_problem.RouteProblem` with ``vehicles``) asks for
one route per vehicle at once: each a simple path from its start to its goal within its own
budget (eq. 15-16 per vehicle), together collecting the most weight, **each edge's weight counted
once across the fleet** (eq. 17 over the union of the routes), ties broken by the *smaller* total
time, and **each task edge on at most one route** (a task is done once; plain edges may be shared
for transit). The tie-break is ours: one vehicle's eq. 17 prefers the longer of two routes of the
same weight (its budget used), but in a team that fills each budget with edges another vehicle
flies already (they add nothing to the union); the vehicles then trail each other along shared
edges, where they must wait for one another to keep apart, and run late (``benchmarks/fleet.py
--missions``: docs/route_planner.md, Teams).

The paper's DE (section 4.1, :mod:`de`) extended to K routes:

- an individual holds one random-key vector per vehicle, ``(K, N)`` flattened to ``K * N``; the
  mutation (eq. 18-19) and crossover (eq. 20) act on the whole vector, the selection (eq. 21)
  compares teams by the team objective;
- the decoder (:func:`decode_team`) decodes vehicle 1's route with its keys, then vehicle 2's with
  the task edges of vehicle 1's closed, and so on: every decoded team does each task once, and
  the keys decide which vehicle takes which task;
- the polish (:func:`polish_team`): each vehicle's route in turn improved by the one-vehicle local
  search (:func:`local_search.improve`) on a view of the graph in which the others' edges weigh 0
  and the others' task edges are closed, so every accepted move raises the team's weight; until a
  pass over the fleet improves nothing; then kicks: one vehicle's route cut (:func:`kick`), every
  vehicle polished again (another may take the tasks it dropped), kept if the team is not worse,
  until :data:`de.KICK_PATIENCE` kicks in a row bring nothing better.

Only the ``"weight"`` objective is defined for a team (the paper's cost, eq. 23, is per route).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.deadlines import passed
from auv_mission.common.route_problem import RouteProblem
from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.services.route_planner.de import (
    KICK_PATIENCE,
    STOPPED,
    epochs,
    offspring,
    partners,
    uses_lookahead,
)
from auv_mission.services.route_planner.local_search import improve, kick
from auv_mission.services.route_planner.routes import (
    TIME_TOLERANCE_S,
    Decoded,
    RouteGraph,
    better,
    decode,
    feasible,
    route_edges,
    strictly_better,
)

Team = list[list[int]]
"""One route (node list) per vehicle."""


@dataclass(frozen=True, eq=False)
class TeamGraph:
    """A team problem and each vehicle's :class:`RouteGraph` (its start, goal, budget, excluded)."""

    problem: RouteProblem
    graphs: tuple[RouteGraph, ...]
    edge_index: NDArray[np.int64]
    """``(N, N)``: the index of the edge joining two nodes, excluded or not (-1: none)."""

    @classmethod
    def from_problem(cls, problem: RouteProblem) -> TeamGraph:
        if not problem.team:
            raise ValueError("a team graph needs a problem with vehicles")
        graphs = tuple(RouteGraph.from_problem(problem.for_vehicle(k)) for k in range(len(problem.vehicles)))
        index = np.full((problem.node_count, problem.node_count), -1, dtype=np.int64)
        u, v = problem.edges[:, 0], problem.edges[:, 1]
        index[u, v] = index[v, u] = np.arange(problem.edge_count)
        return cls(problem, graphs, index)

    @property
    def k(self) -> int:
        return len(self.graphs)

    @property
    def n(self) -> int:
        return self.problem.node_count

    def edges_of(self, route: Sequence[int]) -> NDArray[np.int64]:
        if len(route) < 2:
            return np.zeros(0, dtype=np.int64)
        a, b = np.asarray(route[:-1]), np.asarray(route[1:])
        return np.asarray(self.edge_index[a, b], dtype=np.int64)

    def value(self, team: Team) -> tuple[float, float]:
        """The team objective ``(weight of the union of the edges, -total time)`` (the larger the
        better, module docstring); ``(-inf, -inf)`` if a route is not a feasible simple path of
        its vehicle or two routes share a task edge."""
        if len(team) != self.k:
            return -np.inf, -np.inf
        taken = np.zeros(self.problem.edge_count, dtype=bool)
        tasks = np.zeros(self.problem.edge_count, dtype=np.int64)
        total_s = 0.0
        for graph, route in zip(self.graphs, team, strict=True):
            p = graph.problem
            if not route or route[0] != p.start or route[-1] != p.goal or len(set(route)) != len(route):
                return -np.inf, -np.inf
            a, b = np.asarray(route[:-1], dtype=np.int64), np.asarray(route[1:], dtype=np.int64)
            time_s = float(graph.time_s[a, b].sum())
            if not np.isfinite(time_s) or time_s > p.time_budget_s + TIME_TOLERANCE_S:
                return -np.inf, -np.inf
            edges = graph.edge_of[a, b]
            taken[edges] = True
            tasks[edges[self.problem.has_task[edges]]] += 1
            total_s += time_s
        if (tasks > 1).any():
            return -np.inf, -np.inf
        return float(self.problem.weights[taken].sum()), -total_s

    def view(self, k: int, team: Team) -> RouteGraph:
        """Vehicle ``k``'s graph with the other routes' edges at weight 0 and their task edges
        closed: its local search then raises the team's weight (module docstring)."""
        graph = self.graphs[k]
        others = [e for j, route in enumerate(team) if j != k for e in self.edges_of(route).tolist()]
        if not others:
            return graph
        index = np.asarray(others, dtype=np.int64)
        u, v = self.problem.edges[index, 0], self.problem.edges[index, 1]
        weight = graph.weight.copy()
        weight[u, v] = weight[v, u] = 0.0
        time_s = graph.time_s
        task = self.problem.has_task[index]
        if task.any():
            time_s = time_s.copy()
            time_s[u[task], v[task]] = time_s[v[task], u[task]] = np.inf
        return dataclasses.replace(graph, weight=weight, time_s=time_s)


@dataclass(frozen=True, eq=False)
class TeamDecoded:
    """A decoded population of teams: each vehicle's :class:`Decoded`, and per team its weight
    (the union's), total time and whether every route is feasible."""

    vehicles: tuple[Decoded, ...]
    weight: NDArray[np.float64]
    time_s: NDArray[np.float64]
    ok: NDArray[np.bool_]

    def scores(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return np.where(self.ok, self.weight, -np.inf), np.where(self.ok, -self.time_s, -np.inf)

    def rows(self, which: slice) -> TeamDecoded:
        return TeamDecoded(
            tuple(d.rows(which) for d in self.vehicles),
            self.weight[which],
            self.time_s[which],
            self.ok[which],
        )

    def where(self, take: NDArray[np.bool_], other: TeamDecoded) -> TeamDecoded:
        return TeamDecoded(
            tuple(a.where(take, b) for a, b in zip(self.vehicles, other.vehicles, strict=True)),
            np.where(take, other.weight, self.weight),
            np.where(take, other.time_s, self.time_s),
            np.where(take, other.ok, self.ok),
        )

    def team(self, row: int) -> Team:
        return [d.routes[row, : d.length[row]].tolist() for d in self.vehicles]


def decode_team(
    keys: NDArray[np.float64], team: TeamGraph, options: RoutePlannerConfig, lookahead: bool
) -> TeamDecoded:
    """Keys ``(P, K * N)`` to teams, the whole population at once (module docstring): vehicle by
    vehicle, each with the task edges the vehicles before it took closed."""
    pop = len(keys)
    closed = np.zeros((pop, team.problem.edge_count), dtype=bool)
    taken = np.zeros_like(closed)
    ok = np.ones(pop, dtype=bool)
    total_s = np.zeros(pop)
    decoded: list[Decoded] = []
    for k, graph in enumerate(team.graphs):
        block = keys[:, k * team.n : (k + 1) * team.n]
        d = decode(block, graph, options.budget_aware, options.greed, lookahead, closed=closed)
        edges = route_edges(d, graph)
        closed |= edges & team.problem.has_task
        taken |= edges
        ok &= feasible(d, graph)
        total_s += d.time_s
        decoded.append(d)
    return TeamDecoded(tuple(decoded), taken.astype(float) @ team.problem.weights, total_s, ok)


def polish_team(
    routes: Team,
    team: TeamGraph,
    options: RoutePlannerConfig,
    rng: np.random.Generator,
    deadline_s: float | None = None,
    max_passes: int = 20,
) -> tuple[Team, int]:
    """Local search of the team (module docstring), then the kicks; also the moves applied."""
    routes = [list(r) for r in routes]
    routes, moves = _coordinate_search(routes, team, options, max_passes, deadline_s)
    value, stale = team.value(routes), 0
    for _ in range(options.kicks if options.polish else 0):
        if stale >= KICK_PATIENCE or passed(deadline_s):
            break
        k = int(rng.integers(0, team.k))
        tried = [list(r) for r in routes]
        tried[k] = kick(tried[k], team.view(k, tried), rng)
        if team.value(tried)[0] == -np.inf:  # a kick keeps a route within its budget
            stale += 1
            continue
        tried, more = _coordinate_search(tried, team, options, max_passes, deadline_s, first=(k + 1) % team.k)
        moves += more
        tried_value = team.value(tried)
        stale = 0 if strictly_better(tried_value, value) else stale + 1
        if not strictly_better(value, tried_value):
            routes, value = tried, tried_value
    return routes, moves


def _coordinate_search(
    routes: Team,
    team: TeamGraph,
    options: RoutePlannerConfig,
    max_passes: int,
    deadline_s: float | None,
    first: int = 0,
) -> tuple[Team, int]:
    """Each vehicle's route improved on its :meth:`TeamGraph.view` in turn (from ``first``),
    until a pass over the fleet improves nothing. A vehicle whose view has not changed since its
    last search (no other route changed) is skipped: the search is deterministic, it would find
    nothing new."""
    if not options.polish:
        return routes, 0
    moves = 0
    value = team.value(routes)
    order = [(first + i) % team.k for i in range(team.k)]
    stale = set()  # vehicles searched since the others last changed
    for _ in range(max_passes):
        gained = False
        for k in order:
            if k in stale:
                continue
            if passed(deadline_s):
                return routes, moves
            better_route, applied = improve(
                routes[k], team.view(k, routes), "weight", options.phi, deep=False
            )
            stale.add(k)
            if not applied:
                continue
            tried = [*routes[:k], better_route, *routes[k + 1 :]]
            tried_value = team.value(tried)
            if strictly_better(tried_value, value):
                routes, value, gained = tried, tried_value, True
                moves += applied
                stale = {k}
        if not gained:
            break
    return routes, moves


@dataclass(frozen=True)
class TeamDEResult:
    """The best team (one route per vehicle; empty if no feasible team was found)."""

    routes: Team
    generations: int
    evaluations: int
    polish_moves: int
    history: list[float]
    message: str


class TeamDE:
    """Team DE (module docstring): the generations of :class:`de.DifferentialEvolution` (the same
    mutation, crossover, selection, patience and restarts) over teams; :meth:`solve`."""

    def __init__(
        self,
        team: TeamGraph,
        options: RoutePlannerConfig,
        rng: np.random.Generator,
        deadline_s: float | None = None,
    ) -> None:
        if options.population < 4:
            raise ValueError(f"population = {options.population}: DE needs at least 4 individuals")
        if options.objective != "weight":
            raise ValueError(f"objective = {options.objective!r}: a team problem is solved for 'weight' only")
        self.team, self.options, self.rng, self.deadline_s = team, options, rng, deadline_s
        self.lookahead = uses_lookahead(team.graphs[0], options)
        self.stopped = False
        self.keys = rng.random((options.population, team.k * team.n))
        self.decoded = decode_team(self.keys, team, options, self.lookahead)
        self.primary, self.secondary = self.decoded.scores()
        self.evaluations = options.population
        self.history: list[float] = []
        """The best weight so far after each generation."""
        self.epoch_best: list[Team] = []
        self._best_seen = (-np.inf, -np.inf)

    def _best_so_far(self) -> tuple[float, float]:
        """One generation (:meth:`step`); the best scores of any generation so far."""
        now = self.step()
        if strictly_better(now, self._best_seen):
            self._best_seen = now
        return self._best_seen

    def step(self) -> tuple[float, float]:
        """One generation; the best scores of the population after it."""
        mutant, trial = offspring(self.keys, partners(len(self.keys), self.rng), self.rng, self.options)
        pop = len(mutant)
        both = decode_team(np.vstack([mutant, trial]), self.team, self.options, self.lookahead)
        for half, candidate in enumerate((mutant, trial)):
            decoded = both.rows(slice(half * pop, (half + 1) * pop))
            primary, secondary = decoded.scores()
            win = better(primary, secondary, self.primary, self.secondary)
            self.keys[win] = candidate[win]
            self.primary[win], self.secondary[win] = primary[win], secondary[win]
            self.decoded = self.decoded.where(win, decoded)
            self.evaluations += pop
        best = self._best()
        return float(self.primary[best]), float(self.secondary[best])

    def _best(self) -> int:
        return int(np.lexsort((self.secondary, self.primary))[-1])

    def _end_epoch(self) -> None:
        best = self._best()
        if self.decoded.ok[best]:
            routes = self.decoded.team(best)
            if routes not in self.epoch_best:
                self.epoch_best.append(routes)

    def _restart(self) -> None:
        """End the epoch (its best team is kept aside) and draw a wholly new population."""
        self._end_epoch()
        self.keys = self.rng.random(self.keys.shape)
        self.decoded = decode_team(self.keys, self.team, self.options, self.lookahead)
        self.primary, self.secondary = self.decoded.scores()
        self.evaluations += len(self.keys)

    def _stop(self) -> bool:
        """Whether the deadline has passed (then :attr:`stopped` is set)."""
        self.stopped = self.stopped or passed(self.deadline_s)
        return self.stopped

    def solve(self) -> TeamDEResult:
        o = self.options
        generations = 0
        for best in epochs(o, self._best_so_far, lambda scores: scores, self._restart, self._stop):
            generations += 1
            self.history.append(best[0])
        self._end_epoch()
        if not self.epoch_best:
            message = "no feasible team found" + (f" ({STOPPED})" if self.stopped else "")
            return TeamDEResult([], generations, self.evaluations, 0, self.history, message)
        candidates = sorted(self.epoch_best, key=self.team.value, reverse=True)
        routes, value, moves = candidates[0], self.team.value(candidates[0]), 0
        for candidate in candidates[: o.polish_top]:
            if self._stop():
                break
            polished, applied = polish_team(candidate, self.team, o, self.rng, self.deadline_s)
            moves += applied
            if not strictly_better(value, self.team.value(polished)):
                routes, value = polished, self.team.value(polished)
        if self.stopped:
            message = STOPPED
        else:
            message = "early stop" if generations < o.generations else "generation limit"
        return TeamDEResult(routes, generations, self.evaluations, moves, self.history, message)
