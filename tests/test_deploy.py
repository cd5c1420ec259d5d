"""compose.yaml and the Dockerfile, checked statically (no Docker engine runs here)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

import yaml

from auv_mission.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]


def _compose() -> dict[str, Any]:
    data = yaml.safe_load((ROOT / "compose.yaml").read_text())
    assert isinstance(data, dict)
    return data


ROUTER_IMAGE = "eclipse/zenoh:"


def _ours() -> dict[str, Any]:
    """The services built from the project image (all but the zenohd router)."""
    return {
        n: s for n, s in _compose()["services"].items() if not s.get("image", "").startswith(ROUTER_IMAGE)
    }


def test_a_zenohd_router_that_the_services_connect_to() -> None:
    services = _compose()["services"]
    router = services["router"]
    assert router["image"].startswith(ROUTER_IMAGE)
    assert "tcp/0.0.0.0:7447" in router["command"]
    serving = {n: s for n, s in _ours().items() if s["command"][0] == "serve"}
    assert {s["command"][1] for s in serving.values()} >= {
        "world",
        "route_planner",
        "path_planner",
        "vehicle",
        "recorder",
    }
    for name, service in serving.items():
        command = service["command"]
        assert command[command.index("--connect") + 1] == "tcp/router:7447", name
        assert "router" in service["depends_on"], name
    mission = _ours()["mission"]["command"]
    assert mission[0] == "run"
    assert mission[mission.index("--endpoint") + 1] == "tcp/router:7447"


def test_every_long_running_container_restarts_and_its_log_rotates() -> None:
    """The router may die and come back (every service reconnects by itself); no log grows
    without bound (docs/deployment.md, When something fails)."""
    for name, service in _compose()["services"].items():
        if "job" not in service.get("profiles", []):
            assert service.get("restart") in ("always", "unless-stopped"), name
        options = service.get("logging", {}).get("options", {})
        assert options.get("max-size"), name
        assert int(options.get("max-file", "0")) >= 2, name


def test_the_fleet_profile_has_the_fleet_service_and_a_process_per_vehicle() -> None:
    services = _ours()
    assert services["fleet"]["command"][:2] == ["serve", "fleet"]
    names = [n for n in ("auv1", "auv2", "auv3") if n in services]
    assert len(names) == 3
    for name in names:
        command = services[name]["command"]
        assert command[:2] == ["serve", "vehicle"]
        assert command[command.index("--vehicle") + 1] == name
        assert "--only-vehicle" in command
        assert services[name]["profiles"] == ["fleet"]
    mission = services["fleet-mission"]
    assert set(mission["depends_on"]) >= {"fleet", *names}
    scenario = mission["command"][mission["command"].index("--scenario") + 1]
    fleet = tomllib.loads((ROOT / scenario.replace("/app/", "")).read_text())["fleet"]
    assert fleet["count"] == len(names)


def test_every_service_runs_an_existing_command() -> None:
    services = _ours()
    assert services
    parser = build_parser()
    for name, service in services.items():
        command = service["command"]
        assert isinstance(command, list), name
        args = parser.parse_args(command)  # exits (fails the test) on an unknown command or option
        assert callable(args.func), name


def test_services_use_the_project_image_and_mount_what_they_name() -> None:
    for name, service in _ours().items():
        assert service["build"] == ".", name
        mounts = {v.split(":")[1] for v in service["volumes"]}
        for arg in service["command"]:
            if arg.startswith("/"):
                assert any(arg.startswith(m + "/") for m in mounts), f"{name}: {arg} is not on a volume"
        for volume in service["volumes"]:
            source = volume.split(":")[0]
            if source != "./out":
                assert (ROOT / source).exists(), f"{name}: {source}"


def test_dockerfile_copies_what_exists_and_runs_the_console_script() -> None:
    text = (ROOT / "Dockerfile").read_text()
    for line in text.splitlines():
        if line.startswith("COPY "):
            for source in line.split()[1:-1]:
                assert (ROOT / source).exists(), source
    assert re.search(r'^ENTRYPOINT \["auv-mission"\]$', text, re.M)
    assert "requirements.lock" in text


def test_every_package_folder_is_in_the_wheel() -> None:
    """pyproject.toml lists the packages (package-dir maps folders to import names): a new folder
    left out of the list would be missing from an installed copy only."""
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    folders = {
        "auv_mission": "auv_mission",
        "common": "auv_mission.common",
        "services": "auv_mission.services",
    }
    found = set()
    for folder, name in folders.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            inner = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((name, *inner)))
    assert set(setuptools["packages"]) == found
    assert setuptools["package-dir"] == {name: folder for folder, name in folders.items()}


def test_the_live_profile_serves_foxglove_on_its_port() -> None:
    live = _ours()["foxglove"]
    assert live["profiles"] == ["live"]
    command = live["command"]
    assert command[:2] == ["serve", "foxglove"]
    port = command[command.index("--port") + 1]
    assert command[command.index("--host") + 1] == "0.0.0.0"  # reachable from outside the container
    assert f"{port}:{port}" in live["ports"]


def _secure() -> dict[str, Any]:
    data = yaml.safe_load((ROOT / "compose.secure.yaml").read_text())
    assert isinstance(data, dict)
    return data


def test_the_secure_override_gives_every_service_its_credentials_and_no_endpoint(tmp_path: Path) -> None:
    """compose.secure.yaml over compose.yaml: every process of ours reads the folder that the init
    command in its header writes, connects where its role's config says, and the vehicle
    processes fly one vehicle each; the router loads the rules."""
    from auv_mission.cli import main
    from auv_mission.common.security import role_of

    base, secure = _compose()["services"], _secure()["services"]
    init = re.search(r"auv-mission (security init .*)", (ROOT / "compose.secure.yaml").read_text())
    assert init is not None
    words = init.group(1).split()
    words[2] = str(tmp_path / "security")  # the folder
    mount = words[words.index("--mount") + 1]
    assert main(words) == 0
    assert secure["router"]["command"] == ["--config", f"{mount}/router.json5"]
    assert f"./security:{mount}:ro" in secure["router"]["volumes"]
    parser = build_parser()
    for name in _ours():
        if name == "world-render":  # it opens no session
            continue
        override = secure[name]
        assert override["environment"]["AUV_MISSION_SECURITY"] == mount, name
        assert override["environment"]["AUV_ZENOH_CONNECT"] == "", name
        assert f"./security:{mount}:ro" in override["volumes"], name
        command = override["command"]
        assert "--connect" not in command, name
        assert "--endpoint" not in command, name
        assert command[:2] == base[name]["command"][:2], name
        args = parser.parse_args(command)
        if command[0] == "serve":
            if command[1] == "vehicle":
                assert args.only_vehicle, name
            role = role_of(command[1], args.vehicle)
        else:
            role = "operator"
        assert (tmp_path / "security" / f"{role}.json5").is_file(), (name, role)
