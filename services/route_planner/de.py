"""Differential Evolution over random keys: the paper's task-allocating route planner (4.1).

An individual is a real vector of one key per node (a priority vector); :func:`routes.decode`
turns the whole population into routes at once. One generation, all individuals at once:

- **mutation (eq. 18-19):** three distinct others ``r1, r2, r3``; the donor is their random convex
  combination ``sum(lambda_k x_rk) / sum(lambda)`` (eq. 19), and the mutant is
  ``donor + F (x_r1 - x_r2)`` with ``F ~ U(F_min, F_max)`` per individual (eq. 18);
- **crossover (eq. 20):** binomial, each key from the mutant with probability ``CR`` and at
  least one (a random index per individual);
- **selection (eq. 21):** the mutant and the trial are each compared with the parent, and the
  best of the three goes on (the paper's Fig. 7), ties to the newcomer.

Our additions, each switchable for the benchmark (:class:`auv_mission.common.scenario.RoutePlannerConfig`):
the budget-aware decoder (``budget_aware``), a decoder that leans towards edges with much weight
per second (``greed``; ``lookahead``: counting the best step after each step too), local
improvement of the final best routes (``polish``, :mod:`local_search`) and then iterated local
search on the best (``kicks``: random stretches cut out, the route polished again, kept if not
worse by eq. 17's order, until :data:`KICK_PATIENCE` kicks in a row bring nothing better), and
after ``patience`` generations without improvement of the best so far a restart: a wholly new
population (``restarts`` times), then a stop. Each run between restarts (an epoch) leaves its
best route; the local search polishes each epoch's best too, so the epochs are independent
starts that need not fall into the basin of the first. As the best so far carries over, an
epoch that cannot beat it within ``patience`` generations is a cheap probe; one that beats it
runs on.

``lookahead = "auto"`` (the default) uses the lookahead bias only on dense graphs (more than
:data:`LOOKAHEAD_DENSITY` of all node pairs joined, e.g. the complete graphs of orienteering
problems), where a plain step onto a node that opens a task edge carries no weight of its own and
needs the lookahead to be taken; on sparse graphs (the paper's, about ``6 / N``) every node's best
step scaled to 1 overrides the keys and leads into poor regions (docs/route_planner.md).

Given a deadline (``deadline_s``, a ``time.monotonic()`` instant), the search checks it before
each generation, each candidate's local search and each kick, and once it has passed goes on
with what it has: the best route so far is returned and the message says "stopped at the
deadline". The checks draw no random numbers: without a deadline nothing changes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.deadlines import passed
from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.services.route_planner.local_search import improve, kick
from auv_mission.services.route_planner.routes import (
    Decoded,
    RouteGraph,
    better,
    decode,
    feasible,
    scores,
    strictly_better,
)

LOOKAHEAD_DENSITY = 0.5
"""``lookahead = "auto"``: with lookahead where the usable edges join more than this share of all
node pairs (a Delaunay graph of ``N`` nodes joins at most ``6 / N``; a complete graph all)."""

KICK_PATIENCE = 10
"""The kicks stop after this many in a row without a strictly better route (eq. 17's order)."""
STOPPED = "stopped at the deadline"
"""A result's message when the deadline cut the search short."""


def edge_density(graph: RouteGraph) -> float:
    """Usable edges over node pairs, ``|E| / (N (N - 1) / 2)`` (0 for fewer than 2 nodes)."""
    n = graph.n
    return float((graph.edge_of >= 0).sum()) / (n * (n - 1)) if n > 1 else 0.0


def uses_lookahead(graph: RouteGraph, options: RoutePlannerConfig) -> bool:
    """Whether the decoder's greedy bias looks one step further (module docstring)."""
    if options.lookahead == "auto":
        return edge_density(graph) > LOOKAHEAD_DENSITY
    return bool(options.lookahead)


@dataclass(frozen=True)
class Generation:
    """Progress after one generation: the best scores so far and the evaluations spent."""

    index: int
    best_primary: float
    best_secondary: float
    evaluations: int


@dataclass(frozen=True)
class DEResult:
    """The best route (node list; empty if none was feasible) and how the search went."""

    route: list[int]
    generations: int
    evaluations: int
    polish_moves: int
    history: list[float]
    message: str


class DifferentialEvolution:
    """The solver; iterate it for per-generation progress, or call :meth:`solve`."""

    def __init__(
        self,
        graph: RouteGraph,
        options: RoutePlannerConfig,
        rng: np.random.Generator,
        deadline_s: float | None = None,
    ) -> None:
        if options.population < 4:
            raise ValueError(f"population = {options.population}: DE needs at least 4 individuals")
        self.graph = graph
        self.options = options
        self.rng = rng
        self.deadline_s = deadline_s
        self.stopped = False
        """The deadline passed before the search was done (module docstring)."""
        self.lookahead = uses_lookahead(graph, options)
        self.epoch_best: list[list[int]] = []
        """The best feasible route of each finished epoch (module docstring)."""
        self.best_so_far = (-np.inf, -np.inf)
        """The best ``(primary, secondary)`` scores of any generation so far."""
        self.keys = rng.random((options.population, graph.n))
        self.decoded = self._decode(self.keys)
        self.primary, self.secondary = self._score(self.decoded)
        self.evaluations = options.population
        self.history: list[float] = []

    def _decode(self, keys: NDArray[np.float64]) -> Decoded:
        o = self.options
        return decode(keys, self.graph, o.budget_aware, o.greed, self.lookahead)

    def _score(self, decoded: Decoded) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return scores(decoded, self.graph, self.options.objective, self.options.phi)

    def _others(self) -> NDArray[np.int64]:
        return partners(self.options.population, self.rng)

    def _offspring(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Mutants (eq. 18-19) and trials (eq. 20) of the whole population."""
        return offspring(self.keys, self._others(), self.rng, self.options)

    def step(self) -> Generation:
        """One generation (mutation, crossover, selection)."""
        mutant, trial = self._offspring()
        pop = len(mutant)
        # Both at once (one decoder pass over 2P rows), then selected in turn: mutant, trial.
        both = self._decode(np.vstack([mutant, trial]))
        for half, candidate in enumerate((mutant, trial)):
            decoded = both.rows(slice(half * pop, (half + 1) * pop))
            primary, secondary = self._score(decoded)
            win = better(primary, secondary, self.primary, self.secondary)
            self.keys[win] = candidate[win]
            self.primary[win], self.secondary[win] = primary[win], secondary[win]
            self.decoded = self.decoded.where(win, decoded)
            self.evaluations += len(candidate)
        best = self.best_index()
        now = (float(self.primary[best]), float(self.secondary[best]))
        if strictly_better(now, self.best_so_far):  # over all epochs: a restart keeps none
            self.best_so_far = now
        self.history.append(self.best_so_far[0])
        return Generation(len(self.history), *self.best_so_far, self.evaluations)

    def best_index(self) -> int:
        order = np.lexsort((self.secondary, self.primary))
        return int(order[-1])

    def __iter__(self) -> Iterator[Generation]:
        """Generations until the limit, or until ``patience`` generations pass without improvement
        and no restart is left (:func:`epochs`)."""
        return epochs(self.options, self.step, _scores_of, self._restart, self._deadline_passed)

    def _deadline_passed(self) -> bool:
        """Whether the deadline has passed (then :attr:`stopped` is set)."""
        if passed(self.deadline_s):
            self.stopped = True
        return self.stopped

    def _end_epoch(self) -> None:
        """Keep the epoch's best route (if feasible and not kept already) for the polish."""
        best = self.best_index()
        if feasible(self.decoded.rows(slice(best, best + 1)), self.graph)[0]:
            route = self.decoded.routes[best, : self.decoded.length[best]].tolist()
            if route not in self.epoch_best:
                self.epoch_best.append(route)

    def _restart(self) -> None:
        """End the epoch (its best is kept aside) and draw a wholly new population."""
        self._end_epoch()
        fresh = self.rng.random(self.keys.shape)
        self.keys = fresh
        self.decoded = self._decode(fresh)
        self.primary, self.secondary = self._score(self.decoded)
        self.evaluations += len(fresh)

    def solve(self) -> DEResult:
        generations = sum(1 for _ in self)
        ok = feasible(self.decoded, self.graph)
        if not ok.any() and not self.epoch_best:
            message = "no feasible route found" + (f" ({STOPPED})" if self.stopped else "")
            return DEResult([], generations, self.evaluations, 0, self.history, message)
        route, moves = self._polished(ok)
        if self.stopped:
            stopped = STOPPED
        else:
            stopped = "early stop" if generations < self.options.generations else "generation limit"
        return DEResult(route, generations, self.evaluations, moves, self.history, stopped)

    def _candidates(self, ok: NDArray[np.bool_]) -> list[list[int]]:
        """The ``polish_top`` best distinct feasible routes of the last epoch (1 without
        ``polish``), then the best of each earlier epoch not among them."""
        order = np.lexsort((self.secondary, self.primary))[::-1]
        candidates: list[list[int]] = []
        for i in order[ok[order]]:
            route = self.decoded.routes[i, : self.decoded.length[i]].tolist()
            if route not in candidates:
                candidates.append(route)
            if len(candidates) >= (self.options.polish_top if self.options.polish else 1):
                break
        return candidates + [r for r in self.epoch_best if r not in candidates]

    def _polished(self, ok: NDArray[np.bool_]) -> tuple[list[int], int]:
        """The best candidate (:meth:`_candidates`) after local improvement and the kicks
        (without ``polish``: the best candidate as it is); also the moves applied."""
        o = self.options
        candidates = self._candidates(ok)
        best_route, best_value, total_moves = candidates[0], (-np.inf, -np.inf), 0
        # Each candidate without deep exchanges (the costly part), then the best one with them.
        for route in candidates:
            if self._deadline_passed():  # the rest as they are
                value = _evaluate(route, self.graph, o)
                if strictly_better(value, best_value):
                    best_route, best_value = route, value
                continue
            polished, moves = (
                improve(route, self.graph, o.objective, o.phi, deep=len(candidates) == 1)
                if o.polish
                else (route, 0)
            )
            total_moves += moves
            value = _evaluate(polished, self.graph, o)
            if strictly_better(value, best_value):
                best_route, best_value = polished, value
        if not o.polish or self._deadline_passed():
            return best_route, total_moves
        if len(candidates) > 1:
            best_route, moves = improve(best_route, self.graph, o.objective, o.phi)
            total_moves += moves
            best_value = _evaluate(best_route, self.graph, o)
        route, moves = self._kicked(best_route, best_value)
        return route, total_moves + moves

    def _kicked(self, route: list[int], value: tuple[float, float]) -> tuple[list[int], int]:
        """Iterated local search from ``route`` (of scores ``value``): up to ``kicks`` kicks, each
        polished again and kept if not worse (eq. 17's order), stopping after
        :data:`KICK_PATIENCE` in a row without a strictly better route."""
        o = self.options
        stale = total_moves = 0
        for _ in range(o.kicks):
            if stale >= KICK_PATIENCE or self._deadline_passed():
                break
            kicked = kick(route, self.graph, self.rng)
            tried, moves = improve(kicked, self.graph, o.objective, o.phi, deep=False)
            total_moves += moves
            tried_value = _evaluate(tried, self.graph, o)
            stale = 0 if strictly_better(tried_value, value) else stale + 1
            if not strictly_better(value, tried_value):
                route, value = tried, tried_value
        return route, total_moves


T = TypeVar("T")


def epochs(
    options: RoutePlannerConfig,
    step: Callable[[], T],
    scores_of: Callable[[T], tuple[float, float]],
    restart: Callable[[], None],
    stop: Callable[[], bool],
) -> Iterator[T]:
    """DE's generations (one ``step()`` each, yielded) until ``options.generations``, ``stop()``
    before a generation, or ``options.patience`` generations without improvement of the best
    ``scores_of`` so far when no restart is left; else ``restart()`` (up to ``options.restarts``
    times). The best so far carries over restarts: a new epoch that cannot beat it within
    ``patience`` generations ends there (a cheap probe of another region), one that does runs on
    as long as it improves. One vehicle's DE and team DE share it."""
    stale = 0
    restarts_left = options.restarts
    best = (-np.inf, -np.inf)
    for _ in range(options.generations):
        if stop():
            return
        generation = step()
        now = scores_of(generation)
        improved = strictly_better(now, best)
        stale = 0 if improved else stale + 1
        best = now if improved else best
        yield generation
        if stale >= options.patience:
            if restarts_left == 0:
                return
            restarts_left -= 1
            stale = 0
            restart()


def _scores_of(generation: Generation) -> tuple[float, float]:
    return generation.best_primary, generation.best_secondary


def partners(pop: int, rng: np.random.Generator) -> NDArray[np.int64]:
    """``(P, 3)`` distinct indices per row, none equal to the row (eq. 18)."""
    noise = rng.random((pop, pop))
    np.fill_diagonal(noise, np.inf)
    return np.argpartition(noise, 3, axis=1)[:, :3]


def offspring(
    x: NDArray[np.float64], r: NDArray[np.int64], rng: np.random.Generator, options: RoutePlannerConfig
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Mutants (eq. 18-19) and trials (eq. 20) of the keys ``x`` ``(P, D)``, row ``p``'s donors
    being ``x[r[p]]`` (:func:`partners`)."""
    pop, n = x.shape
    lam = rng.random((pop, 3))
    lam /= lam.sum(axis=1, keepdims=True)
    donor = np.einsum("pk,pkn->pn", lam, x[r])
    f = rng.uniform(*options.scale_factor, (pop, 1))
    mutant = donor + f * (x[r[:, 0]] - x[r[:, 1]])
    take = rng.random((pop, n)) <= options.crossover_rate
    take[np.arange(pop), rng.integers(0, n, pop)] = True
    return mutant, np.where(take, mutant, x)


def _evaluate(route: list[int], graph: RouteGraph, options: RoutePlannerConfig) -> tuple[float, float]:
    padded = np.full((1, graph.n), -1, dtype=np.int64)
    padded[0, : len(route)] = route
    a, b = np.array(route[:-1], dtype=np.int64), np.array(route[1:], dtype=np.int64)
    decoded = Decoded(
        padded,
        np.array([len(route)]),
        np.array([route[-1] == graph.problem.goal]),
        np.array([graph.weight[a, b].sum()]),
        np.array([graph.time_s[a, b].sum()]),
    )
    primary, secondary = scores(decoded, graph, options.objective, options.phi)
    return float(primary[0]), float(secondary[0])
