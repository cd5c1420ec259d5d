"""System tests: the real service processes on loopback, talking through a Zenoh router.

Each supervisor hosts its router on a free TCP port of 127.0.0.1 (multicast scouting and shared
memory are off in :class:`auv_mission.common.bus.BusOptions`) and starts the services as child processes.
One supervisor is shared by the tests that do not disturb it (a whole mission, a late mission,
every queryable); the kill test has its own. Fixtures stop every child even when a test fails.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from auv_mission.cli import main
from auv_mission.common.bus import QUERIES, SERVICES, Bus, BusOptions, key
from auv_mission.common.messages import Body, Message, decode, encode
from auv_mission.fuzz import GOOD
from auv_mission.recording import UNDECODABLE, read_recording
from auv_mission.run import run_mission
from auv_mission.supervisor import (
    Child,
    Supervisor,
    endpoint_reachable,
    free_endpoint,
    serve_command,
    wait_for_children,
)

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

ROOT = Path(__file__).resolve().parents[2]
SMALL = ROOT / "scenarios" / "small.toml"
LATE = ROOT / "scenarios" / "late.toml"
PROBE = "probe"
"""The vehicle name of the queryable tests (its own world, apart from the missions' ``auv1``)."""
GARBAGE = b"\x00garbage"
READY_S = 60.0
MISSION_S = 120.0

# Every message type a mission puts on the bus (requests and replies of every query included).
MISSION_TYPES = {
    "world.load",
    "world.loaded",
    "empty",
    "world.map",
    "world.currents",
    "world.graph",
    "world.truth",
    "sonar.ping",
    "sonar.contacts",
    "route.request",
    "route.reply",
    "path.request",
    "path.reply",
    "mission.start",
    "mission.started",
    "vehicle.state",
    "mission.event",
    "mission.summary",
}

# A small path problem in open water (tests/path_planner/test_grid.py's BASE).
PATH_PROBLEM: dict[str, Any] = {
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
}


def started_supervisor(supervisor: Supervisor) -> Supervisor:
    """``supervisor`` started and ready (the caller stops it, also when this raises)."""
    supervisor.start()
    supervisor.wait_ready(READY_S)
    return supervisor


@pytest.fixture(scope="module")
def supervisor(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Supervisor]:
    """The router, the four services and the fleet service, shared by the tests that do not
    disturb them."""
    shared = Supervisor(free_endpoint(), (*SERVICES, "fleet"), log_dir=tmp_path_factory.mktemp("shared-logs"))
    try:
        yield started_supervisor(shared)
    finally:
        shared.stop()


@pytest.fixture(scope="module")
def default_mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper's mission (seed 1) flown by ``run_mission`` with a supervisor of its own; its folder.

    Its own supervisor, not the shared one: with a supervisor already up, ``run_mission`` adds a
    recorder and SIGTERMs it as soon as its own client has the summary, and the recorder may not
    have received the summary yet (it then misses from the MCAP, about 1 run in 12 here). With its
    own supervisor the recorder is stopped after the services have exited.
    """
    out = tmp_path_factory.mktemp("default-mission")
    run_mission(None, 1, out, free_endpoint(), show_progress=False)
    return out


@pytest.fixture(scope="module")
def probe(supervisor: Supervisor) -> Iterator[Bus]:
    """A client session of the test vehicle ``probe``."""
    bus = Bus(BusOptions(connect=(supervisor.endpoint,), vehicle=PROBE))
    try:
        yield bus
    finally:
        bus.close()


# -- a whole mission --------------------------------------------------------------------------
def test_default_mission_succeeds_through_the_bus(default_mission: Path) -> None:
    for name in ("mission.mcap", "summary.json", "mission.png"):
        assert (default_mission / name).is_file(), name
        assert (default_mission / name).stat().st_size > 0, name
    summary = json.loads((default_mission / "summary.json").read_text())
    assert summary["success"] is True, summary.get("error", summary["outcome"])
    assert summary["outcome"] == "goal"
    assert summary["seed"] == 1
    assert summary["remaining_s"] > 0.0
    assert len(summary["routes"]) >= 1
    assert len(summary["edges"]) >= 1
    assert summary["planner_calls"], "no planner answered"


def test_the_default_mission_under_security_flies_as_without(default_mission: Path, tmp_path: Path) -> None:
    """``run --security`` (docs/security.md): every process authenticated, every message checked
    by the router's default-deny rules; the same route, tasks and flown edges as without. Only
    what the measured CPU moves may differ (each plan's CPU time is charged to the mission clock)."""
    endpoint = free_endpoint()
    assert main(["security", "init", str(tmp_path / "security"), "--listen", endpoint]) == 0
    out = tmp_path / "secured"
    assert (
        main(["run", "--seed", "1", "--security", str(tmp_path / "security"), "--out", str(out), "--quiet"])
        == 0
    )
    plain, secured = (json.loads((d / "summary.json").read_text()) for d in (default_mission, out))
    for field in ("outcome", "success", "tasks_done", "weight", "reroutes"):
        assert secured[field] == plain[field], field
    assert [(e["u"], e["v"], e.get("task")) for e in secured["edges"]] == [
        (e["u"], e["v"], e.get("task")) for e in plain["edges"]
    ]
    assert secured["remaining_s"] == pytest.approx(
        plain["remaining_s"], abs=5.0
    )  # the CPU charged: ~1 s here
    assert read_recording(out / "mission.mcap").complete


def test_recording_holds_every_message_type_of_the_mission(default_mission: Path) -> None:
    recording = read_recording(default_mission / "mission.mcap")
    assert recording.complete is True, recording.warning
    types = {m.type for m in recording.messages}
    assert types >= MISSION_TYPES, f"missing from the recording: {sorted(MISSION_TYPES - types)}"
    for recorded in recording.messages:
        if recorded.type == UNDECODABLE:
            continue
        message = recorded.message
        assert message is not None, f"{recorded.key}: a {recorded.type} payload does not decode"
        assert message.type == recorded.type, recorded.key
    versions = recording.metadata["versions"]
    for name in ("python", "auv-mission", "eclipse-zenoh", "mcap", "msgpack", "numpy"):
        assert versions.get(name), name
    assert versions.get("commit"), "no commit in the metadata"
    assert recording.metadata["mission"]["seed"] == "1"
    assert recording.metadata["mission"]["vehicle"] == "auv1"
    assert "scenario.toml" in recording.attachments  # empty: the paper's defaults
    summaries = [m.message for m in recording.messages if m.type == "mission.summary"]
    assert len(summaries) == 1
    assert summaries[0] is not None
    assert summaries[0].body["summary"]["success"] is True


# -- a late mission ---------------------------------------------------------------------------
def test_late_mission_reroutes_and_still_arrives_on_time(supervisor: Supervisor, tmp_path: Path) -> None:
    summary = run_mission(LATE, None, tmp_path, supervisor.endpoint, show_progress=False)
    late_edges = [e for e in summary["edges"] if e["t_path_s"] > e["t_exp_s"]]
    assert late_edges, "no edge took longer than expected: the scenario does not run late"
    reasons = [r["reason"] for r in summary["routes"]]
    assert summary["reroutes"] >= 1 or {"late", "behind"} & set(reasons), reasons
    assert summary["success"] is True, (summary["outcome"], reasons)
    assert summary["outcome"] == "goal"
    assert summary["remaining_s"] >= 0.0
    assert json.loads((tmp_path / "summary.json").read_text())["reroutes"] == summary["reroutes"]
    recording = read_recording(tmp_path / "mission.mcap")
    assert recording.complete is True, recording.warning
    assert recording.attachments["scenario.toml"] == LATE.read_bytes()
    assert recording.metadata["mission"]["scenario_file"] == str(LATE)


def test_run_reports_a_recording_that_lacks_the_mission_summary(
    supervisor: Supervisor,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Before: ``run`` dropped the recorder's miss and exited 0 with a recording cut before its end."""
    monkeypatch.setattr("auv_mission.run._wait_for_recording", lambda path, mission, timeout_s=10.0: False)
    argv = ["run", "--scenario", str(SMALL), "--seed", "7", "--out", str(tmp_path), "--quiet"]
    code = main([*argv, "--endpoint", supervisor.endpoint])
    assert code == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["success"] is True
    assert summary["recording_complete"] is False
    assert "does not hold the mission's summary" in summary["recording_warning"]
    assert "does not hold the mission's summary" in capsys.readouterr().err


def test_run_beside_a_second_recorder_records_the_whole_mission(
    supervisor: Supervisor, tmp_path: Path
) -> None:
    """Before: ``run`` waited for "a recorder", found an operator's archive already on the bus and
    started the mission before its own recorder listened: ``recording = 'auv/auv1/world/load/request':
    holds no such message: the world it flew is not recorded`` (exit 2). It waits for its own."""
    archive = Child(
        "recorder",
        serve_command("recorder", supervisor.endpoint, ["--out", str(tmp_path / "archive.mcap")]),
        tmp_path / "archive.log",
    )
    archive.start()
    try:
        with Bus(BusOptions(connect=(supervisor.endpoint,))) as bus:
            wait_for_children(bus, [archive], READY_S)
        summary = run_mission(SMALL, 7, tmp_path / "out", supervisor.endpoint, show_progress=False)
    finally:
        archive.stop()
    assert summary["success"] is True
    assert summary["recording_complete"] is True
    own = read_recording(tmp_path / "out" / "mission.mcap")
    assert "auv/auv1/world/load/request" in {m.key for m in own.messages}  # from the mission's start
    assert (tmp_path / "out" / "mission.png").stat().st_size > 0  # drawn from the world it recorded
    mine = [m.payload for m in own.messages if m.key.startswith("auv/auv1/")]
    theirs = {m.payload for m in read_recording(tmp_path / "archive.mcap").messages}
    assert set(mine) <= theirs  # the archive recorded the same mission too


STRAIGHT = ROOT / "examples" / "straight_planner" / "straight_planner.py"


def test_a_planner_written_from_the_contracts_alone_flies_a_mission(tmp_path: Path) -> None:
    """examples/straight_planner/ (zenoh and msgpack only) in the path planner's place."""
    commands = {"path_planner": [sys.executable, str(STRAIGHT), "--connect", "{endpoint}"]}
    summary = run_mission(SMALL, 7, tmp_path, free_endpoint(), show_progress=False, commands=commands)
    assert summary["success"] is True, (summary["outcome"], summary.get("error"))
    replies = [
        m.message
        for m in read_recording(tmp_path / "mission.mcap").messages
        if m.key.endswith("/path_planner/plan/reply")
    ]
    assert replies, "the recorder saw no reply of the stand-in planner"
    for reply in replies:
        assert reply is not None
        assert reply.type == "path.reply"
        points = np.asarray(reply.body["points"])
        chord = (points[-1] - points[0]) / np.linalg.norm(points[-1] - points[0])
        off_line = points - points[0] - np.outer((points - points[0]) @ chord, chord)
        assert np.abs(off_line).max() < 1e-6  # straight legs: the stand-in answered, not Firefly
    assert (tmp_path / "logs" / "path_planner.log").is_file()


# -- a planner killed mid-mission ---------------------------------------------------------------
def test_killed_path_planner_is_restarted_and_the_mission_ends(tmp_path: Path) -> None:
    endpoint = free_endpoint()
    mission = "kill-test-1"
    recorder = ["--out", str(tmp_path / "mission.mcap"), "--mission", mission, "--seed", "1"]
    exits: list[tuple[str, int, float]] = []

    def on_restart(name: str, code: int, delay_s: float) -> None:
        exits.append((name, code, time.monotonic()))

    own = Supervisor(endpoint, log_dir=tmp_path / "logs", recorder_args=recorder, on_restart=on_restart)
    bus: Bus | None = None
    try:
        started_supervisor(own)
        bus = Bus(BusOptions(connect=(endpoint,)))
        inbox: queue.Queue[tuple[str, bytes]] = queue.Queue()
        subscriptions = [
            bus.subscribe(key("auv1", "vehicle", t), lambda k, p: inbox.put((k, p)))
            for t in ("state", "summary")
        ]
        path_replies: list[float] = []
        replies = bus.subscribe(
            "auv/auv1/path_planner/plan/reply", lambda k, p: path_replies.append(time.monotonic())
        )
        subscriptions.append(
            replies
        )  # declared before the start query, on the same link: the router has them
        body = {"scenario_toml": "", "seed": 1, "mission": mission}
        started = bus.query(key("auv1", "vehicle", "start"), Message("mission.start", body), timeout_s=30.0)
        assert started.type == "mission.started"
        planner = own.child("path_planner")
        assert planner.process is not None
        killed_pid: int | None = None
        summary: dict[str, Any] | None = None
        deadline = time.monotonic() + MISSION_S
        while summary is None and time.monotonic() < deadline:
            try:
                _, payload = inbox.get(timeout=1.0)
            except queue.Empty:
                continue
            message = decode(payload)
            if message.body.get("mission") != mission:
                continue
            if message.type == "vehicle.state" and killed_pid is None:
                killed_pid = planner.process.pid
                os.kill(killed_pid, signal.SIGKILL)
            elif message.type == "mission.summary":
                summary = dict(message.body["summary"])
        assert killed_pid is not None, "no vehicle.state arrived: the path planner was never killed"
        assert summary is not None, f"no mission.summary within {MISSION_S:g} s after the kill"
        assert planner.restarts >= 1, "the supervisor did not restart the path planner"
        assert exits[0][:2] == ("path_planner", -signal.SIGKILL), exits
        assert planner.process.pid != killed_pid
        restarted_at = exits[0][2]
        assert summary["success"] is True, (summary["outcome"], summary.get("error"))
        assert summary["outcome"] == "goal"
        assert any(t > restarted_at for t in path_replies), "the restarted path planner answered nothing"
        for subscription in subscriptions:
            subscription.undeclare()
    finally:
        if bus is not None:
            bus.close()
        own.stop()


# -- every queryable ----------------------------------------------------------------------------
def raw_get(bus: Bus, key_expr: str, payload: bytes) -> list[bytes]:
    """The reply payloads of one raw ``get`` (retried while nobody answers: a fresh session;
    READY_S only bounds a hang)."""
    deadline = time.monotonic() + READY_S
    while time.monotonic() < deadline:
        replies = list(bus.session.get(key_expr, payload=payload, timeout=30))
        answers = [r.ok.payload.to_bytes() for r in replies if r.ok is not None]
        errors = [r.err.payload.to_string() for r in replies if r.ok is None]
        assert not errors, f"{key_expr}: {errors}"
        if answers:
            return answers
        time.sleep(0.25)
    raise AssertionError(f"{key_expr}: no reply within {READY_S:g} s")


def ask(bus: Bus, service: str, topic: str, message: Message) -> Message:
    """The one reply of ``service/topic`` of the probe vehicle to ``message``."""
    answers = raw_get(bus, key(PROBE, service, topic), encode(message))
    assert len(answers) == 1, f"{service}/{topic}: {len(answers)} replies"
    return decode(answers[0])


@pytest.fixture(scope="module")
def probe_world(probe: Bus) -> Body:
    """The small scenario's world loaded for ``probe``; its graph reply body."""
    load = Message("world.load", {"scenario_toml": SMALL.read_text()})
    loaded = ask(probe, "world", "load", load)
    assert loaded.type == "world.loaded", loaded.body
    graph = ask(probe, "world", "graph", Message("empty", {}))
    assert graph.type == "world.graph", graph.body
    return graph.body


def good_request(service: str, topic: str, graph: Body) -> Message:
    """A valid request of ``service/topic`` for the probe vehicle (small problems)."""
    if (service, topic) == ("world", "load"):
        return Message("world.load", {"scenario_toml": SMALL.read_text()})
    if (service, topic) == ("world", "sonar"):
        problem = graph["problem"]
        start = problem["nodes"][problem["start"]]
        return Message("sonar.ping", {"position_m": [float(x) for x in start]}, 0.0)
    if service == "world":
        return Message("empty", {})
    if service == "route_planner":
        config = {"population": 20, "generations": 20, "restarts": 0}
        return Message("route.request", {"problem": graph["problem"], "seed": 1, "config": config})
    if service == "path_planner":
        return Message("path.request", {"problem": PATH_PROBLEM, "planner": "grid", "alternatives": 0})
    if service == "fleet":
        return Message(QUERIES[(service, topic)][0], GOOD[(service, topic)], 0.0)
    body = {"scenario_toml": SMALL.read_text(), "seed": 7, "mission": "probe-mission"}
    return Message("mission.start", body)


@pytest.mark.parametrize(("service", "topic"), list(QUERIES), ids=lambda s: str(s))
def test_queryable_answers_garbage_with_an_error_then_serves(
    probe: Bus, probe_world: Body, service: str, topic: str
) -> None:
    key_expr = key(PROBE, service, topic)
    [garbage] = raw_get(probe, key_expr, GARBAGE)
    error = decode(garbage)
    assert error.type == "error", error
    assert error.body["error"], error.body
    assert error.body.get("field") == "payload", error.body

    summaries: queue.Queue[bytes] = queue.Queue()
    if service == "vehicle":  # the probe mission flies in the background: wait for its end
        probe.subscribe(key(PROBE, "vehicle", "summary"), lambda k, p: summaries.put(p))  # before the start
    if service == "fleet" and topic != "join":  # the fleet's requests come from a member
        ask(probe, "fleet", "join", good_request("fleet", "join", probe_world))
    request = good_request(service, topic, probe_world)
    reply = ask(probe, service, topic, request)
    assert reply.type == QUERIES[(service, topic)][1], reply.body
    assert reply.id == request.id
    check_reply(reply, probe_world)
    if service == "vehicle":
        assert reply.body["mission"] == "probe-mission"
        try:
            summary = decode(summaries.get(timeout=MISSION_S))
        except queue.Empty:
            pytest.fail(f"the probe mission sent no summary within {MISSION_S:g} s")
        assert summary.body["mission"] == "probe-mission"
        assert "outcome" in summary.body["summary"]


def check_reply(reply: Message, graph: Body) -> None:
    """What each good reply must hold beyond its type."""
    body = reply.body
    if reply.type == "world.loaded":
        assert (body["scenario"], body["seed"]) == ("small", 7)
    elif reply.type == "world.map":
        assert body["values"].ndim == 2
        assert body["values"].size > 0
    elif reply.type == "world.graph":
        assert body["problem"] == graph["problem"]
    elif reply.type == "world.truth":
        assert body["navigable"].dtype == np.bool_
        assert body["navigable"].any()
    elif reply.type == "sonar.contacts":
        assert len(body["ids"]) == len(body["radii_m"]) == len(body["centers_m"])
    elif reply.type == "route.reply":
        assert body["feasible"] is True, body
        assert len(body["edge_times_s"]) == len(body["nodes"]) - 1
    elif reply.type == "path.reply":
        assert body["safe"] is True, body["reason"]
        assert np.allclose(body["points"][0], PATH_PROBLEM["start"])
        assert np.allclose(body["points"][-1], PATH_PROBLEM["goal"])


# -- bad input starts nothing ---------------------------------------------------------------------
def test_run_with_a_missing_scenario_exits_2_and_starts_nothing(tmp_path: Path) -> None:
    endpoint = free_endpoint()
    out = tmp_path / "out"
    command = Path(sys.executable).with_name("auv-mission")
    argv = [str(command), "run", "--scenario", "/nonexistent.toml", "--out", str(out), "--endpoint", endpoint]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "/nonexistent.toml" in lines[0]
    assert lines[0].startswith("auv-mission: error:")
    assert done.stdout == ""
    assert not out.exists(), "the output folder was created"
    assert not endpoint_reachable(endpoint), "something listens on the endpoint"


def test_up_detach_serves_a_mission_and_down_stops_everything(tmp_path: Path) -> None:
    endpoint = free_endpoint()
    command = [sys.executable, "-m", "auv_mission"]
    env = {**os.environ, "XDG_STATE_HOME": str(tmp_path / "state")}  # where its logs go by default
    up = subprocess.run(
        [*command, "up", "--detach", "--endpoint", endpoint],
        capture_output=True,
        text=True,
        timeout=90,
        env=env,
    )
    try:
        assert up.returncode == 0, up.stderr
        assert endpoint_reachable(endpoint)
        again = subprocess.run(
            [*command, "up", "--endpoint", endpoint], capture_output=True, text=True, timeout=30
        )
        assert again.returncode == 2  # the endpoint is taken: said at once, nothing started
        assert "--endpoint" in again.stderr
        summary = run_mission(ROOT / "scenarios" / "small.toml", 7, tmp_path, endpoint, show_progress=False)
        assert summary["success"] is True
        assert endpoint_reachable(endpoint)  # the mission used the running supervisor and left it up
    finally:
        down = subprocess.run(
            [*command, "down", "--endpoint", endpoint], capture_output=True, text=True, timeout=60
        )
    assert down.returncode == 0, down.stderr
    assert not endpoint_reachable(endpoint)
    logs = sorted(p.name for p in (tmp_path / "state" / "auv-mission" / "logs").glob("*/*.log"))
    assert logs == sorted(f"{name}.log" for name in (*SERVICES, "router"))  # without --log-dir too
