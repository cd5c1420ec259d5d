"""Refusals benchmark: how long the planner services take to refuse an oversized request.

    .venv/bin/python benchmarks/refusals.py [--repeats R]

Bounded work (issue 14, docs/contracts.md "Size limits"): a request over a limit is refused on
reading it, naming the field, before any planning. The tests check that it is refused and that the
planner is never called (tests/route_planner/test_route_deadlines_and_limits.py,
tests/path_planner/test_path_deadlines_and_limits.py); this prints how long each refusal takes
in-process (the payload's decoding included, no Zenoh): the best and the median of ``--repeats``,
against the goal of well under a second (the issue's 1 s).
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections.abc import Callable
from typing import Any

from auv_mission.common.bus import Bus, Handlers
from auv_mission.common.messages import Message, encode
from auv_mission.common.path_problem import (
    MAX_ALTERNATIVES,
    MAX_FIREFLIES,
    MAX_LAND_VERTICES,
    MAX_MAP_CELLS,
    MAX_OBSTACLES,
    MAX_VORTICES,
)
from auv_mission.common.route_problem import MAX_DE_KEYS, MAX_EDGES, MAX_NODES
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.services.path_planner import service as path_service
from auv_mission.services.route_planner import service as route_service
from auv_mission.services.world.model import build_world

BUS = Bus(session=object())  # answer() needs no session: nothing is opened
PATH: dict[str, Any] = {  # open water with a vortex (the tests' problem)
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
    "currents": {"lamb_vortices": [{"center": [1500.0, 1800.0], "radius_m": 500.0, "strength": 1500.0}]},
}


def path_requests() -> dict[str, dict[str, Any]]:
    """Each oversized ``path.request`` body, by the field it breaks."""
    many: dict[str, dict[str, Any]] = {}
    huge = {"x_m": [0.0, 200_000.0], "y_m": [0.0, 200_000.0], "z_m": [0.0, 100.0]}
    many["body.problem.bounds"] = {"problem": {**PATH, "goal": [190_000.0, 190_000.0, 20.0], "bounds": huge}}
    obstacles = [{"center": [1000.0 + i, 2500.0, 15.0], "radius_m": 5.0} for i in range(MAX_OBSTACLES + 1)]
    many["body.problem.obstacles"] = {"problem": {**PATH, "obstacles": obstacles}}
    vortex = {"center": [1500.0, 1800.0], "radius_m": 500.0, "strength": 1.0}
    many["body.problem.currents.lamb_vortices"] = {
        "problem": {**PATH, "currents": {"lamb_vortices": [vortex] * (MAX_VORTICES + 1)}}
    }
    land = [[[3400.0, 0.0], [3500.0, 0.0], *([[3500.0, 100.0]] * (MAX_LAND_VERTICES - 1))]]
    many["body.problem.land"] = {"problem": {**PATH, "land": land}}
    rows = MAX_MAP_CELLS // 2000 + 1
    raster = {"origin_m": [0.0, 0.0], "cell_m": 1.0, "blocked": [[0] * 2000] * rows}
    many["body.problem.map.blocked"] = {"problem": {**PATH, "map": raster}}
    many["body.alternatives"] = {"problem": PATH, "alternatives": MAX_ALTERNATIVES + 1}
    many["body.config.population"] = {"problem": PATH, "config": {"population": MAX_FIREFLIES + 1}}
    return many


def route_requests() -> dict[str, dict[str, Any]]:
    """Each oversized ``route.request`` body (the small scenario's problem, grown), by field."""
    problem = build_world(load_scenario("scenarios/small.toml")).route_problem().to_dict()
    many: dict[str, dict[str, Any]] = {}
    for name, value in (
        ("nodes", [[float(i), 0.0, 0.0] for i in range(MAX_NODES + 1)]),
        ("edges", [{"u": 0, "v": 1, "task": None}] * (MAX_EDGES + 1)),
        ("excluded_edges", [[0, 1]] * (MAX_EDGES + 1)),
    ):
        grown = copy.deepcopy(problem)
        grown[name] = value
        many[f"body.problem.{name}"] = {"problem": grown}
    population = MAX_DE_KEYS // len(problem["nodes"]) + 1
    many["body.config.population"] = {"problem": problem, "config": {"population": population}}
    return many


def timed(
    handlers: Handlers, request_type: str, body: dict[str, Any], repeats: int
) -> tuple[str, list[float]]:
    """The field the reply names and each repeat's seconds to make it (decoding included)."""
    handler, expect = handlers["plan"]
    raw = encode(Message(request_type, body))
    took: list[float] = []
    field = ""
    for _ in range(repeats):
        started = time.perf_counter()
        reply = BUS.answer(raw, handler, expect, "auv/bench/plan")
        took.append(time.perf_counter() - started)
        field = str(reply.body.get("field")) if reply.type == "error" else f"(answered: {reply.type})"
    return field, took


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    row = "{:<12} {:<38} {:>10} {:>10}"
    print(row.format("service", "refused field", "best s", "median s"))
    cases: list[tuple[str, Callable[[], Handlers], str, dict[str, dict[str, Any]]]] = [
        ("path", path_service.handlers, "path.request", path_requests()),
        ("route", route_service.handlers, "route.request", route_requests()),
    ]
    for name, handlers, request_type, requests in cases:
        for wanted, body in requests.items():
            field, took = timed(handlers(), request_type, body, args.repeats)
            shown = field if field == wanted else f"{field} (expected {wanted})"
            print(row.format(name, shown, f"{min(took):.3f}", f"{statistics.median(took):.3f}"))


if __name__ == "__main__":
    main()
