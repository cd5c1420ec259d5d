"""A fleet's vehicle (issue 15): it holds at a waypoint for as long as the coordinator says,
publishing its states there; it asks for another way when a hold would make it late, or when its
way is blocked by a vehicle that waits for it."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from test_mission import (
    Events,
    FakePlanners,
    FixedCpu,
    done,
    grid_nodes,
    open_water,
    quickest_route,
    small,
    straight_path,
)

from auv_mission.inprocess import fly_fleet_in_process
from auv_mission.services.vehicle.mission import Cleared, Leg, Mission


@dataclass
class FakeFleet:
    """A ``FleetLink`` whose clearances come from a list: ``("hold", seconds)``, ``("blocked",)``,
    ``("aside", seconds, way (N, 3))`` (hold that long, stepping aside along the way at 1 m/s)
    or nothing (set off at once); it keeps what it was asked and the tracks reported."""

    answers: list[tuple[Any, ...]] = field(default_factory=list)
    asked: list[tuple[int, int, float, float]] = field(default_factory=list)
    reported: list[Leg] = field(default_factory=list)
    over: bool = False

    def begin(self) -> None:
        pass

    def at_waypoint(self, node: int, time_left_s: float, route: list[int]) -> list[int]:
        return route

    def flying(self, u: int, v: int, edge_time_s: float) -> bool:
        return True

    def edge_done(self, u: int, v: int) -> None:
        pass

    def finished(self) -> None:
        self.over = True

    def clearance(
        self, u: int, v: int, ready_s: float, piece: Leg, flown: Leg | None, latest_s: float
    ) -> Cleared:
        points, offsets = piece
        assert len(points) == len(offsets)
        assert offsets[0] == 0.0
        assert np.all(np.diff(offsets) >= 0.0)
        self.asked.append((u, v, ready_s, latest_s))
        if flown is not None:
            self.reported.append(flown)
        answer = self.answers.pop(0) if self.answers else ()
        if answer and answer[0] == "aside":
            way = np.asarray(answer[2], dtype=float)
            along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(way, axis=0), axis=1))])
            return ready_s + answer[1], [], (way, ready_s + along)
        if answer and answer[0] == "blocked":
            return np.inf, ["auv9"], None
        if answer and answer[0] == "hold":
            return ready_s + answer[1], [], None
        return ready_s, [], None


def mission(budget_s: float, fleet: FakeFleet) -> tuple[Mission, Events, list[tuple[float, Any]]]:
    """A 3 x 3 grid of waypoints 600 m apart, from corner 0 to corner 8."""
    nodes, edges = grid_nodes(3, 600.0)
    setup = open_water(nodes, edges, 0, 8, budget_s)
    planners = FakePlanners(lambda r: done(quickest_route(r)), lambda r: done(straight_path(r)))
    events, states = Events(), []
    m = Mission(setup, planners, emit=events, fleet=fleet)
    m.state = lambda t, p, e, r: states.append((t, p.copy()))
    return m, events, states


def test_a_held_vehicle_waits_at_its_waypoint_and_goes_on() -> None:
    fleet = FakeFleet([("hold", 120.0)])
    m, events, states = mission(7200.0, fleet)
    summary = m.run()
    assert summary["success"]
    assert summary["held_s"] == 120.0
    assert events.of("hold")[0]["held_s"] == 120.0
    first = summary["edges"][0]
    assert first["start_s"] >= 120.0  # the edge starts after the hold
    waiting = [p for t, p in states if t <= 120.0]
    assert waiting
    assert all(np.allclose(p, states[0][1]) for p in waiting)  # at the start all along
    assert fleet.over


def test_a_vehicle_told_to_step_aside_goes_out_holds_and_comes_back_by_its_departure() -> None:
    fleet = FakeFleet()
    m, events, states = mission(7200.0, fleet)
    start = m.setup.problem.nodes_m[m.setup.problem.start]
    way = start + np.array([[0.0, 0.0, 0.0], [0.0, -60.0, 0.0], [0.0, -120.0, 0.0]])
    fleet.answers = [("aside", 600.0, way)]
    summary = m.run()
    assert summary["success"]
    assert events.of("aside")[0]["to_m"] == [round(float(x), 2) for x in way[-1]]
    assert summary["held_s"] == 600.0
    held = {round(t): p for t, p in states if t <= 600.0}
    np.testing.assert_allclose(held[60], start + np.array([0.0, -60.0, 0.0]), atol=1e-6)  # on the way out
    np.testing.assert_allclose(held[300], way[-1], atol=1e-6)  # aside
    np.testing.assert_allclose(held[540], start + np.array([0.0, -60.0, 0.0]), atol=1e-6)  # on the way back
    np.testing.assert_allclose(held[600], start, atol=1e-6)  # back at its departure
    assert summary["edges"][0]["start_s"] >= 600.0
    back_m, back_s = fleet.reported[0]  # the next waypoint's report: the way back, then the flight
    np.testing.assert_allclose(back_m[0], way[-1])
    np.testing.assert_allclose(back_s[:3], [480.0, 540.0, 600.0])


def test_a_hold_that_would_make_it_late_asks_for_another_route_first() -> None:
    """1200 s of quickest route in a 1500 s budget: a 600 s hold leaves no route that fits, so
    after asking (a ``held`` route: none) the vehicle holds and arrives late."""
    fleet = FakeFleet([("hold", 600.0), ("hold", 600.0)])  # asked again: the same answer
    m, events, _ = mission(1500.0, fleet)
    summary = m.run()
    assert events.of("hold-too-long")
    assert fleet.asked[0][3] < fleet.asked[0][2] + 600.0  # it said how long it could wait
    held = [r for r in m.routes if r["reason"] == "held"]
    assert len(held) == 1
    assert held[0]["nodes"] == []
    assert fleet.asked[1][3] == np.inf  # then it takes the hold, however long
    assert summary["outcome"] == "late"


def test_a_blocked_way_is_left_out_of_the_next_route() -> None:
    fleet = FakeFleet([("blocked",)])
    m, events, _ = mission(7200.0, fleet)
    summary = m.run()
    assert summary["success"]
    blocked = events.of("blocked")[0]["edge"]
    assert blocked == [fleet.asked[0][0], fleet.asked[0][1]]
    assert (summary["edges"][0]["u"], summary["edges"][0]["v"]) != tuple(blocked)  # another way
    assert any(r["reason"] == "blocked" for r in m.routes)


def test_with_the_cpu_fixed_a_fleet_mission_repeats_exactly() -> None:
    """Departures are decided in mission-time order whatever the threads do, so with the measured
    CPU charges fixed the same seed flies the same fleet mission (states, holds, tasks)."""
    base = small()
    scenario = dataclasses.replace(base, seed=8, fleet=dataclasses.replace(base.fleet, count=3))
    runs = [fly_fleet_in_process(scenario, wrap=FixedCpu) for _ in range(2)]
    for out in runs:
        for summary in out["vehicles"].values():
            summary.pop("wall_s", None)
    assert runs[0] == runs[1]
    assert runs[0]["separation"]["losses"] == 0
