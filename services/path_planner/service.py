"""The path planner on the bus: ``auv/*/path_planner/plan``, stateless.

A ``path.request`` carries the path problem of docs/contracts.md, and optionally the planner
(``"firefly"`` or ``"grid"``), a seed, a ``[path_planner]`` config table and how many next-best
alternatives to return (default 2); the ``path.reply`` carries the path sampled at most 10 m apart,
its time through the current, its violation terms and the alternatives. A bad field is an error
reply naming it under ``body.`` (a start on land: ``body.problem.start``).

Bounded work (docs/contracts.md, "Size limits"): a problem over the limits of
:mod:`auv_mission.common.path_problem`, more than :data:`~auv_mission.common.path_problem.MAX_ALTERNATIVES`
alternatives or a config of more than :data:`~auv_mission.common.path_problem.MAX_FIREFLIES`
fireflies is refused before any work. The planner answers by the query's deadline
(:mod:`auv_mission.common.deadlines`) with its best path so far (``reason`` says "stopped at the
deadline"), or, with no answer by then (the grid planner's grid not done), an error reply on
``timeout_s``.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np

from auv_mission.common import deadlines
from auv_mission.common.bus import QUERIES, Bus, BusOptions, Handlers
from auv_mission.common.declared import read
from auv_mission.common.messages import LimitBinding, Message, PathReply, PathRequest
from auv_mission.common.path_problem import MAX_ALTERNATIVES, MAX_FIREFLIES, path_problem_from_dict
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.common.validation import InputError, within
from auv_mission.services.path_planner.planner import DEFAULT_ALTERNATIVES, plan_path

SERVICE = "path_planner"


class PathPlannerService:
    """The path planner's handlers (no state: any instance answers any vehicle)."""

    def plan(self, request: Message, key_expr: str) -> Message:
        """path.request -> path.reply."""
        body = request.of(PathRequest)
        if body.alternatives is not None and body.alternatives > MAX_ALTERNATIVES:
            raise InputError(
                "body.alternatives", body.alternatives, f"at most {MAX_ALTERNATIVES} are allowed"
            )
        problem = within("body.problem", "", path_problem_from_dict, body.problem)
        config = within("body.config", "", lambda c: read(PathPlannerConfig, c), body.config or {})
        for name in ("population", "polish_population"):
            if getattr(config, name) > MAX_FIREFLIES:
                raise InputError(
                    f"body.config.{name}", getattr(config, name), f"at most {MAX_FIREFLIES} are allowed here"
                )
        alternatives = DEFAULT_ALTERNATIVES if body.alternatives is None else body.alternatives
        rng = np.random.default_rng(body.seed or 0)
        deadline = deadlines.current()
        try:
            result = plan_path(problem, rng, config, alternatives, body.planner or "firefly", deadline)
        except deadlines.DeadlineError as exc:
            left = deadlines.remaining_s()
            raise InputError("timeout_s", None if left is None else round(left, 3), str(exc)) from exc
        return request.answer(
            PathReply(
                points=np.asarray(result.points, dtype=np.float64),
                time_s=float(result.time_s),
                length_m=float(result.length_m),
                violation=float(result.violation),
                violations={name: float(v) for name, v in result.violations.items()},
                safe=bool(result.safe),
                feasible=bool(result.feasible),
                binding=[LimitBinding(**entry) for entry in result.binding],
                cpu_s=float(result.cpu_s),
                reason=result.reason,
                alternatives=[np.asarray(a, dtype=np.float64) for a in result.alternatives],
            )
        )


def handlers(service: PathPlannerService | None = None) -> Handlers:
    """Each topic's handler and the request types it accepts (from :data:`auv_mission.common.bus.QUERIES`)."""
    s = service if service is not None else PathPlannerService()
    return {"plan": (s.plan, (QUERIES[(SERVICE, "plan")][0],))}


def main(options: BusOptions, stop: threading.Event) -> int:
    """The service's life (docs/architecture.md): declare ``auv/*/path_planner/plan`` and announce,
    serve until ``stop``, then undeclare, drain and close."""
    defaults = {"defaults": dataclasses.asdict(PathPlannerConfig())}  # what its status shows
    with Bus(options) as bus, bus.declared(SERVICE, handlers(PathPlannerService()), config=defaults):
        stop.wait()
    return 0
