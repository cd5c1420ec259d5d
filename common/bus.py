"""The bus: the table of Zenoh keys, session options, and the two things every service does.

Keys are ``auv/<vehicle>/<service>/<topic>`` (:func:`key`); planners and the world serve
``auv/*/<service>/<topic>``, so one process serves a fleet. :class:`Bus` wraps a Zenoh session;
everything it declares is returned to the caller to own (a ``with`` or an ``ExitStack``):

- :meth:`Bus.declared` is a service's active phase: its queryables, then its liveliness token;
  on exit the token goes first (the service is no longer announced), then the queryables (no new
  query arrives), then it waits for the answers under way (drain, at most ``drain_s``).

- :meth:`Bus.serve` declares a queryable whose handler takes a decoded :class:`Message` and returns
  one. A payload that does not decode, a field a domain decoder rejects, or any exception in the
  handler becomes an ``error`` reply that names the problem: the service keeps serving. Each
  request and reply is also published on ``<key>/request`` and ``<key>/reply``, so the recorder,
  which subscribes to ``auv/**``, sees every query crossing the bus.
- :meth:`Bus.query` sends a request with one deadline and sends it again while nobody answers (a
  planner being restarted); an ``error`` reply raises :class:`RemoteError`, no answer by the
  deadline :class:`BusError`.

Sessions are clients of a router by default (the supervisor hosts it on ``tcp/127.0.0.1:7447``);
multicast scouting is off, so nothing leaves the configured endpoints.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import json
import os
import queue
import socket
import sys
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from auv_mission.common import deadlines
from auv_mission.common.link import CHECK_S, RESENT, Link, Outage, Seen
from auv_mission.common.messages import (
    B,
    Body,
    Message,
    MessageError,
    ServiceLoad,
    ServiceStatus,
    decode,
    encode,
    error_reply,
    message,
)
from auv_mission.common.replicas import Balancer, instance_name, own_key, shared_key
from auv_mission.common.validation import InputError

PREFIX = "auv"
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
SECURITY_ENV = "AUV_MISSION_SECURITY"
"""Where ``--security DIR`` is read from when the option is not given (compose sets it)."""

# The table of keys: (service, topic) -> what travels there.
QUERIES: dict[tuple[str, str], tuple[str, str]] = {
    ("world", "load"): ("world.load", "world.loaded"),
    ("world", "map"): ("empty", "world.map"),
    ("world", "currents"): ("empty", "world.currents"),
    ("world", "graph"): ("empty", "world.graph"),
    ("world", "truth"): ("empty", "world.truth"),
    ("world", "sonar"): ("sonar.ping", "sonar.contacts"),
    ("route_planner", "plan"): ("route.request", "route.reply"),
    ("path_planner", "plan"): ("path.request", "path.reply"),
    ("vehicle", "start"): ("mission.start", "mission.started"),
    ("fleet", "join"): ("fleet.join", "fleet.joined"),
    ("fleet", "route"): ("route.request", "route.reply"),
    ("fleet", "report"): ("fleet.report", "fleet.answer"),
    ("fleet", "clearance"): ("clearance.request", "clearance.reply"),
    ("fleet", "summary"): ("fleet.query", "mission.summary"),
}
"""Queryables: request type and reply type (an ``error`` reply is always possible)."""
PUBLICATIONS: dict[tuple[str, str], str] = {
    ("world", "contacts"): "sonar.contacts",
    ("vehicle", "state"): "vehicle.state",
    ("vehicle", "events"): "mission.event",
    ("vehicle", "summary"): "mission.summary",
    ("recorder", "events"): "mission.event",
}
SERVICES = ("world", "route_planner", "path_planner", "vehicle")
RETRY_PAUSE_S = 0.1
MAX_RETRY_PAUSE_S = 1.0
"""A query nobody answers is sent again after a pause growing from the first to the second."""
RECONNECT = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}
"""How a session that lost its router tries again (Zenoh's ``connect/retry``): after 0.1 s,
then at most every second, so a restarted router has its clients back within about a second."""


def key(vehicle: str, service: str, topic: str) -> str:
    """``auv/<vehicle>/<service>/<topic>`` (``vehicle="*"``: what a server declares)."""
    if (service, topic) not in QUERIES and (service, topic) not in PUBLICATIONS:
        raise KeyError(f"no key {service}/{topic} in the table")
    return f"{PREFIX}/{vehicle}/{service}/{topic}"


def alive_key(service: str, instance: str = "*") -> str:
    """The liveliness token of a running service process."""
    return f"{PREFIX}/@alive/{service}/{instance}"


def member_key(vehicle: str, instance: str = "*") -> str:
    """The liveliness token of the process flying ``vehicle`` of a fleet (``instance``: which
    process): the fleet service counts the vehicle lost when it has been gone a while."""
    return f"{PREFIX}/@fleet/{vehicle}/{instance}"


def load_key(service: str, instance: str = "*") -> str:
    """Where a service instance puts its load (:class:`ServiceLoad`, :mod:`replicas`)."""
    return f"{PREFIX}/@load/{service}/{instance}"


def status_key(service: str = "*", instance: str = "*") -> str:
    """Where a service instance answers what it is and how it fares (:class:`ServiceStatus`)."""
    return f"{PREFIX}/@status/{service}/{instance}"


class BusError(RuntimeError):
    """No usable answer from the bus (nobody serves the key, or it timed out)."""


class RemoteError(RuntimeError):
    """The service answered with an ``error`` reply."""

    def __init__(self, key_expr: str, body: Body) -> None:
        super().__init__(f"{key_expr}: {body.get('error', body)}")
        self.body = body


@dataclass(frozen=True)
class BusOptions:
    """Where a session connects or listens; the same options for every service.

    ``security``: a folder of ``auv-mission security init`` (docs/security.md); the session then
    starts from the config of its ``role`` there, ``<security>/<role>.json5`` (credentials, and
    TLS if the folder has it), and ``connect``/``listen``, when given, replace that file's
    endpoints. Gossip scouting is then off as well as multicast: peers that found each other would
    talk past the router's checks."""

    mode: str = "client"
    connect: tuple[str, ...] = (DEFAULT_ROUTER,)
    listen: tuple[str, ...] = ()
    vehicle: str = "auv1"
    security: str = ""
    role: str = ""
    patience_s: float | None = None
    """How long to try to reach the router before giving up (:class:`BusError`); ``None``: as
    long as it takes (a service waits for its router). A router that refuses the credentials
    looks the same as none: a one-shot command gives itself this long."""

    def config(self) -> zenoh.Config:
        """The Zenoh configuration (multicast scouting off, patient connect, no shared memory)."""
        if self.security:
            path = role_config(self.security, self.role)
            try:
                cfg = zenoh.Config.from_file(str(path))
            except Exception as exc:  # zenoh raises its own error for a missing or broken file
                raise InputError("--security", self.security, f"{path}: {exc}") from None
            cfg.insert_json5("scouting/gossip/enabled", "false")
        else:
            cfg = zenoh.Config()
            cfg.insert_json5("mode", json.dumps(self.mode))
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("scouting/delay", "0")
        cfg.insert_json5("transport/shared_memory/enabled", "false")
        if self.connect:
            cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.connect or (self.security and self.mode == "client"):
            timeout_ms = -1 if self.patience_s is None else int(1000 * self.patience_s)
            cfg.insert_json5("connect/timeout_ms", str(timeout_ms))
            cfg.insert_json5("connect/exit_on_failure", "false" if timeout_ms < 0 else "true")
            cfg.insert_json5("connect/retry", json.dumps(RECONNECT))
        if self.listen:
            cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        return cfg


def security_file(folder: str | os.PathLike[str], role: str) -> Path:
    """The session config of ``role`` in a security folder (``router``: the router's)."""
    return Path(folder) / f"{role}.json5"


def role_config(folder: str | os.PathLike[str], role: str, by_role: bool = False) -> Path:
    """:func:`security_file`, or an :class:`InputError` saying how to make it when the folder has
    none: naming ``--role`` (``by_role``: the role was chosen) or else ``--security``."""
    path = security_file(folder, role)
    if not path.is_file():
        hint = "security init" + (
            " --with-replay" if role == "replay" else " --vehicles ..." if role.startswith("vehicle-") else ""
        )
        field, value = ("--role", role) if by_role else ("--security", str(folder))
        raise InputError(field, value, f"has no credentials of the role {role}: no {path} ({hint} makes it)")
    return path


def endpoints_in(folder: str | os.PathLike[str], role: str) -> list[str]:
    """The endpoints a security folder's config of ``role`` connects to (the router's: listens
    on), as Zenoh reads the file; ``[]`` if it names none. :class:`InputError` for a file that is
    missing or that Zenoh cannot read."""
    path = role_config(folder, role)
    try:
        config = zenoh.Config.from_file(str(path))
        endpoints = json.loads(
            config.get_json("listen/endpoints" if role == "router" else "connect/endpoints")
        )
    except Exception as exc:  # zenoh raises its own error for a broken file
        raise InputError("--security", str(folder), f"{path}: {exc}") from None
    return [str(e) for e in endpoints or []]


def _decoded_or_none(payload: bytes) -> Message | None:
    """The request, to answer it by its id, or ``None`` if it does not decode."""
    try:
        return decode(payload)
    except MessageError:
        return None


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """The shared Zenoh options of every ``auv-mission`` command that opens a session."""
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to connect to (repeatable; default {DEFAULT_ROUTER}, or $AUV_ZENOH_CONNECT)",
    )
    parser.add_argument("--listen", action="append", metavar="ENDPOINT", help="Zenoh endpoint to listen on")
    parser.add_argument("--mode", choices=("client", "peer", "router"), default="client")
    parser.add_argument("--vehicle", default="auv1", help="the vehicle's name in the keys (default auv1)")
    security_option(parser)
    parser.add_argument("--role", help="under --security: whose credentials (default: the service's own)")


def security_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--security",
        metavar="DIR",
        help=(
            f"authenticate with the credentials of DIR (auv-mission security init; default ${SECURITY_ENV}): "
            "docs/security.md"
        ),
    )


def security_from_args(args: argparse.Namespace) -> str:
    """The security folder of ``--security`` or ``$AUV_MISSION_SECURITY`` (``""``: none);
    :class:`InputError` if it is not a folder."""
    folder = getattr(args, "security", None) or os.environ.get(SECURITY_ENV, "")
    if folder and not Path(folder).is_dir():
        raise InputError(
            "--security", folder, "is not a folder (make one with: auv-mission security init DIR)"
        )
    return str(folder)


def options_from_args(args: argparse.Namespace, role: str = "operator") -> BusOptions:
    """The options of a command's session; under ``--security`` with the credentials of
    ``--role`` (or ``role``), and, without ``--connect``, that role's endpoints."""
    security = security_from_args(args)
    given = args.connect or [e for e in os.environ.get("AUV_ZENOH_CONNECT", "").split(",") if e]
    connect = given if given or security else [DEFAULT_ROUTER]
    if args.vehicle in ("", "*", "**") or "/" in args.vehicle:
        raise InputError("--vehicle", args.vehicle, "must be a plain name (no '/', not a wildcard)")
    role = getattr(args, "role", None) or role
    if security:
        role_config(security, role, by_role=True)
    return BusOptions(
        args.mode, tuple(c for c in connect if c), tuple(args.listen or ()), args.vehicle, security, role
    )


Handler = Callable[[Message, str], Message]
"""``handler(request, key)``: ``key`` is the concrete key queried (its second chunk names the vehicle)."""
Handlers = dict[str, tuple[Handler, tuple[str, ...]]]
"""A service's handlers by topic, each with the request types it accepts."""


DRAIN_S = 10.0
"""How long a stopping service waits for the answers under way before it closes its session."""


@dataclass
class ServiceStats:
    """What a service instance has served (its :class:`ServiceStatus`)."""

    service: str
    instance: str
    config: dict[str, Any]
    started: float = field(default_factory=time.monotonic)
    requests: int = 0
    errors: int = 0
    cpu_s: float = 0.0
    lock: threading.Lock = field(default_factory=threading.Lock)

    def count(self, answer: Message, cpu_s: float) -> None:
        with self.lock:
            self.requests += 1
            self.errors += answer.type == "error"
            self.cpu_s += cpu_s

    def status(self, in_flight: int) -> ServiceStatus:
        with self.lock:
            return ServiceStatus(
                service=self.service,
                instance=self.instance,
                version=importlib.metadata.version("auv-mission"),
                host=socket.gethostname(),
                pid=os.getpid(),
                uptime_s=time.monotonic() - self.started,
                requests=self.requests,
                errors=self.errors,
                in_flight=in_flight,
                cpu_s_mean=self.cpu_s / self.requests if self.requests else 0.0,
                config=self.config,
            )


class Serving:
    """The queryables of one key (the shared key and, given an instance, its own) and the thread
    that answers what they receive, in order: leaving it undeclares them; the thread answers what
    was queued, then ends."""

    def __init__(self, queryables: list[Any], work: queue.SimpleQueue[Any]) -> None:
        self.queryables, self.work = queryables, work

    def __enter__(self) -> Serving:
        return self

    def __exit__(self, *exc: object) -> None:
        self.undeclare()

    def undeclare(self) -> None:
        for queryable in self.queryables:
            with contextlib.suppress(Exception):  # the session may be closing already
                queryable.undeclare()
        self.queryables = []
        self.work.put(None)


@dataclass
class Bus:
    """A Zenoh session with the project's conventions (module docstring); close it with ``with``."""

    options: BusOptions = field(default_factory=BusOptions)
    session: Any = None
    _publishers: dict[str, Any] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _in_flight: int = 0
    _idle: threading.Condition = field(default_factory=threading.Condition)
    _stats: ServiceStats | None = None
    """The service this session serves (:meth:`declared`), if any."""
    _balancer: Balancer = field(default_factory=Balancer)
    _watchers: list[Any] = field(default_factory=list)
    """The liveliness and load subscribers behind :attr:`_balancer` (declared at the first query)."""
    _watch_lock: threading.Lock = field(default_factory=threading.Lock)
    link: Link | None = None
    """A client session's link to its router (:mod:`auv_mission.common.link`): publications
    made while the router is gone are held and sent once it is back; ``None`` for a router or
    peer session, or a session given from outside."""
    _link_stop: threading.Event = field(default_factory=threading.Event)
    _link_thread: threading.Thread | None = None
    _link_watch: Any = None
    _pending: dict[int, Any] = field(default_factory=dict)
    """The cancellation tokens of the queries under way: the router gone, their answers are
    gone too, and each is sent again once it is back."""

    def __post_init__(self) -> None:
        if self.session is None:
            try:
                self.session = zenoh.open(self.options.config())
            except zenoh.ZError as exc:
                raise BusError(self._refused(exc)) from None
            if self.options.mode == "client":
                self._follow_link()

    def _follow_link(self) -> None:
        """Watch the router (:class:`Link`): a thread asks every :data:`CHECK_S` whether the
        session has one, and a liveliness subscriber follows the recorders it waits for."""
        link = Link(self._has_router, self._put)
        link.listen_lost(self._cancel_queries)

        def on_recorder(sample: zenoh.Sample) -> None:
            link.recorder(str(sample.key_expr).split("/")[-1], sample.kind == zenoh.SampleKind.PUT)

        def watch() -> None:
            while not self._link_stop.wait(CHECK_S):
                try:
                    link.check()
                except Exception:  # a listener's fault must not end the watch
                    traceback.print_exc(file=sys.stderr)

        recorders = self.session.liveliness().declare_subscriber(
            alive_key("recorder"), on_recorder, history=True
        )
        self.link, self._link_watch = link, recorders
        self._link_thread = threading.Thread(target=watch, name="bus-link", daemon=True)
        self._link_thread.start()

    def _cancel_queries(self) -> None:
        with self._lock:
            tokens = list(self._pending.values())
        for token in tokens:
            with contextlib.suppress(Exception):
                token.cancel()

    def _has_router(self) -> bool:
        try:
            return bool(list(self.session.info.routers_zid()))
        except Exception:  # the session is closing
            return False

    def linked(self) -> bool:
        """Whether the session reaches its router now (always, for a router or a peer)."""
        return self.link is None or (self.link.up and self._has_router())

    def on_outage(self, callback: Callable[[Outage], None]) -> Callable[[], None]:
        """Call ``callback(outage)`` after each time the router was gone (:class:`Outage`: how
        long, what was held), once what was held meanwhile is sent; returns the function that
        stops it. Nothing is called for a session without a :attr:`link`."""
        return self.link.listen(callback) if self.link is not None else (lambda: None)

    def outage_since(self, since_s: float) -> bool:
        """Whether the router was gone at any moment since the monotonic time ``since_s``."""
        return self.link is not None and self.link.outage_since(since_s)

    def _refused(self, exc: Exception) -> str:
        """Why the session did not open, for a person: where it listens or connects, as whom."""
        o = self.options
        if not o.connect:
            return f"no session listening on {', '.join(o.listen) or 'nothing'}: {exc}"
        who, hint = "", ""
        if o.security:
            who, hint = f" as {o.role}", " (is the router up, and does it know these credentials?)"
        return f"no session{who} with {', '.join(o.connect)}: {exc}{hint}"

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Send what is held if the router is there, undeclare the publishers and close the
        session (idempotent)."""
        self._link_stop.set()
        if self._link_thread is not None and self._link_thread is not threading.current_thread():
            self._link_thread.join()
        self._link_thread = None
        if self.link is not None and (dropped := self.link.close()):
            print(f"bus: closed with no router: {dropped} publications not sent", file=sys.stderr)
        with self._lock:
            publishers, self._publishers = list(self._publishers.values()), {}
            watchers, self._watchers = self._watchers, []
            watchers += [self._link_watch] if self._link_watch is not None else []
            self._link_watch = None
        for publisher in [*publishers, *watchers]:
            with contextlib.suppress(Exception):  # the session may be closing already
                publisher.undeclare()
        if self.session is not None and not self.session.is_closed():
            self.session.close()

    @contextlib.contextmanager
    def declared(
        self,
        service: str,
        handlers: Handlers,
        drain_s: float = DRAIN_S,
        exclusive: bool = False,
        config: dict[str, Any] | None = None,
        vehicle: str = "*",
    ) -> Iterator[None]:
        """A service's active phase (module docstring): ``auv/*/<service>/<topic>`` served by each
        handler, on the shared key and on this instance's own (:mod:`replicas`), its load put
        whenever it changes, its status answered, and the service announced; undeclared and
        drained on exit. ``config``: what the status shows of its configuration; ``vehicle``:
        serve only ``auv/<vehicle>/<service>/<topic>`` (one vehicle process per vehicle).

        ``exclusive``: a service that holds state (the world, the vehicle) refuses to start, with a
        :class:`BusError` naming the other, while another process of it is announced on the bus:
        two would answer the same queries from different states.
        """
        if vehicle != "*":
            if exclusive and list(self.session.liveliness().get(member_key(vehicle), timeout=1.0)):
                raise BusError(f"{service}: another process serves vehicle {vehicle} on this bus already")
        elif exclusive and (others := sorted(n for n in self.instances() if n.partition("/")[0] == service)):
            raise BusError(f"{service}: another process serves this bus already ({', '.join(others)})")
        instance = instance_name(service if vehicle == "*" else f"{service}-{vehicle}")
        shown = {"bus": {"mode": self.options.mode, "connect": list(self.options.connect)}, **(config or {})}
        self._stats = ServiceStats(service, instance, shown)
        with contextlib.ExitStack() as active:
            for topic, (handler, expect) in handlers.items():
                active.enter_context(self.serve(key(vehicle, service, topic), handler, expect, instance))
            active.enter_context(self.session.declare_queryable(status_key(service, instance), self._status))
            active.enter_context(self.announce(service, instance))
            if vehicle != "*":
                active.enter_context(self.session.liveliness().declare_token(member_key(vehicle, instance)))
            yield
        if not self.drain(drain_s):
            print(f"{service}: answers still under way after {drain_s:g} s; closing", file=sys.stderr)

    @property
    def instance(self) -> str:
        """This session's service instance (``""`` before :meth:`declared`)."""
        return self._stats.instance if self._stats is not None else ""

    def drain(self, timeout_s: float) -> bool:
        """Wait until no handler of this session runs; ``False`` if some still do after ``timeout_s``."""
        with self._idle:
            return self._idle.wait_for(lambda: self._in_flight == 0, timeout_s)

    def _publisher(self, key_expr: str) -> Any:
        """The publisher of ``key_expr``, declared on first use (congestion control BLOCK)."""
        with self._lock:
            publisher = self._publishers.get(key_expr)
            if publisher is None:
                publisher = self.session.declare_publisher(
                    key_expr, congestion_control=zenoh.CongestionControl.BLOCK
                )
                self._publishers[key_expr] = publisher
        return publisher

    def publish_bytes(self, key_expr: str, payload: bytes) -> None:
        """Put ``payload`` on ``key_expr``; held while the router is gone (:attr:`link`)."""
        if self.link is not None:
            self.link.publish(key_expr, payload)
        else:
            self._put(key_expr, payload)

    def _put(self, key_expr: str, payload: bytes, resent: bool = False) -> None:
        self._publisher(key_expr).put(payload, attachment=RESENT if resent else None)

    def subscribed(self, key_expr: str | list[str], timeout_s: float) -> bool:
        """Wait until some subscriber matches ``key_expr`` (each of a list: their publishers all
        declared first, then waited for together; ``False`` if not within ``timeout_s``). A
        publisher's first puts are dropped while its session does not yet know who listens (the
        router answers a new publisher's interest in its key after a while)."""
        publishers = [self._publisher(k) for k in ([key_expr] if isinstance(key_expr, str) else key_expr)]
        deadline = time.monotonic() + timeout_s
        while not all(p.matching_status.matching for p in publishers):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def publish(self, key_expr: str, message: Message) -> None:
        self.publish_bytes(key_expr, encode(message))

    def subscribe(self, key_expr: str, callback: Callable[[str, bytes], None]) -> Any:
        """Call ``callback(key, payload)`` for every publication on ``key_expr``, once: a copy a
        publisher sent again after a router outage is passed on only if the first never came
        (:class:`auv_mission.common.link.Seen`); returns the subscriber (a context manager:
        leaving it undeclares the subscription)."""
        seen = Seen()

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                where, payload = str(sample.key_expr), sample.payload.to_bytes()
                resent = sample.attachment is not None and sample.attachment.to_bytes() == RESENT
                if seen.fresh(where, payload, resent):
                    callback(where, payload)
            except Exception:  # a bad sample must not kill the session's callback thread
                traceback.print_exc(file=sys.stderr)

        return self.session.declare_subscriber(key_expr, on_sample)

    def announce(self, service: str, instance: str | None = None) -> Any:
        """Declare this process alive: a liveliness token the supervisor watches, returned (a
        context manager: leaving it undeclares the token)."""
        return self.session.liveliness().declare_token(alive_key(service, instance or instance_name(service)))

    def alive(self, timeout_s: float = 1.0) -> set[str]:
        """The services (and the recorder) that have a live process: their liveliness tokens."""
        return {name.partition("/")[0] for name in self.instances(timeout_s)}

    def instances(self, timeout_s: float = 1.0) -> set[str]:
        """Every live process as ``<service>/<instance>`` (``vehicle/vehicle-4242``)."""
        replies = self.session.liveliness().get(alive_key("*"), timeout=timeout_s)
        return {"/".join(str(r.ok.key_expr).split("/")[2:4]) for r in replies if r.ok is not None}

    def statuses(self, timeout_s: float = 2.0) -> list[ServiceStatus]:
        """Every live service instance's status (:class:`ServiceStatus`), by service and instance;
        an instance that answers nothing decodable is left out."""
        out = []
        replies = self.session.get(
            status_key(),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=timeout_s,
        )
        for reply in replies:
            if reply.ok is None:
                continue
            with contextlib.suppress(MessageError):
                out.append(decode(reply.ok.payload.to_bytes(), (ServiceStatus.TYPE,)).of(ServiceStatus))
        return sorted(out, key=lambda s: (s.service, s.instance))

    def wait_for(self, names: set[str] | dict[str, int], timeout_s: float = 60.0) -> None:
        """Block until each of ``names`` is alive (a dict: with at least that many instances);
        ``TimeoutError`` names the missing ones."""
        wanted = names if isinstance(names, dict) else dict.fromkeys(names, 1)
        deadline = time.monotonic() + timeout_s
        while True:
            counts = Counter(name.partition("/")[0] for name in self.instances())
            missing = sorted(n for n, k in wanted.items() if counts[n] < k)
            if not missing:
                return
            if time.monotonic() > deadline:
                raise TimeoutError(f"services not up after {timeout_s:g} s: {', '.join(missing)}")
            time.sleep(0.1)

    def serve(
        self, key_expr: str, handler: Handler, expect: tuple[str, ...] = (), instance: str | None = None
    ) -> Serving:
        """Answer queries on ``key_expr`` (and, given ``instance``, on its own key) with
        ``handler`` (module docstring), one after another in the order they came; returns the
        :class:`Serving` (a context manager: leaving it undeclares the queryables)."""
        work: queue.SimpleQueue[Any] = queue.SimpleQueue()

        def on_query(query: zenoh.Query) -> None:
            with self._idle:
                self._in_flight += 1
            self._put_load()
            arrived = deadlines.now_s()  # the clock the deadlines are read on
            work.put((query, deadlines.deadline_from(arrived, query.parameters.get(deadlines.PARAMETER))))

        def answer_in_turn() -> None:
            while (item := work.get()) is not None:
                query, deadline = item
                try:
                    with deadlines.answering(deadline):
                        self._answer_query(query, handler, expect)
                finally:
                    with contextlib.suppress(Exception):
                        query.drop()  # the query is final: its client stops waiting
                    with self._idle:
                        self._in_flight -= 1
                        self._idle.notify_all()
                    self._put_load()

        threading.Thread(target=answer_in_turn, name=f"serve {key_expr}", daemon=True).start()
        keys = [key_expr] if instance is None else [key_expr, own_key(key_expr, instance)]
        return Serving([self.session.declare_queryable(k, on_query) for k in keys], work)

    def _put_load(self) -> None:
        if self._stats is None:
            return
        with self._idle:
            requests = self._in_flight
        try:
            where = load_key(self._stats.service, self._stats.instance)
            # Straight out, never held nor sent again after an outage: a load is superseded by
            # the next one, and an old one would mislead the balancers.
            self._put(where, encode(message(ServiceLoad(requests=requests))))
        except Exception:
            traceback.print_exc(file=sys.stderr)

    def _status(self, query: zenoh.Query) -> None:
        if self._stats is None:
            return
        with self._idle:
            in_flight = self._in_flight
        with contextlib.suppress(Exception):
            query.reply(query.key_expr, encode(message(self._stats.status(in_flight))))

    def _answer_query(self, query: zenoh.Query, handler: Handler, expect: tuple[str, ...]) -> None:
        """Answer one query; each step's failure is logged and the next still runs. A query
        whose deadline passed while it waited is answered with an error, without work."""
        request = query.payload.to_bytes() if query.payload is not None else b""
        concrete = shared_key(str(query.key_expr))  # where the recorder sees it
        try:
            self.publish_bytes(f"{concrete}/request", request)
        except Exception:
            traceback.print_exc(file=sys.stderr)
        cpu_started = time.thread_time()
        left = deadlines.remaining_s()
        if left is not None and left <= 0.0:
            problem = f"the deadline passed {-left:.2f} s before the request could be started (it queued)"
            answer = error_reply(
                _decoded_or_none(request),
                problem,
                deadlines.PARAMETER,
                query.parameters.get(deadlines.PARAMETER),
            )
        else:
            answer = self.answer(request, handler, expect, concrete)
        if self._stats is not None:
            self._stats.count(answer, time.thread_time() - cpu_started)
        payload = encode(answer)
        try:
            query.reply(query.key_expr, payload)
        except Exception:
            traceback.print_exc(file=sys.stderr)
        try:
            self.publish_bytes(f"{concrete}/reply", payload)
        except Exception:
            traceback.print_exc(file=sys.stderr)

    def answer(
        self, payload: bytes, handler: Handler, expect: tuple[str, ...] = (), key_expr: str = ""
    ) -> Message:
        """The reply to one request payload: never raises (module docstring)."""
        request: Message | None = None
        try:
            request = decode(payload, expect)
            return handler(request, key_expr)
        except (MessageError, InputError) as exc:
            return error_reply(request, str(exc), exc.field, exc.value)
        except Exception as exc:
            traceback.print_exc(file=sys.stderr)
            return error_reply(request, f"internal error: {type(exc).__name__}: {exc}")

    def query(
        self,
        key_expr: str,
        message: Message,
        timeout_s: float = 30.0,
        expect: tuple[str, ...] = (),
    ) -> Message:
        """Send ``message`` to ``key_expr`` and return the decoded reply (module docstring).

        ``timeout_s`` is the one deadline of the whole query. A service's query goes to one of
        its live instances, the least loaded (:mod:`replicas`); one that gives no answer before
        the deadline (it died mid-request) is passed over and the query goes to the next at once.
        While nobody answers (no service declared yet, or one being restarted: Zenoh then returns
        at once with no reply) the request is sent again after a pause that grows from 0.1 s to
        1 s; each attempt waits only for what is left of the deadline. An attempt under way when
        the router dies is cut short (its answer died with the router) and sent again as soon as
        the router is back. :class:`BusError` when the deadline passes without an answer.
        """
        payload = encode(message)
        deadline = time.monotonic() + timeout_s
        parts = key_expr.split("/")
        service = parts[2] if len(parts) == 4 and parts[0] == PREFIX and parts[2] in SERVICES else None
        if service is not None:
            self._watch()
        last, attempts, pause = "no service answered", 0, RETRY_PAUSE_S
        while (left := deadline - time.monotonic()) > 0.0:
            attempts += 1
            if self.link is not None and not self.linked():
                last = "no router"
                self.link.wait_up(left)  # nothing can answer before it is back
                continue
            instance = self._balancer.choose(service) if service is not None else None
            answered, token = False, zenoh.CancellationToken()
            with self._lock:
                self._pending[id(token)] = token
            try:
                target = own_key(key_expr, instance) if instance is not None else key_expr
                selector = f"{target}?{deadlines.PARAMETER}={left:.3f}"  # the deadline it has
                replies = self.session.get(selector, payload=payload, timeout=left, cancellation_token=token)
                for reply in replies:
                    if reply.ok is None:
                        last = f"error reply: {reply.err.payload.to_string()}"
                        continue
                    answered = True
                    answer = decode(reply.ok.payload.to_bytes())
                    if answer.type == "error":
                        raise RemoteError(key_expr, answer.body)
                    if expect and answer.type not in expect:
                        raise BusError(f"{key_expr}: expected {' or '.join(expect)}, got {answer.type}")
                    return answer
            finally:
                with self._lock:
                    self._pending.pop(id(token), None)
                if instance is not None:
                    timed_out = time.monotonic() >= deadline - 1e-3
                    self._balancer.done(instance, answered or timed_out or token.is_cancelled)
            if token.is_cancelled:  # the router went with the answer: ask again once it is back
                last = "the router was gone"
                continue
            if instance is not None:
                last = f"{instance} gave no answer"
                continue  # passed over: the next instance, or the shared key, at once
            time.sleep(max(min(pause, deadline - time.monotonic()), 0.0))
            pause = min(2.0 * pause, MAX_RETRY_PAUSE_S)
        raise BusError(f"{key_expr}: {last} within {timeout_s:g} s ({attempts} attempts)")

    def _watch(self) -> None:
        """Follow the services' instances and loads for :attr:`_balancer` (once per session):
        the live instances asked once, then kept up to date by liveliness and load samples."""
        with self._watch_lock:  # the first query seeds it; those beside it wait for that
            if self._watchers:
                return

            def on_alive(sample: zenoh.Sample) -> None:
                parts = str(sample.key_expr).split("/")
                if len(parts) == 4:
                    self._balancer.alive(parts[2], parts[3], sample.kind == zenoh.SampleKind.PUT)

            def on_load(sample: zenoh.Sample) -> None:
                with contextlib.suppress(Exception):  # a bad sample is no load
                    load = decode(sample.payload.to_bytes(), (ServiceLoad.TYPE,)).of(ServiceLoad)
                    self._balancer.loaded(str(sample.key_expr).split("/")[3], load.requests)

            watchers = [
                self.session.liveliness().declare_subscriber(alive_key("*"), on_alive),
                self.session.declare_subscriber(load_key("*"), on_load),
            ]
            for name in self.instances():
                service, _, instance = name.partition("/")
                self._balancer.alive(service, instance, True)
            with self._lock:
                self._watchers = watchers

    def ask(
        self,
        key_expr: str,
        request: Body,
        reply: type[B],
        time_s: float | None = None,
        timeout_s: float = 30.0,
    ) -> B:
        """:meth:`query` with typed bodies: ``request`` sent at mission time ``time_s``, the reply
        returned as ``reply`` (another type of reply is a :class:`BusError`)."""
        answer = self.query(key_expr, message(request, time_s), timeout_s, (reply.TYPE,))
        return answer.of(reply)
