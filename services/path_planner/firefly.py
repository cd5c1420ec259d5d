"""Firefly optimisation of B-spline control points (section 3.1, Fig. 3, eq. 12).

A firefly is the ``n`` inner control points of a path (``n * 3`` numbers), held normalised to the
unit box of the problem's bounds: in metres ``exp(-gamma L^2)`` would vanish for any two
fireflies and the attraction with it. Brightness is the negative cost of eq. 14. One iteration,
the whole swarm at once:

    x_i <- x_i + mean_j [beta0 exp(-gamma L_ij^2) (x_j - x_i)] + alpha_t N(0, I) / sqrt(3 n)   (eq. 12)

over the fireflies ``j`` brighter than ``i`` (the paper moves ``i`` towards each brighter ``j`` in
turn; the mean is the simultaneous form of those moves and keeps ``beta0 = 2`` from flinging a
firefly past the whole swarm), with ``alpha_t = alpha0 kappa^t`` and ``kappa ~ U(0.95, 0.97)``.
The random step is a standard normal vector over the ``3 n`` coordinates scaled by
``alpha_t / sqrt(3 n)``, so its length is about ``alpha_t`` whatever the number of control points
(the paper's ``alpha_t varsigma`` with one unit-variance draw per coordinate would grow with
``sqrt(3 n)``); positions are clipped to the unit box after the move.
The brightest firefly only takes the random step, and is kept if that makes it worse (elitism).

The start swarm holds the straight line, gentle detours to either side and random paths, so
both sides of an obstacle are tried from the first iteration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.deadlines import passed
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.services.path_planner.bspline import curves
from auv_mission.services.path_planner.cost import PathCosts, PathEvaluator

INFEASIBLE = 1e9
"""With ``feasible_first``: added to the cost of a firefly that breaks a limit."""
SEARCH_SAMPLES = 48
"""Samples per path while optimising (the result is resampled finer)."""


@dataclass(frozen=True, eq=False)
class FireflyResult:
    """The swarm at the end, brightest first: inner control points ``(P, n, 3)`` in metres."""

    control_m: NDArray[np.float64]
    costs: PathCosts
    history: list[float]
    iterations: int
    brightest_history: list[tuple[float, float]] = field(default_factory=list)
    """The brightest firefly's cost (eq. 13-14) and weighted violation (eq. 14's penalty sum)
    before each iteration and after the last: the paper's Fig. 5-6. (``history`` is the lowest
    cost in the swarm, which with feasible-first brightness need not be the brightest's.)"""
    stopped: bool = False
    """The deadline passed before ``config.iterations`` iterations were done (``iterations``: how
    many were)."""


def _to_metres(
    x: NDArray[np.float64], low: NDArray[np.float64], span: NDArray[np.float64], n: int
) -> NDArray[np.float64]:
    return low + x.reshape(len(x), n, 3) * span


def initial_swarm(
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    low: NDArray[np.float64],
    span: NDArray[np.float64],
    n: int,
    population: int,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """``(P, n * 3)`` in the unit box: the straight line, detours to both sides, random paths."""
    frac = np.linspace(0.0, 1.0, n + 2)[1:-1, np.newaxis]
    line = start + frac * (goal - start)  # (n, 3)
    direction = (goal - start)[:2]
    normal = np.array([-direction[1], direction[0]]) / max(float(np.linalg.norm(direction)), 1e-9)
    bulge = np.sin(np.pi * frac)  # 0 at the ends, 1 in the middle
    swarm = np.empty((population, n, 3))
    distance = float(np.linalg.norm(direction))
    for i in range(population):
        if i == 0:
            swarm[i] = line
        elif i < population // 2:
            offset = rng.uniform(-0.6, 0.6) * distance
            swarm[i] = line
            swarm[i, :, :2] += bulge * offset * normal
            swarm[i] += rng.normal(0.0, 0.02, (n, 3)) * span
        else:
            swarm[i] = low + rng.random((n, 3)) * span
    return np.clip((swarm - low) / span, 0.0, 1.0).reshape(population, n * 3)


def optimise(
    evaluator: PathEvaluator,
    config: PathPlannerConfig,
    rng: np.random.Generator,
    seeds_m: list[NDArray[np.float64]] | None = None,
    feasible_first: bool = False,
    deadline_s: float | None = None,
) -> FireflyResult:
    """Run the Firefly algorithm (module docstring) on ``evaluator``'s problem.

    ``seeds_m``: inner control points ``(n, 3)`` of paths to put into the start swarm (each with
    a few jittered copies), e.g. a fit of a coarse grid path. ``feasible_first`` (our addition):
    brightness compares fireflies that keep every limit by travel time, and puts each of them
    above every firefly that breaks one (these compare by the cost of eq. 14); without it the
    brightness is the cost of eq. 14 alone, where a small violation can buy a shorter time.
    ``deadline_s`` (a ``time.monotonic()`` instant, ``None``: none): checked before each
    iteration; once it has passed, the swarm as it is (the start swarm at least) is returned with
    ``stopped`` set.
    """
    p = evaluator.problem
    low, span = p.bounds_m[:, 0], np.maximum(p.bounds_m[:, 1] - p.bounds_m[:, 0], 1e-9)
    n, pop = config.control_points, config.population
    x = initial_swarm(p.start_m, p.goal_m, low, span, n, pop, rng)
    row = 1
    for seed in seeds_m or []:
        unit = np.clip((seed - low) / span, 0.0, 1.0).ravel()
        for copy in range(4):
            if row < pop:
                x[row] = np.clip(unit + (rng.normal(0.0, 0.01, unit.shape) if copy else 0.0), 0.0, 1.0)
                row += 1

    def cost_of(swarm: NDArray[np.float64]) -> PathCosts:
        return evaluator.evaluate(
            curves(_to_metres(swarm, low, span, n), p.start_m, p.goal_m, SEARCH_SAMPLES)
        )

    def key(c: PathCosts) -> NDArray[np.float64]:
        """Lower is brighter."""
        return c.cost + (INFEASIBLE * (c.violation > 0.0) if feasible_first else 0.0)

    costs = cost_of(x)
    kappa = rng.uniform(*config.damping)
    history = [float(costs.cost.min())]
    brightest = [_brightest(costs, key(costs))]
    done = 0
    for t in range(config.iterations):
        if passed(deadline_s):
            break
        done = t + 1
        bright = key(costs)
        brighter = bright[np.newaxis, :] < bright[:, np.newaxis]  # [i, j]: j brighter than i
        sq = np.einsum("id,id->i", x, x)
        distance_sq = np.maximum(sq[:, None] + sq[None, :] - 2.0 * (x @ x.T), 0.0)  # L_ij^2
        beta = config.beta0 * np.exp(-config.gamma * distance_sq) * brighter
        # sum_j beta_ij (x_j - x_i), over the brighter j, as matrix products.
        pull = (beta @ x - beta.sum(axis=1, keepdims=True) * x) / np.maximum(
            brighter.sum(axis=1, keepdims=True), 1
        )
        alpha = config.alpha0 * kappa**t
        moved = np.clip(x + pull + alpha * rng.normal(0.0, 1.0, x.shape) / np.sqrt(x.shape[1]), 0.0, 1.0)
        best = int(np.argmin(bright))
        moved_costs = cost_of(moved)
        if key(moved_costs)[best] > bright[best]:  # elitism: the brightest never gets worse
            moved[best] = x[best]
            moved_costs = _replace_row(moved_costs, best, costs)
        x, costs = moved, moved_costs
        history.append(float(costs.cost.min()))
        brightest.append(_brightest(costs, key(costs)))
    order = np.argsort(key(costs), kind="stable")
    return FireflyResult(
        _to_metres(x[order], low, span, n),
        _take(costs, order),
        history,
        done,
        brightest,
        stopped=done < config.iterations,
    )


def _brightest(costs: PathCosts, bright: NDArray[np.float64]) -> tuple[float, float]:
    i = int(np.argmin(bright))
    return float(costs.cost[i]), float(costs.violation[i])


def _take(costs: PathCosts, index: NDArray[np.intp]) -> PathCosts:
    return PathCosts(costs.time_s[index], costs.length_m[index], costs.violations[index], costs.cost[index])


def _replace_row(costs: PathCosts, row: int, source: PathCosts) -> PathCosts:
    out = PathCosts(costs.time_s.copy(), costs.length_m.copy(), costs.violations.copy(), costs.cost.copy())
    out.time_s[row], out.length_m[row] = source.time_s[row], source.length_m[row]
    out.violations[row], out.cost[row] = source.violations[row], source.cost[row]
    return out
