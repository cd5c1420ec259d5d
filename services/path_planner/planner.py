"""The path planner behind one call: ``plan_path(problem, rng)`` (what ``auv-mission path`` and
the path planner service call). Returns the best path sampled at most 10 m apart, its time
through the current, its violation terms (eq. 14) and the next-best alternatives (Fig. 4).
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
from auv_mission.services.path_planner.bspline import curves, fit_inner
from auv_mission.services.path_planner.cost import TERMS, PathEvaluator
from auv_mission.services.path_planner.firefly import optimise
from auv_mission.services.path_planner.grid import grid_path

MAX_SPACING_M = 10.0
"""docs/contracts.md: the returned path is sampled at most this far apart."""


@dataclass(frozen=True)
class PathResult:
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

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of docs/contracts.md (``auv-mission path --json``)."""
        return {
            "points": np.round(self.points, 3).tolist(),
            "time_s": self.time_s,
            "length_m": self.length_m,
            "violation": self.violation,
            "cpu_s": self.cpu_s,
        }


def fine_sample_count(control: NDArray[np.float64], problem: PathProblem) -> int:
    """How many uniform parameter samples keep the path of ``control`` within :data:`MAX_SPACING_M`."""
    coarse = curves(control, problem.start_m, problem.goal_m, 64)[0]
    length = float(np.linalg.norm(np.diff(coarse, axis=0), axis=1).sum())
    return max(int(np.ceil(length / (0.5 * MAX_SPACING_M))) + 1, 2)


def fine_samples(control: NDArray[np.float64], problem: PathProblem) -> NDArray[np.float64]:
    """The path of ``control`` sampled at most :data:`MAX_SPACING_M` apart."""
    samples = fine_sample_count(control, problem)
    return np.asarray(curves(control, problem.start_m, problem.goal_m, samples)[0], dtype=np.float64)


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
    """Plan one path with the Firefly planner (module docstring) or the grid planner."""
    if planner == "grid":
        return _grid(problem)
    if planner != "firefly":
        raise ValueError(f"unknown planner {planner!r}: use one of {', '.join(PLANNERS)}")
    started = time.process_time()
    evaluator = PathEvaluator(problem)
    config = config or PathPlannerConfig()
    seeds = []
    if config.grid_seed_cell_m > 0.0:
        coarse = grid_path(problem, config.grid_seed_cell_m)
        if coarse is not None:
            seeds.append(fit_inner(coarse, config.control_points))
    result = optimise(evaluator, config, rng or np.random.default_rng(0), seeds)
    # The swarm was judged on SEARCH_SAMPLES points per path; judge its best few again on the
    # fine samples the vehicle flies (a corner of land can hide between coarse samples).
    top = result.control_m[:RECHECK]
    samples = max(fine_sample_count(c, problem) for c in top)  # one batch, as many samples for all
    fine = curves(top, problem.start_m, problem.goal_m, samples)
    order = np.argsort(evaluator.evaluate(fine).cost, kind="stable")
    best = int(order[0])
    return _result(
        fine[best],
        evaluator,
        started,
        "firefly",
        control_points=top[best],
        alternatives=[fine[int(i)] for i in order[1 : 1 + alternatives]],
    )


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
    terms = {name: float(v) for name, v in zip(TERMS, costs.violations[0], strict=True)}
    broken = [name for name, v in terms.items() if v > 0.0]
    return PathResult(
        points=points,
        time_s=float(costs.time_s[0]),
        length_m=float(costs.length_m[0]),
        violation=float(costs.violation[0]),
        violations=terms,
        safe=bool(costs.safe[0]),
        cpu_s=time.process_time() - started,
        planner=planner,
        reason="" if not broken else "violates " + ", ".join(broken),
        **extra,
    )
