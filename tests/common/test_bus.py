"""The bus helpers on a real Zenoh router in this process: one deadline per query."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest

from auv_mission.common.bus import Bus, BusError, BusOptions, RemoteError, key
from auv_mission.common.messages import Message
from auv_mission.supervisor import free_endpoint


@pytest.fixture
def client() -> Iterator[Bus]:
    """A client session of a router hosted in this process, both closed afterwards."""
    endpoint = free_endpoint()
    with (
        Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))),
        Bus(BusOptions(connect=(endpoint,))) as bus,
    ):
        yield bus


def test_a_query_nobody_answers_fails_by_its_one_deadline(client: Bus) -> None:
    """Before: every one of 6 attempts had the whole timeout (and pauses between): 6 x 30 s."""
    started = time.monotonic()
    with pytest.raises(BusError, match=r"no service answered within 1 s \(\d+ attempts\)"):
        client.query(key("auv1", "route_planner", "plan"), Message("route.request", {"problem": {}}), 1.0)
    assert time.monotonic() - started < 1.5


def test_a_query_answered_late_still_gets_its_reply(client: Bus) -> None:
    """A service that comes up within the deadline answers: the query is sent again until then."""

    def late_service() -> None:
        time.sleep(0.5)
        client.serve(
            key("*", "route_planner", "plan"),
            lambda request, _: request.reply("error", {"error": "only a test"}),
        )

    threading.Thread(target=late_service).start()
    with pytest.raises(RemoteError, match="only a test"):
        client.query(key("auv1", "route_planner", "plan"), Message("route.request", {"problem": {}}), 5.0)
