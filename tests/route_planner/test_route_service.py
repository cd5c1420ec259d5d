"""The route planner service's handler, in-process (no Zenoh)."""

from __future__ import annotations

from typing import Any, get_args, get_type_hints

import msgpack
import pytest
from conftest import random_problem

from auv_mission.common.bus import Bus
from auv_mission.common.messages import Message, RouteRequest, decode, encode, unchecked
from auv_mission.services.route_planner.planner import PLANNERS
from auv_mission.services.route_planner.service import handlers

BUS = Bus(session=object())  # answer() needs no session: nothing is opened
KEY = "auv/auv1/route_planner/plan"
PROBLEM: dict[str, Any] = random_problem(3, nodes=8, extra_edges=6, tasks=3).to_dict()


def ask(payload: bytes | Message) -> Message:
    """The reply to one request, as it would travel (encoded, then decoded)."""
    handler, expect = handlers()["plan"]
    raw = encode(payload) if isinstance(payload, Message) else payload
    return decode(encode(BUS.answer(raw, handler, expect, KEY)))


def unchecked_request(**body: Any) -> bytes:
    """A request as a faulty sender could send it: not checked against its type."""
    return unchecked("route.request", {"problem": PROBLEM, **body})


def request(**body: Any) -> Message:
    return Message("route.request", {"problem": PROBLEM, **body})


@pytest.mark.parametrize("planner", ["de", "exact"])
def test_a_route_with_its_edge_times(planner: str) -> None:
    sent = request(planner=planner, seed=1, config={"population": 20, "generations": 30})
    reply = ask(sent)
    assert reply.type == "route.reply", reply.body
    assert reply.id == sent.id
    result = reply.body
    assert result["feasible"]
    nodes = result["nodes"]
    assert nodes[0] == PROBLEM["start"]
    assert nodes[-1] == PROBLEM["goal"]
    assert len(reply.body["edge_times_s"]) == len(nodes) - 1
    assert sum(reply.body["edge_times_s"]) == pytest.approx(result["time_s"])
    assert result["time_s"] <= PROBLEM["time_budget_s"] + 1e-6
    assert isinstance(result["message"], str)


def test_the_same_seed_gives_the_same_route() -> None:
    first = ask(request(seed=5)).body["nodes"]
    assert ask(request(seed=5)).body["nodes"] == first


@pytest.mark.parametrize(
    ("payload", "field"),
    [
        (b"\x00garbage", "payload"),
        (msgpack.packb({"type": "route.request", "version": 1, "body": {"problem": 5}}), "body.problem"),
        (unchecked("path.request", {"problem": PROBLEM}), "type"),
        (unchecked("route.request", {"problem": {**PROBLEM, "speed_mps": -2.0}}), "body.problem.speed_mps"),
        (unchecked("route.request", {"problem": {**PROBLEM, "start": 99}}), "body.problem.start"),
        (unchecked_request(planner="genetic"), "body.planner"),
        (unchecked_request(config={"population": 1}), "body.config.population"),
        (unchecked_request(config={"populaton": 20}), "body.config.populaton"),
        (unchecked_request(seed=-1), "body.seed"),
        (unchecked_request(time_limit_s=0.0), "body.time_limit_s"),
    ],
)
def test_a_bad_request_is_an_error_naming_the_field_and_the_service_keeps_serving(
    payload: bytes | Message, field: str
) -> None:
    reply = ask(payload)
    assert reply.type == "error"
    assert reply.body["field"] == field, reply.body
    assert ask(request()).type == "route.reply"


def test_the_message_names_the_planners_there_are() -> None:
    literal = next(a for a in get_args(get_type_hints(RouteRequest)["planner"]) if a is not type(None))
    assert get_args(literal) == PLANNERS
