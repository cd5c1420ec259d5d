"""Who may talk on the bus (docs/security.md): ``auv-mission up --security DIR`` with ``security
init``'s configs, and beside it the recorder and the fleet service with theirs (real processes on
loopback). A session without credentials is refused; an observer reads the states but
cannot start a mission, publish a state or read the truth; a path planner's credentials cannot
take the route planner's place, nor can a rogue with a wrong password; only a vehicle publishes
its own state and only the world sonar contacts; fuzzed payloads as an observer or an operator
are answered where the role may ask and never reach a service where it may not.

No check waits a fixed time: a session's puts and declarations are known to have reached the
router, and what the router forwarded to have reached a session, once that session's next round
trip through the router is back (:func:`flushed`); what did not arrive by then never will. A
query the rules drop is never answered, so its own (short) timeout ends the wait for it, and a
check on the services' request counts (:func:`settled`) says whether it reached one.
"""

from __future__ import annotations

import contextlib
import json
import queue
import subprocess
import sys
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh
from support import until

from auv_mission import security
from auv_mission.common.bus import QUERIES, SERVICES, Bus, BusError, BusOptions, key
from auv_mission.common.messages import Message, decode, encode
from auv_mission.fuzz import GOOD, ask, payloads, prepare
from auv_mission.recording import read_recording
from auv_mission.run import run_mission
from auv_mission.supervisor import Child, Supervisor, free_endpoint, read_pid_file, serve_command

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

ROOT = Path(__file__).resolve().parents[2]
VEHICLE = "auv1"
"""The vehicle that ``up`` flies under security."""
AUV_MISSION = [sys.executable, "-m", "auv_mission"]
BOGUS = b"a state from the observer"
FUZZED = 100
"""Fuzzed payloads per queryable a role may ask (tests/system/test_fuzz.py sends 1,000 without
security)."""
HANG_S = 60.0
"""Bounds a wait for a condition: only a hang takes this long."""
REFUSED_S = 2.0
"""How long a query or a session the rules refuse is waited for (no answer ever comes)."""
MAY_ASK = {
    "observer": {("world", "map"), ("world", "currents"), ("world", "graph"), ("fleet", "summary")},
    "operator": {
        ("world", "map"),
        ("world", "currents"),
        ("world", "graph"),
        ("fleet", "summary"),
        ("vehicle", "start"),
    },
}


@dataclass
class Secured:
    endpoint: str
    folder: str
    recording: Path
    helpers: list[Child] = field(default_factory=list)
    """The recorder and the fleet service, started beside ``up`` as a deployment would."""

    def bus(self, role: str) -> Bus:
        return Bus(BusOptions(connect=(self.endpoint,), vehicle=VEHICLE, security=self.folder, role=role))

    def restarts(self) -> dict[str, int]:
        """How often ``up``'s supervisor restarted each child (its state file), and -1 for a
        helper that is gone."""
        state = read_pid_file(self.endpoint) or {}
        counts = {name: c["restarts"] for name, c in state.get("children", {}).items()}
        return counts | {c.name: 0 if c.alive() else -1 for c in self.helpers}


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Secured]:
    """``auv-mission up --security DIR --detach`` (the router checks the rules, each service has
    its role's credentials), and beside it ``serve recorder`` and ``serve fleet`` with theirs."""
    out = tmp_path_factory.mktemp("security")
    endpoint = free_endpoint()
    folder = str(out / "security")
    security.init(Path(folder), [VEHICLE, "probe"], listen=endpoint)
    up = [*AUV_MISSION, "up", "--security", folder, "--detach", "--log-dir", str(out / "logs")]
    subprocess.run(up, check=True, timeout=120, capture_output=True)
    secured = Secured(endpoint, folder, out / "bus.mcap")
    try:
        recorder = ["--out", str(secured.recording), "--mission", "security"]
        for name, extra in (("recorder", recorder), ("fleet", [])):
            command = serve_command(name, endpoint, extra, folder)
            secured.helpers.append(Child(name, command, out / "logs" / f"{name}.log"))
            secured.helpers[-1].start()
        with secured.bus("operator") as operator:
            operator.wait_for({*SERVICES, "recorder", "fleet"}, 60.0)
        yield secured
    finally:
        for child in secured.helpers:
            child.stop()
        subprocess.run(
            [*AUV_MISSION, "down", "--security", folder], check=True, timeout=60, capture_output=True
        )


def flushed(*buses: Bus) -> None:
    """Each of ``buses`` in turn makes a round trip through the router (a status query, which
    every role may ask): what a session sent before it (puts, declarations) the router has
    handled when the reply is back, and what the router forwarded to a session before it that
    session has received (one link, one priority: in order). Senders first, receivers last."""
    for bus in buses:
        bus.statuses(HANG_S)


def settled(bus: Bus) -> dict[tuple[str, str], int]:
    """Each service instance's answered requests once none holds a request: asked after a
    query of ``bus``'s, this counts it if it reached the instance (it arrived before the status
    query did)."""
    counts: dict[tuple[str, str], int] = {}

    def idle() -> bool:
        statuses = bus.statuses(HANG_S)
        counts.clear()
        counts.update({(s.service, s.instance): s.requests for s in statuses})
        return bool(statuses) and all(s.in_flight == 0 for s in statuses)

    until(idle, "every service instance idle")
    return counts


def summaries_in(path: Path) -> int:
    """How many vehicle summaries the recording at ``path`` holds so far."""
    if not path.exists():
        return 0
    return sum(m.type == "mission.summary" for m in read_recording(path).messages)


def client_config(folder: str, role: str, endpoint: str, **changes: str) -> zenoh.Config:
    """``role``'s config file as it is, or with ``changes`` (JSON5 paths -> values), that gives up
    after :data:`REFUSED_S` (``zenoh.open`` then raises): what a refused session waits; a session
    that must be let in is made :func:`patient`."""
    config = zenoh.Config.from_file(str(Path(folder) / f"{role}.json5"))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("connect/timeout_ms", str(int(1000 * REFUSED_S)))
    config.insert_json5("connect/exit_on_failure", "true")
    for path, value in changes.items():
        config.insert_json5(path, json.dumps(value))
    return config


def patient(config: zenoh.Config) -> zenoh.Config:
    """``config`` for a session that must be let in: it gives up after :data:`HANG_S` only."""
    config.insert_json5("connect/timeout_ms", str(int(1000 * HANG_S)))
    return config


def test_a_session_without_credentials_or_with_a_wrong_password_is_refused(secured: Secured) -> None:
    endpoint = secured.endpoint
    bare = zenoh.Config()
    bare.insert_json5("mode", '"client"')
    bare.insert_json5("scouting/multicast/enabled", "false")
    bare.insert_json5("connect/endpoints", json.dumps([endpoint]))
    bare.insert_json5("connect/timeout_ms", str(int(1000 * REFUSED_S)))
    bare.insert_json5("connect/exit_on_failure", "true")
    for config in (
        bare,
        client_config(secured.folder, "operator", endpoint, **{"transport/auth/usrpwd/password": "x"}),
    ):
        with pytest.raises(zenoh.ZError):
            zenoh.open(config)
    let_in = patient(client_config(secured.folder, "operator", endpoint))
    zenoh.open(let_in).close()  # the right password is let in


def test_the_files_hold_their_secrets_for_their_owner_alone(secured: Secured) -> None:
    folder = Path(secured.folder)
    assert folder.stat().st_mode & 0o077 == 0
    for path in folder.iterdir():
        assert path.stat().st_mode & 0o077 == 0, path
    roles = {p.stem for p in folder.glob("*.json5")}
    assert roles == {"router", "world", "route_planner", "path_planner", "fleet", "recorder", "foxglove"} | {
        "operator",
        "observer",
        f"vehicle-{VEHICLE}",
        "vehicle-probe",
    }


@pytest.fixture(scope="module")
def mission(secured: Secured, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A mission started by an operator while an observer reads the bus, the observer tries to
    start one, to read the truth and to publish a state, and two rogues serve the route planner's
    key: one with the path planner's credentials, one with a wrong password."""
    out = tmp_path_factory.mktemp("secured-mission")
    seen: list[tuple[str, bytes]] = []
    rogue_queries: queue.Queue[str] = queue.Queue()
    found: dict[str, Any] = {}
    endpoint = secured.endpoint
    wrong = client_config(
        secured.folder, "route_planner", endpoint, **{"transport/auth/usrpwd/password": "guess"}
    )
    recorded_before = summaries_in(secured.recording)
    with secured.bus("observer") as observer, secured.bus("path_planner") as impostor:
        try:  # a rogue with a wrong password gets no session, so it declares nothing
            zenoh.open(wrong).close()
            found["stranger"] = "let in"
        except zenoh.ZError:
            found["stranger"] = "refused"
        # The bogus state first, while the observer's only subscribers are others' (its own would
        # match its publisher at once): sent to the router, which must drop it.
        state = key(VEHICLE, "vehicle", "state")
        assert observer.subscribed(state, HANG_S)
        observer.publish_bytes(state, BOGUS)
        observer.subscribe("auv/**", lambda k, p: seen.append((k, p)))
        impostor.session.declare_queryable(
            "auv/*/route_planner/plan", lambda q: rogue_queries.put(str(q.key_expr))
        )
        impostor.session.liveliness().declare_token("auv/@alive/route_planner/rogue")
        # The router has handled the bogus state (dropped, or on its way to the recorder ahead of
        # all of the mission), the impostor's declarations and the observer's subscriber.
        flushed(impostor, observer)
        before = settled(observer)
        start = Message("mission.start", {"scenario_toml": "", "seed": 1})
        for where, request in (
            (key(VEHICLE, "vehicle", "start"), start),
            (key(VEHICLE, "world", "truth"), None),
        ):
            try:  # no answer comes to a query the rules drop: its timeout ends the wait
                observer.query(where, request or Message("empty", {}), timeout_s=REFUSED_S)
                found.setdefault("answered", []).append(where)
            except BusError:
                pass
        after = settled(observer)
        found["reached"] = {
            name: after.get(name, 0) - n for name, n in before.items() if after.get(name) != n
        }
        found["summary"] = run_mission(
            ROOT / "scenarios" / "small.toml",
            7,
            out,
            endpoint,
            vehicle=VEHICLE,
            show_progress=False,
            figure=False,
            security=secured.folder,
        )
        summary = key(VEHICLE, "vehicle", "summary")
        until(lambda: any(k == summary for k, _ in list(seen)), "the observer has the summary")
        until(lambda: summaries_in(secured.recording) > recorded_before, "the summary recorded")
    found["seen"] = list(seen)
    found["rogue"] = [rogue_queries.get() for _ in range(rogue_queries.qsize())]
    found["recording"] = read_recording(secured.recording)  # the recorder beside up: the whole bus
    return found


def test_an_operator_flies_a_mission_that_an_observer_reads(mission: dict[str, Any]) -> None:
    summary = mission["summary"]
    assert summary["success"] is True, summary.get("error")
    keys = {k for k, _ in mission["seen"]}
    assert key(VEHICLE, "vehicle", "state") in keys
    assert key(VEHICLE, "vehicle", "summary") in keys
    assert f"{key(VEHICLE, 'world', 'map')}/reply" in keys


def test_an_observer_cannot_start_a_mission_read_the_truth_or_publish_a_state(
    mission: dict[str, Any],
) -> None:
    assert mission.get("answered", []) == []
    assert mission["reached"] == {}  # neither query reached the vehicle or the world
    assert not [k for k, _ in mission["seen"] if "/world/truth" in k]
    recorded = {m.key for m in mission["recording"].messages}
    assert (
        f"{key(VEHICLE, 'world', 'truth')}/reply" in recorded
    )  # it was on the bus: the recorder may read it
    states = [m.payload for m in mission["recording"].messages if m.key == key(VEHICLE, "vehicle", "state")]
    assert states
    assert BOGUS not in states  # the recorder's view: the router dropped the observer's put


def test_no_other_credentials_serve_the_route_planner(mission: dict[str, Any], secured: Secured) -> None:
    assert mission["stranger"] == "refused"
    assert mission["rogue"] == []
    assert len(mission["summary"]["routes"]) >= 1  # the route planner was asked, and answered
    with secured.bus(f"vehicle-{VEHICLE}") as vehicle:
        request = encode(Message("route.request", GOOD[("route_planner", "plan")], 0.0))
        replies = list(
            vehicle.session.get(
                key(VEHICLE, "route_planner", "plan"),
                payload=request,
                target=zenoh.QueryTarget.ALL,
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=HANG_S,
            )
        )
        instances = {n for n in vehicle.instances(HANG_S) if n.startswith("route_planner/")}
    assert [decode(r.ok.payload.to_bytes()).type for r in replies if r.ok is not None] == ["route.reply"]
    assert not [n for n in instances if n.endswith("/rogue")]


FORBIDDEN = [
    ("observer", key(VEHICLE, "world", "contacts")),
    ("operator", key(VEHICLE, "world", "contacts")),
    (f"vehicle-{VEHICLE}", key(VEHICLE, "world", "contacts")),
    (f"vehicle-{VEHICLE}", key("probe", "vehicle", "state")),
    ("path_planner", key(VEHICLE, "vehicle", "events")),
    ("world", key(VEHICLE, "vehicle", "state")),
]
"""Puts that the rules drop: only the world publishes contacts, only a vehicle its own keys."""


def test_only_a_vehicle_publishes_its_own_state_and_only_the_world_its_contacts(secured: Secured) -> None:
    got: list[tuple[str, bytes]] = []
    with contextlib.ExitStack() as stack:
        reader = stack.enter_context(secured.bus("recorder"))
        own = stack.enter_context(secured.bus(f"vehicle-{VEHICLE}"))
        senders = [(stack.enter_context(secured.bus(role)), role, where) for role, where in FORBIDDEN]
        reader.subscribe("auv/**", lambda k, p: got.append((k, p)))
        flushed(reader)  # the router knows the reader's subscriber
        allowed = key(VEHICLE, "vehicle", "state")
        # Each publisher knows a subscriber (a put is dropped by its own session until it does).
        for sender, _, where in senders:
            assert sender.subscribed(where, HANG_S), where
        assert own.subscribed(allowed, HANG_S)
        for _ in range(5):
            for sender, role, where in senders:
                sender.publish_bytes(where, f"from {role}".encode())
            own.publish_bytes(allowed, b"allowed")  # what may be published arrives
        # Every put has been through the router (forwarded or dropped), and what it forwarded to
        # the reader is with the reader.
        flushed(*(sender for sender, _, _ in senders), own, reader)
        arrived = list(got)
    assert (allowed, b"allowed") in arrived
    assert [(r, w) for r, w in FORBIDDEN if (w, f"from {r}".encode()) in arrived] == []


def fuzzed(service: str, topic: str) -> list[bytes]:
    return list(payloads(service, topic, FUZZED, zlib.crc32(f"{service}/{topic}".encode())))


@pytest.mark.parametrize("role", ["observer", "operator"])
def test_fuzzed_payloads_reach_only_what_the_role_may_ask_and_no_service_restarts(
    secured: Secured, role: str
) -> None:
    """The fuzz of tests/system/test_fuzz.py under security: each payload to a queryable the role
    may ask gets an error or a valid reply; none to the others reaches a service."""
    with secured.bus(f"vehicle-{VEHICLE}") as vehicle, secured.bus(role) as fuzzer:
        prepare(vehicle, VEHICLE, "fleet")  # the world loaded, the vehicle joined (what good requests need)
        # What the role may not ask first: a mission that it may start asks the planners itself.
        denied = [q for q in QUERIES if q not in MAY_ASK[role]]
        before = settled(fuzzer)
        for service, topic in denied:  # no answer comes to a query the rules drop: its timeout ends the wait
            where = key(VEHICLE, service, topic)
            pending = [
                fuzzer.session.get(where, payload=p, timeout=REFUSED_S) for p in fuzzed(service, topic)[:20]
            ]
            assert not [r for handler in pending for r in handler if r.ok is not None], (service, topic)
        after = settled(fuzzer)  # a denied query that reached an instance is counted by now
        for service, topic in sorted(MAY_ASK[role]):
            replies = [ask(fuzzer, key(VEHICLE, service, topic), p)[0] for p in fuzzed(service, topic)]
            assert all(r.type in ("error", QUERIES[(service, topic)][1]) for r in replies), (service, topic)
    assert after == before  # no denied payload reached a service (the status queries are not counted)
    assert set(secured.restarts().values()) == {0}, secured.restarts()


STRAIGHT = ROOT / "examples" / "straight_planner" / "straight_planner.py"


@pytest.mark.parametrize(("credentials", "answers"), [("path_planner", True), ("observer", False)])
def test_a_planner_from_the_contracts_serves_with_the_path_planners_credentials_alone(
    secured: Secured, credentials: str, answers: bool
) -> None:
    """examples/straight_planner/ with ``--config <role>.json5``: beside the project's path planner
    it answers too; with an observer's credentials its queryable never gets a query."""
    config = str(Path(secured.folder) / f"{credentials}.json5")
    planner = subprocess.Popen(
        [sys.executable, str(STRAIGHT), "--config", config], stderr=subprocess.PIPE, text=True
    )
    try:
        assert planner.stderr is not None
        assert "serving" in planner.stderr.readline()  # its session is open, its queryable declared
        request = encode(Message("path.request", GOOD[("path_planner", "plan")], 0.0))
        observed: list[str] = []
        with secured.bus(f"vehicle-{VEHICLE}") as vehicle, secured.bus(credentials) as other:
            if answers:  # its token, declared after its queryable: the router has both
                token = f"path_planner/straight-{planner.pid}"
                until(lambda: token in vehicle.instances(HANG_S), "the planner's token")
            else:
                # The router drops the program's declarations, and nothing outside the program says
                # when it has: a session of the same role declares the same, and its round trip
                # says the router has handled (dropped) those.
                other.session.declare_queryable(
                    key("*", "path_planner", "plan"), lambda q: observed.append(str(q.key_expr))
                )
                other.session.liveliness().declare_token("auv/@alive/path_planner/observer")
                flushed(other)
            replies = vehicle.session.get(
                key(VEHICLE, "path_planner", "plan"),
                payload=request,
                target=zenoh.QueryTarget.ALL,
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=HANG_S,
            )
            bodies = [decode(r.ok.payload.to_bytes()) for r in replies if r.ok is not None]
    finally:
        planner.terminate()
        planner.communicate(timeout=HANG_S)  # its stderr read to the end and closed
    assert [b.type for b in bodies] == ["path.reply"] * (2 if answers else 1)
    assert observed == []


def test_over_mutual_tls_a_role_needs_its_certificate_and_its_password(tmp_path: Path) -> None:
    """``security init --tls``: the router (``up``'s supervisor, the world alone here) lets in a
    role with its certificate and password; a client without a certificate, or with one that
    another authority signed, is refused at the handshake; a certificate with another role's
    password matches no subject, so nothing reaches it."""
    endpoint = free_endpoint("tls")
    folder, other = tmp_path / "security", tmp_path / "other"
    security.init(folder, [VEHICLE], listen=endpoint, tls=True)
    security.init(other, [VEHICLE], listen=endpoint, tls=True)  # another authority
    own = Supervisor(endpoint, ("world",), log_dir=tmp_path / "logs", security=str(folder))
    passwords = dict(line.split(":") for line in (folder / "passwords.txt").read_text().split())
    try:
        own.start()
        own.wait_ready(60.0)
        with Bus(
            BusOptions(connect=(endpoint,), security=str(folder), role="observer", patience_s=HANG_S)
        ) as bus:
            assert "world" in bus.alive(HANG_S)  # let in, and the world's token reaches it
        no_certificate = client_config(str(folder), "observer", endpoint)
        ca = str(folder / "tls" / "ca.pem")  # it trusts the router, but shows no certificate of its own
        no_certificate.insert_json5("transport/link/tls", json.dumps({"root_ca_certificate": ca}))
        for config in (no_certificate, client_config(str(other), "observer", endpoint)):
            with pytest.raises(zenoh.ZError):
                zenoh.open(config)
        borrowed = patient(client_config(str(folder), "observer", endpoint))
        borrowed.insert_json5("transport/auth/usrpwd/user", '"operator"')
        borrowed.insert_json5("transport/auth/usrpwd/password", json.dumps(passwords["operator"]))
        session = zenoh.open(borrowed)  # the handshake passes: both are the folder's
        try:
            tokens = list(session.liveliness().get("auv/@alive/*/*", timeout=REFUSED_S))  # never answered
        finally:
            session.close()
        assert tokens == []
    finally:
        own.stop()
