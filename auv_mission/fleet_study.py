"""``auv-mission montecarlo --vehicles N``: the section 5 protocol flown by a fleet (issue 15).

Each mission is the scenario with seed ``S + i`` flown by ``N`` vehicles from its start to its
goal, through the services: ``J`` jobs side by side, each with a supervisor of its own (router,
the four services, the fleet service and one vehicle process per vehicle), each mission by
:func:`auv_mission.run.run_mission` (recorded to ``DIR/missions/seed-N/mission.mcap``). For each
mission the study also solves the *team offline optimum*: the exact team planner (HiGHS MILP,
:mod:`auv_mission.services.route_planner.team_exact`) on the same graph with perfect knowledge
of the current, every vehicle with the whole budget (no reserve), each edge at the slower of its
two straight legs through the true current, started from team DE's team; within its time limit
it may not prove the optimum, and then its bound says how far the best it found may be from it.

Rows go to ``DIR/runs.csv`` as each mission ends (a study resumes after the seeds there); at the
end ``DIR/report.md`` (:func:`fleet_report`).
"""

from __future__ import annotations

import statistics
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from auv_mission.common.bus import SERVICES
from auv_mission.common.fleet import with_count
from auv_mission.common.route_problem import FleetVehicle
from auv_mission.common.scenario import Scenario
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.montecarlo import Appender, done_seeds, read_rows
from auv_mission.run import run_mission
from auv_mission.supervisor import Supervisor, free_endpoint

COLUMNS = (
    "seed",
    "vehicles",
    "success",
    "on_time",
    "lost",
    "tasks_available",
    "tasks_done",
    "tasks_twice",
    "weight",
    "optimum_weight",
    "optimum_proved",
    "optimum_bound",
    "weight_share",
    "bound_share",
    "separation_losses",
    "separation_min_m",
    "holds",
    "held_s",
    "unresolved",
    "remaining_min_s",
    "mission_wall_s",
)
OPTIMUM_TIME_LIMIT_S = 30.0


def team_optimum(scenario: Scenario, time_limit_s: float = OPTIMUM_TIME_LIMIT_S) -> tuple[float, bool, float]:
    """The team offline optimum (module docstring): ``(weight, proved, bound)``."""
    from auv_mission.common.expected_times import straight_leg_times_s
    from auv_mission.common.fleet import fleet_vehicles
    from auv_mission.services.route_planner.planner import plan_route
    from auv_mission.services.route_planner.team import TeamGraph
    from auv_mission.services.route_planner.team_exact import solve_team_exact
    from auv_mission.services.world.model import build_world

    world = build_world(scenario)
    problem = world.route_problem()
    there, back = straight_leg_times_s(problem, world.currents)
    budget = scenario.mission.time_budget_s
    fleet = tuple(FleetVehicle(v.name, v.start, v.goal, budget) for v in fleet_vehicles(scenario, problem))
    team_problem = replace(problem, travel_s=np.maximum(there, back), vehicles=fleet)
    rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, 16]))
    start = plan_route(team_problem, "de", rng, scenario.route_planner)
    team = TeamGraph.from_problem(team_problem)
    routes = [r.nodes for r in start.routes] if start.feasible and start.routes else None
    result = solve_team_exact(team, time_limit_s, start=routes)
    weight = team.value(result.routes)[0] if result.routes else 0.0
    return float(weight), result.optimal, float(result.bound)


def fleet_row(
    seed: int, summary: dict[str, Any], optimum: tuple[float, bool, float], tasks: int
) -> dict[str, Any]:
    """One line of ``runs.csv`` from a fleet mission's summary and its team optimum."""
    best, proved, bound = optimum
    rows = summary.get("fleet", [])
    weight = float(summary.get("weight") or 0.0)
    holds = summary.get("holds", {})
    least = summary.get("separation", {}).get("min_m")
    left = [r["remaining_s"] for r in rows if r.get("remaining_s") is not None]
    walls = [v.get("wall_s", 0.0) for v in summary.get("vehicles", {}).values()]
    return {
        "seed": seed,
        "vehicles": len(rows),
        "success": bool(summary.get("success")),
        "on_time": sum(bool(r.get("success")) for r in rows),
        "lost": len(summary.get("lost", [])),
        "tasks_available": tasks,
        "tasks_done": int(summary.get("tasks_done", 0)),
        "tasks_twice": len(summary.get("tasks_twice", [])),
        "weight": round(weight, 4),
        "optimum_weight": round(best, 4),
        "optimum_proved": proved,
        "optimum_bound": round(bound, 4) if np.isfinite(bound) else "",
        "weight_share": round(weight / best, 4) if best > 0 else "",
        "bound_share": round(weight / bound, 4) if np.isfinite(bound) and bound > 0 else "",
        "separation_losses": int(summary.get("separation", {}).get("losses", 0)),
        "separation_min_m": round(float(least), 2) if least is not None else "",
        "holds": int(holds.get("count", 0)),
        "held_s": round(float(holds.get("total_s", 0.0)), 1),
        "unresolved": int(holds.get("unresolved", 0)),
        "remaining_min_s": round(min(left), 1) if left else "",
        "mission_wall_s": round(max(walls), 2) if walls else "",
    }


def run_fleet_study(
    runs: int,
    seed: int,
    jobs: int,
    out: Path,
    vehicles: int,
    scenario_file: Path | None = None,
    on_mission: Callable[[dict[str, Any]], None] = lambda row: None,
    stop: threading.Event | None = None,
) -> list[dict[str, Any]]:
    """Fly the study (module docstring); returns every row of ``runs.csv`` for its seeds."""
    base = with_count(load_scenario(scenario_file), vehicles)  # bad input stops here
    names = tuple(base.fleet.names())
    out.mkdir(parents=True, exist_ok=True)
    runs_csv = out / "runs.csv"
    todo = [s for s in range(seed, seed + runs) if s not in done_seeds(runs_csv)]
    lock = threading.Lock()
    appender = Appender(runs_csv, COLUMNS)

    def worker(_: int) -> None:
        where = free_endpoint()
        supervisor = Supervisor(
            where,
            services=(*SERVICES, "fleet"),
            vehicles=names,
            log_dir=out / "logs" / where.rsplit(":", 1)[-1],
            kind="montecarlo",  # its state file: each run_mission knows a supervisor serves there
        )
        supervisor.start()
        try:
            supervisor.wait_ready()
            while stop is None or not stop.is_set():
                with lock:
                    if not todo:
                        return
                    mission_seed = todo.pop(0)
                summary = run_mission(
                    scenario_file,
                    mission_seed,
                    out / "missions" / f"seed-{mission_seed}",
                    where,
                    show_progress=False,
                    figure=False,
                    vehicles=vehicles,
                )
                optimum = team_optimum(replace(base, seed=mission_seed))
                row = fleet_row(mission_seed, summary, optimum, base.tasks.count)
                appender.add([row])
                on_mission(row)
        finally:
            supervisor.stop()

    if todo:
        workers = max(1, min(jobs, len(todo)))
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(worker, range(workers)))
    rows = read_rows(runs_csv)
    wanted = set(range(seed, seed + runs))
    return sorted((r for r in rows if int(r["seed"]) in wanted), key=lambda r: int(r["seed"]))


def _floats(rows: list[dict[str, Any]], column: str) -> list[float]:
    return [float(r[column]) for r in rows if r.get(column) not in ("", None)]


def _yes(value: Any) -> bool:
    return str(value) == "True"


def fleet_report(rows: list[dict[str, Any]], out: Path, command: str, wall_s: float | None) -> Path:
    """``DIR/report.md``: on time, tasks done twice, separation, weight against the team offline
    optimum, holds and wall time over the study's missions."""
    n = len(rows)
    vehicles = int(rows[0]["vehicles"]) if rows else 0
    proved = [r for r in rows if _yes(r["optimum_proved"])]
    shares = _floats(proved, "weight_share")
    bound_shares = _floats(rows, "bound_share")
    losses = _floats(rows, "separation_losses")
    least = _floats(rows, "separation_min_m")

    def stat(values: list[float], digits: int = 3) -> str:
        if not values:
            return "-"
        return f"median {statistics.median(values):.{digits}f}, min {min(values):.{digits}f}"

    on_time = f"{sum(int(r['on_time']) for r in rows)} of {sum(int(r['vehicles']) for r in rows)}"
    lost_in = sum(1 for x in losses if x > 0)
    held = f"{stat(_floats(rows, 'holds'), 1)}; held {stat(_floats(rows, 'held_s'), 0)} s"
    lines = [
        f"# A fleet of {vehicles}: {n} missions",
        "",
        f"`{command}`" + (f" ({wall_s:.0f} s of wall time)" if wall_s else ""),
        "",
        "| measure | value |",
        "| --- | --- |",
        f"| missions with every vehicle on time | {sum(_yes(r['success']) for r in rows)} of {n} |",
        f"| vehicles on time | {on_time} |",
        f"| vehicles lost | {sum(int(r['lost']) for r in rows)} |",
        f"| tasks done twice | {sum(int(r['tasks_twice']) for r in rows)} |",
        f"| separation losses (state samples) | {sum(losses):.0f}, in {lost_in} missions |",
        f"| least separation | {min(least):.1f} m |" if least else "| least separation | - |",
        f"| tasks done per mission | {stat(_floats(rows, 'tasks_done'), 1)} |",
        f"| weight / team optimum (the {len(proved)} proved) | {stat(shares)} |",
        f"| weight / best team found (all) | {stat(_floats(rows, 'weight_share'))} |",
        f"| weight / team bound (all) | {stat(bound_shares)} |",
        f"| holds per mission | {held} |",
        f"| cycles of waits broken | {sum(int(r['unresolved']) for r in rows)} |",
        f"| least time left of a vehicle | {stat(_floats(rows, 'remaining_min_s'), 0)} s |",
        f"| mission wall time | {stat(_floats(rows, 'mission_wall_s'), 1)} s |",
        "",
        "Every row: `runs.csv`. Weight is the fleet's (each edge once, a task edge only if its task",
        "was done); the team optimum gives every vehicle the whole budget, no reserve, and each edge",
        "its slower straight leg through the true current.",
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
