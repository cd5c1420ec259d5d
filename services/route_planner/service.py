"""The route planner on the bus: ``auv/*/route_planner/plan``, stateless.

A ``route.request`` carries the route problem of docs/contracts.md, and optionally the planner
(``"de"`` or ``"exact"``), a seed, a ``[route_planner]`` config table and the exact planner's time
limit; the ``route.reply`` carries the route (the output of ``auv-mission route --json``, plus the
planner and its message) and the expected time of each of its edges. A bad field is an error
reply naming it under ``body.``.
"""

from __future__ import annotations

import threading

import numpy as np

from auv_mission.common.bus import QUERIES, Bus, BusOptions, Handlers
from auv_mission.common.messages import Message
from auv_mission.common.route_problem import route_problem_from_dict
from auv_mission.common.scenario import RoutePlannerConfig, scenario_from_dict
from auv_mission.common.validation import InputError, check_number, seed_of, within
from auv_mission.services.route_planner.planner import PLANNERS, plan_route

SERVICE = "route_planner"


class RoutePlannerService:
    """The route planner's handlers (no state: any instance answers any vehicle)."""

    def plan(self, request: Message, key_expr: str) -> Message:
        """route.request -> route.reply."""
        body = request.body
        problem = within("body.problem", "", route_problem_from_dict, body["problem"])
        config: RoutePlannerConfig = within(
            "body.config",
            "route_planner.",
            lambda c: scenario_from_dict({"route_planner": c}).route_planner,
            body.get("config") or {},
        )
        planner = body.get("planner") or "de"
        if planner not in PLANNERS:
            raise InputError("body.planner", planner, f"must be one of {', '.join(PLANNERS)}")
        seed = seed_of(body)
        limit = body.get("time_limit_s")
        limit_s = 60.0 if limit is None else check_number("body.time_limit_s", limit, gt=0.0)
        result = plan_route(problem, planner, np.random.default_rng(seed), config, time_limit_s=limit_s)
        return request.reply(
            "route.reply",
            {
                **result.to_dict(),
                "planner": result.planner,
                "message": result.message,
                "edge_times_s": [float(t) for t in result.edge_times_s],
            },
        )


def handlers(service: RoutePlannerService | None = None) -> Handlers:
    """Each topic's handler and the request types it accepts (from :data:`auv_mission.common.bus.QUERIES`)."""
    s = service if service is not None else RoutePlannerService()
    return {"plan": (s.plan, (QUERIES[(SERVICE, "plan")][0],))}


def main(options: BusOptions, stop: threading.Event) -> int:
    """The service's life (docs/architecture.md): declare ``auv/*/route_planner/plan`` and announce,
    serve until ``stop``, then undeclare, drain and close."""
    with Bus(options) as bus, bus.declared(SERVICE, handlers(RoutePlannerService())):
        stop.wait()
    return 0
