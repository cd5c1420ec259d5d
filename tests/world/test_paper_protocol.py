"""Section 5's protocol as printed: the Gaussian waypoint layout and one fixed set of tasks.

Both are scenario options whose defaults keep the world as it was (``graph.layout = "uniform"``,
``tasks.seed`` unset): the digests below were taken before the options existed.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auv_mission.common.scenario import GraphConfig, Scenario, TasksConfig
from auv_mission.common.scenario_reader import load_scenario, scenario_from_toml
from auv_mission.common.validation import InputError
from auv_mission.services.world.graph import sample_gaussian_waypoints, segments_clear, water_spread
from auv_mission.services.world.model import World, build_world
from auv_mission.services.world.seamap import SeaMap

GAUSSIAN = replace(GraphConfig(), layout="gaussian")
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def digest(w: World) -> str:
    """The graph, its tasks and the start and goal, as 16 hex digits."""
    h = hashlib.sha256()
    h.update(np.round(w.nodes_m, 6).tobytes())
    h.update(np.array(sorted(w.graph.edges()), dtype=np.int64).tobytes())
    h.update(repr([(e, w.graph.edges[e]["task"]) for e in w.task_edges()]).encode())
    h.update(repr((w.start, w.goal)).encode())
    return h.hexdigest()[:16]


@pytest.fixture(scope="module")
def seamap() -> SeaMap:
    return build_world(load_scenario()).seamap


@pytest.mark.parametrize(
    ("scenario", "seed", "expected"),
    [
        (None, 1, "38867cad5c36bba1"),
        (None, 2, "5173dc37b30ff013"),
        (None, 3, "c0b67881fb73de6d"),
        ("small.toml", 7, "1575bdca7234eb4c"),
        ("late.toml", 3, "450aed772820f063"),
    ],
)
def test_the_default_graph_and_tasks_are_as_before(scenario: str | None, seed: int, expected: str) -> None:
    path = SCENARIOS / scenario if scenario else None
    assert digest(build_world(load_scenario(path, seed))) == expected


def test_the_defaults_are_uniform_and_per_seed() -> None:
    s = load_scenario()
    assert (s.graph.layout, s.graph.gaussian_center_m, s.graph.gaussian_sigma_m) == ("uniform", None, None)
    assert s.tasks.seed is None
    assert s.tasks.fixed_rng() is None


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**31 - 1),
    center=st.tuples(st.floats(1200.0, 2600.0), st.floats(2500.0, 7500.0)),
    sigma=st.tuples(st.floats(100.0, 300.0), st.floats(100.0, 300.0)),
)
def test_the_gaussian_layout_is_gaussian_where_the_water_does_not_cut_it(
    seamap: SeaMap, seed: int, center: tuple[float, float], sigma: tuple[float, float]
) -> None:
    # Deep in the gulf (x 1.2-2.6 km, y 2.5-7.5 km) a cloud of a few hundred metres is all water,
    # so the truncation to the water cuts (almost) nothing: mean, spread and the 1- and 2-sigma
    # shares of an untruncated Gaussian, per axis.
    rng = np.random.default_rng(seed)
    points = sample_gaussian_waypoints(seamap, 4000, (0.0, 100.0), np.array(center), np.array(sigma), rng)
    assert points.shape == (4000, 3)
    assert seamap.is_navigable(points[:, 0], points[:, 1]).all()
    assert ((points[:, 2] >= 0.0) & (points[:, 2] <= 100.0)).all()
    z = (points[:, :2] - center) / sigma
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=0.08)
    np.testing.assert_allclose(z.std(axis=0), 1.0, atol=0.06)
    np.testing.assert_allclose((np.abs(z) < 1.0).mean(axis=0), 0.6827, atol=0.03)
    np.testing.assert_allclose((np.abs(z) < 2.0).mean(axis=0), 0.9545, atol=0.015)


def test_the_default_gaussian_is_denser_in_the_middle_of_the_water(seamap: SeaMap) -> None:
    centroid, spread = water_spread(seamap)
    uniform = build_world(replace(Scenario(seed=1), graph=replace(GraphConfig(), waypoints=(3000, 3000))))
    gaussian = build_world(replace(Scenario(seed=1), graph=replace(GAUSSIAN, waypoints=(3000, 3000))))

    def near(w: World) -> float:
        """The share of waypoints within one spread of the water's centroid."""
        return float(np.mean(np.linalg.norm((w.nodes_m[:, :2] - centroid) / spread, axis=1) < 1.0))

    assert near(gaussian) > near(uniform) + 0.1
    assert seamap.is_navigable(gaussian.nodes_m[:, 0], gaussian.nodes_m[:, 1]).all()


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_a_gaussian_world_is_a_connected_graph_on_water_with_its_tasks(seed: int) -> None:
    w = build_world(replace(Scenario(seed=seed), graph=GAUSSIAN))
    lo, hi = w.scenario.graph.waypoints
    assert lo <= w.graph.number_of_nodes() <= hi
    assert nx.is_connected(w.graph)
    nodes = w.nodes_m
    edges = np.array(list(w.graph.edges()))
    assert w.seamap.is_navigable(nodes[:, 0], nodes[:, 1]).all()
    assert segments_clear(w.seamap, nodes[edges[:, 0]], nodes[edges[:, 1]]).all()
    assert len(w.task_edges()) == 15


def test_a_gaussian_cloud_off_the_water_is_refused_naming_the_field() -> None:
    text = '[graph]\nlayout = "gaussian"\ngaussian_center_m = [8000, 5000]\ngaussian_sigma_m = [50, 50]\n'
    with pytest.raises(InputError, match=r"graph\.gaussian_center_m"):
        build_world(scenario_from_toml(text))


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('[graph]\nlayout = "gauss"', "graph.layout"),
        ("[graph]\ngaussian_sigma_m = [0, 100]", r"graph.gaussian_sigma_m\[0\]"),
        ("[graph]\ngaussian_center_m = [1]", "graph.gaussian_center_m"),
        ("[tasks]\nseed = -1", "tasks.seed"),
        ("[tasks]\nseed = 1.5", "tasks.seed"),
    ],
)
def test_bad_options_name_the_field(text: str, field: str) -> None:
    with pytest.raises(InputError, match=field):
        scenario_from_toml(text)


def _tasks(w: World) -> list[tuple[float, float, float]]:
    """The tasks' attributes, sorted (whichever edges they are on)."""
    return sorted(
        (t.priority, t.risk_pct, t.duration_s) for _, _, t in w.graph.edges(data="task") if t is not None
    )


def test_a_fixed_task_set_is_the_same_on_every_seed_on_edges_of_each_graph() -> None:
    fixed = replace(TasksConfig(), seed=4)
    worlds = [build_world(replace(Scenario(seed=s), graph=GAUSSIAN, tasks=fixed)) for s in range(1, 6)]
    assert all(_tasks(w) == _tasks(worlds[0]) for w in worlds)
    assert len(set(map(tuple, (w.task_edges() for w in worlds)))) == 5  # placed anew on each graph
    for w in worlds:
        assert all(w.graph.has_edge(u, v) for u, v in w.task_edges())
    # Without the fixed seed every scenario seed draws its own; another fixed seed, another set.
    drawn = [build_world(replace(Scenario(seed=s), graph=GAUSSIAN)) for s in (1, 2)]
    assert _tasks(drawn[0]) != _tasks(drawn[1])
    other = build_world(replace(Scenario(seed=1), graph=GAUSSIAN, tasks=replace(fixed, seed=5)))
    assert _tasks(other) != _tasks(worlds[0])


def test_a_fixed_task_set_changes_only_the_tasks_attributes() -> None:
    # The edges are drawn first from the scenario's own stream, as before: a fixed seed moves
    # neither the graph, nor which edges hold tasks, nor the start, goal and obstacles.
    per_seed = build_world(Scenario(seed=3))
    fixed = build_world(replace(Scenario(seed=3), tasks=replace(TasksConfig(), seed=3)))
    np.testing.assert_array_equal(fixed.nodes_m, per_seed.nodes_m)
    assert fixed.task_edges() == per_seed.task_edges()
    assert (fixed.start, fixed.goal) == (per_seed.start, per_seed.goal)
    np.testing.assert_array_equal(fixed.obstacles.centers_m, per_seed.obstacles.centers_m)
    # Its own stream: equal to the scenario seed, it still draws other tasks than the seed's own.
    assert _tasks(fixed) != _tasks(per_seed)
    for priority, risk, duration in _tasks(fixed):
        assert 1.0 <= priority <= 10.0
        assert 0.0 < risk <= 100.0
        assert 20.0 <= duration <= 200.0
