"""MCAP recordings: round trip, undecodable payloads, files cut short by a crash, the flush thread,
and a disk that fails under the recorder (full, unwritable, the file deleted): faults put in through
the recorder's file operations (:class:`auv_mission.recording.Files`)."""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from support import library_read

from auv_mission.common.messages import Body, Message, encode, schema_json
from auv_mission.common.validation import InputError
from auv_mission.recording import (
    FAULT,
    RECORDING,
    UNDECODABLE,
    UNDECODABLE_SCHEMA,
    Files,
    McapRecorder,
    Recording,
    StorageEvent,
    read_recording,
)

ROOT = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000_000_000_000
META = {"mission": {"scenario": "small", "seed": "7"}, "versions": {"auv-mission": "0.1.0"}}
ATTACHMENTS = [
    ("scenario.toml", "application/toml", b"[vehicle]\nspeed_mps = 1.5\n"),
    ("blob", "x/y", b"\0\1"),
]


def ends_on_a_record(path: Path) -> bool:
    """Whether ``path`` ends where a record (or the closing magic) ends: never inside one."""
    size = path.stat().st_size
    end = 0
    with path.open("rb") as stream:
        try:
            for _ in StreamReader(stream, emit_chunks=True).records:
                end = stream.tell()
            end = stream.tell()  # the footer and the closing magic
        except Exception:  # the cut
            pass
    return end == size


def _messages() -> list[tuple[str, Message]]:
    """Several types on several keys, numpy arrays in the bodies, one key carrying two types."""
    rng = np.random.default_rng(3)
    points = rng.normal(size=(7, 2))
    return [
        ("auv/world/load", Message("world.load", {"scenario_toml": "x = 1", "seed": 4}, 0.0)),
        ("auv/world/load", Message("error", {"error": "bad scenario", "field": "x", "value": 1})),
        (
            "auv/sonar/contacts",
            Message(
                "sonar.contacts",
                {"ids": np.arange(3), "centers_m": rng.normal(size=(3, 2)), "radii_m": np.ones(3, "f4")},
                12.5,
            ),
        ),
        (
            "auv/path/plan",
            Message(
                "path.reply",
                {
                    "points": points,
                    "time_s": 10.0,
                    "length_m": 55.5,
                    "violation": 0.0,
                    "violations": {},
                    "safe": True,
                    "feasible": True,
                    "binding": [],
                    "cpu_s": 0.01,
                    "reason": "ok",
                    "alternatives": [],
                },
                13.0,
            ),
        ),
        (
            "auv/vehicle/state",
            Message(
                "vehicle.state",
                {"position_m": [1.0, 2.0, 3.0], "edge": [0, 1], "remaining_s": 3.0, "mission": "m1"},
                14.0,
            ),
        ),
        (
            "auv/vehicle/state",
            Message(
                "vehicle.state",
                {"position_m": [1.5, 2.5, 3.0], "edge": [0, 1], "remaining_s": 2.0, "mission": "m1"},
                15.0,
            ),
        ),
        (
            "auv/sonar/contacts",
            Message(
                "sonar.contacts",
                {"ids": np.zeros(0, "i8"), "centers_m": np.zeros((0, 2)), "radii_m": np.zeros(0)},
                16.0,
            ),
        ),
    ]


def _same_body(first: Body, second: Body) -> None:
    a, b = first.to_dict(), second.to_dict()
    assert a.keys() == b.keys()
    for name, value in a.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(b[name], value)
            assert b[name].dtype == value.dtype
        else:
            assert b[name] == value


def _record(path: Path, messages: list[tuple[str, Message]], **kwargs: Any) -> None:
    with McapRecorder(path, META, ATTACHMENTS, **kwargs) as recorder:
        for i, (key, message) in enumerate(messages):
            recorder.write(key, encode(message), T0 + i)


def test_round_trip_keeps_keys_types_bodies_and_order(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sent = _messages()
    _record(path, sent)
    recording = read_recording(path)
    assert recording.complete
    assert recording.warning == ""
    assert [(m.key, m.type) for m in recording.messages] == [(k, m.type) for k, m in sent]
    assert [m.log_time_ns for m in recording.messages] == [T0 + i for i in range(len(sent))]
    for (_, original), recorded in zip(sent, recording.messages, strict=True):
        back = recorded.message
        assert back is not None
        assert (back.type, back.id, back.time_s) == (original.type, original.id, original.time_s)
        _same_body(original.body, back.body)
        assert recorded.payload == encode(original)


def test_one_schema_per_type_and_one_channel_per_key_and_type(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sent = _messages()
    _record(path, sent)
    with path.open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().library == "auv-mission"
        summary = reader.get_summary()
    assert summary is not None
    schemas = {s.id: s for s in summary.schemas.values()}
    types = {m.type for _, m in sent}
    assert sorted(s.name for s in schemas.values()) == sorted(types)
    for schema in schemas.values():
        assert schema.encoding == "jsonschema"
        assert schema.data == schema_json(schema.name)
    pairs = [(c.topic, schemas[c.schema_id].name) for c in summary.channels.values()]
    assert sorted(pairs) == sorted({(k, m.type) for k, m in sent})
    assert {c.message_encoding for c in summary.channels.values()} == {"msgpack"}
    assert summary.statistics is not None
    assert summary.statistics.message_count == len(sent)


def test_metadata_and_attachments_come_back(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _record(path, _messages()[:2])
    recording = read_recording(path)
    assert recording.metadata == META
    assert recording.attachments == {name: data for name, _, data in ATTACHMENTS}


def test_counts(tmp_path: Path) -> None:
    sent = _messages()
    with McapRecorder(tmp_path / "run.mcap", {}) as recorder:
        for key, message in sent:
            recorder.write(key, encode(message), T0)
        recorder.write("auv/path/plan", b"\xc1garbage", T0)
        assert recorder.messages_written == len(sent) + 1
        counts = recorder.type_counts
    assert counts[UNDECODABLE] == 1
    assert counts["vehicle.state"] == 2
    assert counts["sonar.contacts"] == 2
    assert sum(counts.values()) == len(sent) + 1
    recorder.write("auv/late", encode(sent[0][1]), T0)  # after close: dropped, no exception
    assert recorder.dropped_after_close == 1
    assert recorder.messages_written == len(sent) + 1
    recorder.close()  # idempotent


@pytest.mark.parametrize(
    "payload",
    [b"", b"\xc1", b"\x93\x01\x02\x03", encode(Message("empty", {}))[:-3], b'{"type": "path.reply"}'],
    ids=["empty", "bad-msgpack", "not-a-map", "cut", "json"],
)
def test_undecodable_payload_is_recorded(tmp_path: Path, payload: bytes) -> None:
    path = tmp_path / "run.mcap"
    good = encode(Message("empty", {}))
    with McapRecorder(path, {}) as recorder:
        recorder.write("auv/path/plan", payload, T0)
        recorder.write("auv/path/plan", good, T0 + 1)
        recorder.write("auv/route/plan", payload, T0 + 2)
    recording = read_recording(path)
    assert [(m.key, m.type, m.payload) for m in recording.messages] == [
        ("auv/path/plan", UNDECODABLE, payload),
        ("auv/path/plan", "empty", good),
        ("auv/route/plan", UNDECODABLE, payload),
    ]
    assert recording.messages[0].message is None
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert sorted(s.name for s in summary.schemas.values()) == sorted(["empty", UNDECODABLE_SCHEMA])
    assert len(summary.channels) == 3


def _flushed_file(path: Path) -> tuple[list[tuple[str, Message]], list[int]]:
    """A file written in batches with a flush after each; the messages and the size after each flush."""
    sent = _messages() * 3
    sizes = []
    with McapRecorder(path, META, ATTACHMENTS, flush_interval_s=3600) as recorder:
        for i, (key, message) in enumerate(sent):
            recorder.write(key, encode(message), T0 + i)
            if i % 4 == 3:
                recorder.flush()
                sizes.append(path.stat().st_size)
    return sent, sizes


def _check_prefix(recording: Recording, sent: list[tuple[str, Message]]) -> None:
    got = [(m.key, m.payload) for m in recording.messages]
    assert got == [(k, encode(m)) for k, m in sent[: len(got)]]


def test_truncated_file_reads_its_complete_part(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sent, sizes = _flushed_file(path)
    data = path.read_bytes()
    assert read_recording(path).complete
    cut = tmp_path / "cut.mcap"
    for batch, size in enumerate(sizes):
        for offset in (size, size + 1, size + 20, size - 1):
            cut.write_bytes(data[:offset])
            recording = read_recording(cut)
            assert not recording.complete
            assert f"{len(recording.messages)} messages" in recording.warning
            assert f"of {offset} bytes" in recording.warning
            _check_prefix(recording, sent)
            expected = 4 * (batch + 1) if offset >= size else 4 * batch
            assert len(recording.messages) >= expected
            assert recording.metadata == META
            assert len(recording.attachments) == len(ATTACHMENTS)


def test_truncated_at_every_offset_never_raises(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sent, _ = _flushed_file(path)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    counts = []
    for offset in range(0, len(data), 7):
        cut.write_bytes(data[:offset])
        recording = read_recording(cut)
        assert not recording.complete
        assert recording.warning
        _check_prefix(recording, sent)
        counts.append(len(recording.messages))
    assert counts == sorted(counts)
    assert counts[-1] == len(sent)  # the summary section comes after the last chunk


def test_random_bytes_are_not_an_mcap_file(tmp_path: Path) -> None:
    path = tmp_path / "random.mcap"
    path.write_bytes(np.random.default_rng(1).bytes(5000))
    with pytest.raises(InputError, match="not an MCAP file") as info:
        read_recording(path)
    assert info.value.field == str(path)


def test_missing_file_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_recording(tmp_path / "nope.mcap")


def test_flush_thread_makes_data_readable_while_recording(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    copy = tmp_path / "copy.mcap"
    sent = _messages()
    with McapRecorder(path, META, flush_interval_s=0.1) as recorder:
        for i, (key, message) in enumerate(sent):
            recorder.write(key, encode(message), T0 + i)
        time.sleep(0.4)
        copy.write_bytes(path.read_bytes())
        recording = read_recording(copy)
        assert not recording.complete
        assert [(m.key, m.payload) for m in recording.messages] == [(k, encode(m)) for k, m in sent]
        assert recording.metadata == META
        recorder.write("auv/world/load", encode(sent[0][1]), T0 + 99)
    assert len(read_recording(path).messages) == len(sent) + 1


def test_without_flush_thread_a_copy_has_no_messages(tmp_path: Path) -> None:
    """The control of the test above: the messages sit in the open chunk until a flush."""
    path = tmp_path / "live.mcap"
    with McapRecorder(path, META, flush_interval_s=3600) as recorder:
        recorder.write("auv/world/load", encode(_messages()[0][1]), T0)
        recording = read_recording(path)
        assert recording.messages == []
        assert recording.metadata == META


def test_concurrent_writers(tmp_path: Path) -> None:
    path = tmp_path / "threads.mcap"
    payload = encode(Message("empty", {}))
    with McapRecorder(path, {}, flush_interval_s=0.01) as recorder:

        def work(n: int) -> None:
            for i in range(300):
                recorder.write(f"auv/t{n}", payload, T0 + i)

        threads = [threading.Thread(target=work, args=(n,)) for n in range(6)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    recording = read_recording(path)
    assert recording.complete
    assert len(recording.messages) == 6 * 300
    assert {m.key for m in recording.messages} == {f"auv/t{n}" for n in range(6)}
    assert [m.log_time_ns for m in recording.messages if m.key == "auv/t3"] == [T0 + i for i in range(300)]


KILLED_CHILD = """
import sys, time
from pathlib import Path
from auv_mission.recording import McapRecorder
from auv_mission.common.messages import Message, encode
recorder = McapRecorder(Path(sys.argv[1]), {"run": {"kind": "killed"}}, flush_interval_s=3600)
for i in range(50):
    recorder.write("auv/vehicle/state", encode(Message("empty", {})), 1000 + i)
recorder.flush()
for i in range(50, 70):  # in the chunk under way when the process is killed
    recorder.write("auv/vehicle/state", encode(Message("empty", {})), 1000 + i)
print("ready", flush=True)
time.sleep(60)
"""


def test_sigkill_during_a_chunk_leaves_every_flushed_chunk_readable_by_both_readers(tmp_path: Path) -> None:
    """Before (a Writer on the file itself) this held as well; the spool must keep it so."""
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen(
        [sys.executable, "-c", KILLED_CHILD, str(path)], stdout=subprocess.PIPE, text=True, cwd=ROOT
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"
    finally:
        child.kill()
        child.wait(timeout=10)
        if child.stdout is not None:
            child.stdout.close()
    recording = read_recording(path)
    assert not recording.complete
    assert "50 messages" in recording.warning
    assert [m.log_time_ns for m in recording.messages] == list(range(1000, 1050))
    assert recording.metadata == {"run": {"kind": "killed"}}
    assert ends_on_a_record(path)
    messages, error = library_read(path)
    assert len(messages) == 50
    assert isinstance(error, EndOfFile)


class FaultyFiles(Files):
    """The OS's files with faults put in: a disk of ``capacity_bytes`` (a write takes what fits,
    then fails with ENOSPC, as a full tmpfs does), a folder where nothing can be created
    (``readonly``: EROFS), a disk that fails every write (``failing``: EIO)."""

    def __init__(self) -> None:
        self.capacity_bytes: int | None = None
        self.readonly = False
        self.failing = False
        self.refused = 0

    def _refuse(self, code: int, path: str | None = None) -> OSError:
        self.refused += 1
        return OSError(code, os.strerror(code), *([path] if path else []))

    def open(self, path: Path) -> int:
        if self.readonly:
            raise self._refuse(errno.EROFS, str(path))
        return super().open(path)

    def pwrite(self, fd: int, data: memoryview, offset: int) -> int:
        if self.failing:
            raise self._refuse(errno.EIO)
        if self.capacity_bytes is not None:
            room = self.capacity_bytes - offset
            if room <= 0:
                raise self._refuse(errno.ENOSPC)
            data = data[:room]
        return super().pwrite(fd, data, offset)


def _payloads(n: int, first: int = 0) -> list[tuple[str, bytes]]:
    """``n`` distinct payloads on two keys: valid messages and incompressible garbage."""
    rng = np.random.default_rng(first)
    out = []
    for i in range(first, first + n):
        if i % 3:
            message = Message(
                "vehicle.state",
                {"position_m": [i, 2.0, 3.0], "edge": [0, 1], "remaining_s": 1.0, "mission": "m"},
            )
            out.append(("auv/auv1/vehicle/state", encode(message)))
        else:
            out.append(("auv/auv1/x/garbage", rng.bytes(300)))
    return out


class Recorder:
    """A recorder with faulty files whose events are recorded too (as the recorder process does:
    it publishes each event and receives it through its own subscription)."""

    def __init__(self, path: Path, **kwargs: Any) -> None:
        self.files = FaultyFiles()
        self.events: list[StorageEvent] = []
        self.clock = T0
        self.sent: list[tuple[str, bytes]] = []
        self.recorder: McapRecorder | None = None
        self.readonly_at_start = kwargs.pop("readonly", False)
        self.files.readonly = self.readonly_at_start
        self.recorder = McapRecorder(
            path, META, ATTACHMENTS, flush_interval_s=3600, on_event=self.event, files=self.files, **kwargs
        )

    def event(self, event: StorageEvent) -> None:
        self.events.append(event)
        body = {"kind": event.kind, "mission": "m", "detail": event.detail()}
        # The constructor's fault is in self.events alone (and close()'s: the file is finished).
        if self.recorder is not None and not self.recorder.closed:
            self.put("auv/auv1/recorder/events", encode(Message("mission.event", body)))

    def put(self, key: str, payload: bytes) -> None:
        assert self.recorder is not None
        self.clock += 1
        self.sent.append((key, payload))
        self.recorder.write(key, payload, self.clock)

    def send(self, payloads: list[tuple[str, bytes]]) -> None:
        for key, payload in payloads:
            self.put(key, payload)


def _kinds(events: list[StorageEvent]) -> list[tuple[str, str]]:
    return [(e.kind, e.reason) for e in events]


def test_a_full_disk_keeps_what_was_written_and_writes_the_rest_when_space_is_back(tmp_path: Path) -> None:
    """Before: the chunk that did not fit was left half written at the end of the file (the
    library's reader then read nothing after it), and close() raised ENOSPC."""
    path = tmp_path / "full.mcap"
    rec = Recorder(path)
    assert rec.recorder is not None
    rec.send(_payloads(30))
    rec.recorder.flush()
    before = list(rec.sent)
    size_before = path.stat().st_size
    rec.files.capacity_bytes = size_before + 200  # room for part of the next chunk only
    rec.send(_payloads(40, first=30))
    rec.recorder.flush()
    assert _kinds(rec.events) == [(FAULT, "write")]
    fault = rec.events[0]
    assert fault.errno == errno.ENOSPC
    assert fault.error == "[Errno 28] No space left on device"
    assert str(path) in fault.message
    assert "No space left on device" in fault.message
    assert fault.detail()["source"] == "recorder"
    assert fault.detail()["errno_name"] == "ENOSPC"
    assert fault.held_messages == 40
    assert fault.file_bytes == size_before
    assert path.stat().st_size == size_before  # the part that fitted was cut off again
    assert rec.recorder.faulted
    # Everything written before the fault reads, with both readers, and the file ends on a record.
    assert ends_on_a_record(path)
    assert [(m.key, m.payload) for m in read_recording(path).messages] == before
    assert library_read(path)[0] == before
    for _ in range(3):  # the disk stays full: tried again at each flush, reported once
        rec.send(_payloads(5, first=100 + rec.files.refused))
        rec.recorder.flush()
    assert _kinds(rec.events) == [(FAULT, "write")]
    assert rec.files.refused >= 4
    rec.files.capacity_bytes = None
    rec.recorder.flush()
    assert _kinds(rec.events) == [(FAULT, "write"), (RECORDING, "resumed")]
    resumed = rec.events[1]
    assert resumed.held_messages == 40 + 1 + 15  # the fault's own event is held too
    assert resumed.written_bytes > 0
    assert resumed.dropped_messages == 0
    assert resumed.since_s >= 0.0
    assert not rec.recorder.faulted
    rec.recorder.close()
    recording = read_recording(path)
    assert recording.complete
    assert [(m.key, m.payload) for m in recording.messages] == rec.sent  # nothing lost, in order
    assert library_read(path) == (rec.sent, None)
    events = [m.message for m in recording.messages if m.key == "auv/auv1/recorder/events"]
    assert [(e.body["kind"], e.body["detail"]["reason"]) for e in events if e is not None] == [
        (FAULT, "write"),
        (RECORDING, "resumed"),
    ]
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert summary.statistics is not None
    assert summary.statistics.message_count == len(rec.sent)


def test_an_io_error_is_a_fault_too_and_a_new_error_is_reported_again(tmp_path: Path) -> None:
    path = tmp_path / "eio.mcap"
    rec = Recorder(path)
    assert rec.recorder is not None
    rec.files.failing = True
    rec.send(_payloads(5))
    rec.recorder.flush()
    rec.recorder.flush()
    rec.files.failing = False
    rec.files.capacity_bytes = path.stat().st_size
    rec.recorder.flush()
    assert [(e.reason, e.errno) for e in rec.events] == [("write", errno.EIO), ("write", errno.ENOSPC)]
    rec.files.capacity_bytes = None
    rec.recorder.close()
    assert [(m.key, m.payload) for m in read_recording(path).messages] == rec.sent


def test_a_folder_that_cannot_be_written_gets_the_file_once_it_can(tmp_path: Path) -> None:
    """Before: the recorder raised at its start (and the process exited)."""
    path = tmp_path / "not" / "yet" / "run.mcap"
    rec = Recorder(path, readonly=True)
    assert rec.recorder is not None
    assert _kinds(rec.events) == [(FAULT, "create")]
    assert rec.events[0].errno == errno.EROFS
    assert rec.events[0].message.startswith(f"cannot create {path}: [Errno 30] Read-only file system")
    assert not path.exists()
    rec.send(_payloads(20))
    rec.recorder.flush()
    rec.recorder.flush()
    assert len(rec.events) == 1
    assert not path.exists()
    rec.files.readonly = False
    rec.recorder.flush()
    assert _kinds(rec.events) == [(FAULT, "create"), (RECORDING, "resumed")]
    assert rec.events[1].held_messages == 20
    assert ends_on_a_record(path)
    assert library_read(path)[0] == rec.sent[:20]
    rec.recorder.close()
    recording = read_recording(path)
    assert recording.complete
    assert recording.metadata == META
    assert recording.attachments == {name: data for name, _, data in ATTACHMENTS}
    assert [(m.key, m.payload) for m in recording.messages] == rec.sent


def test_a_file_deleted_mid_recording_is_written_again_from_what_is_held(tmp_path: Path) -> None:
    """Before: the recorder wrote on into the deleted file: the whole recording was gone."""
    path = tmp_path / "deleted.mcap"
    rec = Recorder(path)
    assert rec.recorder is not None
    rec.send(_payloads(25))
    rec.recorder.flush()
    rec.send(_payloads(10, first=25))  # not yet flushed: still held, so not lost
    path.unlink()
    rec.send(_payloads(10, first=35))
    rec.recorder.flush()
    assert _kinds(rec.events) == [(FAULT, "deleted"), (RECORDING, "resumed")]
    deleted = rec.events[0]
    assert deleted.lost_messages == 25
    assert deleted.lost_bytes > 0
    assert deleted.held_messages == 20
    assert f"{path} was deleted while being written: the 25 messages" in deleted.message
    assert rec.recorder.lost_messages == 25
    assert path.exists()
    assert ends_on_a_record(path)
    rec.recorder.close()
    recording = read_recording(path)
    assert recording.complete
    assert recording.metadata["mission"] == META["mission"]
    assert recording.metadata["storage"]["lost_messages"] == "25"
    assert recording.attachments == {name: data for name, _, data in ATTACHMENTS}
    assert [(m.key, m.payload) for m in recording.messages] == rec.sent[25:]
    assert library_read(path) == (rec.sent[25:], None)


def test_a_deleted_file_that_cannot_be_made_again_is_told_and_made_when_it_can(tmp_path: Path) -> None:
    path = tmp_path / "again.mcap"
    rec = Recorder(path)
    assert rec.recorder is not None
    rec.send(_payloads(5))
    rec.recorder.flush()
    path.unlink()
    rec.files.readonly = True
    rec.send(_payloads(5, first=5))
    rec.recorder.flush()
    rec.recorder.flush()
    assert [(e.reason, e.errno) for e in rec.events] == [("deleted", errno.ENOENT), ("create", errno.EROFS)]
    rec.files.readonly = False
    rec.recorder.close()
    assert _kinds(rec.events)[-1] == (RECORDING, "resumed")
    assert [(m.key, m.payload) for m in read_recording(path).messages] == rec.sent[5:]


def test_what_is_held_is_capped_and_what_is_dropped_is_counted(tmp_path: Path) -> None:
    path = tmp_path / "capped.mcap"
    rec = Recorder(path, max_held_bytes=40_000)
    assert rec.recorder is not None
    rec.files.capacity_bytes = path.stat().st_size
    rng = np.random.default_rng(5)
    rec.send([("auv/auv1/x/blob", rng.bytes(1000)) for _ in range(10)])
    rec.recorder.flush()  # the disk is full: 10 kB held, and their 10 kB of MCAP
    assert _kinds(rec.events) == [(FAULT, "write")]
    rec.send([("auv/auv1/x/blob", rng.bytes(1000)) for _ in range(40)])
    assert rec.recorder.held_bytes <= 40_000
    assert _kinds(rec.events) == [(FAULT, "write")]  # told at the next flush, not from write()
    rec.recorder.flush()
    assert _kinds(rec.events) == [(FAULT, "write"), (FAULT, "cap")]  # once, not once per drop
    dropped = rec.recorder.dropped_messages
    assert dropped >= 15
    assert rec.recorder.messages_written + dropped == len(rec.sent)
    rec.files.capacity_bytes = None
    rec.recorder.flush()
    assert rec.events[-1].kind == RECORDING
    assert rec.events[-1].dropped_messages == dropped
    rec.recorder.close()
    kept = [(m.key, m.payload) for m in read_recording(path).messages]
    assert kept[: rec.recorder.messages_written - 1] == rec.sent[: rec.recorder.messages_written - 1]
    assert len(kept) == rec.recorder.messages_written  # every message it took, and no other


def test_close_on_a_full_disk_neither_raises_nor_hangs_and_says_what_it_could_not_write(
    tmp_path: Path,
) -> None:
    """Before: close() raised ENOSPC (the recorder process exited with it)."""
    path = tmp_path / "closing.mcap"
    rec = Recorder(path)
    assert rec.recorder is not None
    rec.send(_payloads(12))
    rec.recorder.flush()
    written = list(rec.sent)
    rec.files.capacity_bytes = path.stat().st_size + 50
    rec.send(_payloads(8, first=12))
    rec.recorder.close()
    assert _kinds(rec.events) == [(FAULT, "write"), (FAULT, "close")]
    closing = rec.events[1]
    assert closing.held_messages == 8
    assert closing.errno == errno.ENOSPC
    assert "could not be written" in closing.message
    assert "no footer" in closing.message
    recording = read_recording(path)
    assert not recording.complete
    assert [(m.key, m.payload) for m in recording.messages] == written
    assert ends_on_a_record(path)
    messages, error = library_read(path)
    assert messages == written
    assert isinstance(error, EndOfFile)
    rec.recorder.close()  # idempotent
    assert rec.recorder.closed


def test_the_flush_thread_tries_again_by_itself(tmp_path: Path) -> None:
    path = tmp_path / "thread.mcap"
    files = FaultyFiles()
    events: list[StorageEvent] = []
    with McapRecorder(path, META, flush_interval_s=0.02, on_event=events.append, files=files) as recorder:
        files.capacity_bytes = path.stat().st_size
        for key, payload in _payloads(10):
            recorder.write(key, payload, T0)
        _wait_for(lambda: recorder.faulted, "the fault")
        files.capacity_bytes = None
        _wait_for(lambda: not recorder.faulted, "writing again")
    assert _kinds(events) == [(FAULT, "write"), (RECORDING, "resumed")]
    assert len(read_recording(path).messages) == 10


def _wait_for(condition: Any, what: str, timeout_s: float = 60.0) -> None:
    """Poll ``condition`` (the timeout only guards against a hang)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"no {what} within {timeout_s} s"
        time.sleep(0.005)
