"""The world service's handlers, in-process (no Zenoh): what each topic answers, and its errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from auv_mission.common.bus import Bus
from auv_mission.common.messages import Message, decode, encode, unchecked
from auv_mission.services.world.service import WorldService, handlers

SMALL = (Path(__file__).parents[2] / "scenarios" / "small.toml").read_text(encoding="utf-8")
BUS = Bus(session=object())  # answer() needs no session: nothing is opened


def world_key(topic: str, vehicle: str = "auv1") -> str:
    return f"auv/{vehicle}/world/{topic}"


def ask(service: WorldService, topic: str, payload: bytes | Message, vehicle: str = "auv1") -> Message:
    """The reply to one request, as it would travel (encoded, then decoded)."""
    handler, expect = handlers(service)[topic]
    raw = encode(payload) if isinstance(payload, Message) else payload
    return decode(encode(BUS.answer(raw, handler, expect, world_key(topic, vehicle))))


def empty(time_s: float | None = None) -> Message:
    return Message("empty", {}, time_s)


def ping(position: list[Any], time_s: float | None) -> Message:
    return Message("sonar.ping", {"position_m": position}, time_s)


class Published:
    """A publish callback that keeps what it was given."""

    def __init__(self) -> None:
        self.messages: list[tuple[str, Message]] = []

    def __call__(self, key_expr: str, message: Message) -> None:
        self.messages.append((key_expr, decode(encode(message))))


@pytest.fixture(scope="module")
def published() -> Published:
    return Published()


@pytest.fixture(scope="module")
def loaded(published: Published) -> WorldService:
    service = WorldService(publish=published)
    reply = ask(service, "load", Message("world.load", {"scenario_toml": SMALL}))
    assert reply.type == "world.loaded", reply.body
    return service


def test_load_replies_with_the_scenario_and_a_plain_summary() -> None:
    service = WorldService()
    request = Message("world.load", {"scenario_toml": SMALL, "seed": 3})
    reply = ask(service, "load", request)
    assert reply.type == "world.loaded"
    assert reply.id == request.id
    assert reply.body["scenario"] == "small"
    assert reply.body["seed"] == 3
    assert reply.body["summary"]["graph"]["waypoints"] == 15
    assert reply.body["summary"]["seed"] == 3


@pytest.mark.parametrize(
    ("payload", "field"),
    [
        (b"\x00garbage", "payload"),
        (
            msgpack.packb({"type": "world.load", "version": 1, "body": {"scenario_toml": 5}}),
            "body.scenario_toml",
        ),
        (unchecked("world.load", {"scenario_toml": "name = [unclosed"}), "body.scenario_toml"),
        (unchecked("world.load", {"scenario_toml": "[graph]\nwaypoints = -1\n"}), "graph.waypoints"),
        (unchecked("world.load", {"scenario_toml": SMALL, "seed": -1}), "body.seed"),
        (unchecked("empty", {}), "type"),
    ],
)
def test_a_bad_load_is_an_error_naming_the_field_and_the_service_keeps_serving(
    payload: bytes | Message, field: str
) -> None:
    service = WorldService()
    reply = ask(service, "load", payload)
    assert reply.type == "error"
    assert reply.body["field"] == field, reply.body
    good = ask(service, "load", Message("world.load", {"scenario_toml": SMALL}))
    assert good.type == "world.loaded"
    assert ask(service, "map", empty()).type == "world.map"


def test_map(loaded: WorldService) -> None:
    body = ask(loaded, "map", empty()).body
    assert body["width_m"] == body["height_m"] == 10_000.0
    assert body["cell_m"] == 50.0
    assert body["values"].dtype == np.float32
    assert body["values"].shape == (200, 200)
    assert body["land"]
    assert all(ring.dtype == np.float64 and ring.ndim == 2 and ring.shape[1] == 2 for ring in body["land"])


def test_currents_are_the_estimate_not_the_truth(loaded: WorldService) -> None:
    known = ask(loaded, "currents", empty()).body["currents"]
    truth = ask(loaded, "truth", empty()).body["currents"]
    world = loaded.world(world_key("currents"))
    assert known == world.currents_known.to_dict()
    assert truth == world.currents.to_dict()
    assert known != truth


def test_graph(loaded: WorldService) -> None:
    body = ask(loaded, "graph", empty()).body
    problem = body["problem"]
    assert len(problem["nodes"]) == 15
    tasks = {(e["u"], e["v"]) for e in problem["edges"] if e["task"] is not None}
    assert {tuple(pair) for pair in body["task_edges"]} == tasks
    assert len(tasks) == 5


def test_truth(loaded: WorldService) -> None:
    body = ask(loaded, "truth", empty()).body
    assert body["navigable"].dtype == np.bool_
    assert body["navigable"].shape == (200, 200)
    assert body["cell_m"] == 50.0
    assert body["obstacle_centers_m"].shape == (2, 3)
    assert body["obstacle_radii_m"].shape == body["obstacle_appear_s"].shape == (2,)
    assert np.count_nonzero(body["obstacle_appear_s"] > 0) == 1


def test_the_same_ping_gives_the_same_contacts(loaded: WorldService, published: Published) -> None:
    truth = ask(loaded, "truth", empty()).body
    near = [float(c) for c in truth["obstacle_centers_m"][0]]
    near[0] += truth["obstacle_radii_m"][0] + 50.0
    first = ask(loaded, "sonar", ping(near, 2000.0))
    ask(loaded, "sonar", ping(near, 2500.0))  # another ping between the two does not matter
    again = ask(loaded, "sonar", ping(near, 2000.0))
    assert first.type == again.type == "sonar.contacts"
    assert first.time_s == 2000.0
    assert 0 in first.body["ids"]
    assert first.body["centers_m"].shape == (len(first.body["ids"]), 3)
    for name in ("ids", "centers_m", "radii_m"):
        np.testing.assert_array_equal(first.body[name], again.body[name])
    later = ask(loaded, "sonar", ping(near, 2500.0))
    assert not np.array_equal(first.body["centers_m"], later.body["centers_m"])  # fresh noise
    key_expr, message = published.messages[-1]
    assert key_expr == "auv/auv1/world/contacts"
    assert message.type == "sonar.contacts"
    np.testing.assert_array_equal(message.body["centers_m"], later.body["centers_m"])


@pytest.mark.parametrize(
    ("request_", "field"),
    [
        (unchecked("sonar.ping", {"position_m": [1.0, 2.0]}, 10.0), "body.position_m"),
        (unchecked("sonar.ping", {"position_m": [1.0, 2.0, float("nan")]}, 10.0), "body.position_m[2]"),
        (ping([1.0, 2.0, 3.0], None), "time_s"),
        (ping([1.0, 2.0, 3.0], -5.0), "time_s"),
    ],
)
def test_a_bad_ping_is_an_error_naming_the_field(loaded: WorldService, request_: Message, field: str) -> None:
    reply = ask(loaded, "sonar", request_)
    assert reply.type == "error"
    assert reply.body["field"] == field, reply.body
    assert ask(loaded, "sonar", ping([0.0, 0.0, 10.0], 10.0)).type == "sonar.contacts"


def test_every_query_of_a_vehicle_without_a_world_names_the_vehicle(loaded: WorldService) -> None:
    for topic, request in [
        ("sonar", ping([0.0, 0.0, 0.0], 1.0)),
        ("map", empty()),
        ("currents", empty()),
        ("graph", empty()),
        ("truth", empty()),
    ]:
        reply = ask(loaded, topic, request, vehicle="auv2")
        assert reply.type == "error"
        assert reply.body["field"] == "vehicle"
        assert reply.body["value"] == "auv2"
        assert "auv/auv2/world/load" in reply.body["error"]
    assert ask(WorldService(), "sonar", ping([0.0, 0.0, 0.0], 1.0)).body["field"] == "vehicle"
