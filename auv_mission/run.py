"""``auv-mission run``: one whole mission through the services, recorded, summarised, drawn.

Starts the supervisor (the router, the four services and the recorder) unless one is already
serving the endpoint (then only a recorder is added), asks the vehicle to fly the scenario, shows
the mission's progress (simulated time, edge, remaining time, re-routes) as it flies, and writes
``DIR/mission.mcap`` (every message), ``DIR/summary.json`` (the vehicle's summary plus wall time)
and ``DIR/mission.png`` (the paper's Fig. 12, drawn from the recording; ``figure=False`` skips it).
A scenario flown by a fleet (``--vehicles N``, or ``[fleet]``) adds the fleet service and one
vehicle process per vehicle, records every vehicle's keys and writes the fleet's summary
(:mod:`auv_mission.fleet_run`).
"""

from __future__ import annotations

import contextlib
import json
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from auv_mission.common.bus import SERVICES, Bus, BusOptions, key
from auv_mission.common.fleet import is_fleet, with_count
from auv_mission.common.messages import Message, MessageError, MissionStart, MissionStarted, decode
from auv_mission.common.replicas import instance_pid
from auv_mission.common.scenario import Scenario
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.common.validation import InputError
from auv_mission.fleet_run import fly_fleet
from auv_mission.recording import pieces_of
from auv_mission.supervisor import (
    Child,
    Supervisor,
    endpoint_reachable,
    read_pid_file,
    running,
    serve_command,
    wait_for_children,
)

MISSION_TIMEOUT_S = 1800.0
VEHICLE_CHECK_S = 1.0
"""How often ``run`` checks that the vehicle process flying its mission is still there."""
REMOTE_LOST_S = 10.0
"""A vehicle process on another machine is gone when its token has been missing this long while
this session had its router all along (a router restarting takes every token with it)."""


class VehicleLostError(RuntimeError):
    """The vehicle process flying the mission died: no summary will come."""


@dataclass
class Progress:
    """What the terminal shows, fed by the vehicle's state and event messages."""

    budget_s: float
    bar: Any = None
    reroutes: int = 0
    edge: str = "-"
    events: list[dict[str, Any]] = field(default_factory=list)

    def state(self, message: Message) -> None:
        if self.bar is None:
            return
        t = float(message.time_s or 0.0)
        self.edge = "-".join(str(n) for n in message.body["edge"])
        self.bar.set_postfix_str(
            f"edge {self.edge}  remaining {message.body['remaining_s']:7.0f} s  re-routes {self.reroutes}",
            refresh=False,
        )
        self.bar.update(max(min(t, self.budget_s) - self.bar.n, 0.0))  # redraws at most every 0.5 s

    def event(self, message: Message) -> None:
        kind = message.body["kind"]
        self.events.append({"time_s": message.time_s, "kind": kind, **message.body["detail"]})
        if kind == "route" and message.body["detail"].get("reason") in ("late", "behind"):
            self.reroutes += 1
        if kind in ("collision", "fault", "heading-home") and self.bar is not None:
            self.bar.write(f"  {message.time_s or 0:7.0f} s  {kind}: {message.body['detail']}")


def run_mission(
    scenario_file: Path | None,
    seed: int | None,
    out: Path,
    endpoint: str = "tcp/127.0.0.1:7447",
    vehicle: str = "auv1",
    show_progress: bool = True,
    figure: bool = True,
    commands: dict[str, list[str]] | None = None,
    replicas: dict[str, int] | None = None,
    vehicles: int | None = None,
    foxglove_port: int | None = None,
    security: str = "",
    listen: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Fly one mission (module docstring); returns the summary written to ``summary.json``.
    ``foxglove_port``: serve the mission live to Foxglove there (:mod:`auv_mission.live_view`).
    ``security``: a folder of ``auv-mission security init``: this run asks as the ``operator``,
    its recorder and services take their roles' credentials (a supervisor of its own: its router
    checks them, listening on ``listen`` if given, else on ``endpoint``).

    ``commands``: processes to run in some services' place (:attr:`Supervisor.commands`), and
    ``replicas``: how many processes serve a service (:attr:`Supervisor.replicas`), only when this
    call starts the supervisor itself. ``vehicles``: the fleet's size (``[fleet] count``); a
    fleet flies with the fleet service and one vehicle process per vehicle (:mod:`fleet_run`).
    """
    scenario = with_count(load_scenario(scenario_file, seed), vehicles)  # bad input stops here
    text = scenario_file.read_text() if scenario_file is not None else ""
    mission = f"{scenario.name}-{scenario.seed}-{time.strftime('%Y%m%dT%H%M%S')}"
    fleet = scenario.fleet.names() if is_fleet(scenario) else []
    recorder_args = ["--out", str(out / "mission.mcap"), "--mission", mission, "--seed", str(scenario.seed)]
    if not fleet:  # other vehicles' missions are not this one's (a fleet's are)
        recorder_args += ["--vehicle", vehicle, "--only-vehicle"]
    if scenario_file is not None:
        recorder_args += ["--scenario", str(scenario_file)]
    own = _own_supervisor(
        endpoint, out, recorder_args, commands or {}, replicas or {}, tuple(fleet), security, vehicle, listen
    )
    _fresh(out)
    started = time.perf_counter()
    helpers: list[Child] = []
    bus: Bus | None = None
    recorder_said = RecorderEvents(mission)
    try:
        if own is not None:
            own.start()
        bus = Bus(BusOptions(connect=(endpoint,), vehicle=vehicle, security=security, role="operator"))
        bus.subscribe(key("*", "recorder", "events"), recorder_said.heard)  # ends with the session
        if own is not None:
            own.wait_ready()  # its state file says so from then on
        helpers = _helpers(endpoint, out, None if own is not None else recorder_args, foxglove_port, security)
        # This run's own recorder (and live view), not any on the bus: another recorder (an
        # operator's archive) must not start the mission before this one listens.
        wait_for_children(bus, helpers, others=_wanted(fleet, own is not None))
        ready_s = time.perf_counter() - started
        try:
            if fleet:
                summary = fly_fleet(bus, scenario, text, mission, vehicles, show_progress)
            else:
                summary = _fly(bus, scenario, text, mission, show_progress, vehicles)
            ended = summary.get("summaries_received", 1)
            recorded = _wait_for_recording(out / "mission.mcap", mission, ended)
            if recorded:
                recorder_said.wait_written()
        except VehicleLostError as exc:
            summary = {"success": False, "outcome": "error", "error": str(exc), "mission": mission}
            recorded = False
    finally:
        if bus is not None:
            bus.close()
        for child in helpers:
            child.stop(grace_s=10.0)
        if own is not None:
            own.stop()
    summary["wall_s_total"] = time.perf_counter() - started
    summary["wall_s_startup"] = ready_s
    recorder_said.note(summary, out / "mission.mcap", recorded)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    if figure:
        _figure(out / "mission.mcap", out / "mission.png")
    return summary


def _wanted(fleet: list[str], own: bool) -> dict[str, int]:
    """The services a mission waits for (any instance of each: the recorder it waits for is its
    own process); for a fleet the fleet service too, and (under a supervisor of its own) a
    vehicle process per vehicle."""
    wanted = dict.fromkeys(SERVICES, 1)
    if fleet:
        wanted |= {"fleet": 1, "vehicle": len(fleet) if own else 1}
    return wanted


def _helpers(
    endpoint: str, out: Path, recorder_args: list[str] | None, foxglove_port: int | None, security: str = ""
) -> list[Child]:
    """The processes this run starts beside a supervisor: a recorder for this mission (with a
    supervisor already running: ``recorder_args``) and the live view (``foxglove_port``)."""
    helpers = []
    if recorder_args is not None:
        helpers.append(
            Child(
                "recorder",
                serve_command("recorder", endpoint, recorder_args, security),
                out / "logs" / "recorder.log",
            )
        )
    if foxglove_port is not None:
        command = serve_command("foxglove", endpoint, ["--port", str(foxglove_port)], security)
        helpers.append(Child("foxglove", command, out / "logs" / "foxglove.log"))
    for child in helpers:
        child.start()
    return helpers


def _own_supervisor(
    endpoint: str,
    out: Path,
    recorder_args: list[str],
    commands: dict[str, list[str]],
    replicas: dict[str, int],
    fleet: tuple[str, ...] = (),
    security: str = "",
    vehicle: str = "auv1",
    listen: tuple[str, ...] = (),
) -> Supervisor | None:
    """The supervisor this run starts (with the recorder), or ``None`` to use the services that
    ``up`` (or a deployment's router) serves at ``endpoint``; refused while another ``run``'s
    mission flies there, and ``--replace`` only with a supervisor of its own. ``security``,
    ``vehicle``, ``listen``: its :class:`Supervisor` fields of the same names."""
    state = read_pid_file(endpoint)
    if state is not None and state.get("kind") == "run":
        problem = (
            f"another auv-mission run (pid {state['pid']}) flies a mission there: give another --endpoint"
        )
        raise InputError("--endpoint", endpoint, problem)
    if state is None and not endpoint_reachable(endpoint):
        logs = out / "logs"
        return Supervisor(
            endpoint,
            services=(*SERVICES, "fleet") if fleet else SERVICES,
            log_dir=logs,
            recorder_args=recorder_args,
            commands=commands,
            replicas=replicas,
            vehicles=fleet,
            security=security,
            vehicle=vehicle,
            listen=listen,
            kind="run",
        )
    if commands:
        raise InputError("--replace", sorted(commands)[0], f"a supervisor already serves {endpoint}")
    if replicas:
        raise InputError("--replicas", sorted(replicas)[0], f"a supervisor already serves {endpoint}")
    return None


def _fresh(out: Path) -> None:
    """The output folder, without an earlier run's recording (this run's recording is
    ``mission.mcap`` joined with the pieces its recorder writes if it is restarted; a recorder
    never writes over a piece that holds something)."""
    out.mkdir(parents=True, exist_ok=True)
    for stale in pieces_of(out / "mission.mcap"):
        stale.unlink(missing_ok=True)


def _wait_for_recording(path: Path, mission: str, summaries: int = 1, timeout_s: float = 10.0) -> bool:
    """Wait until the recorder has flushed the mission's ``summaries`` (one per vehicle) to
    ``path`` (it flushes every second), so that stopping it loses nothing; ``False`` if it did not
    within ``timeout_s``."""
    from auv_mission.recording import read_recording

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            found = 0
            for m in read_recording(path).messages:
                if m.type == "mission.summary" and m.key.endswith("/vehicle/summary"):
                    message = m.message
                    found += message is not None and message.body.get("mission") == mission
            if found >= summaries:
                return True
        except InputError:  # the recorder has not created the file yet
            pass
        time.sleep(0.25)
    return False


def _fly(
    bus: Bus, scenario: Scenario, text: str, mission: str, show_progress: bool, vehicles: int | None = None
) -> dict[str, Any]:
    inbox: queue.Queue[tuple[str, bytes]] = queue.Queue()
    with contextlib.ExitStack() as subscribed:
        for topic in ("state", "events", "summary"):
            vehicle = key(bus.options.vehicle, "vehicle", topic)
            subscribed.enter_context(bus.subscribe(vehicle, lambda k, p: inbox.put((k, p))))
        time.sleep(0.2)  # let the subscriptions reach the router before the mission starts
        return _follow(bus, scenario, text, mission, show_progress, inbox, vehicles)


def _follow(
    bus: Bus,
    scenario: Scenario,
    text: str,
    mission: str,
    show_progress: bool,
    inbox: queue.Queue[tuple[str, bytes]],
    count: int | None = None,
) -> dict[str, Any]:
    """Start the mission (``count``: the scenario's fleet set to that many, here one) and
    show its progress until its summary arrives in ``inbox``."""
    progress = Progress(scenario.mission.time_budget_s)
    start = MissionStart(scenario_toml=text, seed=scenario.seed, mission=mission, vehicles=count)
    bus.ask(key(bus.options.vehicle, "vehicle", "start"), start, MissionStarted, timeout_s=30.0)
    watch = VehicleWatch(bus, {name for name in bus.instances() if name.startswith("vehicle/")})
    deadline = time.monotonic() + MISSION_TIMEOUT_S
    next_check = time.monotonic() + VEHICLE_CHECK_S
    with tqdm(
        total=progress.budget_s,
        unit="s",
        unit_scale=False,
        desc="mission",
        bar_format="{desc} {n:6.0f}/{total:.0f} s |{bar}| {postfix}",
        disable=not show_progress,
        mininterval=0.5,
        file=sys.stderr,
    ) as bar:
        progress.bar = bar
        while time.monotonic() < deadline:
            if time.monotonic() > next_check:
                next_check = time.monotonic() + VEHICLE_CHECK_S
                if watch.lost():
                    raise VehicleLostError(
                        f"the vehicle service flying mission {mission} ({', '.join(sorted(watch.vehicles))}) "
                        "is gone: the mission is lost (its recording holds it up to there)"
                    )
            try:
                _, payload = inbox.get(timeout=1.0)
            except queue.Empty:
                continue
            try:
                message = decode(payload)
            except MessageError:  # garbage on the vehicle's topics is not the mission's
                continue
            if message.body.get("mission") != mission:
                continue
            if message.type == "vehicle.state":
                progress.state(message)
            elif message.type == "mission.event":
                progress.event(message)
            elif message.type == "mission.summary":
                return dict(message.body["summary"])
    raise TimeoutError(f"mission {mission} did not end within {MISSION_TIMEOUT_S:g} s of wall time")


@dataclass
class VehicleWatch:
    """Whether the vehicle processes flying a mission are all gone. One on this machine is gone
    when its process is (its pid is in its instance name); one elsewhere when its token has been
    missing :data:`REMOTE_LOST_S` while this session had its router all along: a router that
    dies takes every token with it, and the vehicle flies on."""

    bus: Bus
    vehicles: set[str]
    """``vehicle/<instance>`` of the processes that answered the start."""
    missing_since_s: float | None = None

    def lost(self) -> bool:
        if not self.vehicles:
            return False
        pids = {name: instance_pid(name.partition("/")[2]) for name in self.vehicles}
        if any(pid is not None and running(pid) for pid in pids.values()):
            return False
        remote = {name for name, pid in pids.items() if pid is None}
        if not remote:
            return True  # every one of them ran here, and none runs now
        now = time.monotonic()
        if not self.bus.linked() or remote & self.bus.instances():
            self.missing_since_s = None
            return False
        if self.missing_since_s is None or self.bus.outage_since(self.missing_since_s):
            self.missing_since_s = now
        return now - self.missing_since_s >= REMOTE_LOST_S


def _figure(recording: Path, out: Path) -> None:
    """``mission.png``, drawn from what the recording holds (``auv-mission replay --figure``);
    a recording that cannot be drawn (a disk that never took it) is said, not raised."""
    from auv_mission.recording import read_recording
    from auv_mission.replay import figure

    try:
        figure(read_recording(recording), out)
    except InputError as exc:
        print(f"no {out.name}: {exc}", file=sys.stderr)


@dataclass
class RecorderEvents:
    """What the mission's recorder said of its disk (``auv/*/recorder/events``, this mission's):
    each fault and each time it wrote again, shown as they come and kept for ``summary.json``."""

    mission: str
    events: list[dict[str, Any]] = field(default_factory=list)
    _changed: threading.Condition = field(default_factory=threading.Condition)

    def wait_written(self, timeout_s: float = 10.0) -> None:
        """Once the recording holds the summary, a recorder that last said it could not write
        has written again: wait for it to say so (it does right after), so the summary has it."""
        with self._changed:
            self._changed.wait_for(lambda: not self.events or self.events[-1]["kind"] != "fault", timeout_s)

    def heard(self, where: str, payload: bytes) -> None:
        try:
            message = decode(payload)
        except MessageError:
            return
        body = message.body
        if message.type != "mission.event" or body.get("mission") != self.mission:
            return
        detail = dict(body.get("detail") or {})
        if detail.get("source") != "recorder" or body.get("kind") == "link":
            return
        with self._changed:
            self.events.append({"kind": body["kind"], **detail})
            self._changed.notify_all()
        said = f"{detail.get('error', '')}".strip()
        tqdm.write(
            f"  recorder: {body['kind']} ({detail.get('reason')}): {detail.get('path')}"
            + (f": {said}" if said else ""),
            file=sys.stderr,
        )

    def note(self, summary: dict[str, Any], path: Path, recorded: bool) -> None:
        """``summary``'s ``recording_complete``, ``recording_faults`` and ``recording_warning``
        (docs/contracts.md): whether ``path`` holds the mission's summary, and what it lacks."""
        summary["recording_complete"] = recorded
        if self.events:
            summary["recording_faults"] = self.events
        warning = self.warning()
        if not recorded:
            missed = f"{path} does not hold the mission's summary: the recorder missed the end of the mission"
            warning = f"{missed} (see logs/recorder.log)" + (f"; {warning}" if warning else "")
        if warning:
            summary["recording_warning"] = warning

    def warning(self) -> str:
        """What the recording lacks because of its disk, for a person (``""``: nothing)."""
        if not self.events:
            return ""
        last = self.events[-1]
        path = last.get("path", "the recording")
        gone = "".join(
            f"; the file was deleted mid-mission: the {e.get('lost_messages', 0)} messages it held are gone"
            for e in self.events
            if e.get("reason") == "deleted"
        )
        if last["kind"] == "fault" and last.get("reason") != "deleted":
            return (
                f"{path}: the recorder could not write it ({last.get('reason')}: {last.get('error', '')}); "
                f"{last.get('held_messages', 0)} messages were held in memory when the run ended; the file "
                f"holds the mission up to its last chunk before (see logs/recorder.log){gone}"
            )
        resumed = [e for e in self.events if e["kind"] == "recording"]
        if resumed:
            r = resumed[-1]
            held, dropped = r.get("held_messages", 0), r.get("dropped_messages", 0)
            return (
                f"{path}: the recorder could not write it for {r.get('since_s', 0.0):.1f} s; it held "
                f"{held} messages and wrote them, {dropped} dropped{gone}"
            )
        return f"{path}: {gone.lstrip('; ')}"
