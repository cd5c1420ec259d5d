"""The mission logic of section 4.3 and Fig. 8 (services/vehicle/mission.py), run in-process.

The planners are either the real ones (:class:`auv_mission.inprocess.InProcessPlanners`) or fakes
that answer at once: a straight leg for every path, the quickest route for every route request,
a planner that fails. Worlds are ``scenarios/small.toml`` or a few waypoints in open water.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import msgspec
import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from auv_mission.common.currents import LambField
from auv_mission.common.expected_times import straight_leg_times_s, travel_through_current_s
from auv_mission.common.messages import (
    LimitBinding,
    PathReply,
    PathRequest,
    RouteReply,
    RouteRequest,
    SonarContacts,
)
from auv_mission.common.path_problem import currents_from_dict, path_problem_from_dict
from auv_mission.common.route_problem import RouteProblem, route_problem_from_dict
from auv_mission.common.scenario import Scenario
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.inprocess import InProcessPlanners, fly_in_process, setup_of
from auv_mission.services.vehicle.flight import Terrain
from auv_mission.services.vehicle.mission import Mission
from auv_mission.services.vehicle.requests import MissionSetup
from auv_mission.services.world.model import World, build_world

SMALL = Path(__file__).resolve().parents[2] / "scenarios" / "small.toml"
SPEED = 2.0

Reply = dict[str, Any]
"""A summary (or one of its records): a plain mapping."""
Event = tuple[str, float, dict[str, Any]]
T = TypeVar("T")


# -- fakes -------------------------------------------------------------------------------------
def done(value: T) -> Future[T]:
    future: Future[T] = Future()
    future.set_result(value)
    return future


def failed(message: str) -> Future[Any]:
    future: Future[Any] = Future()
    future.set_exception(RuntimeError(message))
    return future


def no_contacts(position_m: list[float], time_s: float) -> SonarContacts:
    return SonarContacts(ids=np.zeros(0, np.int64), centers_m=np.zeros((0, 3)), radii_m=np.zeros(0))


def straight_path(request: PathRequest, cpu_s: float = 0.0, time_factor: float = 1.0) -> PathReply:
    """A path reply: the straight leg sampled 10 m apart, its still-water time times ``time_factor``."""
    problem = request.problem
    a, b = np.asarray(problem["start"], dtype=float), np.asarray(problem["goal"], dtype=float)
    length = float(np.linalg.norm(b - a))
    return PathReply(
        points=np.linspace(a, b, max(int(np.ceil(length / 10.0)) + 1, 2)),
        time_s=time_factor * length / float(problem["speed_mps"]),
        length_m=length,
        violation=0.0,
        violations={},
        safe=True,
        feasible=True,
        binding=[],
        cpu_s=cpu_s,
        reason="",
        alternatives=[],
    )


def over_sway(request: PathRequest) -> PathReply:
    """The straight leg, but breaking the sway limit by a little: within no limit (feasible false)."""
    reply = straight_path(request)
    middle = [float(x) for x in reply.points[len(reply.points) // 2]]
    return msgspec.structs.replace(
        reply,
        violation=1e4 * 0.003,
        violations={"sway": 0.003},
        feasible=False,
        binding=[LimitBinding(limit="sway", at_m=middle, value=0.52, bound=0.5, broken=True)],
        reason="violates sway",
    )


def best_route(request: RouteRequest) -> Future[RouteReply]:
    """A route reply: the simple path of most weight within the budget (all of them tried)."""
    problem = route_problem_from_dict(request.problem)
    graph = free_graph(problem, problem.times_s)
    best: list[int] = []
    if problem.start in graph and problem.goal in graph:
        fits = [
            r
            for r in nx.all_simple_paths(graph, problem.start, problem.goal)
            if nx.path_weight(graph, r, "time") <= problem.time_budget_s
        ]
        weight = {
            (min(u, v), max(u, v)): float(w)
            for (u, v), w in zip(problem.edges.tolist(), problem.weights, strict=True)
        }
        best = max(
            fits,
            key=lambda r: sum(weight[min(a, b), max(a, b)] for a, b in itertools.pairwise(r)),
            default=[],
        )
    return done(route_reply(problem, [int(n) for n in best], 0.0))


def route_reply(problem: RouteProblem, nodes: list[int], cpu_s: float) -> RouteReply:
    """A route reply for ``nodes`` (infeasible if empty or over the problem's budget)."""
    index = [_edge_index(problem, a, b) for a, b in itertools.pairwise(nodes)]
    times = [float(problem.times_s[e]) for e in index]
    feasible = bool(nodes) and sum(times) <= problem.time_budget_s
    return RouteReply(
        nodes=nodes if feasible else [],
        weight=float(sum(problem.weights[e] for e in index)),
        time_s=float(sum(times)),
        tasks=int(sum(problem.has_task[e] for e in index)),
        feasible=feasible,
        optimal=False,
        cpu_s=cpu_s,
        planner="fake",
        message="",
        edge_times_s=times,
    )


def _edge_index(problem: RouteProblem, u: int, v: int) -> int:
    e = problem.edges
    return int(np.flatnonzero(((e[:, 0] == u) & (e[:, 1] == v)) | ((e[:, 0] == v) & (e[:, 1] == u)))[0])


def free_graph(problem: RouteProblem, weight: NDArray[np.float64]) -> nx.Graph:
    """The problem's edges that are not excluded, weighted ``time`` by ``weight``."""
    graph = nx.Graph()
    for e, (u, v) in enumerate(problem.edges):
        if not problem.excluded[e]:
            graph.add_edge(int(u), int(v), time=float(weight[e]))
    return graph


def quickest_route(request: RouteRequest, cpu_s: float = 0.0) -> RouteReply:
    """A route reply: the quickest route (eq. 3 times) over the edges not excluded."""
    problem = route_problem_from_dict(request.problem)
    try:
        nodes = nx.shortest_path(free_graph(problem, problem.times_s), problem.start, problem.goal, "time")
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        nodes = []
    return route_reply(problem, [int(n) for n in nodes], cpu_s)


MAX_REQUESTS = 50
"""A fake planner stops answering after this many requests, so a mission that loops still ends."""


@dataclass
class FakePlanners:
    """The mission's ``Planners`` from three functions; remembers what it was asked."""

    route_fn: Callable[[RouteRequest], Future[RouteReply]]
    path_fn: Callable[[PathRequest], Future[PathReply]]
    sonar_fn: Callable[[list[float], float], SonarContacts] = no_contacts
    route_requests: list[RouteRequest] = field(default_factory=list)
    path_requests: list[PathRequest] = field(default_factory=list)

    def route(self, request: RouteRequest, time_s: float) -> Future[RouteReply]:
        self.route_requests.append(request)
        if len(self.route_requests) > MAX_REQUESTS:
            return failed("too many route requests")
        return self.route_fn(request)

    def path(self, request: PathRequest, time_s: float) -> Future[PathReply]:
        self.path_requests.append(request)
        if len(self.path_requests) > MAX_REQUESTS:
            return failed("too many path requests")
        return self.path_fn(request)

    def sonar(self, position_m: list[float], time_s: float) -> SonarContacts:
        return self.sonar_fn(position_m, time_s)


class FixedCpu:
    """The in-process planners, each reply reporting a fixed CPU time instead of the measured one."""

    def __init__(self, inner: InProcessPlanners, route_cpu_s: float = 0.25, path_cpu_s: float = 0.5) -> None:
        self.inner, self.route_cpu_s, self.path_cpu_s = inner, route_cpu_s, path_cpu_s

    def route(self, request: RouteRequest, time_s: float) -> Future[RouteReply]:
        reply = self.inner.route(request, time_s).result()
        return done(msgspec.structs.replace(reply, cpu_s=self.route_cpu_s))

    def path(self, request: PathRequest, time_s: float) -> Future[PathReply]:
        return done(msgspec.structs.replace(self.inner.path(request, time_s).result(), cpu_s=self.path_cpu_s))

    def sonar(self, position_m: list[float], time_s: float) -> SonarContacts:
        return self.inner.sonar(position_m, time_s)


class SlowPaths:
    """The in-process planners with every path's ``time_s`` inflated by ``factor``."""

    def __init__(self, inner: InProcessPlanners, factor: float) -> None:
        self.inner, self.factor, self.route_requests = inner, factor, 0

    def route(self, request: RouteRequest, time_s: float) -> Future[RouteReply]:
        self.route_requests += 1
        if self.route_requests > MAX_REQUESTS:
            return failed("too many route requests")
        return self.inner.route(request, time_s)

    def path(self, request: PathRequest, time_s: float) -> Future[PathReply]:
        reply = self.inner.path(request, time_s).result()
        return done(msgspec.structs.replace(reply, time_s=self.factor * reply.time_s))

    def sonar(self, position_m: list[float], time_s: float) -> SonarContacts:
        return self.inner.sonar(position_m, time_s)


class Events:
    """An ``emit`` callback that keeps every event."""

    def __init__(self) -> None:
        self.log: list[Event] = []

    def __call__(self, kind: str, time_s: float, detail: dict[str, Any]) -> None:
        self.log.append((kind, time_s, detail))

    def of(self, kind: str) -> list[dict[str, Any]]:
        return [d for k, _, d in self.log if k == kind]

    @property
    def kinds(self) -> list[str]:
        return [k for k, _, _ in self.log]


# -- worlds ------------------------------------------------------------------------------------
def small(obstacles: bool = True, **mission: Any) -> Scenario:
    """``scenarios/small.toml``, without its obstacles if told, with ``mission`` fields replaced."""
    s = load_scenario(SMALL)
    if not obstacles:
        s = dataclasses.replace(s, obstacles=dataclasses.replace(s.obstacles, count=0, sudden=0))
    if mission:
        s = dataclasses.replace(s, mission=dataclasses.replace(s.mission, **mission))
    return s


def with_budget(setup: MissionSetup, budget_s: float) -> MissionSetup:
    return dataclasses.replace(setup, problem=dataclasses.replace(setup.problem, time_budget_s=budget_s))


def open_water(
    nodes: list[tuple[float, float, float]],
    edges: list[tuple[int, int]],
    start: int,
    goal: int,
    budget_s: float,
    durations: dict[int, float] | None = None,
    scenario: Scenario | None = None,
) -> MissionSetup:
    """A hand-made mission in 4 km x 4 km of still open water; ``durations``: task edges (index)."""
    durations = durations or {}
    has_task = np.array([e in durations for e in range(len(edges))], dtype=bool)
    duration = np.array([durations.get(e, 0.0) for e in range(len(edges))])
    problem = RouteProblem(
        nodes_m=np.array(nodes, dtype=float),
        edges=np.array(edges, dtype=np.int64),
        weights=np.where(has_task, 5.0, 1.0),
        has_task=has_task,
        priority=np.where(has_task, 5.0, 0.0),
        risk_pct=np.where(has_task, 50.0, 0.0),
        duration_s=duration,
        start=start,
        goal=goal,
        time_budget_s=budget_s,
        speed_mps=SPEED,
    )
    still = LambField(np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    terrain = Terrain(still, np.ones((80, 80), dtype=bool), 50.0, np.zeros((0, 3)), np.zeros(0), np.zeros(0))
    return MissionSetup(
        scenario=scenario or small(obstacles=False),
        problem=problem,
        land=[],
        size_m=(4000.0, 4000.0),
        currents_known=still.to_dict(),
        terrain=terrain,
    )


def grid_nodes(side: int, spacing_m: float) -> tuple[list[tuple[float, float, float]], list[tuple[int, int]]]:
    """A ``side x side`` lattice of waypoints at 20 m depth, joined to their neighbours."""
    nodes = [(500.0 + spacing_m * (i % side), 500.0 + spacing_m * (i // side), 20.0) for i in range(side**2)]
    edges = [(i, i + 1) for i in range(side**2) if i % side != side - 1]
    edges += [(i, i + side) for i in range(side * (side - 1))]
    return nodes, edges


# -- summary checks ----------------------------------------------------------------------------
CPU_KEYS = {"cpu_s", "route_cpu_s", "path_cpu_s", "t_path_eq25_s"}
"""Measured planner CPU: differs from run to run."""
CLOCK_KEYS = {
    "end_time_s",
    "remaining_s",
    "time_s",
    "start_s",
    "start_time_s",
    "duration_s",
    "t_flown_s",
    "budget_s",
    "violation_s",
}
"""Mission-clock times: the clock is charged the measured CPU, so they move by that much."""


def assert_same(a: object, b: object, clock_tol_s: float, where: str = "summary") -> None:
    """``a`` and ``b`` equal but for CPU fields, and clock fields within ``clock_tol_s``."""
    if isinstance(a, dict):
        assert isinstance(b, dict), where
        assert a.keys() == b.keys(), where
        for key in a:
            if key in CPU_KEYS:
                continue
            if key in CLOCK_KEYS and isinstance(a[key], float):
                assert a[key] == pytest.approx(b[key], abs=clock_tol_s), f"{where}.{key}"
            else:
                assert_same(a[key], b[key], clock_tol_s, f"{where}.{key}")
    elif isinstance(a, list):
        assert isinstance(b, list), where
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, clock_tol_s, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9), where
    else:
        assert a == b, where


def flown_walk(problem: RouteProblem, summary: Reply) -> list[int]:
    """The edges flown form a walk from the start, no edge twice; returns their problem indices."""
    edges = summary["edges"]
    assert edges, "no edge flown"
    assert edges[0]["u"] == problem.start
    for before, after in itertools.pairwise(edges):
        assert before["v"] == after["u"], "the flown edges do not join up"
    index = [_edge_index(problem, e["u"], e["v"]) for e in edges]
    assert len(set(index)) == len(index), "an edge was flown twice"
    return index


def assert_clock_runs_forward(summary: Reply) -> None:
    for before, after in itertools.pairwise(summary["edges"]):
        assert before["end_time_s"] >= before["start_time_s"] >= before["start_s"]
        assert after["start_s"] >= before["end_time_s"]
        assert after["start_s"] >= before["start_s"] + before["t_flown_s"] - 1e-9


def run(setup: MissionSetup, planners: Any) -> tuple[Reply, Events]:
    events = Events()
    summary = Mission(setup, planners, emit=events).run()
    return summary, events


# -- the default mission -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_mission() -> tuple[World, Reply, Events]:
    events = Events()
    scenario = small()
    return build_world(scenario), fly_in_process(scenario, emit=events), events


def test_the_same_scenario_and_seed_fly_the_same_mission(small_mission: tuple[World, Reply, Events]) -> None:
    _, first, _ = small_mission
    second = fly_in_process(small())
    # The track is sampled on the mission clock, which the measured CPU moves (CLOCK_KEYS): it
    # is compared exactly in the next test, where the CPU is fixed.
    tol = sum(s["route_cpu_s"] + s["path_cpu_s"] for s in (first, second)) + 1e-6
    assert_same(
        {k: v for k, v in first.items() if k != "track_m"},
        {k: v for k, v in second.items() if k != "track_m"},
        tol,
    )
    assert len(first["track_m"]) == pytest.approx(len(second["track_m"]), abs=2)


def test_with_the_cpu_fixed_the_same_seed_gives_an_identical_summary() -> None:
    # More obstacles, none sudden: the sonar's noisy contacts must repeat too.
    base = small()
    scenario = dataclasses.replace(base, obstacles=dataclasses.replace(base.obstacles, count=4, sudden=0))
    summaries = []
    for _ in range(2):
        world = build_world(scenario)
        summaries.append(Mission(setup_of(world), FixedCpu(InProcessPlanners(world))).run())
    assert summaries[0] == summaries[1]
    other = build_world(dataclasses.replace(scenario, seed=scenario.seed + 1))
    assert Mission(setup_of(other), FixedCpu(InProcessPlanners(other))).run() != summaries[0]


def test_a_small_mission_reaches_the_goal_on_time(small_mission: tuple[World, Reply, Events]) -> None:
    world, summary, events = small_mission
    problem = world.route_problem()
    assert summary["success"] is True
    assert summary["outcome"] == "goal"
    assert summary["end_time_s"] <= summary["time_budget_s"] == problem.time_budget_s
    assert summary["remaining_s"] == pytest.approx(summary["time_budget_s"] - summary["end_time_s"], abs=1e-9)
    index = flown_walk(problem, summary)
    assert summary["edges"][-1]["v"] == problem.goal
    flown = summary["edges"]
    assert all(e["arrived"] and e["outcome"] == "arrived" for e in flown)
    assert [e["task"] for e in flown] == [bool(problem.has_task[i]) for i in index]
    assert summary["tasks_done"] == sum(e["task"] for e in flown)
    assert summary["weight"] == pytest.approx(float(problem.weights[index].sum()), rel=1e-12)
    there, back = straight_leg_times_s(problem, currents_from_dict(setup_of(world).currents_known))
    for e, record in zip(index, flown, strict=True):
        for key in ("t_exp_s", "t_path_s", "t_flown_s"):
            assert isinstance(record[key], float)
            assert record[key] > 0.0, key
        # The edge is done when its flight ends and its task is done.
        done_s = record["end_time_s"] + problem.duration_s[e]
        assert record["start_s"] + record["t_flown_s"] == pytest.approx(done_s, abs=1e-9)
        # current_aware_times and directed_times (the defaults): T_exp is the straight leg through
        # the known current in the direction flown.
        travel = there[e] if record["u"] == problem.edges[e, 0] else back[e]
        assert record["t_exp_s"] == pytest.approx(travel + problem.duration_s[e], rel=1e-9)
    assert_clock_runs_forward(summary)
    assert summary["end_time_s"] == pytest.approx(flown[-1]["start_s"] + flown[-1]["t_flown_s"], abs=1e-9)
    assert events.kinds[0] == "start"
    assert events.kinds[-1] == "end"
    assert events.of("end")[0] == {"outcome": "goal", "success": True}
    assert [d["edge"] for d in events.of("edge")] == [[e["u"], e["v"]] for e in flown]
    assert "collision" not in events.kinds
    first_route = summary["routes"][0]
    assert first_route["reason"] == "start"
    assert first_route["nodes"][0] == problem.start
    assert first_route["nodes"][-1] == problem.goal
    assert [r["discarded"] for r in summary["routes"]].count(False) == 1


# -- planners that fail ------------------------------------------------------------------------
def test_without_a_path_planner_the_vehicle_flies_straight_legs_to_the_goal() -> None:
    world = build_world(small(obstacles=False))
    inner = InProcessPlanners(world)
    planners = FakePlanners(
        route_fn=lambda request: inner.route(request, 0.0), path_fn=lambda request: failed("no answer")
    )
    summary, events = run(setup_of(world), planners)
    problem = world.route_problem()
    assert planners.path_requests, "the path planner was never asked"
    faults = events.of("fault")
    assert faults
    assert {f["service"] for f in faults} == {"path_planner"}
    assert summary["outcome"] == "goal"
    index = flown_walk(problem, summary)
    assert summary["edges"][-1]["v"] == problem.goal
    for e, record in zip(index, summary["edges"], strict=True):
        assert record["path_cpu_s"] == 0.0
        straight_s = problem.lengths_m[e] / SPEED + problem.duration_s[e]
        assert record["t_path_s"] == pytest.approx(straight_s, rel=1e-9)
        assert record["length_m"] == pytest.approx(problem.lengths_m[e], rel=1e-9)
    assert all(c["service"] == "route_planner" for c in summary["planner_calls"])
    assert "collision" not in events.kinds


def test_without_a_route_planner_the_vehicle_heads_home_the_fastest_way() -> None:
    world = build_world(small(obstacles=False))
    planners = FakePlanners(route_fn=lambda request: failed("down"), path_fn=lambda r: done(straight_path(r)))
    setup = setup_of(world)
    summary, events = run(setup, planners)
    problem = setup.problem
    # Tasks on the way are done too: the fastest way counts their durations; each edge in the
    # direction it is flown (directed_times, the default).
    there, back = straight_leg_times_s(problem, currents_from_dict(setup.currents_known))
    arcs = nx.DiGraph()
    for e, (u, v) in enumerate(problem.edges.tolist()):
        arcs.add_edge(u, v, time=float(there[e] + problem.duration_s[e]))
        arcs.add_edge(v, u, time=float(back[e] + problem.duration_s[e]))
    fastest = [int(n) for n in nx.shortest_path(arcs, problem.start, problem.goal, "time")]
    assert events.kinds[:3] == ["start", "fault", "heading-home"]
    assert events.of("fault")[0]["service"] == "route_planner"
    assert events.of("heading-home")[0]["nodes"] == fastest
    assert summary["routes"][0]["reason"] == "home"
    assert summary["routes"][0]["nodes"] == fastest
    assert all(r["reason"] == "home" for r in summary["routes"])
    assert summary["reroutes"] == 0
    assert summary["route_cpu_s"] == 0.0
    assert summary["outcome"] == "goal"
    assert [e["u"] for e in summary["edges"]] + [summary["edges"][-1]["v"]] == fastest
    flown_walk(problem, summary)


def test_heading_home_does_not_lose_the_time_to_a_task_on_the_way() -> None:
    # 0 -> 1 direct is 1000 s of travel but holds a 3000 s task; 0 -> 2 -> 1 is 1044 s of travel.
    nodes = [(500.0, 500.0, 20.0), (2500.0, 500.0, 20.0), (1500.0, 800.0, 20.0)]
    setup = open_water(nodes, [(0, 1), (0, 2), (2, 1)], 0, 1, budget_s=2000.0, durations={0: 3000.0})
    planners = FakePlanners(route_fn=lambda request: failed("down"), path_fn=lambda r: done(straight_path(r)))
    summary, events = run(setup, planners)
    assert "heading-home" in events.kinds
    assert summary["outcome"] == "goal", (summary["outcome"], [(e["u"], e["v"]) for e in summary["edges"]])
    assert summary["end_time_s"] <= summary["time_budget_s"]


# -- late paths and re-routing -----------------------------------------------------------------
def test_paths_slower_than_expected_make_the_vehicle_reroute_once_per_waypoint() -> None:
    world = build_world(small())
    summary, events = run(setup_of(world), SlowPaths(InProcessPlanners(world), 1.5))
    late = events.of("late")
    assert late, "no edge was late although every path takes 50% longer"
    for detail in late:
        assert detail["t_path_s"] > detail["t_exp_s"]
    late_at = [d["edge"][0] for d in late]
    assert len(late_at) == len(set(late_at)), f"re-routed twice at one waypoint: {late_at}"
    late_routes = [r for r in summary["routes"] if r["reason"] == "late"]
    assert late_routes
    assert summary["reroutes"] >= 1
    assert summary["reroutes"] == sum(r["reason"] in ("late", "behind") for r in summary["routes"])
    starts = [r["nodes"][0] for r in late_routes if r["nodes"]]
    assert len(starts) == len(set(starts))
    # Each "late" is answered by a route from that waypoint before anything else happens.
    for i, (kind, _, detail) in enumerate(events.log):
        if kind == "late":
            follow_kind, _, follow = events.log[i + 1]
            assert follow_kind == "route"
            assert follow["reason"] == "late"
            assert not follow["nodes"] or follow["nodes"][0] == detail["edge"][0]
    flown_walk(world.route_problem(), summary)
    assert_clock_runs_forward(summary)


def cycling_routes(graph_edges: list[tuple[int, int]]) -> Callable[[RouteRequest], Future[RouteReply]]:
    """A route planner that answers each request with a different simple route (in turn)."""
    calls = itertools.count()

    def answer(request: RouteRequest) -> Future[RouteReply]:
        problem = route_problem_from_dict(request.problem)
        graph = free_graph(problem, problem.times_s)
        if problem.start not in graph or problem.goal not in graph:
            return done(route_reply(problem, [], 0.0))
        routes = sorted(nx.all_simple_paths(graph, problem.start, problem.goal), key=lambda p: (len(p), p))
        nodes = routes[next(calls) % len(routes)] if routes else []
        return done(route_reply(problem, [int(n) for n in nodes], 0.0))

    return answer


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(factor=st.floats(1.05, 3.0), tolerance=st.floats(0.0, 0.04))
def test_a_planner_that_changes_the_route_is_asked_at_most_once_per_waypoint(
    factor: float, tolerance: float
) -> None:
    nodes, edges = grid_nodes(3, 600.0)
    setup = open_water(nodes, edges, 0, 8, budget_s=1e6, scenario=small(False, reroute_tolerance=tolerance))
    planners = FakePlanners(
        route_fn=cycling_routes(edges), path_fn=lambda r: done(straight_path(r, time_factor=factor))
    )
    summary, events = run(setup, planners)
    late_at = [d["edge"][0] for d in events.of("late")]
    assert late_at
    assert len(late_at) == len(set(late_at))
    assert summary["outcome"] == "goal"
    flown_walk(setup.problem, summary)
    # Between two edges flown there is at most one "late".
    between = 0
    for kind in events.kinds:
        between = 0 if kind == "edge" else between + (kind == "late")
        assert between <= 1


@settings(max_examples=30, deadline=None)
@given(
    factor=st.floats(0.5, 2.0),
    tolerance=st.floats(0.0, 0.5),
    duration_s=st.floats(0.0, 500.0),
)
def test_an_edge_is_late_exactly_when_its_path_exceeds_the_tolerance(
    factor: float, tolerance: float, duration_s: float
) -> None:
    nodes, edges = grid_nodes(2, 800.0)  # 0-1, 2-3, 0-2, 1-3: the quickest 0 -> 3 is either way
    setup = open_water(
        nodes,
        edges,
        0,
        3,
        budget_s=1e6,
        durations={e: duration_s for e in range(len(edges))},
        scenario=small(False, reroute_tolerance=tolerance),
    )
    t_exp = 800.0 / SPEED + duration_s
    t_path = factor * 800.0 / SPEED + duration_s
    assume(abs(t_path - t_exp * (1.0 + tolerance)) > 1e-6 * t_exp)
    planners = FakePlanners(
        route_fn=lambda r: done(quickest_route(r)),
        path_fn=lambda r: done(straight_path(r, time_factor=factor)),
    )
    summary, events = run(setup, planners)
    late = t_path > t_exp * (1.0 + tolerance)
    assert len(events.of("late")) == (2 if late else 0)
    assert summary["reroutes"] == (2 if late else 0)
    assert summary["outcome"] == "goal"
    for record in summary["edges"]:
        assert record["t_exp_s"] == pytest.approx(t_exp, rel=1e-9)
        assert record["t_path_s"] == pytest.approx(t_path, rel=1e-9)
        # Still water, straight legs: the flight takes length / speed, then the task its duration.
        assert record["t_flown_s"] == pytest.approx(800.0 / SPEED + duration_s, rel=1e-9)


# -- planner CPU on the clock ------------------------------------------------------------------
def test_the_vehicle_waits_for_its_route() -> None:
    world = build_world(small(obstacles=False))
    planners = FakePlanners(
        route_fn=lambda r: done(quickest_route(r, cpu_s=100.0)), path_fn=lambda r: done(straight_path(r))
    )
    summary, _ = run(with_budget(setup_of(world), 1e6), planners)
    assert summary["routes"][0]["time_s"] == pytest.approx(100.0)
    assert summary["edges"][0]["start_s"] >= 100.0
    assert summary["route_cpu_s"] == pytest.approx(100.0 * len(planners.route_requests))
    assert summary["outcome"] == "goal"


@pytest.fixture(scope="module")
def open_small_setup() -> MissionSetup:
    return with_budget(setup_of(build_world(small(obstacles=False))), 1e7)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(route_cpu_s=st.floats(0.0, 300.0), path_cpu_s=st.floats(0.0, 3000.0), ahead=st.integers(1, 4))
def test_planner_cpu_is_charged_when_the_vehicle_waits_for_it(
    open_small_setup: MissionSetup, route_cpu_s: float, path_cpu_s: float, ahead: int
) -> None:
    planners = FakePlanners(
        route_fn=lambda r: done(quickest_route(r, cpu_s=route_cpu_s)),
        path_fn=lambda r: done(straight_path(r, cpu_s=path_cpu_s)),
    )
    scenario = open_small_setup.scenario
    setup = dataclasses.replace(
        open_small_setup,
        scenario=dataclasses.replace(
            scenario,
            mission=dataclasses.replace(scenario.mission, plan_ahead_edges=ahead, reroute_when_ahead=False),
        ),
    )
    summary, events = run(setup, planners)
    assert not {"late", "behind", "ahead", "obstacle-ahead"} & set(events.kinds)
    edges = summary["edges"]
    assert len(edges) >= 2
    # The first path is planned on the spot; while edge j is flown the paths of the edges up to
    # j + ahead not asked for yet are planned, one after another.
    assert edges[0]["start_s"] == pytest.approx(route_cpu_s + path_cpu_s, abs=1e-6)
    for j, (before, after) in enumerate(itertools.pairwise(edges)):
        asked = min(ahead, len(edges) - 1) if j == 0 else int(j + ahead <= len(edges) - 1)
        waited = max(before["t_flown_s"], asked * path_cpu_s)
        assert after["start_s"] == pytest.approx(before["start_s"] + waited, abs=1e-6)
        assert after["t_path_eq25_s"] == pytest.approx(after["t_path_s"] + path_cpu_s, abs=1e-9)
    assert summary["end_time_s"] == pytest.approx(edges[-1]["start_s"] + edges[-1]["t_flown_s"], abs=1e-6)


# -- an obstacle across the first leg ----------------------------------------------------------
@dataclass(frozen=True)
class Blocked:
    summary: Reply
    events: Events
    start_m: NDArray[np.float64]
    end_m: NDArray[np.float64]
    center_m: NDArray[np.float64]
    radius_m: float
    range_m: float


@pytest.fixture(scope="module")
def blocked_mission() -> Blocked:
    """The quickest route's first edge with a 60 m obstacle on its middle, present from the start."""
    world = build_world(small(obstacles=False))
    setup = setup_of(world)
    # The route the mission will be given: quickest by its own (current-aware) expected times.
    problem = Mission(
        setup, FakePlanners(lambda r: failed("unused"), lambda r: failed("unused"))
    ).setup.problem
    first = quickest_route(RouteRequest(problem=problem.to_dict())).nodes[:2]
    a, b = problem.nodes_m[first[0]], problem.nodes_m[first[1]]
    center, radius, range_m = 0.5 * (a + b), 60.0, setup.scenario.sonar.range_m
    # Out of the sonar's range from the start: the vehicle meets it on the way.
    assert np.linalg.norm(center - a) - radius > range_m + 50.0
    terrain = dataclasses.replace(
        setup.terrain,
        obstacle_centers_m=center[None, :],
        obstacle_radii_m=np.array([radius]),
        obstacle_appear_s=np.zeros(1),
    )
    inner = InProcessPlanners(world)

    def sonar(position_m: list[float], time_s: float) -> SonarContacts:
        if np.linalg.norm(center - np.asarray(position_m)) - radius <= range_m:
            return SonarContacts(ids=np.array([0]), centers_m=center[None, :], radii_m=np.array([radius]))
        return no_contacts(position_m, time_s)

    def path(request: PathRequest) -> Future[PathReply]:
        # What it knows of no obstacle: straight (through the obstacle on the first edge).
        return inner.path(request, 0.0) if request.problem["obstacles"] else done(straight_path(request))

    planners = FakePlanners(route_fn=lambda r: done(quickest_route(r)), path_fn=path, sonar_fn=sonar)
    summary, events = run(dataclasses.replace(setup, terrain=terrain), planners)
    return Blocked(summary, events, a, b, center, radius, range_m)


def test_an_obstacle_across_the_leg_is_seen_and_flown_around(blocked_mission: Blocked) -> None:
    m = blocked_mission
    contacts = m.events.log[[k for k, _, _ in m.events.log].index("contact")]
    _, seen_s, detail = contacts
    assert detail["obstacles"] == [0]
    seen_at = np.asarray(detail["position_m"])
    assert np.linalg.norm(seen_at - m.center_m) - m.radius_m <= m.range_m
    assert seen_s > 0.0
    assert "collision" not in m.events.kinds
    assert "obstacle-ahead" in m.events.kinds
    assert m.summary["edges"][0]["replans"] >= 1
    assert m.summary["obstacles_seen"] == [0]
    assert m.summary["outcome"] == "goal"
    assert all(e["outcome"] == "arrived" for e in m.summary["edges"])
    # The track keeps out of the true obstacle.
    track = np.asarray(m.summary["track_m"])
    assert np.linalg.norm(track - m.center_m, axis=1).min() >= m.radius_m
    assert_clock_runs_forward(m.summary)


def test_a_replanned_edge_records_its_whole_flight(blocked_mission: Blocked) -> None:
    record = blocked_mission.summary["edges"][0]
    assert record["replans"] >= 1
    assert record["start_time_s"] == pytest.approx(record["start_s"])
    assert record["length_m"] >= float(np.linalg.norm(blocked_mission.end_m - blocked_mission.start_m))


# -- expected times through the current --------------------------------------------------------
def one_edge(a: NDArray[np.float64], b: NDArray[np.float64]) -> RouteProblem:
    return RouteProblem(
        nodes_m=np.array([a, b], dtype=float),
        edges=np.array([[0, 1]], dtype=np.int64),
        weights=np.ones(1),
        has_task=np.zeros(1, dtype=bool),
        priority=np.zeros(1),
        risk_pct=np.zeros(1),
        duration_s=np.zeros(1),
        start=0,
        goal=1,
        time_budget_s=1e4,
        speed_mps=SPEED,
    )


def uniform(c: tuple[float, float]) -> LambField:
    return LambField(np.zeros((0, 2)), np.zeros(0), np.zeros(0), c)


coordinate = st.floats(0.0, 5000.0)
depth = st.floats(0.0, 100.0)


@st.composite
def edge_ends(draw: st.DrawFn) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a = np.array([draw(coordinate), draw(coordinate), draw(depth)])
    b = np.array([draw(coordinate), draw(coordinate), draw(depth)])
    assume(np.linalg.norm(b - a) > 10.0)
    return a, b


def test_without_current_an_edge_takes_its_length_over_the_speed() -> None:
    nodes, edges = grid_nodes(3, 700.0)
    setup = open_water([(x, y, 10.0 * i) for i, (x, y, _) in enumerate(nodes)], edges, 0, 8, 1e4)
    times = travel_through_current_s(setup.problem, uniform((0.0, 0.0)))
    np.testing.assert_allclose(times, setup.problem.lengths_m / SPEED, rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(ends=edge_ends(), fraction=st.floats(-0.95, 0.95))
def test_a_current_along_the_edge_costs_the_upstream_time(
    ends: tuple[NDArray[np.float64], NDArray[np.float64]], fraction: float
) -> None:
    a, b = ends
    horizontal = (b - a)[:2]
    assume(np.linalg.norm(horizontal) > 1.0)
    c = fraction * SPEED * horizontal / np.linalg.norm(horizontal)
    length = float(np.linalg.norm(b - a))
    (time_s,) = travel_through_current_s(one_edge(a, b), uniform((float(c[0]), float(c[1]))))
    if a[2] == b[2]:
        # Level: along the edge the ground speed is V + c one way, V - c the other.
        assert time_s == pytest.approx(length / (SPEED - abs(fraction) * SPEED), rel=1e-9)
    # In general (eq. 9-11): s = c.T + sqrt((c.T)^2 - |c|^2 + V^2), the slower of +T and -T.
    tangent = (b - a) / length
    along = abs(float(c @ tangent[:2]))
    upstream = -along + np.sqrt(along**2 - float(c @ c) + SPEED**2)
    assert time_s == pytest.approx(length / upstream, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(ends=edge_ends(), cx=st.floats(-3.0, 3.0), cy=st.floats(-3.0, 3.0))
def test_a_uniform_current_gives_the_closed_form_slower_direction(
    ends: tuple[NDArray[np.float64], NDArray[np.float64]], cx: float, cy: float
) -> None:
    a, b = ends
    length = float(np.linalg.norm(b - a))
    tangent = (b - a) / length
    slowest = 0.0
    for direction in (tangent, -tangent):
        along = cx * direction[0] + cy * direction[1]
        disc = along**2 - (cx**2 + cy**2) + SPEED**2
        assume(abs(disc) > 1e-4)
        speed = along + np.sqrt(disc) if disc > 0.0 else -1.0
        assume(abs(speed) > 1e-4)
        # A leg the current makes impossible counts at a tenth of the speed.
        slowest = max(slowest, length / speed if speed > 0.0 else length / (0.1 * SPEED))
    (time_s,) = travel_through_current_s(one_edge(a, b), uniform((cx, cy)))
    assert time_s == pytest.approx(slowest, rel=1e-9)


def lamb_fields() -> Iterator[LambField]:
    yield uniform((0.0, 0.0))
    yield LambField(np.array([[1500.0, 1500.0]]), np.array([500.0]), np.array([2000.0]))


@pytest.mark.parametrize("currents", list(lamb_fields()))
def test_current_aware_times_are_what_the_mission_expects(currents: LambField) -> None:
    nodes, edges = grid_nodes(3, 700.0)
    setup = open_water(nodes, edges, 0, 8, 1e4)
    setup = dataclasses.replace(setup, currents_known=currents.to_dict())
    unused = FakePlanners(lambda r: failed("unused"), lambda r: failed("unused"))
    mission = Mission(setup, unused)
    there, back = straight_leg_times_s(setup.problem, currents)
    np.testing.assert_allclose(mission.setup.problem.times_s, there + setup.problem.duration_s, rtol=1e-12)
    np.testing.assert_allclose(
        mission.setup.problem.times_back_s, back + setup.problem.duration_s, rtol=1e-12
    )
    undirected = dataclasses.replace(setup, scenario=small(False, directed_times=False))
    slower = Mission(undirected, unused).setup.problem
    expected = travel_through_current_s(setup.problem, currents) + setup.problem.duration_s
    np.testing.assert_allclose(slower.times_s, expected, rtol=1e-12)
    np.testing.assert_allclose(slower.times_back_s, expected, rtol=1e-12)
    still = dataclasses.replace(setup, scenario=small(False, current_aware_times=False))
    plain = Mission(still, FakePlanners(lambda r: failed("unused"), lambda r: failed("unused")))
    np.testing.assert_allclose(plain.setup.problem.times_s, setup.problem.lengths_m / SPEED, rtol=1e-12)


def test_a_path_request_carries_the_scenarios_limits_in_radians() -> None:
    """A scenario gives angles in degrees (people write it); the messages carry radians."""
    base = small()
    vehicle = dataclasses.replace(base.vehicle, theta_max_deg=30.0, yaw_rate_max_dps=9.0)
    world = build_world(dataclasses.replace(base, vehicle=vehicle))
    mission = Mission(setup_of(world), InProcessPlanners(world))
    limits = mission.path_request(world.nodes_m[0], world.nodes_m[1], 0.0)["problem"]["limits"]
    assert limits["theta_max_rad"] == pytest.approx(np.pi / 6)
    assert limits["yaw_rate_max_rps"] == pytest.approx(np.radians(9.0))
    assert not any(name.endswith(("_deg", "_dps")) for name in limits)


def test_a_stopped_mission_ends_before_its_next_edge_and_says_so() -> None:
    """The vehicle service stopping (SIGTERM) sets ``Mission.stop``: the mission ends, summarised."""
    world = build_world(small())
    flying = Mission(setup_of(world), InProcessPlanners(world), emit=(events := Events()))
    edges_before_stop = 1

    def stop_after_first_edge(kind: str, time_s: float, detail: dict[str, Any]) -> None:
        events(kind, time_s, detail)
        if kind == "edge" and len(events.of("edge")) == edges_before_stop:
            flying.stop.set()

    flying.emit = stop_after_first_edge
    summary = flying.run()
    assert summary["outcome"] == "stopped"
    assert summary["success"] is False
    assert len(summary["edges"]) == edges_before_stop
    assert events.kinds[-2:] == ["stopped", "end"]
    assert events.of("stopped")[0]["node"] == summary["edges"][-1]["v"]


def test_a_path_request_is_built_through_the_type_the_planner_reads() -> None:
    """The vehicle builds a PathProblem and sends its document; the planner reads that document
    back to the same problem (before: a dict built by hand beside the reader)."""
    world = build_world(small())
    mission = Mission(setup_of(world), InProcessPlanners(world))
    nodes = world.nodes_m
    for u, v in list(world.graph.edges())[:6]:
        sent = mission.path_request(nodes[u], nodes[v], 0.0).problem
        read = path_problem_from_dict(sent)
        assert read.to_dict() == sent
        assert read.map_blocked is not None
        assert read.limits == world.scenario.vehicle.limits()


# -- limits and time gained (issue 13) ----------------------------------------------------------
SQUARE = [(500.0, 500.0, 20.0), (1500.0, 500.0, 20.0), (500.0, 1500.0, 20.0), (1500.0, 1500.0, 20.0)]
"""Two ways from 0 to 3: over 1 (edges 0-1, 1-3) and over 2 (edges 0-2, 2-3), each 2000 m."""


def test_an_edge_with_no_path_within_the_limits_is_left_out_and_the_vehicle_reroutes() -> None:
    setup = open_water(SQUARE, [(0, 1), (1, 3), (0, 2), (2, 3)], 0, 3, 3000.0)

    def paths(request: PathRequest) -> Future[PathReply]:
        start = request.problem["start"]
        return done(
            over_sway(request)
            if start == [500.0, 500.0, 20.0] and request.problem["goal"][0] > 1000.0
            else straight_path(request)
        )

    planners = FakePlanners(lambda r: done(quickest_route(r)), paths)
    summary, events = run(setup, planners)
    assert summary["success"], summary["outcome"]
    (unflyable,) = events.of("edge-unflyable")
    assert unflyable["edge"] == [0, 1]
    assert unflyable["binding"] == [
        {
            "limit": "sway",
            "at_m": unflyable["binding"][0]["at_m"],
            "value": 0.52,
            "bound": 0.5,
            "broken": True,
        }
    ]
    assert summary["unflyable_edges"] == [[0, 1]]
    assert [(r["reason"], r["nodes"]) for r in summary["routes"]] == [
        ("start", [0, 1, 3]),
        ("unflyable", [0, 2, 3]),
    ]
    # Firefly's and the grid planner's paths both broke the limit before the edge was left out,
    assert [r.planner for r in planners.path_requests[:2]] == [None, "grid"]
    # and every route asked for afterwards leaves it out.
    rerouted = [route_problem_from_dict(r.problem) for r in planners.route_requests[1:]]
    assert rerouted
    assert all(p.excluded[_edge_index(p, 0, 1)] for p in rerouted)
    assert [(e["u"], e["v"]) for e in summary["edges"]] == [(0, 2), (2, 3)]
    assert all(e["path_feasible"] and not e["path_broken"] for e in summary["edges"])


def test_with_no_other_way_the_vehicle_flies_the_least_bad_path_and_says_so() -> None:
    setup = open_water(SQUARE[:2], [(0, 1)], 0, 1, 3000.0)
    summary, events = run(
        setup, FakePlanners(lambda r: done(quickest_route(r)), lambda r: done(over_sway(r)))
    )
    assert summary["success"]
    assert [d["edge"] for d in events.of("no-flyable-way")] == [[0, 1]]
    (edge,) = summary["edges"]
    assert not edge["path_feasible"]
    assert edge["path_broken"] == {"sway": 0.003}


def gaining_setup(reroute_when_ahead: bool) -> MissionSetup:
    """0 -> 1 -> 2 straight, or with two task edges over 3; every edge is expected at 1.6 times its
    still-water time (a current estimate far too pessimistic): the vehicle gains time as it flies."""
    nodes = [(500.0, 500.0, 20.0), (1500.0, 500.0, 20.0), (2500.0, 500.0, 20.0), (2000.0, 1300.0, 20.0)]
    edges = [(0, 1), (1, 2), (1, 3), (3, 2)]
    scenario = small(obstacles=False, time_reserve=0.0, reroute_when_ahead=reroute_when_ahead)
    setup = open_water(nodes, edges, 0, 2, 2100.0, durations={2: 0.0, 3: 0.0}, scenario=scenario)
    still = setup.problem.lengths_m / SPEED
    return dataclasses.replace(setup, problem=dataclasses.replace(setup.problem, travel_s=1.6 * still))


def test_a_vehicle_ahead_of_its_plan_reroutes_and_collects_more_than_without() -> None:
    without, events_without = run(
        gaining_setup(False), FakePlanners(best_route, lambda r: done(straight_path(r)))
    )
    planners = FakePlanners(best_route, lambda r: done(straight_path(r)))
    summary, events = run(gaining_setup(True), planners)
    # Planned at 1.6 times: 0-1-2 (1600 s) fits 2100 s, the task detour 0-1-3-2 (2310 s) does not.
    assert [r["nodes"] for r in without["routes"]] == [[0, 1, 2]]
    assert not events_without.of("ahead")
    assert without["weight"] == 2.0
    # At 1 after 500 s: 1600 s left, the rest (1-2, its path planned while 0-1 was flown: 500 s)
    # leaves 1100 s spare, more than the 755 s of the quickest task edge. The vehicle asks, and
    # takes the route over both tasks.
    (ahead,) = events.of("ahead")
    assert ahead["slack_s"] == pytest.approx(1100.0, abs=1.0)
    assert [r["nodes"] for r in summary["routes"]] == [[0, 1, 2], [1, 3, 2]]
    assert [r["reason"] for r in summary["routes"]] == ["start", "ahead"]
    assert summary["reroutes_ahead"] == 1
    assert summary["success"]
    assert summary["tasks_done"] == 2
    assert summary["weight"] == 11.0 > without["weight"]
    flown_walk(gaining_setup(True).problem, summary)


def test_a_route_asked_for_ahead_is_taken_only_if_it_collects_more() -> None:
    """The same gain, but edge 1-3 is gone (flown already): the task edge 3-2 is left, but no
    route from 1 reaches it, so the route asked for collects no more and is not taken."""
    setup = gaining_setup(True)
    setup = dataclasses.replace(
        setup, problem=setup.problem.rerouted(0, [(1, 3)], setup.problem.time_budget_s)
    )
    summary, events = run(setup, FakePlanners(best_route, lambda r: done(straight_path(r))))
    assert len(events.of("ahead")) == 1
    assert summary["success"]
    assert [(r["reason"], r["nodes"], r["discarded"]) for r in summary["routes"]] == [
        ("start", [0, 1, 2], False),
        ("ahead", [], True),
    ]
    assert summary["reroutes_ahead"] == 0
    assert [(e["u"], e["v"]) for e in summary["edges"]] == [(0, 1), (1, 2)]


def test_an_unflyable_edge_is_flown_when_the_other_way_would_make_the_vehicle_late() -> None:
    """0-1-3 (2000 m) or 0-2-3 (3000 m: node 2 is further out) within 1200 s at 2 m/s: the edge
    0-1 breaks a limit, but the way round takes 1500 s. The vehicle flies 0-1 over the limit,
    and is on time."""
    nodes = [(500.0, 500.0, 20.0), (1500.0, 500.0, 20.0), (500.0, 2000.0, 20.0), (1500.0, 1500.0, 20.0)]
    setup = open_water(nodes, [(0, 1), (1, 3), (0, 2), (2, 3)], 0, 3, 1200.0)

    def paths(request: PathRequest) -> Future[PathReply]:
        over = request.problem["start"] == [500.0, 500.0, 20.0] and request.problem["goal"][1] == 500.0
        return done(over_sway(request) if over else straight_path(request))

    summary, events = run(setup, FakePlanners(lambda r: done(quickest_route(r)), paths))
    assert summary["success"]
    assert [d["edge"] for d in events.of("edge-unflyable")] == [[0, 1]]
    assert [d["edge"] for d in events.of("no-flyable-way")] == [[0, 1]]
    assert summary["unflyable_edges"] == []
    assert [(e["u"], e["v"], e["path_feasible"]) for e in summary["edges"]] == [(0, 1, False), (1, 3, True)]


def detour_path(request: PathRequest, via_m: tuple[float, float, float]) -> PathReply:
    """A path reply: the two straight legs through ``via_m``, sampled 10 m apart."""
    a, b = (np.asarray(request.problem[end], dtype=float) for end in ("start", "goal"))
    corners = np.array([a, via_m, b])
    lengths = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    length = float(lengths.sum())
    along = np.linspace(0.0, length, int(np.ceil(length / 10.0)) + 1)
    at = np.r_[0.0, np.cumsum(lengths)]
    points = np.column_stack([np.interp(along, at, corners[:, k]) for k in range(3)])
    straight = straight_path(request)
    return msgspec.structs.replace(
        straight, points=points, time_s=length / float(request.problem["speed_mps"]), length_m=length
    )


def slow_last_edge(plan_ahead_edges: int) -> tuple[Reply, Events]:
    """0-1-2-3 over a task on 2-3, or 0-1-4-3, each 1500 s at 2 m/s within 2000 s; but 2-3's path
    detours far east (2786 m, 1393 s against the 500 s expected)."""
    nodes = [(500.0, 500.0, 20.0), (1500.0, 500.0, 20.0), (2500.0, 500.0, 20.0), (2500.0, 1500.0, 20.0)]
    nodes.append((1500.0, 1500.0, 20.0))
    edges = [(0, 1), (1, 2), (2, 3), (1, 4), (4, 3)]
    scenario = small(
        obstacles=False, time_reserve=0.0, reroute_when_ahead=False, plan_ahead_edges=plan_ahead_edges
    )
    setup = open_water(nodes, edges, 0, 3, 2000.0, durations={2: 0.0}, scenario=scenario)

    def paths(request: PathRequest) -> Future[PathReply]:
        ends = {tuple(request.problem["start"][:2]), tuple(request.problem["goal"][:2])}
        slow = ends == {(2500.0, 500.0), (2500.0, 1500.0)}
        return done(detour_path(request, (3800.0, 1000.0, 20.0)) if slow else straight_path(request))

    return run(setup, FakePlanners(best_route, paths))


def test_a_slow_edge_planned_ahead_is_avoided_before_the_vehicle_reaches_it() -> None:
    summary, events = slow_last_edge(3)
    # While 0-1 is flown, 1-2 and 2-3 are planned: at 1 the rest is 1893 s against 1500 s left.
    (behind,) = events.of("behind")
    assert behind["rest_s"] == pytest.approx(1893.0, abs=1.0)
    assert [r["nodes"] for r in summary["routes"]] == [[0, 1, 2, 3], [1, 4, 3]]
    assert summary["success"]
    assert [(e["u"], e["v"]) for e in summary["edges"]] == [(0, 1), (1, 4), (4, 3)]
    # The paper's one edge ahead finds 2-3 slow only at 2, with no other way left: late.
    late, _ = slow_last_edge(1)
    assert [(e["u"], e["v"]) for e in late["edges"]] == [(0, 1), (1, 2), (2, 3)]
    assert not late["success"]
