"""Who may talk on the bus (docs/security.md): ``auv-mission up --security DIR`` with ``security
init``'s configs, and beside it the recorder and the fleet service with theirs (real processes on
loopback). A session without credentials is refused; an observer reads the states but
cannot start a mission, publish a state or read the truth; a path planner's credentials cannot
take the route planner's place, nor can a rogue with a wrong password; only a vehicle publishes
its own state and only the world sonar contacts; fuzzed payloads as an observer or an operator
are answered where the role may ask and never reach a service where it may not."""

from __future__ import annotations

import contextlib
import json
import queue
import subprocess
import sys
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh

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


def client_config(folder: str, role: str, endpoint: str, **changes: str) -> zenoh.Config:
    """``role``'s config file as it is, or with ``changes`` (JSON5 paths -> values), that gives up
    after 3 s (``zenoh.open`` then raises)."""
    config = zenoh.Config.from_file(str(Path(folder) / f"{role}.json5"))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("connect/timeout_ms", "3000")
    config.insert_json5("connect/exit_on_failure", "true")
    for path, value in changes.items():
        config.insert_json5(path, json.dumps(value))
    return config


def test_a_session_without_credentials_or_with_a_wrong_password_is_refused(secured: Secured) -> None:
    endpoint = secured.endpoint
    bare = zenoh.Config()
    bare.insert_json5("mode", '"client"')
    bare.insert_json5("scouting/multicast/enabled", "false")
    bare.insert_json5("connect/endpoints", json.dumps([endpoint]))
    bare.insert_json5("connect/timeout_ms", "3000")
    bare.insert_json5("connect/exit_on_failure", "true")
    for config in (
        bare,
        client_config(secured.folder, "operator", endpoint, **{"transport/auth/usrpwd/password": "x"}),
    ):
        with pytest.raises(zenoh.ZError):
            zenoh.open(config)
    zenoh.open(client_config(secured.folder, "operator", endpoint)).close()  # the right password is let in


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
    seen: queue.Queue[tuple[str, bytes]] = queue.Queue()
    rogue_queries: queue.Queue[str] = queue.Queue()
    found: dict[str, Any] = {}
    endpoint = secured.endpoint
    wrong = client_config(
        secured.folder, "route_planner", endpoint, **{"transport/auth/usrpwd/password": "guess"}
    )
    with secured.bus("observer") as observer, secured.bus("path_planner") as impostor:
        try:  # a rogue with a wrong password gets no session, so it declares nothing
            zenoh.open(wrong).close()
            found["stranger"] = "let in"
        except zenoh.ZError:
            found["stranger"] = "refused"
        observer.subscribe("auv/**", lambda k, p: seen.put((k, p)))
        impostor.session.declare_queryable(
            "auv/*/route_planner/plan", lambda q: rogue_queries.put(str(q.key_expr))
        )
        impostor.session.liveliness().declare_token("auv/@alive/route_planner/rogue")
        start = Message("mission.start", {"scenario_toml": "", "seed": 1})
        for where, request in (
            (key(VEHICLE, "vehicle", "start"), start),
            (key(VEHICLE, "world", "truth"), None),
        ):
            try:
                observer.query(where, request or Message("empty", {}), timeout_s=2.0)
                found.setdefault("answered", []).append(where)
            except BusError:
                pass
        observer.publish_bytes(key(VEHICLE, "vehicle", "state"), BOGUS)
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
        time.sleep(1.0)
    found["seen"] = [seen.get() for _ in range(seen.qsize())]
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
    assert not [k for k, _ in mission["seen"] if "/world/truth" in k]
    recorded = {m.key for m in mission["recording"].messages}
    assert (
        f"{key(VEHICLE, 'world', 'truth')}/reply" in recorded
    )  # it was on the bus: the recorder may read it
    states = [m.payload for m in mission["recording"].messages if m.key == key(VEHICLE, "vehicle", "state")]
    assert states
    assert BOGUS not in states  # (the observer's own subscriber has it: a session's own puts never leave it)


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
                timeout=10.0,
            )
        )
        instances = {n for n in vehicle.instances() if n.startswith("route_planner/")}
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
    got: queue.Queue[tuple[str, bytes]] = queue.Queue()
    with contextlib.ExitStack() as stack:
        reader = stack.enter_context(secured.bus("recorder"))
        own = stack.enter_context(secured.bus(f"vehicle-{VEHICLE}"))
        senders = [(stack.enter_context(secured.bus(role)), role, where) for role, where in FORBIDDEN]
        reader.subscribe("auv/**", lambda k, p: got.put((k, p)))
        time.sleep(0.5)
        for _ in range(5):
            for sender, role, where in senders:
                sender.publish_bytes(where, f"from {role}".encode())
            own.publish_bytes(key(VEHICLE, "vehicle", "state"), b"allowed")  # what may be published arrives
            time.sleep(0.1)
        time.sleep(0.5)
    arrived = [got.get() for _ in range(got.qsize())]
    assert (key(VEHICLE, "vehicle", "state"), b"allowed") in arrived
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
        before = {(s.service, s.instance): s.requests for s in fuzzer.statuses()}
        for service, topic in denied:
            where = key(VEHICLE, service, topic)
            pending = [fuzzer.session.get(where, payload=p, timeout=1.0) for p in fuzzed(service, topic)[:20]]
            assert not [r for handler in pending for r in handler if r.ok is not None], (service, topic)
        after = {(s.service, s.instance): s.requests for s in fuzzer.statuses()}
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
        time.sleep(0.5)
        request = encode(Message("path.request", GOOD[("path_planner", "plan")], 0.0))
        with secured.bus(f"vehicle-{VEHICLE}") as vehicle:
            replies = vehicle.session.get(
                key(VEHICLE, "path_planner", "plan"),
                payload=request,
                target=zenoh.QueryTarget.ALL,
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=20.0,
            )
            bodies = [decode(r.ok.payload.to_bytes()) for r in replies if r.ok is not None]
    finally:
        planner.terminate()
        planner.communicate(timeout=10.0)  # its stderr read to the end and closed
    assert [b.type for b in bodies] == ["path.reply"] * (2 if answers else 1)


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
            BusOptions(connect=(endpoint,), security=str(folder), role="observer", patience_s=10.0)
        ) as bus:
            assert "world" in bus.alive()  # let in, and the world's token reaches it
        no_certificate = client_config(str(folder), "observer", endpoint)
        ca = str(folder / "tls" / "ca.pem")  # it trusts the router, but shows no certificate of its own
        no_certificate.insert_json5("transport/link/tls", json.dumps({"root_ca_certificate": ca}))
        for config in (no_certificate, client_config(str(other), "observer", endpoint)):
            with pytest.raises(zenoh.ZError):
                zenoh.open(config)
        borrowed = client_config(str(folder), "observer", endpoint)
        borrowed.insert_json5("transport/auth/usrpwd/user", '"operator"')
        borrowed.insert_json5("transport/auth/usrpwd/password", json.dumps(passwords["operator"]))
        session = zenoh.open(borrowed)  # the handshake passes: both are the folder's
        try:
            tokens = list(session.liveliness().get("auv/@alive/*/*", timeout=2.0))
        finally:
            session.close()
        assert tokens == []
    finally:
        own.stop()
