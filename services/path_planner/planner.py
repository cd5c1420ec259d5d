"""The path planner behind one call: ``plan_path(problem, rng)`` (what ``auv-mission path`` and
the path planner service call). Returns the best path sampled at most 10 m apart (by arc
length), its time through the current, its violation terms (eq. 14), whether it keeps every
limit of section 3.3 on those very samples and which limits bind where, and the next-best
alternatives (Fig. 4).

Given a deadline (``deadline_s``, a ``time.monotonic()`` instant: the bus request's, from
:mod:`auv_mission.common.deadlines`), the Firefly planner answers by then with its best path so
far: the grid seed, the swarm's iterations, the polish rounds, the re-polish and the grid
fallback each stop (or are skipped) once it has passed, the candidates it has are judged as
always, and the ``reason`` says "stopped at the deadline". The grid planner has no answer before
its grid is done: it raises :class:`DeadlineError` (as does a plan whose deadline has passed
before it starts). Without a deadline nothing changes (the checks draw no random numbers).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.deadlines import DeadlineError, passed
from auv_mission.common.path_problem import PathProblem
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.services.path_planner.bspline import by_arc_length, curves, fit_inner, refine_inner
from auv_mission.services.path_planner.cost import PathEvaluator
from auv_mission.services.path_planner.firefly import optimise
from auv_mission.services.path_planner.grid import corridor_paths, grid_cell_m, grid_path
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
STOPPED = "stopped at the deadline"
"""Said in a result's ``reason`` when the deadline cut the planner short."""


def plan_path(
    problem: PathProblem,
    rng: np.random.Generator | None = None,
    config: PathPlannerConfig | None = None,
    alternatives: int = DEFAULT_ALTERNATIVES,
    planner: str = "firefly",
    deadline_s: float | None = None,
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
    ``feasible`` false and the broken limits in ``binding``. ``deadline_s``: the module docstring.
    """
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}: use one of {', '.join(PLANNERS)}")
    if passed(deadline_s):
        raise DeadlineError("the deadline passed before the path planner could start")
    if planner == "grid":
        return _grid(problem, deadline_s)
    started = time.process_time()
    stopped: list[str] = []  # what the deadline cut short
    evaluator = PathEvaluator(problem)
    config = config or PathPlannerConfig()
    extra = config.additions
    rng = rng or np.random.default_rng(0)
    seeds, corridors, coarse_paths = _grid_seed(problem, config, deadline_s, stopped)
    search = config
    if extra and config.polish_iterations > 0:
        search = replace(
            config,
            population=config.polish_population or config.population,
            iterations=config.polish_swarm_iterations or config.iterations,
        )
    result = optimise(
        evaluator, search, rng, seeds, feasible_first=extra and config.feasible_first, deadline_s=deadline_s
    )
    if result.stopped:
        stopped.append("swarm")
    # The swarm was judged on SEARCH_SAMPLES points per path; judge its best few again on the
    # samples the vehicle flies (a corner of land can hide between coarse samples).
    top = list(result.control_m[:RECHECK])
    fine = [fine_samples(c, problem) for c in top]
    costs = [_rank(evaluator, f) for f in fine]
    order = sorted(range(len(top)), key=lambda i: costs[i])
    candidates = [(top[i], fine[i], costs[i]) for i in order[:1]]
    if extra and config.polish_iterations > 0:
        if passed(deadline_s):
            stopped.append("polish")
        else:
            starts = [top[order[0]], *_distinct(result.control_m, problem, 1 + config.swarm_starts)[1:]]
            candidates += _polished(
                problem, evaluator, config, starts, corridors or coarse_paths, seeds[:1], deadline_s, stopped
            )
    if extra and config.grid_fallback and not any(c[2][0] == 0 for c in candidates):
        if passed(deadline_s):
            stopped.append("grid fallback")
        else:
            candidates.extend(_grid_candidates(problem, evaluator, config, deadline_s, stopped))
    best = min(candidates, key=lambda c: c[2])
    out = _result(
        best[1],
        evaluator,
        started,
        "firefly",
        control_points=best[0],
        alternatives=[fine[i] for i in order[1 : 1 + alternatives]],
    )
    if not stopped:
        return out
    note = f"{STOPPED} ({', '.join(dict.fromkeys(stopped))} cut short)"
    return replace(out, reason=f"{out.reason}; {note}" if out.reason else note)


def _grid_seed(
    problem: PathProblem, config: PathPlannerConfig, deadline_s: float | None, stopped: list[str]
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """With ``config.additions`` and a grid seed cell: the start swarm's seed (the fit of the
    fastest coarse grid path), the corridor paths and that grid path (none if the deadline
    passes while the grid is built: noted in ``stopped``)."""
    seeds: list[NDArray[np.float64]] = []
    corridors: list[NDArray[np.float64]] = []
    coarse_paths: list[NDArray[np.float64]] = []
    if not (config.additions and config.grid_seed_cell_m > 0.0):
        return seeds, corridors, coarse_paths
    coarse = None
    try:
        if config.corridor_starts > 0:
            corridors = corridor_paths(
                problem, config.grid_seed_cell_m, config.corridor_starts, deadline_s=deadline_s
            )
            coarse = corridors[0] if corridors else None
        else:
            coarse = grid_path(problem, config.grid_seed_cell_m, deadline_s=deadline_s)
    except DeadlineError:
        stopped.append("grid seed")
    if coarse is not None:
        coarse_paths.append(coarse)
        seeds.append(fit_inner(coarse, config.control_points))
    return seeds, corridors, coarse_paths


Candidate = tuple[NDArray[np.float64], NDArray[np.float64], tuple[int, float]]
"""Inner control points, the returned samples, and :func:`_rank` on them."""


def _polished(
    problem: PathProblem,
    evaluator: PathEvaluator,
    config: PathPlannerConfig,
    swarm: list[NDArray[np.float64]],
    grid: list[NDArray[np.float64]],
    seeds: list[NDArray[np.float64]],
    deadline_s: float | None = None,
    stopped: list[str] | None = None,
) -> list[Candidate]:
    """The polished paths (:mod:`polish`), each judged on its returned samples: from the swarm's
    best (and, with ``batch_polish``, its other distinct paths ``swarm[1:]`` and the straight
    line) and from the grid polylines ``grid`` (the corridors, or the grid seed's path).
    ``batch_polish`` "off": scipy per start from the swarm's best and the grid seed ``seeds``
    (inner control points), as before the batch. ``deadline_s``: the polish stops at it (the
    remaining starts and rounds skipped), noted in ``stopped``."""
    stopped = [] if stopped is None else stopped
    n, cap = config.polish_control_points, config.polish_evaluations
    if config.batch_polish != "off":
        starts = [_refined(problem, c, n) for c in swarm] + [fit_inner(c, n) for c in grid]
        starts.append(fit_inner(np.stack([problem.start_m, problem.goal_m]), n))
        batch = Polisher(problem, n, config.polish_samples, MAX_SPACING_M, deadline_s=deadline_s)
        if config.batch_polish == "lockstep":
            polished_all = list(
                batch.run_lockstep(np.stack(starts), config.polish_iterations, evaluations=cap)
            )
        else:
            polished_all = list(batch.run_batch(np.stack(starts), config.polish_iterations))
        if batch.stopped:
            stopped.append("polish")
    else:
        polished_all = []
        for c in [swarm[0], *seeds]:
            if passed(deadline_s):
                stopped.append("polish")
                break
            polished_all.append(_polish(problem, c, config, deadline_s, stopped))
    out = []
    for polished in polished_all:
        points = fine_samples(polished, problem)
        out.append((polished, points, _rank(evaluator, points)))
    if config.polish_refine > 0:
        if passed(deadline_s):
            stopped.append("re-polish")
        else:
            out += _refine_broken(problem, evaluator, out, config, deadline_s, stopped)
    return out


def _rank(evaluator: PathEvaluator, points: NDArray[np.float64]) -> tuple[int, float]:
    """Feasible (0) before safe (1: only the vehicle's limits of eq. 14 broken) before unsafe
    (2: depth, current, land or an obstacle), then by the cost of eq. 14."""
    costs = evaluator.evaluate(points[np.newaxis])
    tier = 0 if costs.violation[0] <= 0.0 else (1 if costs.safe[0] else 2)
    return (tier, float(costs.cost[0]))


def _polish(
    problem: PathProblem,
    inner: NDArray[np.float64],
    config: PathPlannerConfig,
    deadline_s: float | None = None,
    stopped: list[str] | None = None,
) -> NDArray[np.float64]:
    """``inner`` refined to ``polish_control_points`` and polished under the limits (:mod:`polish`),
    until ``deadline_s`` (then noted in ``stopped``)."""
    n = config.polish_control_points
    start = _refined(problem, inner, n)
    polisher = Polisher(problem, n, config.polish_samples, MAX_SPACING_M, deadline_s=deadline_s)
    polished = polisher.run(start, config.polish_iterations, evaluations=config.polish_evaluations)
    if polisher.stopped and stopped is not None:
        stopped.append("polish")
    return polished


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
    deadline_s: float | None = None,
    stopped: list[str] | None = None,
) -> list[Candidate]:
    """The ``polish_refine`` fastest polished paths that break a limit on their returned samples
    while no feasible one is as fast (if none is feasible: the ones that break least, by the
    weighted violation of eq. 14), polished again (in one batch) on as many samples as they are
    returned with: between the polish's samples the curve can still break a limit (sway in a
    vortex), and judged on the samples the vehicle flies it must not. Until ``deadline_s`` (then
    noted in ``stopped``)."""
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
    batch = Polisher(problem, n, samples, MAX_SPACING_M, deadline_s=deadline_s)
    starts = np.stack([c[0] for c in broken])
    if config.batch_polish != "numpy":
        refined = batch.run_lockstep(
            starts, config.polish_iterations, PENALTY_WEIGHTS[1:], config.polish_evaluations
        )
    else:
        refined = batch.run_batch(starts, config.polish_iterations, PENALTY_WEIGHTS[1:])
    if batch.stopped and stopped is not None:
        stopped.append("re-polish")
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
    problem: PathProblem,
    evaluator: PathEvaluator,
    config: PathPlannerConfig,
    deadline_s: float | None = None,
    stopped: list[str] | None = None,
) -> list[tuple[NDArray[np.float64], NDArray[np.float64], tuple[int, float]]]:
    """The 25 m grid path as a B-spline (its corners would break the yaw-rate limit), fitted and
    polished, and the grid path itself densified; each judged on its returned samples. Until
    ``deadline_s``: a grid not done by then gives none, a polish cut short its last iterate (noted
    in ``stopped``)."""
    try:
        points = grid_path(problem, GRID_FALLBACK_CELL_M, deadline_s=deadline_s)
    except DeadlineError:
        if stopped is not None:
            stopped.append("grid fallback")
        return []
    if points is None:
        return []
    length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    n = int(np.clip(round(length * GRID_FIT_PER_M), config.polish_control_points, 50))
    inner = fit_inner(points, n)
    out = []
    if config.polish_iterations > 0:
        polisher = Polisher(
            problem, n, max(config.polish_samples, 4 * n), MAX_SPACING_M, deadline_s=deadline_s
        )
        inner = polisher.run(inner, config.polish_iterations, evaluations=config.polish_evaluations)
        if polisher.stopped and stopped is not None:
            stopped.append("grid fallback")
    smooth = fine_samples(inner, problem)
    out.append((inner, smooth, _rank(evaluator, smooth)))
    dense = _densify(points)
    out.append((np.zeros((0, 3)), dense, _rank(evaluator, dense)))
    return out


def _grid(problem: PathProblem, deadline_s: float | None = None) -> PathResult:
    """The grid planner's path (:func:`grid.grid_path`, 25 m cells or coarser on a big box: then
    said in ``reason``); :class:`DeadlineError` if the grid is not done by ``deadline_s``."""
    started = time.process_time()
    points = grid_path(problem, deadline_s=deadline_s)
    cell = grid_cell_m(problem, 25.0)
    if cell > 25.0:
        out = _grid_result(problem, points, started)
        note = f"grid cells coarsened to {cell:.1f} m (the box is too big for 25 m cells)"
        return replace(out, reason=f"{out.reason}; {note}" if out.reason else note)
    return _grid_result(problem, points, started)


def _grid_result(problem: PathProblem, points: NDArray[np.float64] | None, started: float) -> PathResult:
    """The grid planner's result on its path ``points`` (``None``: none was found)."""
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
