"""The paper's Fig. 5-6: the Firefly path cost and its violation over the iterations, for a few paths.

    .venv/bin/python benchmarks/firefly_convergence.py [--paths 3] [--figure FILE]

Problems are benchmarks/path.py's (seeds 0, 1, ...), with the wide limits and with the binding
ones (surge 2.3 m/s, sway 0.3 m/s, yaw rate 2 deg/s). Each runs the paper's Firefly as written
(the penalty cost of eq. 14 alone, no grid seed) and with our feasible-first brightness, the same
seed for both: the brightest firefly's cost (eq. 13-14: travel time plus weighted violation) and
its violation per iteration (docs/path_planner_convergence.png). Prints both at iterations 0, 10,
25, 50 and 100.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from path import BINDING, problem_for  # benchmarks/path.py, beside this script

from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.services.path_planner.cost import PathEvaluator
from auv_mission.services.path_planner.firefly import FireflyResult, optimise

MARKS = (0, 10, 25, 50, 100)


def runs(seed: int, binding: bool) -> dict[str, FireflyResult]:
    problem = problem_for(seed)
    if binding:
        problem = replace(problem, limits=BINDING)
    evaluator = PathEvaluator(problem)
    config = PathPlannerConfig()
    return {
        name: optimise(evaluator, config, np.random.default_rng(seed), None, feasible_first=first)
        for name, first in (("paper", False), ("feasible first", True))
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--paths", type=int, default=3)
    parser.add_argument("--figure", type=Path, default=Path("docs/path_planner_convergence.png"))
    args = parser.parse_args()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    print(f"{'limits':8s} {'path':>4s} {'Firefly':15s} " + " ".join(f"{'it ' + str(m):>17s}" for m in MARKS))
    print(f"{'':29s}" + " ".join(f"{'cost s / viol.':>17s}" for _ in MARKS))
    for col, binding in enumerate((False, True)):
        for seed in range(args.paths):
            for name, result in runs(seed, binding).items():
                cost, violation = np.array(result.brightest_history).T
                style = "-" if name == "paper" else "--"
                label = f"path {seed}, {name}"
                axes[0, col].plot(cost, style, color=f"C{seed}", label=label)
                axes[1, col].plot(np.maximum(violation, 1e-3), style, color=f"C{seed}", label=label)
                marks = " ".join(f"{cost[m]:9.1f}/{violation[m]:7.1f}" for m in MARKS if m < len(cost))
                print(f"{'binding' if binding else 'wide':8s} {seed:4d} {name:15s} {marks}")
        title = "binding limits" if binding else "wide limits"
        axes[0, col].set_title(f"Fig. 5: best path cost ({title})")
        axes[0, col].set_yscale("log")
        axes[0, col].set_ylabel("cost (s, eq. 13-14)")
        axes[1, col].set_title(f"Fig. 6: its violation ({title})")
        axes[1, col].set_yscale("log")
        axes[1, col].set_ylabel("weighted violation (s; 0 drawn at 1e-3)")
        axes[1, col].set_xlabel("iteration")
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(args.figure, dpi=110)
    print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
