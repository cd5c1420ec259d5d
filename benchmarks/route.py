"""Route planner benchmark: DE against the exact optimum on paper-size problems, and scaling.

    .venv/bin/python benchmarks/route.py [--problems 100] [--scaling 5] [--time-limit 60] [--tsiligirides]

Problems are the paper's (section 5) on the real map: waypoints U(30, 50), 15 tasks, 7200 s,
from the default scenario with seeds 1000, 1001, ... For each, the exact planner (MILP, HiGHS)
gives the optimum; DE runs in several configurations, from the paper's alone to ours, so the
table says what each addition buys. Then: tasks done under eq. 3 as printed and under the
default weights, and under the paper's route cost (eq. 22-23). CPU seconds are process time on
one core. Last, a scaling table for 50-500 waypoints. ``--tsiligirides``: first, DE at its
defaults on the orienteering sets of Tsiligirides (1984) against their best-known scores
(benchmarks/data/orienteering/README.md).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from auv_mission.common.route_problem import RouteProblem
from auv_mission.common.scenario import GraphConfig, RoutePlannerConfig, Scenario, TasksConfig, WeightModel
from auv_mission.services.route_planner.orienteering import (
    orienteering_route_problem,
    orienteering_score,
    read_orienteering,
)
from auv_mission.services.route_planner.planner import RouteResult, plan_route
from auv_mission.services.world.model import build_world

PAPER = RoutePlannerConfig(
    greed=0.0,
    lookahead=False,
    budget_aware=False,
    polish=False,
    polish_top=1,
    kicks=0,
    patience=10**6,
    restarts=0,
    generations=200,
)
_BIASED = replace(PAPER, budget_aware=True, greed=1.0)
VARIANTS = [
    ("paper DE (keys only, no budget check, 200 generations)", PAPER),
    ("+ budget-aware decoder", replace(PAPER, budget_aware=True)),
    ("+ greedy bias (greed 1)", _BIASED),
    ("+ lookahead in the greedy bias (always)", replace(_BIASED, lookahead=True)),
    ("+ lookahead only on dense graphs (auto: here never)", replace(_BIASED, lookahead="auto")),
    ("+ local search on the best", replace(_BIASED, lookahead="auto", polish=True)),
    ("+ 60 kicks (iterated local search)", replace(_BIASED, lookahead="auto", polish=True, kicks=60)),
    ("+ early stop (patience 10, 100 generations)", replace(RoutePlannerConfig(), restarts=0, polish_top=1)),
    ("+ local search on the 3 best", replace(RoutePlannerConfig(), restarts=0)),
    ("+ 4 restarts, each epoch's best polished = default", RoutePlannerConfig()),
    ("the default with lookahead always", replace(RoutePlannerConfig(), lookahead=True)),
    ("the default with population 200", replace(RoutePlannerConfig(), population=200)),
]
ORIENTEERING = Path(__file__).parent / "data" / "orienteering"


def problem_for(
    seed: int, waypoints: tuple[int, int] = (30, 50), model: WeightModel = "intent"
) -> RouteProblem:
    scenario = replace(
        Scenario(seed=seed),
        graph=replace(GraphConfig(), waypoints=waypoints),
        tasks=replace(TasksConfig(), weight_model=model),
    )
    return build_world(scenario).route_problem()


def timed_exact(problem: RouteProblem, limit_s: float) -> tuple[RouteResult, float]:
    start = time.perf_counter()
    result = plan_route(problem, "exact", time_limit_s=limit_s)
    return result, time.perf_counter() - start


def describe(values: list[float]) -> str:
    v = np.array(values)
    return f"median {np.median(v):.4f}  p5 {np.percentile(v, 5):.4f}  worst {v.min():.4f}"


def paper_size(count: int, limit_s: float) -> None:
    seeds = range(1000, 1000 + count)
    problems = [problem_for(s) for s in seeds]
    optimum: list[RouteResult] = []
    walls: list[float] = []
    for p in tqdm(problems, desc="exact", leave=False):
        result, wall = timed_exact(p, limit_s)
        optimum.append(result)
        walls.append(wall)
    proved = sum(r.optimal for r in optimum)
    print(
        f"paper-size problems: {count} (waypoints {min(p.node_count for p in problems)}-"
        f"{max(p.node_count for p in problems)}, 15 tasks, 7200 s); exact proved {proved}/{count}"
    )
    print(
        f"  exact planner: wall s median {statistics.median(walls):.2f}  max {max(walls):.2f}; "
        f"CPU s median {statistics.median(r.cpu_s for r in optimum):.2f}  "
        f"max {max(r.cpu_s for r in optimum):.2f}"
    )
    print(
        f"  {'DE configuration':56s} {'weight ratio to optimum':44s} {'feasible':8s} {'CPU s median/max':16s}"
    )
    for label, config in VARIANTS:
        ratios, cpu, ok = [], [], 0
        for seed, p, best in tqdm(
            list(zip(seeds, problems, optimum, strict=True)), desc=label[:20], leave=False
        ):
            r = plan_route(p, "de", np.random.default_rng(seed), config)
            ratios.append(r.weight / best.weight if best.weight > 0 else 1.0)
            cpu.append(r.cpu_s)
            ok += r.feasible
        print(
            f"  {label:56s} {describe(ratios):44s} {ok / count:8.0%} "
            f"{statistics.median(cpu):.3f}/{max(cpu):.3f}"
        )
    weight_models(seeds, optimum, limit_s)


def weight_models(seeds: range, optimum: list[RouteResult], limit_s: float) -> None:
    """Tasks done by the optimal route (and DE's) under each weight model and objective."""
    print("  tasks done per mission (of 15), by the weights the route maximises:")
    rows: dict[str, list[int]] = {"intent, exact": [r.tasks for r in optimum]}
    rows["intent, DE"] = []
    rows["paper eq. 3, exact"] = []
    rows["paper eq. 3, DE"] = []
    rows["paper cost eq. 22-23, DE"] = []
    for seed in tqdm(seeds, desc="weight models", leave=False):
        intent, literal = problem_for(seed), problem_for(seed, model="paper")
        rows["intent, DE"].append(plan_route(intent, "de", np.random.default_rng(seed)).tasks)
        rows["paper eq. 3, exact"].append(timed_exact(literal, limit_s)[0].tasks)
        rows["paper eq. 3, DE"].append(plan_route(literal, "de", np.random.default_rng(seed)).tasks)
        cost = replace(RoutePlannerConfig(), objective="paper-cost")
        rows["paper cost eq. 22-23, DE"].append(
            plan_route(intent, "de", np.random.default_rng(seed), cost).tasks
        )
    for label, tasks in rows.items():
        t = np.array(tasks)
        spread = f"min {t.min():2d}  max {t.max():2d}"
        print(f"    {label:28s} mean {t.mean():5.2f}  median {np.median(t):4.1f}  {spread}")


def scaling(per_size: int, limit_s: float) -> None:
    print(f"scaling ({per_size} problems per size, exact time limit {limit_s:g} s):")
    header = ("waypoints", "edges", "DE CPU s", "exact wall s", "proved", "DE/optimum", "DE/exact best")
    widths = (9, 6, 9, 13, 7, 11, 14)
    print("  " + " ".join(f"{h:>{w}s}" for h, w in zip(header, widths, strict=True)))
    for n in (50, 100, 200, 500):
        cpu, wall, edges = [], [], []
        proved: list[float] = []  # DE / optimum where the exact planner proved it
        unproved: list[float] = []  # DE / the exact planner's best route where it did not
        for seed in range(2000, 2000 + per_size):
            p = problem_for(seed, waypoints=(n, n))
            edges.append(p.edge_count)
            de = plan_route(p, "de", np.random.default_rng(seed))
            ex, w = timed_exact(p, limit_s)
            cpu.append(de.cpu_s)
            wall.append(w)
            if ex.weight > 0:
                (proved if ex.optimal else unproved).append(de.weight / ex.weight)
        spans = [f"{min(r):.3f}-{max(r):.3f}" if r else "n/a" for r in (proved, unproved)]
        print(
            f"  {n:9d} {int(np.median(edges)):6d} {statistics.median(cpu):9.3f} "
            f"{statistics.median(wall):13.2f} {len(proved):4d}/{per_size} {spans[0]:>11s} {spans[1]:>14s}"
        )


def best_known() -> dict[str, dict[float, float]]:
    """Set -> budget -> best-known score (benchmarks/data/orienteering/best_known.json)."""
    table = json.loads((ORIENTEERING / "best_known.json").read_text())
    return {s: {float(b): float(v) for b, v in row.items()} for s, row in table.items() if s.isdigit()}


def tsiligirides(seed: int = 0) -> None:
    """DE at its defaults on the Tsiligirides (1984) sets 1-3, each budget, against the best-known
    scores; CPU seconds are process time of one solve (``plan_route``, graph building included)."""
    print(
        "Tsiligirides (1984) orienteering sets 1-3, DE at its defaults, one solve each (seed",
        seed,
        end="):\n",
    )
    print(f"  {'set':>3s} {'budget':>6s} {'best-known':>10s} {'ours':>6s} {'ratio':>6s} {'CPU s':>6s}")
    ratios: dict[str, list[float]] = {}
    cpu: list[float] = []
    for name, row in best_known().items():
        instance = read_orienteering(ORIENTEERING / f"tsiligirides_{name}.txt")
        for budget, best in row.items():
            result = plan_route(
                orienteering_route_problem(instance, budget), "de", np.random.default_rng(seed)
            )
            score = orienteering_score(result.nodes, instance)
            ratios.setdefault(name, []).append(score / best)
            cpu.append(result.cpu_s)
            print(f"  {name:>3s} {budget:6g} {best:10g} {score:6g} {score / best:6.3f} {result.cpu_s:6.3f}")
    for name, r in ratios.items():
        print(f"  set {name}: median {statistics.median(r):.3f}  worst {min(r):.3f}")
    every = [v for r in ratios.values() for v in r]
    print(
        f"  all {len(every)}: median {statistics.median(every):.3f}  worst {min(every):.3f}; "
        f"CPU s median {statistics.median(cpu):.3f}  max {max(cpu):.3f}, "
        f"{sum(c > 1.0 for c in cpu)} over 1 s"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--problems", type=int, default=100)
    parser.add_argument("--scaling", type=int, default=5, help="problems per size in the scaling table")
    parser.add_argument("--time-limit", type=float, default=60.0, help="exact planner limit, seconds")
    parser.add_argument(
        "--tsiligirides", action="store_true", help="also the Tsiligirides (1984) orienteering sets 1-3"
    )
    args = parser.parse_args()
    if args.tsiligirides:
        tsiligirides()
    if args.problems:
        paper_size(args.problems, args.time_limit)
    if args.scaling:
        scaling(args.scaling, args.time_limit)


if __name__ == "__main__":
    main()
