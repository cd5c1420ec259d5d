"""The fleet coordinator: who does which task (issue 15), pure (no bus).

The coordinator owns the allocation of a fleet's tasks. Each vehicle flies its own mission
(:mod:`auv_mission.services.vehicle.mission`) and asks the coordinator in place of the route
planner; the coordinator answers from the fleet's state:

- **Ownership.** Every task not done is owned by at most one active vehicle: the one whose route
  (the route it reported at its last waypoint, or the route handed to it and not yet taken) holds
  it; else it is free. A task done, or on the edge a vehicle flies now, is closed to everyone.
- **The start.** The first route request of the fleet solves the team problem (every vehicle
  from its start within its budget, :mod:`auv_mission.services.route_planner.team`); each vehicle's
  first request is answered with its route of that allocation.
- **A vehicle's own re-route** (late, behind, ahead, an unflyable edge: section 4.3) is solved
  for it alone over its own tasks and the free ones: the others' tasks are closed to it, so no
  re-route takes a task another vehicle will do. Tasks it drops become free.
- **Re-allocation.** At a vehicle's waypoint (:meth:`Coordinator.at_waypoint`), when the free
  tasks have changed since the last allocation (a vehicle dropped tasks, was lost, or came back),
  the team problem is solved again for every active vehicle from where each will be: the waypoint
  a vehicle is at, or the end of the edge it flies, with the time it will have left there. The
  asking vehicle takes its new route at once; each other vehicle at its next waypoint.
- **Lost.** A vehicle reported lost (its process gone, a fault) owns nothing from then on: its
  tasks are free, the one on the edge it was flying too (it is not known to be done).

A task is never done twice: a vehicle does the task of an edge it sets off on only when no other
vehicle did it, flies it or owns it (else it flies through, :meth:`Coordinator.flying`); the edge
a vehicle flies is closed to the others until done, and then for good; re-allocations fix every
vehicle's edge in flight. A vehicle's own re-route may fly through the others' task edges (as
plain edges of weight 0); a team problem without a team (each way of a vehicle crosses a task
edge another's route must take) falls back to routes one vehicle after another, each flying
through the task edges taken before it.

**Separation** (:mod:`auv_mission.services.fleet.deconflict`): before each edge a vehicle asks
for its departure (:meth:`Coordinator.request_clearance`, then :meth:`Coordinator.decision`).
Requests are decided one at a time in mission-time order: only when every active vehicle has
asked (so none can still commit a move earlier than the one decided), the earliest (ties by
name) first. A piece blocked by where another vehicle holds waits for that vehicle's own move
(it is *deferred* behind it) unless that one waits for it in turn (a cycle of waits): then the
one in the way steps aside if it can (:meth:`Coordinator._step_aside`), else the vehicle is told
to try another way (an infinite departure) if it may still change its route, else it goes first
and the hold it passes is reported in :attr:`Clearance.ignored`. The order of decisions, so each
mission, does not depend on which vehicle's process asked first.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auv_mission.common.route_problem import FleetVehicle, RouteProblem
from auv_mission.services.fleet.deconflict import (
    Margins,
    Occupancy,
    Piece,
    aside_legs,
    forbidden,
    least_delay,
)

Solve = Callable[[RouteProblem], list[list[int]]]
"""A planner: a problem (one vehicle, or a team) to its routes (one list per vehicle, ``[]`` for
a vehicle without a feasible route; one entry for a one-vehicle problem)."""


@dataclass
class VehicleState:
    """What the coordinator knows of one vehicle."""

    name: str
    goal: int
    node: int
    """The waypoint it is at, or the end of the edge it flies."""
    time_left_s: float
    """The time it may plan from ``node``."""
    route: list[int] = field(default_factory=list)
    pending: list[int] | None = None
    """A route from a re-allocation, handed out at its next waypoint."""
    own_excluded: set[tuple[int, int]] = field(default_factory=set)
    """Edges it may not use (flown by it, or unflyable for it)."""
    offered: list[int] | None = None
    """A route it asked for and may still turn down (an "ahead" route that gains nothing): its
    tasks stay its own, with those of ``route``, until it reports its route at a waypoint."""
    flying: tuple[int, int] | None = None
    doing: bool = False
    """Whether it does the task of the edge it flies."""
    active: bool = True
    started: bool = False


@dataclass(frozen=True)
class Clearance:
    """When a vehicle may set off (at or after the time it asked for), and the vehicles whose
    hold it passes without waiting for them (a cycle of waits broken; module docstring). An
    infinite departure: the path is blocked by vehicles that wait for this one (named in
    ``ignored``); the vehicle should try another way (it keeps its turn)."""

    depart_s: float
    ignored: tuple[str, ...] = ()
    aside: tuple[np.ndarray, np.ndarray] | None = None
    """Where the vehicle stepped aside while it held, so that another could pass (points
    ``(N, 3)`` from its waypoint and the mission times it passes them): it comes back the same
    way to be at its waypoint again at ``depart_s``."""


@dataclass(frozen=True)
class Hold:
    """A departure decided: when the vehicle was ready, when it may set off, whose holds it
    passes without waiting (:attr:`Clearance.ignored`)."""

    vehicle: str
    ready_s: float
    depart_s: float
    ignored: tuple[str, ...] = ()
    aside: bool = False


@dataclass(frozen=True)
class _Asking:
    ready_s: float
    piece: Piece
    latest_s: float = np.inf


def _key(u: int, v: int) -> tuple[int, int]:
    return (min(u, v), max(u, v))


class Coordinator:
    """The allocation of one fleet mission (module docstring)."""

    def __init__(
        self,
        problem: RouteProblem,
        vehicles: list[FleetVehicle],
        solve: Solve,
        margins: Margins | None = None,
    ) -> None:
        self.problem = problem
        self.solve = solve
        self.margins = margins
        """How vehicles keep apart (``None``: they do not; every departure is cleared at once)."""
        self.occupancy = {v.name: Occupancy.at(problem.nodes_m[v.start]) for v in vehicles}
        self._asking: dict[str, _Asking] = {}
        self._cleared: dict[str, Clearance] = {}
        self._deferred: dict[str, set[str]] = {}
        self._replanning: set[str] = set()
        self._aside: dict[str, tuple[Piece, float]] = {}
        """Vehicles that stepped aside while they asked: the way out from the waypoint, and when
        they set out on it (:meth:`_step_aside`)."""
        self._tracks: dict[str, np.ndarray] = {}
        """Each vehicle's track of its last piece as flown (the way it came to its waypoint)."""
        self._set_off: set[str] = set()
        """Vehicles past their start: they have asked for a departure once, or left."""
        """Vehicles told their departure came too late for them: they ask again, in turn."""
        self.holds: list[Hold] = []
        """Every departure decided: vehicle, ready and departure time, whom it waited for."""
        self.vehicles = {v.name: VehicleState(v.name, v.goal, v.start, v.time_budget_s) for v in vehicles}
        self._edge_of = {_key(a, b): e for e, (a, b) in enumerate(problem.edges.tolist())}
        self.done: dict[int, str] = {}
        """Task edge -> the vehicle that did it."""
        self.flown: set[int] = set()
        """Every edge a vehicle has flown."""
        self.twice: list[tuple[int, int, str, str]] = []
        """Tasks done a second time (edge, first vehicle, second): none, by the rules above."""
        self.allocations = 0
        self._free_seen: frozenset[int] | None = None
        self.times: RouteProblem = problem
        """The latest route request's problem: edge times as the fleet knows them now (the
        vehicles' estimates through the current and the path times they learned)."""

    # -- the fleet's state ------------------------------------------------------------------
    def _tasks(self, route: list[int]) -> set[int]:
        edges = (self._edge_of[_key(a, b)] for a, b in itertools.pairwise(route))
        return {e for e in edges if self.problem.has_task[e]}

    def has_edge(self, u: int, v: int) -> bool:
        """Whether ``(u, v)`` is an edge of the mission (either way)."""
        return _key(u, v) in self._edge_of

    def weight(self) -> float:
        """The fleet's weight: of the edges flown, each once, a task edge only if its task was
        done (the team objective, eq. 17 over the union)."""
        counted = np.zeros(self.problem.edge_count, dtype=bool)
        counted[list(self.flown)] = True
        counted &= ~self.problem.has_task
        counted[list(self.done)] = True
        return float(self.problem.weights[counted].sum())

    def owned(self, name: str) -> set[int]:
        """The tasks ``name`` owns (module docstring)."""
        v = self.vehicles[name]
        if not v.active:
            return set()
        route = v.pending if v.pending is not None else v.route
        offered = self._tasks(v.offered) if v.offered else set()
        return (self._tasks(route) | offered) - set(self.done)

    def closed_to(self, name: str) -> set[int]:
        """Task edges ``name`` may not take: done, flown by another now, or owned by another."""
        closed = set(self.done) | self._in_flight(but=name)
        for other in self.vehicles.values():
            if other.name != name:
                closed |= self.owned(other.name)
        return closed

    def _in_flight(self, but: str | None = None) -> set[int]:
        """The edges the active vehicles (but ``but``) fly now."""
        return {
            self._edge_of[_key(*v.flying)]
            for v in self.vehicles.values()
            if v.active and v.flying is not None and v.name != but
        }

    def free(self) -> frozenset[int]:
        """Tasks not done, not flown now and owned by no active vehicle."""
        tasks = set(np.flatnonzero(self.problem.has_task & ~self.problem.excluded).tolist())
        tasks -= set(self.done) | self._in_flight()
        for v in self.vehicles.values():
            tasks -= self.owned(v.name)
        return frozenset(tasks)

    # -- the problems ---------------------------------------------------------------------------
    def _closed_mask(self, edges: set[int]) -> np.ndarray:
        mask = self.problem.excluded.copy()
        mask[list(edges)] = True
        return mask

    def _alone(self, problem: RouteProblem, transit: set[int], excluded: set[int]) -> RouteProblem:
        """``problem`` for one vehicle with the ``transit`` task edges as plain edges of weight 0
        and no task (it may fly through, not do them) and the ``excluded`` edges left out."""
        t = np.zeros(problem.edge_count, dtype=bool)
        t[list(transit)] = True
        return dataclasses.replace(
            problem,
            has_task=problem.has_task & ~t,
            weights=np.where(t, 0.0, problem.weights),
            duration_s=np.where(t, 0.0, problem.duration_s),
            priority=np.where(t, 0.0, problem.priority),
            risk_pct=np.where(t, 0.0, problem.risk_pct),
            excluded=self._closed_mask(excluded),
        )

    def _own_mask(self, v: VehicleState) -> np.ndarray | None:
        if not v.own_excluded:
            return None
        mask = np.zeros(self.problem.edge_count, dtype=bool)
        mask[[self._edge_of[e] for e in v.own_excluded]] = True
        return mask

    def team_problem(self, times_from: RouteProblem | None = None) -> tuple[RouteProblem, list[str]]:
        """The team problem from where each active vehicle will be (module docstring), and the
        names of its vehicles in order; edge times from ``times_from`` (a vehicle's request, with
        the times it has learned) where given."""
        base = times_from or self.times
        closed = set(self.done) | self._in_flight()
        names = [v.name for v in self.vehicles.values() if v.active and v.time_left_s > 0.0]
        fleet = tuple(
            FleetVehicle(
                n,
                self.vehicles[n].node,
                self.vehicles[n].goal,
                self.vehicles[n].time_left_s,
                self._own_mask(self.vehicles[n]),
            )
            for n in names
        )
        problem = dataclasses.replace(base, excluded=self._closed_mask(closed), vehicles=fleet)
        return problem, names

    # -- what the vehicles ask --------------------------------------------------------------
    def route_request(self, name: str, problem: RouteProblem) -> list[int]:
        """A vehicle's route request (its one-vehicle problem from where it is, within its time
        left, without the edges it has flown or found unflyable): its route."""
        v = self.vehicles[name]
        self.times = problem
        v.node, v.time_left_s = problem.start, problem.time_budget_s
        v.own_excluded = {_key(int(a), int(b)) for a, b in problem.edges[problem.excluded]}
        if not v.started:
            v.started = True
            if self.allocations == 0:
                self.allocate(problem)
            if v.pending is not None:
                route, v.pending = v.pending, None
                v.route = route
                return route
        own = {self._edge_of[k] for k in v.own_excluded}
        route = self.solve(self._alone(problem, self.closed_to(name), own))[0]
        v.pending = None
        v.offered = route or None
        return route

    def allocate(self, times_from: RouteProblem | None = None) -> None:
        """Solve the team problem (module docstring) and hand each vehicle its route."""
        problem, names = self.team_problem(times_from)
        self.allocations += 1
        self._free_seen = None
        if not names:
            return
        routes = self.solve(problem)
        if not routes or not all(routes):
            routes = self._one_by_one(problem)
        for n, route in zip(names, routes, strict=True):
            self.vehicles[n].pending = route
        self._free_seen = self.free()

    def _one_by_one(self, team: RouteProblem) -> list[list[int]]:
        """When the team problem has no team (every way of a vehicle runs over a task edge
        another's route must take, say): each vehicle's route in turn, the task edges taken
        before it (and done, or flown now) to fly through only."""
        routes: list[list[int]] = []
        taken = {e for e in range(team.edge_count) if team.excluded[e] and self.problem.has_task[e]}
        for vehicle in team.vehicles:
            own = set(np.flatnonzero(vehicle.excluded).tolist()) if vehicle.excluded is not None else set()
            one = dataclasses.replace(
                team, start=vehicle.start, goal=vehicle.goal, time_budget_s=vehicle.time_budget_s, vehicles=()
            )
            route = self.solve(self._alone(one, taken, own))[0]
            routes.append(route)
            taken |= self._tasks(route)
        return routes

    def at_waypoint(self, name: str, node: int, time_left_s: float, route: list[int]) -> list[int]:
        """A vehicle at ``node`` about to fly on along ``route``: the route to fly (a route handed
        out by a re-allocation, else ``route``). Re-allocates first when the free tasks changed."""
        v = self.vehicles[name]
        v.node, v.time_left_s, v.flying, v.offered = node, time_left_s, None, None
        if v.pending is None:
            v.route = list(route)
        free = self.free()
        if free and free != self._free_seen:
            self.allocate()
        if v.pending is not None:
            taken, v.pending = v.pending, None
            if taken and taken[0] == node:
                v.route = taken
        return v.route

    def flying(self, name: str, u: int, v_node: int, edge_time_s: float) -> bool:
        """A vehicle sets off on edge ``(u, v_node)``, expected to take ``edge_time_s``; whether
        it does the edge's task (``False``: a plain edge, or a task another vehicle did or owns:
        it flies through)."""
        v = self.vehicles[name]
        e = self._edge_of[_key(u, v_node)]
        do = bool(self.problem.has_task[e]) and e not in self.closed_to(name)
        v.flying, v.node, v.doing = (u, v_node), v_node, do
        v.time_left_s -= edge_time_s
        v.own_excluded.add(_key(u, v_node))
        if v.route[:2] == [u, v_node]:
            v.route = v.route[1:]
        return do

    def edge_done(self, name: str, u: int, v_node: int) -> None:
        """A vehicle has flown edge ``(u, v_node)`` (and done its task)."""
        e = self._edge_of[_key(u, v_node)]
        self.flown.add(e)
        if self.problem.has_task[e] and self.vehicles[name].doing:
            if e in self.done and self.done[e] != name:
                self.twice.append((u, v_node, self.done[e], name))
            else:
                self.done[e] = name
        self.vehicles[name].flying = None

    def lost(self, name: str) -> None:
        """A vehicle is lost (its process gone, a fault): it owns nothing from now on."""
        v = self.vehicles[name]
        v.active, v.flying, v.pending = False, None, None
        self._leaves(name)

    def finished(self, name: str) -> None:
        """A vehicle's mission is over (at its goal, or out of time): it takes no more tasks."""
        v = self.vehicles[name]
        v.active, v.pending, v.flying = False, None, None
        self._leaves(name)

    def _leaves(self, name: str) -> None:
        """``name`` takes no part in the separation any more: the others stop waiting for it."""
        self._set_off.add(name)
        self.occupancy[name].gone()
        self._asking.pop(name, None)
        self._replanning.discard(name)
        self._aside.pop(name, None)
        self._deferred.pop(name, None)
        for waits in self._deferred.values():
            waits.discard(name)
        self._decide()

    def may_start(self, name: str) -> bool:
        """Whether ``name`` may begin its mission: every vehicle before it (in the fleet's order)
        has come to its first departure, or left. The starts go one after another, so what the
        coordinator is asked, in what order, does not depend on the threads or processes
        (after the starts, only the vehicle whose departure was decided last is under way)."""
        before = list(self.vehicles)[: list(self.vehicles).index(name)]
        return all(n in self._set_off or not self.vehicles[n].active for n in before)

    # -- separation -------------------------------------------------------------------------
    def request_clearance(
        self,
        name: str,
        ready_s: float,
        piece: Piece,
        flown: tuple[np.ndarray, np.ndarray] | None = None,
        latest_s: float = np.inf,
    ) -> None:
        """``name``, holding at the first point of ``piece`` from ``ready_s``, asks when it may
        fly it, with its track (points, times) flown since it last set off; the answer comes from
        :meth:`decision` (module docstring). A departure after ``latest_s`` is answered but not
        committed: the vehicle keeps its turn (no other is decided) until it asks again, with
        another piece or the same. Asking again with the same request (a vehicle polling over
        the bus) changes nothing."""
        if name in self._cleared or not self.vehicles[name].active:
            return
        self._set_off.add(name)
        if self.margins is None:
            self._cleared[name] = Clearance(ready_s)
            return
        asked = _Asking(ready_s, piece, latest_s)
        if name in self._replanning:
            self._replanning.discard(name)
            self._asking[name] = asked
            self._decide()
        elif name not in self._asking:
            if flown is not None:
                self.occupancy[name].flown(*flown)
                self._tracks[name] = np.asarray(flown[0], dtype=float).reshape(-1, 3)
            self._asking[name] = asked
            self._decide()

    def decision(self, name: str) -> Clearance | None:
        """``name``'s departure once decided (then forgotten), else ``None``: ask again after
        another vehicle has moved."""
        return self._cleared.pop(name, None)

    def _decide(self) -> None:
        """Decide the requests whose turn it is (module docstring)."""
        if self.margins is None:
            return
        while True:
            active = [n for n, v in self.vehicles.items() if v.active]
            if not active or self._replanning or any(n not in self._asking for n in active):
                return  # one may still ask for an earlier departure
            turn = sorted((self._asking[n].ready_s, n) for n in active if not self._deferred.get(n))
            forced = not turn
            _, name = (turn or sorted((self._asking[n].ready_s, n) for n in active))[0]
            if not self._decide_one(name, forced):
                continue  # deferred: the next in turn
            return

    def _decide_one(self, name: str, forced: bool) -> bool:
        """Decide ``name``'s request: ``False`` if it is deferred behind another's move."""
        assert self.margins is not None
        asking = self._asking[name]
        piece, ready_s, back_s = self._piece_of(name, asking)
        others = [n for n in self.vehicles if n != name]
        bans = forbidden(piece, ready_s, [self.occupancy[n] for n in others], self.margins)
        delay, ignored = least_delay(bans), set[int]()
        if not np.isfinite(delay):
            held = {int(k) for k in bans.owner[bans.held]}
            movable = {
                k for k in held if others[k] in self._asking and name not in self._deferred.get(others[k], ())
            }
            if movable and not forced:
                self._deferred[name] = {others[k] for k in movable}
                return False
            if self._step_aside(name, piece, ready_s, {others[k] for k in held}):
                bans = forbidden(piece, ready_s, [self.occupancy[n] for n in others], self.margins)
                delay = least_delay(bans)
        if not np.isfinite(delay):
            held = {int(k) for k in bans.owner[bans.held]}
            if np.isfinite(asking.latest_s):  # a cycle of waits: this vehicle tries another way
                self._replanning.add(name)
                self._cleared[name] = Clearance(np.inf, tuple(sorted(others[k] for k in held)))
                return True
            ignored = held
            delay = least_delay(bans.without(held))
            if not np.isfinite(delay):
                delay = least_delay(bans.finite())
        depart = ready_s + delay + back_s
        passed = tuple(sorted(others[k] for k in ignored))
        aside = self._aside.get(name)
        out = None if aside is None else (aside[0].points_m, aside[1] + aside[0].offsets_s)
        if depart > asking.latest_s:
            self._replanning.add(name)
            self._cleared[name] = Clearance(depart, passed, out)
            return True
        self.occupancy[name].commit(piece, ready_s + delay, self.margins)
        del self._asking[name]
        self._aside.pop(name, None)
        self._deferred.pop(name, None)
        for waits in self._deferred.values():
            waits.discard(name)
        self._cleared[name] = Clearance(depart, passed, out)
        self.holds.append(Hold(name, asking.ready_s, depart, passed, out is not None))
        earliest = min((a.ready_s for a in self._asking.values()), default=asking.ready_s)
        for occupancy in self.occupancy.values():
            occupancy.forget_before(min(earliest, asking.ready_s))
        return True

    def _piece_of(self, name: str, asking: _Asking) -> tuple[Piece, float, float]:
        """What ``name`` asks to fly, from where it is, and the time it needs to be back at its
        waypoint: its piece from the waypoint at its ready time, or, once it has stepped aside,
        the way back to the waypoint and then the piece, from when it is at the aside point."""
        aside = self._aside.get(name)
        if aside is None:
            return asking.piece, asking.ready_s, 0.0
        leg, at_s = aside
        back_s = float(leg.offsets_s[-1])
        points = np.vstack([leg.points_m[::-1], asking.piece.points_m[1:]])
        offsets = np.concatenate([back_s - leg.offsets_s[::-1], asking.piece.offsets_s[1:] + back_s])
        return Piece(points, offsets), max(asking.ready_s, at_s + back_s), back_s

    def _step_aside(self, name: str, piece: Piece, ready_s: float, held: set[str]) -> bool:
        """A cycle of waits: ``piece`` passes where each of ``held`` holds, and they wait for
        ``name``. Each of them steps aside (:func:`aside_legs`: back along the way it came, or on
        along its next path) to where it is clear of every other vehicle, ``name``'s hold too,
        and ``name``'s piece then comes clear of them: whether they did (else nothing moved)."""
        assert self.margins is not None
        if any(h not in self._asking or h in self._aside for h in held):
            return False
        before = {h: self.occupancy[h].copy() for h in held}
        moved: dict[str, tuple[Piece, float]] = {}
        for h in sorted(held):
            ways = [self._asking[h].piece.points_m]
            if h in self._tracks:
                ways.insert(0, self._tracks[h][::-1])
            others = [self.occupancy[n] for n in self.vehicles if n != h]
            at_s = self._asking[h].ready_s
            for leg in aside_legs(ways, self.margins.clearance_m, self.problem.speed_mps):
                delay = least_delay(forbidden(leg, at_s, others, self.margins))
                if np.isfinite(delay):
                    self.occupancy[h].step_aside(leg, at_s + delay, self.margins)
                    moved[h] = (leg, at_s + delay)
                    break
        clear = len(moved) == len(held) and np.isfinite(
            least_delay(forbidden(piece, ready_s, [self.occupancy[n] for n in held], self.margins))
        )
        if not clear:
            self.occupancy.update(before)
            return False
        self._aside.update(moved)
        return True

    def back(self, name: str, node: int, time_left_s: float) -> None:
        """A lost vehicle is back at ``node`` with ``time_left_s``: it takes part again (the next
        waypoint of any vehicle re-allocates), holding at ``node`` for the separation."""
        v = self.vehicles[name]
        v.active, v.node, v.time_left_s, v.route, v.pending = True, node, time_left_s, [], None
        self.occupancy[name] = Occupancy.at(self.problem.nodes_m[node], self._horizon())
        self._aside.pop(name, None)
        self._free_seen = None

    def record(self) -> dict[str, Any]:
        """What the coordinator knows of the mission (JSON): the vehicles, who did which task
        (``done_by``, and ``tasks`` per vehicle as ``[u, v]``), tasks done twice, allocations, the
        fleet's weight, the departures held and the tasks still free."""
        p = self.problem

        def pair(e: int) -> list[int]:
            return [int(p.edges[e, 0]), int(p.edges[e, 1])]

        done = sorted(self.done.items())
        return {
            "vehicles": list(self.vehicles),
            "done_by": {"-".join(map(str, pair(e))): name for e, name in done},
            "tasks": {name: [pair(e) for e, by in done if by == name] for name in self.vehicles},
            "tasks_twice": [list(t) for t in self.twice],
            "allocations": self.allocations,
            "weight": self.weight(),
            "holds": self.hold_totals(),
            "free_tasks": [pair(e) for e in sorted(self.free())],
        }

    def hold_totals(self) -> dict[str, float]:
        """The departures held: how many, for how long in all, how many held aside to let
        another pass, how many broke a cycle of waits by passing another's hold."""
        held = [h for h in self.holds if h.depart_s > h.ready_s]
        return {
            "count": len(held),
            "total_s": float(sum(h.depart_s - h.ready_s for h in held)),
            "aside": sum(1 for h in self.holds if h.aside),
            "unresolved": sum(1 for h in self.holds if h.ignored),
        }

    def _horizon(self) -> float:
        """The earliest time a vehicle waits at now (0 when none does)."""
        return min((a.ready_s for a in self._asking.values()), default=0.0)
