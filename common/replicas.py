"""Which instance of a service answers a query: least outstanding requests over the live ones.

Every service instance serves its keys twice: on the shared key (``auv/*/<service>/<topic>``,
what any client or a third-party replacement uses) and on its own key (the shared key with
``/~<instance>`` after it: one chunk more, which the shared key's wildcard does not match, so a
query there reaches that instance alone; not a verbatim ``@`` chunk, which no access-control rule
could cover: :mod:`auv_mission.common.security`). Each instance announces itself with a liveliness token
(``auv/@alive/<service>/<instance>``) and puts its load, the requests it holds (queued and under
way), on ``auv/@load/<service>/<instance>`` whenever that changes.

A client sends each query to one instance: the live one with the fewest outstanding requests,
counting both the load it last published and what this client has sent it and not had answered
(the larger of the two: the published figure lags by a round trip), ties broken in turn. An
instance that gives no answer (it died mid-request, or it is a replacement that serves only the
shared key) is passed over from then on and the query goes to the next one within its deadline;
with no instance left that serves its own key, the shared key is queried as before.

:class:`Balancer` is that choice, pure (the bus feeds it the liveliness and load samples).
"""

from __future__ import annotations

import itertools
import os
import socket
import threading
from dataclasses import dataclass, field

INSTANCE_CHUNK = "~"
"""The first character of the chunk that names an instance in its own key."""


_named: dict[str, int] = {}
_named_lock = threading.Lock()


def _safe_host(host: str | None) -> str:
    """The host's name as it appears in instance names (this machine's by default)."""
    host = host if host is not None else socket.gethostname()
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in host) or "host"


def instance_name(service: str, host: str | None = None, pid: int | None = None) -> str:
    """``<service>-<host>-<pid>``: unique across machines (the host's name, made key-safe); a
    second instance of the same service in one process (tests) gets ``.2`` after it, and so on."""
    name = f"{service}-{_safe_host(host)}-{os.getpid() if pid is None else pid}"
    with _named_lock:
        _named[name] = _named.get(name, 0) + 1
        return name if _named[name] == 1 else f"{name}.{_named[name]}"


def instance_pid(instance: str, host: str | None = None) -> int | None:
    """The process id in an :func:`instance_name` when that instance runs on ``host`` (this
    machine by default), else ``None``: what lets a supervisor know its own children among the
    instances on the bus."""
    head, dot, tail = instance.rpartition(".")
    name = head if dot and tail.isdigit() else instance
    rest, dash, pid = name.rpartition("-")
    if not dash or not pid.isdigit() or not rest.endswith(f"-{_safe_host(host)}"):
        return None
    return int(pid)


def own_key(key_expr: str, instance: str) -> str:
    """The key on which ``instance`` alone answers what ``key_expr`` asks."""
    return f"{key_expr}/{INSTANCE_CHUNK}{instance}"


def shared_key(key_expr: str) -> str:
    """``key_expr`` without a trailing instance chunk (the key a query was meant for)."""
    head, _, last = key_expr.rpartition("/")
    return head if head and last.startswith(INSTANCE_CHUNK) else key_expr


@dataclass
class Balancer:
    """The instances of the services one client queries, and the choice among them (module
    docstring). Thread-safe: liveliness and load callbacks and the querying threads share it."""

    live: dict[str, set[str]] = field(default_factory=dict)
    """Live instances per service (from liveliness)."""
    load: dict[str, int] = field(default_factory=dict)
    """Each instance's last published load."""
    outstanding: dict[str, int] = field(default_factory=dict)
    """What this client has sent each instance and not had answered."""
    passed_over: set[str] = field(default_factory=set)
    """Instances that gave no answer on their own key: not chosen again."""
    _turn: itertools.count[int] = field(default_factory=itertools.count)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def alive(self, service: str, instance: str, present: bool) -> None:
        """A liveliness sample: ``instance`` of ``service`` came up (or went, ``present`` false).
        One that announces itself again (its link was cut, or the router restarted) is no longer
        passed over: the query it missed was the link's, not its own."""
        with self._lock:
            instances = self.live.setdefault(service, set())
            if present:
                instances.add(instance)
                self.passed_over.discard(instance)
            else:
                instances.discard(instance)
                self.load.pop(instance, None)

    def loaded(self, instance: str, requests: int) -> None:
        """A load sample: ``instance`` holds ``requests`` requests."""
        with self._lock:
            self.load[instance] = max(int(requests), 0)

    def choose(self, service: str) -> str | None:
        """The instance to send the next query for ``service`` to, counted as outstanding until
        :meth:`done`; ``None`` when no live instance serves its own key (query the shared key)."""
        with self._lock:
            candidates = sorted(self.live.get(service, set()) - self.passed_over)
            if not candidates:
                return None
            turn = next(self._turn)
            scores = [max(self.load.get(c, 0), self.outstanding.get(c, 0)) for c in candidates]
            best = min(scores)
            ties = [c for c, s in zip(candidates, scores, strict=True) if s == best]
            chosen = ties[turn % len(ties)]
            self.outstanding[chosen] = self.outstanding.get(chosen, 0) + 1
            return chosen

    def done(self, instance: str, answered: bool) -> None:
        """The query sent to ``instance`` ended; with no answer the instance is passed over."""
        with self._lock:
            self.outstanding[instance] = max(self.outstanding.get(instance, 0) - 1, 0)
            if not answered:
                self.passed_over.add(instance)
