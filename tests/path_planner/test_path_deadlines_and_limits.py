"""Bounded work (issue 14): the path planner answers by its deadline, and an oversized request is
refused at once, naming the field, with little memory (in-process, no Zenoh)."""

from __future__ import annotations

import copy
import time
import tracemalloc
from typing import Any

import numpy as np
import pytest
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


def ask(body: dict[str, Any], deadline_s: float | None = None) -> Message:
    """The reply to one ``path.request``, as it would travel, answered with ``deadline_s``."""
    handler, expect = handlers()["plan"]
    with deadlines.answering(deadline_s):
        return decode(encode(BUS.answer(encode(Message("path.request", body)), handler, expect, KEY)))


def refused(body: dict[str, Any]) -> tuple[Message, float, int]:
    """The reply to the (already encoded) request, the seconds the service took to make it (the
    payload's decoding included) and the peak of traced memory (bytes) while it made it again."""
    handler, expect = handlers()["plan"]
    raw = encode(Message("path.request", body))
    started = time.perf_counter()
    reply = BUS.answer(raw, handler, expect, KEY)
    took = time.perf_counter() - started
    tracemalloc.start()
    try:
        BUS.answer(raw, handler, expect, KEY)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return decode(encode(reply)), took, peak


def test_the_200_km_box_is_refused_at_once_with_little_memory() -> None:
    reply, took, peak = refused({"problem": HUGE, "config": {"population": 20, "iterations": 10}})
    assert reply.type == "error"
    assert reply.body["field"] == "body.problem.bounds"
    assert "8000 x 8000" in reply.body["error"]
    assert str(MAX_BOX_CELLS) in reply.body["error"]
    assert took < 1.0
    assert peak < 20 * 2**20
    # ...and the service goes on serving.
    assert ask({"problem": BASE, "config": {"population": 20, "iterations": 5}}).type == "path.reply"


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
def test_too_many_items_are_refused_naming_the_field(key: str, count: int, field: str) -> None:
    reply, took, _ = refused({"problem": _many(key, count)})
    assert reply.type == "error"
    assert reply.body["field"] == field
    assert "at most" in reply.body["error"]
    assert took < 1.0


def test_the_limits_are_inclusive() -> None:
    path_problem_from_dict(_many("obstacles", MAX_OBSTACLES))  # no error
    path_problem_from_dict(_many("vortices", MAX_VORTICES))


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"alternatives": MAX_ALTERNATIVES + 1}, "body.alternatives"),
        ({"config": {"population": MAX_FIREFLIES + 1}}, "body.config.population"),
        ({"config": {"polish_population": MAX_FIREFLIES + 1}}, "body.config.polish_population"),
    ],
)
def test_oversized_asks_are_refused_naming_the_field(body: dict[str, Any], field: str) -> None:
    reply, took, _ = refused({"problem": BASE, **body})
    assert reply.type == "error"
    assert reply.body["field"] == field
    assert took < 1.0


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
def test_a_close_deadline_gives_a_valid_path_quickly_and_says_so(planner_config: dict[str, Any]) -> None:
    problem = path_problem_from_dict(BASE)
    config = PathPlannerConfig(**planner_config)
    started = time.monotonic()
    result = plan_path(problem, np.random.default_rng(0), config, deadline_s=started + 0.05)
    assert time.monotonic() - started < 1.0
    assert STOPPED in result.reason
    assert np.allclose(result.points[0], problem.start_m)
    assert np.allclose(result.points[-1], problem.goal_m)
    steps = np.linalg.norm(np.diff(result.points, axis=0), axis=1)
    assert steps.max() <= 10.0 + 1e-6


def test_the_service_passes_the_deadline_and_says_so() -> None:
    reply = ask({"problem": BASE}, time.monotonic() + 0.2)
    assert reply.type == "path.reply"
    assert STOPPED in reply.body["reason"]


def test_without_a_deadline_the_result_is_unchanged() -> None:
    problem = path_problem_from_dict(BASE)
    config = PathPlannerConfig(population=20, iterations=10, polish_swarm_iterations=10)
    plain = plan_path(problem, np.random.default_rng(3), config)
    far = plan_path(problem, np.random.default_rng(3), config, deadline_s=time.monotonic() + 3600.0)
    assert np.array_equal(plain.points, far.points)
    assert plain.reason == far.reason
    assert STOPPED not in plain.reason
    assert all(np.array_equal(a, b) for a, b in zip(plain.alternatives, far.alternatives, strict=True))


def test_a_passed_deadline_is_an_error_reply() -> None:
    with pytest.raises(DeadlineError):
        plan_path(path_problem_from_dict(BASE), deadline_s=time.monotonic() - 1.0)
    reply = ask({"problem": BASE, "planner": "grid"}, time.monotonic() + 1e-4)
    assert reply.type == "error"
    assert reply.body["field"] == "timeout_s"
    assert "deadline passed" in reply.body["error"]
