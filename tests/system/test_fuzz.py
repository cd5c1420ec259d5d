"""Any payload may arrive: 1,000 fuzzed payloads to every queryable, through the router, and
garbage on the recorder's topics. Every payload gets a decodable error or a valid reply, no
service restarts, and a good request is served after (real processes on loopback). How fast the
replies come is a figure of ``benchmarks/fuzz.py`` (the slowest reply and the slowest error), not
a check here: that the planners refuse bad input before any planning is checked in-process
(the fuzzed payloads of ``test_*_deadlines_and_limits.py`` in tests/route_planner/ and
tests/path_planner/).

The payloads, from one seeded generator: random bytes; random msgpack (nested values of every
kind, non-finite floats, deep nesting), bare or in a right envelope; and a good request of the
queryable with one field mutated (wrong type, NaN, infinity, negative, huge, empty, missing,
deeply nested). ``benchmarks/fuzz.py`` runs the same at 10,000 per queryable.
"""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from support import until

from auv_mission.common.bus import QUERIES, SERVICES, Bus, BusOptions, key
from auv_mission.common.messages import Message, decode, encode
from auv_mission.fuzz import GOOD, ask, fuzz, prepare
from auv_mission.recording import UNDECODABLE, read_recording
from auv_mission.run import run_mission
from auv_mission.supervisor import Supervisor, free_endpoint

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

ROOT = Path(__file__).resolve().parents[2]
VEHICLE = "fuzz"
PER_QUERYABLE = 1000
HANG_S = 60.0
"""Bounds a wait for a condition: only a hang takes this long."""


@pytest.fixture(scope="module")
def services(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Supervisor]:
    out = tmp_path_factory.mktemp("fuzz")
    recorder = ["--out", str(out / "bus.mcap"), "--mission", "fuzz", "--vehicle", VEHICLE]
    own = Supervisor(free_endpoint(), (*SERVICES, "fleet"), log_dir=out / "logs", recorder_args=recorder)
    try:
        own.start()
        own.wait_ready(60.0)
        yield own
    finally:
        own.stop()


@pytest.mark.parametrize(("service", "topic"), list(QUERIES), ids=lambda s: str(s))
def test_every_fuzzed_payload_gets_an_error_or_a_valid_reply(
    services: Supervisor, service: str, topic: str
) -> None:
    with Bus(BusOptions(connect=(services.endpoint,), vehicle=VEHICLE)) as bus:
        tally = fuzz(bus, VEHICLE, service, topic, PER_QUERYABLE)
        load = Message("world.load", GOOD[("world", "load")])
        request = Message(QUERIES[(service, topic)][0], GOOD[(service, topic)], 100.0)
        deadline = time.monotonic() + 120.0  # a fuzzed start may have set a mission flying
        ask(bus, key(VEHICLE, "world", "load"), encode(load))
        prepare(bus, VEHICLE, service)
        after, _ = ask(bus, key(VEHICLE, service, topic), encode(request))
        while service == "vehicle" and after.type == "error" and time.monotonic() < deadline:
            time.sleep(0.5)
            after, _ = ask(bus, key(VEHICLE, service, topic), encode(request))
    assert after.type == QUERIES[(service, topic)][1], after
    assert tally.payloads == tally.errors + tally.valid == PER_QUERYABLE, tally
    assert tally.errors >= PER_QUERYABLE // 2, tally
    assert tally.wrong == [], tally
    assert all(child.restarts == 0 for child in services.children), [
        (c.name, c.restarts) for c in services.children
    ]


def test_garbage_on_the_recorders_topics_is_recorded_not_fatal(services: Supervisor) -> None:
    """Garbage, then a summary of a mission of its own name from the same session (so recorded
    after it): once the recording holds that summary, it holds the garbage before it."""
    rng = np.random.default_rng(5)
    topics = ("vehicle/state", "vehicle/events", "world/contacts", "x/y")
    mission = f"garbage-{uuid.uuid4().hex}"
    summary_key = f"auv/{VEHICLE}/vehicle/summary"
    path = Path(services.recorder_args[1]) if services.recorder_args else Path()
    with Bus(BusOptions(connect=(services.endpoint,), vehicle=VEHICLE)) as bus:
        # A publisher's first puts are dropped until its session knows the recorder listens.
        assert bus.subscribed([*(f"auv/{VEHICLE}/{t}" for t in topics), summary_key], HANG_S)
        for i in range(PER_QUERYABLE):
            bus.publish_bytes(f"auv/{VEHICLE}/{topics[i % 4]}", rng.bytes(int(rng.integers(0, 64))))
        bus.publish(summary_key, Message("mission.summary", {"mission": mission, "summary": {}}))

        def summary_recorded() -> bool:  # the recorder writes its chunk every second
            recorded = read_recording(path).messages
            return any(
                m.type == "mission.summary" and decode(m.payload).body["mission"] == mission for m in recorded
            )

        until(summary_recorded, "the summary sent after the garbage, in the recording")
    assert services.child("recorder").restarts == 0
    recording = read_recording(path)
    types = {m.type for m in recording.messages}
    assert UNDECODABLE in types
    assert "mission.summary" in types
    assert any(m.key == f"auv/{VEHICLE}/x/y" and m.type == UNDECODABLE for m in recording.messages)


def test_garbage_on_the_vehicles_topics_does_not_stop_a_run_following_its_mission(
    services: Supervisor, tmp_path: Path
) -> None:
    """``run`` subscribes to the vehicle's state, events and summary: garbage there is skipped."""
    small = ROOT / "scenarios" / "small.toml"
    done = threading.Event()

    def garbage() -> None:
        rng = np.random.default_rng(11)
        with Bus(BusOptions(connect=(services.endpoint,))) as bus:
            while not done.wait(0.01):
                topic = ("state", "events", "summary")[int(rng.integers(3))]
                bus.publish_bytes(f"auv/auv1/vehicle/{topic}", rng.bytes(int(rng.integers(0, 64))))

    sender = threading.Thread(target=garbage)
    sender.start()
    try:
        summary = run_mission(small, 7, tmp_path, services.endpoint, show_progress=False, figure=False)
    finally:
        done.set()
        sender.join()
    assert summary["success"] is True, summary.get("error")
