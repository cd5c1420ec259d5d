"""The local supervisor (``auv-mission up``/``down``, used by ``run``) and the service processes.

:class:`Supervisor` hosts the Zenoh router itself (a Python session in router mode: nothing else to
install), starts each service as a child process ``python -m auv_mission serve NAME --connect
ENDPOINT`` (or any other command that answers the same keys in its place, e.g. the planner of
``examples/straight_planner/``; and, when asked, the recorder), watches them (a child that exits is
started again after a back-off that doubles while it keeps crashing; the services' liveliness
tokens say when they are up), writes each child's output to ``LOG_DIR/<name>.log`` (always: by
default under the user's state folder, :func:`default_log_dir`) and stops them all on
:meth:`stop`: SIGTERM, then SIGKILL after a grace period. It only starts and watches processes:
what a child does is its own ``main`` (``auv-mission serve NAME``: the service's ``service.py``).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from auv_mission.common.bus import SERVICES, Bus, BusOptions, role_config
from auv_mission.common.replicas import instance_pid
from auv_mission.common.security import role_of
from auv_mission.common.validation import InputError

GRACE_S = 5.0
WATCHER_ROLE = "observer"
"""Whose credentials the supervisor's own session takes under security: it only watches tokens."""
STATEFUL = ("world", "vehicle")
"""Services that hold state: one process each on a bus (they refuse a second)."""
THREAD_DEFAULTS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
"""Each child's numeric libraries run on one thread unless the environment says otherwise: a
service answers one request at a time and scales by processes (replicas), and idle BLAS threads
spinning beside it tripled the path planner's CPU time per plan (benchmarks/path.py)."""
SUPERVISOR_ENV = "AUV_MISSION_SUPERVISOR_PID"
"""Set in each child's environment: the pid of the supervisor that started it."""
ORPHAN_CHECK_S = 0.5
ORPHAN_GRACE_S = 10.0
"""A child whose supervisor is gone has this long to stop on its own before it is ended."""
RESTARTS_ENV = "AUV_MISSION_RESTARTS"
"""Set in each child's environment: how many times the supervisor has started it again."""
RESTART_FIRST_S = 0.5
RESTART_MAX_S = 30.0
STABLE_S = 30.0
"""A child that ran this long before it exited is restarted after :data:`RESTART_FIRST_S` again."""
QUICK_RESTART_FIRST_S = 0.05
"""The first back-off of the recorder and the router: what passes on the bus while the recorder
is down is lost to the recording (the services' queries wait out a planner's restart; nothing
waits for the recorder), and while the router is down nothing moves at all."""
WATCH_S = 0.05
"""How often the watcher looks for a child that exited."""
LOG_MAX_BYTES = 10 * 2**20
LOG_KEEP = 3
LOG_CHECK_S = 1.0
"""A child's log is rotated when it passes :data:`LOG_MAX_BYTES` (looked at every
:data:`LOG_CHECK_S`): ``NAME.log`` goes to ``NAME.log.1`` (and ``.1`` to ``.2``, ... up to
:data:`LOG_KEEP`; the oldest is dropped), so a day of missions keeps at most
``(LOG_KEEP + 1) * LOG_MAX_BYTES`` per child."""


def rotate(log: Path, max_bytes: int = LOG_MAX_BYTES, keep: int = LOG_KEEP) -> bool:
    """Rotate ``log`` if it holds more than ``max_bytes`` (:data:`LOG_MAX_BYTES`): copied to
    ``.1`` (the older ones moved up, the one past ``keep`` dropped), then cut to nothing in place
    (logrotate's ``copytruncate``): the child writes on through the descriptor it has, which is
    open for appending, so its next line lands at the start of the emptied file. Whether it did."""
    try:
        if log.stat().st_size <= max_bytes:
            return False
        for n in range(keep - 1, 0, -1):
            older = log.with_name(f"{log.name}.{n}")
            if older.exists():
                older.replace(log.with_name(f"{log.name}.{n + 1}"))
        shutil.copyfile(log, log.with_name(f"{log.name}.1"))
        os.truncate(log, 0)
    except OSError as exc:  # a full disk: try again at the next look
        print(f"supervisor: could not rotate {log}: {exc}", file=sys.stderr)
        return False
    return True


def runtime_dir() -> Path:
    """Where the supervisor keeps its pid file (per user)."""
    base = os.environ.get("XDG_RUNTIME_DIR") or tempfile.gettempdir()
    path = Path(base) / f"auv-mission-{os.getuid()}"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _safe(endpoint: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in endpoint)


def default_log_dir(endpoint: str) -> Path:
    """``$XDG_STATE_HOME/auv-mission/logs/<endpoint>`` (``~/.local/state`` when unset)."""
    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "auv-mission" / "logs" / _safe(endpoint)


FREE_PORTS = (20000, 32000)
"""Where :func:`free_endpoint` looks: below Linux's ephemeral range (32768-60999 by default), from
which every outgoing connection takes its local port. A port the kernel handed out as free could
be taken by such a connection before the router listens on it (seen with parallel tests)."""


def free_endpoint(scheme: str = "tcp") -> str:
    """A ``tcp/127.0.0.1:<port>`` endpoint (``scheme``: ``tls/...``) on a port free right now (for
    tests and studies), drawn at random from :data:`FREE_PORTS` so that neither outgoing
    connections nor another process drawing at the same time are likely to take it first."""
    draw = random.SystemRandom()
    for _ in range(200):
        port = draw.randrange(*FREE_PORTS)
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return f"{scheme}/127.0.0.1:{port}"
    with socket.socket() as s:  # that range is full: any port the kernel gives
        s.bind(("127.0.0.1", 0))
        return f"{scheme}/127.0.0.1:{s.getsockname()[1]}"


def endpoint_reachable(endpoint: str) -> bool:
    """Whether something listens on a ``tcp/host:port`` (or ``tls/``) endpoint."""
    scheme, _, address = endpoint.partition("/")
    if scheme not in ("tcp", "tls"):
        return False
    host, _, port = address.rpartition(":")
    try:
        # Refused at once when nothing listens; the timeout only counts on a loaded machine.
        with socket.create_connection((host.strip("[]"), int(port)), timeout=2.0):
            return True
    except (OSError, ValueError):
        return False


def serve_command(name: str, endpoint: str, extra: list[str] | None = None, security: str = "") -> list[str]:
    """The command line of one child: ``python -m auv_mission serve NAME --connect ENDPOINT ...``
    (``security``: ``--security DIR``, the credentials of its role)."""
    secure = ["--security", security] if security else []
    return [
        sys.executable,
        "-m",
        "auv_mission",
        "serve",
        name,
        "--connect",
        endpoint,
        *secure,
        *(extra or []),
    ]


def router_command(listen: tuple[str, ...], security: str = "") -> list[str]:
    """The router child's command line: ``python -m auv_mission serve router --listen E ...``."""
    secure = ["--security", security] if security else []
    where = [arg for endpoint in listen for arg in ("--listen", endpoint)]
    return [sys.executable, "-m", "auv_mission", "serve", "router", *where, *secure]


def descends_from(pid: int, ancestor: int) -> bool:
    """Whether process ``pid`` is ``ancestor`` or one of its descendants (Linux's ``/proc``;
    elsewhere only the process itself): a ``--replace`` command may be a wrapper whose child
    announces the service."""
    for _ in range(64):
        if pid == ancestor:
            return True
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            pid = int(stat.rpartition(")")[2].split()[1])
        except (OSError, ValueError, IndexError):
            return False
        if pid <= 1:
            return False
    return False


def announced(child: Child, instances: set[str]) -> bool:
    """Whether ``child`` (its process, not just any process of its service) has announced
    itself among ``instances`` (``<service>/<instance>``, :meth:`Bus.instances`): an instance
    named as the project names them (``<service>-<host>-<pid>``) whose process is the child or
    runs under it. A replacement (:attr:`Child.replaced`) may name its instance as it likes
    (docs/contracts.md): any instance of its service that names no process of this machine is
    taken for it (the supervisor starts no other process of that service)."""
    if child.process is None or child.process.poll() is not None:
        return False
    service, pid = child.name.partition(".")[0], child.process.pid
    for name in instances:
        kind, _, instance = name.partition("/")
        if kind != service:
            continue
        found = instance_pid(instance)
        if (found is None and child.replaced) or (found is not None and descends_from(found, pid)):
            return True
    return False


def wait_for_children(
    bus: Bus, children: list[Child], timeout_s: float = 60.0, others: dict[str, int] | None = None
) -> None:
    """Block until each of ``children`` has announced itself (:func:`announced`: its own process,
    so another recorder or planner on the bus does not count for it), and ``others`` has at least
    that many instances of each service (services this caller means but did not start);
    ``TimeoutError`` names the missing ones."""
    deadline = time.monotonic() + timeout_s
    while True:
        instances = bus.instances()
        counts = Counter(name.partition("/")[0] for name in instances)
        missing = [c.name for c in children if not announced(c, instances)]
        missing += sorted(n for n, k in (others or {}).items() if counts[n] < k)
        if not missing:
            return
        if time.monotonic() > deadline:
            raise TimeoutError(f"services not up after {timeout_s:g} s: {', '.join(missing)}")
        time.sleep(0.1)


def pid_file(endpoint: str) -> Path:
    return runtime_dir() / f"supervisor-{_safe(endpoint)}.json"


@dataclass
class Backoff:
    """The delay before a crashed child is started again: :data:`RESTART_FIRST_S`, doubling with
    each crash in a row up to :data:`RESTART_MAX_S`; a child that had run :data:`STABLE_S` or
    longer starts the count again."""

    first_s: float = RESTART_FIRST_S
    max_s: float = RESTART_MAX_S
    stable_s: float = STABLE_S
    crashes: int = 0

    def delay_s(self, ran_s: float) -> float:
        """The delay after a child that ran ``ran_s`` seconds exited."""
        if ran_s >= self.stable_s:
            self.crashes = 0
        delay = min(self.first_s * 2.0**self.crashes, self.max_s)
        self.crashes += 1
        return delay


@dataclass
class Child:
    name: str
    """The service's name, with ``.N`` after it for its N-th replica (N >= 2)."""
    command: list[str]
    log: Path
    process: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    started_at: float = 0.0
    restart_at: float | None = None
    """When a child that exited is due to start again (monotonic seconds), else ``None``."""
    backoff: Backoff = field(default_factory=Backoff)
    replaced: bool = False
    """Started from a ``--replace`` command (its instance may be named as it likes)."""
    _log_file: IO[bytes] | None = None

    def start(self) -> None:
        self.close_log()  # a restarted child writes on in the same log
        self.log.parent.mkdir(parents=True, exist_ok=True)
        self._log_file = self.log.open("ab")
        # The child exits when this process is gone; a restarted one knows it is (the recorder
        # then writes a new piece of its recording).
        env = {
            **THREAD_DEFAULTS,
            **os.environ,
            SUPERVISOR_ENV: str(os.getpid()),
            RESTARTS_ENV: str(self.restarts),
        }
        self.process = subprocess.Popen(
            self.command, stdout=self._log_file, stderr=subprocess.STDOUT, start_new_session=True, env=env
        )
        self.started_at, self.restart_at = time.monotonic(), None

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive() and self.process is not None:
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(sig)

    def close_log(self) -> None:
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None

    def stop(self, grace_s: float = GRACE_S) -> None:
        """SIGTERM, SIGKILL if it still runs after ``grace_s``; its log closed."""
        stop_all([self], grace_s)


def stop_all(children: list[Child], grace_s: float = GRACE_S) -> None:
    """SIGTERM every child at once, SIGKILL what is left after ``grace_s``, close the logs."""
    for child in children:
        child.signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for child in children:
        while child.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        child.signal(signal.SIGKILL)
        if child.process is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.process.wait(timeout=2.0)
        child.close_log()


@dataclass
class Supervisor:
    """The router and the children (module docstring)."""

    endpoint: str = "tcp/127.0.0.1:7447"
    services: tuple[str, ...] = SERVICES
    log_dir: Path | None = None
    """Each child's output goes to ``log_dir/<name>.log`` (``None``: :func:`default_log_dir`)."""
    recorder_args: list[str] | None = None
    """Arguments of ``serve recorder`` (``--out FILE ...``), or ``None`` for no recorder."""
    commands: dict[str, list[str]] = field(default_factory=dict)
    """A command to run in a service's place (any process that answers its keys and announces
    itself under its name); ``{endpoint}`` in an argument is replaced by the router's endpoint."""
    replicas: dict[str, int] = field(default_factory=dict)
    """How many processes serve a service (default 1): they share its queries (each answered by
    one of them, the least loaded: :mod:`auv_mission.common.replicas`)."""
    foxglove_port: int | None = None
    """Serve the live view (``serve foxglove``, :mod:`auv_mission.live_view`) on this port."""
    vehicles: tuple[str, ...] = ()
    """A fleet: one vehicle process per name (``vehicle.<name>``: ``serve vehicle --vehicle NAME
    --only-vehicle``) in place of the one that serves every vehicle."""
    security: str = ""
    """A folder of ``auv-mission security init``: the router loads its ``router.json5`` (the
    credentials and the access rules) and each child the config of its role (docs/security.md).
    The vehicle process then serves :attr:`vehicle` alone (its role is that vehicle's);
    ``{security}`` in a replacement's argument is replaced by the folder."""
    vehicle: str = "auv1"
    """Under :attr:`security` without :attr:`vehicles`: the vehicle the vehicle process flies."""
    listen: tuple[str, ...] = ()
    """Where the router listens, if not on :attr:`endpoint` alone (under :attr:`security`: that
    of ``router.json5``, e.g. ``tls/0.0.0.0:7447`` for other machines): the children still
    connect to :attr:`endpoint`."""
    on_restart: Callable[[str, int, float], None] = lambda name, code, delay_s: None
    """Called with the child's name, its exit code and the delay before it starts again."""
    log_max_bytes: int = LOG_MAX_BYTES
    """Each child's log is rotated past this size (:func:`rotate`), keeping :attr:`log_keep`."""
    log_keep: int = LOG_KEEP
    kind: str = ""
    """Who runs it (``up``, ``run``, ``montecarlo``): given, the supervisor keeps the endpoint's state file
    (:func:`pid_file`) while it runs, rewritten when a child starts again, removed on stop."""
    children: list[Child] = field(default_factory=list)
    ready: bool = False
    """Every child announced itself (:meth:`wait_ready`)."""
    bus: Bus | None = None
    _stopping: threading.Event = field(default_factory=threading.Event)
    _watcher: threading.Thread | None = None

    def start(self) -> None:
        """Open the router, start the children and the watcher."""
        unknown = sorted(set(self.commands) - set(self.services))
        if unknown:
            raise InputError("--replace", unknown[0], f"is not a service ({', '.join(self.services)})")
        check_replicas(self.replicas, self.services)
        if self.security:
            check_credentials(self.security, [*self._roles(), WATCHER_ROLE])
        log_dir = self.log_dir if self.log_dir is not None else default_log_dir(self.endpoint)
        router = Child(
            "router", router_command(self.listen or (self.endpoint,), self.security), log_dir / "router.log"
        )
        router.backoff = Backoff(first_s=QUICK_RESTART_FIRST_S)
        router.start()
        self.children.append(router)
        # A client of its own router, which it watches for its children's tokens: it waits for
        # the router to listen, and comes back by itself if the router is started again.
        self.bus = Bus(BusOptions(connect=(self.endpoint,), security=self.security, role=WATCHER_ROLE))
        names = list(self.services)
        if self.recorder_args is not None:
            names.insert(0, "recorder")
        if self.foxglove_port is not None:
            names.append("foxglove")
        for name in names:
            if name in self.commands:
                command = [
                    arg.replace("{endpoint}", self.endpoint).replace("{security}", self.security)
                    for arg in self.commands[name]
                ]
            else:
                extra = {
                    "recorder": self.recorder_args or [],
                    "foxglove": ["--port", str(self.foxglove_port)],
                }
                command = serve_command(name, self.endpoint, extra.get(name, []), self.security)
            if name == "vehicle" and self.vehicles and name not in self.commands:
                runs = [(f"vehicle.{v}", [*command, "--vehicle", v, "--only-vehicle"]) for v in self.vehicles]
            elif name == "vehicle" and self.security and name not in self.commands:
                runs = [("vehicle", [*command, "--vehicle", self.vehicle, "--only-vehicle"])]
            else:
                runs = [
                    (name if n == 1 else f"{name}.{n}", command)
                    for n in range(1, self.replicas.get(name, 1) + 1)
                ]
            for child_name, child_command in runs:
                child = Child(child_name, child_command, log_dir / f"{child_name}.log")
                child.replaced = name in self.commands
                if name == "recorder":
                    child.backoff = Backoff(first_s=QUICK_RESTART_FIRST_S)
                child.start()
                self.children.append(child)
        self._write_state()
        self._watcher = threading.Thread(target=self._watch, name="supervisor-watch")
        self._watcher.start()

    def _roles(self) -> list[str]:
        """The roles of the children this supervisor starts (its replacements' included)."""
        names = [*self.services, *(["recorder"] if self.recorder_args is not None else [])]
        names += ["foxglove"] if self.foxglove_port is not None else []
        vehicles = self.vehicles or (self.vehicle,)
        return sorted({role_of(n, v) for n in names for v in (vehicles if n == "vehicle" else ("",))})

    def _watch(self) -> None:
        """Start again each child that exited, once its back-off has passed; rotate the logs."""
        rotated_at = time.monotonic()
        while not self._stopping.wait(WATCH_S):
            now = time.monotonic()
            if now - rotated_at >= LOG_CHECK_S:
                rotated_at = now
                for child in self.children:
                    rotate(child.log, self.log_max_bytes, self.log_keep)
            for child in self.children:
                if child.alive() or self._stopping.is_set():
                    continue
                if child.restart_at is None:
                    code = child.process.returncode if child.process is not None else -1
                    delay = child.backoff.delay_s(now - child.started_at)
                    child.restart_at = now + delay
                    self.on_restart(child.name, code, delay)
                elif now >= child.restart_at:
                    child.restarts += 1
                    child.start()
                    self._write_state()

    def alive(self) -> list[str]:
        """The services whose liveliness token is up."""
        return sorted(self.bus.alive()) if self.bus is not None else []

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Block until every child announced itself: each process this supervisor started, not
        a count of instances (another recorder on the bus is not this one's); raises
        ``TimeoutError`` naming the missing ones."""
        if self.bus is None:
            raise RuntimeError("the supervisor is not started")
        wait_for_children(self.bus, self.children, timeout_s)
        self.ready = True
        self._write_state()

    def child(self, name: str) -> Child:
        return next(c for c in self.children if c.name == name)

    def stop(self) -> None:
        """SIGTERM every child (the recorder, then the router last), SIGKILL what is left after
        the grace period."""
        self._stopping.set()
        if self._watcher is not None:
            self._watcher.join()
            self._watcher = None
        last = ("recorder", "router")
        services = [c for c in self.children if c.name not in last]
        for group in (services, [c for c in self.children if c.name == "recorder"]):
            stop_all(group)  # the recorder after the services, so it sees everything
        if self.bus is not None:
            self.bus.close()
            self.bus = None
        stop_all([c for c in self.children if c.name == "router"])  # the others' link, last
        if self.kind:
            pid_file(self.endpoint).unlink(missing_ok=True)

    def _write_state(self) -> None:
        if self.kind:
            pid_file(self.endpoint).write_text(json.dumps(self.status()))

    def status(self) -> dict[str, Any]:
        return {
            "endpoint": self.endpoint,
            "kind": self.kind,
            "ready": self.ready,
            "pid": os.getpid(),
            "children": {
                c.name: {"pid": c.process.pid if c.process else None, "restarts": c.restarts}
                for c in self.children
            },
        }


def check_credentials(security: str, roles: list[str]) -> None:
    """:class:`InputError` naming the first of ``roles`` (or the router) that has no config in the
    security folder."""
    for role in ["router", *roles]:
        role_config(security, role)


def check_replicas(replicas: dict[str, int], services: tuple[str, ...] = SERVICES) -> None:
    """:class:`InputError` for a replica count of an unknown or stateful service, or below 1."""
    for name, count in replicas.items():
        if name not in services:
            raise InputError("--replicas", name, f"is not a service ({', '.join(services)})")
        if count < 1:
            raise InputError("--replicas", f"{name}={count}", "must be at least 1")
        if name in STATEFUL and count > 1:
            raise InputError("--replicas", f"{name}={count}", f"{name} holds state: one process only")


def parse_replicas(values: list[str] | None) -> dict[str, int]:
    """``--replicas NAME=N`` options (repeatable, or comma-separated) as ``{name: N}``."""
    out: dict[str, int] = {}
    for value in values or []:
        for item in value.split(","):
            name, sep, count = item.partition("=")
            if not sep or not count.strip().isdigit():
                raise InputError("--replicas", item, "must be NAME=N, e.g. path_planner=2")
            out[name.strip()] = int(count)
    check_replicas(out)
    return out


def read_state(endpoint: str) -> tuple[dict[str, Any] | None, bool]:
    """The endpoint's state file (``None``: there is none) and whether its supervisor still runs."""
    try:
        data = json.loads(pid_file(endpoint).read_text())
    except (OSError, ValueError):
        return None, False
    if not isinstance(data, dict):
        return None, False
    try:
        os.kill(int(data["pid"]), 0)
    except (OSError, KeyError, ValueError, TypeError):
        return data, False
    return data, True


def read_pid_file(endpoint: str) -> dict[str, Any] | None:
    """The state of the supervisor that runs on ``endpoint``, or ``None`` (a stale file of one that
    is gone is removed)."""
    state, live = read_state(endpoint)
    if state is not None and not live:
        pid_file(endpoint).unlink(missing_ok=True)
    return state if live else None


def left_behind(endpoint: str, state: dict[str, Any]) -> list[int]:
    """The children a dead supervisor's state names that still run connected to ``endpoint``."""
    found = []
    for child in state.get("children", {}).values():
        pid = child.get("pid") if isinstance(child, dict) else None
        if not isinstance(pid, int):
            continue
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if endpoint.encode() in argv:  # the pid was not reused by something else
            found.append(pid)
    return found


class LogStream(io.TextIOBase):
    """A child's stdout or stderr that loses a line rather than the process: the supervisor
    points them at log files, and a write to a full or failing disk raises ``OSError`` wherever
    a service prints (a mission thread, a Zenoh callback). Unbuffered: each write goes straight
    to the file (and is counted in :attr:`lost_bytes` when it cannot)."""

    def __init__(self, fd: int) -> None:
        super().__init__()
        self.fd = fd
        self.lost_bytes = 0

    def write(self, text: str) -> int:
        data = text.encode("utf-8", "replace")
        try:
            while data:
                data = data[os.write(self.fd, data) :]
        except OSError:
            self.lost_bytes += len(data)
        return len(text)

    def writable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self.fd

    def isatty(self) -> bool:
        return os.isatty(self.fd)

    @property
    def encoding(self) -> str:  # type: ignore[override]
        return "utf-8"


def keep_logging() -> None:
    """This process's stdout and stderr as :class:`LogStream` (a service started by a supervisor:
    its log's disk may fill up; the service goes on)."""
    sys.stdout, sys.stderr = LogStream(1), LogStream(2)


def until_signalled() -> threading.Event:
    """An event set on SIGINT or SIGTERM (main thread only), or, in a child of a supervisor, when
    that supervisor is gone (it died without stopping its children): no child outlives it."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    supervisor = os.environ.get(SUPERVISOR_ENV, "")
    if supervisor.isdigit() and not running(int(supervisor)):
        print(f"the supervisor (pid {supervisor}) is gone already: stopping", file=sys.stderr)
        stop.set()
    elif supervisor.isdigit() and int(supervisor) == os.getppid():

        def watch() -> None:  # ends with the service: it stops once ``stop`` is set
            while not stop.wait(ORPHAN_CHECK_S):
                if os.getppid() != int(supervisor):
                    print(f"the supervisor (pid {supervisor}) is gone: stopping", file=sys.stderr)
                    stop.set()
                    # The router went with it: a session still connecting to it blocks in native
                    # code, where no stop is seen. Whatever has not ended by then is ended.
                    threading.Thread(target=_exit_after, args=(ORPHAN_GRACE_S,), daemon=True).start()

        threading.Thread(target=watch, name="supervisor-watch").start()
    return stop


def _exit_after(seconds: float) -> None:
    """The last resort of a child whose supervisor is gone (a daemon thread: a process that ends
    on its own in time is not held up by it)."""
    time.sleep(seconds)
    print(f"still running {seconds:g} s after the supervisor was gone: exiting", file=sys.stderr)
    os._exit(1)


def running(pid: int) -> bool:
    """Whether process ``pid`` runs (as any user)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it runs, as another user
        return True
    return True
