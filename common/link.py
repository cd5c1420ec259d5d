"""Whether a client session reaches its router, and what it publishes while it does not.

A Zenoh client session whose router dies reconnects by itself once a router listens on the
endpoint again, and declares its subscribers, queryables and liveliness tokens anew; but a put
made while there is no router goes nowhere, and so do the puts the dead router had not passed on
yet. :class:`Link` is the session's view of that:

- It is told whether the session has a router (:meth:`Link.check`, from a thread of the bus every
  :data:`CHECK_S`, and from every publication: the question costs microseconds).
- A publication made while there is none is held, in order (at most :data:`HOLD_LIMIT`; beyond it
  the oldest are dropped and counted), and so is every publication after it until the held ones
  are sent: nothing overtakes.
- What was sent in the :data:`RESEND_S` before the router was found gone may have died with it:
  it is held too, ahead of the rest, and sent again marked as a copy (:data:`RESENT`). A
  subscriber keeps what it has seen (:class:`Seen`) and passes on a marked copy only if the first
  never reached it: each publication arrives once.
- Once the router is back, the held publications are sent when every recorder seen before the
  outage has announced itself again (their subscriptions reach the new router before their
  tokens do), or after :data:`RECORDERS_WAIT_S` at most (a recorder that died meanwhile does not
  come back).
- The listeners hear of each outage twice: when it begins (the bus then ends the queries under
  way: their answers died with the router) and, as an :class:`Outage`, once it is over. The
  vehicle makes the end a ``link`` event, so the recording says where it has a gap and how long.

Pure: no Zenoh here; the bus gives it the question, the sender and the clock.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

CHECK_S = 0.05
"""How often the bus asks whether its session has a router."""
HOLD_LIMIT = 100_000
"""At most this many publications are held while there is no router (the oldest dropped)."""
RESEND_S = 2.0
"""What was sent this long before the router was found gone is sent again after the outage."""
RESEND_LIMIT = 20_000
"""At most this many of the last publications are kept for sending again."""
RECORDERS_WAIT_S = 10.0
"""After an outage, how long the held publications wait for the recorders seen before it."""
RESENT = b"auv-mission/resent"
"""The attachment of a publication sent again after an outage (a copy of one that may have
arrived): a subscriber drops it if it has seen the first (:class:`Seen`)."""
SEEN_S = 30.0
SEEN_LIMIT = 200_000
"""A subscriber remembers what it received for this long, at most this many (for :class:`Seen`)."""


@dataclass(frozen=True)
class Outage:
    """One time without a router, told once it is over (and what was held meanwhile was sent)."""

    lost_s: float
    """When the router was found gone (this process's monotonic clock)."""
    back_s: float
    """When the session had its router again."""
    sent_s: float
    """When the held publications had been sent (after the recorders came back)."""
    held: int
    """Publications made while the router was gone, held and sent after it."""
    resent: int
    """Publications sent in the :data:`RESEND_S` before the outage and sent again after it."""
    dropped: int
    """Publications dropped (over :data:`HOLD_LIMIT`)."""
    recorders_back: bool
    """Whether every recorder seen before the outage was back before the held ones were sent."""

    @property
    def gap_s(self) -> float:
        """How long the session had no router."""
        return self.back_s - self.lost_s


def link_detail(outage: Outage) -> dict[str, float | int | bool]:
    """The ``detail`` of a ``link`` event (docs/contracts.md): how long the router was gone and
    what the session held and sent again."""
    return {
        "gap_s": round(outage.gap_s, 3),
        "held": outage.held,
        "resent": outage.resent,
        "dropped": outage.dropped,
        "recorders_back": outage.recorders_back,
        "waited_s": round(outage.sent_s - outage.back_s, 3),
    }


Send = Callable[[str, bytes, bool], None]
"""Puts one publication on the bus: key, payload, whether it is a copy sent again."""


@dataclass
class Link:
    """A session's link to its router and its held publications (module docstring); thread-safe."""

    linked: Callable[[], bool]
    """Whether the session has a router right now."""
    send: Send
    clock: Callable[[], float] = time.monotonic
    hold_limit: int = HOLD_LIMIT
    recorders_wait_s: float = RECORDERS_WAIT_S
    resend_s: float = RESEND_S
    up: bool = True
    """What the last look found."""
    last_up_s: float = field(default=0.0)
    """When the link last came back up (0: it has not been lost)."""
    recorders: set[str] = field(default_factory=set)
    """The recorder instances this session has seen announced."""
    _held: deque[tuple[str, bytes, bool]] = field(default_factory=deque)
    _recent: deque[tuple[float, str, bytes]] = field(default_factory=deque)
    _holding: bool = False
    _lost_s: float = 0.0
    _back_s: float = 0.0
    _dropped: int = 0
    _sent: int = 0
    _resent: int = 0
    _expected: set[str] = field(default_factory=set)
    _announced: set[str] = field(default_factory=set)
    _listeners: list[Callable[[Outage], None]] = field(default_factory=list)
    _lost_listeners: list[Callable[[], None]] = field(default_factory=list)
    _lock: threading.Condition = field(default_factory=threading.Condition)

    def publish(self, key_expr: str, payload: bytes) -> None:
        """Send now, or hold while there is no router or something is held already."""
        with self._lock:
            direct = not self._holding and self.linked()
            if direct:
                self._remember(key_expr, payload)
            else:
                lost = self._lose() if not self._holding else False
                self._hold(key_expr, payload, False)
        if direct:
            self.send(key_expr, payload, False)
        elif lost:
            self._tell_lost()

    def _remember(self, key_expr: str, payload: bytes) -> None:
        """Keep what is sent for :data:`RESEND_S` (lock held)."""
        now = self.clock()
        recent = self._recent
        recent.append((now, key_expr, payload))
        while recent and (recent[0][0] < now - self.resend_s or len(recent) > RESEND_LIMIT):
            recent.popleft()

    def _hold(self, key_expr: str, payload: bytes, resent: bool) -> None:
        if len(self._held) >= self.hold_limit:
            self._held.popleft()
            self._dropped += 1
        self._held.append((key_expr, payload, resent))

    def _lose(self) -> bool:
        """The router is gone (lock held): hold from now on, what was sent just before first,
        and remember who recorded. Lost again before what was held is sent, the outage goes on
        (from its first loss); the recorders must be seen again after this loss too. ``True``
        if the link was up until now (the lost listeners are then told, outside the lock)."""
        was_up = self.up
        if not self._holding:
            self._holding, self._lost_s, self._sent, self._resent = True, self.clock(), 0, 0
            self._expected = set(self.recorders)
        since = self.clock() - self.resend_s
        again = [(k, p, True) for t, k, p in self._recent if t >= since]
        self._recent.clear()
        self._held.extendleft(reversed(again))
        self._resent += len(again)
        self.up, self._announced = False, set()
        return was_up

    def _tell_lost(self) -> None:
        with self._lock:
            listeners = list(self._lost_listeners)
        for listener in listeners:
            listener()

    def check(self) -> Outage | None:
        """Look at the link once (the bus's thread, every :data:`CHECK_S`): notice an outage,
        or, with the router back, send what was held once the recorders are back (or waited
        for long enough). Returns the outage once it is over, after telling the listeners."""
        recorders_back = False
        with self._lock:
            if not self.linked():
                lost = self._lose() if self.up or not self._holding else False
            elif not self._holding:
                return None
            else:
                lost = False
                now = self.clock()
                if not self.up:
                    self.up, self._back_s = True, now
                    self._lock.notify_all()
                waited = now - self._back_s >= self.recorders_wait_s
                recorders_back = self._expected <= self._announced
                if not (recorders_back or waited):
                    return None
        if lost:
            self._tell_lost()
        if not self.up:
            return None
        return self._end(recorders_back)

    def _end(self, recorders_back: bool) -> Outage | None:
        """Send what was held; the outage is over once all of it went out with the router there."""
        self._send_held()
        with self._lock:
            if not self.linked():  # lost again while sending: the outage goes on
                lost = self._lose()
            elif self._held:
                return None
            else:
                lost = False
                self._holding, self.last_up_s = False, self._back_s
                outage = Outage(
                    self._lost_s,
                    self._back_s,
                    self.clock(),
                    self._sent - self._resent,
                    self._resent,
                    self._dropped,
                    recorders_back,
                )
                self._dropped = 0
                self.recorders -= self._expected - self._announced  # they did not come back
                listeners = list(self._listeners)
                self._lock.notify_all()
        if lost:
            self._tell_lost()
            return None
        for listener in listeners:
            listener(outage)
        return outage

    def _send_held(self) -> None:
        """Send the held publications in order, one at a time, while the router is there."""
        while True:
            with self._lock:
                if not self._held or not self.linked():
                    return
                key_expr, payload, resent = self._held.popleft()
                self._remember(key_expr, payload)
                self._sent += 1
            self.send(key_expr, payload, resent)

    def recorder(self, instance: str, present: bool) -> None:
        """A recorder's liveliness token came (or went). One that goes while this session has no
        router went with the router, not with its process: it is still expected back."""
        with self._lock:
            if present:
                self.recorders.add(instance)
                self._announced.add(instance)
            elif self.linked():
                self.recorders.discard(instance)
                self._expected.discard(instance)

    def listen(self, callback: Callable[[Outage], None]) -> Callable[[], None]:
        """Call ``callback(outage)`` after each outage (from the bus's thread); returns the
        function that stops it."""
        return self._add(self._listeners, callback)

    def listen_lost(self, callback: Callable[[], None]) -> Callable[[], None]:
        """Call ``callback()`` when an outage begins; returns the function that stops it."""
        return self._add(self._lost_listeners, callback)

    def _add(self, listeners: list[Callable[..., None]], callback: Callable[..., None]) -> Callable[[], None]:
        with self._lock:
            listeners.append(callback)

        def stop() -> None:
            with self._lock:
                if callback in listeners:
                    listeners.remove(callback)

        return stop

    def outage_since(self, since_s: float) -> bool:
        """Whether the link was down at any moment since ``since_s`` (monotonic), now included."""
        with self._lock:
            return self._holding or not self.up or self.last_up_s > since_s

    def held(self) -> int:
        """How many publications are held now."""
        with self._lock:
            return len(self._held)

    def wait_up(self, timeout_s: float) -> bool:
        """Wait until the router is back (what was held may still wait for the recorders);
        ``False`` if not within ``timeout_s``."""
        with self._lock:
            return self._lock.wait_for(lambda: self.up, timeout_s)

    def close(self) -> int:
        """The session closes: send what is held if the router is there; returns how many
        publications were not sent (held with no router to send them to)."""
        if self.linked():
            self._send_held()
        with self._lock:
            unsent = sum(not resent for _, _, resent in self._held) + self._dropped
            self._dropped = 0
            self._held.clear()
            self._holding = False
            return unsent


@dataclass
class Seen:
    """What a subscriber received lately (:data:`SEEN_S`, at most :data:`SEEN_LIMIT`): a copy
    sent again after an outage (:data:`RESENT`) whose first already arrived is not fresh."""

    clock: Callable[[], float] = time.monotonic
    seen_s: float = SEEN_S
    limit: int = SEEN_LIMIT
    _order: deque[tuple[float, int]] = field(default_factory=deque)
    _hashes: dict[int, int] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def fresh(self, key_expr: str, payload: bytes, resent: bool) -> bool:
        """Whether to pass this sample on: always a first, a copy only if its first never came."""
        digest = hash((key_expr, payload))
        now = self.clock()
        with self._lock:
            if resent and digest in self._hashes:
                return False
            self._order.append((now, digest))
            self._hashes[digest] = self._hashes.get(digest, 0) + 1
            while self._order and (self._order[0][0] < now - self.seen_s or len(self._order) > self.limit):
                _, old = self._order.popleft()
                left = self._hashes[old] - 1
                if left:
                    self._hashes[old] = left
                else:
                    del self._hashes[old]
            return True
