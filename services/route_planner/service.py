"""The route planner on the bus: ``auv/*/route_planner/plan``, stateless.

A ``route.request`` carries the route problem of CONTRACTS.md, and optionally the planner
(``"de"`` or ``"exact"``), a seed, a ``[route_planner]`` config table and the exact planner's time
limit; the ``route.reply`` carries the route (CONTRACTS.md output plus the planner's message) and
the expected time of each of its edges. A bad field is an error reply naming it under ``body.``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from common.bus import QUERIES, Bus, key
from common.messages import Message
from common.route_problem import route_problem_from_dict
from common.scenario import RoutePlannerConfig, scenario_from_dict
from common.validation import InputError, check_number
from services.route_planner.planner import PLANNERS, plan_route

SERVICE = "route_planner"

Handler = Callable[[Message, str], Message]


class RoutePlannerService:
    """The route planner's handlers (no state: any instance answers any vehicle)."""

    def plan(self, request: Message, key_expr: str) -> Message:
        """route.request -> route.reply."""
        body = request.body
        problem = _within("body.problem", "", route_problem_from_dict, body["problem"])
        config: RoutePlannerConfig = _within(
            "body.config",
            "route_planner.",
            lambda c: scenario_from_dict({"route_planner": c}).route_planner,
            body.get("config") or {},
        )
        planner = body.get("planner") or "de"
        if planner not in PLANNERS:
            raise InputError("body.planner", planner, f"must be one of {', '.join(PLANNERS)}")
        seed = body.get("seed")
        seed = 0 if seed is None else seed
        if seed < 0:
            raise InputError("body.seed", seed, "must be >= 0")
        limit = body.get("time_limit_s")
        limit_s = 60.0 if limit is None else check_number("body.time_limit_s", limit, gt=0.0)
        result = plan_route(problem, planner, np.random.default_rng(seed), config, time_limit_s=limit_s)
        return request.reply(
            "route.reply",
            {
                "result": {**result.to_dict(), "message": result.message},
                "edge_times_s": [float(t) for t in result.edge_times_s],
            },
        )


def _within(prefix: str, strip: str, read: Callable[[Any], Any], data: object) -> Any:
    """``read(data)``, with the field of an :class:`InputError` named from the message's root."""
    try:
        return read(data)
    except InputError as exc:
        inner = "" if strip and exc.field == strip.rstrip(".") else exc.field.removeprefix(strip)
        name = prefix if inner in ("", "<root>") else f"{prefix}.{inner}"
        raise InputError(name, exc.value, exc.expected) from exc


def handlers(service: RoutePlannerService | None = None) -> dict[str, tuple[Handler, tuple[str, ...]]]:
    """Each topic's handler and the request types it accepts (from :data:`common.bus.QUERIES`)."""
    s = service if service is not None else RoutePlannerService()
    return {"plan": (s.plan, (QUERIES[(SERVICE, "plan")][0],))}


def run(bus: Bus, stop: threading.Event) -> None:
    """Serve ``auv/*/route_planner/plan``, announce the service, block until ``stop`` is set."""
    for topic, (handler, expect) in handlers().items():
        bus.serve(key("*", SERVICE, topic), handler, expect)
    bus.announce(SERVICE)
    stop.wait()
