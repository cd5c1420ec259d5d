"""The supervisor's watch: a child that keeps crashing is restarted with a growing back-off, its
output always lands in a log, and a log that grows is rotated (real child processes on a router of
their own)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from support import until

from auv_mission.supervisor import (
    RESTART_FIRST_S,
    Backoff,
    Supervisor,
    default_log_dir,
    free_endpoint,
    rotate,
)

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

CRASH = [sys.executable, "-c", "import sys; print('crashing on purpose', flush=True); sys.exit(3)"]
CHATTY = [
    sys.executable,
    "-c",
    "import time\nwhile True:\n    print('x' * 1000, flush=True)\n    time.sleep(0.001)",
]


def test_backoff_doubles_while_a_child_keeps_crashing_and_starts_again_after_a_stable_run() -> None:
    backoff = Backoff(first_s=0.5, max_s=4.0, stable_s=30.0)
    assert [backoff.delay_s(0.1) for _ in range(5)] == [0.5, 1.0, 2.0, 4.0, 4.0]
    assert backoff.delay_s(30.0) == 0.5  # it had run long enough: a fresh crash


def test_a_crashing_child_is_restarted_ever_later_and_its_output_is_logged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before: restarted every 0.2 s (about 15 times in 3 s), its output thrown away without a log dir."""
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    exits: list[tuple[int, float]] = []
    supervisor = Supervisor(
        free_endpoint(),
        services=("world",),
        commands={"world": CRASH},
        on_restart=lambda name, code, delay_s: exits.append((code, delay_s)) if name == "world" else None,
    )
    try:
        supervisor.start()
        until(lambda: len(exits) >= 3, "three crashes")
    finally:
        supervisor.stop()
    child = supervisor.child("world")
    delays = [delay for _, delay in exits]
    assert delays == [RESTART_FIRST_S * 2.0**i for i in range(len(delays))]  # 0.5, 1, 2, ... s
    assert child.restarts <= len(delays)
    log = default_log_dir(supervisor.endpoint) / "world.log"
    assert log.is_relative_to(tmp_path / "state")
    # Each child that exited with 3 had printed first; a last one stopped early may not have.
    assert all(code == 3 for code, _ in exits)
    assert len(exits) <= log.read_text().count("crashing on purpose") <= child.restarts + 1


def test_replace_names_an_unknown_service(tmp_path: Path) -> None:
    supervisor = Supervisor(free_endpoint(), log_dir=tmp_path, commands={"planner": CRASH})
    with pytest.raises(ValueError, match=r"--replace = 'planner': is not a service"):
        supervisor.start()
    supervisor.stop()


def test_a_log_that_grows_is_rotated_and_the_child_writes_on(tmp_path: Path) -> None:
    """Before: a child's log grew without bound over a day of missions."""
    supervisor = Supervisor(
        free_endpoint(),
        services=("world",),
        commands={"world": CHATTY},
        log_dir=tmp_path,
        log_max_bytes=50_000,
    )
    log = tmp_path / "world.log"
    try:
        supervisor.start()
        until(lambda: log.with_name("world.log.3").exists(), "three rotations")
        until(lambda: log.stat().st_size > 0, "the child writing on into the emptied log")
    finally:
        supervisor.stop()
    assert supervisor.child("world").restarts == 0  # the same process wrote on
    assert not log.with_name("world.log.4").exists()  # at most LOG_KEEP kept
    for older in ("world.log.1", "world.log.2", "world.log.3"):
        text = log.with_name(older).read_text()
        assert text.startswith("x" * 1000)  # whole lines from the start of the emptied file
        assert len(text) > 50_000


def test_rotate_leaves_a_small_log_alone(tmp_path: Path) -> None:
    log = tmp_path / "a.log"
    log.write_text("short\n")
    assert not rotate(log, max_bytes=100)
    assert log.read_text() == "short\n"
    assert not rotate(tmp_path / "missing.log")
