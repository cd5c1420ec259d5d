"""The mission without the bus: the same :class:`services.vehicle.mission.Mission`, with the world
and the planners called in this process. For tests, benchmarks (the reference the bus is measured
against) and studies that need no recording.
"""

from __future__ import annotations

import zlib
from concurrent.futures import Future
from typing import Any

import numpy as np

from common.path_problem import path_problem_from_dict
from common.route_problem import route_problem_from_dict
from common.scenario import Scenario, scenario_from_dict
from services.path_planner.planner import plan_path
from services.route_planner.planner import plan_route
from services.vehicle.flight import Terrain
from services.vehicle.mission import Mission, MissionSetup
from services.world.model import World, build_world
from services.world.obstacles import sonar_contacts


def _done(value: dict[str, Any]) -> Future[dict[str, Any]]:
    future: Future[dict[str, Any]] = Future()
    future.set_result(value)
    return future


class InProcessPlanners:
    """:class:`services.vehicle.mission.Planners` calling the pure planners and the world directly.

    The replies are the bodies the services send (``route.reply``, ``path.reply``,
    ``sonar.contacts``); the sonar draws from the same per-ping streams as the world service.
    """

    def __init__(self, world: World) -> None:
        self.world = world

    def route(self, request: dict[str, Any], time_s: float) -> Future[dict[str, Any]]:
        problem = route_problem_from_dict(request["problem"])
        config = scenario_from_dict({"route_planner": request.get("config") or {}}).route_planner
        rng = np.random.default_rng(request.get("seed") or 0)
        result = plan_route(problem, request.get("planner") or "de", rng, config)
        return _done(
            {"result": {**result.to_dict(), "message": result.message}, "edge_times_s": result.edge_times_s}
        )

    def path(self, request: dict[str, Any], time_s: float) -> Future[dict[str, Any]]:
        problem = path_problem_from_dict(request["problem"])
        config = scenario_from_dict({"path_planner": request.get("config") or {}}).path_planner
        rng = np.random.default_rng(request.get("seed") or 0)
        r = plan_path(problem, rng, config, alternatives=2, planner=request.get("planner") or "firefly")
        return _done(
            {
                "points": r.points,
                "time_s": r.time_s,
                "length_m": r.length_m,
                "violation": r.violation,
                "violations": r.violations,
                "safe": r.safe,
                "cpu_s": r.cpu_s,
                "reason": r.reason,
                "alternatives": r.alternatives,
            }
        )

    def sonar(self, position_m: list[float], time_s: float) -> dict[str, Any]:
        s = self.world.scenario
        seed = np.random.SeedSequence(s.seed, spawn_key=(zlib.crc32(b"sonar"), round(time_s * 1000)))
        c = sonar_contacts(
            self.world.obstacles, np.asarray(position_m), time_s, s.sonar, np.random.default_rng(seed)
        )
        return {"ids": c.ids, "centers_m": c.centers_m, "radii_m": c.radii_m}


def setup_of(world: World) -> MissionSetup:
    """What the vehicle service asks the world for, taken from ``world`` directly."""
    terrain = Terrain(
        world.currents,
        world.seamap.navigable,
        world.seamap.cell_m,
        world.obstacles.centers_m,
        world.obstacles.radii_m,
        world.obstacles.appear_time_s,
    )
    return MissionSetup(
        scenario=world.scenario,
        problem=world.route_problem(),
        land=[ring for level, ring in world.coastline.to_local(world.frame) if level == 1],
        size_m=(world.frame.width_m, world.frame.height_m),
        currents_known=world.currents_known.to_dict(),
        terrain=terrain,
        navigable=world.seamap.navigable,
        cell_m=world.seamap.cell_m,
    )


def fly_in_process(scenario: Scenario, emit: Any = None) -> dict[str, Any]:
    """One whole mission in this process; returns the summary (as the vehicle service's)."""
    world = build_world(scenario)
    mission = Mission(setup_of(world), InProcessPlanners(world))
    if emit is not None:
        mission.emit = emit
    return mission.run()
