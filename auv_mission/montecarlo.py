"""``auv-mission montecarlo``: the paper's section 5 study, flown through the services.

Each mission is the scenario (default: the paper's, whose defaults are section 5's protocol:
30-50 waypoints, a random topology, 15 tasks, 7200 s, the real map, a static current, random
uncertain obstacles) with seed ``S + i``. ``J`` jobs run side by side, each with its own
supervisor (router and the four services) on a port of its own; each mission is flown by
:func:`auv_mission.run.run_mission` (recorded to ``DIR/missions/seed-N/mission.mcap``), so what is
measured is the system over the bus. For each mission the study also solves the *offline
optimum*: the exact route planner (HiGHS MILP) on the same graph with perfect knowledge of the
current and the whole budget (no reserve), each edge at its straight leg through the true current
in the direction the route takes it (the exact planner over directed arcs; paths detour round
obstacles, though a curved path can also beat the straight leg), so the report can say how much of
the best possible weight each mission obtained; and the same with each edge at the slower of its
directions (the *conservative* optimum: what an undirected route model can promise).

Rows are appended to ``DIR/runs.csv`` and ``DIR/edges.csv`` as each mission ends, so an
interrupted study resumes where it stopped (seeds already in ``runs.csv`` are skipped). At the
end: ``DIR/fig9.png``, ``fig10.png``, ``fig11.png`` (the paper's Fig. 9-11) and ``DIR/report.md``.
"""

from __future__ import annotations

import csv
import statistics
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from auv_mission.common.scenario import Scenario
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.run import run_mission
from auv_mission.supervisor import Supervisor, free_endpoint

RUN_COLUMNS = (
    "seed",
    "waypoints",
    "edges",
    "tasks_available",
    "success",
    "outcome",
    "weight",
    "tasks_done",
    "optimum_weight",
    "optimum_proved",
    "weight_share",
    "conservative_weight",
    "conservative_proved",
    "conservative_share",
    "route_cost_s",
    "path_cost",
    "route_violation_s",
    "path_violation",
    "unsafe_paths",
    "edges_over_limits",
    "route_cpu_s",
    "path_cpu_s",
    "planner_cpu_s",
    "route_calls",
    "path_calls",
    "reroutes",
    "route_time_s",
    "remaining_s",
    "collisions",
    "mission_wall_s",
)
EDGE_COLUMNS = (
    "seed",
    "index",
    "u",
    "v",
    "task",
    "t_exp_s",
    "t_path_s",
    "t_path_eq25_s",
    "t_flown_s",
    "path_cpu_s",
    "path_violation",
    "path_safe",
    "limits_broken",
    "replans",
)
OPTIMUM_TIME_LIMIT_S = 30.0


Optimum = tuple[float, bool, int, int]
"""``(weight, proved, nodes, edges)`` of one offline optimum."""


def offline_optima(scenario: Scenario, time_limit_s: float = OPTIMUM_TIME_LIMIT_S) -> tuple[Optimum, Optimum]:
    """The best weight with perfect knowledge (module docstring), two ways: ``(directed, conservative)``.

    Directed: each edge at its straight leg through the true current in the direction the route
    takes it (the exact planner over directed arcs). Conservative: each edge at the slower of its
    two directions (what an undirected route model can promise, as the vehicle plans). One world
    and one set of straight-leg times serve both.
    """
    from auv_mission.common.expected_times import straight_leg_times_s
    from auv_mission.services.route_planner.exact import solve_exact
    from auv_mission.services.route_planner.routes import RouteGraph
    from auv_mission.services.world.model import build_world

    world = build_world(scenario)
    problem = world.route_problem()
    there, back = straight_leg_times_s(problem, world.currents)

    def solve(travel_s: np.ndarray, directed: tuple[np.ndarray, np.ndarray] | None) -> Optimum:
        graph = RouteGraph.from_problem(replace(problem, travel_s=travel_s))
        result = solve_exact(graph, time_limit_s, directed_times_s=directed)
        route = np.asarray(result.route, dtype=np.intp)
        weight = float(graph.weight[route[:-1], route[1:]].sum()) if len(route) > 1 else 0.0
        return weight, bool(result.optimal), problem.node_count, problem.edge_count

    # Directed: the undirected times are the faster direction's, lower bounds for the pruning.
    directed = solve(np.minimum(there, back), (there + problem.duration_s, back + problem.duration_s))
    return directed, solve(np.maximum(there, back), None)


def mission_row(
    seed: int,
    summary: dict[str, Any],
    optimum: Optimum,
    conservative: Optimum = (0.0, False, 0, 0),
) -> dict[str, Any]:
    """One line of ``runs.csv`` from a mission's summary and its two offline optima."""
    weight, proved, nodes, edges = optimum
    obtained = float(summary.get("weight", 0.0))
    calls = summary.get("planner_calls", [])
    route_calls = [c for c in calls if c["service"] == "route_planner"]
    path_calls = [c for c in calls if c["service"] == "path_planner"]
    flown = summary.get("edges", [])
    routes = [r for r in summary.get("routes", []) if r.get("reason") != "home"]
    route_cpu, path_cpu = float(summary.get("route_cpu_s", 0.0)), float(summary.get("path_cpu_s", 0.0))
    return {
        "seed": seed,
        "waypoints": nodes,
        "edges": edges,
        "tasks_available": summary.get("tasks_available", ""),
        "success": bool(summary.get("success")),
        "outcome": summary.get("outcome", "error"),
        "weight": round(float(summary.get("weight", 0.0)), 4),
        "tasks_done": int(summary.get("tasks_done", 0)),
        "optimum_weight": round(weight, 4),
        "optimum_proved": proved,
        "weight_share": round(obtained / weight, 4) if weight > 0 else "",
        "conservative_weight": round(conservative[0], 4),
        "conservative_proved": conservative[1],
        "conservative_share": round(obtained / conservative[0], 4) if conservative[0] > 0 else "",
        "route_cost_s": round(statistics.mean(r["expected_s"] for r in routes), 2) if routes else "",
        "path_cost": round(statistics.mean(e["path_cost"] for e in flown), 2) if flown else "",
        "route_violation_s": round(sum(r.get("violation_s", 0.0) for r in routes), 4),
        "path_violation": round(sum(e.get("path_violation", 0.0) for e in flown), 6),
        "unsafe_paths": sum(not e.get("path_safe", True) for e in flown),
        "edges_over_limits": sum(bool(e.get("path_broken")) for e in flown),
        "route_cpu_s": round(route_cpu, 4),
        "path_cpu_s": round(path_cpu, 4),
        "planner_cpu_s": round(route_cpu + path_cpu, 4),
        "route_calls": len(route_calls),
        "path_calls": len(path_calls),
        "reroutes": int(summary.get("reroutes", 0)),
        "route_time_s": round(float(summary.get("end_time_s", 0.0)), 2),
        "remaining_s": round(float(summary.get("remaining_s", 0.0)), 2),
        "collisions": int(summary.get("outcome") in ("land", "obstacle")),
        "mission_wall_s": round(float(summary.get("wall_s", 0.0)), 3),
    }


def edge_rows(seed: int, summary: dict[str, Any]) -> list[dict[str, Any]]:
    out = []
    for i, e in enumerate(summary.get("edges", [])):
        row = {k: e.get(k, "") for k in EDGE_COLUMNS if k not in ("seed", "index", "limits_broken")}
        broken = ";".join(f"{k}={v:.3g}" for k, v in sorted(e.get("path_broken", {}).items()))
        out.append({"seed": seed, "index": i, **row, "limits_broken": broken})
    return out


def done_seeds(path: Path) -> set[int]:
    """Seeds already in ``runs.csv`` (a study resumes after them)."""
    if not path.is_file():
        return set()
    with path.open(newline="") as f:
        return {int(row["seed"]) for row in csv.DictReader(f) if row.get("seed", "").isdigit()}


class _Appender:
    """Appends rows to a CSV file (header once), one thread at a time, flushed per mission."""

    def __init__(self, path: Path, columns: tuple[str, ...]) -> None:
        self.path, self.columns, self.lock = path, columns, threading.Lock()

    def add(self, rows: list[dict[str, Any]]) -> None:
        with self.lock:
            new = not self.path.is_file() or self.path.stat().st_size == 0
            with self.path.open("a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=self.columns)
                if new:
                    writer.writeheader()
                writer.writerows(rows)


def run_study(
    runs: int,
    seed: int,
    jobs: int,
    out: Path,
    scenario_file: Path | None = None,
    on_mission: Callable[[dict[str, Any]], None] = lambda row: None,
    commands: dict[str, list[str]] | None = None,
    stop: threading.Event | None = None,
) -> list[dict[str, Any]]:
    """Fly the study (module docstring); returns every row of ``runs.csv`` (old and new).

    ``stop`` set: each job ends after the mission it flies (a resumed study flies the rest)."""
    base = load_scenario(scenario_file)  # bad input stops here
    out.mkdir(parents=True, exist_ok=True)
    runs_csv, edges_csv = out / "runs.csv", out / "edges.csv"
    skip = done_seeds(runs_csv)
    todo = [s for s in range(seed, seed + runs) if s not in skip]
    appender, edges_appender = _Appender(runs_csv, RUN_COLUMNS), _Appender(edges_csv, EDGE_COLUMNS)
    queue = list(todo)
    queue_lock = threading.Lock()

    def worker(_: int) -> None:
        endpoint = free_endpoint()
        logs = out / "logs" / endpoint.rsplit(":", 1)[-1]
        supervisor = Supervisor(endpoint, log_dir=logs, commands=commands or {})
        supervisor.start()
        try:
            supervisor.wait_ready()
            while stop is None or not stop.is_set():
                with queue_lock:
                    if not queue:
                        return
                    mission_seed = queue.pop(0)
                summary = run_mission(
                    scenario_file,
                    mission_seed,
                    out / "missions" / f"seed-{mission_seed}",
                    endpoint,
                    show_progress=False,
                    figure=False,
                )
                optimum, conservative = offline_optima(replace(base, seed=mission_seed))
                summary["tasks_available"] = base.tasks.count
                row = mission_row(mission_seed, summary, optimum, conservative)
                appender.add([row])
                edges_appender.add(edge_rows(mission_seed, summary))
                on_mission(row)
        finally:
            supervisor.stop()

    if todo:
        workers = max(1, min(jobs, len(todo)))
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(worker, range(workers)))
    rows = read_rows(runs_csv)
    wanted = set(range(seed, seed + runs))
    return [r for r in rows if int(r["seed"]) in wanted]


def read_rows(path: Path) -> list[dict[str, Any]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))
