"""``auv-mission replay FILE.mcap``: a recorded mission as evidence and as a test case.

- :func:`mission_summary`: the mission's ``summary.json`` from the recording alone (the vehicle
  publishes it at the end, on ``auv/<vehicle>/vehicle/summary``); a recording cut short has none,
  and gets a partial summary built from the events and states it holds (``"complete": false``).
  :func:`fleet_summaries`: the same for each vehicle of a fleet's recording (the fleet service's
  record, a ``mission.summary`` on ``auv/<vehicle>/fleet/summary/reply``, is no vehicle's).
- :func:`check`: every recorded route and path planner request is planned again, in this
  process, with today's code, and each reply is compared with the recorded one (every field but
  the measured CPU times); the differences come back readable, first ones first.
  :func:`check_as_recorded` (``replay --check``) does it with the numeric kernels the recording
  was made with (:mod:`auv_mission.kernels`): in a child process started with the recording's
  kernel environment when this one's differs, so the verdict is the same in any shell; a
  recording made with kernels this machine cannot run gets a note saying so.
- :func:`publish`: the recording put back on the bus at its recorded pace (``speed`` times
  faster), so services and tools can consume it as if it were live.
- :func:`figure`: the paper's Fig. 12 of the mission, drawn from the recording alone (the world's
  replies give the map, the graph, the true current and obstacles; the summary, or the states
  and route events of a recording cut short, the routes and the track); a fleet's recording
  with each vehicle's track and routes in its own colour (a vehicle lost: drawn from its states).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from auv_mission import kernels
from auv_mission.common.bus import PREFIX, Bus, BusOptions
from auv_mission.common.messages import Body, Message, decode, encode
from auv_mission.common.path_problem import currents_from_dict
from auv_mission.common.route_problem import route_problem_from_dict
from auv_mission.common.scenario_reader import scenario_from_toml
from auv_mission.common.validation import InputError
from auv_mission.figures import Flight, Scene, render_fleet, render_mission
from auv_mission.recording import RecordedMessage, Recording

PORTABLE_ENV = {
    "NPY_DISABLE_CPU_FEATURES": "AVX512_ICL AVX512_SPR X86_V4",
    "OPENBLAS_CORETYPE": "Haswell",
    "OPENBLAS_NUM_THREADS": "1",
}
"""The environment the golden missions are recorded and checked in: numpy without its AVX-512
kernels and OpenBLAS with one fixed kernel, so any x86-64-v3 machine computes the same bits (the
searches amplify a last-bit difference into another path)."""
PLANNERS = ("route_planner", "path_planner")
IGNORED = frozenset({"cpu_s"})
"""Reply fields that are measurements, not results."""
RTOL = 1e-9
ATOL = 1e-9


@dataclass(frozen=True)
class Difference:
    """One field of one reply that differs from the recording."""

    service: str
    index: int
    request_id: str
    field: str
    recorded: str
    now: str

    def __str__(self) -> str:
        return (
            f"{self.service} request #{self.index} (id {self.request_id}): {self.field}: "
            f"recorded {self.recorded}, now {self.now}"
        )


@dataclass(frozen=True)
class CheckResult:
    checked: dict[str, int]
    differences: list[Difference]
    note: str = ""
    """Why the differences may be the machine's, not the code's (``""``: the recording's own
    kernels were used)."""
    child: bool = False
    """Planned again in a child process with the recording's kernel environment."""

    @property
    def ok(self) -> bool:
        return not self.differences


def planner_pairs(recording: Recording) -> Iterator[tuple[str, Message, str, Message]]:
    """``(service, request, key, recorded reply)`` for every answered planner query, in order."""
    replies: dict[tuple[str, str], Message] = {}
    requests: list[tuple[str, str, Message]] = []
    for m in recording.messages:
        parts = m.key.split("/")
        if len(parts) != 5 or parts[2] not in PLANNERS or parts[3] != "plan":
            continue
        message = m.message
        if message is None:
            continue
        base = "/".join(parts[:4])
        if parts[4] == "request":
            requests.append((parts[2], base, message))
        elif parts[4] == "reply":
            replies[(base, message.id)] = message
    for service, base, request in requests:
        reply = replies.get((base, request.id))
        if reply is not None:
            yield service, request, base, reply


def _compare(recorded: Any, now: Any, where: str) -> Iterator[tuple[str, str, str]]:
    """``(field, recorded, now)`` for each leaf that differs (floats and arrays to 1e-9)."""
    if isinstance(recorded, Body) and isinstance(now, Body):
        recorded, now = recorded.to_dict(), now.to_dict()
    if isinstance(recorded, dict) and isinstance(now, dict):
        yield from _compare_maps(recorded, now, where)
    elif isinstance(recorded, np.ndarray) or isinstance(now, np.ndarray):
        yield from _compare_arrays(np.asarray(recorded), np.asarray(now), where)
    elif isinstance(recorded, list) and isinstance(now, list):
        if len(recorded) != len(now):
            yield f"{where} (length)", str(len(recorded)), str(len(now))
            return
        for i, (x, y) in enumerate(zip(recorded, now, strict=True)):
            yield from _compare(x, y, f"{where}[{i}]")
    elif isinstance(recorded, float) and isinstance(now, (int, float)) and not isinstance(now, bool):
        if not np.isclose(recorded, now, rtol=RTOL, atol=ATOL):
            yield where, _show(recorded), _show(now)
    elif recorded != now:
        yield where, _show(recorded), _show(now)


def _compare_maps(
    recorded: dict[str, Any], now: dict[str, Any], where: str
) -> Iterator[tuple[str, str, str]]:
    for key in sorted(set(recorded) | set(now)):
        if key in IGNORED:
            continue
        if key not in recorded or key not in now:
            yield f"{where}.{key}", _show(recorded.get(key, "(missing)")), _show(now.get(key, "(missing)"))
        else:
            yield from _compare(recorded[key], now[key], f"{where}.{key}")


def _compare_arrays(a: np.ndarray, b: np.ndarray, where: str) -> Iterator[tuple[str, str, str]]:
    if a.shape != b.shape:
        yield f"{where} (shape)", str(a.shape), str(b.shape)
    elif a.size and not np.allclose(a, b, rtol=RTOL, atol=ATOL):
        i = int(np.argmax(~np.isclose(a, b, rtol=RTOL, atol=ATOL).ravel()))
        index = ", ".join(str(int(j)) for j in np.unravel_index(i, a.shape))
        yield f"{where}[{index}]", _show(a.ravel()[i]), _show(b.ravel()[i])


def _show(value: Any) -> str:
    text = repr(value.item() if isinstance(value, np.generic) else value)
    return text if len(text) <= 60 else text[:57] + "..."


def check(recording: Recording, limit: int = 20) -> CheckResult:
    """Plan every recorded planner request again and compare (module docstring)."""
    from auv_mission.services.path_planner.service import PathPlannerService
    from auv_mission.services.route_planner.service import RoutePlannerService

    handlers = {"route_planner": RoutePlannerService().plan, "path_planner": PathPlannerService().plan}
    checked = {s: 0 for s in PLANNERS}
    differences: list[Difference] = []
    for service, request, key, recorded in planner_pairs(recording):
        index = checked[service]
        checked[service] += 1
        try:
            now = decode(encode(handlers[service](request, key)))  # compared as it would travel
        except Exception as exc:  # the service would answer an error: that is a difference too
            now = Message("error", {"error": f"{type(exc).__name__}: {exc}"}, request.time_s, request.id)
        found = [("type", recorded.type, now.type)] if recorded.type != now.type else []
        found += list(_compare(recorded.body, now.body, "body"))
        for field, was, is_now in found:
            if len(differences) < limit:
                differences.append(Difference(service, index, request.id, field, was, is_now))
    return CheckResult(checked, differences)


UNNOTED = (
    "the recording does not say which numeric kernels its planners ran (it was made before they "
    "were noted): planned again with this process's; a difference may be the machine's"
)


def check_as_recorded(path: Path, recording: Recording, limit: int = 20) -> CheckResult:
    """:func:`check` with the numeric kernels the recording was made with (module docstring).

    Its ``kernels`` metadata holds the environment variables that chose them and what they were
    (:mod:`auv_mission.kernels`). When this process's variables are the same, the check runs
    here; else in a child process (``python -m auv_mission.replay FILE``) started with the
    recorded ones, so the shell it is run from does not matter. When the kernels that then run
    differ from the recorded ones (another CPU, another numpy or OpenBLAS), the result's note
    says which: the planners' searches turn a last-bit difference into another path."""
    noted = kernels.from_metadata(recording.metadata.get("kernels"))
    if noted is None:
        return replace(check(recording, limit), note=UNNOTED)
    env, recorded = noted
    if kernels.environment() == env:
        result, here = check(recording, limit), kernels.fingerprint()
    else:
        result, here = _check_in_child(path, env, limit)
    mismatch = kernels.differences(recorded, here)
    if not mismatch:
        return result
    note = (
        "this machine cannot run the numeric kernels the recording was made with ("
        + "; ".join(mismatch)
        + "): a difference below may be the machine's, not the code's"
    )
    return replace(result, note=note)


def _check_in_child(path: Path, env: dict[str, str], limit: int) -> tuple[CheckResult, dict[str, Any]]:
    """:func:`check` in a child process with the kernel environment ``env`` (no other kernel
    variable of this one's), and the child's fingerprint."""
    child_env = {k: v for k, v in os.environ.items() if k not in kernels.VARIABLES} | env
    command = [sys.executable, "-m", "auv_mission.replay", str(path), str(limit)]
    done = subprocess.run(command, env=child_env, capture_output=True, text=True, check=False)
    try:
        answer = json.loads(done.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        raise RuntimeError(
            f"replay --check in the recording's kernel environment failed: {done.stderr.strip()}"
        ) from None
    differences = [Difference(**d) for d in answer["differences"]]
    return CheckResult(answer["checked"], differences, child=True), answer["fingerprint"]


def _child(argv: list[str]) -> int:
    """``python -m auv_mission.replay FILE LIMIT``: :func:`check` here, one JSON line out."""
    from auv_mission.recording import read_recording

    result = check(read_recording(Path(argv[0])), int(argv[1]))
    differences = [asdict(d) for d in result.differences]
    print(
        json.dumps(
            {"checked": result.checked, "differences": differences, "fingerprint": kernels.fingerprint()}
        )
    )
    return 0


def vehicle_of(key: str, topic: str) -> str | None:
    """``<vehicle>`` of a key ``auv/<vehicle>/vehicle/<topic>``, else ``None`` (any other key: the
    fleet's ``auv/<vehicle>/fleet/summary/reply`` is not a vehicle's summary)."""
    parts = key.split("/")
    if len(parts) == 4 and parts[0] == PREFIX and parts[2] == "vehicle" and parts[3] == topic:
        return parts[1]
    return None


def _natural(name: str) -> list[Any]:
    """Sort key of vehicle names: ``auv2`` before ``auv10``."""
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


def vehicles(recording: Recording) -> list[str]:
    """The vehicles of a recording: each ``<v>`` of a key ``auv/<v>/vehicle/summary`` or
    ``auv/<v>/vehicle/state``, in natural order (one for a single vehicle's mission, several for a
    fleet's)."""
    found = {vehicle_of(m.key, "summary") or vehicle_of(m.key, "state") for m in recording.messages}
    return sorted((v for v in found if v), key=_natural)


def mission_summary(recording: Recording) -> dict[str, Any]:
    """The mission's summary (module docstring): the last one on a ``vehicle/summary`` key."""
    return _summary(recording, recording.messages)


def fleet_summaries(recording: Recording) -> dict[str, dict[str, Any]]:
    """Each vehicle's summary (:func:`vehicles`), by vehicle: the one it published on
    ``auv/<v>/vehicle/summary``, else (a vehicle lost, or a recording cut short) the partial
    summary of :func:`mission_summary` built from its own events and states."""
    names = vehicles(recording)
    mine: dict[str, list[RecordedMessage]] = {name: [] for name in names}
    for m in recording.messages:
        parts = m.key.split("/")
        if len(parts) > 1 and parts[1] in mine:
            mine[parts[1]].append(m)
    return {name: _summary(recording, mine[name]) for name in names}


def _summary(recording: Recording, messages: list[RecordedMessage]) -> dict[str, Any]:
    """:func:`mission_summary` of ``messages`` (all of the recording's, or one vehicle's)."""
    summaries = [m.message for m in messages if m.type == "mission.summary" and vehicle_of(m.key, "summary")]
    found = [s for s in summaries if s is not None]
    if found:
        return {**dict(found[-1].body["summary"]), "complete": recording.complete}
    events = [m.message for m in messages if m.type == "mission.event"]
    states = [m.message for m in messages if m.type == "vehicle.state"]
    done = [e.body["detail"] for e in events if e is not None and e.body["kind"] == "edge"]
    routes = _announced(events)
    last = [s for s in states if s is not None]
    return {
        "complete": False,
        "outcome": "incomplete",
        "success": False,
        "mission": last[-1].body["mission"] if last else "",
        "end_time_s": last[-1].time_s if last else 0.0,
        "remaining_s": last[-1].body["remaining_s"] if last else None,
        "edges_done": [d["edge"] for d in done],
        "tasks_done": sum(bool(d.get("task")) for d in done),
        "routes": routes,
        "events": len(events),
        "states": len(last),
        "warning": recording.warning,
    }


def _announced(events: list[Message | None]) -> list[dict[str, Any]]:
    """``{"nodes", "reason"}`` of each ``route`` event, in order."""
    routes = [e.body["detail"] for e in events if e is not None and e.body["kind"] == "route"]
    return [{"nodes": r["nodes"], "reason": r["reason"]} for r in routes]


def publish(
    recording: Recording, endpoint: str, speed: float = 1.0, on_message: Any = None, security: str = ""
) -> int:
    """Publish every recorded message on its key at the recorded pace; returns how many.
    ``security``: as the ``replay`` role of that folder (``security init --with-replay``)."""
    messages: list[RecordedMessage] = sorted(recording.messages, key=lambda m: m.log_time_ns)
    if not messages:
        return 0
    options = BusOptions(
        connect=(endpoint,), security=security, role="replay", patience_s=30.0 if security else None
    )
    with Bus(options) as bus:
        # Every key's publisher declared and known to match before the first put (a key whose
        # publisher the session meets only mid-replay would lose its first messages); nobody
        # listening after 2 s: publish anyway.
        bus.subscribed(sorted({m.key for m in messages}), timeout_s=2.0)
        t0, started = messages[0].log_time_ns, time.perf_counter()
        for m in messages:
            due = (m.log_time_ns - t0) / 1e9 / speed
            wait = due - (time.perf_counter() - started)
            if wait > 0:
                time.sleep(wait)
            bus.publish_bytes(m.key, m.payload)
            if on_message is not None:
                on_message(m)
    return len(messages)


def recorded_vehicle(recording: Recording) -> str:
    """The vehicle of the recorded mission: the recorder's metadata, else the first vehicle key."""
    named = recording.metadata.get("mission", {}).get("vehicle")
    if named:
        return named
    for m in recording.messages:
        parts = m.key.split("/")
        if len(parts) >= 4 and parts[2] == "vehicle":
            return parts[1]
    raise InputError("recording", f"{len(recording.messages)} messages", "holds no vehicle's messages")


def last_message(recording: Recording, key: str) -> Message:
    """The last message on ``key`` that decodes; an :class:`InputError` naming the key if none."""
    found = [m.message for m in recording.messages if m.key == key]
    messages = [m for m in found if m is not None]
    if not messages:
        raise InputError("recording", key, "holds no such message: the world it flew is not recorded")
    return messages[-1]


def scene(recording: Recording, vehicle: str | None = None) -> Scene:
    """What the mission's map figure shows, from the world's recorded replies (module docstring):
    those to ``vehicle`` (default: :func:`recorded_vehicle`)."""
    world = f"auv/{vehicle or recorded_vehicle(recording)}/world"
    load = last_message(recording, f"{world}/load/request").body
    loaded = last_message(recording, f"{world}/load/reply").body
    world_map = last_message(recording, f"{world}/map/reply").body
    truth = last_message(recording, f"{world}/truth/reply").body
    scenario = scenario_from_toml(load["scenario_toml"], load.get("seed"))
    bounds = loaded["summary"]["map"]["bounds_deg"]
    return Scene(
        name=str(loaded["scenario"]),
        seed=int(loaded["seed"]),
        values=np.asarray(world_map["values"], dtype=np.float32),
        cell_m=float(world_map["cell_m"]),
        west_deg=float(bounds["west"]),
        south_deg=float(bounds["south"]),
        currents=currents_from_dict(truth["currents"]),
        obstacle_centers_m=np.asarray(truth["obstacle_centers_m"], dtype=np.float64).reshape(-1, 3),
        obstacle_radii_m=np.asarray(truth["obstacle_radii_m"], dtype=np.float64),
        obstacle_appear_s=np.asarray(truth["obstacle_appear_s"], dtype=np.float64),
        fresh_uncertainty_m=scenario.sonar.sigmas * scenario.sonar.position_sigma_m,
        graph=route_problem_from_dict(last_message(recording, f"{world}/graph/reply").body["problem"]),
        weight_model=scenario.tasks.weight_model,
    )


def figure(recording: Recording, out: Path) -> Path:
    """The paper's Fig. 12 of the recorded mission as a PNG at ``out`` (module docstring); a
    fleet's (several :func:`vehicles`) with every vehicle in its own colour (:func:`fleet_figure`)."""
    names = vehicles(recording)
    if len(names) > 1:
        return fleet_figure(recording, names, out)
    summary = mission_summary(recording)
    track, routes = _flight(recording, summary, recorded_vehicle(recording))
    drawn = scene(recording)
    title = (
        f"{drawn.name} seed {drawn.seed}: {summary.get('outcome', '?')}, "
        f"{summary.get('tasks_done', 0)} tasks, {summary.get('remaining_s') or 0:.0f} s left, "
        f"{summary.get('reroutes', 0)} re-routes"
    )
    return render_mission(drawn, track, routes, out, title=title)


def _flight(
    recording: Recording, summary: dict[str, Any], vehicle: str
) -> tuple[np.ndarray, list[tuple[list[int], bool]]]:
    """The track ``vehicle`` flew and the routes it planned (``(nodes, discarded)``): from its
    summary, else (cut short, lost, or a summary without them) from its states and route events,
    every route but the last one counted as discarded."""
    if "track_m" in summary and "routes" in summary:
        track = np.asarray(summary["track_m"] or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
        return track, [(list(r["nodes"]), bool(r["discarded"])) for r in summary["routes"]]
    states = [m.message for m in recording.messages if m.key == f"auv/{vehicle}/vehicle/state"]
    flown = [s.body["position_m"] for s in states if s is not None]
    track = np.array(flown, dtype=float).reshape(-1, 3)
    events = [m.message for m in recording.messages if m.key == f"auv/{vehicle}/vehicle/events"]
    planned = [r["nodes"] for r in _announced(events) if r["nodes"]]
    return track, [(list(nodes), i < len(planned) - 1) for i, nodes in enumerate(planned)]


def fleet_figure(recording: Recording, names: list[str], out: Path) -> Path:
    """Fig. 12 of a fleet's recording: each vehicle of ``names`` with its track and routes in its own
    colour, labelled with its outcome ("lost" when it published no summary: drawn from its states),
    the title giving the fleet's size and how many reached the goal in time."""
    summaries = fleet_summaries(recording)
    flights = []
    for name in names:
        summary = summaries[name]
        track, routes = _flight(recording, summary, name)
        flights.append(Flight(_fleet_label(name, summary), track, routes))
    reached = sum(bool(s.get("success")) for s in summaries.values())
    lost = sum(_lost(s) for s in summaries.values())
    tasks = sum(int(s.get("tasks_done") or 0) for s in summaries.values())
    drawn = _fleet_scene(recording, names)
    title = (
        f"{drawn.name} seed {drawn.seed}: fleet of {len(names)}, {reached} reached the goal in time, "
        f"{tasks} tasks" + (f", {lost} lost" if lost else "")
    )
    return render_fleet(drawn, flights, out, title=title)


def _lost(summary: dict[str, Any]) -> bool:
    """Whether a vehicle's summary (:func:`fleet_summaries`) is the partial one: it published none."""
    return summary.get("outcome") == "incomplete"  # no vehicle's own summary has this outcome


def _fleet_label(name: str, summary: dict[str, Any]) -> str:
    """A vehicle's legend entry: its name, outcome, tasks and time left, or that it was lost."""
    tasks = int(summary.get("tasks_done") or 0)
    if _lost(summary):
        return f"{name}: lost ({tasks} tasks, {summary.get('states', 0)} states recorded)"
    left = summary.get("remaining_s")
    time_left = f", {left:.0f} s left" if isinstance(left, (int, float)) else ""
    return f"{name}: {summary.get('outcome', '?')}, {tasks} tasks{time_left}"


def _fleet_scene(recording: Recording, names: list[str]) -> Scene:
    """The scene from the world replies of the recorded vehicle, else of the first vehicle that
    has them (the fleet flies one world); the first one's error if none has."""
    first = recorded_vehicle(recording)
    problem: InputError | None = None
    for name in [first, *(n for n in names if n != first)]:
        try:
            return scene(recording, name)
        except InputError as exc:
            problem = problem or exc
    assert problem is not None
    raise problem


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
