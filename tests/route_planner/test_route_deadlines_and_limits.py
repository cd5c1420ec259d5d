"""Bounded work (issue 14): the route planners answer by their deadline, and an oversized request
is refused before any work, naming the field (in-process, no Zenoh).

No check here depends on the machine's speed: the deadlines' clock (:func:`deadlines.now_s`) is a
fake one on which the deadline passes at a set reading (:class:`CheckClock`), so "DE stops at its
deadline" is decided by the checks DE makes, and a refusal is "the planner was never called".
How long a refusal takes is a figure of ``benchmarks/refusals.py``.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from conftest import random_problem
from support import DEADLINE_S, CheckClock, on_clock

from auv_mission.common import deadlines
from auv_mission.common.bus import Bus
from auv_mission.common.messages import Message, decode, encode
from auv_mission.common.route_problem import MAX_DE_KEYS, MAX_EDGES, MAX_NODES
from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.fuzz import payloads
from auv_mission.services.route_planner import de, service
from auv_mission.services.route_planner import planner as route_planner
from auv_mission.services.route_planner.de import STOPPED
from auv_mission.services.route_planner.planner import DeadlineError, plan_route
from auv_mission.services.route_planner.service import handlers

BUS = Bus(session=object())  # answer() needs no session: nothing is opened
KEY = "auv/auv1/route_planner/plan"
BIG = random_problem(5, nodes=300, extra_edges=900, tasks=60)  # DE needs 54 generations, > 10


@dataclass
class Work:
    """DE's units of work (a generation, a local search, a kick), each noted with whether the
    deadline had passed on the clock when it began."""

    clock: CheckClock
    after_deadline: list[bool] = field(default_factory=list)

    def spy(self, function: Any) -> Any:
        def noted(*args: Any, **kwargs: Any) -> Any:
            self.after_deadline.append(self.clock.passed)
            return function(*args, **kwargs)

        return noted


def watch_work(monkeypatch: pytest.MonkeyPatch, clock: CheckClock) -> Work:
    """Note each of DE's generations, local searches and kicks (:class:`Work`)."""
    work = Work(clock)
    monkeypatch.setattr(de.DifferentialEvolution, "step", work.spy(de.DifferentialEvolution.step))
    monkeypatch.setattr(de, "improve", work.spy(de.improve))
    monkeypatch.setattr(de, "kick", work.spy(de.kick))
    return work


def ask(body: dict[str, Any], deadline_s: float | None = None) -> Message:
    """The reply to one ``route.request``, as it would travel, answered with ``deadline_s``."""
    handler, expect = handlers()["plan"]
    with deadlines.answering(deadline_s):
        return decode(encode(BUS.answer(encode(Message("route.request", body)), handler, expect, KEY)))


def planner_calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The planners the service calls from now on (each call noted, then made)."""
    calls: list[str] = []

    def noted(problem: Any, planner: str = "de", *args: Any, **kwargs: Any) -> Any:
        calls.append(planner)
        return plan_route(problem, planner, *args, **kwargs)

    monkeypatch.setattr(service, "plan_route", noted)
    return calls


def test_a_close_deadline_gives_de_s_best_route_so_far(monkeypatch: pytest.MonkeyPatch) -> None:
    passes_at = 10
    work = watch_work(monkeypatch, on_clock(monkeypatch, passes_at))
    result = plan_route(BIG, "de", np.random.default_rng(0), deadline_s=DEADLINE_S)
    assert result.message == STOPPED
    assert result.generations < passes_at  # at most one per check before the deadline
    assert result.generations < RoutePlannerConfig().generations
    assert work.after_deadline  # DE worked before the deadline ...
    assert not any(work.after_deadline)  # ... and began nothing after it
    assert result.feasible  # a simple start-goal path within the budget (checked by route_result)


def test_the_service_passes_the_deadline_and_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = on_clock(monkeypatch, passes_at=10)
    work = watch_work(monkeypatch, clock)
    reply = ask({"problem": BIG.to_dict()}, DEADLINE_S)
    assert reply.type == "route.reply"
    assert reply.body["message"] == STOPPED
    assert clock.passed
    assert work.after_deadline
    assert not any(work.after_deadline)  # it answered as soon as the deadline passed


def test_without_a_deadline_the_route_is_unchanged(monkeypatch: pytest.MonkeyPatch) -> None:
    on_clock(monkeypatch, passes_at=None)  # a deadline that never comes
    problem = random_problem(3, nodes=20, extra_edges=30, tasks=6)
    plain = plan_route(problem, "de", np.random.default_rng(1))
    far = plan_route(problem, "de", np.random.default_rng(1), deadline_s=DEADLINE_S)
    assert plain.nodes == far.nodes
    assert plain.generations == far.generations
    assert plain.message == far.message != STOPPED


def test_the_exact_planner_s_time_limit_is_capped_by_the_deadline(monkeypatch: pytest.MonkeyPatch) -> None:
    on_clock(monkeypatch, passes_at=None)  # 0.5 s left on the clock, all along
    limits_s: list[float] = []
    solve_exact = route_planner.solve_exact

    def noted(graph: Any, time_limit_s: float = 60.0, **kwargs: Any) -> Any:
        limits_s.append(time_limit_s)
        return solve_exact(graph, time_limit_s, **kwargs)

    monkeypatch.setattr(route_planner, "solve_exact", noted)
    try:
        result = plan_route(BIG, "exact", time_limit_s=60.0, deadline_s=0.5)
        assert result.optimal or STOPPED in result.message
        outcome = result.message
    except DeadlineError as exc:  # no route by then: the service makes it an error reply
        outcome = str(exc)
    capped = outcome.endswith(f"({STOPPED}: time limit capped to 0.50 s)")
    assert capped or "the deadline passed before the exact planner found a route" in outcome
    assert limits_s == [0.5]  # the time left, not the 60 s asked for


def test_a_passed_deadline_is_an_error_reply() -> None:
    with pytest.raises(DeadlineError):
        plan_route(BIG, "de", deadline_s=time.monotonic() - 1.0)
    problem = random_problem(3).to_dict()
    reply = ask({"problem": problem}, time.monotonic() - 1.0)
    assert reply.type == "error"
    assert reply.body["field"] == "timeout_s"
    assert "deadline passed" in reply.body["error"]


def _oversized(key: str) -> dict[str, Any]:
    problem = random_problem(3).to_dict()
    if key == "nodes":
        problem["nodes"] = [[float(i), 0.0, 0.0] for i in range(MAX_NODES + 1)]
    elif key == "edges":
        problem["edges"] = [{"u": 0, "v": 1, "task": None}] * (MAX_EDGES + 1)
    elif key == "excluded_edges":
        problem["excluded_edges"] = [[0, 1]] * (MAX_EDGES + 1)
    return problem


@pytest.mark.parametrize("key", ["nodes", "edges", "excluded_edges"])
def test_oversized_problems_are_refused_at_once_naming_the_field(
    key: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    planned = planner_calls(monkeypatch)
    reply = ask({"problem": _oversized(key)})
    assert reply.type == "error"
    assert reply.body["field"] == f"body.problem.{key}"
    assert "at most" in reply.body["error"]
    assert planned == []  # refused on reading the request, before any planning


def test_a_population_too_big_for_the_graph_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    planned = planner_calls(monkeypatch)
    population = MAX_DE_KEYS // BIG.node_count + 1
    reply = ask({"problem": BIG.to_dict(), "config": {"population": population}})
    assert reply.type == "error"
    assert reply.body["field"] == "body.config.population"
    assert planned == []
    small = {"population": 4, "generations": 1}
    assert ask({"problem": BIG.to_dict(), "config": small}).type == "route.reply"
    assert planned == ["de"]  # (the spy sees the planner when it is called)


class PlannerReachedError(Exception):
    """Raised where the planner would start: the payload got past every check of the request."""


def test_a_fuzzed_payload_is_refused_naming_the_field_before_any_planning(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The payloads of tests/system/test_fuzz.py, in-process, with a planner that raises
    :class:`PlannerReachedError`: each payload that does not reach it is refused, an error naming
    the field, so no refusal costs any planning. (That the service answers the others, planning
    them: tests/system/test_fuzz.py; how long each refusal takes: ``benchmarks/fuzz.py``.)"""

    def planner(*args: Any, **kwargs: Any) -> Any:
        raise PlannerReachedError

    monkeypatch.setattr(service, "plan_route", planner)
    handler, expect = handlers()["plan"]
    refused = 0
    for payload in payloads("route_planner", "plan", 1000, zlib.crc32(b"route_planner/plan")):
        reply = decode(encode(BUS.answer(payload, handler, expect, KEY)))
        reached = reply.type == "error" and PlannerReachedError.__name__ in reply.body["error"]
        if not reached:
            assert reply.type == "error", reply
            assert reply.body["field"] is not None, reply.body
            refused += 1
    assert refused >= 500
