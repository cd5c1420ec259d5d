"""Bounded work (issue 14): the route planners answer by their deadline, and an oversized request
is refused at once, naming the field (in-process, no Zenoh)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest
from conftest import random_problem

from auv_mission.common import deadlines
from auv_mission.common.bus import Bus
from auv_mission.common.messages import Message, decode, encode
from auv_mission.common.route_problem import MAX_DE_KEYS, MAX_EDGES, MAX_NODES
from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.services.route_planner.de import STOPPED
from auv_mission.services.route_planner.planner import DeadlineError, plan_route
from auv_mission.services.route_planner.service import handlers

BUS = Bus(session=object())  # answer() needs no session: nothing is opened
KEY = "auv/auv1/route_planner/plan"
BIG = random_problem(5, nodes=300, extra_edges=900, tasks=60)


def ask(body: dict[str, Any], deadline_s: float | None = None) -> tuple[Message, float]:
    """The reply to one ``route.request`` answered with ``deadline_s``, and the seconds it took."""
    handler, expect = handlers()["plan"]
    raw = encode(Message("route.request", body))
    started = time.perf_counter()
    with deadlines.answering(deadline_s):
        reply = BUS.answer(raw, handler, expect, KEY)
    return decode(encode(reply)), time.perf_counter() - started


def test_a_close_deadline_gives_de_s_best_route_so_far() -> None:
    started = time.monotonic()
    result = plan_route(BIG, "de", np.random.default_rng(0), deadline_s=started + 0.05)
    assert time.monotonic() - started < 1.5
    assert result.message == STOPPED
    assert result.generations < RoutePlannerConfig().generations
    assert result.feasible  # a simple start-goal path within the budget (checked by route_result)


def test_the_service_passes_the_deadline_and_says_so() -> None:
    reply, took = ask({"problem": BIG.to_dict()}, time.monotonic() + 0.2)
    assert reply.type == "route.reply"
    assert reply.body["message"] == STOPPED
    assert took < 1.5


def test_without_a_deadline_the_route_is_unchanged() -> None:
    problem = random_problem(3, nodes=20, extra_edges=30, tasks=6)
    plain = plan_route(problem, "de", np.random.default_rng(1))
    far = plan_route(problem, "de", np.random.default_rng(1), deadline_s=time.monotonic() + 3600.0)
    assert plain.nodes == far.nodes
    assert plain.generations == far.generations
    assert plain.message == far.message != STOPPED


def test_the_exact_planner_s_time_limit_is_capped_by_the_deadline() -> None:
    started = time.monotonic()
    try:
        result = plan_route(BIG, "exact", time_limit_s=60.0, deadline_s=started + 0.5)
    except DeadlineError:
        pass  # no route by then: the service makes it an error reply
    else:
        assert result.optimal or STOPPED in result.message
    assert time.monotonic() - started < 5.0


def test_a_passed_deadline_is_an_error_reply() -> None:
    with pytest.raises(DeadlineError):
        plan_route(BIG, "de", deadline_s=time.monotonic() - 1.0)
    problem = random_problem(3).to_dict()
    reply, _ = ask({"problem": problem}, time.monotonic() - 1.0)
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
def test_oversized_problems_are_refused_at_once_naming_the_field(key: str) -> None:
    reply, took = ask({"problem": _oversized(key)})
    assert reply.type == "error"
    assert reply.body["field"] == f"body.problem.{key}"
    assert "at most" in reply.body["error"]
    assert took < 1.0


def test_a_population_too_big_for_the_graph_is_refused() -> None:
    population = MAX_DE_KEYS // BIG.node_count + 1
    reply, took = ask({"problem": BIG.to_dict(), "config": {"population": population}})
    assert reply.type == "error"
    assert reply.body["field"] == "body.config.population"
    assert took < 1.0
