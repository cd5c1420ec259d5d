"""The deadline of the request being answered: when a planner must have replied by.

Every query on the bus carries the time its querier still waits for it, as the selector
parameter ``timeout_s`` (``auv/auv1/path_planner/plan?timeout_s=29.871``: Zenoh's own way to pass
arguments with a query, so the message formats and a replacement planner are untouched). The
serving instance notes when the query arrived; its deadline is then ``arrival + timeout_s`` less
:data:`REPLY_MARGIN_S` for the reply's way back, on this machine's monotonic clock (no clock is
shared between machines). The thread that answers a query runs the handler inside
:func:`answering`, and a planner asks :func:`remaining_s` how long it may still work: the
algorithms take that as their ``deadline_s`` and return their best answer so far when it passes.
A request whose deadline has passed before it is started (it waited in the queue) is answered
with an error at once, without work (:class:`auv_mission.common.bus.Bus`).

Outside a query (in-process, the command line) there is no deadline.

Every deadline here is read on one clock, :func:`now_s`: the monotonic clock in production. A
test replaces it (``monkeypatch.setattr(deadlines, "now_s", fake)``) with a clock of its own, e.g.
one on which the deadline passes at the tenth check, so that "the planner stops at its deadline"
is decided by the checks a planner makes, not by how fast the machine runs it.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

REPLY_MARGIN_S = 0.2
"""Kept for the reply to reach the querier before its timeout."""
PARAMETER = "timeout_s"

_current = threading.local()


def now_s() -> float:
    """The time on the deadlines' clock (s): ``time.monotonic()``. Looked up at each call, so a
    test may replace this module attribute with a fake clock (module docstring)."""
    return time.monotonic()


def deadline_from(arrived_s: float, parameter: str | None) -> float | None:
    """The monotonic deadline of a query that arrived at ``arrived_s`` with ``timeout_s`` as
    given (``None``: none given, or not a positive number)."""
    try:
        timeout_s = float(parameter) if parameter is not None else None
    except ValueError:
        return None
    if timeout_s is None or not timeout_s > 0.0:
        return None
    return arrived_s + timeout_s - REPLY_MARGIN_S


@contextlib.contextmanager
def answering(deadline_s: float | None) -> Iterator[None]:
    """Run the handler of a query with this (monotonic) deadline."""
    previous = getattr(_current, "deadline_s", None)
    _current.deadline_s = deadline_s
    try:
        yield
    finally:
        _current.deadline_s = previous


class DeadlineError(RuntimeError):
    """The deadline passed before a planner had a first answer (the service answers with an error)."""


def passed(deadline_s: float | None) -> bool:
    """Whether the monotonic deadline ``deadline_s`` has passed (``None``: never). What the
    algorithms call once per iteration."""
    return deadline_s is not None and now_s() >= deadline_s


def current() -> float | None:
    """The monotonic deadline of the query this thread answers, ``None`` if none."""
    return getattr(_current, "deadline_s", None)


def remaining_s() -> float | None:
    """How long the query this thread answers may still take (s, may be negative), or ``None``."""
    deadline = current()
    return None if deadline is None else deadline - now_s()
