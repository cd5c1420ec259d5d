"""The recorder process (``auv-mission serve recorder --out FILE``): every message on ``auv/**``
into one MCAP file.

Publications, and the requests and replies of every query (the services publish a copy of each on
``<key>/request`` and ``<key>/reply``, :mod:`auv_mission.common.bus`), arrive here through one subscription
and go to :class:`auv_mission.recording.McapRecorder`, which flushes every ``FLUSH_S``. The
file's metadata holds the scenario (name, seed, file), the versions of the project and its main
libraries and the git commit; the scenario file itself is an attachment.

A disk that fails (full, read-only, an I/O error, the file deleted) does not stop the recorder:
it records into memory and writes when it can again (:mod:`auv_mission.recording`). Each storage
fault, and writing again after one, is printed on stderr and published as a ``mission.event``
(``kind`` ``fault`` or ``recording``, ``detail.source`` ``recorder``) on
``auv/<vehicle>/recorder/events``; the recorder's own subscription records it too. So is each
time its router was gone (``kind`` ``link``, with how long: :mod:`auv_mission.common.link`).

The metadata also notes the numeric kernels of this process (:mod:`auv_mission.kernels`), which
are the planners' when one supervisor started both: ``replay --check`` plans again with them.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from auv_mission import kernels
from auv_mission.common.bus import PREFIX, Bus, BusOptions, key
from auv_mission.common.link import Outage, link_detail
from auv_mission.common.messages import Message, MissionEvent
from auv_mission.recording import McapRecorder, StorageEvent, piece_path
from auv_mission.supervisor import RESTARTS_ENV

ROOT = Path(__file__).resolve().parent.parent
FLUSH_S = 0.25
"""The recorder ends its chunk this often: a SIGKILL loses at most this much of what it had."""


def commit() -> str:
    """The git commit of the code (``unknown`` outside a git checkout)."""
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for package in ("auv-mission", "eclipse-zenoh", "numpy", "scipy", "msgpack", "mcap"):
        try:
            out[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            out[package] = "unknown"
    return out


PIECE_BYTES = 256 * 2**20
"""A recording goes on in a new piece once its file holds this much (``serve recorder
--piece-mb``): the MCAP writer keeps an index entry per chunk for the file's summary, so its
memory grows with the file (38 MB over the 30,000 chunks of two hours of a busy bus:
benchmarks/soak.py); finishing the piece writes its summary and frees them."""
PIECE_CHECK_S = 1.0
"""How often the recorder looks at its file's size."""


def main(
    options: BusOptions,
    stop: threading.Event,
    out: Path,
    scenario_file: Path | None = None,
    seed: int | None = None,
    mission: str = "",
    only_vehicle: bool = False,
    piece_bytes: int = PIECE_BYTES,
) -> int:
    """Record ``auv/**`` (with ``only_vehicle``: ``auv/<options.vehicle>/**``, one mission among
    several on the bus) into ``out`` until ``stop`` is set: the file is opened first and finished
    last, after the session is closed, so no message arrives once it is finished.

    The subscription comes first: what arrives while the file is opened is written first.
    A recorder its supervisor started again (``AUV_MISSION_RESTARTS`` > 0) writes the next piece,
    ``out`` with ``.N`` before its suffix, and leaves what its predecessor recorded as it is:
    :func:`auv_mission.recording.read_recording` joins the pieces. Nor does any recorder write over
    a piece that holds something (one started again by compose, or by hand): it takes the next.
    A piece that holds ``piece_bytes`` is finished and the recording goes on in the next one.
    """
    restarts = os.environ.get(RESTARTS_ENV, "0")
    piece = _free_piece(out, int(restarts) if restarts.isdigit() else 0)
    early = _Early()
    bus = Bus(options)
    report = Reporter(bus, key(options.vehicle, "recorder", "events"), mission)
    recorder: McapRecorder | None = None
    try:
        # Subscribed before anything else is done (the commit, the file): a recorder started again
        # after a crash loses only what passed while it started (tests/system/test_faults.py).
        keys = f"{PREFIX}/{options.vehicle}/**" if only_vehicle else f"{PREFIX}/**"
        record = bus.subscribe(keys, early.write)
        bus.on_outage(report.outage)
        recorder = _opened(piece_path(out, piece), options, scenario_file, seed, mission, piece, report)
        early.to(recorder)
        try:
            with bus.announce("recorder"):
                while not stop.wait(PIECE_CHECK_S):
                    if recorder.file_bytes >= piece_bytes:
                        piece = _free_piece(out, piece + 1)
                        full = recorder
                        recorder = _opened(
                            piece_path(out, piece), options, scenario_file, seed, mission, piece, report
                        )
                        early.to(recorder)  # from now on into the new piece; the full one is finished
                        full.close()
        finally:
            record.undeclare()
            report.bus = None  # what close() reports goes to stderr alone
            bus.close()  # before the file is finished: no message arrives after it
    finally:
        report.bus = None
        bus.close()
        if recorder is not None:
            recorder.close()
    return 0


def _free_piece(out: Path, piece: int) -> int:
    """The first piece from ``piece`` on that holds nothing (never over what is recorded: a
    recorder restarted by compose writes on)."""
    while (taken := piece_path(out, piece)).is_file() and taken.stat().st_size > 0:
        piece += 1
    return piece


class Reporter:
    """The recorder's storage events: one line on stderr each, and a ``mission.event`` on
    ``events_key`` while ``bus`` is set (the recorder receives it too, so it is recorded)."""

    def __init__(self, bus: Bus | None, events_key: str, mission: str) -> None:
        self.bus = bus
        self.events_key = events_key
        self.mission = mission

    def __call__(self, event: StorageEvent) -> None:
        print(f"recorder: {event.message}", file=sys.stderr, flush=True)
        self._publish(event.kind, event.detail())

    def outage(self, outage: Outage) -> None:
        """The router was gone: what was put on the bus meanwhile and not held by its publisher
        is not in the recording; a ``link`` event says when and how long."""
        print(
            f"recorder: the router was gone {outage.gap_s:.1f} s; recording on", file=sys.stderr, flush=True
        )
        self._publish("link", {"source": "recorder", **link_detail(outage)})

    def _publish(self, kind: str, detail: dict[str, Any]) -> None:
        bus = self.bus
        if bus is None:
            return
        body = MissionEvent(kind=kind, mission=self.mission, detail=detail)
        try:
            bus.publish(self.events_key, Message(MissionEvent.TYPE, body))
        except Exception as exc:  # the bus going away must not stop the recording
            print(f"recorder: could not publish on {self.events_key}: {exc}", file=sys.stderr, flush=True)


class _Early:
    """What arrives before the file is open is kept, and written first once it is (in order);
    :meth:`to` a new piece's recorder, every message after it goes there (none to the old one,
    which may then be finished)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._held: list[tuple[str, bytes, int]] = []
        self._recorder: McapRecorder | None = None

    def write(self, key_expr: str, payload: bytes) -> None:
        now_ns = time.time_ns()
        with self._lock:
            if self._recorder is None:
                self._held.append((key_expr, payload, now_ns))
                return
            self._recorder.write(key_expr, payload, now_ns)

    def to(self, recorder: McapRecorder) -> None:
        with self._lock:
            for key_expr, payload, log_time_ns in self._held:
                recorder.write(key_expr, payload, log_time_ns)
            self._held.clear()
            self._recorder = recorder


def _opened(
    out: Path,
    options: BusOptions,
    scenario_file: Path | None,
    seed: int | None,
    mission: str,
    piece: int,
    report: Reporter,
) -> McapRecorder:
    """The MCAP recorder of ``out``, its metadata (the mission, the versions, the commit) and the
    scenario written (or held, when ``out`` cannot be written yet: ``report`` is told)."""
    scenario_text = scenario_file.read_bytes() if scenario_file is not None else b""
    metadata = {
        "mission": {
            "mission": mission,
            "scenario_file": str(scenario_file) if scenario_file else "(the paper's defaults)",
            "seed": "" if seed is None else str(seed),
            "vehicle": options.vehicle,
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "piece": str(piece),
        },
        "versions": {**versions(), "commit": commit()},
        "kernels": kernels.metadata(),  # what replay --check plans again with
    }
    attachments = [("scenario.toml", "application/toml", scenario_text)]
    return McapRecorder(out, metadata, attachments, flush_interval_s=FLUSH_S, on_event=report)
