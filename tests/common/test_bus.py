"""The bus helpers on a real Zenoh router in this process: one deadline per query."""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator

import pytest

from auv_mission.common import deadlines
from auv_mission.common.bus import Bus, BusError, BusOptions, Handler, Handlers, RemoteError, key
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


def replica_handler(served: list[str], name: str, pause_s: float) -> Handler:
    def plan(request: Message, key_expr: str) -> Message:
        time.sleep(pause_s)
        served.append(name)
        return request.reply("error", {"error": f"served by {name}"})

    return plan


def test_replicas_share_the_queries_each_computed_once() -> None:
    """Two instances of the route planner on one router: 20 queries from 4 threads are answered
    20 times in all, each instance some of them (least outstanding first)."""
    endpoint = free_endpoint()
    served: list[str] = []
    with contextlib.ExitStack() as stack:
        stack.enter_context(Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))))
        for name in ("a", "b"):
            replica = stack.enter_context(Bus(BusOptions(connect=(endpoint,))))
            handlers: Handlers = {"plan": (replica_handler(served, name, 0.05), ())}
            stack.enter_context(replica.declared("route_planner", handlers))
        client = stack.enter_context(Bus(BusOptions(connect=(endpoint,))))
        client.wait_for({"route_planner"})
        while len(client.instances()) < 2:
            time.sleep(0.05)
        answers: list[str] = []

        def ask() -> None:
            for _ in range(5):
                with pytest.raises(RemoteError) as caught:
                    client.query(
                        key("auv1", "route_planner", "plan"), Message("route.request", {"problem": {}}), 10.0
                    )
                answers.append(str(caught.value))

        threads = [threading.Thread(target=ask) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert len(answers) == 20
    assert len(served) == 20
    assert served.count("a") >= 5
    assert served.count("b") >= 5


def test_a_service_instance_tells_its_status() -> None:
    endpoint = free_endpoint()
    with contextlib.ExitStack() as stack:
        stack.enter_context(Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))))
        replica = stack.enter_context(Bus(BusOptions(connect=(endpoint,))))
        stack.enter_context(
            replica.declared("path_planner", {"plan": (replica_handler([], "a", 0.0), ())}, config={"x": 1})
        )
        client = stack.enter_context(Bus(BusOptions(connect=(endpoint,))))
        client.wait_for({"path_planner"})
        with pytest.raises(RemoteError):
            client.query(key("auv1", "path_planner", "plan"), Message("path.request", {"problem": {}}), 5.0)
        # The request leaves in_flight just after its final reply went out: a status asked at once
        # may still count it (for microseconds), so ask until it is done.
        deadline = time.monotonic() + 5.0
        while (status := client.statuses()[0]).in_flight and time.monotonic() < deadline:
            time.sleep(0.05)
    assert status.service == "path_planner"
    assert status.instance.startswith("path_planner-")
    assert status.instance.endswith(f"-{os.getpid()}")
    assert (status.requests, status.errors, status.in_flight) == (1, 1, 0)
    assert status.config["x"] == 1
    assert status.uptime_s > 0.0


def test_a_handler_sees_its_querys_deadline_and_a_request_queued_past_it_gets_an_error(client: Bus) -> None:
    seen: list[float | None] = []

    def slow(request: Message, key_expr: str) -> Message:
        seen.append(deadlines.remaining_s())
        time.sleep(0.6)
        return request.reply("error", {"error": "slept"})

    client.serve(key("*", "route_planner", "plan"), slow)
    outcomes: dict[float, str] = {}

    def query(timeout_s: float) -> None:
        try:
            client.query(
                key("auv1", "route_planner", "plan"), Message("route.request", {"problem": {}}), timeout_s
            )
        except (RemoteError, BusError) as exc:
            outcomes[timeout_s] = str(exc)

    threads = [threading.Thread(target=query, args=(t,)) for t in (5.0, 0.7)]
    for t in threads:
        t.start()
        time.sleep(0.05)
    for t in threads:
        t.join()
    # The first starts at once with its 5 s less the reply's margin; the second's deadline
    # (0.7 s less the margin) passes while it waits behind the first: an error, no work.
    assert len(seen) == 1
    assert seen[0] is not None
    assert 4.5 < seen[0] <= 5.0 - deadlines.REPLY_MARGIN_S
    assert "slept" in outcomes[5.0]
    assert "before the request could be started" in outcomes[0.7]
    assert deadlines.remaining_s() is None  # outside a query
