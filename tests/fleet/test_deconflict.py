"""Deconfliction (pure): forbidden departure delays, the least clear one, and the coordinator's
order of decisions."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from test_coordinator import grid_problem

from auv_mission.common.route_problem import FleetVehicle
from auv_mission.common.scenario import Scenario
from auv_mission.inprocess import planner_for
from auv_mission.services.fleet.coordinator import Coordinator, Hold
from auv_mission.services.fleet.deconflict import Forbidden, Margins, Occupancy, Piece, forbidden, least_delay

EXACT = Margins(clearance_m=50.0, relative=0.0, absolute_s=0.0)


def line(a: list[float], b: list[float], speed_mps: float = 2.0, step_m: float = 10.0) -> Piece:
    """A straight piece from ``a`` to ``b`` at ``speed_mps``, a point every ``step_m``."""
    a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = max(int(np.ceil(np.linalg.norm(b_ - a_) / step_m)), 1) + 1
    points = a_ + np.linspace(0.0, 1.0, n)[:, None] * (b_ - a_)
    return Piece(points, np.linspace(0.0, np.linalg.norm(b_ - a_) / speed_mps, n))


def intervals(lo: list[float], hi: list[float]) -> Forbidden:
    n = len(lo)
    return Forbidden(np.array(lo, float), np.array(hi, float), np.zeros(n, np.intp), np.zeros(n, bool))


def test_least_delay_is_the_first_gap_at_or_after_zero() -> None:
    assert least_delay(intervals([], [])) == 0.0
    assert least_delay(intervals([1.0], [5.0])) == 0.0  # 0 is before the interval
    assert least_delay(intervals([-2.0, 3.0], [4.0, 9.0])) == 9.0  # overlapping intervals merge
    assert least_delay(intervals([-2.0, 4.0], [4.0, 9.0])) == 4.0  # open: the point between is free
    assert least_delay(intervals([-2.0, 5.0], [4.0, 9.0])) == 4.0  # the gap between them
    assert least_delay(intervals([-np.inf], [np.inf])) == np.inf


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(0.1, 30)), max_size=12))
def test_least_delay_is_free_and_least(spans: list[tuple[float, float]]) -> None:
    lo = [a for a, _ in spans]
    hi = [a + w for a, w in spans]
    d = least_delay(intervals(lo, hi))
    inside = [a < d < b for a, b in zip(lo, hi, strict=True)]
    assert not any(inside)
    grid = list(np.linspace(0.0, d, 200, endpoint=False)) if d > 0.0 else []  # each smaller: forbidden
    assert all(any(a < g < b for a, b in zip(lo, hi, strict=True)) for g in grid)


def test_a_crossing_waits_until_the_other_has_passed() -> None:
    """Two vehicles cross at right angles at the middle: the second waits until the first has
    passed, and no sooner."""
    first = Occupancy.at(np.array([-500.0, 0.0, 0.0]))
    first.commit(line([-500, 0, 0], [500, 0, 0]), 0.0, EXACT)  # at the crossing at 250 s
    first.gone()
    second = line([0, -500, 0], [0, 500, 0])  # at the crossing 250 s after it sets off
    delay = least_delay(forbidden(second, 0.0, [first], EXACT))
    assert delay > 0.0
    # Cleared: never closer than the clearance at the same time.
    t = np.arange(0.0, 1000.0, 1.0)
    a = np.stack([np.interp(t, first.lo_s, first.points_m[:, i]) for i in range(3)], axis=1)
    b = np.stack([np.interp(t, second.offsets_s + delay, second.points_m[:, i]) for i in range(3)], axis=1)
    flying = (t >= delay) & (t <= delay + second.offsets_s[-1]) & (t <= first.lo_s[-1])
    assert np.linalg.norm(a - b, axis=1)[flying].min() >= 50.0 - 10.0  # within a sample's step
    # A little earlier is not clear.
    assert least_delay(forbidden(second, -1.0, [first], EXACT)) > 1.0


def test_a_vehicle_holding_on_the_way_blocks_for_ever() -> None:
    """A vehicle holding on the path (its next move unknown) forbids every late enough delay:
    none is left when the path reaches it at once."""
    holding = Occupancy.at(np.array([0.0, 0.0, 0.0]), since_s=0.0)
    through = line([-100, 0, 0], [100, 0, 0])
    assert least_delay(forbidden(through, 0.0, [holding], EXACT)) == np.inf
    gone = Occupancy.at(np.array([0.0, 0.0, 0.0]))
    gone.gone()
    assert least_delay(forbidden(through, 0.0, [gone], EXACT)) == 0.0


def test_exempt_points_are_left_out() -> None:
    holding = Occupancy.at(np.array([0.0, 0.0, 0.0]))
    through = line([-100, 0, 0], [100, 0, 0])
    exempt = Margins(50.0, 0.0, 0.0, np.array([[0.0, 0.0, 0.0]]), 120.0)
    assert least_delay(forbidden(through, 0.0, [holding], exempt)) == 0.0


def test_the_flown_track_replaces_the_plan() -> None:
    """Once flown, a piece is its track: the planned boxes with their margins give way."""
    margins = Margins(50.0, 0.5, 100.0)
    o = Occupancy.at(np.array([0.0, 0.0, 0.0]))
    piece = line([0, 0, 0], [1000, 0, 0])
    o.commit(piece, 0.0, margins)
    assert o.hi_s.max() > 800.0  # the plan: 500 s, with half of it and 100 s more
    times = piece.offsets_s * 0.9
    o.flown(piece.points_m, times)
    assert len(o.lo_s) == 1 + len(times)  # the hold before it, then the track
    np.testing.assert_allclose(o.hi_s.max(), times[-1])
    assert o.open_since_s == times[-1]


def decide(c: Coordinator, asks: dict[str, tuple[float, Piece]]) -> dict[str, float]:
    """Each vehicle asks; the departures decided (all of them once all have asked)."""
    out = {}
    for name, (ready, piece) in asks.items():
        c.request_clearance(name, ready, piece)
    for name in asks:
        d = c.decision(name)
        if d is not None:
            out[name] = d.depart_s
    return out


def crossing_fleet() -> Coordinator:
    problem = grid_problem()
    fleet = [FleetVehicle("auv1", 0, 3, 2400.0), FleetVehicle("auv2", 0, 3, 2400.0)]
    c = Coordinator(problem, fleet, planner_for(Scenario(seed=3)), EXACT)
    c.occupancy = {
        "auv1": Occupancy.at(np.array([-500.0, 0, 0])),
        "auv2": Occupancy.at(np.array([0, -500.0, 0])),
    }
    return c


def test_decisions_wait_until_every_vehicle_has_asked_and_go_in_time_order() -> None:
    c = crossing_fleet()
    east, north = line([-500, 0, 0], [500, 0, 0]), line([0, -500, 0], [0, 500, 0])
    c.request_clearance("auv2", 10.0, north)
    assert c.decision("auv2") is None  # auv1 may still ask for an earlier departure
    c.request_clearance("auv1", 20.0, east)
    first = c.decision("auv2")
    assert first is not None
    assert first.depart_s == 10.0
    assert c.decision("auv1") is None  # its turn comes when auv2 has asked again
    c.finished("auv2")
    second = c.decision("auv1")
    assert second is not None
    assert second.depart_s > 20.0


def test_the_order_does_not_depend_on_who_asks_first() -> None:
    east, north = line([-500, 0, 0], [500, 0, 0]), line([0, -500, 0], [0, 500, 0])
    one, two = crossing_fleet(), crossing_fleet()
    a = decide(one, {"auv1": (0.0, east), "auv2": (0.0, north)})
    b = decide(two, {"auv2": (0.0, north), "auv1": (0.0, east)})
    assert a == b == {"auv1": 0.0}  # a tie: by name


def test_a_departure_too_late_keeps_the_turn_until_asked_again() -> None:
    """A vehicle that cannot wait that long is answered but not committed; no other vehicle is
    decided until it asks again (here another way, clear at once)."""
    c = crossing_fleet()
    east, north = line([-500, 0, 0], [500, 0, 0]), line([0, -500, 0], [0, 500, 0])
    c.request_clearance("auv1", 0.0, east)
    c.request_clearance("auv2", 5.0, north, latest_s=6.0)
    assert c.decision("auv1").depart_s == 0.0  # type: ignore[union-attr]
    c.request_clearance("auv1", 600.0, line([500, 0, 0], [900, 0, 0]))  # auv1 is further on
    late = c.decision("auv2")
    assert late is not None
    assert late.depart_s > 6.0
    c.finished("auv1")
    assert c.decision("auv2") is None  # its turn kept, not decided again
    c.request_clearance("auv2", 5.0, line([0, -500, 0], [-400, -500, 0]))  # another way
    other = c.decision("auv2")
    assert other is not None
    assert other.depart_s == 5.0
    assert c.holds[-1] == Hold("auv2", 5.0, 5.0)


def test_a_head_on_swap_is_a_cycle_of_waits_one_vehicle_tries_another_way() -> None:
    """auv1 holds where auv2 must go and auv2 where auv1 must go: auv1 waits for auv2's move,
    auv2 (that may still change its route) is told its way is blocked, and another way is clear;
    without the choice (no latest departure) it goes, passing auv1's hold, and says so."""
    c = crossing_fleet()
    c.occupancy = {
        "auv1": Occupancy.at(np.array([-500.0, 0, 0])),
        "auv2": Occupancy.at(np.array([500.0, 0, 0])),
    }
    east, west = line([-500, 0, 0], [500, 0, 0]), line([500, 0, 0], [-500, 0, 0])
    c.request_clearance("auv1", 0.0, east, latest_s=100.0)
    c.request_clearance("auv2", 0.0, west, latest_s=100.0)
    assert c.decision("auv1") is None  # deferred behind auv2
    blocked = c.decision("auv2")
    assert blocked is not None
    assert blocked.depart_s == np.inf
    assert blocked.ignored == ("auv1",)
    c.request_clearance("auv2", 0.0, line([500, 0, 0], [500, 900, 0]))  # north instead
    north = c.decision("auv2")
    assert north is not None
    assert north.depart_s == 0.0
    forced = crossing_fleet()
    forced.occupancy = {
        "auv1": Occupancy.at(np.array([-500.0, 0, 0])),
        "auv2": Occupancy.at(np.array([500.0, 0, 0])),
    }
    forced.request_clearance("auv1", 0.0, east)
    forced.request_clearance("auv2", 0.0, west)
    goes = forced.decision("auv2")
    assert goes is not None
    assert np.isfinite(goes.depart_s)
    assert goes.ignored == ("auv1",)


def test_in_a_head_on_swap_one_vehicle_steps_aside_along_the_way_it_came() -> None:
    """auv1 came from the south to where auv2 must go, auv2 from the north to where auv1 must
    go, and neither can change its route: auv1 steps back south out of the way (auv2 passes no
    hold), and comes back after auv2 has passed; the two never come closer than 50 m."""
    c = crossing_fleet()
    c.margins = Margins(clearance_m=50.0 + 10.0, relative=0.0, absolute_s=0.0)  # + the sample step
    c.occupancy = {
        "auv1": Occupancy.at(np.array([-500.0, 0, 0])),
        "auv2": Occupancy.at(np.array([500.0, 0, 0])),
    }
    south = line([-500, -600, 0], [-500, 0, 0])
    north = line([500, 600, 0], [500, 0, 0])
    east, west = line([-500, 0, 0], [500, 0, 0]), line([500, 0, 0], [-500, 0, 0])
    c.request_clearance("auv1", 300.0, east, (south.points_m, south.offsets_s))
    c.request_clearance("auv2", 300.0, west, (north.points_m, north.offsets_s))
    assert c.decision("auv1") is None  # deferred behind auv2
    passes = c.decision("auv2")
    assert passes is not None
    assert passes.depart_s == 300.0
    assert passes.ignored == ()  # nobody's hold passed
    assert passes.aside is None
    c.finished("auv2")
    back = c.decision("auv1")
    assert back is not None
    assert back.aside is not None
    out_m, out_s = back.aside
    np.testing.assert_allclose(out_m[0], [-500, 0, 0])
    assert np.linalg.norm(out_m[-1] - [-500, 0, 0]) >= 120.0  # off the way auv2 comes
    assert out_m[-1][1] < 0.0  # back south, the way it came
    assert out_s[0] >= 300.0
    assert back.depart_s >= 300.0 + 1000.0 / 2.0  # auv2 has arrived first
    assert c.holds[-1].aside
    assert c.hold_totals()["aside"] == 1
    assert c.hold_totals()["unresolved"] == 0
    auv1 = np.vstack([out_m, out_m[::-1], east.points_m])
    auv1_s = np.concatenate([out_s, back.depart_s - (out_s[::-1] - out_s[0]), back.depart_s + east.offsets_s])
    grid = np.arange(300.0, 800.0, 1.0)  # until auv2 is at its goal (and out of the water)
    a = np.column_stack([np.interp(grid, auv1_s, auv1[:, k]) for k in range(3)])
    b = np.column_stack([np.interp(grid, 300.0 + west.offsets_s, west.points_m[:, k]) for k in range(3)])
    assert np.linalg.norm(a - b, axis=1).min() >= 50.0
