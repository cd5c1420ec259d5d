"""``auv-mission replay``: golden missions replayed with ``--check``, damaged files, publishing.

The golden recordings in ``tests/golden/`` are short missions flown through the real services
(``python3 dev.py golden`` records them again after a planner was changed on purpose).
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from auv_mission import replay
from auv_mission.cli import main
from auv_mission.common.bus import Bus, BusOptions
from auv_mission.recording import read_recording
from auv_mission.supervisor import free_endpoint

GOLDEN = sorted((Path(__file__).resolve().parents[1] / "golden").glob("*.mcap"))


def test_there_are_golden_missions() -> None:
    assert len(GOLDEN) >= 2
    for path in GOLDEN:
        recording = read_recording(path)
        assert recording.complete
        kinds = {m.type for m in recording.messages}
        assert {"route.request", "route.reply", "path.request", "path.reply", "mission.summary"} <= kinds


ROOT = Path(__file__).resolve().parents[2]


def portable(code: str) -> subprocess.CompletedProcess[str]:
    """Python ``code`` in the environment the golden missions were recorded in (PORTABLE_ENV)."""
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, **replay.PORTABLE_ENV},
        cwd=ROOT,
    )


def check_code(path: Path, before: str = "") -> str:
    run = f"raise SystemExit(main(['replay', {str(path)!r}, '--check']))"
    return f"{before}\nfrom auv_mission.cli import main\n{run}"


def test_golden_missions_are_recorded_where_they_are_checked() -> None:
    spec = importlib.util.spec_from_file_location("dev", ROOT / "dev.py")
    assert spec is not None
    assert spec.loader is not None
    dev = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(dev)
    assert dev.GOLDEN_ENV == replay.PORTABLE_ENV
    assert {f"{name}-{seed}.mcap" for name, seed in dev.GOLDEN} == {p.name for p in GOLDEN}


@pytest.mark.parametrize("path", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_golden_missions_replay_with_check(path: Path) -> None:
    done = portable(check_code(path))
    assert done.returncode == 0, done.stderr
    assert "every reply as recorded" in done.stderr
    pairs = list(replay.planner_pairs(read_recording(path)))
    assert sum(service == "route_planner" for service, *_ in pairs) >= 1
    assert sum(service == "path_planner" for service, *_ in pairs) >= 2


def test_a_changed_planner_parameter_fails_the_check() -> None:
    change = "import auv_mission.services.path_planner.firefly as f\nf.SEARCH_SAMPLES -= 8"
    done = portable(check_code(GOLDEN[0], change))
    assert done.returncode == 1
    assert "differences (first ones)" in done.stderr
    assert "path_planner request #0" in done.stderr
    assert "recorded" in done.stderr
    assert "now" in done.stderr
    assert "route_planner request #" not in done.stderr  # only what was changed differs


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
    done = portable(check_code(cut))
    assert done.returncode == 0, done.stderr  # the complete part checks out
    assert main(["replay", str(cut), "--json"]) == 0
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
    endpoint = free_endpoint()
    recording = read_recording(GOLDEN[0])
    got: list[str] = []
    lock = threading.Lock()

    def keep(key: str, payload: bytes) -> None:
        with lock:
            got.append(key)

    with (
        Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))) as router,
        router.subscribe("auv/**", keep),
    ):
        sent = replay.publish(recording, endpoint, speed=1e4)
        deadline = time.monotonic() + 30.0  # the suite's other worker may hold the CPU
        while len(got) < sent and time.monotonic() < deadline:
            time.sleep(0.05)
    assert sent == len(recording.messages)
    assert sorted(got) == sorted(m.key for m in recording.messages)


def test_publish_with_no_router_says_so_at_once(capsys: pytest.CaptureFixture[str]) -> None:
    endpoint = free_endpoint()  # nothing listens there
    started = time.monotonic()
    assert main(["replay", str(GOLDEN[0]), "--publish", "--endpoint", endpoint]) == 1
    assert time.monotonic() - started < 10.0
    assert "nothing listens" in capsys.readouterr().err
