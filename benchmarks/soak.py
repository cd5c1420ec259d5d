"""A day of missions through one ``up``: memory, threads, files, logs, missions and messages lost.

    .venv/bin/python benchmarks/soak.py --hours 2 [--out out/soak] [--kill-every-s 300]
                                        [--fleet-share 0.25] [--seed 1] [--sample-every-s 30]

Starts ``auv-mission up --fleet`` (the router and the services as its children) and a second
recorder of everything (``serve recorder``, the reference), then flies missions back to back
through them with ``auv-mission run --endpoint`` for ``--hours``: one vehicle on
``scenarios/small.toml`` or, a ``--fleet-share`` of the time, a fleet of three on
``scenarios/fleet.toml`` (4800 s of budget), each with a random seed. Every ``--kill-every-s`` one
of the services that may die without losing a mission (the router, the world, a planner) is
killed with SIGKILL, in turn, and ``up`` starts it again. The vehicle and the fleet service are
left alone: each holds missions in flight, and their loss is the mission's (docs/mission.md).

Every ``--sample-every-s`` it notes, per process (``up`` itself, each of its children by name,
the reference recorder): resident memory, threads, open files, and each log's size. At the end it
reads every mission's own recording against the reference's messages of the same vehicles over
the same span (by key and payload) and writes ``OUT/soak.md``: the missions flown, lost (no
summary, outcome ``error``, or a recording without the summary) and late, the messages either
recording lacks, and per process the figures at the start, after the first hour and at the end
(the goal: at most 10 % more memory after the first hour, flat threads and files). The samples
are in ``OUT/samples.csv``, the missions in ``OUT/missions.csv``.
"""

from __future__ import annotations

import argparse
import bisect
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import psutil
from mcap.records import Channel, Schema
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader

from auv_mission.common.bus import Bus, BusOptions
from auv_mission.common.messages import MessageError, decode
from auv_mission.recording import pieces_of, read_recording
from auv_mission.supervisor import free_endpoint, read_pid_file

ROOT = Path(__file__).resolve().parents[1]
AUV_MISSION = [sys.executable, "-m", "auv_mission"]
VICTIMS = ("router", "path_planner", "world", "route_planner")
"""What is killed, in turn: each may die mid-mission without losing it."""
FLEET_BUDGET_S = 4800.0
EDGE_NS = 500_000_000
"""A mission's span in the reference: its own recording's, 0.5 s wider each side (each recorder
notes the time it received a message)."""


@dataclass
class Flown:
    """One mission of the soak."""

    n: int
    kind: str
    seed: int
    out: Path
    started_s: float
    ended_s: float = 0.0
    exit_code: int = -1
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def lost(self) -> bool:
        """No summary, or the mission ended in an error, or its recording lacks its end."""
        s = self.summary
        return not s or s.get("outcome") == "error" or not s.get("recording_complete", False)


def processes(up: psutil.Process, reference: psutil.Process) -> dict[str, psutil.Process]:
    """``up``, its children by name (from the state file's pids), the reference recorder."""
    found = {"up": up, "reference-recorder": reference}
    for child in up.children():
        try:
            argv = child.cmdline()
        except psutil.Error:
            continue
        if "serve" in argv:
            i = argv.index("serve")
            name = argv[i + 1] if i + 1 < len(argv) else "?"
            found[name] = child
    return found


def sample(at_s: float, procs: dict[str, psutil.Process], logs: Path) -> list[dict[str, Any]]:
    rows = []
    for name, proc in procs.items():
        try:
            with proc.oneshot():
                rss, threads, fds = proc.memory_info().rss, proc.num_threads(), proc.num_fds()
        except psutil.Error:
            continue
        log = logs / f"{name}.log"
        rows.append(
            {
                "t_s": round(at_s, 1),
                "process": name,
                "pid": proc.pid,
                "rss_mb": round(rss / 2**20, 2),
                "threads": threads,
                "fds": fds,
                "log_bytes": log.stat().st_size if log.is_file() else 0,
                "log_files": len(list(logs.glob(f"{name}.log*"))),
            }
        )
    return rows


def fly(
    n: int, rng: np.random.Generator, endpoint: str, out: Path, fleet_share: float, started: float
) -> Flown:
    fleet = rng.random() < fleet_share
    seed = int(rng.integers(1, 1_000_000))
    where = out / "missions" / f"{n:04d}"
    argv = [*AUV_MISSION, "run", "--endpoint", endpoint, "--seed", str(seed), "--out", str(where), "--quiet"]
    if fleet:
        scenario = out / "fleet.toml"
        argv += ["--scenario", str(scenario)]
    else:
        argv += ["--scenario", str(ROOT / "scenarios" / "small.toml")]
    flown = Flown(n, "fleet" if fleet else "single", seed, where, time.monotonic() - started)
    done = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT, check=False)
    flown.ended_s, flown.exit_code = time.monotonic() - started, done.returncode
    try:
        flown.summary = json.loads((where / "summary.json").read_text())
    except (OSError, ValueError):
        flown.summary = {}
    if flown.lost:
        (where / "run.stderr").write_text(done.stderr)
    # Keep the disk bounded: a mission's folder is its recording and summary (and the logs of
    # its recorder); the figure is not needed.
    (where / "mission.png").unlink(missing_ok=True)
    return flown


def kill(victim: str, endpoint: str) -> int | None:
    """SIGKILL the child ``victim`` of the supervisor on ``endpoint``; its pid."""
    state = read_pid_file(endpoint) or {}
    pid = (state.get("children", {}).get(victim) or {}).get("pid")
    if isinstance(pid, int):
        try:
            os.kill(pid, signal.SIGKILL)
            return pid
        except ProcessLookupError:
            return None
    return None


def _records(path: Path) -> Any:
    """Every message record of a recording (each of its pieces), with its channel's topic, as
    far as it reads; streamed, not held (the reference holds a million messages)."""
    for piece in pieces_of(path):
        channels: dict[int, str] = {}
        with piece.open("rb") as stream:
            try:
                for record in StreamReader(stream).records:
                    if isinstance(record, Channel):
                        channels[record.id] = record.topic
                    elif isinstance(record, McapMessage):
                        yield record.log_time, channels.get(record.channel_id, ""), bytes(record.data)
                    elif isinstance(record, Schema):
                        continue
            except Exception:  # a piece cut short: what came before counts
                continue


def _the_references_own(topic: str, data: bytes) -> bool:
    """An event of the reference recorder itself (it has no ``--mission``): about the reference,
    not any mission, so no mission's recording need hold it."""
    if not topic.endswith("/recorder/events"):
        return False
    try:
        return bool(decode(data).body.get("mission") == "")
    except MessageError:
        return False


def messages_lost(flown: list[Flown], reference: Path) -> tuple[int, int, int]:
    """Against the reference: (messages of the missions' vehicles in the missions' spans the
    reference holds, of those a mission's own recording lacks, what a mission holds and the
    reference lacks)."""
    windows: list[tuple[int, int, int]] = []
    own: list[Counter[int]] = []
    vehicles: list[tuple[str, ...]] = []
    for f in flown:
        try:
            recording = read_recording(f.out / "mission.mcap")
        except Exception:
            continue
        if not recording.messages:
            continue
        times = [m.log_time_ns for m in recording.messages]
        windows.append((min(times) - EDGE_NS, max(times) + EDGE_NS, len(own)))
        own.append(Counter(hash((m.key, m.payload)) for m in recording.messages))
        names = ("auv1",) if f.kind == "single" else ("auv1", "auv2", "auv3")
        vehicles.append(tuple(f"auv/{v}/" for v in names))
    windows.sort()
    starts = [w[0] for w in windows]
    in_reference = lacked_by_own = 0
    seen: list[Counter[int]] = [Counter() for _ in own]
    for log_time, topic, data in _records(reference):
        k = bisect.bisect_right(starts, log_time) - 1
        if k < 0 or log_time > windows[k][1]:
            continue
        index = windows[k][2]
        if not topic.startswith(vehicles[index]) or _the_references_own(topic, data):
            continue
        digest = hash((topic, data))
        in_reference += 1
        seen[index][digest] += 1
        if seen[index][digest] > own[index][digest]:
            lacked_by_own += 1
    lacked_by_reference = sum(
        max(c - seen[i][d], 0) for i, counts in enumerate(own) for d, c in counts.items()
    )
    return in_reference, lacked_by_own, lacked_by_reference


def figures(rows: list[dict[str, Any]], hour_s: float) -> list[str]:
    """Per process: memory, threads and files at the start, after the first hour and at the end,
    each from the same process (a process started again is a new life: its own row)."""
    lines = [
        "| process | pid | lived min | RSS MB start / 1 h / end | growth after 1 h | threads | files"
        " | log MB max |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    lives: dict[tuple[str, int], list[dict[str, Any]]] = {}
    for r in rows:
        lives.setdefault((r["process"], r["pid"]), []).append(r)
    for (name, pid), life in sorted(lives.items(), key=lambda kv: (kv[0][0], kv[1][0]["t_s"])):
        lived_s = life[-1]["t_s"] - life[0]["t_s"]
        if lived_s < 600.0:
            continue  # short lives (between kills) are summed up below
        first = life[0]
        at_hour = next((r for r in life if r["t_s"] - first["t_s"] >= hour_s), None)
        last = life[-1]
        after = [r for r in life if at_hour is not None and r["t_s"] >= at_hour["t_s"]]
        growth = f"{(last['rss_mb'] / at_hour['rss_mb'] - 1) * 100:+.1f} %" if at_hour else "-"
        threads = [r["threads"] for r in after] or [r["threads"] for r in life]
        fds = [r["fds"] for r in after] or [r["fds"] for r in life]
        mid = f"{at_hour['rss_mb']:.0f}" if at_hour else "-"
        lines.append(
            f"| {name} | {pid} | {lived_s / 60:.0f} | {first['rss_mb']:.0f} / {mid} / {last['rss_mb']:.0f} | "
            f"{growth} | {min(threads)}-{max(threads)} | {min(fds)}-{max(fds)} | "
            f"{max(r['log_bytes'] for r in life) / 2**20:.2f} |"
        )
    short: dict[str, list[dict[str, Any]]] = {}
    for (name, _), life in lives.items():
        if life[-1]["t_s"] - life[0]["t_s"] < 600.0:
            short.setdefault(name, []).extend(life)
    for name, samples in sorted(short.items()):
        rss = [r["rss_mb"] for r in samples]
        threads = [r["threads"] for r in samples]
        fds = [r["fds"] for r in samples]
        lines.append(
            f"| {name} (lives under 10 min: {len({r['pid'] for r in samples})}) | - | - | "
            f"max {max(rss):.0f} | - | {min(threads)}-{max(threads)} | {min(fds)}-{max(fds)} | "
            f"{max(r['log_bytes'] for r in samples) / 2**20:.2f} |"
        )
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--hours", type=float, default=2.0)
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "soak")
    parser.add_argument("--kill-every-s", type=float, default=300.0)
    parser.add_argument("--fleet-share", type=float, default=0.25)
    parser.add_argument("--sample-every-s", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--report", type=Path, metavar="DIR", help="only write DIR's report again (soak.md, soak.png)"
    )
    args = parser.parse_args()
    if args.report is not None:
        return report(args.report)

    out: Path = args.out
    shutil.rmtree(out, ignore_errors=True)
    (out / "missions").mkdir(parents=True)
    (out / "command.txt").write_text(
        f".venv/bin/python benchmarks/soak.py --hours {args.hours:g} --kill-every-s {args.kill_every_s:g} "
        f"--fleet-share {args.fleet_share:g} --seed {args.seed}\n"
    )
    fleet_text = (ROOT / "scenarios" / "fleet.toml").read_text()
    (out / "fleet.toml").write_text(
        fleet_text.replace("time_budget_s = 7200.0", f"time_budget_s = {FLEET_BUDGET_S}")
    )
    endpoint, logs = free_endpoint(), out / "logs"
    rng = np.random.default_rng(args.seed)
    up = subprocess.Popen(
        [*AUV_MISSION, "up", "--fleet", "--endpoint", endpoint, "--log-dir", str(logs)],
        stdout=subprocess.DEVNULL,
        stderr=(out / "up.log").open("wb"),
        cwd=ROOT,
    )
    reference_log = (out / "reference-recorder.log").open("wb")
    reference = None
    flown: list[Flown] = []
    rows: list[dict[str, Any]] = []
    kills: list[tuple[float, str, int | None]] = []
    started = time.monotonic()
    try:
        while not (read_pid_file(endpoint) or {}).get("ready"):
            if up.poll() is not None or time.monotonic() - started > 120.0:
                raise SystemExit(f"soak: the supervisor did not come up (see {out / 'up.log'})")
            time.sleep(0.2)
        reference = subprocess.Popen(
            [*AUV_MISSION, "serve", "recorder", "--out", str(out / "reference.mcap"), "--connect", endpoint],
            stdout=reference_log,
            stderr=subprocess.STDOUT,
            cwd=ROOT,
        )
        with Bus(BusOptions(connect=(endpoint,))) as bus:  # the reference listens before the first mission
            while not any(n.endswith(f"-{reference.pid}") for n in bus.instances()):
                if reference.poll() is not None:
                    raise SystemExit(f"soak: the reference recorder exited (see {reference_log.name})")
                time.sleep(0.1)
        started = time.monotonic()
        next_kill, next_sample, turn = args.kill_every_s, 0.0, 0
        procs = processes(psutil.Process(up.pid), psutil.Process(reference.pid))
        while (now := time.monotonic() - started) < args.hours * 3600.0:
            flown.append(fly(len(flown), rng, endpoint, out, args.fleet_share, started))
            f = flown[-1]
            print(
                f"{f.ended_s / 60:6.1f} min  mission {f.n} ({f.kind}, seed {f.seed}): "
                f"{f.summary.get('outcome', 'no summary')}{'  LOST' if f.lost else ''}",
                flush=True,
            )
            now = time.monotonic() - started
            if now >= next_sample:
                procs = processes(psutil.Process(up.pid), psutil.Process(reference.pid))
                rows += sample(now, procs, logs)
                next_sample = now + args.sample_every_s
            if now >= next_kill:
                victim = VICTIMS[turn % len(VICTIMS)]
                turn += 1
                kills.append((now, victim, kill(victim, endpoint)))
                next_kill = now + args.kill_every_s
        rows += sample(
            time.monotonic() - started, processes(psutil.Process(up.pid), psutil.Process(reference.pid)), logs
        )
    finally:
        if reference is not None:
            reference.send_signal(signal.SIGTERM)
            reference.wait(timeout=60)
        up.send_signal(signal.SIGTERM)
        up.wait(timeout=120)
    write_tables(out, flown, rows, kills)
    return report(out)


def write_tables(out: Path, flown: list[Flown], rows: list[dict[str, Any]], kills: list[Any]) -> None:
    """``samples.csv``, ``missions.csv`` and ``kills.csv``: what :func:`report` reads."""
    with (out / "samples.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    with (out / "missions.csv").open("w", newline="") as f:
        table = csv.writer(f)
        table.writerow(["n", "kind", "seed", "started_s", "ended_s", "exit_code", "outcome", "lost"])
        for m in flown:
            row = [m.n, m.kind, m.seed, round(m.started_s, 1), round(m.ended_s, 1), m.exit_code]
            table.writerow([*row, m.summary.get("outcome"), m.lost])
    with (out / "kills.csv").open("w", newline="") as f:
        table = csv.writer(f)
        table.writerow(["t_s", "victim", "pid"])
        table.writerows([round(t, 1), v, pid] for t, v, pid in kills)


def read_tables(out: Path) -> tuple[list[Flown], list[dict[str, Any]], list[str]]:
    """The missions (with their summaries), the samples and the victims of a soak's folder. A
    folder without ``kills.csv`` (an earlier version) counts the kills in ``up.log``."""
    flown = []
    with (out / "missions.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            where = out / "missions" / f"{int(r['n']):04d}"
            m = Flown(
                int(r["n"]), r["kind"], int(r["seed"]), where, float(r["started_s"]), float(r["ended_s"])
            )
            m.exit_code = int(r["exit_code"])
            try:
                m.summary = json.loads((where / "summary.json").read_text())
            except (OSError, ValueError):
                m.summary = {}
            flown.append(m)
    with (out / "samples.csv").open(newline="") as f:
        rows: list[dict[str, Any]] = [
            {k: (v if k == "process" else float(v) if "." in v else int(v)) for k, v in r.items()}
            for r in csv.DictReader(f)
        ]
    if (out / "kills.csv").is_file():
        with (out / "kills.csv").open(newline="") as f:
            victims = [r["victim"] for r in csv.DictReader(f)]
    else:
        said = (out / "up.log").read_text().splitlines()
        victims = [line.split()[1] for line in said if "exited (-9)" in line]
    return flown, rows, victims


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Memory, threads and open files of each process over the soak (a process started again
    after a kill shows as a drop: a new life)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for name in sorted({r["process"] for r in rows}):
        mine = [r for r in rows if r["process"] == name]
        hours = [r["t_s"] / 3600.0 for r in mine]
        for ax, measure in zip(axes, ("rss_mb", "threads", "fds"), strict=True):
            ax.plot(hours, [r[measure] for r in mine], label=name, linewidth=1)
    for ax, label in zip(axes, ("resident memory (MB)", "threads", "open files"), strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("hours")
    axes[0].legend(fontsize=7, ncol=3)
    fig.suptitle("benchmarks/soak.py: each process of one up over the soak")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(out: Path) -> int:
    """``soak.md`` and ``soak.png`` of a soak's folder (module docstring)."""
    flown, rows, victims = read_tables(out)
    in_reference, lacked_by_own, lacked_by_reference = messages_lost(flown, out / "reference.mcap")
    outcomes = Counter(m.summary.get("outcome", "no summary") for m in flown)
    lost = [m for m in flown if m.lost]
    hours = max((r["t_s"] for r in rows), default=0.0) / 3600.0
    command = (out / "command.txt").read_text().strip() if (out / "command.txt").is_file() else ""
    lines = [
        f"# Soak: {hours:.2f} h of missions through one `up`",
        "",
        f"`{command}`" if command else "",
        "",
        f"- missions flown: {len(flown)} ({sum(m.kind == 'fleet' for m in flown)} fleets of three); "
        f"outcomes: {dict(outcomes)}",
        f"- **missions lost: {len(lost)}**" + (f" ({', '.join(str(m.n) for m in lost)})" if lost else ""),
        f"- services killed (SIGKILL, in turn): {len(victims)} ({dict(Counter(victims))})",
        f"- messages of the missions' vehicles the reference recorder holds: {in_reference}; "
        f"a mission's own recording lacks **{lacked_by_own}** of them; the reference lacks "
        f"**{lacked_by_reference}** of the missions' own",
        "",
        *figures(rows, 3600.0),
        "",
        "![each process over the soak](soak.png)",
        "",
    ]
    plot(rows, out / "soak.png")
    (out / "soak.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0 if not lost else 1


if __name__ == "__main__":
    sys.exit(main())
