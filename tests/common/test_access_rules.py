"""The access rules of the roles (auv_mission.common.security) and the folder that ``security init``
writes: what each role may do, decided as the router decides it, and files Zenoh reads."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from auv_mission import security as writer
from auv_mission.common import security
from auv_mission.common.bus import PUBLICATIONS, QUERIES
from auv_mission.common.validation import InputError

VEHICLES = ["auv1", "auv2"]
ROLES = security.roles(VEHICLES, replay=True)


def may(role: str, flow: str, message: str, key_expr: str) -> bool:
    return security.allows(role, flow, message, key_expr)


def declarers(key_expr: str) -> set[str]:
    return {r for r in ROLES if may(r, "ingress", "declare_queryable", key_expr)}


@pytest.mark.parametrize(("service", "topic"), list(QUERIES), ids=str)
def test_only_the_service_declares_its_queryable(service: str, topic: str) -> None:
    if service == "vehicle":
        for v in VEHICLES:
            assert declarers(f"auv/{v}/vehicle/{topic}") == {f"vehicle-{v}"}
            assert declarers(f"auv/{v}/vehicle/{topic}/~vehicle-{v}-host-1") == {f"vehicle-{v}"}
        assert declarers(f"auv/*/vehicle/{topic}") == set()  # nobody serves every vehicle
    else:
        assert declarers(f"auv/*/{service}/{topic}") == {service}
        assert declarers(f"auv/*/{service}/{topic}/~{service}-host-1") == {service}


@pytest.mark.parametrize(("service", "topic"), list(PUBLICATIONS), ids=str)
def test_only_the_owner_publishes(service: str, topic: str) -> None:
    for v in VEHICLES:
        owner = f"vehicle-{v}" if service == "vehicle" else service
        publishers = {r for r in ROLES if may(r, "ingress", "put", f"auv/{v}/{service}/{topic}")}
        assert publishers == {owner, "replay"}


def test_the_truth_reaches_the_simulator_and_the_recorder_alone() -> None:
    for v in VEHICLES:
        truth = f"auv/{v}/world/truth"
        askers = {r for r in ROLES if may(r, "ingress", "query", truth)}
        assert askers == {f"vehicle-{v}"}
        readers = {r for r in ROLES if may(r, "egress", "put", f"{truth}/reply")}
        assert readers == {"recorder"}
        states = {r for r in ROLES if may(r, "egress", "put", f"auv/{v}/vehicle/state")}
        assert states == {"recorder", "foxglove", "operator", "observer"}


def test_the_recorders_storage_faults_reach_the_readers_of_vehicle_events() -> None:
    """``auv/<v>/recorder/events`` (a full disk, ...): the recorder publishes there, and whoever
    reads a vehicle's events reads them too; the vehicles and the services do not."""
    for v in VEHICLES:
        events = f"auv/{v}/recorder/events"
        assert may("recorder", "ingress", "put", events)
        vehicle_readers = {r for r in ROLES if may(r, "egress", "put", f"auv/{v}/vehicle/events")}
        readers = {r for r in ROLES if may(r, "egress", "put", events)}
        assert readers == vehicle_readers == {"recorder", "foxglove", "operator", "observer"}
        assert not may(f"vehicle-{v}", "ingress", "put", events)


def test_only_an_operator_starts_a_mission_and_only_its_own_vehicle_is_asked_for() -> None:
    assert {r for r in ROLES if may(r, "ingress", "query", "auv/auv1/vehicle/start")} == {"operator"}
    assert may("vehicle-auv1", "ingress", "query", "auv/auv1/route_planner/plan/~route_planner-h-1")
    assert not may("vehicle-auv1", "ingress", "query", "auv/auv2/route_planner/plan")
    assert not may("vehicle-auv1", "ingress", "liveliness_token", "auv/@fleet/auv2/vehicle-auv2-h-1")
    assert not may("path_planner", "ingress", "liveliness_token", "auv/@alive/route_planner/x")


def test_every_role_learns_what_is_declared_and_who_is_alive() -> None:
    for role in ROLES:
        assert may(role, "egress", "declare_subscriber", "auv/**")
        assert may(role, "egress", "liveliness_token", "auv/@alive/world/world-h-1")
        assert may(role, "ingress", "liveliness_query", "auv/@alive/*/*")
        assert may(role, "ingress", "query", "auv/@status/*/*")


def test_init_writes_configs_that_zenoh_reads(tmp_path: Path) -> None:
    written = writer.init(tmp_path / "s", VEHICLES, listen="tcp/0.0.0.0:7447", connect="tcp/10.0.0.5:7447")
    assert written.roles == security.roles(VEHICLES)
    for role in ["router", *written.roles]:
        zenoh.Config.from_file(str(tmp_path / "s" / f"{role}.json5"))
    router = json.loads((tmp_path / "s" / "router.json5").read_text().split("\n", 1)[1])
    assert router["listen"]["endpoints"] == ["tcp/0.0.0.0:7447"]
    assert router["access_control"]["default_permission"] == "deny"
    observer = json.loads((tmp_path / "s" / "observer.json5").read_text().split("\n", 1)[1])
    assert observer["connect"]["endpoints"] == ["tcp/10.0.0.5:7447"]
    assert observer["scouting"]["gossip"]["enabled"] is False
    passwords = dict(line.split(":") for line in (tmp_path / "s" / "passwords.txt").read_text().splitlines())
    assert passwords["observer"] == observer["transport"]["auth"]["usrpwd"]["password"]
    assert len(set(passwords.values())) == len(passwords)


def test_init_with_tls_signs_a_certificate_per_role(tmp_path: Path) -> None:
    folder = tmp_path / "s"
    writer.init(folder, ["auv1"], tls=True, hosts=["router.example", "10.0.0.5"], mount="/etc/auv")
    ca = x509.load_pem_x509_certificate((folder / "tls" / "ca.pem").read_bytes())
    router = x509.load_pem_x509_certificate((folder / "tls" / "router.pem").read_bytes())
    router.verify_directly_issued_by(ca)
    names = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert names.get_values_for_type(x509.DNSName) == ["router.example"]
    for role in security.roles(["auv1"]):
        cert = x509.load_pem_x509_certificate((folder / "tls" / f"{role}.pem").read_bytes())
        cert.verify_directly_issued_by(ca)
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == role
    config = json.loads((folder / "vehicle-auv1.json5").read_text().split("\n", 1)[1])
    assert config["connect"]["endpoints"] == ["tls/127.0.0.1:7447"]
    assert config["transport"]["link"]["tls"]["connect_certificate"] == "/etc/auv/tls/vehicle-auv1.pem"
    acl = json.loads((folder / "router.json5").read_text().split("\n", 1)[1])["access_control"]
    assert {"id": "observer", "usernames": ["observer"], "cert_common_names": ["observer"]} in acl["subjects"]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"vehicles": ["a/b"]}, "--vehicles"),
        ({"vehicles": ["auv1"], "listen": "udp/1.2.3.4:7447"}, "--listen"),
        ({"vehicles": ["auv1"], "tls": True, "listen": "tcp/127.0.0.1:7447"}, "--listen"),
    ],
)
def test_init_names_the_bad_field(tmp_path: Path, kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(InputError) as info:
        writer.init(tmp_path / "s", **kwargs)  # type: ignore[arg-type]
    assert info.value.field == field


def test_init_does_not_write_over_a_folder_unless_forced(tmp_path: Path) -> None:
    writer.init(tmp_path, ["auv1"])
    old = (tmp_path / "passwords.txt").read_text()
    with pytest.raises(InputError) as info:
        writer.init(tmp_path, ["auv1"])
    assert info.value.field == "DIR"
    writer.init(tmp_path, ["auv1"], force=True)
    assert (tmp_path / "passwords.txt").read_text() != old
