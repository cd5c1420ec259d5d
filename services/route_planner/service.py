"""The route planner on the bus: ``auv/*/route_planner/plan``, stateless.

A ``route.request`` carries the route problem of docs/contracts.md, and optionally the planner
(``"de"`` or ``"exact"``), a seed, a ``[route_planner]`` config table and the exact planner's time
limit; the ``route.reply`` carries the route (the output of ``auv-mission route --json``, plus the
planner and its message) and the expected time of each of its edges. A bad field is an error
reply naming it under ``body.``.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np

from auv_mission.common import deadlines
from auv_mission.common.bus import QUERIES, Bus, BusOptions, Handlers
from auv_mission.common.declared import read
from auv_mission.common.messages import Message, RouteReply, RouteRequest, VehicleRouteBody
from auv_mission.common.route_problem import MAX_DE_KEYS, route_problem_from_dict
from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.common.validation import InputError, within
from auv_mission.services.route_planner.planner import plan_route

SERVICE = "route_planner"
DEFAULT_TIME_LIMIT_S = 60.0
"""The exact planner's time limit when a request names none."""


class RoutePlannerService:
    """The route planner's handlers (no state: any instance answers any vehicle)."""

    def plan(self, request: Message, key_expr: str) -> Message:
        """route.request -> route.reply."""
        body = request.of(RouteRequest)
        problem = within("body.problem", "", route_problem_from_dict, body.problem)
        config = within("body.config", "", lambda c: read(RoutePlannerConfig, c), body.config or {})
        vehicles = max(len(problem.vehicles), 1)
        if config.population * problem.node_count * vehicles > MAX_DE_KEYS:
            raise InputError(
                "body.config.population",
                config.population,
                f"times the problem's {problem.node_count} nodes and {vehicles} vehicles"
                f" is over {MAX_DE_KEYS} keys",
            )
        if problem.team and config.objective != "weight":
            raise InputError(
                "body.config.objective", config.objective, "a team problem is solved for 'weight' only"
            )
        limit_s = DEFAULT_TIME_LIMIT_S if body.time_limit_s is None else body.time_limit_s
        rng = np.random.default_rng(body.seed or 0)
        try:
            result = plan_route(
                problem,
                body.planner or "de",
                rng,
                config,
                time_limit_s=limit_s,
                deadline_s=deadlines.current(),
            )
        except deadlines.DeadlineError as exc:
            left = deadlines.remaining_s()
            raise InputError("timeout_s", None if left is None else round(left, 3), str(exc)) from exc
        return request.answer(
            RouteReply(
                nodes=[int(n) for n in result.nodes],
                weight=result.weight,
                time_s=result.time_s,
                tasks=result.tasks,
                feasible=result.feasible,
                optimal=result.optimal,
                cpu_s=result.cpu_s,
                planner=result.planner,
                message=result.message,
                edge_times_s=[float(t) for t in result.edge_times_s],
                routes=[VehicleRouteBody(**r.to_dict()) for r in result.routes],
            )
        )


def handlers(service: RoutePlannerService | None = None) -> Handlers:
    """Each topic's handler and the request types it accepts (from :data:`auv_mission.common.bus.QUERIES`)."""
    s = service if service is not None else RoutePlannerService()
    return {"plan": (s.plan, (QUERIES[(SERVICE, "plan")][0],))}


def main(options: BusOptions, stop: threading.Event) -> int:
    """The service's life (docs/architecture.md): declare ``auv/*/route_planner/plan`` and announce,
    serve until ``stop``, then undeclare, drain and close."""
    defaults = {"defaults": dataclasses.asdict(RoutePlannerConfig())}  # what its status shows
    with Bus(options) as bus, bus.declared(SERVICE, handlers(RoutePlannerService()), config=defaults):
        stop.wait()
    return 0
