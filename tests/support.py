"""What the tests of several folders share: waiting for a condition, never for a time (a test
must not depend on the machine's speed or load; a timeout only bounds a hang), a deadline clock
the test moves, and the mcap library's own reading of a recording."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import pytest
from mcap.reader import NonSeekingReader

from auv_mission.common import deadlines

T = TypeVar("T")

HANG_S = 120.0
"""How long a condition is waited for before the test fails: only a hang takes this long."""


def until(condition: Callable[[], T], what: str, timeout_s: float = HANG_S, poll_s: float = 0.02) -> T:
    """Wait until ``condition()`` is true and return its value; ``AssertionError`` naming
    ``what`` if it is not within ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not (found := condition()):
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s:g} s: {what}")
        time.sleep(poll_s)
    return found


DEADLINE_S = 1.0
"""The deadline of the tests that run on a :class:`CheckClock`."""


@dataclass
class CheckClock:
    """The deadlines' clock in a test: it reads 0 s (before :data:`DEADLINE_S`) until its
    ``passes_at``-th reading and 2 s (after it) from then on; with ``passes_at`` ``None`` the
    deadline never passes. ``reads`` counts the readings."""

    passes_at: int | None = None
    reads: int = 0

    def __call__(self) -> float:
        self.reads += 1
        return 2.0 if self.passed else 0.0

    @property
    def passed(self) -> bool:
        """Whether the deadline has passed on this clock (at its last reading)."""
        return self.passes_at is not None and self.reads >= self.passes_at


def on_clock(monkeypatch: pytest.MonkeyPatch, passes_at: int | None) -> CheckClock:
    """Put every deadline check on a :class:`CheckClock` for this test."""
    clock = CheckClock(passes_at)
    monkeypatch.setattr(deadlines, "now_s", clock)
    return clock


def library_read(path: Path) -> tuple[list[tuple[str, bytes]], BaseException | None]:
    """The messages the mcap library's own reader yields from ``path`` (topic, data), and what it
    raised at the end (``None`` for a complete file). ``NonSeekingReader`` reads front to back;
    ``make_reader`` on a file without footer raises before any message."""
    found = []
    with path.open("rb") as stream:
        try:
            for _, channel, message in NonSeekingReader(stream).iter_messages(log_time_order=False):
                found.append((channel.topic, bytes(message.data)))
        except Exception as exc:  # at the cut of a file without footer
            return found, exc
    return found, None
