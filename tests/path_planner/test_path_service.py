"""The path planner service's handler, in-process (no Zenoh)."""

from __future__ import annotations

from typing import Any, get_args, get_type_hints

import msgpack
import numpy as np
import pytest

from auv_mission.common.bus import Bus
from auv_mission.common.messages import Message, PathRequest, decode, encode, unchecked
from auv_mission.common.path_problem import path_problem_from_dict
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.services.path_planner.planner import DEFAULT_ALTERNATIVES, MAX_SPACING_M, PLANNERS, plan_path
from auv_mission.services.path_planner.service import handlers

BUS = Bus(session=object())  # answer() needs no session: nothing is opened
KEY = "auv/auv1/path_planner/plan"
BASE: dict[str, Any] = {
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
    "obstacles": [{"center": [1700.0, 1600.0, 15.0], "radius_m": 300.0}],
}
FAST = {"population": 20, "iterations": 10}
LAND = [[[0.0, 0.0], [600.0, 0.0], [600.0, 600.0], [0.0, 600.0]]]


def ask(payload: bytes | Message) -> Message:
    """The reply to one request, as it would travel (encoded, then decoded)."""
    handler, expect = handlers()["plan"]
    raw = encode(payload) if isinstance(payload, Message) else payload
    return decode(encode(BUS.answer(raw, handler, expect, KEY)))


def unchecked_request(problem: dict[str, Any] = BASE, **body: Any) -> bytes:
    """A request as a faulty sender could send it: not checked against its type."""
    return unchecked("path.request", {"problem": problem, **body})


def request(problem: dict[str, Any] = BASE, **body: Any) -> Message:
    return Message("path.request", {"problem": problem, **body})


@pytest.mark.parametrize("planner", ["grid", "firefly"])
def test_a_path_from_start_to_goal(planner: str) -> None:
    sent = request(planner=planner, config=FAST, seed=2)
    reply = ask(sent)
    assert reply.type == "path.reply", reply.body
    assert reply.id == sent.id
    body = reply.body
    points = body["points"]
    assert points.dtype == np.float64
    assert points.ndim == 2
    assert points.shape[1] == 3
    np.testing.assert_allclose(points[0], BASE["start"])
    np.testing.assert_allclose(points[-1], BASE["goal"])
    assert np.linalg.norm(np.diff(points, axis=0), axis=1).max() <= MAX_SPACING_M + 1e-9
    assert body["time_s"] > 0.0
    assert body["length_m"] > 0.0
    assert body["violations"]
    assert all(isinstance(v, float) for v in body["violations"].values())
    assert isinstance(body["safe"], bool)
    assert isinstance(body["reason"], str)
    if planner == "grid":
        assert body["safe"], body["reason"]
        assert body["alternatives"] == []
    else:
        assert len(body["alternatives"]) == 2
        for alternative in body["alternatives"]:
            np.testing.assert_allclose(alternative[[0, -1]], [BASE["start"], BASE["goal"]])


def test_alternatives_and_seed() -> None:
    one = ask(request(config=FAST, seed=4, alternatives=1)).body
    assert len(one["alternatives"]) == 1
    np.testing.assert_array_equal(
        ask(request(config=FAST, seed=4, alternatives=1)).body["points"], one["points"]
    )


@pytest.mark.parametrize(
    ("payload", "field"),
    [
        (b"\x00garbage", "payload"),
        (msgpack.packb({"type": "path.request", "version": 2, "body": {"problem": []}}), "body.problem"),
        (unchecked("route.request", {"problem": BASE}), "type"),
        (unchecked_request({**BASE, "land": LAND}), "body.problem.start"),
        (unchecked_request({**BASE, "speed_mps": -1.0}), "body.problem.speed_mps"),
        (unchecked_request({**BASE, "goal": [1700.0, 1600.0, 15.0]}), "body.problem.goal"),
        (unchecked_request(planner="astar"), "body.planner"),
        (unchecked_request(config={"population": 1}), "body.config.population"),
        (unchecked_request(seed=-3), "body.seed"),
        (unchecked_request(alternatives=-1), "body.alternatives"),
    ],
)
def test_a_bad_request_is_an_error_naming_the_field_and_the_service_keeps_serving(
    payload: bytes | Message, field: str
) -> None:
    reply = ask(payload)
    assert reply.type == "error"
    assert reply.body["field"] == field, reply.body
    assert ask(request(planner="grid")).type == "path.reply"


def test_the_bus_and_the_command_line_answer_a_request_alike() -> None:
    """Before: ``plan_path`` (the command line) returned 4 alternatives, the service 2."""
    reply = ask(request(planner="firefly", seed=3, config=FAST))
    config = PathPlannerConfig(population=FAST["population"], iterations=FAST["iterations"])
    direct = plan_path(path_problem_from_dict(BASE), np.random.default_rng(3), config)
    assert len(reply.body["alternatives"]) == len(direct.alternatives) == DEFAULT_ALTERNATIVES
    assert np.array_equal(reply.body["points"], direct.points)
    for sent, computed in zip(reply.body["alternatives"], direct.alternatives, strict=True):
        assert np.array_equal(sent, computed)


def test_limits_travel_in_radians() -> None:
    """Angles in the messages are radians (docs/contracts.md); degrees are a scenario's business."""
    tight = {**BASE, "obstacles": [], "limits": {"theta_max_rad": 0.01, "yaw_rate_max_rps": 0.3}}
    problem = path_problem_from_dict(tight)
    assert problem.limits.theta_max_rad == 0.01
    assert problem.limits.yaw_rate_max_rps == 0.3
    assert path_problem_from_dict(BASE).limits.theta_max_rad == pytest.approx(np.radians(20.0))
    reply = ask(request({**BASE, "limits": {"theta_max_deg": 20.0}}))
    assert reply.type == "error"
    assert reply.body["field"] == "body.problem.limits.theta_max_deg"
    assert "not a known field" in reply.body["error"]


def test_the_message_names_the_planners_there_are() -> None:
    literal = next(a for a in get_args(get_type_hints(PathRequest)["planner"]) if a is not type(None))
    assert get_args(literal) == PLANNERS
