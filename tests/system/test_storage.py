"""A recorder whose disk fails mid-mission (real processes on loopback, real filesystems): a full
tmpfs, a folder it cannot write, its file deleted, and ``kill -9``. It keeps serving, says so on
stderr and on ``auv/<vehicle>/recorder/events`` (and records that event), the mission flies on to
its summary, and what the file holds reads with the project's reader and with the mcap library's
own (``NonSeekingReader``; ``make_reader`` needs a footer). A full or read-only disk needs a tmpfs
mount (root, as on CI); where mounting is not permitted those tests are skipped."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.stream_reader import StreamReader
from support import library_read, until

from auv_mission.common.bus import Bus, BusOptions, key
from auv_mission.common.messages import Message, decode
from auv_mission.common.validation import InputError
from auv_mission.recording import FAULT, RECORDING, Recording, read_recording
from auv_mission.supervisor import Supervisor, free_endpoint

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

ROOT = Path(__file__).resolve().parents[2]
SMALL = ROOT / "scenarios" / "small.toml"
AUV_MISSION = [sys.executable, "-m", "auv_mission"]
HANG_S = 180.0
"""Every wait below is for a condition; this only guards against a hang."""
EVENTS = key("auv1", "recorder", "events")
MARKS = "auv/auv1/test/mark"
"""The test's own payloads (incompressible, 16 KiB: more than a filesystem page), to know what
reached the file when, and to make the recorder write at once."""


@contextlib.contextmanager
def tmpfs(folder: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` mounted on ``folder`` (unmounted after); skips where mounting is not
    permitted."""
    folder.mkdir(parents=True, exist_ok=True)
    if shutil.which("mount") is None:
        pytest.skip("no mount command: a full or read-only disk needs a tmpfs")
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True, text=True
    )
    if done.returncode != 0:
        reason = done.stderr.strip() or f"exit {done.returncode}"
        pytest.skip(f"mounting a tmpfs is not permitted here ({reason}): a full or read-only disk needs one")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False, capture_output=True)


def remount(folder: Path, mode: str) -> None:
    subprocess.run(["mount", "-o", f"remount,{mode}", str(folder)], check=True, capture_output=True)


def fill(path: Path) -> None:
    """Write ``path`` until its filesystem is full (down to its last page)."""
    with path.open("wb", buffering=0) as stream:
        for block in (1 << 20, 1 << 12):
            data = b"\xff" * block
            with contextlib.suppress(OSError):
                while stream.write(data):
                    pass


def ends_on_a_record(path: Path) -> bool:
    """Whether the file ends where a record (or the closing magic) ends: never inside one."""
    end = 0
    with path.open("rb") as stream:
        try:
            for _ in StreamReader(stream, emit_chunks=True).records:
                end = stream.tell()
            end = stream.tell()
        except Exception:  # the cut
            pass
    return end == path.stat().st_size


def pairs(recording: Recording) -> list[tuple[str, bytes]]:
    return [(m.key, m.payload) for m in recording.messages]


def both_readers_agree(path: Path, complete: bool) -> Recording:
    """The file read both ways: the same messages; a complete file reads to its end with the
    library, a cut one ends on a record and the library raises there."""
    recording = read_recording(path)
    assert recording.complete is complete, recording.warning
    messages, error = library_read(path)
    assert messages == pairs(recording)
    assert (error is None) is complete, error
    assert ends_on_a_record(path)
    return recording


def recorder_events(recording: Recording) -> list[dict[str, Any]]:
    """The recorder's events the recording holds: ``kind`` with the detail."""
    found = []
    for m in recording.messages:
        if m.key == EVENTS and (message := m.message) is not None:
            found.append({"kind": message.body["kind"], **message.body["detail"]})
    return found


def holds(bigger: list[tuple[str, bytes]], smaller: list[tuple[str, bytes]]) -> list[tuple[str, bytes]]:
    """What of ``smaller`` is not in ``bigger`` (as multisets)."""
    left = Counter(bigger)
    missing = []
    for item in smaller:
        if left[item]:
            left[item] -= 1
        else:
            missing.append(item)
    return missing


@pytest.fixture(scope="module")
def supervisor(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Supervisor]:
    """The router and the four services, for every test here (each flies its own mission)."""
    own = Supervisor(free_endpoint(), log_dir=tmp_path_factory.mktemp("logs"))
    try:
        own.start()
        own.wait_ready(60.0)
        yield own
    finally:
        own.stop()


@dataclass
class Mission:
    """A recorder of ``auv/**`` into ``out`` (a real ``serve recorder``), and ``auv-mission run``
    of the small scenario through the supervisor (its own recorder, of the vehicle's keys, into
    ``folder / "run"`` on a healthy disk: the reference of what was on the bus)."""

    supervisor: Supervisor
    out: Path
    folder: Path
    bus: Bus = field(init=False)
    events: queue.Queue[Message] = field(default_factory=queue.Queue)
    states: queue.Queue[bytes] = field(default_factory=queue.Queue)
    summaries: queue.Queue[bytes] = field(default_factory=queue.Queue)
    recorder: subprocess.Popen[bytes] | None = None
    run: subprocess.Popen[str] | None = None
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(11))

    def __post_init__(self) -> None:
        self.bus = Bus(BusOptions(connect=(self.supervisor.endpoint,)))
        self.subscriptions = [  # kept: a subscription lives as long as its object
            self.bus.subscribe(EVENTS, lambda k, p: self.events.put(decode(p))),
            self.bus.subscribe(key("auv1", "vehicle", "state"), lambda k, p: self.states.put(p)),
            self.bus.subscribe(key("auv1", "vehicle", "summary"), lambda k, p: self.summaries.put(p)),
        ]

    @property
    def stderr_log(self) -> Path:
        return self.folder / "recorder.stderr"

    def start_recorder(self, wait_alive: bool = True) -> None:
        argv = [*AUV_MISSION, "serve", "recorder", "--out", str(self.out), "--mission", "storage"]
        argv += ["--connect", self.supervisor.endpoint]
        with self.stderr_log.open("wb") as log:
            self.recorder = subprocess.Popen(argv, stderr=log, cwd=ROOT)
        if wait_alive:
            self.wait_alive()

    def wait_alive(self) -> None:
        assert self.recorder is not None
        name = f"-{self.recorder.pid}"
        until(lambda: any(n.endswith(name) for n in self.bus.instances()), "live recorder")

    def start_run(self) -> None:
        argv = [*AUV_MISSION, "run", "--endpoint", self.supervisor.endpoint, "--scenario", str(SMALL)]
        argv += ["--out", str(self.folder / "run"), "--quiet"]
        self.run = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        self.states.get(timeout=HANG_S)  # the vehicle flies

    def run_ends(self) -> dict[str, Any]:
        """``run``'s exit (0) and its summary: the mission flew on whatever the disk did."""
        assert self.run is not None
        out, err = self.run.communicate(timeout=HANG_S)
        assert self.run.returncode == 0, (out, err)
        summary: dict[str, Any] = json.loads((self.folder / "run" / "summary.json").read_text())
        assert summary["success"] is True
        assert summary["recording_complete"] is True
        return summary

    def mark(self) -> tuple[str, bytes]:
        payload = self.rng.bytes(16 * 1024)
        self.bus.publish_bytes(MARKS, payload)
        return MARKS, payload

    def in_file(self, item: tuple[str, bytes]) -> bool:
        try:
            return item in pairs(read_recording(self.out))
        except InputError:  # not created yet, or nothing in it yet
            return False

    def event(self, kind: str) -> dict[str, Any]:
        """The next event of the recorder, which must be of ``kind``; its ``detail``."""
        message = self.events.get(timeout=HANG_S)
        assert message.body["kind"] == kind, message.body
        assert message.body["mission"] == "storage"
        detail: dict[str, Any] = message.body["detail"]
        assert detail["source"] == "recorder"
        assert detail["path"] == str(self.out)
        return detail

    def stop_recorder(self) -> str:
        """SIGTERM: it finishes its file and exits 0; its stderr."""
        assert self.recorder is not None
        self.recorder.send_signal(signal.SIGTERM)
        assert self.recorder.wait(timeout=HANG_S) == 0
        return self.stderr_log.read_text()

    def close(self) -> None:
        """Stop what is left; a mission cut short by a failed test is flown to its end first, so
        that the next test's vehicle is free."""
        if self.run is not None and self.run.poll() is None:
            self.run.kill()
            self.run.wait(timeout=30)
            with contextlib.suppress(queue.Empty):
                self.summaries.get(timeout=HANG_S)
        if self.recorder is not None and self.recorder.poll() is None:
            self.recorder.kill()
            self.recorder.wait(timeout=30)
        self.bus.close()

    def reference(self) -> list[tuple[str, bytes]]:
        """What ``run``'s own recorder recorded (a healthy disk)."""
        return pairs(both_readers_agree(self.folder / "run" / "mission.mcap", complete=True))


@pytest.fixture
def mission(supervisor: Supervisor, tmp_path: Path) -> Iterator[Callable[[Path], Mission]]:
    made: list[Mission] = []

    def make(out: Path) -> Mission:
        made.append(Mission(supervisor, out, tmp_path))
        return made[-1]

    yield make
    for m in made:
        m.close()


def test_a_full_disk_mid_mission_holds_the_recording_until_space_is_back(
    mission: Any, tmp_path: Path
) -> None:
    """Before: the recorder logged ``No space left on device`` and exited with it; the file ended
    in a half-written chunk and the library's reader read nothing of it."""
    with tmpfs(tmp_path / "disk", "1m") as disk:
        m = mission(disk / "mission.mcap")
        m.start_recorder()
        m.start_run()
        before = m.mark()
        until(lambda: m.in_file(before), "mark written")
        fill(disk / "filler")
        during = m.mark()
        fault = m.event(FAULT)
        assert (fault["reason"], fault["errno"], fault["errno_name"]) == ("write", errno.ENOSPC, "ENOSPC")
        assert fault["error"] == "[Errno 28] No space left on device"
        # What the file held when the disk filled reads as it is, with both readers.
        snapshot = tmp_path / "during.mcap"
        shutil.copyfile(m.out, snapshot)
        held = both_readers_agree(snapshot, complete=False)
        assert before in pairs(held)
        assert during not in pairs(held)
        m.run_ends()  # the mission flew on to its summary while the disk was full
        (disk / "filler").unlink()
        resumed = m.event(RECORDING)
        assert resumed["reason"] == "resumed"
        assert resumed["since_s"] > 0
        assert resumed["held_messages"] > 0
        assert resumed["written_bytes"] > 0
        assert resumed["dropped_messages"] == 0
        stderr = m.stop_recorder()
        recording = both_readers_agree(m.out, complete=True)
    assert f"recorder: cannot write {m.out}: [Errno 28] No space left on device" in stderr
    assert f"recorder: writing {m.out} again after" in stderr
    assert stderr.count("cannot write") == 1  # once, not once per flush
    assert [(e["kind"], e["reason"]) for e in recorder_events(recording)] == [
        (FAULT, "write"),
        (RECORDING, "resumed"),
    ]
    got = pairs(recording)
    assert before in got
    assert during in got
    assert holds(got, m.reference()) == []  # nothing of the mission lost
    assert any(r.type == "mission.summary" for r in recording.messages)
    print(f"full disk: {resumed['held_messages']} messages held for {resumed['since_s']:.2f} s")


def test_a_folder_it_cannot_write_gets_the_recording_once_it_can(
    mission: Callable[[Path], Mission], tmp_path: Path
) -> None:
    """Before: the recorder could not create its file and exited at its start."""
    with tmpfs(tmp_path / "ro", "1m") as disk:
        remount(disk, "ro")
        m = mission(disk / "missions" / "mission.mcap")
        m.start_recorder(wait_alive=False)
        fault = m.event(FAULT)  # at its start
        assert (fault["reason"], fault["errno"], fault["errno_name"]) == ("create", errno.EROFS, "EROFS")
        m.wait_alive()  # it serves on
        assert not m.out.exists()
        m.start_run()
        remount(disk, "rw")
        resumed = m.event(RECORDING)
        assert resumed["held_messages"] > 0
        m.run_ends()
        stderr = m.stop_recorder()
        recording = both_readers_agree(m.out, complete=True)
    assert f"recorder: cannot create {m.out}: [Errno 30] Read-only file system" in stderr
    assert [(e["kind"], e["reason"]) for e in recorder_events(recording)] == [
        (FAULT, "create"),
        (RECORDING, "resumed"),
    ]
    assert recording.metadata["mission"]["mission"] == "storage"
    assert "scenario.toml" in recording.attachments
    assert holds(pairs(recording), m.reference()) == []


def test_a_file_deleted_mid_mission_is_written_again(
    mission: Callable[[Path], Mission], tmp_path: Path
) -> None:
    """Before: the recorder wrote on into the deleted file, and the whole recording was lost."""
    m = mission(tmp_path / "rec" / "mission.mcap")
    m.start_recorder()
    m.start_run()
    before = m.mark()
    until(lambda: m.in_file(before), "mark written")
    written = len(read_recording(m.out).messages)
    m.out.unlink()
    fault = m.event(FAULT)
    assert fault["reason"] == "deleted"
    assert fault["lost_messages"] >= written  # what the deleted file held is gone, and it says so
    resumed = m.event(RECORDING)
    assert resumed["since_s"] >= 0
    after = m.mark()
    m.run_ends()
    stderr = m.stop_recorder()
    recording = both_readers_agree(m.out, complete=True)
    assert (
        f"recorder: {m.out} was deleted while being written: the {fault['lost_messages']} messages" in stderr
    )
    assert recording.metadata["mission"]["mission"] == "storage"
    assert recording.metadata["storage"]["lost_messages"] == str(fault["lost_messages"])
    assert [(e["kind"], e["reason"]) for e in recorder_events(recording)] == [
        (FAULT, "deleted"),
        (RECORDING, "resumed"),
    ]
    got = pairs(recording)
    assert before not in got
    assert after in got
    assert any(r.type == "mission.summary" for r in recording.messages)


def test_kill_9_mid_mission_leaves_a_file_read_to_its_last_flushed_chunk(
    mission: Any, tmp_path: Path
) -> None:
    m = mission(tmp_path / "killed" / "mission.mcap")
    m.start_recorder()
    m.start_run()
    before = m.mark()
    until(lambda: m.in_file(before), "mark written")
    m.mark()  # most likely in the chunk under way
    assert m.recorder is not None
    os.kill(m.recorder.pid, signal.SIGKILL)
    assert m.recorder.wait(timeout=HANG_S) == -signal.SIGKILL
    m.run_ends()
    recording = both_readers_agree(m.out, complete=False)  # the library reads every flushed chunk
    got = pairs(recording)
    assert before in got
    assert holds(m.reference(), got) == []  # what it kept was on the bus, in the order received
    print(f"kill -9: {len(got)} messages kept, {m.out.stat().st_size} bytes, {recording.warning}")


def test_run_says_what_its_own_recorder_could_not_write(supervisor: Supervisor, tmp_path: Path) -> None:
    """``run --out`` on a disk that fills mid-mission: its recorder holds what it cannot write
    (and its log, on the same disk, loses lines rather than the recorder), ``run`` shows the fault
    as it comes, and once space is back the summary says how long the recording was held."""
    with tmpfs(tmp_path / "disk", "2m") as disk, Bus(BusOptions(connect=(supervisor.endpoint,))) as bus:
        events: queue.Queue[Message] = queue.Queue()
        states: queue.Queue[bytes] = queue.Queue()
        kept = [  # a subscription lives as long as its object
            bus.subscribe(EVENTS, lambda k, p: events.put(decode(p))),
            bus.subscribe(key("auv1", "vehicle", "state"), lambda k, p: states.put(p)),
        ]
        argv = [*AUV_MISSION, "run", "--endpoint", supervisor.endpoint, "--scenario", str(SMALL)]
        run = subprocess.Popen(
            [*argv, "--out", str(disk / "out"), "--quiet"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            states.get(timeout=HANG_S)  # the vehicle flies
            fill(disk / "filler")
            fault = events.get(timeout=HANG_S)
            assert (fault.body["kind"], fault.body["detail"]["reason"]) == (FAULT, "write")
            (disk / "filler").unlink()
            _, err = run.communicate(timeout=HANG_S)
        finally:
            if run.poll() is None:
                run.kill()
        assert kept
        summary = json.loads((disk / "out" / "summary.json").read_text())
    assert run.returncode == 0, err
    assert summary["recording_complete"] is True
    assert [(e["kind"], e["reason"]) for e in summary["recording_faults"]] == [
        (FAULT, "write"),
        (RECORDING, "resumed"),
    ]
    assert "the recorder could not write it for" in summary["recording_warning"]
    assert "0 dropped" in summary["recording_warning"]
    assert "recorder: fault (write)" in err  # shown as it came
    assert "No space left on device" in err
    assert "warning: " in err
