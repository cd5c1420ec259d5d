"""Recorder benchmark: how fast :class:`auv_mission.recording.McapRecorder` takes a mission's messages.

    .venv/bin/python benchmarks/recording.py [--copies N] [--flush-every M] [--repeats R] [--at COMMIT]

The messages of a recorded mission (``tests/golden/late-3.mcap``: every message type, payloads
from a few bytes to the world's map) are written ``--copies`` times into a fresh recorder in a
temporary folder, with a flush after every ``--flush-every`` messages (a mission puts about 40 on
the bus in the recorder's 0.25 s), then closed. Printed: messages and payload megabytes per second
over the whole (write, flush, close; and per CPU second: other work on the machine moves wall
time more), the mean ``write`` call (what a Zenoh callback waits for)
and ``flush`` call, and the file's size. Best of ``--repeats``.

``--at COMMIT``: the same with ``auv_mission/recording.py`` as it was at that commit (``git show``),
e.g. the recorder before the in-memory spool. With the spool, ``--outage`` measures the same
while every write to the disk fails (ENOSPC): the messages go to memory alone.
"""

from __future__ import annotations

import argparse
import errno
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

from auv_mission import recording as current

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "tests" / "golden" / "late-3.mcap"


def module_at(commit: str) -> ModuleType:
    """``auv_mission/recording.py`` of ``commit``, imported as a module of its own."""
    source = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{commit}:auv_mission/recording.py"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    folder = Path(tempfile.mkdtemp(prefix="recording-at-"))
    (folder / "recording_at.py").write_text(source)
    spec = importlib.util.spec_from_file_location("recording_at", folder / "recording_at.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look themselves up there
    spec.loader.exec_module(module)
    return module


class FullDisk(current.Files):
    """Every write fails as on a full disk."""

    def pwrite(self, fd: int, data: memoryview, offset: int) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def measure(module: ModuleType, copies: int, flush_every: int, outage: bool) -> dict[str, float]:
    """One run: messages/s, MB/s of payload, mean write and flush (us), file bytes."""
    messages = current.read_recording(MISSION).messages
    extra: dict[str, Any] = {"files": FullDisk(), "on_event": lambda event: None} if outage else {}
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bench.mcap"
        write_s = flush_s = 0.0
        flushes = 0
        started, cpu_started = time.perf_counter(), time.process_time()
        recorder = module.McapRecorder(path, {"mission": {"m": "bench"}}, flush_interval_s=3600, **extra)
        for copy in range(copies):
            for i, m in enumerate(messages):
                t = time.perf_counter()
                recorder.write(m.key, m.payload, m.log_time_ns + copy)
                write_s += time.perf_counter() - t
                if i % flush_every == flush_every - 1:
                    t = time.perf_counter()
                    recorder.flush()
                    flush_s += time.perf_counter() - t
                    flushes += 1
        recorder.close()
        total_s = time.perf_counter() - started
        cpu_s = time.process_time() - cpu_started
        size = path.stat().st_size if path.exists() else 0
    count = copies * len(messages)
    payload_mb = copies * sum(len(m.payload) for m in messages) / 1e6
    return {
        "messages_per_s": count / total_s,
        "messages_per_cpu_s": count / cpu_s,
        "mb_per_s": payload_mb / total_s,
        "write_us": write_s / count * 1e6,
        "flush_us": flush_s / max(flushes, 1) * 1e6,
        "file_bytes": size,
        "messages": count,
        "payload_mb": payload_mb,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--copies", type=int, default=20, help="the mission's messages, this many times")
    parser.add_argument("--flush-every", type=int, default=40, help="a flush after this many messages")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--at", default="", help="recording.py as it was at this git commit")
    parser.add_argument("--outage", action="store_true", help="every write to the disk fails (ENOSPC)")
    args = parser.parse_args(argv)
    module = module_at(args.at) if args.at else current
    if args.outage and module is not current:
        parser.error("--outage needs the recorder of today (its files seam)")
    runs = [measure(module, args.copies, args.flush_every, args.outage) for _ in range(args.repeats)]
    best = max(runs, key=lambda r: r["messages_per_s"])
    label = f"recording.py at {args.at}" if args.at else "recording.py (working tree)"
    print(
        f"{label}{' during a disk outage' if args.outage else ''}: {best['messages']:.0f} messages, "
        f"{best['payload_mb']:.1f} MB of payload, a flush every {args.flush_every}, best of {args.repeats}"
    )
    print(
        f"  {best['messages_per_s']:9.0f} messages/s  {best['mb_per_s']:7.1f} MB/s of payload  "
        f"({best['messages_per_cpu_s']:.0f} messages per CPU second)"
    )
    print(f"  write {best['write_us']:7.1f} us mean   flush {best['flush_us']:8.1f} us mean")
    print(f"  file {best['file_bytes'] / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
