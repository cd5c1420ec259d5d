"""``auv-mission replay``: golden missions replayed with ``--check``, damaged files, publishing.

The golden recordings in ``tests/golden/`` are short missions flown through the real services
(``python3 dev.py golden`` records them again after a planner was changed on purpose).
"""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path

import pytest

from auv_mission import replay
from auv_mission.cli import main
from auv_mission.recording import read_recording
from common.bus import Bus, BusOptions

GOLDEN = sorted((Path(__file__).resolve().parents[1] / "golden").glob("*.mcap"))


def test_there_are_golden_missions() -> None:
    assert len(GOLDEN) >= 2
    for path in GOLDEN:
        recording = read_recording(path)
        assert recording.complete
        kinds = {m.type for m in recording.messages}
        assert {"route.request", "route.reply", "path.request", "path.reply", "mission.summary"} <= kinds


@pytest.mark.parametrize("path", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_golden_missions_replay_with_check(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(path), "--check"]) == 0
    err = capsys.readouterr().err
    assert "every reply as recorded" in err
    result = replay.check(read_recording(path))
    assert result.checked["route_planner"] >= 1
    assert result.checked["path_planner"] >= 2


def test_a_changed_planner_parameter_fails_the_check(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import services.path_planner.firefly as firefly

    monkeypatch.setattr(firefly, "SEARCH_SAMPLES", firefly.SEARCH_SAMPLES - 8)
    assert main(["replay", str(GOLDEN[0]), "--check"]) == 1
    err = capsys.readouterr().err
    assert "differences (first ones)" in err
    assert "path_planner request #0" in err
    assert "recorded" in err
    assert "now" in err


def test_the_summary_comes_from_the_recording_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "summary.json"
    assert main(["replay", str(GOLDEN[0]), "--summary", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert printed == written
    assert written["complete"] is True
    for key in (
        "success",
        "outcome",
        "tasks_done",
        "weight",
        "remaining_s",
        "routes",
        "edges",
        "planner_calls",
    ):
        assert key in written


def test_a_recording_cut_short_replays_its_complete_part(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = GOLDEN[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    assert main(["replay", str(cut), "--json", "--check"]) == 0
    captured = capsys.readouterr()
    assert "warning" in captured.err
    assert "cut short" in captured.err
    summary = json.loads(captured.out)
    assert summary["complete"] is False
    whole = read_recording(GOLDEN[0])
    part = read_recording(cut)
    assert 0 < len(part.messages) < len(whole.messages)
    assert [m.payload for m in part.messages] == [m.payload for m in whole.messages[: len(part.messages)]]


def test_a_file_that_is_not_mcap_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "notes.mcap"
    bad.write_text("these are not the bytes you are looking for\n")
    assert main(["replay", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "not an MCAP file" in err[0]


def test_publish_puts_every_message_back_on_the_bus() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    recording = read_recording(GOLDEN[0])
    got: list[str] = []
    lock = threading.Lock()

    def keep(key: str, payload: bytes) -> None:
        with lock:
            got.append(key)

    with Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))) as router:
        router.subscribe("auv/**", keep)
        sent = replay.publish(recording, endpoint, speed=1e4)
        deadline = time.monotonic() + 10.0
        while len(got) < sent and time.monotonic() < deadline:
            time.sleep(0.05)
    assert sent == len(recording.messages)
    assert sorted(got) == sorted(m.key for m in recording.messages)


def test_publish_with_no_router_says_so_at_once(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"  # closed again: nothing listens there
    started = time.monotonic()
    assert main(["replay", str(GOLDEN[0]), "--publish", "--endpoint", endpoint]) == 1
    assert time.monotonic() - started < 10.0
    assert "nothing listens" in capsys.readouterr().err
