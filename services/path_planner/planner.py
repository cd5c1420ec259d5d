"""The path planner behind one call: ``plan_path(problem, rng)`` (what ``auv-mission path`` and
the path planner service call). Returns the best path sampled at most 10 m apart, its time
through the current, its violation terms (eq. 14) and the next-best alternatives (Fig. 4).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.path_problem import PathProblem
from common.scenario import PathPlannerConfig
from services.path_planner.bspline import curves
from services.path_planner.cost import TERMS, PathEvaluator
from services.path_planner.firefly import optimise

MAX_SPACING_M = 10.0
"""CONTRACTS.md: the returned path is sampled at most this far apart."""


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
        """The JSON document of CONTRACTS.md (``auv-mission path --json``)."""
        return {
            "points": np.round(self.points, 3).tolist(),
            "time_s": self.time_s,
            "length_m": self.length_m,
            "violation": self.violation,
            "cpu_s": self.cpu_s,
        }


def fine_samples(control: NDArray[np.float64], problem: PathProblem) -> NDArray[np.float64]:
    """The path of ``control`` sampled at most :data:`MAX_SPACING_M` apart."""
    coarse = curves(control, problem.start_m, problem.goal_m, 64)[0]
    length = float(np.linalg.norm(np.diff(coarse, axis=0), axis=1).sum())
    samples = max(int(np.ceil(length / (0.5 * MAX_SPACING_M))) + 1, 2)
    return np.asarray(curves(control, problem.start_m, problem.goal_m, samples)[0], dtype=np.float64)


def plan_path(
    problem: PathProblem,
    rng: np.random.Generator | None = None,
    config: PathPlannerConfig | None = None,
    alternatives: int = 4,
) -> PathResult:
    """Plan one path with the Firefly planner (module docstring)."""
    started = time.process_time()
    evaluator = PathEvaluator(problem)
    result = optimise(evaluator, config or PathPlannerConfig(), rng or np.random.default_rng(0))
    best = fine_samples(result.control_m[0], problem)
    costs = evaluator.evaluate(best[np.newaxis])
    terms = {name: float(v) for name, v in zip(TERMS, costs.violations[0], strict=True)}
    safe = bool(costs.safe[0])
    broken = [name for name, v in terms.items() if v > 0.0]
    return PathResult(
        points=best,
        time_s=float(costs.time_s[0]),
        length_m=float(costs.length_m[0]),
        violation=float(costs.violation[0]),
        violations=terms,
        safe=safe,
        cpu_s=time.process_time() - started,
        planner="firefly",
        reason="" if not broken else "violates " + ", ".join(broken),
        control_points=result.control_m[0],
        alternatives=[fine_samples(c, problem) for c in result.control_m[1 : 1 + alternatives]],
    )
