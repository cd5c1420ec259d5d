"""The waypoint graph, tasks and weights (eq. 1-4) and the world as a whole."""

from __future__ import annotations

import json
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auv_mission.common.currents import CurrentField, LambField
from auv_mission.common.scenario import GraphConfig, Scenario
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.services.world.graph import Task, edge_weight, segments_clear
from auv_mission.services.world.model import World, build_world


def lamb(field: CurrentField) -> LambField:
    """The field as eq. 5's vortices (what these scenarios make)."""
    assert isinstance(field, LambField)
    return field


@pytest.fixture(scope="module")
def world() -> World:
    return build_world(load_scenario())


def test_every_waypoint_is_in_navigable_water(world: World) -> None:
    nodes = world.nodes_m
    assert world.seamap.is_navigable(nodes[:, 0], nodes[:, 1]).all()
    lo, hi = world.scenario.graph.depth_m
    assert ((nodes[:, 2] >= lo) & (nodes[:, 2] <= hi)).all()


def test_graph_is_connected_and_its_edges_stay_on_water(world: World) -> None:
    assert nx.is_connected(world.graph)
    lo, hi = world.scenario.graph.waypoints
    assert lo <= world.graph.number_of_nodes() <= hi
    edges = np.array(list(world.graph.edges()))
    nodes = world.nodes_m
    assert segments_clear(world.seamap, nodes[edges[:, 0]], nodes[edges[:, 1]]).all()


def test_tasks_are_on_distinct_edges_within_their_ranges(world: World) -> None:
    tasks = [t for _, _, t in world.graph.edges(data="task") if t is not None]
    assert len(tasks) == 15 == len(world.task_edges())
    for t in tasks:
        assert 1.0 <= t.priority <= 10.0
        assert 0.0 < t.risk_pct <= 100.0
        assert 20.0 <= t.duration_s <= 200.0


def test_edge_time_and_weight_are_eq3(world: World) -> None:
    speed = world.scenario.vehicle.speed_mps
    for u, v, data in world.graph.edges(data=True):
        d = float(np.linalg.norm(world.nodes_m[u] - world.nodes_m[v]))
        task = data["task"]
        assert data["length_m"] == pytest.approx(d)
        assert data["time_s"] == pytest.approx(d / speed + (task.duration_s if task else 0.0))
        assert data["weight"] == pytest.approx(edge_weight(task, "intent"))


def test_start_and_goal_are_far_apart(world: World) -> None:
    assert world.start != world.goal
    gap = np.linalg.norm(world.nodes_m[world.start, :2] - world.nodes_m[world.goal, :2])
    assert gap >= world.scenario.graph.min_start_goal_m


def test_weight_models() -> None:
    plain = edge_weight(None, "intent", 1.0)
    assert plain == 1.0 == edge_weight(None, "paper", 1.0)
    rng = np.random.default_rng(0)
    priority = rng.uniform(1, 10, 20_000)
    risk = 100.0 - rng.uniform(0, 100, 20_000)
    intent = np.array([edge_weight(Task(p, r, 60.0), "intent") for p, r in zip(priority, risk, strict=True)])
    paper = np.array([edge_weight(Task(p, r, 60.0), "paper") for p, r in zip(priority, risk, strict=True)])
    # Every task edge (risk < 100) outweighs a plain edge under the default model...
    assert (intent[risk < 100.0] > plain).all()
    # ...while eq. 3 as printed puts about 94.5% of them below one (P(risk > priority)).
    assert np.mean(paper < plain) == pytest.approx(0.945, abs=0.01)
    assert np.median(paper) == pytest.approx(0.11, abs=0.02)
    # Higher priority weighs more, higher risk less.
    assert edge_weight(Task(8, 30, 0), "intent") > edge_weight(Task(4, 30, 0), "intent")
    assert edge_weight(Task(8, 30, 0), "intent") > edge_weight(Task(8, 60, 0), "intent")
    assert edge_weight(Task(8, 100, 0), "intent") == plain
    with pytest.raises(ValueError, match="unknown weight model"):
        edge_weight(Task(1, 1, 1), "nope")


def test_paper_weight_model_changes_only_the_weights(world: World) -> None:
    literal = build_world(replace(world.scenario, tasks=replace(world.scenario.tasks, weight_model="paper")))
    assert world.task_edges() == literal.task_edges()
    for u, v in world.task_edges():
        task = literal.graph.edges[u, v]["task"]
        assert literal.graph.edges[u, v]["weight"] == pytest.approx(task.priority / task.risk_pct)


def test_route_problem_follows_the_contract(world: World) -> None:
    problem = json.loads(json.dumps(world.route_problem().to_dict()))
    assert set(problem) == {
        "nodes",
        "edges",
        "start",
        "goal",
        "time_budget_s",
        "speed_mps",
        "plain_edge_weight",
    }
    assert len(problem["nodes"]) == world.graph.number_of_nodes()
    assert all(len(p) == 3 for p in problem["nodes"])
    assert len(problem["edges"]) == world.graph.number_of_edges()
    tasks = [e["task"] for e in problem["edges"] if e["task"] is not None]
    assert len(tasks) == 15
    assert set(tasks[0]) == {"priority", "risk", "duration_s"}
    assert all(e["weight"] >= 0.0 for e in problem["edges"])
    assert (problem["start"], problem["goal"]) == (world.start, world.goal)
    assert problem["time_budget_s"] == 7200.0
    assert problem["speed_mps"] == 2.0


def _fingerprint(w: World) -> tuple[object, ...]:
    return (
        w.nodes_m.tobytes(),
        sorted(w.graph.edges()),
        [(e, w.graph.edges[e]["task"]) for e in w.task_edges()],
        (w.start, w.goal),
        lamb(w.currents).centers_m.tobytes(),
        lamb(w.currents).strengths_m2ps.tobytes(),
        lamb(w.currents_known).centers_m.tobytes(),
        w.obstacles.centers_m.tobytes(),
        w.obstacles.appear_time_s.tobytes(),
    )


def test_same_seed_same_world_other_seed_other_world(world: World) -> None:
    assert _fingerprint(build_world(load_scenario())) == _fingerprint(world)
    assert _fingerprint(build_world(load_scenario(seed=2))) != _fingerprint(world)


def test_streams_are_independent(world: World) -> None:
    """More obstacles must not move the waypoints or the currents."""
    more = build_world(replace(world.scenario, obstacles=replace(world.scenario.obstacles, count=9)))
    np.testing.assert_array_equal(more.nodes_m, world.nodes_m)
    np.testing.assert_array_equal(lamb(more.currents).centers_m, lamb(world.currents).centers_m)
    assert more.obstacles.count == 9


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), waypoints=st.integers(12, 60))
def test_any_seed_gives_a_connected_graph_on_water(seed: int, waypoints: int) -> None:
    scenario = replace(Scenario(seed=seed), graph=replace(GraphConfig(), waypoints=(waypoints, waypoints)))
    # The graph alone: 12 waypoints may give fewer edges than the 15 tasks (then an input error).
    w = build_world(replace(scenario, tasks=replace(scenario.tasks, count=0)))
    assert w.graph.number_of_nodes() == waypoints
    assert nx.is_connected(w.graph)
    nodes = w.nodes_m
    assert w.seamap.is_navigable(nodes[:, 0], nodes[:, 1]).all()
    edges = np.array(list(w.graph.edges()))
    assert segments_clear(w.seamap, nodes[edges[:, 0]], nodes[edges[:, 1]]).all()


def test_segments_clear_sees_land(world: World) -> None:
    sea = np.array([[1000.0, 5000.0, 0.0]])
    inland = np.array([[9000.0, 2000.0, 0.0]])
    along_the_gulf = np.array([[1000.0, 9000.0, 0.0]])
    clear = segments_clear(world.seamap, np.vstack([sea, sea]), np.vstack([inland, along_the_gulf]))
    assert clear.tolist() == [False, True]
