"""Scenario loading and validation: every bad input names its dotted field and its value."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from auv_mission.cli import main
from auv_mission.common.currents import CurrentField, LambField
from auv_mission.common.scenario import (
    GraphConfig,
    ObstacleSpec,
    Scenario,
    TaskSpec,
    VortexSpec,
)
from auv_mission.common.scenario_reader import load_scenario, scenario_from_dict
from auv_mission.common.validation import InputError
from auv_mission.services.world.graph import Task
from auv_mission.services.world.model import build_world


def lamb(field: CurrentField) -> LambField:
    """The field as eq. 5's vortices (what these scenarios make)."""
    assert isinstance(field, LambField)
    return field


# Three nodes in open water of the default box (its west half is Gulf St Vincent).
NODES3 = [[500.0, 1000.0, 10.0], [1500.0, 4000.0, 20.0], [2500.0, 8000.0, 30.0]]


def _graph3(**extra: Any) -> dict[str, Any]:
    return {"graph": {"nodes": NODES3, "edges": [[0, 1], [1, 2]]}, **extra}


def _task(edge: list[int]) -> dict[str, Any]:
    return {"edge": edge, "priority": 5, "risk_pct": 50, "duration_s": 30}


def _assert_names(exc: InputError, field: str, value_text: str) -> None:
    """The error's field is ``field`` and its text reads ``<field> = <...value...>: <why>``."""
    message = str(exc)
    assert exc.field == field, message
    assert message.startswith(f"{field} = "), message
    assert value_text in message.removeprefix(f"{field} = "), message


# --- defaults and the seed override -------------------------------------------------------------


def test_load_scenario_none_is_the_default() -> None:
    assert load_scenario(None) == Scenario()
    assert load_scenario() == Scenario()


def test_empty_dict_and_empty_file_are_the_default(tmp_path: Path) -> None:
    path = tmp_path / "empty.toml"
    path.write_text("", encoding="utf-8")
    assert scenario_from_dict({}) == Scenario()
    assert load_scenario(path) == Scenario()


@pytest.mark.parametrize("seed", [0, 7, 123_456])
def test_seed_override_replaces_only_the_seed(seed: int) -> None:
    assert load_scenario(None, seed=seed) == replace(Scenario(), seed=seed)


def test_seed_override_beats_the_file_seed(tmp_path: Path) -> None:
    path = tmp_path / "seeded.toml"
    path.write_text('name = "seeded"\nseed = 3\n', encoding="utf-8")
    assert load_scenario(path).seed == 3
    overridden = load_scenario(path, seed=9)
    assert overridden.seed == 9
    assert overridden.name == "seeded"


def test_seed_override_changes_the_random_streams() -> None:
    a = load_scenario(None, seed=1).rng("graph").random(4)
    b = load_scenario(None, seed=2).rng("graph").random(4)
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(a, load_scenario(None, seed=1).rng("graph").random(4))


@pytest.mark.parametrize("seed", [-1, -1000])
def test_negative_seed_override_names_seed_option(seed: int) -> None:
    with pytest.raises(InputError) as info:
        load_scenario(None, seed=seed)
    _assert_names(info.value, "--seed", str(seed))
    assert info.value.value == seed


# --- bad scenarios as dicts ---------------------------------------------------------------------

BAD_DICTS: list[tuple[str, object, str, str]] = [
    # (case id, document, field, text of the value in the message)
    ("unknown top-level table", {"mapp": {"cell_m": 5}}, "mapp", "{'cell_m': 5}"),
    ("unknown top-level field", {"sed": 3}, "sed", "3"),
    ("unknown nested field", {"map": {"cel_m": 25}}, "map.cel_m", "25"),
    ("unknown field in a section", {"vehicle": {"speed": 2.0}}, "vehicle.speed", "2.0"),
    (
        "unknown field in a listed obstacle",
        {"obstacles": {"obstacles": [{"center_m": [1, 2, 3], "radius_m": 5, "apear_time_s": 10}]}},
        "obstacles.obstacles[0].apear_time_s",
        "10",
    ),
    ("table is not a table", {"map": 5}, "map", "5"),
    ("string for a number", {"vehicle": {"speed_mps": "fast"}}, "vehicle.speed_mps", "'fast'"),
    ("quoted number", {"map": {"cell_m": "50"}}, "map.cell_m", "'50'"),
    ("bool for a number", {"mission": {"time_budget_s": True}}, "mission.time_budget_s", "True"),
    ("float for an integer", {"seed": 1.5}, "seed", "1.5"),
    ("string for a list", {"graph": {"nodes": "none"}}, "graph.nodes", "'none'"),
    ("infinite number", {"map": {"cell_m": math.inf}}, "map.cell_m", "inf"),
    ("nan number", {"vehicle": {"speed_mps": math.nan}}, "vehicle.speed_mps", "nan"),
    ("-inf in an interval", {"currents": {"radius_m": [-math.inf, 100]}}, "currents.radius_m[0]", "-inf"),
    ("negative cell", {"map": {"cell_m": -5}}, "map.cell_m", "-5"),
    ("zero speed", {"vehicle": {"speed_mps": 0}}, "vehicle.speed_mps", "0"),
    ("negative file seed", {"seed": -1}, "seed", "-1"),
    ("priority below 1", {"tasks": {"priority": [0, 5]}}, "tasks.priority[0]", "0"),
    ("priority 0.5", {"tasks": {"priority": [0.5, 5]}}, "tasks.priority[0]", "0.5"),
    ("priority above 10", {"tasks": {"priority": [1, 12]}}, "tasks.priority[1]", "12"),
    ("latitude out of range", {"map": {"center_lat_deg": 91}}, "map.center_lat_deg", "91"),
    ("cell too coarse", {"map": {"cell_m": 5000}}, "map.cell_m", "5000"),
    ("inverted radius interval", {"currents": {"radius_m": [300, 100]}}, "currents.radius_m", "[300, 100]"),
    (
        "inverted obstacle radius interval",
        {"obstacles": {"radius_m": [150, 50]}},
        "obstacles.radius_m",
        "[150, 50]",
    ),
    ("interval of three", {"tasks": {"duration_s": [1, 2, 3]}}, "tasks.duration_s", "[1, 2, 3]"),
    ("bad weight model", {"tasks": {"weight_model": "foo"}}, "tasks.weight_model", "'foo'"),
    ("sudden above count", {"obstacles": {"count": 3, "sudden": 5}}, "obstacles.sudden", "5"),
    ("start equals goal", {"graph": {"start": 4, "goal": 4}}, "graph.goal", "4"),
    (
        "listed start equals goal",
        {"graph": {"nodes": NODES3, "edges": [[0, 1], [1, 2]], "start": 2, "goal": 2}},
        "graph.goal",
        "2",
    ),
    (
        "edge to a missing node",
        {"graph": {"nodes": NODES3, "edges": [[0, 1], [1, 5]]}},
        "graph.edges[1]",
        "[1, 5]",
    ),
    (
        "edge to node == len(nodes)",
        {"graph": {"nodes": NODES3, "edges": [[3, 0]]}},
        "graph.edges[0]",
        "[3, 0]",
    ),
    ("self-loop edge", {"graph": {"nodes": NODES3, "edges": [[0, 1], [2, 2]]}}, "graph.edges[1]", "[2, 2]"),
    ("edges without nodes", {"graph": {"edges": [[0, 1]]}}, "graph.edges", "[0, 1]"),
    (
        "listed start beyond nodes",
        {"graph": {"nodes": NODES3, "edges": [[0, 1], [1, 2]], "start": 3}},
        "graph.start",
        "3",
    ),
    (
        "task on an edge not in graph.edges",
        _graph3(tasks={"tasks": [_task([0, 2])]}),
        "tasks.tasks[0].edge",
        "[0, 2]",
    ),
    (
        "two tasks on one edge",
        _graph3(tasks={"tasks": [_task([0, 1]), _task([1, 2]), _task([1, 0])]}),
        "tasks.tasks[2].edge",
        "[1, 0]",
    ),
    (
        "listed task without listed graph",
        {"tasks": {"tasks": [_task([0, 1])]}},
        "tasks.tasks",
        "listed tasks",
    ),
    (
        "listed task risk of 0",
        _graph3(tasks={"tasks": [{**_task([0, 1]), "risk_pct": 0}]}),
        "tasks.tasks[0].risk_pct",
        "0",
    ),
    (
        "obstacle east of the box",
        {"obstacles": {"obstacles": [{"center_m": [12_000, 500, 10], "radius_m": 50}]}},
        "obstacles.obstacles[0].center_m",
        "12000",
    ),
    (
        "obstacle south of the box",
        {
            "obstacles": {
                "obstacles": [
                    {"center_m": [1000, 1000, 10], "radius_m": 50},
                    {"center_m": [1000, -1, 10], "radius_m": 50},
                ]
            }
        },
        "obstacles.obstacles[1].center_m",
        "-1",
    ),
    ("graph depth deeper than the vehicle may go", {"graph": {"depth_m": [0, 150]}}, "graph.depth_m", "150"),
    ("graph depth above the surface", {"graph": {"depth_m": [-10, 50]}}, "graph.depth_m", "-10"),
    (
        "vehicle limits exclude the default graph depth",
        {"vehicle": {"z_min_m": 20}},
        "graph.depth_m",
        "[0.0, 100.0]",
    ),
    (
        "obstacle depth outside vehicle limits",
        {"obstacles": {"depth_m": [0, 300]}},
        "obstacles.depth_m",
        "300",
    ),
    (
        "listed node deeper than the vehicle",
        {"graph": {"nodes": [[500, 1000, 10], [1500, 4000, 120]], "edges": [[0, 1]]}},
        "graph.nodes[1]",
        "120",
    ),
    (
        "listed node outside the box",
        {"graph": {"nodes": [[500, 1000, 10], [1500, 10_500, 20]], "edges": [[0, 1]]}},
        "graph.nodes[1]",
        "10500",
    ),
    ("z_max below z_min", {"vehicle": {"z_min_m": 50, "z_max_m": 40}}, "vehicle.z_max_m", "40"),
]


@pytest.mark.parametrize(
    ("document", "field", "value_text"),
    [pytest.param(doc, field, text, id=case) for case, doc, field, text in BAD_DICTS],
)
def test_bad_scenario_dict_names_field_and_value(document: object, field: str, value_text: str) -> None:
    with pytest.raises(InputError) as info:
        scenario_from_dict(document)
    _assert_names(info.value, field, value_text)


def test_input_error_is_a_value_error() -> None:
    with pytest.raises(ValueError, match=r"^map\.cell_m = -5: must be > 0$"):
        scenario_from_dict({"map": {"cell_m": -5}})


def test_a_valid_listed_dict_parses_to_specs() -> None:
    scenario = scenario_from_dict(
        _graph3(
            tasks={"tasks": [_task([1, 0])]},
            obstacles={"obstacles": [{"center_m": [1000, 2000, 30], "radius_m": 60, "appear_time_s": 5}]},
            currents={"vortices": [{"center_m": [100, 200], "radius_m": 300, "strength_m2ps": -40}]},
        )
    )
    assert scenario.graph == replace(
        GraphConfig(), nodes=tuple((x, y, z) for x, y, z in NODES3), edges=((0, 1), (1, 2))
    )
    assert scenario.tasks.tasks == (TaskSpec((1, 0), 5.0, 50.0, 30.0),)
    assert scenario.obstacles.obstacles == (ObstacleSpec((1000.0, 2000.0, 30.0), 60.0, 5.0),)
    assert scenario.currents.vortices == (VortexSpec((100.0, 200.0), 300.0, -40.0),)


# --- bad scenario files -------------------------------------------------------------------------

BAD_FILES: list[tuple[str, str, str, str]] = [
    # (case id, TOML text, field, text of the value in the message)
    ("unknown table", "[mapp]\ncell_m = 5\n", "mapp", "{'cell_m': 5}"),
    ("typo in map", "[map]\ncel_m = 25\n", "map.cel_m", "25"),
    ("string for a number", '[vehicle]\nspeed_mps = "2"\n', "vehicle.speed_mps", "'2'"),
    ("toml inf", "[map]\ncell_m = inf\n", "map.cell_m", "inf"),
    ("toml nan", "[vehicle]\nspeed_mps = nan\n", "vehicle.speed_mps", "nan"),
    ("toml -inf in interval", "[tasks]\nduration_s = [0, -inf]\n", "tasks.duration_s[1]", "-inf"),
    ("negative cell", "[map]\ncell_m = -5\n", "map.cell_m", "-5"),
    ("zero speed", "[vehicle]\nspeed_mps = 0\n", "vehicle.speed_mps", "0"),
    ("priority 0", "[tasks]\npriority = [0, 5]\n", "tasks.priority[0]", "0"),
    ("inverted radius", "[currents]\nradius_m = [300, 100]\n", "currents.radius_m", "[300, 100]"),
    ("bad choice", '[tasks]\nweight_model = "foo"\n', "tasks.weight_model", "'foo'"),
    ("sudden above count", "[obstacles]\ncount = 1\nsudden = 2\n", "obstacles.sudden", "2"),
    ("start == goal", "[graph]\nstart = 3\ngoal = 3\n", "graph.goal", "3"),
    (
        "missing node",
        "[graph]\nnodes = [[500, 1000, 10], [900, 2000, 10]]\nedges = [[0, 1], [1, 2]]\n",
        "graph.edges[1]",
        "[1, 2]",
    ),
    (
        "task off the graph",
        "[graph]\nnodes = [[500, 1000, 10], [900, 2000, 10], [1500, 3000, 10]]\nedges = [[0, 1], [1, 2]]\n"
        "[[tasks.tasks]]\nedge = [2, 0]\npriority = 3\nrisk_pct = 10\nduration_s = 20\n",
        "tasks.tasks[0].edge",
        "[2, 0]",
    ),
    (
        "two tasks on an edge",
        "[graph]\nnodes = [[500, 1000, 10], [900, 2000, 10]]\nedges = [[0, 1]]\n"
        "[[tasks.tasks]]\nedge = [0, 1]\npriority = 3\nrisk_pct = 10\nduration_s = 20\n"
        "[[tasks.tasks]]\nedge = [0, 1]\npriority = 4\nrisk_pct = 20\nduration_s = 30\n",
        "tasks.tasks[1].edge",
        "[0, 1]",
    ),
    (
        "obstacle outside the box",
        "[[obstacles.obstacles]]\ncenter_m = [500, 20000, 10]\nradius_m = 50\n",
        "obstacles.obstacles[0].center_m",
        "20000",
    ),
    ("graph depth too deep", "[graph]\ndepth_m = [10, 250]\n", "graph.depth_m", "250"),
]


@pytest.mark.parametrize(
    ("text", "field", "value_text"),
    [pytest.param(text, field, value, id=case) for case, text, field, value in BAD_FILES],
)
def test_bad_scenario_file_names_field_and_value(
    tmp_path: Path, text: str, field: str, value_text: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_scenario(path)
    _assert_names(info.value, field, value_text)


@pytest.mark.parametrize(
    "text",
    [
        "map = [\n",
        "[map]\ncell_m = 5 5\n",
        "[map]\ncell_m = 50\n[map]\ncell_m = 60\n",
        'name = "unterminated\n',
    ],
)
def test_invalid_toml_names_the_scenario_option(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, text: str
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("broken.toml").write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_scenario("broken.toml")
    _assert_names(info.value, "--scenario", "'broken.toml'")
    assert "not valid TOML" in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_file_names_the_scenario_option(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError) as info:
        load_scenario(Path("nowhere.toml"))
    _assert_names(info.value, "--scenario", "'nowhere.toml'")
    assert "no such file" in str(info.value)


def test_missing_file_message_names_the_whole_path(tmp_path: Path) -> None:
    """An absolute path (as a user or a script passes it) must be named in full, file name included."""
    path = tmp_path / "missions" / "gulf_st_vincent" / "port_adelaide_survey.toml"
    with pytest.raises(InputError) as info:
        load_scenario(path)
    assert info.value.field == "--scenario"
    assert info.value.value == str(path)
    assert str(path) in str(info.value)


def test_directory_as_scenario_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError) as info:
        load_scenario(tmp_path)
    assert info.value.field == "--scenario"
    assert info.value.value == str(tmp_path)


# --- the command line ---------------------------------------------------------------------------

CLI_CASES: list[tuple[str, str, str, str]] = [
    ("negative cell", "[map]\ncell_m = -5\n", "map.cell_m", "-5"),
    ("typo", "[map]\ncel_m = 25\n", "map.cel_m", "25"),
    ("toml inf", "[vehicle]\nspeed_mps = inf\n", "vehicle.speed_mps", "inf"),
    ("bad choice", '[tasks]\nweight_model = "foo"\n', "tasks.weight_model", "'foo'"),
    ("inverted interval", "[currents]\nradius_m = [300, 100]\n", "currents.radius_m", "[300, 100]"),
    ("invalid toml", "map = [\n", "--scenario", "'bad.toml'"),
    (
        "disconnected listed graph (found while building the world)",
        "[graph]\nnodes = [[500, 1000, 10], [900, 2000, 10], [1500, 3000, 10], [2000, 5000, 10]]\n"
        "edges = [[0, 1], [2, 3]]\n",
        "graph.edges",
        "'2 edges'",
    ),
]


@pytest.mark.parametrize(
    ("text", "field", "value_text"),
    [pytest.param(text, field, value, id=case) for case, text, field, value in CLI_CASES],
)
def test_cli_bad_scenario_exits_2_with_one_line(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    text: str,
    field: str,
    value_text: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("bad.toml").write_text(text, encoding="utf-8")
    assert main(["world", "info", "--scenario", "bad.toml"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert err.endswith("\n")
    assert f"{field} = " in lines[0]
    assert value_text in lines[0].split(f"{field} = ", 1)[1]


def test_cli_bad_scenario_absolute_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[vehicle]\nspeed_mps = 0\n", encoding="utf-8")
    assert main(["world", "info", "--scenario", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1
    assert "vehicle.speed_mps = 0" in err


def test_cli_missing_scenario_exits_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["world", "info", "--scenario", "absent.toml"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1
    assert "--scenario = 'absent.toml'" in err


def test_cli_negative_seed_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["world", "info", "--seed", "-3"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1
    assert "--seed = -3" in err


# --- a listed scenario end to end ---------------------------------------------------------------

LISTED_NODES = [
    (500.0, 1000.0, 10.0),
    (2500.0, 1500.0, 20.0),
    (1500.0, 4000.0, 30.0),
    (800.0, 6500.0, 40.0),
    (2200.0, 9000.0, 50.0),
]
LISTED_EDGES = [(0, 1), (0, 2), (2, 1), (2, 3), (3, 4)]

LISTED_TOML = """
name = "listed"
description = "five waypoints in the west of the box"
seed = 5

[graph]
nodes = [[500, 1000, 10], [2500, 1500, 20], [1500, 4000, 30], [800, 6500, 40], [2200, 9000, 50]]
edges = [[0, 1], [0, 2], [2, 1], [2, 3], [3, 4]]
start = 0
goal = 4

[tasks]
weight_model = "paper"

[[tasks.tasks]]
edge = [1, 2]
priority = 7
risk_pct = 25
duration_s = 60

[[tasks.tasks]]
edge = [3, 4]
priority = 2.5
risk_pct = 80
duration_s = 120

[[obstacles.obstacles]]
center_m = [1200, 3000, 25]
radius_m = 80

[[obstacles.obstacles]]
center_m = [1800, 7000, 40]
radius_m = 120
appear_time_s = 900

[[currents.vortices]]
center_m = [1500, 5000]
radius_m = 600
strength_m2ps = 40

[[currents.vortices]]
center_m = [-300, 2000]
radius_m = 900
strength_m2ps = -25.5
"""


@pytest.fixture
def listed_path(tmp_path: Path) -> Path:
    path = tmp_path / "listed.toml"
    path.write_text(LISTED_TOML, encoding="utf-8")
    return path


def test_listed_scenario_builds_exactly_that_world(listed_path: Path) -> None:
    scenario = load_scenario(listed_path)
    assert scenario.name == "listed"
    assert scenario.seed == 5
    world = build_world(scenario)

    graph = world.graph
    assert sorted(graph.nodes) == list(range(len(LISTED_NODES)))
    for i, pos in enumerate(LISTED_NODES):
        assert graph.nodes[i]["pos"] == pos
    np.testing.assert_array_equal(world.nodes_m, np.array(LISTED_NODES))
    assert {frozenset(e) for e in graph.edges} == {frozenset(e) for e in LISTED_EDGES}
    assert graph.number_of_edges() == len(LISTED_EDGES)
    assert (world.start, world.goal) == (0, 4)
    assert all(world.seamap.is_navigable(world.nodes_m[:, 0], world.nodes_m[:, 1]))

    assert world.task_edges() == [(1, 2), (3, 4)]
    assert graph.edges[1, 2]["task"] == Task(7.0, 25.0, 60.0)
    assert graph.edges[3, 4]["task"] == Task(2.5, 80.0, 120.0)
    assert graph.edges[1, 2]["weight"] == pytest.approx(7.0 / 25.0)
    assert graph.edges[3, 4]["weight"] == pytest.approx(2.5 / 80.0)
    for u, v in [(0, 1), (0, 2), (2, 3)]:
        assert graph.edges[u, v]["task"] is None
        assert graph.edges[u, v]["weight"] == scenario.tasks.plain_edge_weight
    length = float(np.linalg.norm(np.subtract(LISTED_NODES[1], LISTED_NODES[2])))
    assert graph.edges[1, 2]["length_m"] == pytest.approx(length)
    assert graph.edges[1, 2]["time_s"] == pytest.approx(length / scenario.vehicle.speed_mps + 60.0)

    np.testing.assert_array_equal(world.obstacles.centers_m, [[1200, 3000, 25], [1800, 7000, 40]])
    np.testing.assert_array_equal(world.obstacles.radii_m, [80, 120])
    np.testing.assert_array_equal(world.obstacles.appear_time_s, [0, 900])

    np.testing.assert_array_equal(lamb(world.currents).centers_m, [[1500, 5000], [-300, 2000]])
    np.testing.assert_array_equal(lamb(world.currents).radii_m, [600, 900])
    np.testing.assert_array_equal(lamb(world.currents).strengths_m2ps, [40, -25.5])
    assert lamb(world.currents_known).count == 2

    problem = world.route_problem().to_dict()
    assert problem["start"] == 0
    assert problem["goal"] == 4
    assert problem["nodes"] == [list(p) for p in LISTED_NODES]
    edges = problem["edges"]
    assert isinstance(edges, list)
    assert len(edges) == len(LISTED_EDGES)


def test_listed_scenario_through_the_cli(listed_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["world", "info", "--scenario", str(listed_path), "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    summary = json.loads(out)
    assert summary["scenario"] == "listed"
    assert summary["seed"] == 5
    assert summary["graph"]["waypoints"] == 5
    assert summary["graph"]["edges"] == 5
    assert summary["graph"]["connected"] is True
    assert (summary["graph"]["start"], summary["graph"]["goal"]) == (0, 4)
    assert summary["tasks"]["count"] == 2
    assert summary["tasks"]["weight_model"] == "paper"
    assert summary["obstacles"] == {"count": 2, "sudden": 1}
    assert summary["currents"]["vortices"] == 2


def test_listed_scenario_is_independent_of_the_seed(listed_path: Path) -> None:
    a = build_world(load_scenario(listed_path, seed=1))
    b = build_world(load_scenario(listed_path, seed=2))
    np.testing.assert_array_equal(a.nodes_m, b.nodes_m)
    assert sorted(a.graph.edges) == sorted(b.graph.edges)
    assert a.task_edges() == b.task_edges()
    np.testing.assert_array_equal(a.obstacles.centers_m, b.obstacles.centers_m)
    np.testing.assert_array_equal(lamb(a.currents).centers_m, lamb(b.currents).centers_m)


def test_listed_node_on_land_names_the_node() -> None:
    document = {"graph": {"nodes": [*NODES3, [8500.0, 2000.0, 10.0]], "edges": [[0, 1], [1, 2], [2, 3]]}}
    scenario = scenario_from_dict({**document, "tasks": {"count": 1}, "obstacles": {"count": 0}})
    with pytest.raises(InputError) as info:
        build_world(scenario)
    _assert_names(info.value, "graph.nodes[3]", "8500.0")
    assert "navigable water" in str(info.value)


def test_no_obstacles_needs_no_sudden_override() -> None:
    scenario = scenario_from_dict({"obstacles": {"count": 0}})
    assert (scenario.obstacles.count, scenario.obstacles.sudden) == (0, 0)
    assert scenario_from_dict({"obstacles": {"count": 1}}).obstacles.sudden == 1
    with pytest.raises(InputError, match=r"obstacles\.sudden"):
        scenario_from_dict({"obstacles": {"count": 1, "sudden": 2}})
