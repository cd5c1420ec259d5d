"""MCAP recordings: round trip, undecodable payloads, files cut short by a crash, the flush thread."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from auv_mission.common.messages import Body, Message, encode, schema_json
from auv_mission.common.validation import InputError
from auv_mission.recording import (
    UNDECODABLE,
    UNDECODABLE_SCHEMA,
    McapRecorder,
    Recording,
    read_recording,
)

ROOT = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000_000_000_000
META = {"mission": {"scenario": "small", "seed": "7"}, "versions": {"auv-mission": "0.1.0"}}
ATTACHMENTS = [
    ("scenario.toml", "application/toml", b"[vehicle]\nspeed_mps = 1.5\n"),
    ("blob", "x/y", b"\0\1"),
]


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
recorder = McapRecorder(Path(sys.argv[1]), {"run": {"kind": "killed"}}, flush_interval_s=0.1)
for i in range(50):
    recorder.write("auv/vehicle/state", encode(Message("empty", {})), 1000 + i)
time.sleep(0.5)
print("ready", flush=True)
time.sleep(60)
"""


def test_sigkill_loses_nothing_flushed(tmp_path: Path) -> None:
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
