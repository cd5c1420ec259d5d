"""The supervisor's watch: a child that keeps crashing is restarted with a growing back-off, and
its output always lands in a log (real child processes on a router of their own)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from auv_mission.supervisor import RESTART_FIRST_S, Backoff, Supervisor, default_log_dir, free_endpoint

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

CRASH = [sys.executable, "-c", "import sys; print('crashing on purpose', flush=True); sys.exit(3)"]


def test_backoff_doubles_while_a_child_keeps_crashing_and_starts_again_after_a_stable_run() -> None:
    backoff = Backoff(first_s=0.5, max_s=4.0, stable_s=30.0)
    assert [backoff.delay_s(0.1) for _ in range(5)] == [0.5, 1.0, 2.0, 4.0, 4.0]
    assert backoff.delay_s(30.0) == 0.5  # it had run long enough: a fresh crash


def test_a_crashing_child_is_restarted_ever_later_and_its_output_is_logged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before: restarted every 0.2 s (about 15 times in 3 s), its output thrown away without a log dir."""
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    delays: list[float] = []
    supervisor = Supervisor(
        free_endpoint(),
        services=("world",),
        commands={"world": CRASH},
        on_restart=lambda name, code, delay_s: delays.append(delay_s),
    )
    try:
        supervisor.start()
        time.sleep(3.0)
    finally:
        supervisor.stop()
    child = supervisor.child("world")
    assert 2 <= len(delays) <= 4, delays  # 0.5 + 1 + 2 s of back-off fit into 3 s, with the runs
    assert delays == [RESTART_FIRST_S * 2.0**i for i in range(len(delays))]
    assert child.restarts <= len(delays)
    log = default_log_dir(supervisor.endpoint) / "world.log"
    assert log.is_relative_to(tmp_path / "state")
    assert log.read_text().count("crashing on purpose") == child.restarts + 1


def test_replace_names_an_unknown_service(tmp_path: Path) -> None:
    supervisor = Supervisor(free_endpoint(), log_dir=tmp_path, commands={"planner": CRASH})
    with pytest.raises(ValueError, match=r"--replace = 'planner': is not a service"):
        supervisor.start()
    supervisor.stop()
