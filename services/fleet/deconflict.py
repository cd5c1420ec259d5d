"""Deconfliction of a fleet's flights (issue 15's separation), pure (no bus).

Vehicles keep apart by *when* they fly, not where: each vehicle, at a waypoint and about to fly
an edge's path, asks for a departure time, and may hold at the waypoint until the path is clear
of the others. What the fleet knows of a vehicle (:class:`Occupancy`) is a set of boxes, each a
point held over a time interval:

- the samples of each path it committed to, the sample ``i`` planned at ``tau_i`` seconds
  after the departure ``d`` (through the vehicle's estimate of the current) and so held over
  ``[d + tau_i (1 - r) - a, d + tau_(i+1) (1 + r) + a]``: the planned time with a margin, relative
  ``r`` and absolute ``a``, for the error of that estimate (the flights of
  ``scenarios/paper.toml``'s missions took 0.95-1.02 of their planned time); once the vehicle
  has flown the piece, its track as flown in their place (:meth:`Occupancy.flown`);
- the waypoint it held at before a departure;
- an *open hold*: the waypoint it is at, or will arrive at, from then until it commits its next
  departure (its whereabouts after that are not known yet).

A departure ``d = ready + delta`` is clear when no point of the new piece (samples, the hold
before it, the open hold after it) comes within the clearance distance of another vehicle's box
while both intervals overlap. Each close pair forbids an open interval of ``delta``
(:func:`forbidden`); the least ``delta >= 0`` outside them all (:func:`least_delay`) is the
departure. An open hold of another vehicle forbids every ``delta`` from some value on: when
that leaves no ``delta``, the piece must wait until that vehicle commits its own next move
(the coordinator's ordering, :mod:`auv_mission.services.fleet.coordinator`). When that
vehicle waits for this one in turn (a cycle of waits), it may *step aside*
(:meth:`Occupancy.step_aside`, :func:`aside_legs`): a vehicle still to commit its next move has
no whereabouts fixed past its ready time, so its open hold may move to a point along a way known
to be clear, and come back the same way before it departs.

Points within ``exempt_m`` of an exempt point (the fleet's starts and goals: the launch and
recovery area) are left out, as :mod:`auv_mission.services.fleet.separation` leaves them out
of the measurement. Everything is vectorised over the pairs of points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.route_problem import FleetVehicle, RouteProblem
from auv_mission.common.scenario import Scenario

EMPTY3 = np.zeros((0, 3))
SAMPLE_STEP_M = 10.0
"""The most a path's samples are apart (``path.reply``), and a flown track's: added to the
separation, so that no point between two samples comes closer unseen."""
ASIDE_REACH = (2.0, 3.0, 4.0, 6.0)
"""How far along a clear way a vehicle may step aside, in clearances (:func:`aside_legs`)."""


@dataclass(frozen=True)
class Margins:
    """How close and how uncertain (module docstring)."""

    clearance_m: float
    """The distance two points must keep: the separation plus the spacing of the samples."""
    relative: float = 0.05
    absolute_s: float = 30.0
    exempt_points_m: NDArray[np.float64] = field(default_factory=lambda: EMPTY3)
    exempt_m: float = 0.0

    def kept(self, points_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which of ``points_m (N, 3)`` are not exempt."""
        exempt = np.asarray(self.exempt_points_m, dtype=float).reshape(-1, 3)
        if not len(exempt) or self.exempt_m <= 0.0 or not len(points_m):
            return np.ones(len(points_m), dtype=bool)
        d = np.linalg.norm(points_m[:, None, :] - exempt[None], axis=2)
        return np.asarray(d.min(axis=1) >= self.exempt_m)


@dataclass(frozen=True)
class Piece:
    """A planned flight: points ``(N, 3)`` and their planned times after the departure ``(N,)``
    (``offsets_s[0] == 0`` at the waypoint it leaves)."""

    points_m: NDArray[np.float64]
    offsets_s: NDArray[np.float64]

    def windows(self, depart_s: float, margins: Margins) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Each point's interval when departing at ``depart_s`` (module docstring): from its
        planned time to the next point's, widened by the margins."""
        until = np.append(self.offsets_s[1:], self.offsets_s[-1:])
        lo = depart_s + self.offsets_s * (1.0 - margins.relative) - margins.absolute_s
        hi = depart_s + until * (1.0 + margins.relative) + margins.absolute_s
        return lo, hi


@dataclass
class Occupancy:
    """What the fleet knows of one vehicle's whereabouts (module docstring)."""

    points_m: NDArray[np.float64] = field(default_factory=lambda: EMPTY3)
    lo_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    hi_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    open_m: NDArray[np.float64] | None = None
    """Where it holds until it commits again (``None``: nowhere: not launched, or gone)."""
    open_since_s: float = 0.0
    planned_from: int | None = None
    """Where the boxes of the piece committed last, still as planned, begin."""

    @classmethod
    def at(cls, point_m: NDArray[np.float64], since_s: float = 0.0) -> Occupancy:
        """A vehicle holding at ``point_m`` from ``since_s``."""
        return cls(open_m=np.asarray(point_m, dtype=float), open_since_s=since_s)

    def _add(self, points: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]) -> None:
        self.points_m = np.vstack([self.points_m, points])
        self.lo_s = np.concatenate([self.lo_s, lo])
        self.hi_s = np.concatenate([self.hi_s, hi])

    def commit(self, piece: Piece, depart_s: float, margins: Margins) -> None:
        """The vehicle leaves its open hold at ``depart_s`` along ``piece``: the hold closes
        (a box up to the departure), the piece's boxes, an open hold at its end."""
        if self.open_m is not None:
            since = min(self.open_since_s, depart_s)
            self._add(self.open_m[None], np.array([since]), np.array([depart_s]))
        lo, hi = piece.windows(depart_s, margins)
        self.planned_from = len(self.lo_s)
        self._add(piece.points_m, lo, hi)
        self.open_m, self.open_since_s = piece.points_m[-1].copy(), float(lo[-1])

    def flown(self, points_m: NDArray[np.float64], times_s: NDArray[np.float64]) -> None:
        """The piece committed last as it was flown: its planned boxes give way to the track
        (each sample held until the next), and the open hold begins where and when it ended."""
        points = np.asarray(points_m, dtype=float).reshape(-1, 3)
        times = np.asarray(times_s, dtype=float).reshape(-1)
        if not len(times):
            return
        if self.planned_from is not None:
            cut = self.planned_from
            self.points_m, self.lo_s, self.hi_s = self.points_m[:cut], self.lo_s[:cut], self.hi_s[:cut]
            self.planned_from = None
        self._add(points, times, np.append(times[1:], times[-1]))
        self.open_m, self.open_since_s = points[-1].copy(), float(times[-1])

    def step_aside(self, leg: Piece, at_s: float, margins: Margins) -> None:
        """The vehicle, still to commit its next departure, leaves its open hold at ``at_s``
        along ``leg`` and holds at the leg's end instead (:func:`aside_legs`)."""
        if self.open_m is not None:
            self._add(self.open_m[None], np.array([min(self.open_since_s, at_s)]), np.array([at_s]))
        lo, hi = leg.windows(at_s, margins)
        self._add(leg.points_m, lo, hi)
        self.open_m, self.open_since_s = leg.points_m[-1].copy(), float(lo[-1])

    def copy(self) -> Occupancy:
        """An independent copy (to try a move and take it back)."""
        return Occupancy(
            self.points_m.copy(),
            self.lo_s.copy(),
            self.hi_s.copy(),
            None if self.open_m is None else self.open_m.copy(),
            self.open_since_s,
            self.planned_from,
        )

    def gone(self) -> None:
        """The vehicle is out of the water (at its goal, stopped) or lost: no open hold."""
        self.open_m = None

    def forget_before(self, time_s: float) -> None:
        """Drop the boxes that end before ``time_s`` (no departure can be earlier)."""
        keep = self.hi_s >= time_s
        self.points_m, self.lo_s, self.hi_s = self.points_m[keep], self.lo_s[keep], self.hi_s[keep]


@dataclass(frozen=True)
class Forbidden:
    """Open intervals ``(lo, hi)`` of the departure delay, each from a pair of points of the
    piece and of ``owner``; ``held`` marks those from an open hold (they end at ``inf``)."""

    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    owner: NDArray[np.intp]
    held: NDArray[np.bool_]

    def without(self, owners: set[int]) -> Forbidden:
        """The intervals but those of open holds of ``owners``."""
        keep = ~(self.held & np.isin(self.owner, sorted(owners)))
        return Forbidden(self.lo[keep], self.hi[keep], self.owner[keep], self.held[keep])

    def finite(self) -> Forbidden:
        """The intervals that end."""
        keep = np.isfinite(self.hi)
        return Forbidden(self.lo[keep], self.hi[keep], self.owner[keep], self.held[keep])


def _close(
    a: NDArray[np.float64], b: NDArray[np.float64], within_m: float
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The index pairs ``(i, j)`` with ``|a_i - b_j| < within_m``."""
    if not len(a) or not len(b):
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    i, j = np.nonzero(d2 < within_m * within_m)
    return i.astype(np.intp), j.astype(np.intp)


def forbidden(piece: Piece, ready_s: float, others: list[Occupancy], margins: Margins) -> Forbidden:
    """The delays that would bring ``piece``, flown from its first point (where the vehicle
    holds from ``ready_s``), too close to ``others`` (module docstring); the owner is the index
    in ``others``."""
    keep = margins.kept(piece.points_m)
    lo_all, hi_all = piece.windows(ready_s, margins)
    pts, lo_rel, hi_rel = piece.points_m[keep], lo_all[keep], hi_all[keep]
    start, end = piece.points_m[:1], piece.points_m[-1:]
    start_kept, end_kept = bool(margins.kept(start)[0]), bool(margins.kept(end)[0])
    end_lo = float(lo_all[-1])
    los, his, owners, helds = [], [], [], []

    def add(lo: NDArray[np.float64], hi: NDArray[np.float64] | float, owner: int, held: bool) -> None:
        los.append(np.asarray(lo, dtype=float).reshape(-1))
        his.append(np.broadcast_to(np.asarray(hi, dtype=float), los[-1].shape).copy())
        owners.append(np.full(len(los[-1]), owner, dtype=np.intp))
        helds.append(np.full(len(los[-1]), held))

    r = margins.clearance_m
    for k, other in enumerate(others):
        boxes = margins.kept(other.points_m)
        bp, blo, bhi = other.points_m[boxes], other.lo_s[boxes], other.hi_s[boxes]
        i, j = _close(pts, bp, r)  # samples against boxes: both intervals overlap
        add(blo[j] - hi_rel[i], bhi[j] - lo_rel[i], k, False)
        if start_kept:  # the hold before the departure, [ready, ready + delta], against boxes
            _, j = _close(start, bp, r)
            j = j[bhi[j] > ready_s]
            add(blo[j] - ready_s, np.inf, k, False)
        if end_kept:  # the open hold after the arrival against boxes still to come there
            _, j = _close(end, bp, r)
            add(np.full(len(j), -np.inf), bhi[j] - end_lo, k, False)
        if other.open_m is None or not margins.kept(other.open_m[None])[0]:
            continue
        held = other.open_m[None]
        i, _ = _close(pts, held, r)  # samples that pass where the other holds, once it is there
        add(other.open_since_s - hi_rel[i], np.inf, k, True)
        if start_kept and len(_close(start, held, r)[0]):
            add(np.array([other.open_since_s - ready_s]), np.inf, k, True)
        if end_kept and len(_close(end, held, r)[0]):
            add(np.array([-np.inf]), np.inf, k, True)
    if not los:
        z = np.zeros(0)
        return Forbidden(z, z, np.zeros(0, dtype=np.intp), np.zeros(0, dtype=bool))
    return Forbidden(np.concatenate(los), np.concatenate(his), np.concatenate(owners), np.concatenate(helds))


def least_delay(intervals: Forbidden) -> float:
    """The least ``delta >= 0`` in none of the open intervals (``inf``: none)."""
    live = intervals.hi > 0.0
    lo, hi = intervals.lo[live], intervals.hi[live]
    if not len(lo):
        return 0.0
    order = np.argsort(lo, kind="stable")
    lo, hi = lo[order], hi[order]
    reach = np.maximum.accumulate(hi)
    # The merged blocks start where an interval begins at or after all before it have ended.
    starts = np.concatenate([[True], lo[1:] >= reach[:-1]])
    first = np.flatnonzero(starts)
    ends = reach[np.concatenate([first[1:] - 1, [len(lo) - 1]])]
    begins = lo[first]
    covering = (begins < 0.0) & (ends > 0.0)
    if not covering.any():
        return 0.0
    return float(ends[np.flatnonzero(covering)[0]])


def aside_legs(
    ways_m: list[NDArray[np.float64]],
    clearance_m: float,
    speed_mps: float,
    reach: tuple[float, ...] = ASIDE_REACH,
) -> list[Piece]:
    """Where a vehicle holding at a waypoint may step aside so that another can pass (a cycle of
    waits: each waits where the other must pass): along each of ``ways_m``, polylines ``(N, 3)``
    from the waypoint through water known to be clear (the track it came by, reversed; the path
    it is to fly next), to ``reach`` times ``clearance_m`` along it (and no further than the
    polyline goes); each a :class:`Piece` from the waypoint, timed at ``speed_mps``. Nearest
    first, so the least detour is tried first."""
    legs: list[tuple[float, Piece]] = []
    for way in ways_m:
        way = np.asarray(way, dtype=float).reshape(-1, 3)
        if len(way) < 2:
            continue
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(way, axis=0), axis=1))])
        for k in reach:
            far = k * clearance_m
            if far > along[-1]:
                break
            cut = int(np.searchsorted(along, far)) + 1
            legs.append((far, Piece(way[:cut].copy(), along[:cut] / speed_mps)))
    return [leg for _, leg in sorted(legs, key=lambda pair: pair[0])]


def margins_for(scenario: Scenario, problem: RouteProblem, fleet: list[FleetVehicle]) -> Margins | None:
    """How ``scenario``'s fleet keeps apart (``None`` without ``fleet.deconflict``): the
    separation plus :data:`SAMPLE_STEP_M`, the timing margins, the starts and goals exempt."""
    f = scenario.fleet
    if not f.deconflict:
        return None
    ends = np.array([problem.nodes_m[n] for v in fleet for n in (v.start, v.goal)], dtype=float)
    return Margins(f.separation_m + SAMPLE_STEP_M, f.timing_margin, f.timing_margin_s, ends, f.separation_m)
