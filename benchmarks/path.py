"""Path planner benchmark: Firefly against a fine reference on generated problems (section 3.3).

    .venv/bin/python benchmarks/path.py [--problems 30] [--limits wide|binding] [--variants paper,default]
        [--cache /tmp/path_ref.json] [--figure docs/path_planner.png]

Each problem: a 3.5 km x 3.5 km box, 12 random Lamb vortices (radius U(150, 500) m, each peaking at
U(0.1, 0.5) m/s, the field capped at 1 m/s), start and goal 2-3.5 km apart at depths U(0, 100) m,
and 0-8 obstacles (radius U(50, 250) m) spread along the start-goal line. Limits: the paper's
(``wide``: on these problems only sway binds, here and there) or ``binding`` (surge 2.3 m/s, sway
0.3 m/s, yaw rate 2 deg/s). Prints, per planner setting (:data:`VARIANTS`): the share of safe
and of feasible paths (within every limit on the returned points), CPU seconds per plan
(process time) and the travel time over the reference's (median, 90th percentile, worst, over
the feasible paths where the reference has one). The reference (:func:`reference`) is run at
two efforts; their ratio shows whether it has converged.
"""

from __future__ import annotations

import os

# One BLAS thread: OpenBLAS's idle threads spin, and their spinning is counted as this
# process's CPU time (it tripled the L-BFGS-B polish's process time on a busy machine).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import math
import statistics
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from tqdm import tqdm

from auv_mission.common.kinematics import VehicleLimits
from auv_mission.common.path_problem import PathProblem
from auv_mission.common.scenario import CurrentsConfig, PathPlannerConfig
from auv_mission.services.path_planner.bspline import curves, fit_inner, refine_inner
from auv_mission.services.path_planner.cost import PathEvaluator
from auv_mission.services.path_planner.grid import corridor_paths, grid_path
from auv_mission.services.path_planner.limits import check
from auv_mission.services.path_planner.planner import MAX_SPACING_M, PathResult, fine_samples, plan_path
from auv_mission.services.path_planner.polish import Polisher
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


BINDING = VehicleLimits(u_max_mps=2.3, v_min_mps=-0.3, v_max_mps=0.3, yaw_rate_max_rps=math.radians(2.0))
"""Limits that bind on these problems: surge, sway and yaw rate tightened."""
EARLIER_SETTINGS: dict[str, Any] = {
    "batch_polish": "off",
    "corridor_starts": 0,
    "swarm_starts": 0,
    "polish_refine": 0,
    "polish_population": 0,
    "polish_swarm_iterations": 0,
}
"""The planner as of commit a1cdf08 (before the batch polish and its starts)."""
VARIANTS: dict[str, dict[str, Any]] = {
    "paper": {"additions": False},
    "+grid seed": {"feasible_first": False, "polish_iterations": 0, "grid_fallback": False},
    "+feasible first": {"polish_iterations": 0, "grid_fallback": False},
    "+polish": {**EARLIER_SETTINGS, "grid_fallback": False},
    "+grid fallback": EARLIER_SETTINGS,
    "+small swarm": {**EARLIER_SETTINGS, "polish_population": 30, "polish_swarm_iterations": 20},
    "+lockstep batch": {"corridor_starts": 0, "swarm_starts": 0, "polish_refine": 0},
    "+corridors": {"swarm_starts": 0, "polish_refine": 0},
    "+swarm starts": {"polish_refine": 0},
    "+refine": {},
    "numpy batch": {"batch_polish": "numpy"},
    "capped polish": {"polish_evaluations": 90},
}
"""Planner settings measured: the paper's Firefly, then one addition after another (each row has
the ones above it; "+refine" is the default), the default with the numpy L-BFGS batch in
place of the lock-step L-BFGS-B, and the default with each start's L-BFGS-B capped at 90
objective values per penalty weight (``polish_evaluations``)."""
EFFORTS = {"A": (9, 150, 60, 1), "B": (17, 300, 100, 2)}
"""Reference efforts: (inner control points, samples, L-BFGS-B iterations per weight, Firefly
seeds polished)."""


def reference(problem: PathProblem, seed: int, effort: str) -> float:
    """The reference time: the fastest path within every limit found by the constrained polish
    with many control points and samples (:data:`EFFORTS`) from many starts: fits of the 25 m
    and 50 m grid paths and of the straight line, and the best paths of several Firefly runs
    (:data:`EARLIER` settings, other seeds). ``inf`` if none keeps every limit."""
    n, samples, iterations, runs = EFFORTS[effort]
    evaluator = PathEvaluator(problem)
    starts = []
    for cell in (25.0, 50.0):
        grid = grid_path(problem, cell)
        if grid is not None:
            starts.append(fit_inner(grid, n))
    starts.append(fit_inner(np.stack([problem.start_m, problem.goal_m]), n))
    for run in range(runs):
        found = plan_path(problem, np.random.default_rng(10_000 + 97 * seed + run), EARLIER, alternatives=0)
        if len(found.control_points):
            starts.append(fit_inner(curves(found.control_points, problem.start_m, problem.goal_m, 400)[0], n))
    best = math.inf
    for start in starts:
        polished = Polisher(problem, n, samples, MAX_SPACING_M).run(start, iterations)
        judged = check(fine_samples(polished, problem), evaluator)
        if judged.feasible:
            best = min(best, float(evaluator.evaluate(fine_samples(polished, problem)[None]).time_s[0]))
    return best


DIVERSE = ((25.0, 50.0), 6, 2, (9, 150, 60), (17, 300, 60))
"""Effort C: corridor grid cells, corridors per cell, Firefly seeds, then (inner control points,
samples, L-BFGS-B iterations per weight) of its two stages."""


EARLIER = replace(PathPlannerConfig(), **EARLIER_SETTINGS)
"""The planner as before the batch polish (commit a1cdf08): effort C's Firefly starts do not
move with the defaults."""


def reference_diverse(problem: PathProblem, seed: int) -> float:
    """Effort C of the reference: homotopy-diverse starts (up to 6 grid paths through different
    corridors at each of 25 m and 50 m cells, :func:`corridor_paths`; the straight line; the
    paths of 2 plans of :data:`EARLIER` with other seeds), all polished in lock step with 9 inner control
    points and 150 samples, then every result refined exactly to 17 and polished again with 300
    samples. The fastest path within every limit on its returned samples; ``inf`` if none."""
    cells, per_cell, runs, first, second = DIVERSE
    evaluator = PathEvaluator(problem)
    paths = [c for cell in cells for c in corridor_paths(problem, cell, per_cell)]
    paths.append(np.stack([problem.start_m, problem.goal_m]))
    for run in range(runs):
        found = plan_path(problem, np.random.default_rng(20_000 + 97 * seed + run), EARLIER, alternatives=0)
        if len(found.control_points):
            paths.append(curves(found.control_points, problem.start_m, problem.goal_m, 400)[0])
    best = math.inf
    n, samples, iterations = first
    starts = np.stack([fit_inner(c, n) for c in paths])
    stage = Polisher(problem, n, samples, MAX_SPACING_M).run_lockstep(starts, iterations)
    results = list(stage)
    n2, samples2, iterations2 = second
    refined = np.stack([refine_inner(c, problem.start_m, problem.goal_m, n2) for c in stage])
    results += list(Polisher(problem, n2, samples2, MAX_SPACING_M).run_lockstep(refined, iterations2))
    for polished in results:
        points = fine_samples(polished, problem)
        if check(points, evaluator).feasible:
            best = min(best, float(evaluator.evaluate(points[None]).time_s[0]))
    return best


def describe(values: list[float]) -> str:
    v = np.array(values)
    if len(v) == 0:
        return "none"
    return f"median {np.median(v):.4f}  p90 {np.percentile(v, 90):.4f}  worst {v.max():.4f}"


def variant_plans(
    args: argparse.Namespace, problems: list[PathProblem], name: str, plans: dict[str, dict[str, Any]]
) -> list[Any]:
    """The plans of setting ``name`` (:data:`VARIANTS`), or their summaries kept in ``--plans``."""
    config = replace(PathPlannerConfig(), **VARIANTS[name])
    out: list[Any] = []
    for seed, p in enumerate(tqdm(problems, desc=name, leave=False)):
        key = f"{args.limits}/{name}/{seed}"
        if key in plans:
            out.append(SimpleNamespace(**plans[key]))
            continue
        r = plan_path(p, np.random.default_rng(seed), config)
        out.append(r)
        if args.plans:
            plans[key] = {
                "time_s": r.time_s,
                "feasible": r.feasible,
                "safe": r.safe,
                "cpu_s": r.cpu_s,
                "violations": r.violations,
            }
            args.plans.write_text(json.dumps(plans, indent=0))
    return out


def print_row(name: str, results: list[Any], ref: list[float]) -> None:
    """One setting's line: safe and feasible shares, CPU, time over the reference's."""
    ratios = [r.time_s / t for r, t in zip(results, ref, strict=True) if r.feasible and math.isfinite(t)]
    broken: dict[str, int] = {}
    for r in results:
        for term, value in r.violations.items():
            broken[term] = broken.get(term, 0) + (value > 0.0)
    cpu = [r.cpu_s for r in results]
    where = [r.feasible for r, t in zip(results, ref, strict=True) if math.isfinite(t)]
    print(
        f"  {name:16s} safe {np.mean([r.safe for r in results]):6.1%}  "
        f"feasible {np.mean([r.feasible for r in results]):6.1%} ({sum(where)} of {len(where)} where "
        f"the reference is)  CPU s median {statistics.median(cpu):.3f} max {max(cpu):.3f}  "
        f"time / reference ({len(ratios)} feasible): {describe(ratios)}"
    )
    print("  " + " " * 16 + " breaking: " + ", ".join(f"{k} {v}" for k, v in broken.items() if v))
    missed = [
        i
        for i, (r, t) in enumerate(zip(results, ref, strict=True))
        if math.isfinite(t) and (not r.feasible or r.time_s > 1.02 * t)
    ]
    beats = [
        i for i, (r, t) in enumerate(zip(results, ref, strict=True)) if r.feasible and r.time_s < 0.999 * t
    ]
    if beats:
        print("  " + " " * 16 + f" faster than the reference by over 0.1%: problems {beats}")
    if missed:
        print("  " + " " * 16 + f" over 1.02 or infeasible where the reference is not: problems {missed}")


def reference_times(
    args: argparse.Namespace, problems: list[PathProblem], cache: dict[str, float], efforts: list[str]
) -> tuple[dict[str, list[float]], list[float]]:
    """Per effort the reference times (``nan``: not cached with ``--cached``), and per problem the
    best of them (``inf``: no effort found a path within every limit)."""
    refs: dict[str, list[float]] = {}
    for effort in efforts:
        refs[effort] = []
        for seed, problem in enumerate(tqdm(problems, desc=f"reference {effort}", leave=False)):
            key = f"{args.limits}/{effort}/{seed}"
            if key not in cache and not args.cached:
                run = reference_diverse(problem, seed) if effort == "C" else reference(problem, seed, effort)
                cache[key] = run
                if args.cache:
                    args.cache.write_text(json.dumps(cache, indent=0))
            refs[effort].append(cache.get(key, math.nan))
    ref = []
    for values in zip(*refs.values(), strict=True):
        known = [v for v in values if not math.isnan(v)]
        ref.append(min(known, default=math.inf))
    return refs, ref


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--problems", type=int, default=30)
    parser.add_argument("--limits", choices=("wide", "binding"), default="wide")
    parser.add_argument(
        "--variants", default=",".join(VARIANTS), help="comma-separated, of: " + ", ".join(VARIANTS)
    )
    parser.add_argument("--cache", type=Path, help="a JSON file keeping the reference times between runs")
    parser.add_argument("--figure", type=Path, help="also draw the first problem with an obstacle")
    parser.add_argument(
        "--efforts", default="A,B,C", help="reference efforts: A, B (reference) and C (reference_diverse)"
    )
    parser.add_argument("--cached", action="store_true", help="use only the cached reference times")
    parser.add_argument(
        "--plans",
        type=Path,
        help="a JSON file keeping each setting's plans (time, feasible, CPU) between runs",
    )
    args = parser.parse_args()
    problems = [problem_for(seed) for seed in range(args.problems)]
    if args.limits == "binding":
        problems = [replace(p, limits=BINDING) for p in problems]
    cache: dict[str, float] = json.loads(args.cache.read_text()) if args.cache and args.cache.exists() else {}
    efforts = args.efforts.split(",")
    refs, ref = reference_times(args, problems, cache, efforts)
    print(f"path problems: {args.problems} (3.5 km box, 12 vortices, 0-8 obstacles, 2-3.5 km legs)")
    print(f"  limits: {args.limits}")
    print(
        f"  reference (best of efforts {', '.join(efforts)}): {sum(map(math.isfinite, ref))} of "
        f"{len(ref)} with a path within every limit"
    )
    for effort in efforts:
        mine = refs[effort]
        have = [i for i, v in enumerate(mine) if not math.isnan(v)]
        ratios = [mine[i] / ref[i] for i in have if math.isfinite(mine[i]) and math.isfinite(ref[i])]
        missing = sum(1 for i in have if math.isinf(mine[i]) and math.isfinite(ref[i]))
        print(
            f"    effort {effort} ({len(have)} problems): / reference {describe(ratios)}; "
            f"none where the reference has one: {missing}; over 1.005: {sum(r > 1.005 for r in ratios)}"
        )
    grid = [plan_path(p, planner="grid") for p in problems]
    grid_ratios = [g.time_s / r for g, r in zip(grid, ref, strict=True) if g.feasible and math.isfinite(r)]
    print(
        f"  {'grid':16s} feasible {np.mean([g.feasible for g in grid]):6.1%}  "
        f"time / reference ({len(grid_ratios)} feasible): {describe(grid_ratios)}"
    )
    plans: dict[str, dict[str, Any]] = (
        json.loads(args.plans.read_text()) if args.plans and args.plans.exists() else {}
    )
    first: list[PathResult] = []
    for name in args.variants.split(","):
        results = variant_plans(args, problems, name, plans)
        first = first or [r for r in results if isinstance(r, PathResult)]
        print_row(name, results, ref)
    if args.figure and first:
        from auv_mission.figures import render_path

        index = next((i for i, p in enumerate(problems) if len(p.obstacle_radii_m) >= 3), 0)
        render_path(problems[index], first[index], grid[index], args.figure)
        print(f"  figure: problem {index} -> {args.figure}")


if __name__ == "__main__":
    main()
