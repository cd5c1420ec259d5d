"""Exact route planner: the branch-and-cut solver against the first formulation, side by side.

    .venv/bin/python benchmarks/exact.py [--sizes 100:10 200:3] [--time-limit 60] [--only new]
    .venv/bin/python benchmarks/exact.py --sizes 0:20      # paper-size problems: same optimum?

Problems as in benchmarks/route.py's scaling table (the default scenario's world on the 10 km
box, ``problem_for(seed, waypoints=(n, n))``, seeds 2000, 2001, ...). For each size and seed,
both solvers run in this process one after the other: ``new`` = ``solve_exact`` (root cuts,
MIP rounds from DE's route, highspy), ``old`` = ``solve_exact_reference`` (scipy milp, cycles of
integer solutions only). Per solver: median and max wall and CPU seconds (process time, all
threads), proved count, and whether both proved the same weight. CPU is the steadier figure on
a shared machine; the per-problem ratio old/new is taken on CPU seconds.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from route import problem_for

from auv_mission.services.route_planner.exact import (
    ExactResult,
    solve_exact,
    solve_exact_reference,
)
from auv_mission.services.route_planner.routes import RouteGraph

SOLVERS: dict[str, Callable[[RouteGraph, float], ExactResult]] = {
    "new": lambda graph, limit: solve_exact(graph, limit),
    "old": lambda graph, limit: solve_exact_reference(graph, limit),
}


def weight_of(result: ExactResult, graph: RouteGraph) -> float:
    route = np.asarray(result.route, dtype=np.int64)
    return float(graph.weight[route[:-1], route[1:]].sum()) if len(route) > 1 else 0.0


PAPER = 0
"""``--sizes 0:COUNT``: the paper-size problems of benchmarks/route.py (30-50 waypoints, seeds
1000, 1001, ...) instead of a fixed size."""


def run(sizes: list[tuple[int, int]], limit_s: float, names: list[str]) -> None:
    print(f"exact planner, time limit {limit_s:g} s per solve; seconds: wall / CPU")
    for n, count in sizes:
        rows: dict[str, dict[str, list[float]]] = {
            k: {"wall": [], "cpu": [], "ok": [], "w": []} for k in names
        }
        first = 1000 if n == PAPER else 2000
        for seed in range(first, first + count):
            problem = problem_for(seed) if n == PAPER else problem_for(seed, waypoints=(n, n))
            graph = RouteGraph.from_problem(problem)
            line = [f"  n={problem.node_count} seed {seed}:"]
            for name in names:
                wall, cpu = time.perf_counter(), time.process_time()
                result = SOLVERS[name](graph, limit_s)
                wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
                row = rows[name]
                row["wall"].append(wall)
                row["cpu"].append(cpu)
                row["ok"].append(float(result.optimal))
                row["w"].append(weight_of(result, graph))
                proved = "proved" if result.optimal else "open"
                w = row["w"][-1]
                line.append(f"{name} {wall:6.1f}/{cpu:6.1f} s {proved:6s} w {w:8.4f} rounds {result.rounds}")
            print("  ".join(line), flush=True)
        print(f"{'paper size (30-50)' if n == PAPER else f'n={n}'}, {count} problems:")
        for name in names:
            row = rows[name]
            spans = [
                f"{k} median {statistics.median(row[k]):.1f} max {max(row[k]):.1f}" for k in ("wall", "cpu")
            ]
            print(f"  {name}: proved {int(sum(row['ok']))}/{count}; " + "; ".join(spans))
        if {"new", "old"} <= set(names):
            both = [
                i for i in range(count) if rows["new"]["ok"][i] and rows["old"]["ok"][i]
            ]  # both proved: same weight?
            same = sum(abs(rows["new"]["w"][i] - rows["old"]["w"][i]) <= 1e-6 for i in both)
            ratios = [rows["old"]["cpu"][i] / max(rows["new"]["cpu"][i], 1e-9) for i in range(count)]
            print(
                f"  both proved {len(both)}, same weight {same}; CPU old/new median "
                f"{statistics.median(ratios):.1f} (min {min(ratios):.1f}, old capped at the limit)"
            )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--sizes", nargs="+", default=["100:10", "200:3"], help="waypoints:problems (0: paper size)"
    )
    parser.add_argument("--time-limit", type=float, default=60.0, help="per solve, seconds")
    parser.add_argument("--only", choices=sorted(SOLVERS), help="run one solver only")
    args = parser.parse_args()
    sizes = [(int(a), int(b)) for a, b in (s.split(":") for s in args.sizes)]
    run(sizes, args.time_limit, [args.only] if args.only else ["new", "old"])


if __name__ == "__main__":
    main()
