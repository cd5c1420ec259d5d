"""Whether a client session reaches its router, and what it publishes while it does not.

A Zenoh client session whose router dies reconnects by itself once a router listens on the
endpoint again, and declares its subscribers, queryables and liveliness tokens anew; but a put
made while there is no router goes nowhere. :class:`Link` is the session's view of that:

- It is told whether the session has a router (:meth:`Link.check`, from a thread of the bus every
  :data:`CHECK_S`, and from every publication: the question costs microseconds).
- A publication made while there is none is held, in order (at most :data:`HOLD_LIMIT`; beyond it
  the oldest are dropped and counted), and so is every publication after it until the held ones
  are sent: nothing overtakes.
- Once the router is back, the held publications are sent when every recorder seen before the
  outage has announced itself again (their subscriptions reach the new router before their
  tokens do), or after :data:`RECORDERS_WAIT_S` at most (a recorder that died meanwhile does not
  come back).
- Each outage is then told to the listeners as an :class:`Outage`: when it began and ended, what
  was held and dropped. The vehicle makes it a ``link`` event, the recorder a ``link`` event of
  its own, so the recording says where it has a gap and how long.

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
RECORDERS_WAIT_S = 10.0
"""After an outage, how long the held publications wait for the recorders seen before it."""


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
    """Publications held and sent after the outage."""
    dropped: int
    """Publications dropped (over :data:`HOLD_LIMIT`, or at close with no router)."""
    recorders_back: bool
    """Whether every recorder seen before the outage was back before the held ones were sent."""

    @property
    def gap_s(self) -> float:
        """How long the session had no router."""
        return self.back_s - self.lost_s


def link_detail(outage: Outage) -> dict[str, float | int | bool]:
    """The ``detail`` of a ``link`` event (docs/contracts.md): how long the router was gone and
    what the session held meanwhile."""
    return {
        "gap_s": round(outage.gap_s, 3),
        "held": outage.held,
        "dropped": outage.dropped,
        "recorders_back": outage.recorders_back,
        "waited_s": round(outage.sent_s - outage.back_s, 3),
    }


@dataclass
class Link:
    """A session's link to its router and its held publications (module docstring); thread-safe."""

    linked: Callable[[], bool]
    """Whether the session has a router right now."""
    send: Callable[[str, bytes], None]
    """Puts one publication on the bus."""
    clock: Callable[[], float] = time.monotonic
    hold_limit: int = HOLD_LIMIT
    recorders_wait_s: float = RECORDERS_WAIT_S
    up: bool = True
    """What the last :meth:`check` found."""
    last_up_s: float = field(default=0.0)
    """When the link last came back up (0: it has not been lost)."""
    recorders: set[str] = field(default_factory=set)
    """The recorder instances this session has seen announced."""
    _held: deque[tuple[str, bytes]] = field(default_factory=deque)
    _holding: bool = False
    _lost_s: float = 0.0
    _back_s: float = 0.0
    _dropped: int = 0
    _sent: int = 0
    _expected: set[str] = field(default_factory=set)
    _announced: set[str] = field(default_factory=set)
    _listeners: list[Callable[[Outage], None]] = field(default_factory=list)
    _lock: threading.Condition = field(default_factory=threading.Condition)

    def publish(self, key_expr: str, payload: bytes) -> None:
        """Send now, or hold while there is no router or something is held already."""
        with self._lock:
            if not self._holding and self.linked():
                held = False
            else:
                held = True
                if not self._holding:
                    self._lose()
                if len(self._held) >= self.hold_limit:
                    self._held.popleft()
                    self._dropped += 1
                self._held.append((key_expr, payload))
        if not held:
            self.send(key_expr, payload)

    def _lose(self) -> None:
        """The router is gone (lock held): hold from now on and remember who recorded. Lost again
        before what was held is sent, the outage goes on (from its first loss); the recorders
        must be seen again after this loss too."""
        if not self._holding:
            self._holding, self._lost_s, self._sent = True, self.clock(), 0
            self._expected = set(self.recorders)
        self.up, self._announced = False, set()

    def check(self) -> Outage | None:
        """Look at the link once (the bus's thread, every :data:`CHECK_S`): notice an outage,
        or, with the router back, send what was held once the recorders are back (or waited
        for long enough). Returns the outage once it is over, after telling the listeners."""
        with self._lock:
            linked = self.linked()
            if not linked:
                if self.up or not self._holding:
                    self._lose()
                return None
            if not self._holding:
                return None
            now = self.clock()
            if not self.up:
                self.up, self._back_s = True, now
            waited = now - self._back_s >= self.recorders_wait_s
            recorders_back = self._expected <= self._announced
            if not (recorders_back or waited):
                return None
        self._send_held()
        with self._lock:
            if not self.linked():  # lost again while sending: the outage goes on
                self._lose()
                return None
            if self._held:
                return None
            self._holding, self.last_up_s = False, self._back_s
            outage = Outage(
                self._lost_s, self._back_s, self.clock(), self._sent, self._dropped, recorders_back
            )
            self._dropped = 0
            self.recorders -= self._expected - self._announced  # they did not come back
            listeners = list(self._listeners)
            self._lock.notify_all()
        for listener in listeners:
            listener(outage)
        return outage

    def _send_held(self) -> None:
        """Send the held publications in order, one at a time, while the router is there."""
        while True:
            with self._lock:
                if not self._held or not self.linked():
                    return
                key_expr, payload = self._held.popleft()
                self._sent += 1
            self.send(key_expr, payload)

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
        with self._lock:
            self._listeners.append(callback)

        def stop() -> None:
            with self._lock:
                if callback in self._listeners:
                    self._listeners.remove(callback)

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
        """Wait until the link is up and nothing is held (``False`` if not within ``timeout_s``)."""
        with self._lock:
            return self._lock.wait_for(lambda: self.up and not self._holding, timeout_s)

    def close(self) -> int:
        """The session closes: send what is held if the router is there; returns how many
        publications were dropped (held with no router to send them to)."""
        if self.linked():
            self._send_held()
        with self._lock:
            dropped, self._dropped = len(self._held) + self._dropped, 0
            self._held.clear()
            self._holding = False
            return dropped
