"""The path planner behind one call: ``plan_path(problem, rng)`` (what ``auv-mission path`` and
the path planner service call). Returns the best path sampled at most 10 m apart (by arc
length), its time through the current, its violation terms (eq. 14), whether it keeps every
limit of section 3.3 on those very samples and which limits bind where, and the next-best
alternatives (Fig. 4).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.path_problem import PathProblem
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.services.path_planner.bspline import by_arc_length, curves, fit_inner, refine_inner
from auv_mission.services.path_planner.cost import PathEvaluator
from auv_mission.services.path_planner.firefly import optimise
from auv_mission.services.path_planner.grid import corridor_paths, grid_path
from auv_mission.services.path_planner.limits import check
from auv_mission.services.path_planner.polish import PENALTY_WEIGHTS, Polisher

MAX_SPACING_M = 10.0
"""docs/contracts.md: the returned path is sampled at most this far apart."""
GRID_FALLBACK_CELL_M = 25.0
"""The grid planner's cell when it stands in for Firefly (``grid_fallback``)."""
GRID_FIT_PER_M = 1.0 / 150.0
"""Inner control points per metre of the B-spline that smooths a fallback grid path."""


@dataclass(frozen=True)
class PathResult:
    """A planned path and how it fares (docs/contracts.md).

    ``feasible``: every limit of section 3.3 holds on ``points`` (all terms of eq. 14 are zero on
    these very samples); ``binding``: the limits that are broken or bind, each
    ``{"limit", "at_m", "value", "bound", "broken"}`` (:mod:`limits`).
    """

    points: NDArray[np.float64]
    time_s: float
    length_m: float
    violation: float
    violations: dict[str, float]
    safe: bool
    cpu_s: float
    planner: str
    reason: str = ""
    control_points: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    alternatives: list[NDArray[np.float64]] = field(default_factory=list)
    feasible: bool = False
    binding: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of docs/contracts.md (``auv-mission path --json``)."""
        return {
            "points": np.round(self.points, 3).tolist(),
            "time_s": self.time_s,
            "length_m": self.length_m,
            "violation": self.violation,
            "cpu_s": self.cpu_s,
        }


def fine_samples(control: NDArray[np.float64], problem: PathProblem) -> NDArray[np.float64]:
    """The path of ``control`` sampled evenly by arc length, at most :data:`MAX_SPACING_M` apart."""
    return by_arc_length(control, problem.start_m, problem.goal_m, MAX_SPACING_M)


PLANNERS = ("firefly", "grid")
DEFAULT_ALTERNATIVES = 2
"""How many next-best paths a plan returns unless asked otherwise (the command line and the bus alike)."""
RECHECK = 10
"""How many of the swarm's best paths are judged again on the fine samples."""


def plan_path(
    problem: PathProblem,
    rng: np.random.Generator | None = None,
    config: PathPlannerConfig | None = None,
    alternatives: int = DEFAULT_ALTERNATIVES,
    planner: str = "firefly",
) -> PathResult:
    """Plan one path with the Firefly planner or the grid planner.

    Firefly (eq. 12 on the cost of eq. 13-14) and, with ``config.additions``: the start swarm
    holds a fit of a coarse grid path, fireflies within every limit outshine the others, and the
    polish under the limits as constraints (:mod:`polish`) starts, in one batch, from the swarm's
    best and its other distinct paths, grid paths through different corridors
    (:func:`grid.corridor_paths`) and the straight line (the swarm is then small: it only has to
    find a basin); polished paths that break a limit between the polish's samples are polished
    again on their returned sampling; if no path keeps every limit, a smoothed and polished 25 m
    grid path is tried. Every candidate is
    judged on the samples it would be returned with (by arc length, at most 10 m apart); the
    fastest feasible one is returned, or if there is none the one that breaks least, with
    ``feasible`` false and the broken limits in ``binding``.
    """
    if planner == "grid":
        return _grid(problem)
    if planner != "firefly":
        raise ValueError(f"unknown planner {planner!r}: use one of {', '.join(PLANNERS)}")
    started = time.process_time()
    evaluator = PathEvaluator(problem)
    config = config or PathPlannerConfig()
    extra = config.additions
    rng = rng or np.random.default_rng(0)
    seeds = []
    corridors: list[NDArray[np.float64]] = []
    coarse_paths: list[NDArray[np.float64]] = []
    if extra and config.grid_seed_cell_m > 0.0:
        if config.corridor_starts > 0:
            corridors = corridor_paths(problem, config.grid_seed_cell_m, config.corridor_starts)
            coarse = corridors[0] if corridors else None
        else:
            coarse = grid_path(problem, config.grid_seed_cell_m)
        if coarse is not None:
            coarse_paths.append(coarse)
            seeds.append(fit_inner(coarse, config.control_points))
    search = config
    if extra and config.polish_iterations > 0:
        search = replace(
            config,
            population=config.polish_population or config.population,
            iterations=config.polish_swarm_iterations or config.iterations,
        )
    result = optimise(evaluator, search, rng, seeds, feasible_first=extra and config.feasible_first)
    # The swarm was judged on SEARCH_SAMPLES points per path; judge its best few again on the
    # samples the vehicle flies (a corner of land can hide between coarse samples).
    top = list(result.control_m[:RECHECK])
    fine = [fine_samples(c, problem) for c in top]
    costs = [_rank(evaluator, f) for f in fine]
    order = sorted(range(len(top)), key=lambda i: costs[i])
    candidates = [(top[i], fine[i], costs[i]) for i in order[:1]]
    if extra and config.polish_iterations > 0:
        starts = [top[order[0]], *_distinct(result.control_m, problem, 1 + config.swarm_starts)[1:]]
        candidates += _polished(problem, evaluator, config, starts, corridors or coarse_paths, seeds[:1])
    if extra and config.grid_fallback and not any(c[2][0] == 0 for c in candidates):
        candidates.extend(_grid_candidates(problem, evaluator, config))
    best = min(candidates, key=lambda c: c[2])
    return _result(
        best[1],
        evaluator,
        started,
        "firefly",
        control_points=best[0],
        alternatives=[fine[i] for i in order[1 : 1 + alternatives]],
    )


Candidate = tuple[NDArray[np.float64], NDArray[np.float64], tuple[int, float]]
"""Inner control points, the returned samples, and :func:`_rank` on them."""


def _polished(
    problem: PathProblem,
    evaluator: PathEvaluator,
    config: PathPlannerConfig,
    swarm: list[NDArray[np.float64]],
    grid: list[NDArray[np.float64]],
    seeds: list[NDArray[np.float64]],
) -> list[Candidate]:
    """The polished paths (:mod:`polish`), each judged on its returned samples: from the swarm's
    best (and, with ``batch_polish``, its other distinct paths ``swarm[1:]`` and the straight
    line) and from the grid polylines ``grid`` (the corridors, or the grid seed's path).
    ``batch_polish`` "off": scipy per start from the swarm's best and the grid seed ``seeds``
    (inner control points), as before the batch."""
    n, cap = config.polish_control_points, config.polish_evaluations
    if config.batch_polish != "off":
        starts = [_refined(problem, c, n) for c in swarm] + [fit_inner(c, n) for c in grid]
        starts.append(fit_inner(np.stack([problem.start_m, problem.goal_m]), n))
        batch = Polisher(problem, n, config.polish_samples, MAX_SPACING_M)
        if config.batch_polish == "lockstep":
            polished_all = list(
                batch.run_lockstep(np.stack(starts), config.polish_iterations, evaluations=cap)
            )
        else:
            polished_all = list(batch.run_batch(np.stack(starts), config.polish_iterations))
    else:
        polished_all = [_polish(problem, c, config) for c in [swarm[0], *seeds]]
    out = []
    for polished in polished_all:
        points = fine_samples(polished, problem)
        out.append((polished, points, _rank(evaluator, points)))
    if config.polish_refine > 0:
        out += _refine_broken(problem, evaluator, out, config)
    return out


def _rank(evaluator: PathEvaluator, points: NDArray[np.float64]) -> tuple[int, float]:
    """Feasible (0) before safe (1: only the vehicle's limits of eq. 14 broken) before unsafe
    (2: depth, current, land or an obstacle), then by the cost of eq. 14."""
    costs = evaluator.evaluate(points[np.newaxis])
    tier = 0 if costs.violation[0] <= 0.0 else (1 if costs.safe[0] else 2)
    return (tier, float(costs.cost[0]))


def _polish(
    problem: PathProblem, inner: NDArray[np.float64], config: PathPlannerConfig
) -> NDArray[np.float64]:
    """``inner`` refined to ``polish_control_points`` and polished under the limits (:mod:`polish`)."""
    n = config.polish_control_points
    start = _refined(problem, inner, n)
    polisher = Polisher(problem, n, config.polish_samples, MAX_SPACING_M)
    return polisher.run(start, config.polish_iterations, evaluations=config.polish_evaluations)


DISTINCT = 0.05
"""Two fireflies are distinct polish starts if their control points differ by this RMS share
of the bounds."""


def _distinct(control: NDArray[np.float64], problem: PathProblem, count: int) -> list[NDArray[np.float64]]:
    """Up to ``count`` of the swarm's paths ``control`` (brightest first), each at least
    :data:`DISTINCT` from the ones taken before it (different basins for the polish)."""
    span = np.maximum(problem.bounds_m[:, 1] - problem.bounds_m[:, 0], 1e-9)
    unit = control / span
    taken: list[int] = []
    for i in range(len(control)):
        if len(taken) >= count:
            break
        if all(np.sqrt(np.mean((unit[i] - unit[j]) ** 2)) > DISTINCT for j in taken):
            taken.append(i)
    return [control[i] for i in taken]


def _refine_broken(
    problem: PathProblem,
    evaluator: PathEvaluator,
    polished: list[Candidate],
    config: PathPlannerConfig,
) -> list[Candidate]:
    """The ``polish_refine`` fastest polished paths that break a limit on their returned samples
    while no feasible one is as fast (if none is feasible: the ones that break least, by the
    weighted violation of eq. 14), polished again (in one batch) on as many samples as they are
    returned with: between the polish's samples the curve can still break a limit (sway in a
    vortex), and judged on the samples the vehicle flies it must not."""
    best_ok = min((c[2][1] for c in polished if c[2][0] == 0), default=np.inf)
    broken = [c for c in polished if c[2][0] > 0 and c[2][1] < best_ok]
    if best_ok == np.inf:  # none feasible yet: the least broken are likeliest to become feasible
        broken.sort(key=lambda c: float(evaluator.evaluate(c[1][np.newaxis]).violation[0]))
    else:
        broken.sort(key=lambda c: c[2][1])
    broken = broken[: config.polish_refine]
    if not broken:
        return []
    samples = int(min(max(max(len(c[1]) for c in broken), config.polish_samples), 2000))
    n = config.polish_control_points
    batch = Polisher(problem, n, samples, MAX_SPACING_M)
    starts = np.stack([c[0] for c in broken])
    if config.batch_polish != "numpy":
        refined = batch.run_lockstep(
            starts, config.polish_iterations, PENALTY_WEIGHTS[1:], config.polish_evaluations
        )
    else:
        refined = batch.run_batch(starts, config.polish_iterations, PENALTY_WEIGHTS[1:])
    out = []
    for again in refined:
        points = fine_samples(again, problem)
        out.append((again, points, _rank(evaluator, points)))
    return out


def _refined(problem: PathProblem, inner: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """``n`` inner control points of the curve of ``inner`` (exact by knot insertion when it has
    fewer, else a least-squares fit)."""
    if n >= len(inner):
        return refine_inner(inner, problem.start_m, problem.goal_m, n)
    dense = curves(inner, problem.start_m, problem.goal_m, 200)[0]
    return fit_inner(np.concatenate([problem.start_m[None], dense, problem.goal_m[None]]), n)


def _grid_candidates(
    problem: PathProblem, evaluator: PathEvaluator, config: PathPlannerConfig
) -> list[tuple[NDArray[np.float64], NDArray[np.float64], tuple[int, float]]]:
    """The 25 m grid path as a B-spline (its corners would break the yaw-rate limit), fitted and
    polished, and the grid path itself densified; each judged on its returned samples."""
    points = grid_path(problem, GRID_FALLBACK_CELL_M)
    if points is None:
        return []
    length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    n = int(np.clip(round(length * GRID_FIT_PER_M), config.polish_control_points, 50))
    inner = fit_inner(points, n)
    out = []
    if config.polish_iterations > 0:
        polisher = Polisher(problem, n, max(config.polish_samples, 4 * n), MAX_SPACING_M)
        inner = polisher.run(inner, config.polish_iterations, evaluations=config.polish_evaluations)
    smooth = fine_samples(inner, problem)
    out.append((inner, smooth, _rank(evaluator, smooth)))
    dense = _densify(points)
    out.append((np.zeros((0, 3)), dense, _rank(evaluator, dense)))
    return out


def _grid(problem: PathProblem) -> PathResult:
    started = time.process_time()
    points = grid_path(problem)
    evaluator = PathEvaluator(problem)
    if points is None:
        straight = _densify(np.linspace(problem.start_m, problem.goal_m, 2))
        out = _result(straight, evaluator, started, "grid")
        return replace(
            out,
            safe=False,
            reason="no grid path joins start and goal" + (f"; {out.reason}" if out.reason else ""),
        )
    return _result(_densify(points), evaluator, started, "grid")


def _densify(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The polyline with extra points so that no step exceeds :data:`MAX_SPACING_M`."""
    out = [points[:1]]
    for a, b in itertools.pairwise(points):
        steps = max(int(np.ceil(np.linalg.norm(b - a) / MAX_SPACING_M)), 1)
        out.append(a + (b - a) * (np.arange(1, steps + 1) / steps)[:, None])
    return np.concatenate(out)


def _result(
    points: NDArray[np.float64], evaluator: PathEvaluator, started: float, planner: str, **extra: Any
) -> PathResult:
    costs = evaluator.evaluate(points[np.newaxis])
    judged = check(points, evaluator)
    broken = [name for name, v in judged.violations.items() if v > 0.0]
    return PathResult(
        points=points,
        time_s=float(costs.time_s[0]),
        length_m=float(costs.length_m[0]),
        violation=float(costs.violation[0]),
        violations=judged.violations,
        safe=bool(costs.safe[0]),
        cpu_s=time.process_time() - started,
        planner=planner,
        reason="" if not broken else "violates " + ", ".join(broken),
        feasible=judged.feasible,
        binding=judged.binding,
        **extra,
    )
