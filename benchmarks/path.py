"""Path planner benchmark: Firefly against the grid planner on generated problems (section 3.3).

    .venv/bin/python benchmarks/path.py [--problems 100] [--figure docs/path_planner.png]

Each problem: a 3.5 km x 3.5 km box, 12 random Lamb vortices (radius U(150, 500) m, each peaking at
U(0.1, 0.5) m/s, the field capped at 1 m/s), start and goal 2-3.5 km apart at depths U(0, 100) m,
and 0-8 obstacles (radius U(50, 250) m) spread along the start-goal line. Prints the Firefly
planner's travel time over the grid planner's (median, 90th percentile, worst), the share of safe
paths, and CPU seconds per plan for both (process time).
"""

from __future__ import annotations

import argparse
import statistics
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from auv_mission.common.path_problem import PathProblem
from auv_mission.common.scenario import CurrentsConfig
from auv_mission.services.path_planner.planner import PathResult, plan_path
from auv_mission.services.world.ocean import true_field

BOX_M = 3500.0
CURRENTS = replace(CurrentsConfig(), radius_m=(150.0, 500.0), center_margin_m=300.0)


def problem_for(seed: int) -> PathProblem:
    rng = np.random.default_rng(seed)
    field = true_field(CURRENTS, BOX_M, BOX_M, rng)
    while True:
        start = np.array([*rng.uniform(100.0, BOX_M - 100.0, 2), rng.uniform(0.0, 100.0)])
        goal = np.array([*rng.uniform(100.0, BOX_M - 100.0, 2), rng.uniform(0.0, 100.0)])
        if 2000.0 <= np.linalg.norm((goal - start)[:2]) <= 3500.0:
            break
    centers: list[np.ndarray] = []
    radii: list[float] = []
    count = int(rng.integers(0, 9))
    direction = (goal - start)[:2] / np.linalg.norm((goal - start)[:2])
    normal = np.array([-direction[1], direction[0]])
    while len(radii) < count:
        radius = rng.uniform(50.0, 250.0)
        xy = start[:2] + rng.uniform(0.15, 0.85) * (goal - start)[:2] + rng.normal(0.0, 300.0) * normal
        center = np.array([*xy, rng.uniform(0.0, 100.0)])
        if min(np.linalg.norm(center - start), np.linalg.norm(center - goal)) > radius + 50.0:
            centers.append(center)
            radii.append(radius)
    return PathProblem(
        start_m=start,
        goal_m=goal,
        speed_mps=2.0,
        bounds_m=np.array([[0.0, BOX_M], [0.0, BOX_M], [0.0, 100.0]]),
        currents=field,
        obstacle_centers_m=np.array(centers, dtype=float).reshape(-1, 3),
        obstacle_radii_m=np.array(radii, dtype=float),
    )


def describe(values: list[float]) -> str:
    v = np.array(values)
    return f"median {np.median(v):.4f}  p90 {np.percentile(v, 90):.4f}  worst {v.max():.4f}"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--problems", type=int, default=100)
    parser.add_argument("--figure", type=Path, help="also draw the first problem with an obstacle")
    args = parser.parse_args()
    firefly: list[PathResult] = []
    grid: list[PathResult] = []
    problems = [problem_for(seed) for seed in range(args.problems)]
    for seed, problem in enumerate(tqdm(problems, desc="plans", leave=False)):
        firefly.append(plan_path(problem, np.random.default_rng(seed)))
        grid.append(plan_path(problem, planner="grid"))
    both = [(f, g) for f, g in zip(firefly, grid, strict=True) if g.safe]
    ratios = [f.time_s / g.time_s for f, g in both]
    print(f"path problems: {args.problems} (3.5 km box, 12 vortices, 0-8 obstacles, 2-3.5 km legs)")
    print(f"  Firefly / grid travel time ({len(both)} problems with a grid path): {describe(ratios)}")
    # The grid planner keeps surge and sway but does not see pitch or yaw rate.
    clean = [f.time_s / g.time_s for f, g in both if g.violation == 0.0]
    print(f"  ... where the grid path is within all limits too ({len(clean)}): {describe(clean)}")
    for name, results in (("Firefly", firefly), ("grid", grid)):
        cpu = [r.cpu_s for r in results]
        within = sum(r.violation == 0.0 for r in results)
        print(
            f"  {name:8s} safe {sum(r.safe for r in results) / len(results):6.1%}  "
            f"within all limits {within / len(results):6.1%}  "
            f"CPU s median {statistics.median(cpu):.3f}  max {max(cpu):.3f}"
        )
    broken: dict[str, int] = {}
    for r in firefly:
        for term, value in r.violations.items():
            broken[term] = broken.get(term, 0) + (value > 0.0)
    print("  Firefly paths breaking each limit: " + ", ".join(f"{k} {v}" for k, v in broken.items()))
    if args.figure:
        from auv_mission.figures import render_path

        index = next((i for i, p in enumerate(problems) if len(p.obstacle_radii_m) >= 3), 0)
        render_path(problems[index], firefly[index], grid[index], args.figure)
        print(f"  figure: problem {index} -> {args.figure}")


if __name__ == "__main__":
    main()
