"""Bounded work (issue 14): the path planner answers by its deadline, and an oversized request is
refused before any work, naming the field, with little memory (in-process, no Zenoh).

No check here depends on the machine's speed: the deadlines' clock (:func:`deadlines.now_s`) is a
fake one on which the deadline passes at a set reading (:class:`CheckClock`), so "the planner
stops at its deadline" is decided by the checks it makes, and a refusal is "the planner was never
called". How long a refusal takes is a figure of ``benchmarks/refusals.py``.
"""

from __future__ import annotations

import copy
import time
import tracemalloc
import zlib
from typing import Any

import numpy as np
import pytest
from support import DEADLINE_S, on_clock
from test_path_service import BASE as OPEN_WATER
from test_path_service import BUS, KEY

from auv_mission.common import deadlines
from auv_mission.common.messages import Message, decode, encode
from auv_mission.common.path_problem import (
    MAX_ALTERNATIVES,
    MAX_BOX_CELLS,
    MAX_FIREFLIES,
    MAX_LAND_VERTICES,
    MAX_MAP_CELLS,
    MAX_OBSTACLES,
    MAX_VORTICES,
    path_problem_from_dict,
)
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.fuzz import payloads
from auv_mission.services.path_planner import service
from auv_mission.services.path_planner.grid import MAX_GRID_CELLS, grid_cell_m
from auv_mission.services.path_planner.planner import STOPPED, DeadlineError, plan_path
from auv_mission.services.path_planner.service import handlers

BASE: dict[str, Any] = {  # the service tests' open-water problem with a vortex
    **OPEN_WATER,
    "currents": {"lamb_vortices": [{"center": [1500.0, 1800.0], "radius_m": 500.0, "strength": 1500.0}]},
}
HUGE: dict[str, Any] = {  # the case: 200 km x 200 km at the default 25 m cells
    **BASE,
    "goal": [190_000.0, 190_000.0, 20.0],
    "bounds": {"x_m": [0.0, 200_000.0], "y_m": [0.0, 200_000.0], "z_m": [0.0, 100.0]},
}


def planner_calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The planners the service calls from now on (each call noted, then made)."""
    calls: list[str] = []

    def noted(problem: Any, rng: Any = None, config: Any = None, *args: Any) -> Any:
        calls.append(args[1] if len(args) > 1 else "firefly")
        return plan_path(problem, rng, config, *args)

    monkeypatch.setattr(service, "plan_path", noted)
    return calls


def cut_short(reason: str) -> list[str]:
    """The stages a result's ``reason`` says the deadline cut short ("stopped at the deadline
    (swarm, polish cut short)": swarm, polish)."""
    assert STOPPED in reason, reason
    stages = reason.split(f"{STOPPED} (", 1)[1].removesuffix(" cut short)")
    return stages.split(", ")


def ask(body: dict[str, Any], deadline_s: float | None = None) -> Message:
    """The reply to one ``path.request``, as it would travel, answered with ``deadline_s``."""
    handler, expect = handlers()["plan"]
    with deadlines.answering(deadline_s):
        return decode(encode(BUS.answer(encode(Message("path.request", body)), handler, expect, KEY)))


def refused(body: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> tuple[Message, list[str], int]:
    """The reply to the (already encoded) request, the planners the service called to make it
    (none: refused before any work) and the peak of traced memory (bytes) while it made it again
    (the payload's decoding included)."""
    handler, expect = handlers()["plan"]
    raw = encode(Message("path.request", body))
    planned = planner_calls(monkeypatch)
    reply = BUS.answer(raw, handler, expect, KEY)
    tracemalloc.start()
    try:
        BUS.answer(raw, handler, expect, KEY)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return decode(encode(reply)), planned, peak


def test_the_200_km_box_is_refused_at_once_with_little_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    body = {"problem": HUGE, "config": {"population": 20, "iterations": 10}}
    reply, planned, peak = refused(body, monkeypatch)
    assert reply.type == "error"
    assert reply.body["field"] == "body.problem.bounds"
    assert "8000 x 8000" in reply.body["error"]
    assert str(MAX_BOX_CELLS) in reply.body["error"]
    assert planned == []  # refused on reading the request, before any planning
    assert peak < 20 * 2**20
    # ...and the service goes on serving.
    assert ask({"problem": BASE, "config": {"population": 20, "iterations": 5}}).type == "path.reply"
    assert planned == ["firefly"]  # (the spy sees the planner when it is called)


def _many(key: str, count: int) -> dict[str, Any]:
    problem = copy.deepcopy(BASE)
    if key == "obstacles":
        problem["obstacles"] = [{"center": [1000.0 + i, 2500.0, 15.0], "radius_m": 5.0} for i in range(count)]
    elif key == "vortices":
        vortex = {"center": [1500.0, 1800.0], "radius_m": 500.0, "strength": 1.0}
        problem["currents"] = {"lamb_vortices": [vortex] * count}
    elif key == "land":
        problem["land"] = [[[3400.0, 0.0], [3500.0, 0.0], *([[3500.0, 100.0]] * (count - 2))]]
    elif key == "map":
        problem["map"] = {
            "origin_m": [0.0, 0.0],
            "cell_m": 1.0,
            "blocked": [[0] * 2000] * (count // 2000 + 1),
        }
    return problem


@pytest.mark.parametrize(
    ("key", "count", "field"),
    [
        ("obstacles", MAX_OBSTACLES + 1, "body.problem.obstacles"),
        ("vortices", MAX_VORTICES + 1, "body.problem.currents.lamb_vortices"),
        ("land", MAX_LAND_VERTICES + 1, "body.problem.land"),
        ("map", MAX_MAP_CELLS + 1, "body.problem.map.blocked"),
    ],
)
def test_too_many_items_are_refused_naming_the_field(
    key: str, count: int, field: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    reply, planned, _ = refused({"problem": _many(key, count)}, monkeypatch)
    assert reply.type == "error"
    assert reply.body["field"] == field
    assert "at most" in reply.body["error"]
    assert planned == []


def test_the_limits_are_inclusive() -> None:
    path_problem_from_dict(_many("obstacles", MAX_OBSTACLES))  # no error
    path_problem_from_dict(_many("vortices", MAX_VORTICES))


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"alternatives": MAX_ALTERNATIVES + 1}, "body.alternatives"),
        ({"config": {"population": MAX_FIREFLIES + 1}}, "body.config.population"),
        ({"config": {"polish_population": MAX_FIREFLIES + 1}}, "body.config.polish_population"),
        # Found by the fuzzing: internal errors in the planner, now refused as they are read.
        (
            {"problem": {**BASE, "bounds": {**BASE["bounds"], "z_m": [0.0, 2.0**63]}}},
            "body.problem.bounds.z_m",
        ),
        (
            {"problem": {**BASE, "bounds": {**BASE["bounds"], "z_m": [-1e300, 100.0]}}},
            "body.problem.bounds.z_m",
        ),
        ({"problem": {**BASE, "speed_mps": 1e300}}, "body.problem.speed_mps"),
    ],
)
def test_oversized_asks_are_refused_naming_the_field(
    body: dict[str, Any], field: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    reply, planned, _ = refused({"problem": BASE, **body}, monkeypatch)
    assert reply.type == "error"
    assert reply.body["field"] == field
    assert "at most" in reply.body["error"]
    assert planned == []


def test_a_wide_box_at_a_coarse_land_cell_gets_a_coarser_planner_grid() -> None:
    bounds = {"x_m": [0.0, 100_000.0], "y_m": [0.0, 100_000.0], "z_m": [0.0, 100.0]}
    problem = path_problem_from_dict(
        {**HUGE, "bounds": bounds, "goal": [90_000.0, 90_000.0, 0.0], "cell_m": 500.0}
    )
    cell = grid_cell_m(problem, 25.0)
    assert cell > 25.0
    assert (100_000.0 // cell) ** 2 <= MAX_GRID_CELLS
    small = path_problem_from_dict(BASE)
    assert grid_cell_m(small, 25.0) == 25.0  # a box within the limit keeps its cell


@pytest.mark.parametrize("planner_config", [{}, {"batch_polish": "numpy"}, {"batch_polish": "off"}])
def test_a_close_deadline_gives_a_valid_path_quickly_and_says_so(
    planner_config: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The deadline passes at the first check after the start: every stage of the search is cut
    short (none goes on past it), and the path is still a valid one."""
    problem = path_problem_from_dict(BASE)
    config = PathPlannerConfig(**planner_config)
    clock = on_clock(monkeypatch, passes_at=2)
    result = plan_path(problem, np.random.default_rng(0), config, deadline_s=DEADLINE_S)
    assert clock.passed
    assert STOPPED in result.reason
    assert {"grid seed", "swarm", "polish"} <= set(cut_short(result.reason))
    assert np.allclose(result.points[0], problem.start_m)
    assert np.allclose(result.points[-1], problem.goal_m)
    steps = np.linalg.norm(np.diff(result.points, axis=0), axis=1)
    assert steps.max() <= 10.0 + 1e-6


def test_the_service_passes_the_deadline_and_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = on_clock(monkeypatch, passes_at=10)
    reply = ask({"problem": BASE}, DEADLINE_S)
    assert reply.type == "path.reply"
    assert STOPPED in reply.body["reason"]
    assert clock.passed


def test_without_a_deadline_the_result_is_unchanged(monkeypatch: pytest.MonkeyPatch) -> None:
    on_clock(monkeypatch, passes_at=None)  # a deadline that never comes
    problem = path_problem_from_dict(BASE)
    config = PathPlannerConfig(population=20, iterations=10, polish_swarm_iterations=10)
    plain = plan_path(problem, np.random.default_rng(3), config)
    far = plan_path(problem, np.random.default_rng(3), config, deadline_s=DEADLINE_S)
    assert np.array_equal(plain.points, far.points)
    assert plain.reason == far.reason
    assert STOPPED not in plain.reason
    assert all(np.array_equal(a, b) for a, b in zip(plain.alternatives, far.alternatives, strict=True))


def test_a_passed_deadline_is_an_error_reply(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(DeadlineError):
        plan_path(path_problem_from_dict(BASE), deadline_s=time.monotonic() - 1.0)
    on_clock(monkeypatch, passes_at=2)  # the grid planner starts, and its grid is not done by then
    reply = ask({"problem": BASE, "planner": "grid"}, DEADLINE_S)
    assert reply.type == "error"
    assert reply.body["field"] == "timeout_s"
    assert "deadline passed" in reply.body["error"]
    assert "grid was built" in reply.body["error"]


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

    monkeypatch.setattr(service, "plan_path", planner)
    handler, expect = handlers()["plan"]
    refused = 0
    for payload in payloads("path_planner", "plan", 1000, zlib.crc32(b"path_planner/plan")):
        reply = decode(encode(BUS.answer(payload, handler, expect, KEY)))
        reached = reply.type == "error" and PlannerReachedError.__name__ in reply.body["error"]
        if not reached:
            assert reply.type == "error", reply
            assert reply.body["field"] is not None, reply.body
            refused += 1
    assert refused >= 500
