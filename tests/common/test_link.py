"""A session's link to its router (common/link.py), the balancer's forgiveness and the instance
names' process ids, in-process: a fake router that comes and goes, a clock the test moves."""

from __future__ import annotations

from dataclasses import dataclass, field

from hypothesis import given
from hypothesis import strategies as st

from auv_mission.common.link import (
    HOLD_LIMIT,
    RECORDERS_WAIT_S,
    RESEND_S,
    SEEN_S,
    Link,
    Outage,
    Seen,
    link_detail,
)
from auv_mission.common.replicas import Balancer, instance_name, instance_pid


@dataclass
class Fake:
    """A router that is there or not, a clock, and what reached the bus."""

    there: bool = True
    now_s: float = 100.0
    sent: list[str] = field(default_factory=list)

    def link(self, hold_limit: int = HOLD_LIMIT, recorders_wait_s: float = RECORDERS_WAIT_S) -> Link:
        return Link(lambda: self.there, self.send, lambda: self.now_s, hold_limit, recorders_wait_s)

    def send(self, key_expr: str, payload: bytes, resent: bool) -> None:
        """What reached the bus: each payload, a copy sent again marked with ``*``."""
        self.sent.append(payload.decode() + ("*" if resent else ""))


def test_with_the_router_there_a_publication_goes_out_at_once() -> None:
    fake = Fake()
    link = fake.link()
    link.publish("k", b"1")
    assert fake.sent == ["1"]
    assert link.check() is None
    assert link.held() == 0


def test_publications_without_a_router_are_held_and_sent_in_order_once_it_is_back() -> None:
    fake = Fake()
    outages: list[Outage] = []
    link = fake.link()
    link.listen(outages.append)
    link.publish("k", b"0")
    fake.now_s += RESEND_S + 0.1
    link.publish("k", b"1")  # sent just before the router died: it may have died with it
    fake.there = False
    link.publish("k", b"2")
    link.publish("k", b"3")
    assert link.check() is None
    assert fake.sent == ["0", "1"]
    assert link.held() == 3
    fake.now_s += 5.0
    fake.there = True
    link.publish("k", b"4")  # after the held ones, never before
    outage = link.check()
    assert fake.sent == ["0", "1", "1*", "2", "3", "4"]
    assert outage is not None
    assert outages == [outage]
    assert outage.gap_s == 5.0
    assert (outage.held, outage.resent, outage.dropped, outage.recorders_back) == (3, 1, 0, True)
    assert link_detail(outage)["gap_s"] == 5.0
    link.publish("k", b"5")
    assert fake.sent[-1] == "5"


def test_a_copy_sent_again_reaches_a_subscriber_only_if_the_first_did_not() -> None:
    fake = Fake()
    seen = Seen(lambda: fake.now_s)
    assert seen.fresh("k", b"1", resent=False)
    assert not seen.fresh("k", b"1", resent=True)  # its first came: dropped
    assert seen.fresh("k", b"2", resent=True)  # its first died with the router
    assert seen.fresh("k", b"1", resent=False)  # a first is always passed on
    fake.now_s += SEEN_S + 1.0
    assert seen.fresh("k", b"3", resent=False)  # (forgets what is older than SEEN_S)
    assert seen.fresh("k", b"1", resent=True)


def test_the_held_ones_wait_for_the_recorders_seen_before_the_outage() -> None:
    fake = Fake()
    link = fake.link(recorders_wait_s=10.0)
    link.recorder("recorder-h-1", True)
    fake.there = False
    link.recorder("recorder-h-1", False)  # the token went with the router, not with the recorder
    link.publish("k", b"held")
    fake.there = True
    assert link.check() is None  # back, but the recorder has not announced itself again
    assert fake.sent == []
    fake.now_s += 1.0
    link.recorder("recorder-h-1", True)
    outage = link.check()
    assert fake.sent == ["held"]
    assert outage is not None
    assert outage.recorders_back


def test_a_recorder_that_does_not_come_back_is_waited_for_a_while_only() -> None:
    fake = Fake()
    link = fake.link(recorders_wait_s=10.0)
    link.recorder("recorder-h-1", True)
    fake.there = False
    link.publish("k", b"held")
    fake.there = True
    assert link.check() is None
    fake.now_s += 9.9
    assert link.check() is None
    fake.now_s += 0.2
    outage = link.check()
    assert fake.sent == ["held"]
    assert outage is not None
    assert not outage.recorders_back
    assert link.recorders == set()  # not waited for again


def test_a_recorder_that_stops_while_the_router_is_there_is_not_waited_for() -> None:
    fake = Fake()
    link = fake.link()
    link.recorder("recorder-h-1", True)
    link.recorder("recorder-h-1", False)
    fake.there = False
    link.publish("k", b"held")
    fake.there = True
    assert link.check() is not None
    assert fake.sent == ["held"]


def test_over_the_limit_the_oldest_are_dropped_and_counted() -> None:
    fake = Fake(there=False)
    link = fake.link(hold_limit=3)
    for n in range(5):
        link.publish("k", str(n).encode())
    fake.there = True
    outage = link.check()
    assert fake.sent == ["2", "3", "4"]
    assert outage is not None
    assert (outage.held, outage.dropped) == (3, 2)


def test_an_outage_is_seen_by_the_check_alone_and_said_since_when() -> None:
    fake = Fake()
    link = fake.link()
    assert not link.outage_since(0.0)
    fake.there = False
    assert link.check() is None
    assert link.outage_since(fake.now_s)
    fake.now_s += 2.0
    fake.there = True
    outage = link.check()
    assert outage is not None
    assert outage.gap_s == 2.0
    assert outage.held == 0
    assert link.outage_since(fake.now_s - 1.0)  # it ended after that
    assert not link.outage_since(fake.now_s + 1.0)


def test_lost_again_while_sending_the_outage_goes_on_from_its_first_loss() -> None:
    fake = Fake(there=False)

    def lost_after(key_expr: str, payload: bytes, resent: bool) -> None:
        fake.send(key_expr, payload, resent)
        if len(fake.sent) == 1:
            fake.there = False  # the router dies again after the first one is out

    link = Link(lambda: fake.there, lost_after, lambda: fake.now_s)
    link.publish("k", b"1")
    link.publish("k", b"2")
    start = fake.now_s
    fake.now_s += 1.0
    fake.there = True
    assert link.check() is None
    assert fake.sent == ["1"]
    fake.now_s += 1.0
    fake.there = True
    outage = link.check()
    assert outage is not None
    assert fake.sent == ["1", "1*", "2"]  # the one sent as the router died, sent again
    assert outage.lost_s == start
    assert (outage.held, outage.resent) == (2, 1)


def test_close_without_a_router_says_how_many_were_not_sent() -> None:
    """(Copies of what was sent already are not counted.)"""
    fake = Fake(there=False)
    link = fake.link()
    link.publish("k", b"1")
    assert link.close() == 1
    assert fake.sent == []


@given(st.lists(st.tuples(st.booleans(), st.booleans()), max_size=40))
def test_whatever_the_router_does_every_publication_goes_out_once_in_order(
    steps: list[tuple[bool, bool]],
) -> None:
    """Each step: the router there or not, then a publication or a check; at the end the router
    is back for good: a subscriber got all of them, each once, in the order they were made."""
    fake = Fake()
    seen = Seen(lambda: fake.now_s)

    def send(key_expr: str, payload: bytes, resent: bool) -> None:
        if seen.fresh(key_expr, payload, resent):
            fake.sent.append(payload.decode())

    link = Link(lambda: fake.there, send, lambda: fake.now_s, recorders_wait_s=0.0)
    made = 0
    for there, publish in steps:
        fake.there = there
        if publish:
            link.publish("k", str(made).encode())
            made += 1
        else:
            link.check()
        fake.now_s += 0.05
    fake.there = True
    link.check()
    assert fake.sent == [str(n) for n in range(made)]


def test_an_instance_that_announces_itself_again_is_no_longer_passed_over() -> None:
    """A query lost to a cut link passed the instance over; its token back, it serves again."""
    balancer = Balancer()
    balancer.alive("path_planner", "a", True)
    assert balancer.choose("path_planner") == "a"
    balancer.done("a", answered=False)
    assert balancer.choose("path_planner") is None
    balancer.alive("path_planner", "a", False)
    balancer.alive("path_planner", "a", True)
    assert balancer.choose("path_planner") == "a"


def test_an_instance_names_its_process_on_this_machine_only() -> None:
    name = instance_name("vehicle-auv-1", pid=4242)
    assert instance_pid(name) == 4242
    assert instance_pid(f"{name}.2") == 4242
    assert instance_pid(instance_name("recorder", host="elsewhere", pid=7)) is None
    assert instance_pid(instance_name("recorder", host="elsewhere", pid=7), host="elsewhere") == 7
    assert instance_pid("recorder") is None
    assert instance_pid("not-a-number") is None
