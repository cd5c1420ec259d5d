"""The mission logic of section 4.3 and Fig. 8: route, paths, flight, re-routing.

The vehicle owns the mission clock. It asks the route planner for a route from the start to the
goal within the time budget, then, edge by edge:

1. it takes the edge's path (planned while it flew an edge before, with what it knew then; if
   an obstacle it has seen since blocks that path, or none was planned, it is planned now).
   A path that breaks a limit of section 3.3 (``feasible`` false from Firefly and then from the
   grid planner) makes the edge unflyable: like a blocked edge it is left out of every later
   route problem and the vehicle re-routes from where it is (our addition; the paper has no such
   case);
2. it compares the path's time ``T_path`` (plus the task's duration) with the time the route
   expected of the edge when it was planned: the expected time ``T_exp`` (eq. 3's ``t_ij``, with
   the leg's time through the known current in place of ``d / V`` when
   ``mission.current_aware_times``, in the direction flown with ``mission.directed_times``), or
   the edge's learned time where the route was priced with one. Late (``T_path`` over that by
   more than ``1 + tolerance``): it drops the edges already used, takes the remaining time, and
   asks for a new route from the waypoint it is at (at most once per waypoint; the paper's
   re-routing). From then on every route problem it sends prices that edge, in that direction,
   at ``T_path``: what it has learned (our addition; the paper re-routes with the same ``T_exp``
   that was wrong, and may choose the same edge again). If no route fits the time left, it takes
   the fastest way home over the unused edges, priced with those learned times, when that
   arrives sooner than flying on (our addition);
3. it asks for the paths of the next ``mission.plan_ahead_edges`` edges of the route (the paper:
   the next one; ours: 3) and flies this one through the *true* world
   (:func:`auv_mission.services.vehicle.flight.fly`), pinging the sonar as it goes: a ping that shows an
   obstacle across the rest of the path stops it there and the rest is planned again from where
   it is;
4. after the edge (and its task) it collects the paths planned meanwhile, learns their times, and
   re-routes if the rest of the route, so priced, no longer fits the time (our addition: the
   paper learns an edge's time only when it comes to fly it, so a slow edge near the end of a
   tight route is found too late to avoid);
   and (our addition, ``mission.reroute_when_ahead``) when it is ahead of its plan by at least
   the time of the quickest task edge it has not done, it asks for a better route from where it
   is with the time gained, and takes it only if it collects more weight than the rest of the
   route it has (the same re-routing as when late, the other way round).

A vehicle of a fleet (:attr:`Mission.fleet`, issue 15) gets its routes from the fleet coordinator,
reports its waypoints and edges, and before each edge asks when it may set off clear of the
others (:meth:`FleetLink.clearance`): it holds at the waypoint until then, unless the hold would
leave its route over the time left and a route planned from the end of the hold begins another
way (asked once per waypoint), or the coordinator says the way is blocked by vehicles waiting for
this one (a route without that edge is asked for). It plans with ``fleet.hold_reserve`` more
reserve.

The mission ends at the goal (success if within the budget), on land or in a true obstacle
(failure), when no route to the goal is left, or (outcome ``"stopped"``) before the next edge
once :attr:`Mission.stop` is set. Planner CPU time is charged to the clock when the
vehicle waits for it: all of a route plan and of a path it must plan on the spot, the part of the
paths planned ahead that exceeds the flight of the edge they were planned during. The paper's
eq. 25 adds the path's CPU time always; both figures are reported per edge.

Everything here is pure: the planners and the sonar come in as a :class:`Planners` object, events
and states go out through callbacks; the service binds them to the bus, tests call the planners
in-process.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import msgspec
import networkx as nx
import numpy as np
from numpy.typing import NDArray

from auv_mission.common.currents import CurrentField
from auv_mission.common.expected_times import straight_leg_times_s, travel_through_current_s
from auv_mission.common.kinematics import along_path
from auv_mission.common.messages import PathReply, PathRequest, RouteReply, RouteRequest, SonarContacts
from auv_mission.common.route_problem import RouteProblem
from auv_mission.common.tracks import Contacts, ObstacleTracks
from auv_mission.services.vehicle.flight import (
    INFEASIBLE_SPEED_FACTOR,
    Flight,
    fly,
    merged,
    positions_at,
    stopped_at,
)
from auv_mission.services.vehicle.requests import MissionSetup, path_request, route_request


class Planners(Protocol):
    """What the mission needs from the other services: the message bodies of
    :mod:`auv_mission.common.messages` (over the bus, or from handlers called in-process)."""

    def route(self, request: RouteRequest, time_s: float) -> Future[RouteReply]: ...

    def path(self, request: PathRequest, time_s: float) -> Future[PathReply]: ...

    def sonar(self, position_m: list[float], time_s: float) -> SonarContacts: ...


class FleetLink(Protocol):
    """The fleet coordinator, for a vehicle of a fleet (:mod:`auv_mission.services.fleet.coordinator`):
    told where the vehicle is and what it flies; its answer at a waypoint is the route to fly on
    (a re-allocation may hand out another). Its route requests go through :class:`Planners`."""

    def begin(self) -> None:
        """Wait until the vehicle may begin its mission (the fleet's starts go one at a time)."""

    def at_waypoint(self, node: int, time_left_s: float, route: list[int]) -> list[int]: ...

    def flying(self, u: int, v: int, edge_time_s: float) -> bool:
        """Whether the vehicle does the edge's task (``False``: it flies through)."""

    def clearance(
        self, u: int, v: int, ready_s: float, piece: Leg, flown: Leg | None, latest_s: float
    ) -> Cleared:
        """When the vehicle, ready at ``u`` at ``ready_s``, may fly ``piece`` (the path to ``v``
        and when it is planned to pass each point after setting off) clear of the others, the
        vehicles whose hold it passes without waiting (a deadlock broken), and where it steps
        aside while it holds (:data:`Cleared`); ``flown``: its track (points, mission times)
        since it last set off. May wait for the others' turns. A departure after ``latest_s``
        is not taken: the vehicle asks again (its turn kept)."""

    def edge_done(self, u: int, v: int) -> None: ...

    def finished(self) -> None: ...


Reply = TypeVar("Reply", RouteReply, PathReply)
Leg = tuple[NDArray[np.float64], NDArray[np.float64]]
"""Points ``(N, 3)`` and times ``(N,)`` along a path."""
Cleared = tuple[float, list[str], Leg | None]
"""A fleet's clearance (:meth:`FleetLink.clearance`): the departure (``inf``: blocked, try
another way), the vehicles whose hold it passes, and where it steps aside while it holds (the
way out from its waypoint with the mission times it passes each point; it comes back the same
way, to be at the waypoint at the departure), or ``None``."""


Emit = Callable[[str, float, dict[str, Any]], None]
"""``emit(kind, time_s, detail)``: a mission event."""
State = Callable[[float, NDArray[np.float64], tuple[int, int], float], None]
"""``state(time_s, position_m, edge, remaining_s)``: where the vehicle is."""


class PlannerError(RuntimeError):
    """A planner did not answer by the query's deadline, or answered with an error."""


@dataclass(frozen=True)
class _Ahead:
    """A path asked for ahead of time: the reply to come, and when it was asked."""

    future: Future[PathReply]
    asked_s: float


@dataclass
class Mission:
    """One mission (module docstring). :meth:`run` flies it and returns the summary."""

    setup: MissionSetup
    planners: Planners
    emit: Emit = lambda kind, t, detail: None
    state: State = lambda t, p, e, r: None
    stop: threading.Event = field(default_factory=threading.Event)
    """Set from outside (the service stopping): the mission ends ``"stopped"`` before its next edge."""
    fleet: FleetLink | None = None
    """The fleet coordinator when the vehicle is one of a fleet (its routes come from it)."""
    clock_s: float = 0.0
    tracks: ObstacleTracks = field(default_factory=ObstacleTracks.empty)
    used: list[tuple[int, int]] = field(default_factory=list)
    edges: list[dict[str, Any]] = field(default_factory=list)
    routes: list[dict[str, Any]] = field(default_factory=list)
    calls: list[dict[str, Any]] = field(default_factory=list)
    track: list[list[float]] = field(default_factory=list)
    weight: float = 0.0
    tasks_done: int = 0
    held_s: float = 0.0
    """The time a fleet's vehicle held at waypoints to keep apart from the others."""
    unflyable: list[tuple[int, int]] = field(default_factory=list)
    """Edges with no path within the limits: left out of every route problem from then on."""
    _requests: int = 0
    _next_ping_s: float = 0.0
    _next_state_s: float = 0.0
    _edge_of: dict[tuple[int, int], int] = field(default_factory=dict)
    _times_s: tuple[NDArray[np.float64], NDArray[np.float64]] = (np.zeros(0), np.zeros(0))
    """Each edge's expected time from ``u`` to ``v`` and from ``v`` to ``u`` (the same if undirected)."""
    _learned_s: dict[tuple[int, int], float] = field(default_factory=dict)
    """``T_path`` (task included) of the edges planned so far, per direction ``(u, v)``."""
    _slack_seen_s: float = 0.0
    """The unused time of the route when it was planned (or a better one last asked for)."""
    _asked: dict[tuple[int, int], _Ahead] = field(default_factory=dict)
    """Paths asked for ahead while an edge is flown (step 3), collected after its flight."""
    _ready: dict[tuple[int, int], PathReply] = field(default_factory=dict)
    """Paths planned ahead and collected, flown when their edge comes (step 1)."""
    _avoid: list[tuple[int, int]] = field(default_factory=list)
    """Edges left out of the next route request only (blocked by other vehicles just now)."""
    _flown: Leg | None = None
    """The track flown since the vehicle last set off, for the fleet's separation."""
    _way_back: Leg | None = None
    """The way back from where it last stepped aside (the start of the track it reports next)."""
    _known: CurrentField = field(init=False)
    """The vehicle's estimate of the current (``setup.currents_known``)."""
    _priced: bool = field(init=False)
    """Whether the edges' ``T_exp`` are priced through the known current (:meth:`_price_edges`)."""
    _route_expects_s: dict[tuple[int, int], float] = field(default_factory=dict)
    """What the route flown expected of each of its edges when it was planned (step 2's
    ``T_exp``): the learned time where there was one, else the prior ``T_exp``."""

    def __post_init__(self) -> None:
        s = self.setup
        self._known = s.known_field
        self._edge_of = {(min(a, b), max(a, b)): e for e, (a, b) in enumerate(s.problem.edges.tolist())}
        self._priced = s.scenario.mission.current_aware_times and s.problem.travel_s is None
        self._price_edges(0.0)

    def _price_edges(self, depart_s: float) -> None:
        """Each edge's ``T_exp`` through the known current (``mission.current_aware_times``), set
        off at ``depart_s``: once for a steady current, again at each route request for one that
        changes in time (issue 16: the tide then)."""
        s = self.setup
        if self._priced:
            known = self._known
            if s.scenario.mission.directed_times:
                there, back = straight_leg_times_s(s.problem, known, depart_s=depart_s)
                problem = dataclasses.replace(s.problem, travel_s=there, travel_back_s=back)
            else:
                times = travel_through_current_s(s.problem, known, depart_s=depart_s)
                problem = dataclasses.replace(s.problem, travel_s=times, travel_back_s=None)
            self.setup = dataclasses.replace(s, problem=problem)
        p = self.setup.problem
        self._times_s = (p.times_s, p.times_back_s)

    # -- helpers ----------------------------------------------------------------------------
    @property
    def budget_s(self) -> float:
        return self.setup.problem.time_budget_s

    @property
    def remaining_s(self) -> float:
        return self.budget_s - self.clock_s

    @property
    def plannable_s(self) -> float:
        """The time a route may take: what is left less the reserve (``mission.time_reserve``,
        and for a fleet's vehicle ``fleet.hold_reserve`` more)."""
        return self.remaining_s * (1.0 - self._reserve)

    @property
    def _reserve(self) -> float:
        s = self.setup.scenario
        return s.fleet.reserve(s.mission) if self.fleet is not None else s.mission.time_reserve

    def _seed(self) -> int:
        self._requests += 1
        state = np.random.SeedSequence([self.setup.scenario.seed, self._requests]).generate_state(1)
        return int(state[0])

    def _node(self, n: int) -> NDArray[np.float64]:
        return np.asarray(self.setup.problem.nodes_m[n], dtype=np.float64)

    def _edge_index(self, u: int, v: int) -> int:
        return self._edge_of[(min(u, v), max(u, v))]

    def _ping(self, position: NDArray[np.float64], time_s: float) -> None:
        body = self.planners.sonar([float(x) for x in position], time_s)
        contacts = Contacts(
            time_s,
            np.asarray(body.ids, dtype=np.int64).reshape(-1),
            np.asarray(body.centers_m, dtype=np.float64).reshape(-1, 3),
            np.asarray(body.radii_m, dtype=np.float64).reshape(-1),
        )
        if len(contacts.ids):
            new = np.setdiff1d(contacts.ids, self.tracks.ids)
            self.tracks = self.tracks.update(contacts)
            if len(new):
                self.emit("contact", time_s, {"obstacles": new.tolist(), "position_m": position.tolist()})

    def _known_obstacles(self, time_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if not len(self.tracks.ids):
            return np.zeros((0, 3)), np.zeros(0)
        s = self.setup.scenario
        radii = self.tracks.avoid_radii_m(time_s, s.sonar) + s.mission.obstacle_margin_m
        return self.tracks.centers_m, radii

    def _blocked(self, points: NDArray[np.float64], time_s: float) -> bool:
        """Whether the known obstacles (grown) now cut across ``points`` (N, 3)."""
        centers, radii = self._known_obstacles(time_s)
        if not len(radii) or len(points) < 2:
            return False
        # The ends are where the vehicle is or must go: an obstacle around them is not a block.
        d = np.linalg.norm(points[:, None, :] - centers[None], axis=2)
        ends = np.minimum(d[0], d[-1])
        inside = (d < radii * 0.999) & (ends > radii)
        return bool(inside.any())

    # -- requests ---------------------------------------------------------------------------
    def path_request(
        self,
        start: NDArray[np.float64],
        goal: NDArray[np.float64],
        time_s: float,
        depart_s: float | None = None,
    ) -> PathRequest:
        """The ``path.request`` body of one leg, with what the vehicle knows at ``time_s``, to
        set off at ``depart_s`` (default: ``time_s``)."""
        centers, radii = self._known_obstacles(time_s)
        depart = time_s if depart_s is None else depart_s
        return path_request(self.setup, start, goal, centers, radii, self._seed(), depart)

    def _route_request(self, node: int) -> RouteRequest:
        return route_request(
            self.setup,
            node,
            [*self.used, *self.unflyable, *self._avoid],
            self.plannable_s,
            self._seed(),
            self._problem_now(),
        )

    def _problem_now(self) -> RouteProblem:
        """The mission's route problem with each edge's time as the vehicle knows it now: the
        path time it planned (in the direction planned) where it has one, else its ``T_exp``."""
        p = self.setup.problem
        if not self._learned_s:
            return p
        # New arrays (the subtraction copies): the learned times are written into them.
        there, back = self._times_s[0] - p.duration_s, self._times_s[1] - p.duration_s
        for (u, v), t in self._learned_s.items():
            e = self._edge_index(u, v)
            (there if int(p.edges[e, 0]) == u else back)[e] = max(t - float(p.duration_s[e]), 1e-6)
        return dataclasses.replace(p, travel_s=there, travel_back_s=back)

    def _ask_route(self, request: RouteRequest) -> Future[RouteReply]:
        return _sent(lambda: self.planners.route(request, self.clock_s))

    def _ask_path(self, request: PathRequest) -> Future[PathReply]:
        return _sent(lambda: self.planners.path(request, self.clock_s))

    def _call(self, service: str, future: Future[Reply], time_s: float) -> Reply:
        try:
            reply = future.result()
        except Exception as exc:
            self.emit("fault", time_s, {"service": service, "error": str(exc)})
            raise PlannerError(f"{service}: {exc}") from exc
        self.calls.append({"service": service, "time_s": time_s, "cpu_s": float(reply.cpu_s)})
        return reply

    # -- route ------------------------------------------------------------------------------
    def plan_route(self, node: int, reason: str, better_than: float | None = None) -> list[int]:
        """A route from ``node`` (empty if there is none within the time left, or, with
        ``better_than``, if it does not collect more weight than that)."""
        if self.plannable_s <= 0.0:
            self.emit("out-of-time", self.clock_s, {"node": node, "remaining_s": self.remaining_s})
            return []
        budget = self.plannable_s
        if not self._known.steady:
            self._price_edges(self.clock_s)
        try:
            result = self._call("route_planner", self._ask_route(self._route_request(node)), self.clock_s)
        except PlannerError:
            return []
        self.clock_s += result.cpu_s  # the vehicle waits for its route
        nodes = [int(n) for n in result.nodes] if result.feasible else []
        if better_than is not None and result.weight <= better_than + 1e-9:
            nodes = []  # no gain: the vehicle keeps the route it flies
        if nodes:  # a failed plan keeps the route the vehicle flies
            self._slack_seen_s = self._slack_s(nodes)
            self._expect(nodes)
            for r in self.routes:
                r["discarded"] = True
        self.routes.append(
            {
                "time_s": self.clock_s,
                "nodes": nodes,
                "reason": reason,
                "weight": result.weight,
                "expected_s": result.time_s,
                "budget_s": budget,
                "violation_s": max(result.time_s - budget, 0.0) if nodes else 0.0,
                "edge_times_s": list(result.edge_times_s),
                "discarded": not nodes,
            }
        )
        self.emit("route", self.clock_s, {"nodes": nodes, "reason": reason, "feasible": result.feasible})
        return nodes

    def fastest_way_home(self, node: int) -> list[int]:
        """The quickest route to the goal over unused, flyable edges (no tasks): when no route
        fits. Each edge is priced as the vehicle now expects it (:meth:`estimate_s`: a path
        planned for it, else ``T_exp``), so an edge found slow is not the way home."""
        p = self.setup.problem
        graph = nx.DiGraph()
        left_out = {(min(a, b), max(a, b)) for a, b in [*self.used, *self.unflyable, *self._avoid]}
        for a, b in p.edges.tolist():
            if (min(a, b), max(a, b)) in left_out:
                continue
            # Tasks on the way are done too.
            graph.add_edge(a, b, time=self.estimate_s(a, b))
            graph.add_edge(b, a, time=self.estimate_s(b, a))
        try:
            return [int(n) for n in nx.shortest_path(graph, node, p.goal, weight="time")]
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            return []

    def expected_s(self, u: int, v: int) -> float:
        """``T_exp`` of an edge flown from ``u`` to ``v`` (eq. 3's ``t_ij``): its travel time plus
        the task's duration."""
        e = self._edge_index(u, v)
        return float(self._times_s[0 if int(self.setup.problem.edges[e, 0]) == u else 1][e])

    def estimate_s(self, u: int, v: int) -> float:
        """What the vehicle now expects the edge to take: its planned path's time, else ``T_exp``."""
        return self._learned_s.get((u, v), self.expected_s(u, v))

    def _t_path_s(self, u: int, v: int, path: PathReply) -> float:
        """Step 2's ``T_path`` of edge ``(u, v)`` flown on ``path``: its time plus the task's."""
        return path.time_s + float(self.setup.problem.duration_s[self._edge_index(u, v)])

    def _rest_s(self, route: list[int]) -> float:
        return sum(self.estimate_s(a, b) for a, b in itertools.pairwise(route))

    def _expect(self, route: list[int]) -> None:
        self._route_expects_s = {(a, b): self.estimate_s(a, b) for a, b in itertools.pairwise(route)}

    # -- paths ------------------------------------------------------------------------------
    def _plan_path(self, start: NDArray[np.float64], goal: NDArray[np.float64]) -> PathReply:
        """Plan now (the vehicle waits): Firefly, then the grid planner if Firefly found no path
        within the limits; the better of the two if neither did (the caller decides)."""
        request = self.path_request(start, goal, self.clock_s)
        reply = self._call("path_planner", self._ask_path(request), self.clock_s)
        self.clock_s += reply.cpu_s
        if not within_limits(reply):
            self.emit("path-unsafe", self.clock_s, {"reason": reply.reason, "planner": "firefly"})
            grid = msgspec.structs.replace(request, planner="grid")
            second = self._call("path_planner", self._ask_path(grid), self.clock_s)
            self.clock_s += second.cpu_s
            if within_limits(second) or (second.safe and not reply.safe):
                return second
        return reply

    def _straight(self, start: NDArray[np.float64], goal: NDArray[np.float64]) -> PathReply:
        """The straight leg (graph edges are clear of land): the fallback when no planner answers."""
        length = float(np.linalg.norm(goal - start))
        return PathReply(
            points=np.linspace(start, goal, max(int(np.ceil(length / 10.0)) + 1, 2)),
            time_s=length / self.setup.scenario.vehicle.speed_mps,
            length_m=length,
            violation=0.0,
            violations={},
            safe=True,
            feasible=True,
            binding=[],
            cpu_s=0.0,
            reason="no path planner answered: straight leg (not checked against the limits)",
            alternatives=[],
        )

    # -- flight -----------------------------------------------------------------------------
    def _publish_states(self, flight: Flight, edge: tuple[int, int]) -> None:
        period = self.setup.scenario.mission.state_period_s
        times = np.arange(self._next_state_s, flight.end_time_s + 1e-9, period)
        times = times[times >= flight.start_time_s]
        if len(times):
            for t, p in zip(times, positions_at(flight, times), strict=True):
                self.state(float(t), p, edge, self.budget_s - float(t))
                self.track.append([round(float(x), 2) for x in p])
            self._next_state_s = float(times[-1]) + period

    def fly_leg(self, u: int, v: int, path: PathReply) -> Flight:
        """Fly the path of edge ``(u, v)`` through the truth, reacting to sonar contacts."""
        s = self.setup.scenario
        points = np.asarray(path.points, dtype=np.float64)
        pieces: list[Flight] = []
        while True:
            flight = fly(points, self.setup.terrain, s.vehicle.speed_mps, self.clock_s)
            stop_at = None
            while self._next_ping_s <= flight.end_time_s:
                # Pings on the fixed grid k * sonar_period_s (waiting at a waypoint, the vehicle
                # pings from there): their times, so the sonar's noise, do not move with the
                # planner CPU time charged to the clock.
                t = self._next_ping_s
                self._next_ping_s = t + s.mission.sonar_period_s
                here = positions_at(flight, [t])[0]
                self._ping(here, t)
                # The rest of the planned path (the flight itself may end early, at a collision).
                nearest = int(np.argmin(np.linalg.norm(points - here, axis=1)))
                if self._blocked(np.vstack([here, points[nearest + 1 :]]), t):
                    stop_at = (t, here)
                    break
            if stop_at is None:
                self._publish_states(flight, (u, v))
                self.clock_s = flight.end_time_s
                return merged([*pieces, flight])
            t, here = stop_at
            flown = stopped_at(flight, t, here)
            self._publish_states(flown, (u, v))
            pieces.append(flown)
            self.clock_s = t
            self.emit("obstacle-ahead", t, {"edge": [u, v], "position_m": here.tolist()})
            try:
                path = self._plan_path(here, self._node(v))
            except PlannerError:
                path = self._straight(here, self._node(v))
            points = np.asarray(path.points, dtype=np.float64)
            record = self.edges[-1]
            record["replans"] += 1
            # Mid-edge there is no other way to go on: a path over a limit is flown and recorded.
            record["path_feasible"] = record["path_feasible"] and within_limits(path)
            record["path_safe"] = record["path_safe"] and path.safe
            for term, value in path.violations.items():
                if value > 0.0:
                    record["path_broken"][term] = max(record["path_broken"].get(term, 0.0), float(value))

    # -- the mission ------------------------------------------------------------------------
    def _edge_path(self, u: int, v: int) -> PathReply:
        """Step 1: the edge's path, planned ahead if it is still valid, else planned now."""
        path = self._ready.pop((u, v), None)
        if path is not None and within_limits(path):
            blocked = self._blocked(np.asarray(path.points), self.clock_s)  # by what it saw since
            if not blocked:
                return path
        try:
            return self._plan_path(self._node(u), self._node(v))
        except PlannerError:
            return self._straight(self._node(u), self._node(v))

    def _plan_ahead(self, route: list[int]) -> None:
        """Step 3: ask now for the paths of the next ``mission.plan_ahead_edges`` edges after the
        one about to be flown (those not asked for yet), to plan them while it is flown."""
        k = self.setup.scenario.mission.plan_ahead_edges
        depart_s = self.clock_s + self.estimate_s(route[0], route[1])  # when it sets off on the next
        for u, v in itertools.pairwise(route[1 : k + 2]):
            if (u, v) not in self._asked and (u, v) not in self._ready:
                request = self.path_request(self._node(u), self._node(v), self.clock_s, depart_s)
                self._asked[(u, v)] = _Ahead(self._ask_path(request), self.clock_s)
            depart_s += self.estimate_s(u, v)

    def _collect_ahead(self) -> None:
        """After an edge's flight: the paths asked for ahead, their times learned (step 2's
        ``T_path``, so the rest of the route is judged on them). The vehicle waits only for what
        the plans took beyond the flight (one planner answers them one after another)."""
        if not self._asked:
            return
        asked_s = min(a.asked_s for a in self._asked.values())
        cpu_s = 0.0
        for (u, v), ahead in self._asked.items():
            try:
                path = self._call("path_planner", ahead.future, ahead.asked_s)
            except PlannerError:
                continue
            cpu_s += path.cpu_s
            self._ready[(u, v)] = path
            if within_limits(path):
                self._learned_s[(u, v)] = self._t_path_s(u, v, path)
        self._asked.clear()
        self.clock_s += max(0.0, cpu_s - (self.clock_s - asked_s))

    def _record_edge(self, u: int, v: int, path: PathReply, t_exp: float, t_path: float) -> None:
        e = self._edge_index(u, v)
        self.edges.append(
            {
                "u": u,
                "v": v,
                "task": bool(self.setup.problem.has_task[e]),
                "t_exp_s": t_exp,
                "t_path_s": t_path,
                "t_path_eq25_s": t_path + path.cpu_s,
                "path_cpu_s": path.cpu_s,
                "path_violation": path.violation,
                "path_safe": path.safe,
                "path_feasible": within_limits(path),
                "path_broken": {k: float(x) for k, x in path.violations.items() if x > 0.0},
                "path_cost": path.time_s + path.violation,
                "start_s": self.clock_s,
                "replans": 0,
            }
        )

    def run(self) -> dict[str, Any]:
        """Fly the mission (module docstring) and return its summary."""
        p = self.setup.problem
        node = p.start
        self._ping(self._node(node), 0.0)
        self._next_ping_s = self.setup.scenario.mission.sonar_period_s
        self.emit("start", 0.0, {"start": p.start, "goal": p.goal, "budget_s": self.budget_s})
        if self.fleet is not None:
            self.fleet.begin()
        route = self._fleet_route(node, self.plan_route(node, "start") or self._home(node))
        outcome = "stranded"
        rerouted_at: set[int] = set()
        held_at: set[int] = set()
        while route and node != p.goal:
            if self.stop.is_set():
                outcome = "stopped"
                self.emit("stopped", self.clock_s, {"node": node, "remaining_s": self.remaining_s})
                break
            u, v = route[0], route[1]
            path = self._edge_path(u, v)
            if not within_limits(path) and (u, v) not in self.unflyable:
                new = self._leave_out(u, v, path)
                if new:
                    route = new
                    continue
            e = self._edge_index(u, v)
            t_exp, t_path = self.expected_s(u, v), self._t_path_s(u, v, path)
            if within_limits(path):
                self._learned_s[(u, v)] = t_path
            route, changed = self._late(route, path, t_exp, t_path, rerouted_at)
            if not changed:
                route, changed = self._hold(route, path, node not in held_at)
                held_at |= {node} if changed else set()
            if changed:  # a new first edge starts over
                self._ready[(u, v)] = path  # for a later route that takes the edge
                continue
            self._plan_ahead(route)
            self._record_edge(u, v, path, t_exp, t_path)
            transit = self._sets_off(u, v, t_path)
            flight = self.fly_leg(u, v, path)
            self._flown = self._reported(flight)
            self.edges[-1].update(flight.to_dict())
            if not flight.arrived:
                outcome = flight.outcome
                self.emit("collision", self.clock_s, {"edge": [u, v], "outcome": flight.outcome})
                break
            self._edge_done(u, v, e, transit)
            node, route = v, route[1:]
            if node != p.goal:
                self._collect_ahead()
                route = self._fleet_route(node, self._after_edge(node, route))
        if node == p.goal:
            outcome = "goal" if self.clock_s <= self.budget_s else "late"
        return self._end(outcome)

    def _end(self, outcome: str) -> dict[str, Any]:
        """The mission is over: the coordinator told (a fleet's vehicle), the summary."""
        if self.fleet is not None:
            self.fleet.finished()
        summary = self.summary(outcome)
        self.emit("end", self.clock_s, {"outcome": outcome, "success": summary["success"]})
        return summary

    def _fleet_route(self, node: int, route: list[int]) -> list[int]:
        """At a waypoint of a fleet's vehicle: the route the coordinator hands out (a
        re-allocation), else ``route`` itself (also without a fleet); one that does not fit the
        time left as this vehicle prices it is planned again at once (the coordinator priced it
        with the fleet's times)."""
        if self.fleet is None or not route:
            return route
        given = self.fleet.at_waypoint(node, self.plannable_s, route)
        if given == route or given[:1] != [node] or len(given) < 2:
            return route
        self.emit("reallocated", self.clock_s, {"nodes": given})
        self._expect(given)
        if self._rest_s(given) > self.plannable_s:
            return self.plan_route(node, "behind") or self._home(node)
        return given

    def _sets_off(self, u: int, v: int, t_path_s: float) -> bool:
        """The vehicle sets off on edge ``(u, v)``: whether it only flies through (a fleet's task
        that another vehicle did, flies or owns; the coordinator says)."""
        return self.fleet is not None and not self.fleet.flying(u, v, t_path_s)

    def _late(
        self, route: list[int], path: PathReply, t_exp: float, t_path: float, rerouted_at: set[int]
    ) -> tuple[list[int], bool]:
        """Step 2: late against what the route expected, re-route from here (once per waypoint:
        those in ``rerouted_at``, which it adds to). The route to fly on, and whether its first
        edge changed."""
        u, v = route[0], route[1]
        t_expected = self._route_expects_s.get((u, v), t_exp)
        if u in rerouted_at or t_path <= t_expected * (1.0 + self.setup.scenario.mission.reroute_tolerance):
            return route, False
        rerouted_at.add(u)
        self.emit("late", self.clock_s, {"edge": [u, v], "t_path_s": t_path, "t_exp_s": t_expected})
        new = self.plan_route(u, "late") or self._quicker_home(u, route)
        return (new, new[:2] != route[:2]) if new else (route, False)

    def _hold(self, route: list[int], path: PathReply, may_reroute: bool) -> tuple[list[int], bool]:
        """A fleet's vehicle, about to fly ``path`` (the first edge of ``route``), waits at the
        waypoint until the path is clear of the others (the coordinator's clearance,
        :mod:`auv_mission.services.fleet.deconflict`), in its states. A hold that would leave
        the rest of the route over the time left is taken only if no route planned from the
        end of the hold begins another way (``may_reroute``, once per waypoint), to fly from
        here at once. The route to fly on, and whether its first edge changed."""
        if self.fleet is None:
            return route, False
        u, v = route[0], route[1]
        points = np.asarray(path.points, dtype=np.float64)
        piece = (
            points,
            planned_offsets_s(points, self._known, self.setup.scenario.vehicle.speed_mps, self.clock_s),
        )
        spare_s = max(self.remaining_s - self._rest_s(route) / (1.0 - self._reserve), 0.0)
        spare_s = spare_s if may_reroute else np.inf
        flown, self._flown = self._flown, None
        depart_s, ignored, aside = self.fleet.clearance(
            u, v, self.clock_s, piece, flown, self.clock_s + spare_s
        )
        if not np.isfinite(depart_s):  # blocked by vehicles waiting for this one: another way
            self.emit("blocked", self.clock_s, {"edge": [u, v], "by": ignored})
            self._avoid = [(u, v)]
            new = self.plan_route(u, "blocked") or self._detour_home(u)
            self._avoid = []
            if new and new[:2] != route[:2]:
                return new, True
            depart_s, ignored, aside = self.fleet.clearance(u, v, self.clock_s, piece, None, np.inf)
        elif depart_s > self.clock_s + spare_s:  # not committed: see whether another way is better
            ready_s = self.clock_s
            self.emit("hold-too-long", ready_s, {"edge": [u, v], "held_s": depart_s - ready_s})
            self.clock_s = depart_s
            new = self.plan_route(u, "held") or self._quicker_home(u, route)
            planning_s = self.clock_s - depart_s
            self.clock_s = ready_s + planning_s  # it holds no longer than the others make it
            if new and new[:2] != route[:2]:
                return new, True  # another way, at once
            route = new or route
            depart_s, ignored, aside = self.fleet.clearance(u, v, self.clock_s, piece, None, np.inf)
        if ignored:
            self.emit("separation-unresolved", self.clock_s, {"edge": [u, v], "vehicles": ignored})
        if aside is not None:
            self.emit(
                "aside", self.clock_s, {"edge": [u, v], "to_m": [round(float(x), 2) for x in aside[0][-1]]}
            )
        if depart_s > self.clock_s:
            self._wait_until(depart_s, points[0], (u, v), aside)
        return route, False

    def _reported(self, flight: Flight) -> Leg:
        """The track a fleet's vehicle reports at its next waypoint: ``flight``'s, after the way
        back from where it stepped aside, if it did."""
        back, self._way_back = self._way_back, None
        if back is None:
            return flight.points_m, flight.times_s
        return np.vstack([back[0], flight.points_m]), np.concatenate([back[1], flight.times_s])

    def _detour_home(self, node: int) -> list[int]:
        """The fastest way home without the edges to avoid, if it arrives within the time left
        (else ``[]``): a vehicle blocked by another that waits for it goes home another way
        rather than through it."""
        home = self.fastest_way_home(node)
        if not home or self._rest_s(home) > self.remaining_s:
            return []
        return self._home(node)

    def _wait_until(
        self, depart_s: float, here: NDArray[np.float64], edge: tuple[int, int], aside: Leg | None = None
    ) -> None:
        """Hold at ``here`` until ``depart_s`` (states go on every period); with ``aside``, out
        along it at its times, held at its end, and back the same way to be ``here`` at
        ``depart_s`` (the way back is the start of the track it reports next)."""
        self.emit("hold", self.clock_s, {"edge": list(edge), "held_s": depart_s - self.clock_s})
        self.held_s += depart_s - self.clock_s
        period = self.setup.scenario.mission.state_period_s
        times = np.arange(self._next_state_s, depart_s + 1e-9, period)
        times = times[times >= self.clock_s]
        where = np.broadcast_to(here, (len(times), 3))
        if aside is not None:
            out_m, out_s = aside
            back_s = depart_s - (out_s[::-1] - out_s[0])
            way_m, way_s = np.vstack([out_m, out_m[::-1]]), np.concatenate([out_s, back_s])
            where = np.column_stack([np.interp(times, way_s, way_m[:, k]) for k in range(3)])
            self._way_back = (out_m[::-1].copy(), back_s)
        for t, p in zip(times, where, strict=True):
            self.state(float(t), p, edge, self.budget_s - float(t))
            self.track.append([round(float(x), 2) for x in p])
            self._next_state_s = float(t) + period
        self.clock_s = depart_s

    def _leave_out(self, u: int, v: int, path: PathReply) -> list[int]:
        """Step 1's unflyable edge: leave it out and re-route from ``u``; the new route, or
        ``[]`` when no other way reaches the goal within the time left (then the edge stays in,
        its least bad path is flown and recorded as over a limit: arriving hours late round a
        chain of detours is worse than a leg flown a little over a limit)."""
        self.unflyable.append((u, v))
        detail = {"edge": [u, v], "reason": path.reason, "binding": _bindings(path)}
        self.emit("edge-unflyable", self.clock_s, detail)
        new = self.plan_route(u, "unflyable")
        if new:
            return new
        home = self.fastest_way_home(u)
        if home and self._rest_s(home) <= self.remaining_s:
            return self._home(u)
        self.unflyable.remove((u, v))
        self.emit("no-flyable-way", self.clock_s, {"edge": [u, v], "remaining_s": self.remaining_s})
        return []

    def _quicker_home(self, node: int, route: list[int]) -> list[int]:
        """Step 2 when no route fits the time left: the fastest way home if it is expected to
        arrive sooner than the rest of ``route`` (whose next edge has just been found slow),
        else ``[]`` (the vehicle keeps its route)."""
        home = self.fastest_way_home(node)
        if not home or home[:2] == route[:2] or self._rest_s(home) >= self._rest_s(route):
            return []
        return self._home(node)

    def _after_edge(self, node: int, route: list[int]) -> list[int]:
        """Step 4 at ``node``: re-route when the rest of ``route`` no longer fits the time (priced
        with the times learned so far, those of the paths planned ahead included), or when the
        vehicle is ahead of it by a task's worth; the route to fly on."""
        rest = self._rest_s(route)
        if rest > self.plannable_s:
            self.emit("behind", self.clock_s, {"rest_s": rest, "remaining_s": self.remaining_s})
            return self.plan_route(node, "behind") or self._home(node)
        if not self._worth_rerouting_ahead(route):
            return route
        self.emit("ahead", self.clock_s, {"slack_s": self._slack_s(route), "remaining_s": self.remaining_s})
        new = self.plan_route(node, "ahead", better_than=self._weight_of(route))
        if not new:
            self._slack_seen_s = self._slack_s(route)  # asked: wait for more time gained
            return route
        return new

    def _slack_s(self, route: list[int]) -> float:
        """The plannable time the rest of ``route`` leaves unused (its expected times)."""
        return self.plannable_s - self._rest_s(route)

    def _weight_of(self, route: list[int]) -> float:
        p = self.setup.problem
        return float(sum(p.weights[self._edge_index(a, b)] for a, b in itertools.pairwise(route)))

    def _worth_rerouting_ahead(self, route: list[int]) -> bool:
        """Ahead of the plan by a task's worth (module docstring, step 4): the unused time is at
        least the expected time of the quickest task edge not done and not on the route, and it
        has grown by a tenth of that since the last route was planned or asked for."""
        if not self.setup.scenario.mission.reroute_when_ahead:
            return False
        p = self.setup.problem
        taken = {(min(a, b), max(a, b)) for a, b in [*self.used, *self.unflyable, *itertools.pairwise(route)]}
        left = [
            float(p.times_s[e])
            for e, (a, b) in enumerate(p.edges.tolist())
            if p.has_task[e] and not p.excluded[e] and (min(a, b), max(a, b)) not in taken
        ]
        if not left:
            return False
        quickest, slack = min(left), self._slack_s(route)
        return slack >= quickest and slack >= self._slack_seen_s + 0.1 * quickest

    def _edge_done(self, u: int, v: int, e: int, transit: bool = False) -> None:
        """After the flight of edge ``e``: its task done (not when ``transit``: a fleet's task
        another vehicle does), the edge used."""
        p = self.setup.problem
        task = bool(p.has_task[e]) and not transit
        passed_by = bool(p.has_task[e]) and transit  # another vehicle's task: no time, no weight
        self.clock_s += float(p.duration_s[e]) if task else 0.0
        record = self.edges[-1]
        record["t_flown_s"] = self.clock_s - record["start_s"]
        self.used.append((u, v))
        if self.fleet is not None:
            self.fleet.edge_done(u, v)
        self.tasks_done += int(task)
        self.weight += 0.0 if passed_by else float(p.weights[e])
        detail = {"edge": [u, v], "t_flown_s": record["t_flown_s"], "task": task}
        self.emit("edge", self.clock_s, detail)

    def _home(self, node: int) -> list[int]:
        route = self.fastest_way_home(node)
        self.emit("heading-home", self.clock_s, {"nodes": route})
        if route:
            self._slack_seen_s = self._slack_s(route)
            self._expect(route)
            self.routes.append(
                {
                    "time_s": self.clock_s,
                    "nodes": route,
                    "reason": "home",
                    "weight": 0.0,
                    "expected_s": sum(self.expected_s(a, b) for a, b in itertools.pairwise(route)),
                    "budget_s": self.remaining_s,
                    "violation_s": 0.0,
                    "edge_times_s": [],
                    "discarded": False,
                }
            )
        return route

    def summary(self, outcome: str) -> dict[str, Any]:
        """The mission's outcome (``summary.json``)."""
        route_cpu = [c["cpu_s"] for c in self.calls if c["service"] == "route_planner"]
        path_cpu = [c["cpu_s"] for c in self.calls if c["service"] == "path_planner"]
        return {
            "success": outcome == "goal",
            "outcome": outcome,
            "scenario": self.setup.scenario.name,
            "seed": self.setup.scenario.seed,
            "end_time_s": self.clock_s,
            "time_budget_s": self.budget_s,
            "remaining_s": self.remaining_s,
            "tasks_done": self.tasks_done,
            "weight": self.weight,
            "reroutes": sum(r["reason"] in ("late", "behind", "unflyable") for r in self.routes),
            "reroutes_ahead": sum(r["reason"] == "ahead" and bool(r["nodes"]) for r in self.routes),
            "unflyable_edges": [list(e) for e in self.unflyable],
            "route_cpu_s": float(sum(route_cpu)),
            "path_cpu_s": float(sum(path_cpu)),
            "planner_calls": self.calls,
            "routes": self.routes,
            "edges": self.edges,
            "obstacles_seen": self.tracks.ids.tolist(),
            "track_m": self.track,
        } | ({"held_s": self.held_s} if self.fleet is not None else {})


def planned_offsets_s(
    points_m: NDArray[np.float64], known: CurrentField, speed_mps: float, depart_s: float = 0.0
) -> NDArray[np.float64]:
    """When the vehicle is planned to pass each point of a path after setting off, through its
    estimate of the current (eq. 6-11, as the path planner prices it; a piece the current makes
    impossible at a tenth of the water speed, as the simulator flies it)."""
    if len(points_m) < 2:
        return np.zeros(len(points_m))
    k = along_path(points_m, known, speed_mps, depart_s)
    slow = k.piece_length_m[0] / (INFEASIBLE_SPEED_FACTOR * speed_mps)
    piece = np.where(np.isfinite(k.piece_time_s[0]), k.piece_time_s[0], slow)
    return np.concatenate([[0.0], np.cumsum(piece)])


def within_limits(path: PathReply) -> bool:
    """Whether a path keeps every limit of section 3.3: the planner says so, and no violation
    term it reports is above zero (a planner's word is checked against its own figures)."""
    return path.feasible and path.safe and not any(v > 0.0 for v in path.violations.values())


def _bindings(path: PathReply) -> list[dict[str, Any]]:
    return [msgspec.structs.asdict(b) for b in path.binding]


def _sent(send: Callable[[], Future[Reply]]) -> Future[Reply]:
    """``send()``; a planner that raises at once gives a failed future, like a bus error."""
    try:
        return send()
    except Exception as exc:
        failed: Future[Reply] = Future()
        failed.set_exception(exc)
        return failed
