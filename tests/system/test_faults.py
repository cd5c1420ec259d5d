"""Processes that die: a mission survives a world service killed mid-mission, ``run`` reports a
vehicle killed mid-mission within seconds, SIGTERM to ``run`` stops every child, and no child
outlives a supervisor that was killed (real processes on loopback)."""

from __future__ import annotations

import json
import os
import queue
import random
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from support import until

from auv_mission import replay
from auv_mission.common.bus import SERVICES, Bus, BusOptions, key
from auv_mission.common.messages import Message, decode
from auv_mission.common.validation import InputError
from auv_mission.recording import piece_path, pieces_of, read_piece, read_recording
from auv_mission.run import run_mission
from auv_mission.supervisor import (
    ORPHAN_GRACE_S,
    Child,
    Supervisor,
    endpoint_reachable,
    free_endpoint,
    pid_file,
    read_pid_file,
    serve_command,
    wait_for_children,
)

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

AUV_MISSION = [sys.executable, "-m", "auv_mission"]


def gone(pid: int, timeout_s: float) -> bool:
    """Whether process ``pid`` ends (or is a zombie) within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split()[2]
        except OSError:
            return True
        if state == "Z":
            return True
        time.sleep(0.1)
    return False


def first_state(bus: Bus, vehicle: str = "auv1") -> queue.Queue[bytes]:
    """A queue that receives the vehicle's states (the caller keeps the subscription alive)."""
    states: queue.Queue[bytes] = queue.Queue()
    bus.subscribe(key(vehicle, "vehicle", "state"), lambda k, p: states.put(p))
    return states


def kill_mid_mission(name: str, tmp_path: Path) -> tuple[dict[str, Any], Supervisor, float]:
    """Fly the paper's mission through a supervisor of its own and SIGKILL service ``name`` at
    the vehicle's first state; the summary, the (stopped) supervisor, and the seconds from the
    kill to the end of ``run_mission``."""
    own = Supervisor(free_endpoint(), log_dir=tmp_path / "logs")
    result: list[dict[str, Any]] = []
    try:
        own.start()
        own.wait_ready(60.0)
        with Bus(BusOptions(connect=(own.endpoint,))) as bus:
            states = first_state(bus)
            flying = threading.Thread(
                target=lambda: result.append(
                    run_mission(None, 1, tmp_path / "out", own.endpoint, show_progress=False)
                )
            )
            flying.start()
            decode(states.get(timeout=60.0))
            victim = own.child(name).process
            assert victim is not None
            os.kill(victim.pid, signal.SIGKILL)
            killed = time.monotonic()
            flying.join(timeout=120.0)
            ended_s = time.monotonic() - killed
    finally:
        own.stop()
    assert result, "run_mission did not return"
    return result[0], own, ended_s


def test_a_world_service_killed_mid_mission_is_restarted_and_the_mission_succeeds(tmp_path: Path) -> None:
    """Before: restarted empty, the next ping failed with "no world loaded" and so did the mission."""
    summary, own, _ = kill_mid_mission("world", tmp_path)
    assert summary["success"] is True, (summary["outcome"], summary.get("error"))
    assert own.child("world").restarts >= 1
    assert "lost its world; loading it again" in (tmp_path / "logs" / "vehicle.log").read_text()


def test_a_vehicle_killed_mid_mission_is_reported(tmp_path: Path) -> None:
    """Before: ``run`` waited for a summary that never came (until it was killed itself). Now it
    sees the vehicle's process gone (its pid, from its instance's name) at its next look, every
    second: the mission ends ``error`` (kill_mid_mission's join only bounds a hang)."""
    summary, _, reported_s = kill_mid_mission("vehicle", tmp_path)
    assert summary["outcome"] == "error"
    assert "is gone: the mission is lost" in summary["error"]
    print(f"run reported the vehicle gone {reported_s:.1f} s after the kill")  # pytest -s
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["outcome"] == "error"


def test_sigterm_to_run_stops_every_process_it_started(tmp_path: Path) -> None:
    """Before: the five children ran on and answered the next mission on the same port (now six:
    the router is a child too)."""
    endpoint = free_endpoint()
    argv = [*AUV_MISSION, "run", "--out", str(tmp_path), "--endpoint", endpoint, "--quiet"]
    with subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as run:
        with Bus(BusOptions(connect=(endpoint,))) as bus:
            bus.wait_for({*SERVICES, "recorder", "router"}, timeout_s=60.0)
            pids = {int(name.rpartition("-")[2]) for name in bus.instances()}
        run.send_signal(signal.SIGTERM)
        assert run.wait(timeout=30.0) == 128 + signal.SIGTERM
    assert len(pids) == len(SERVICES) + 2
    assert all(gone(pid, 10.0) for pid in pids), "a child outlived run"
    assert not endpoint_reachable(endpoint)


@pytest.mark.parametrize("when", ["ready", "starting"])
def test_no_child_outlives_a_supervisor_that_was_killed(when: str, tmp_path: Path) -> None:
    """Before: SIGKILL of ``up`` left its children running, serving whatever router came next.

    Killed ``starting``: its children may still be connecting to the router that went with it,
    blocked where no stop is seen; they end at the latest ``ORPHAN_GRACE_S`` after."""
    endpoint = free_endpoint()
    env = {**os.environ, "XDG_STATE_HOME": str(tmp_path / "state")}
    with subprocess.Popen(
        [*AUV_MISSION, "up", "--endpoint", endpoint], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env
    ) as up:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            status = read_pid_file(endpoint)
            if status is not None and (when == "starting" or status.get("ready")):
                break
            time.sleep(0.02)
        assert status is not None, "the supervisor did not come up"
        children = [int(c["pid"]) for c in status["children"].values()]
        up.send_signal(signal.SIGKILL)
        up.wait(timeout=10.0)
    assert len(children) == len(SERVICES) + 1  # and the router
    assert all(gone(pid, ORPHAN_GRACE_S + 5.0) for pid in children), "a child outlived its supervisor"


def test_a_recorder_killed_mid_mission_writes_a_new_piece_and_replay_joins_them(tmp_path: Path) -> None:
    """Before: the restarted recorder wrote mission.mcap anew; the first part of the mission was gone.

    A second recorder that nobody kills records the same bus: what the joined pieces lack of it is
    what the kill lost (its span is printed: ``pytest -s``)."""
    out = tmp_path / "mission.mcap"
    own = Supervisor(
        free_endpoint(), log_dir=tmp_path / "logs", recorder_args=["--out", str(out), "--mission", "m"]
    )
    reference = Child(
        "recorder",
        serve_command("recorder", own.endpoint, ["--out", str(tmp_path / "ref.mcap")]),
        tmp_path / "ref.log",
    )
    try:
        own.start()
        reference.start()
        own.wait_ready(60.0)
        with Bus(BusOptions(connect=(own.endpoint,))) as bus:
            wait_for_children(bus, [reference], 60.0)
            states = first_state(bus)
            summaries: queue.Queue[bytes] = queue.Queue()
            bus.subscribe(
                key("auv1", "vehicle", "summary"), lambda k, p: summaries.put(p)
            )  # before the start
            bus.query(
                key("auv1", "vehicle", "start"), Message("mission.start", {"scenario_toml": "", "seed": 1})
            )
            decode(states.get(timeout=60.0))
            recorder = own.child("recorder")
            assert recorder.process is not None
            os.kill(recorder.process.pid, signal.SIGKILL)
            assert decode(summaries.get(timeout=120.0)).type == "mission.summary"
            deadline = time.monotonic() + 60.0  # only bounds a hang: both recorders flush every 0.25 s
            while not all(has_summary(p) for p in (piece_path(out, 1), tmp_path / "ref.mcap")):
                assert time.monotonic() < deadline, "a recorder did not write the summary"
                time.sleep(0.05)
    finally:
        own.stop()
        reference.stop()
    assert [p.name for p in pieces_of(out)] == ["mission.mcap", "mission.1.mcap"]
    joined, whole = read_recording(out), read_recording(tmp_path / "ref.mcap")
    assert joined.complete
    types = {m.type for m in joined.messages}
    assert {"world.map", "world.truth", "route.reply", "mission.summary"} <= types  # before and after
    assert replay.mission_summary(joined)["outcome"] == "goal"
    kept = Counter((m.key, m.payload) for m in joined.messages)
    lost = [m for m in whole.messages if kept[(m.key, m.payload)] == 0 or kept.subtract([(m.key, m.payload)])]
    span_s = (max(m.log_time_ns for m in lost) - min(m.log_time_ns for m in lost)) / 1e9 if lost else 0.0
    print(f"recorder killed: {len(lost)} of {len(whole.messages)} messages lost, over {span_s:.2f} s")
    # What was lost is the recorder's gap alone, however long it took to start again: between the
    # last message the killed one wrote and the first the new one did (each recorder notes when it
    # received a message; two subscribers of one router receive it within milliseconds).
    gap_from = read_piece(out).messages[-1].log_time_ns
    gap_to = read_piece(piece_path(out, 1)).messages[0].log_time_ns
    skew_ns = 500_000_000
    outside = [m for m in lost if not gap_from - skew_ns <= m.log_time_ns <= gap_to + skew_ns]
    assert outside == [], f"{len(outside)} messages lost outside the recorder's gap"


@pytest.mark.parametrize("name", ["world", "vehicle"])
def test_a_second_stateful_service_on_the_bus_is_refused_not_raced(name: str, tmp_path: Path) -> None:
    """Before: two worlds (or vehicles) answered the same queries from different states; planners
    may run side by side (they hold none)."""
    own = Supervisor(free_endpoint(), log_dir=tmp_path / "logs")
    try:
        own.start()
        own.wait_ready(60.0)
        second = subprocess.run(
            [*AUV_MISSION, "serve", name, "--connect", own.endpoint],
            capture_output=True,
            text=True,
            timeout=60,
        )
        planner = subprocess.Popen([*AUV_MISSION, "serve", "path_planner", "--connect", own.endpoint])
        try:
            with Bus(BusOptions(connect=(own.endpoint,))) as bus:
                deadline = time.monotonic() + 30.0
                while sum(n.startswith("path_planner/") for n in bus.instances()) < 2:
                    assert time.monotonic() < deadline, "a second path planner was not allowed"
                    time.sleep(0.1)
        finally:
            planner.send_signal(signal.SIGTERM)
            planner.wait(timeout=20.0)
    finally:
        own.stop()
    assert second.returncode == 1
    assert f"{name}: another process serves this bus already ({name}/{name}-" in second.stderr


def processes_connected_to(port: str) -> list[int]:
    """Pids of the processes whose command line connects to ``tcp/127.0.0.1:<port>``."""
    found = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                argv = (proc / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if f"tcp/127.0.0.1:{port}".encode() in argv and not gone(int(proc.name), 0.0):
                found.append(int(proc.name))
    return found


def test_sigterm_to_a_study_ends_each_job_after_its_mission_and_stops_every_process(tmp_path: Path) -> None:
    """Before: SIGTERM killed the study's process and left every job's services running."""
    out = tmp_path / "study"
    small = Path(__file__).resolve().parents[2] / "scenarios" / "small.toml"
    argv = [
        *AUV_MISSION,
        "montecarlo",
        "--runs",
        "20",
        "--jobs",
        "2",
        "--scenario",
        str(small),
        "--out",
        str(out),
    ]
    with subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as study:
        deadline = time.monotonic() + 120.0
        while not (out / "runs.csv").is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert (out / "runs.csv").is_file(), "no mission ended"
        study.send_signal(signal.SIGTERM)
        assert study.wait(timeout=120.0) == 128 + signal.SIGTERM
        assert study.stderr is not None
        assert "the same command flies the rest" in study.stderr.read().decode()
    ports = [p.name for p in (out / "logs").iterdir()]
    assert len(ports) == 2
    for port in ports:
        assert not endpoint_reachable(f"tcp/127.0.0.1:{port}")
        assert processes_connected_to(port) == []
    with (out / "runs.csv").open() as rows:
        assert 1 <= len(rows.readlines()) - 1 < 20  # the header, then the missions flown


def test_run_and_down_share_the_endpoints_state_file(tmp_path: Path) -> None:
    """A second run on a running run's endpoint refuses with the reason; down stops that run."""
    endpoint = free_endpoint()
    first_argv = [*AUV_MISSION, "run", "--out", str(tmp_path / "first"), "--endpoint", endpoint, "--quiet"]
    with subprocess.Popen(first_argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as first:
        deadline = time.monotonic() + 60.0
        while not ((state := read_pid_file(endpoint)) or {}).get("ready") and time.monotonic() < deadline:
            time.sleep(0.1)
        assert state is not None
        assert state["kind"] == "run"
        assert state["pid"] == first.pid
        second = subprocess.run(
            [*AUV_MISSION, "run", "--out", str(tmp_path / "second"), "--endpoint", endpoint],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert second.returncode == 2
        assert f"another auv-mission run (pid {first.pid}) flies a mission there" in second.stderr
        assert not (tmp_path / "second").exists()
        down = subprocess.run(
            [*AUV_MISSION, "down", "--endpoint", endpoint], capture_output=True, text=True, timeout=60
        )
        assert down.returncode == 0, down.stderr
        assert first.wait(timeout=30.0) == 128 + signal.SIGTERM
    assert read_pid_file(endpoint) is None
    assert not endpoint_reachable(endpoint)


def test_down_after_a_crash_stops_what_the_dead_supervisor_left(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    endpoint = free_endpoint()
    left = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)", "--connect", endpoint])
    try:
        dead = subprocess.run(
            [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
        )
        state = {
            "endpoint": endpoint,
            "kind": "up",
            "pid": int(dead.stdout),
            "children": {"world": {"pid": left.pid}},
        }
        pid_file(endpoint).write_text(json.dumps(state))
        down = subprocess.run(
            [*AUV_MISSION, "down", "--endpoint", endpoint], capture_output=True, text=True, timeout=60
        )
        assert down.returncode == 0, down.stderr
        assert "had died: stopped 1 processes it left" in down.stderr
        assert left.wait(timeout=10.0) == -signal.SIGTERM
        assert not pid_file(endpoint).exists()
    finally:
        if left.poll() is None:
            left.kill()


def has_summary(path: Path) -> bool:
    """Whether the recording ``path`` holds a mission summary yet."""
    try:
        return any(m.type == "mission.summary" for m in read_piece(path).messages)
    except InputError:  # not created yet
        return False


def recorded(path: Path) -> list[bytes]:
    """The payloads ``path`` holds so far (none before the recorder has created it)."""
    try:
        return [m.payload for m in read_recording(path).messages]
    except InputError:
        return []


def test_a_recorder_started_again_by_someone_else_writes_on_beside_what_was_recorded(tmp_path: Path) -> None:
    """Before: a recorder that compose (or an operator) started again opened ``bus.mcap`` anew:
    everything recorded before was gone. Now it writes the next piece and leaves the first."""
    endpoint = free_endpoint()
    out = tmp_path / "bus.mcap"
    with (
        Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))),
        Bus(BusOptions(connect=(endpoint,))) as bus,
    ):
        for life in ("first", "second"):
            recorder = Child(
                "recorder", serve_command("recorder", endpoint, ["--out", str(out)]), tmp_path / "r.log"
            )
            recorder.start()
            wait_for_children(bus, [recorder], 60.0)
            assert bus.subscribed("auv/auv1/test/mark", 60.0)
            bus.publish_bytes("auv/auv1/test/mark", life.encode())
            deadline = time.monotonic() + 60.0  # only bounds a hang: the recorder flushes every 0.25 s
            while life.encode() not in recorded(out):
                assert time.monotonic() < deadline, f"{life} not recorded"
                time.sleep(0.05)
            recorder.stop()
    assert [p.name for p in pieces_of(out)] == ["bus.mcap", "bus.1.mcap"]
    assert [m.payload for m in read_recording(out).messages if m.key == "auv/auv1/test/mark"] == [
        b"first",
        b"second",
    ]


def test_a_long_recording_goes_on_in_pieces_each_finished_and_nothing_lost(tmp_path: Path) -> None:
    """Before: one file for as long as the recorder ran, the writer's index for its summary
    growing with it (the soak's reference recorder: +10 % of memory in its second hour). Past
    ``--piece-mb`` a piece is finished (summary, footer: the mcap library's ``make_reader`` reads
    it) and the recording goes on in the next; ``read_recording`` joins them, nothing lost."""
    endpoint = free_endpoint()
    out = tmp_path / "long.mcap"
    batches = [
        [random.Random(b * 100 + n).randbytes(2000) for n in range(60)] for b in range(4)
    ]  # 120 kB each
    router = Bus(BusOptions(mode="router", connect=(), listen=(endpoint,)))
    with router, Bus(BusOptions(connect=(endpoint,))) as bus:
        argv = ["--out", str(out), "--piece-mb", "0.1"]
        recorder = Child("recorder", serve_command("recorder", endpoint, argv), tmp_path / "r.log")
        recorder.start()
        try:
            wait_for_children(bus, [recorder], 60.0)
            assert bus.subscribed("auv/auv1/test/mark", 60.0)
            for b, batch in enumerate(batches):
                for payload in batch:
                    bus.publish_bytes("auv/auv1/test/mark", payload)
                # More than a piece's worth: the recorder goes on in a new piece (it looks every second).
                begun = b + 2
                until(lambda: len(pieces_of(out)) >= begun, f"piece {begun - 1} begun", 60.0)  # noqa: B023
        finally:
            recorder.stop()
    pieces = pieces_of(out)
    assert len(pieces) == len(batches) + 1, [p.name for p in pieces]
    for piece in pieces:
        with piece.open("rb") as stream:
            assert make_reader(stream).get_summary() is not None  # finished: a summary and a footer
    recording = read_recording(out)
    assert recording.complete
    assert [m.payload for m in recording.messages if m.key == "auv/auv1/test/mark"] == [
        p for batch in batches for p in batch
    ]
