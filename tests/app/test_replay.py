"""``auv-mission replay``: golden missions replayed with ``--check``, damaged files, publishing.

The golden recordings in ``tests/golden/`` are short missions flown through the real services
(``python3 dev.py golden`` records them again after a planner was changed on purpose).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from auv_mission import kernels, replay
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


HANG_S = 300.0
"""Only bounds a hang."""


def without_kernel_variables() -> dict[str, str]:
    """This process's environment without any variable that chooses numeric kernels."""
    return {k: v for k, v in os.environ.items() if k not in kernels.VARIABLES}


def portable(code: str, path: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Python ``code`` in the kernel environment the golden mission ``path`` (the first one by
    default) was recorded in, as its metadata says: ``replay --check`` then plans again in
    this process, where ``code`` may have changed something."""
    noted = kernels.from_metadata(read_recording(path or GOLDEN[0]).metadata.get("kernels"))
    assert noted is not None, "the golden missions note their kernels (python3 dev.py golden)"
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=HANG_S,
        env={**without_kernel_variables(), **noted[0]},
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
    for path in GOLDEN:  # and each notes it, with the one thread per child the supervisor sets
        noted = kernels.from_metadata(read_recording(path).metadata.get("kernels"))
        assert noted is not None
        assert replay.PORTABLE_ENV.items() <= noted[0].items()
        assert noted[0]["OMP_NUM_THREADS"] == "1"


@pytest.mark.parametrize("path", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_golden_missions_replay_with_check(path: Path) -> None:
    done = portable(check_code(path), path)
    assert done.returncode == 0, done.stderr
    assert "every reply as recorded" in done.stderr
    assert "child process" not in done.stderr  # planned in this process: the same variables
    pairs = list(replay.planner_pairs(read_recording(path)))
    assert sum(service == "route_planner" for service, *_ in pairs) >= 1
    assert sum(service == "path_planner" for service, *_ in pairs) >= 2


@pytest.mark.parametrize("path", GOLDEN, ids=[p.stem for p in GOLDEN])
def test_replay_check_gives_the_same_verdict_in_a_plain_shell(path: Path) -> None:
    """Before: ``replay tests/golden/late-3.mcap --check`` in a plain shell exited 1
    (``body.time_s: recorded 81.35221076132076, now 81.33174904004184``): it planned with this
    shell's kernels. Now it plans in a child process with the recording's."""
    plain = {k: v for k, v in without_kernel_variables().items() if k in ("PATH", "HOME", "LANG", "TMPDIR")}
    done = subprocess.run(
        [sys.executable, "-m", "auv_mission", "replay", str(path), "--check"],
        capture_output=True,
        text=True,
        timeout=HANG_S,
        env=plain,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    assert "in a child process with the recording's numeric kernel environment" in done.stderr
    assert "every reply as recorded" in done.stderr
    assert "note:" not in done.stderr  # this machine runs the recorded kernels


def test_a_recording_made_with_kernels_this_machine_lacks_gets_a_note() -> None:
    recording = read_recording(GOLDEN[0])
    noted = recording.metadata["kernels"]
    fingerprint = json.loads(noted["fingerprint"])
    fingerprint["numpy_dispatch"] = [*fingerprint["numpy_dispatch"], "AVX512_SKX"]
    elsewhere = dataclasses.replace(
        recording,
        metadata={**recording.metadata, "kernels": {**noted, "fingerprint": json.dumps(fingerprint)}},
    )
    result = replay.check_as_recorded(GOLDEN[0], elsewhere)
    assert "cannot run the numeric kernels the recording was made with" in result.note
    assert "numpy_dispatch" in result.note
    assert "AVX512_SKX" in result.note
    assert result.ok  # (here the replies still agree: only the note tells the machines apart)


def test_a_recording_that_does_not_note_its_kernels_gets_a_note() -> None:
    recording = read_recording(GOLDEN[0])
    unnoted = dataclasses.replace(
        recording, metadata={k: v for k, v in recording.metadata.items() if k != "kernels"}
    )
    result = replay.check_as_recorded(GOLDEN[0], unnoted)
    assert result.note == replay.UNNOTED
    assert not result.child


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
        deadline = time.monotonic() + HANG_S  # only bounds a hang
        while len(got) < sent and time.monotonic() < deadline:
            time.sleep(0.05)
    assert sent == len(recording.messages)
    assert sorted(got) == sorted(m.key for m in recording.messages)


def test_publish_with_no_router_says_so_and_waits_for_none() -> None:
    """Before: it waited for a router forever. (The timeout only bounds a hang: the command must
    end on its own, having said why.)"""
    endpoint = free_endpoint()  # nothing listens there
    done = subprocess.run(
        [sys.executable, "-m", "auv_mission", "replay", str(GOLDEN[0]), "--publish", "--endpoint", endpoint],
        capture_output=True,
        text=True,
        timeout=HANG_S,
        cwd=ROOT,
    )
    assert done.returncode == 1
    assert "nothing listens" in done.stderr
