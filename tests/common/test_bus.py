"""The bus helpers on a real Zenoh router in this process: one deadline per query.

No check here depends on the machine's speed: where a test is about time (a query's one deadline,
a request queued past its deadline) the bus module reads a fake clock (:class:`FakeTime`) that
only the test moves; everything else waits on a condition (:func:`until`), with a timeout that
only bounds a hang.
"""

from __future__ import annotations

import contextlib
import os
import re
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
from support import until

from auv_mission.common import bus as bus_module
from auv_mission.common import deadlines
from auv_mission.common.bus import Bus, BusError, BusOptions, Handler, Handlers, RemoteError, key
from auv_mission.common.messages import Message
from auv_mission.supervisor import free_endpoint

HANG_S = 60.0
"""Bounds a wait for a condition: only a hang takes this long."""
PLAN = key("auv1", "route_planner", "plan")


@pytest.fixture
def client() -> Iterator[Bus]:
    """A client session of a router hosted in this process, both closed afterwards."""
    endpoint = free_endpoint()
    with (
        Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))),
        Bus(BusOptions(connect=(endpoint,))) as bus,
    ):
        yield bus


@dataclass
class FakeTime:
    """Stands in for the bus module's ``time``: ``monotonic()`` reads a clock that moves only when
    ``sleep`` is called (at once, by the pause asked; each noted in ``slept_s``) or by
    :meth:`advance`; every other name is the real ``time``'s."""

    now_s: float = 1000.0
    slept_s: list[float] = field(default_factory=list)

    def monotonic(self) -> float:
        return self.now_s

    def sleep(self, seconds: float) -> None:
        self.slept_s.append(seconds)
        self.now_s += seconds

    def advance(self, seconds: float) -> None:
        self.now_s += seconds

    def __getattr__(self, name: str) -> Any:
        return getattr(time, name)


class NotedGets:
    """A session whose ``get`` notes the timeout it was given and hands back its replies as a
    list (then sets :attr:`answered`: an attempt is over); everything else is the session's own."""

    def __init__(self, session: Any) -> None:
        self.session = session
        self.timeouts_s: list[float] = []
        self.answered = threading.Event()

    def get(self, selector: str, *args: Any, timeout: float, **kwargs: Any) -> list[Any]:
        self.timeouts_s.append(timeout)
        replies = list(self.session.get(selector, *args, timeout=timeout, **kwargs))
        self.answered.set()
        return replies

    def __getattr__(self, name: str) -> Any:
        return getattr(self.session, name)


def noting_gets(bus: Bus) -> NotedGets:
    """Put a :class:`NotedGets` in front of ``bus``'s session."""
    noted = NotedGets(bus.session)
    bus.session = noted
    return noted


def test_a_query_nobody_answers_fails_by_its_one_deadline(
    client: Bus, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before: every one of 6 attempts had the whole timeout (and pauses between): 6 x 30 s. On
    the fake clock, the attempts and the pauses between them share the one second."""
    clock = FakeTime()
    monkeypatch.setattr(bus_module, "time", clock)
    gets = noting_gets(client)
    with pytest.raises(BusError, match=r"no service answered within 1 s \(\d+ attempts\)") as caught:
        client.query(PLAN, Message("route.request", {"problem": {}}), 1.0)
    found = re.search(r"\((\d+) attempts\)", str(caught.value))
    assert found is not None
    attempts = int(found.group(1))
    assert attempts == len(gets.timeouts_s) >= 2  # sent again while nobody answered
    for n, timeout_s in enumerate(gets.timeouts_s):  # each attempt waits only for what is left
        assert timeout_s == pytest.approx(1.0 - sum(clock.slept_s[:n]), abs=1e-9)
    assert sum(clock.slept_s) == pytest.approx(1.0, abs=1e-9)  # and it gave up when the second was over


def test_a_query_answered_late_still_gets_its_reply(client: Bus) -> None:
    """A service that comes up within the deadline answers: the query is sent again until then
    (here the service is declared once the first attempt has found nobody)."""
    gets = noting_gets(client)

    def late_service() -> None:
        if gets.answered.wait(HANG_S):
            client.serve(
                key("*", "route_planner", "plan"),
                lambda request, _: request.reply("error", {"error": "only a test"}),
            )

    threading.Thread(target=late_service).start()
    with pytest.raises(RemoteError, match="only a test"):
        client.query(PLAN, Message("route.request", {"problem": {}}), HANG_S)
    assert len(gets.timeouts_s) >= 2  # the first found nobody; a later one was answered


def gated_handler(served: list[str], name: str, permits: threading.Semaphore) -> Handler:
    """A handler that answers once the test gives it a permit, noting who served it."""

    def plan(request: Message, key_expr: str) -> Message:
        if not permits.acquire(timeout=HANG_S):
            raise AssertionError("no permit to answer")
        served.append(name)
        return request.reply("error", {"error": f"served by {name}"})

    return plan


def test_replicas_share_the_queries_each_computed_once() -> None:
    """Two instances of the route planner on one router: 20 queries from 4 threads are answered
    20 times in all, each instance some of them (least outstanding first). The queries go in 5
    rounds of 4 at once, each from a new client (its balancer starts afresh), and are answered
    only once all 4 are with the instances: each instance gets 2 of each round, as least
    outstanding first decides with nothing answered yet, however fast the machine."""
    endpoint = free_endpoint()
    served: list[str] = []
    permits = threading.Semaphore(0)
    answers: list[str] = []
    with contextlib.ExitStack() as stack:
        stack.enter_context(Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))))
        for name in ("a", "b"):
            replica = stack.enter_context(Bus(BusOptions(connect=(endpoint,))))
            handlers: Handlers = {"plan": (gated_handler(served, name, permits), ())}
            stack.enter_context(replica.declared("route_planner", handlers))
        watcher = stack.enter_context(Bus(BusOptions(connect=(endpoint,))))
        watcher.wait_for({"route_planner": 2}, HANG_S)

        def held() -> int:
            """The requests the instances hold (queued and under way), from their statuses."""
            return sum(s.in_flight for s in watcher.statuses(HANG_S) if s.service == "route_planner")

        def ask(client: Bus) -> None:
            with pytest.raises(RemoteError) as caught:
                client.query(PLAN, Message("route.request", {"problem": {}}), HANG_S)
            answers.append(str(caught.value))

        for _ in range(5):
            with Bus(BusOptions(connect=(endpoint,))) as client:
                threads = [threading.Thread(target=ask, args=(client,)) for _ in range(4)]
                for t in threads:
                    t.start()
                until(lambda: held() == 4, "the round's 4 queries with the instances")
                permits.release(4)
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
        handlers: Handlers = {
            "plan": (lambda request, _: request.reply("error", {"error": "only a test"}), ())
        }
        stack.enter_context(replica.declared("path_planner", handlers, config={"x": 1}))
        client = stack.enter_context(Bus(BusOptions(connect=(endpoint,))))
        client.wait_for({"path_planner"}, HANG_S)
        with pytest.raises(RemoteError):
            client.query(
                key("auv1", "path_planner", "plan"), Message("path.request", {"problem": {}}), HANG_S
            )
        # The request leaves in_flight just after its final reply went out: a status asked at once
        # may still count it (for microseconds), so ask until it is done.
        statuses: list[Any] = []

        def settled() -> bool:
            statuses[:] = client.statuses(HANG_S)
            return bool(statuses) and statuses[0].in_flight == 0

        until(settled, "the path planner's status, with nothing in flight")
    status = statuses[0]
    assert status.service == "path_planner"
    assert status.instance.startswith("path_planner-")
    assert status.instance.endswith(f"-{os.getpid()}")
    assert (status.requests, status.errors, status.in_flight) == (1, 1, 0)
    assert status.config["x"] == 1
    assert status.uptime_s > 0.0


def test_a_handler_sees_its_querys_deadline_and_a_request_queued_past_it_gets_an_error(
    client: Bus, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first query is under way when the second arrives; the clock then moves past the
    second's deadline (on the bus's and the deadlines' fake clock) before the first is done."""
    clock = FakeTime()
    monkeypatch.setattr(bus_module, "time", clock)
    monkeypatch.setattr(deadlines, "now_s", clock.monotonic)
    arrivals: list[float | None] = []
    deadline_from = deadlines.deadline_from

    def noted(arrived_s: float, parameter: str | None) -> float | None:
        arrivals.append(deadline_from(arrived_s, parameter))
        return arrivals[-1]

    monkeypatch.setattr(deadlines, "deadline_from", noted)
    seen: list[float | None] = []
    under_way, finish = threading.Event(), threading.Event()

    def slow(request: Message, key_expr: str) -> Message:
        seen.append(deadlines.remaining_s())
        under_way.set()
        finish.wait(HANG_S)
        return request.reply("error", {"error": "slept"})

    client.serve(key("*", "route_planner", "plan"), slow)
    outcomes: dict[float, str] = {}

    def query(timeout_s: float) -> None:
        try:
            client.query(PLAN, Message("route.request", {"problem": {}}), timeout_s)
        except (RemoteError, BusError) as exc:
            outcomes[timeout_s] = str(exc)

    first, second = (threading.Thread(target=query, args=(t,)) for t in (HANG_S, HANG_S / 2))
    first.start()
    assert under_way.wait(HANG_S)
    second.start()
    until(lambda: len(arrivals) == 2, "the second query queued behind the first")
    clock.advance(HANG_S / 2 + 1.0)  # past the second's deadline, not the first's
    finish.set()
    for t in (first, second):
        t.join()
    # The first starts at once with its whole timeout less the reply's margin; the second's
    # deadline (its timeout less the margin) passes while it waits behind the first: an error,
    # no work.
    assert len(seen) == 1
    assert seen[0] is not None
    assert seen[0] == pytest.approx(HANG_S - deadlines.REPLY_MARGIN_S, abs=1e-9)
    assert "slept" in outcomes[HANG_S]
    assert "before the request could be started" in outcomes[HANG_S / 2]
    assert deadlines.remaining_s() is None  # outside a query
