"""examples/straight_planner: a path planner written from the wire contract alone.

The example imports nothing from the project, so these tests check it against the project: its
pure functions on legs whose answer is known by hand, its reply decoded by the project's own
decoder (and priced by the project's own cost) for a request built as the vehicle builds it, and
the program itself as a process on a Zenoh router, beside the project's bus client.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import msgpack
import msgspec
import numpy as np
import pytest
from numpy.typing import NDArray
from support import until

from auv_mission.common.bus import QUERIES, Bus, BusOptions, key
from auv_mission.common.currents import LambField
from auv_mission.common.messages import TYPES, Message, decode, encode, unchecked
from auv_mission.common.path_problem import path_problem_from_dict
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.inprocess import InProcessPlanners, setup_of
from auv_mission.services.path_planner.cost import TERMS, WEIGHTS, PathEvaluator
from auv_mission.services.vehicle.mission import Mission
from auv_mission.services.vehicle.requests import MissionSetup
from auv_mission.services.world.model import build_world
from auv_mission.supervisor import free_endpoint

ROOT = Path(__file__).resolve().parents[2]
PROGRAM = ROOT / "examples" / "straight_planner" / "straight_planner.py"
SMALL = ROOT / "scenarios" / "small.toml"


def _load() -> ModuleType:
    """The example as a module, from its file (examples/ is not a package of the project)."""
    spec = importlib.util.spec_from_file_location("straight_planner", PROGRAM)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is made
    spec.loader.exec_module(module)
    return module


sp: Any = _load()

OPEN_WATER: dict[str, Any] = {
    "start": [100.0, 200.0, 10.0],
    "goal": [1100.0, 200.0, 10.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 1500.0], "y_m": [0.0, 1000.0], "z_m": [0.0, 100.0]},
}


def problem(**changes: Any) -> Any:
    return sp.read_problem({**OPEN_WATER, **changes})


def planned(**changes: Any) -> Any:
    return sp.plan(problem(**changes))


def ask(body: dict[str, Any], time_s: float | None = 7.5) -> Message:
    """The example's reply to a request built by the project, decoded by the project."""
    return decode(sp.answer(encode(Message("path.request", body, time_s))))


# -- the contract's constants are the project's ------------------------------------------------------
def test_the_example_speaks_the_projects_keys_versions_and_terms() -> None:
    assert key("*", "path_planner", "plan") == sp.PLAN_KEY
    assert QUERIES[("path_planner", "plan")] == (sp.REQUEST_TYPE, sp.REPLY_TYPE)
    for name, version in sp.VERSIONS.items():
        assert version == TYPES[name].VERSION, name
    assert set(TYPES[sp.REPLY_TYPE].__struct_fields__) == {
        "points",
        "time_s",
        "length_m",
        "violation",
        "violations",
        "safe",
        "feasible",
        "binding",
        "cpu_s",
        "reason",
        "alternatives",
    }
    assert tuple(TERMS) == sp.TERMS
    assert tuple(WEIGHTS) == sp.WEIGHTS


# -- the leg ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("length_m", [0.0, 3.0, 10.0, 10.000001, 99.99, 100.0, 1234.5])
def test_the_leg_is_sampled_at_most_10_m_apart_with_exact_ends(length_m: float) -> None:
    start = (12.5, -40.0, 30.0)
    d = np.array([0.6, 0.0, 0.8]) * length_m
    goal = (start[0] + d[0], start[1] + d[1], start[2] + d[2])
    points = sp.straight_leg(start, goal)
    assert len(points) == max(math.ceil(length_m / 10.0), 1) + 1
    assert points[0] == start
    assert points[-1] == goal
    steps = np.linalg.norm(np.diff(np.array(points), axis=0), axis=1)
    assert steps.max() <= 10.0 + 1e-9
    np.testing.assert_allclose(steps, length_m / (len(points) - 1), atol=1e-9)


def test_a_leg_in_still_water_takes_its_length_over_the_speed() -> None:
    result = planned()
    assert result.length_m == pytest.approx(1000.0)
    assert result.time_s == pytest.approx(1000.0 / 2.0)
    assert result.verdict.safe
    assert result.verdict.violation == 0.0
    assert result.verdict.reason == ""


@pytest.mark.parametrize(
    ("uniform", "ground_speed"),
    [
        ([0.5, 0.0], 0.5 + math.sqrt(0.25 - 0.25 + 4.0)),  # along the leg: 2.5 m/s
        ([-0.5, 0.0], -0.5 + math.sqrt(0.25 - 0.25 + 4.0)),  # against it: 1.5 m/s
        ([0.0, 1.0], math.sqrt(4.0 - 1.0)),  # across it: the vehicle crabs
        ([0.3, 0.4], 0.3 + math.sqrt(0.09 - 0.25 + 4.0)),
    ],
)
def test_a_uniform_current_changes_the_time_by_the_ground_speed_formula(
    uniform: list[float], ground_speed: float
) -> None:
    result = planned(currents={"uniform_mps": uniform})
    assert result.time_s == pytest.approx(1000.0 / ground_speed, rel=1e-12)
    assert result.verdict.violations["current"] == 0.0


def test_a_current_that_beats_the_vehicle_prices_the_leg_at_a_tenth_of_the_speed() -> None:
    result = planned(currents={"uniform_mps": [-3.0, 0.0]})
    assert result.time_s == pytest.approx(1000.0 / (0.1 * 2.0))
    assert result.verdict.violations["current"] == 1.0
    assert not result.verdict.safe
    assert "the current beats the vehicle on 100 of 100 pieces" in result.verdict.reason
    assert result.verdict.violation == pytest.approx(1e6)


def test_the_current_is_eq5_as_the_project_computes_it() -> None:
    vortices = [
        {"center": [400.0, 300.0], "radius_m": 250.0, "strength": 900.0},
        {"center": [900.0, 100.0], "radius_m": 120.0, "strength": -400.0},
    ]
    currents = sp.read_problem({**OPEN_WATER, "currents": {"lamb_vortices": vortices}}).currents
    field = LambField(
        np.array([v["center"] for v in vortices]),
        np.array([v["radius_m"] for v in vortices]),
        np.array([v["strength"] for v in vortices]),
    )
    for x, y in [(400.0, 300.0), (401.0, 300.0), (650.0, 20.0), (900.0, 220.0), (-3000.0, 5000.0)]:
        u, v = field.velocity(x, y)
        np.testing.assert_allclose(
            sp.current_at(currents, x, y), (float(u), float(v)), rtol=1e-12, atol=1e-15
        )
    # by hand at one point: counter-clockwise for a positive strength
    r2, im, l2 = 100.0**2, 900.0, 250.0**2
    speed = im / (2.0 * math.pi * r2) * (1.0 - math.exp(-r2 / l2)) * 100.0
    u, v = sp.current_at(sp.Currents((currents.vortices[0],)), 500.0, 300.0)
    assert (u, v) == pytest.approx((0.0, speed))


# -- safety ------------------------------------------------------------------------------------------------
def test_an_obstacle_across_the_leg_makes_it_unsafe_and_is_named() -> None:
    obstacles = [
        {"center": [600.0, 900.0, 10.0], "radius_m": 50.0},  # far off the leg
        {"center": [600.0, 210.0, 12.0], "radius_m": 40.0},  # across it
    ]
    result = planned(obstacles=obstacles)
    assert not result.verdict.safe
    assert result.verdict.reason == "violates obstacle: crosses obstacles[1]"
    inside = [p for p in result.points_m if math.dist(p, (600.0, 210.0, 12.0)) < 40.0]
    assert inside, "samples inside the obstacle"
    assert result.verdict.violations["obstacle"] > 0.0
    assert result.verdict.violation >= 1e6 * result.verdict.violations["obstacle"]
    assert planned(obstacles=obstacles[:1]).verdict.safe


def test_an_obstacle_the_track_could_slip_into_between_samples_is_unsafe_too() -> None:
    """The project's measure: within r + half a step of a sample (here 5 m) is a violation."""
    result = planned(obstacles=[{"center": [605.0, 200.0 + 33.0, 10.0], "radius_m": 30.0}])
    assert not result.verdict.safe
    assert (
        result.verdict.reason == "violates obstacle: passes within half a sample step (5.0 m) of obstacles[0]"
    )
    assert planned(obstacles=[{"center": [605.0, 236.0, 10.0], "radius_m": 30.0}]).verdict.safe


def test_a_blocked_map_cell_on_the_leg_makes_it_unsafe() -> None:
    blocked = [[0] * 10 for _ in range(5)]  # 100 m cells from (0, 0), row 0 at the south
    result = planned(map={"origin_m": [0.0, 0.0], "cell_m": 100.0, "blocked": blocked})
    assert result.verdict.safe
    blocked[2][7] = 1  # x 700-800, y 200-300: the leg runs along y = 200
    result = planned(map={"origin_m": [0.0, 0.0], "cell_m": 100.0, "blocked": blocked})
    assert not result.verdict.safe
    assert result.verdict.reason == "violates land: crosses the map's blocked cells"
    inner = result.points_m[1:-1]  # the ends are the waypoints, checked on input
    assert result.verdict.violations["land"] == pytest.approx(10 / len(inner))  # x = 700, ..., 790
    blocked[2][7], blocked[1][7] = 0, 1  # y 100-200: the leg runs on the cell's edge, not in it
    assert planned(map={"origin_m": [0.0, 0.0], "cell_m": 100.0, "blocked": blocked}).verdict.safe


def test_land_polygons_are_tested_exactly() -> None:
    island = [[405.0, 100.0], [495.0, 100.0], [495.0, 300.0], [405.0, 300.0]]
    away = [[0.0, 800.0], [50.0, 800.0], [50.0, 900.0]]
    result = planned(land=[away, island])
    assert not result.verdict.safe
    assert result.verdict.reason == "violates land: crosses land[1]"
    assert result.verdict.violations["land"] == pytest.approx(9 / 99)  # x = 410, ..., 490 of 99 inner
    assert planned(land=[away]).verdict.safe


def test_several_broken_terms_are_all_named() -> None:
    result = planned(
        currents={"uniform_mps": [0.0, 1.9]},  # across the leg: the vehicle crabs, sway over 0.5 m/s
        obstacles=[{"center": [600.0, 200.0, 10.0], "radius_m": 20.0}],
    )
    assert result.verdict.reason == "violates sway, obstacle: crosses obstacles[0]"
    # The vehicle heads into the current along w = s T - c, s = sqrt(V^2 - c^2): the ground
    # velocity's body y component is -c s / V, past v_min = -0.5 m/s.
    sway = -1.9 * math.sqrt(2.0**2 - 1.9**2) / 2.0
    assert result.verdict.violations["sway"] == pytest.approx(-0.5 - sway)
    assert result.verdict.violation == pytest.approx(
        1e4 * result.verdict.violations["sway"] + 1e6 * result.verdict.violations["obstacle"]
    )


def test_the_polygon_index_is_the_even_odd_rule() -> None:
    rng = np.random.default_rng(5)
    angles = np.sort(rng.uniform(0.0, 2.0 * math.pi, 300))
    radii = rng.uniform(20.0, 100.0, 300)  # a ragged, concave ring
    ring = [(float(r * math.cos(a)), float(r * math.sin(a))) for a, r in zip(angles, radii, strict=True)]
    index = sp.PolygonIndex(ring)
    for x, y in rng.uniform(-110.0, 110.0, (2000, 2)):
        assert index.contains(float(x), float(y)) == sp.in_polygon(float(x), float(y), ring)
    assert sp.in_polygon(0.5, 0.5, [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
    assert not sp.in_polygon(1.5, 0.5, [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])


# -- the messages ---------------------------------------------------------------------------------------
def test_the_reply_carries_the_requests_id_and_time_and_an_f8_array() -> None:
    sent = Message("path.request", {"problem": OPEN_WATER, "planner": "firefly", "alternatives": 3}, 42.0)
    reply = decode(sp.answer(encode(sent)), ("path.reply",))
    assert (reply.id, reply.time_s) == (sent.id, 42.0)
    points = reply.body["points"]
    assert points.dtype == np.float64
    assert points.shape == (101, 3)
    raw = msgpack.unpackb(sp.answer(encode(sent)), raw=False)["body"]["points"]["__ndarray__"]
    assert raw[0] == "f8"
    assert raw[1] == [101, 3]
    assert raw[2][:8] == np.float64(100.0).astype("<f8").tobytes()
    assert reply.body["alternatives"] == []
    assert reply.body["violations"] == dict.fromkeys(TERMS, 0.0)
    assert reply.body["cpu_s"] >= 0.0


def test_arrays_in_the_request_are_read_too() -> None:
    """The project's encoder turns numpy arrays into ``__ndarray__`` maps; the example reads them."""
    start, goal = np.array(OPEN_WATER["start"]), np.array([1100, 200, 10])  # f8 and i8 arrays
    body = {"problem": {**OPEN_WATER, "start": start, "goal": goal}}
    reply = ask(body)
    assert reply.type == "path.reply", reply.body
    np.testing.assert_array_equal(reply.body["points"][[0, -1]], [OPEN_WATER["start"], [1100.0, 200.0, 10.0]])


MANY = [{"center": [0.0, 0.0, 0.0], "radius_m": 1.0}] * 600
WIDE = {"x_m": [-10.0, 2e12], "y_m": [0.0, 1000.0], "z_m": [0.0, 100.0]}
SQUARE = [[50.0, 150.0], [150.0, 150.0], [150.0, 250.0], [50.0, 250.0]]  # round the start
BAD: list[tuple[bytes | dict[str, Any], str, object]] = [
    (b"\x00garbage", "payload", None),
    (b"", "payload", None),
    (msgpack.packb([1, 2, 3]), "payload", [1, 2, 3]),
    (msgpack.packb({"type": "route.request", "version": 1, "body": {}}), "type", "route.request"),
    (msgpack.packb({"type": "path.request", "version": 99, "body": {}}), "version", 99),
    (msgpack.packb({"type": "path.request", "version": 2, "time_s": "now", "body": {}}), "time_s", "now"),
    (msgpack.packb({"type": "path.request", "version": 2, "body": []}), "body", []),
    (msgpack.packb({"type": "path.request", "version": 2, "body": {}}), "body.problem", None),
    ({"problem": []}, "body.problem", []),
    ({"problem": {**OPEN_WATER, "start": None}}, "body.problem.start", None),
    ({"problem": {k: v for k, v in OPEN_WATER.items() if k != "goal"}}, "body.problem.goal", None),
    ({"problem": {**OPEN_WATER, "start": [1.0, 2.0]}}, "body.problem.start", [1.0, 2.0]),
    ({"problem": {**OPEN_WATER, "goal": [1.0, math.inf, 2.0]}}, "body.problem.goal[1]", math.inf),
    ({"problem": {**OPEN_WATER, "start": [1.0, "x", 2.0]}}, "body.problem.start[1]", "x"),
    ({"problem": {**OPEN_WATER, "speed_mps": 0.0}}, "body.problem.speed_mps", 0.0),
    ({"problem": {**OPEN_WATER, "speed_mps": True}}, "body.problem.speed_mps", True),
    ({"problem": {**OPEN_WATER, "speed_mps": math.nan}}, "body.problem.speed_mps", None),
    (
        {"problem": {**OPEN_WATER, "obstacles": [{"center": [1.0, 2.0, 3.0], "radius_m": -1.0}]}},
        "body.problem.obstacles[0].radius_m",
        -1.0,
    ),
    (
        {"problem": {**OPEN_WATER, "currents": {"lamb_vortices": [{"center": [0.0, 0.0], "radius_m": 5.0}]}}},
        "body.problem.currents.lamb_vortices[0].strength",
        None,
    ),
    ({"problem": {**OPEN_WATER, "land": [[[0.0, 0.0], [1.0, 1.0]]]}}, "body.problem.land[0]", None),
    (
        {"problem": {**OPEN_WATER, "map": {"origin_m": [0.0, 0.0], "cell_m": 10.0, "blocked": [[0, 2]]}}},
        "body.problem.map.blocked[0]",
        [0, 2],
    ),
    ({"problem": {**OPEN_WATER, "bounds": {"x_m": [5.0, 1.0]}}}, "body.problem.bounds.x_m", [5.0, 1.0]),
    ({"problem": {**OPEN_WATER, "bounds": {"y_m": [0.0, 1.0]}}}, "body.problem.bounds.x_m", [0.0, 0.0]),
    ({"problem": {k: v for k, v in OPEN_WATER.items() if k != "bounds"}}, "body.problem.bounds.x_m", None),
    ({"problem": {**OPEN_WATER, "goal": [1600.0, 200.0, 10.0]}}, "body.problem.goal", [1600.0, 200.0, 10.0]),
    ({"problem": {**OPEN_WATER, "start": [100.0, 200.0, 101.0]}}, "body.problem.start", None),
    ({"problem": {**OPEN_WATER, "land": [SQUARE]}}, "body.problem.start", [100.0, 200.0, 10.0]),
    (
        {"problem": {**OPEN_WATER, "obstacles": [{"center": [1090.0, 200.0, 10.0], "radius_m": 11.0}]}},
        "body.problem.goal",
        [1100.0, 200.0, 10.0],
    ),
    (
        {"problem": {**OPEN_WATER, "map": {"origin_m": [0.0, 0.0], "cell_m": 500.0, "blocked": [[1, 0, 0]]}}},
        "body.problem.start",
        None,
    ),
    (
        {"problem": {**OPEN_WATER, "map": {"origin_m": [0.0, 0.0], "cell_m": 5.0, "blocked": [[0, 1], [0]]}}},
        "body.problem.map.blocked[1]",
        1,
    ),
    ({"problem": {**OPEN_WATER, "colour": "blue"}}, "body.problem.colour", "blue"),
    ({"problem": {**OPEN_WATER, "bounds": {**OPEN_WATER["bounds"], "t_s": 1}}}, "body.problem.bounds.t_s", 1),
    (
        {"problem": {**OPEN_WATER, "limits": {"theta_max_deg": 20.0}}},
        "body.problem.limits.theta_max_deg",
        20.0,
    ),
    ({"problem": {**OPEN_WATER, "limits": {"speed_mps": 2.0}}}, "body.problem.limits.speed_mps", 2.0),
    ({"problem": {**OPEN_WATER, "limits": {"theta_max_rad": 2.0}}}, "body.problem.limits.theta_max_rad", 2.0),
    ({"problem": {**OPEN_WATER, "limits": {"z_max_m": 0.0}}}, "body.problem.limits.z_max_m", 0.0),
    ({"problem": {**OPEN_WATER, "cell_m": -1}}, "body.problem.cell_m", -1),
    ({"problem": OPEN_WATER, "planner": 5}, "body.planner", 5),
    ({"problem": OPEN_WATER, "seed": -1}, "body.seed", -1),
    ({"problem": OPEN_WATER, "seed": 1.5}, "body.seed", 1.5),
    ({"problem": OPEN_WATER, "alternatives": -2}, "body.alternatives", -2),
    ({"problem": OPEN_WATER, "config": []}, "body.config", []),
    (
        {"problem": {**OPEN_WATER, "bounds": WIDE, "goal": [1e12, 0.0, 0.0]}},  # 1e11 samples
        "body.problem.goal",
        [1e12, 0.0, 0.0],
    ),
    (
        {
            "problem": {**OPEN_WATER, "bounds": WIDE, "goal": [9e5, 0.0, 0.0], "obstacles": MANY}
        },  # too much work
        "body.problem",
        None,
    ),
]


@pytest.mark.parametrize(("request_", "field", "value"), BAD)
def test_a_bad_request_is_an_error_reply_naming_the_field_and_the_service_goes_on(
    request_: bytes | dict[str, Any], field: str, value: object
) -> None:
    # What a faulty sender could put on the bus: not checked against the project's types.
    sent = unchecked("path.request", request_, 3.0, "bad-1") if isinstance(request_, dict) else None
    reply = decode(sp.answer(sent if sent is not None else request_), ("error",))
    assert reply.body["field"] == field, reply.body
    assert reply.body["error"].startswith(f"{field} = ")
    if value is not None:
        assert reply.body["value"] == value
    if sent is not None:
        assert reply.id == "bad-1"
    assert ask({"problem": OPEN_WATER}).type == "path.reply"


def test_version_1_of_the_request_is_refused() -> None:
    """Version 1 carried the limits' angles in degrees; the project's decoder refuses it too."""
    envelope = {"type": "path.request", "version": 1, "id": "x", "body": {"problem": OPEN_WATER}}
    reply = decode(sp.answer(msgpack.packb(envelope)), ("error",))
    assert (reply.body["field"], reply.body["value"], reply.id) == ("version", 1, "")


# -- the decisive one: a real request, the project's decoder and cost ------------------------------------
Leg = tuple[NDArray[np.float64], NDArray[np.float64]]


def across_land(setup: MissionSetup, depth_m: float = 40.0) -> Leg:
    """A north-south leg between two cells of open water with non-navigable cells between them
    (small.toml's coast bulges out to sea mid-map). Both ends have only navigable neighbours, so
    the project's planner takes them as well."""
    nav = setup.navigable
    assert nav is not None
    rows, cols = nav.shape
    open_water = np.zeros_like(nav)
    open_water[1:-1, 1:-1] = True
    for dr, dc in itertools.product((-1, 0, 1), repeat=2):
        open_water[1:-1, 1:-1] &= nav[1 + dr : rows - 1 + dr, 1 + dc : cols - 1 + dc]
    for col in range(1, cols - 1):
        wet = np.flatnonzero(open_water[:, col])
        for r0, r1 in itertools.pairwise(wet):
            if r1 - r0 > 2 and not nav[r0:r1, col].all():
                x = (col + 0.5) * setup.cell_m
                y0, y1 = ((r + 0.5) * setup.cell_m for r in (r0, r1))
                return np.array([x, y0, depth_m]), np.array([x, y1, depth_m])
    raise AssertionError("no leg across land in the scenario")


def test_a_request_built_as_the_vehicle_builds_it_round_trips_through_the_projects_decoder() -> None:
    world = build_world(load_scenario(SMALL))
    mission = Mission(setup_of(world), InProcessPlanners(world))
    nodes, edges = mission.setup.problem.nodes_m, mission.setup.problem.edges
    legs = [(nodes[u], nodes[v]) for u, v in edges[:: max(len(edges) // 4, 1)]]
    legs.append(across_land(mission.setup))  # off the graph, from open water to open water
    for start, goal in legs:
        asked = mission.path_request(np.asarray(start), np.asarray(goal), 120.0)
        body = msgspec.structs.replace(asked, planner="grid")  # whatever it names: the straight leg
        sent = Message("path.request", body, 120.0)
        reply = decode(sp.answer(encode(sent)), ("path.reply",))
        assert (reply.id, reply.time_s) == (sent.id, 120.0)
        points = reply.body["points"]
        length = float(np.linalg.norm(goal - start))
        assert points.shape == (max(math.ceil(length / 10.0), 1) + 1, 3)
        np.testing.assert_array_equal(points[0], start)
        np.testing.assert_array_equal(points[-1], goal)
        steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        assert steps.max() <= 10.0 + 1e-9
        assert reply.body["length_m"] == pytest.approx(length, rel=1e-12)
        # Priced by the project's own cost, the same points take the same time and break the same
        # limits (land aside: the project rasterises the polygons, the example tests them exactly).
        costs = PathEvaluator(path_problem_from_dict(body["problem"])).evaluate(points[np.newaxis])
        assert reply.body["time_s"] == pytest.approx(float(costs.time_s[0]), rel=1e-9)
        assert reply.body["time_s"] != pytest.approx(length / 2.0, rel=1e-6)  # the current counts
        for term, value in zip(TERMS, costs.violations[0], strict=True):
            if term != "land":
                expected = pytest.approx(float(value), rel=1e-9, abs=1e-12)
                assert reply.body["violations"][term] == expected, term
        assert reply.body["safe"] == bool(costs.safe[0])
        assert (reply.body["violation"] == 0.0) == (float(costs.violation[0]) == 0.0)
    assert not reply.body["safe"]  # the last leg, across land
    assert "land" in reply.body["reason"] or "blocked" in reply.body["reason"]


# -- the program on a bus ---------------------------------------------------------------------------------
HANG_S = 60.0
"""Bounds a wait for a condition: only a hang takes this long."""


@pytest.mark.system
def test_the_program_serves_on_a_router_and_stops_cleanly_on_sigterm() -> None:
    endpoint = free_endpoint()
    seen: list[str] = []
    with Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))) as router:
        process = subprocess.Popen(
            [sys.executable, str(PROGRAM), "--connect", endpoint],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        try:
            with Bus(BusOptions(connect=(endpoint,))) as client:
                copies = threading.Event()

                def on_copy(key_expr: str, payload: bytes) -> None:
                    seen.append(key_expr)
                    if key_expr.endswith("/reply"):
                        copies.set()

                client.subscribe("auv/**", on_copy)
                router.wait_for({"path_planner"}, timeout_s=HANG_S)
                tokens = router.session.liveliness().get("auv/@alive/path_planner/*", timeout=HANG_S)
                names = {str(r.ok.key_expr) for r in tokens if r.ok is not None}
                assert names == {f"auv/@alive/path_planner/straight-{process.pid}"}

                plan_key = key("auv7", "path_planner", "plan")
                sent = Message("path.request", {"problem": OPEN_WATER}, 5.0)
                reply = client.query(plan_key, sent, timeout_s=HANG_S, expect=("path.reply",))
                assert (reply.id, reply.time_s) == (sent.id, 5.0)
                assert reply.body["time_s"] == pytest.approx(500.0)
                assert reply.body["points"].shape == (101, 3)
                # A publisher's first puts are dropped while its session does not yet know who
                # listens (the router answers its interest a while after it is declared): the copies
                # of a later request and reply arrive once it knows, so ask again until they do.
                wanted = {f"{plan_key}/request", f"{plan_key}/reply"}
                deadline = time.monotonic() + HANG_S
                while not (copies.wait(0.5) and wanted <= set(seen)):
                    assert time.monotonic() < deadline, f"no copies of the request and reply: {seen}"
                    copies.clear()
                    client.query(plan_key, sent, timeout_s=HANG_S, expect=("path.reply",))
                assert f"{plan_key}/request" in seen
                assert f"{plan_key}/reply" in seen

                answers = list(client.session.get(plan_key, payload=b"\x00garbage", timeout=HANG_S))
                assert len(answers) == 1
                assert answers[0].ok is not None
                error = decode(answers[0].ok.payload.to_bytes(), ("error",))
                assert error.body["field"] == "payload"
                again = client.query(plan_key, sent, timeout_s=HANG_S, expect=("path.reply",))
                assert again.body["safe"]

            process.send_signal(signal.SIGTERM)
            assert process.wait(timeout=HANG_S) == 0, process.stderr.read() if process.stderr else ""
            # its token went with it
            until(lambda: "path_planner" not in router.alive(timeout_s=HANG_S), "the token gone")
        finally:
            if process.poll() is None:
                process.kill()
                process.wait(timeout=HANG_S)
            _, err = process.communicate()
    assert b"Traceback" not in err, err.decode(errors="replace")


@pytest.mark.system
def test_the_program_stops_cleanly_while_it_still_waits_for_the_router() -> None:
    """Where the router should be, a socket that accepts each connection and closes it: the
    program is waiting for the router (its signal handlers set, its session being opened) once it
    has tried twice, the second time after the first failed."""
    endpoint = free_endpoint()
    host, port = endpoint.removeprefix("tcp/").rsplit(":", 1)
    with socket.create_server((host, int(port))) as nobody:
        nobody.settimeout(HANG_S)
        process = subprocess.Popen(
            [sys.executable, str(PROGRAM), "--connect", endpoint],  # no router listens there
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        try:
            for _ in range(2):
                attempt, _ = nobody.accept()
                attempt.close()
            assert process.poll() is None, "it waits for the router"
            process.send_signal(signal.SIGINT)
            assert process.wait(timeout=HANG_S) == 0
        finally:
            if process.poll() is None:
                process.kill()
            _, err = process.communicate(timeout=HANG_S)
    assert b"Traceback" not in err, err.decode(errors="replace")


# -- feasibility ----------------------------------------------------------------------------------------
def test_a_leg_within_every_limit_is_feasible_and_names_no_binding_limit() -> None:
    assert planned().binding == []
    reply = ask({"problem": OPEN_WATER})
    assert reply.body["feasible"] is True
    assert reply.body["binding"] == []


def test_a_cross_current_over_the_sway_limit_is_infeasible_and_says_where() -> None:
    """0.8 m/s across the leg at 2 m/s through the water: the vehicle crabs by asin(0.4), and the
    current on its body's side axis, 0.8 cos(asin(0.4)) m/s, breaks the 0.5 m/s sway limit."""
    body = {"problem": {**OPEN_WATER, "currents": {"uniform_mps": [0.0, 0.8]}}}
    reply = ask(body)
    assert reply.body["safe"] is True
    assert reply.body["feasible"] is False
    (sway,) = [b for b in reply.body["binding"] if b.limit == "sway"]
    assert abs(sway.value) == pytest.approx(0.8 * math.sqrt(1.0 - 0.4**2), rel=1e-9)
    assert sway.bound in (-0.5, 0.5)
    assert 100.0 < sway.at_m[0] < 1100.0


def test_an_obstacle_and_land_on_the_leg_are_placed_where_they_are() -> None:
    obstacles = [{"center": [600.0, 200.0, 10.0], "radius_m": 50.0}]
    land = [[[785.0, 150.0], [835.0, 150.0], [835.0, 250.0], [785.0, 250.0]]]
    result = planned(obstacles=obstacles, land=land)
    found = {b["limit"]: b for b in result.binding}
    assert found["obstacle"]["at_m"] == [600.0, 200.0, 10.0]
    assert found["obstacle"]["value"] == 0.0
    assert found["obstacle"]["bound"] == pytest.approx(55.0)
    assert found["land"]["at_m"] == [790.0, 200.0, 10.0]
    assert found["land"]["value"] == 5  # 790, 800, ..., 830
    assert all(b["broken"] for b in result.binding)
