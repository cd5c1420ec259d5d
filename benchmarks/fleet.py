"""Fleet benchmark: team DE against proven team optima (the team orienteering problem).

    .venv/bin/python benchmarks/fleet.py [--problems 30] [--vehicles 2 3 4] [--time-limit 120]
    .venv/bin/python benchmarks/fleet.py --missions 1 2 4 8 [--bus] [--scenario F] [--budget-s S]

Problems: the paper's world (section 5: the real map, waypoints U(30, 50), 15 tasks) from the
default scenario with seeds 2000, 2001, ...; per problem and fleet size K, K vehicles with their
own start and goal (random waypoint pairs, drawn from the seed, whose quickest way takes at most
half the budget) and each half the paper's budget (3600 s): every vehicle has a region to work
and the fleet cannot take every task. Each edge's weight counts once across the fleet, each task
is done by one vehicle at most (services/route_planner/team.py).

The exact team planner (services/route_planner/team_exact.py, HiGHS, started from DE's team) gives
the optimum; problems it does not prove within ``--time-limit`` are counted and left out of the
ratios. CPU seconds are DE's process time on one core.

``--missions``: the wall time of one whole fleet mission with each fleet size, and what it did
(on time, tasks, tasks twice, separation, holds), on ``scenarios/fleet.toml`` by default: in this
process (a thread per vehicle, one coordinator, the planners' handlers shared:
``fly_fleet_in_process``; ``--no-deconflict`` without the holds), or with ``--bus`` through the
services (``run --vehicles N``: a vehicle process per vehicle, the fleet service, one world and
one of each planner shared by the fleet).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from auv_mission.common.route_problem import FleetVehicle, RouteProblem
from auv_mission.common.scenario import GraphConfig, RoutePlannerConfig, Scenario
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.inprocess import fly_fleet_in_process
from auv_mission.run import run_mission
from auv_mission.services.route_planner.routes import RouteGraph
from auv_mission.services.route_planner.team import TeamDE, TeamGraph
from auv_mission.services.route_planner.team_exact import solve_team_exact
from auv_mission.services.world.model import build_world
from auv_mission.supervisor import free_endpoint

BUDGET_SHARE = 0.5
"""Each vehicle's budget as a share of the paper's 7200 s."""


def team_problem(seed: int, vehicles: int) -> RouteProblem:
    """The paper's problem of ``seed`` with ``vehicles`` vehicles (module docstring)."""
    scenario = replace(Scenario(seed=seed), graph=replace(GraphConfig(), waypoints=(30, 50)))
    problem = build_world(scenario).route_problem()
    rng = np.random.default_rng([seed, vehicles])
    budget = BUDGET_SHARE * problem.time_budget_s
    fleet: list[FleetVehicle] = []
    while len(fleet) < vehicles:
        start, goal = (int(x) for x in rng.choice(problem.node_count, 2, replace=False))
        graph = RouteGraph.from_problem(replace(problem, start=start, goal=goal))
        if graph.to_goal_s[start] <= 0.5 * budget:
            fleet.append(FleetVehicle(f"auv{len(fleet) + 1}", start, goal, budget))
    return replace(problem, vehicles=tuple(fleet))


def run(count: int, sizes: list[int], limit_s: float) -> None:
    print(f"team DE against the exact team optimum, {count} problems per fleet size, limit {limit_s:.0f} s")
    print("| vehicles | proved | median | p10 | worst | DE CPU median | DE CPU max | exact wall median |")
    print("|---|---|---|---|---|---|---|---|")
    everything: list[float] = []
    for k in sizes:
        ratios, cpus, walls, proved = [], [], [], 0
        for seed in tqdm(range(2000, 2000 + count), desc=f"{k} vehicles", leave=False):
            team = TeamGraph.from_problem(team_problem(seed, k))
            started = time.process_time()
            de = TeamDE(team, RoutePlannerConfig(), np.random.default_rng(seed)).solve()
            cpus.append(time.process_time() - started)
            started = time.perf_counter()
            exact = solve_team_exact(team, limit_s, start=de.routes)
            walls.append(time.perf_counter() - started)
            if not exact.optimal:
                continue
            proved += 1
            best, found = team.value(exact.routes)[0], team.value(de.routes)[0]
            ratios.append(found / best if best > 0 else 1.0)
        everything += ratios
        r = np.array(ratios) if ratios else np.array([np.nan])
        print(
            f"| {k} | {proved}/{count} | {np.median(r):.4f} | {np.percentile(r, 10):.4f} | {r.min():.4f} "
            f"| {np.median(cpus):.2f} s | {max(cpus):.2f} s | {np.median(walls):.1f} s |"
        )
    if everything:
        a = np.array(everything)
        print(f"all: {len(a)} proved, median {np.median(a):.4f}, worst {a.min():.4f}")


def cpu_only(count: int, sizes: list[int]) -> None:
    """Team DE alone on the same problems (its CPU on a quiet machine, without the exact runs)."""
    print("| vehicles | DE CPU median | p90 | max |")
    print("|---|---|---|---|")
    for k in sizes:
        cpus = []
        for seed in range(2000, 2000 + count):
            team = TeamGraph.from_problem(team_problem(seed, k))
            started = time.process_time()
            TeamDE(team, RoutePlannerConfig(), np.random.default_rng(seed)).solve()
            cpus.append(time.process_time() - started)
        print(f"| {k} | {np.median(cpus):.2f} s | {np.percentile(cpus, 90):.2f} s | {max(cpus):.2f} s |")


def missions(
    sizes: list[int],
    scenario_path: Path,
    budget_s: float | None,
    deconflict: bool,
    seed: int | None,
    bus: bool,
) -> None:
    base = load_scenario(scenario_path, seed)
    if budget_s is not None:
        base = replace(base, mission=replace(base.mission, time_budget_s=budget_s))
    how = "deconflicted" if deconflict else "not deconflicted"
    where = "through the bus (run --vehicles N)" if bus else "in process"
    budget = f"{base.mission.time_budget_s:.0f} s"
    print(f"one fleet mission {where}, {scenario_path.name}, seed {base.seed}, {budget}, {how}")
    print(
        "| vehicles | wall s | success | tasks | weight | tasks twice | separation losses | least m "
        "| holds | held s | unresolved |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for k in sizes:
        started = time.perf_counter()
        if bus:
            with tempfile.TemporaryDirectory() as tmp:
                out = run_mission(
                    scenario_path,
                    seed,
                    Path(tmp),
                    free_endpoint(),
                    show_progress=False,
                    figure=False,
                    vehicles=k,
                )
        else:
            fleet = replace(base.fleet, count=k, deconflict=deconflict)
            out = fly_fleet_in_process(replace(base, fleet=fleet))
        wall = time.perf_counter() - started
        if "fleet" not in out:  # one vehicle through the bus: the mission's own summary
            out |= {
                "fleet": [{"success": out["success"]}],
                "tasks_twice": [],
                "separation": {"min_m": None, "losses": 0},
                "holds": {"count": 0, "total_s": 0.0, "unresolved": 0},
            }
        least = out["separation"]["min_m"]
        holds = out["holds"]
        print(
            f"| {k} | {wall:.1f} | {sum(r['success'] for r in out['fleet'])}/{k} | {out['tasks_done']} "
            f"| {out['weight']:.2f} | {len(out['tasks_twice'])} | {out['separation']['losses']} "
            f"| {'-' if least is None else f'{least:.0f}'} | {holds['count']} | {holds['total_s']:.0f} "
            f"| {holds['unresolved']} |",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--problems", type=int, default=30)
    parser.add_argument("--vehicles", type=int, nargs="+", default=[2, 3, 4])
    parser.add_argument("--time-limit", type=float, default=120.0)
    parser.add_argument("--missions", type=int, nargs="+", help="fleet sizes: one mission each (no DE table)")
    parser.add_argument(
        "--scenario", type=Path, default=Path(__file__).parents[1] / "scenarios" / "fleet.toml"
    )
    parser.add_argument("--budget-s", type=float, help="--missions: the budget (default the scenario's)")
    parser.add_argument("--cpu-only", action="store_true", help="team DE's CPU alone (no exact planner)")
    parser.add_argument("--no-deconflict", action="store_true", help="--missions without holds at waypoints")
    parser.add_argument("--seed", type=int, help="--missions: the scenario's seed (default its own)")
    parser.add_argument("--bus", action="store_true", help="--missions through the bus: run --vehicles N")
    args = parser.parse_args()
    if args.cpu_only:
        cpu_only(args.problems, args.vehicles)
    elif args.missions:
        if args.bus and (args.budget_s is not None or args.no_deconflict):
            parser.error("--bus flies the scenario file as it is: no --budget-s or --no-deconflict")
        missions(args.missions, args.scenario, args.budget_s, not args.no_deconflict, args.seed, args.bus)
    else:
        run(args.problems, args.vehicles, args.time_limit)


if __name__ == "__main__":
    main()
