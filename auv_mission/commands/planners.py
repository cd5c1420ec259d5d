"""``auv-mission route`` and ``path``: one route or path problem solved in this process."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from auv_mission.commands.options import read_json
from auv_mission.common.validation import InputError, check_number

PLANNER_NAMES = ("de", "exact")


def register(commands: Any) -> None:
    """Add ``route`` and ``path`` to the top-level ``commands``."""
    route = commands.add_parser("route", help="solve one route problem (docs/contracts.md) in-process")
    route.add_argument("problem", type=Path, metavar="PROBLEM.json", help="the route problem")
    route.add_argument("--planner", choices=PLANNER_NAMES, default="de", help="de (default) or exact")
    route.add_argument("--seed", type=int, help="seed of the DE planner (default 0)")
    route.add_argument("--scenario", type=Path, help="take the planner parameters from this scenario")
    route.add_argument("--time-limit", type=float, default=60.0, help="exact planner: seconds (default 60)")
    route.add_argument("--json", action="store_true", help="print one JSON document")
    route.set_defaults(func=cmd_route)

    path = commands.add_parser("path", help="solve one path problem (docs/contracts.md) in-process")
    path.add_argument("problem", type=Path, metavar="PROBLEM.json", help="the path problem")
    path.add_argument(
        "--planner", choices=("firefly", "grid"), default="firefly", help="firefly (default) or grid"
    )
    path.add_argument("--seed", type=int, help="seed of the planner (default 0)")
    path.add_argument("--scenario", type=Path, help="take the planner parameters from this scenario")
    path.add_argument("--json", action="store_true", help="print one JSON document")
    path.set_defaults(func=cmd_path)


def cmd_route(args: argparse.Namespace) -> int:
    from auv_mission.common.route_problem import route_problem_from_dict
    from auv_mission.common.scenario_reader import load_scenario
    from auv_mission.services.route_planner.planner import plan_route

    problem = route_problem_from_dict(read_json(args.problem, "PROBLEM.json"))
    if args.seed is not None and args.seed < 0:
        raise InputError("--seed", args.seed, "must be >= 0")
    check_number("--time-limit", args.time_limit, gt=0.0)
    config = load_scenario(args.scenario).route_planner
    rng = np.random.default_rng(args.seed if args.seed is not None else 0)
    result = plan_route(problem, args.planner, rng, config, time_limit_s=args.time_limit)
    if args.json:
        print(json.dumps(result.to_dict()))
        return 0
    if not result.feasible:
        print(f"no feasible route ({result.message}); cpu {result.cpu_s:.3f} s")
        return 0
    print(f"route    {' '.join(map(str, result.nodes))}")
    plain = len(result.nodes) - 1 - result.tasks
    left = problem.time_budget_s - result.time_s
    print(f"weight   {result.weight:.3f} from {result.tasks} tasks and {plain} plain edges")
    print(f"time     {result.time_s:.1f} s of {problem.time_budget_s:g} s ({left:.1f} s left)")
    proof = "proved optimal" if result.optimal else result.message
    print(f"planner  {result.planner}: {proof}; cpu {result.cpu_s:.3f} s")
    return 0


def cmd_path(args: argparse.Namespace) -> int:
    from auv_mission.common.path_problem import path_problem_from_dict
    from auv_mission.common.scenario_reader import load_scenario
    from auv_mission.services.path_planner.planner import plan_path

    problem = path_problem_from_dict(read_json(args.problem, "PROBLEM.json"))
    if args.seed is not None and args.seed < 0:
        raise InputError("--seed", args.seed, "must be >= 0")
    config = load_scenario(args.scenario).path_planner
    rng = np.random.default_rng(args.seed if args.seed is not None else 0)
    result = plan_path(problem, rng, config, planner=args.planner)
    if args.json:
        print(json.dumps(result.to_dict()))
        return 0
    size = f"{len(result.points)} samples, {result.length_m:.1f} m"
    print(f"path     {size}, {result.time_s:.1f} s through the current")
    verdict = "safe and within limits" if result.violation == 0.0 else result.reason
    print(f"safety   {'safe' if result.safe else 'NOT SAFE'}; violation {result.violation:.4g} ({verdict})")
    print(f"planner  {result.planner}; cpu {result.cpu_s:.3f} s")
    return 0
