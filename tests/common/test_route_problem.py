"""The route problem of docs/contracts.md: ``route_problem_from_dict`` and :class:`RouteProblem`."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from auv_mission.common.route_problem import RouteProblem, route_problem_from_dict
from auv_mission.common.validation import InputError

Doc = dict[str, Any]
Mutation = Callable[[Doc], None]

NODES = [[0.0, 0.0, 0.0], [300.0, 0.0, 0.0], [300.0, 400.0, 0.0], [0.0, 400.0, 30.0], [600.0, 400.0, 40.0]]
SPEED = 2.0


def valid_doc() -> Doc:
    """5 nodes, 6 edges; edges 1 and 3 carry tasks, edge 3 an explicit weight."""
    return {
        "nodes": copy.deepcopy(NODES),
        "edges": [
            {"u": 0, "v": 1, "task": None},
            {"u": 1, "v": 2, "task": {"priority": 6.0, "risk": 30.0, "duration_s": 60.0}},
            {"u": 2, "v": 4, "task": None},
            {"u": 0, "v": 3, "task": {"priority": 8.0, "risk": 20.0, "duration_s": 30.0}, "weight": 2.5},
            {"u": 3, "v": 2, "task": None},
            {"u": 1, "v": 4, "task": None},
        ],
        "start": 0,
        "goal": 4,
        "time_budget_s": 600.0,
        "speed_mps": SPEED,
    }


def expected_times(doc: Doc) -> list[float]:
    """Eq. 3 by hand: 3-D length / speed + task duration."""
    out = []
    for edge in doc["edges"]:
        length = math.dist(doc["nodes"][edge["u"]], doc["nodes"][edge["v"]])
        duration = edge["task"]["duration_s"] if edge["task"] else 0.0
        out.append(length / doc["speed_mps"] + duration)
    return out


def assert_same_problem(a: RouteProblem, b: RouteProblem) -> None:
    np.testing.assert_array_equal(a.nodes_m, b.nodes_m)
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_array_equal(a.weights, b.weights)
    np.testing.assert_array_equal(a.has_task, b.has_task)
    np.testing.assert_array_equal(a.priority, b.priority)
    np.testing.assert_array_equal(a.risk_pct, b.risk_pct)
    np.testing.assert_array_equal(a.duration_s, b.duration_s)
    np.testing.assert_array_equal(a.excluded, b.excluded)
    np.testing.assert_array_equal(a.times_s, b.times_s)
    assert (a.start, a.goal) == (b.start, b.goal)
    assert a.time_budget_s == b.time_budget_s
    assert a.speed_mps == b.speed_mps
    assert a.plain_edge_weight == b.plain_edge_weight


# --- a valid document -------------------------------------------------------------------------


def test_valid_document_parses_into_arrays() -> None:
    p = route_problem_from_dict(valid_doc())
    assert (p.node_count, p.edge_count) == (5, 6)
    np.testing.assert_array_equal(p.nodes_m, np.array(NODES))
    np.testing.assert_array_equal(p.edges, [[0, 1], [1, 2], [2, 4], [0, 3], [3, 2], [1, 4]])
    assert p.edges.dtype == np.int64
    np.testing.assert_array_equal(p.has_task, [False, True, False, True, False, False])
    np.testing.assert_array_equal(p.priority, [0, 6, 0, 8, 0, 0])
    np.testing.assert_array_equal(p.risk_pct, [0, 30, 0, 20, 0, 0])
    np.testing.assert_array_equal(p.duration_s, [0, 60, 0, 30, 0, 0])
    assert (p.start, p.goal) == (0, 4)
    assert p.time_budget_s == 600.0
    assert p.speed_mps == SPEED
    assert p.plain_edge_weight == 1.0
    assert not p.excluded.any()
    assert p.excluded.shape == (6,)


def test_weights_are_explicit_else_eq3_with_default_plain_weight() -> None:
    p = route_problem_from_dict(valid_doc())
    # plain: default 1; task: priority / risk = 6 / 30; explicit: 2.5 (not 8 / 20)
    np.testing.assert_allclose(p.weights, [1.0, 0.2, 1.0, 2.5, 1.0, 1.0], rtol=0, atol=1e-12)


def test_plain_edge_weight_applies_to_plain_edges_only() -> None:
    doc = valid_doc()
    doc["plain_edge_weight"] = 0.25
    p = route_problem_from_dict(doc)
    assert p.plain_edge_weight == 0.25
    np.testing.assert_allclose(p.weights, [0.25, 0.2, 0.25, 2.5, 0.25, 0.25], rtol=0, atol=1e-12)


def test_explicit_weight_zero_is_kept() -> None:
    doc = valid_doc()
    doc["edges"][0]["weight"] = 0.0
    doc["edges"][1]["weight"] = 0
    p = route_problem_from_dict(doc)
    assert p.weights[0] == 0.0
    assert p.weights[1] == 0.0
    assert p.weights[2] == 1.0


def test_an_edge_without_task_field_is_plain() -> None:
    doc = valid_doc()
    del doc["edges"][0]["task"]
    p = route_problem_from_dict(doc)
    assert not p.has_task[0]
    assert p.weights[0] == 1.0


def test_times_are_3d_length_over_speed_plus_duration() -> None:
    doc = valid_doc()
    p = route_problem_from_dict(doc)
    np.testing.assert_allclose(p.times_s, expected_times(doc), rtol=1e-12)
    # the z offsets count: edge 0-3 is longer than its horizontal 400 m
    assert p.lengths_m[3] == pytest.approx(math.hypot(400.0, 30.0))
    assert p.times_s[3] == pytest.approx(math.hypot(400.0, 30.0) / SPEED + 30.0)
    assert p.times_s[0] == pytest.approx(150.0)


def test_nodes_may_share_a_position() -> None:
    doc = valid_doc()
    doc["nodes"][4] = list(doc["nodes"][2])
    p = route_problem_from_dict(doc)
    assert p.lengths_m[2] == 0.0
    assert p.times_s[2] == 0.0


def test_integer_numbers_are_accepted() -> None:
    doc = valid_doc()
    doc["nodes"] = [[int(c) for c in node] for node in NODES]
    doc["time_budget_s"] = 600
    doc["speed_mps"] = 2
    doc["edges"][1]["task"] = {"priority": 6, "risk": 30, "duration_s": 60}
    p = route_problem_from_dict(doc)
    assert_same_problem(p, route_problem_from_dict(valid_doc()))


def test_to_dict_round_trips() -> None:
    p = route_problem_from_dict(valid_doc())
    out = p.to_dict()
    assert "excluded_edges" not in out
    assert all("weight" in edge for edge in out["edges"])
    assert_same_problem(route_problem_from_dict(out), p)
    # and through JSON text as well
    assert_same_problem(route_problem_from_dict(json.loads(json.dumps(out))), p)


def test_to_dict_round_trips_plain_weight_and_exclusions() -> None:
    doc = valid_doc()
    doc["plain_edge_weight"] = 0.5
    doc["excluded_edges"] = [[4, 2]]
    p = route_problem_from_dict(doc)
    out = p.to_dict()
    assert out["excluded_edges"] == [[2, 4]]
    assert out["plain_edge_weight"] == 0.5
    assert_same_problem(route_problem_from_dict(json.loads(json.dumps(out))), p)


@pytest.mark.parametrize(
    ("pairs", "mask"),
    [
        ([], [False] * 6),
        ([[0, 1]], [True, False, False, False, False, False]),
        ([[1, 0]], [True, False, False, False, False, False]),
        ([[2, 3], [4, 1]], [False, False, False, False, True, True]),
        ([[0, 3], [3, 0]], [False, False, False, True, False, False]),
    ],
)
def test_excluded_edges_parse_in_either_direction(pairs: list[list[int]], mask: list[bool]) -> None:
    doc = valid_doc()
    doc["excluded_edges"] = pairs
    p = route_problem_from_dict(doc)
    np.testing.assert_array_equal(p.excluded, mask)
    assert p.excluded.dtype == np.bool_


def test_edge_mask_either_direction() -> None:
    p = route_problem_from_dict(valid_doc())
    np.testing.assert_array_equal(p.edge_mask([(2, 1), (0, 3)]), [False, True, False, True, False, False])
    np.testing.assert_array_equal(p.edge_mask([]), [False] * 6)


def test_rerouted_sets_start_budget_and_exclusions_leaving_original() -> None:
    doc = valid_doc()
    doc["excluded_edges"] = [[1, 4]]
    original = route_problem_from_dict(doc)
    before = original.excluded.copy()
    again = original.rerouted(2, [(3, 0), (2, 3)], 250.0)
    assert again is not original
    assert again.start == 2
    assert again.time_budget_s == 250.0
    np.testing.assert_array_equal(again.excluded, [False, False, False, True, True, True])
    # what is not re-routed stays
    assert again.goal == original.goal
    assert again.speed_mps == original.speed_mps
    np.testing.assert_array_equal(again.edges, original.edges)
    np.testing.assert_array_equal(again.weights, original.weights)
    np.testing.assert_array_equal(again.times_s, original.times_s)
    # the original is untouched
    assert original.start == 0
    assert original.time_budget_s == 600.0
    np.testing.assert_array_equal(original.excluded, before)
    np.testing.assert_array_equal(original.excluded, [False, False, False, False, False, True])


def test_rerouted_problem_round_trips() -> None:
    again = route_problem_from_dict(valid_doc()).rerouted(1, [(0, 1)], 400.0)
    back = route_problem_from_dict(json.loads(json.dumps(again.to_dict())))
    assert_same_problem(back, again)
    assert back.start == 1
    assert back.time_budget_s == 400.0


# --- bad input ----------------------------------------------------------------------------------


def put(*path_and_value: Any) -> Mutation:
    """Set the item at the path (keys and indices, all but the last argument) to the last one."""
    *path, value = path_and_value

    def mutate(doc: Doc) -> None:
        target: Any = doc
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return mutate


def drop(*path: str | int) -> Mutation:
    """Delete the item at ``path``."""

    def mutate(doc: Doc) -> None:
        target: Any = doc
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return mutate


def add_edge(edge: dict[str, Any]) -> Mutation:
    def mutate(doc: Doc) -> None:
        doc["edges"].append(edge)

    return mutate


def case(mutation: Mutation, field: str, value_text: str) -> Any:
    return pytest.param(mutation, field, value_text, id=f"{field}={value_text}")


BAD_CASES = [
    # start / goal
    case(put("start", 5), "start", "5"),
    case(put("start", 99), "start", "99"),
    case(put("start", -1), "start", "-1"),
    case(put("start", 1.0), "start", "1.0"),
    case(put("start", 1.5), "start", "1.5"),
    case(put("start", "0"), "start", "'0'"),
    case(put("start", True), "start", "True"),
    case(put("start", False), "start", "False"),
    case(put("start", None), "start", "None"),
    case(put("goal", 5), "goal", "5"),
    case(put("goal", -3), "goal", "-3"),
    case(put("goal", 4.0), "goal", "4.0"),
    case(put("goal", True), "goal", "True"),
    # edges naming unknown nodes
    case(put("edges", 2, "v", 5), "edges[2].v", "5"),
    case(put("edges", 2, "v", -1), "edges[2].v", "-1"),
    case(put("edges", 2, "u", 17), "edges[2].u", "17"),
    case(put("edges", 2, "v", "4"), "edges[2].v", "'4'"),
    case(put("edges", 2, "v", 4.0), "edges[2].v", "4.0"),
    case(put("edges", 2, "v", True), "edges[2].v", "True"),
    # nodes
    case(put("nodes", 1, 0, float("nan")), "nodes[1][0]", "nan"),
    case(put("nodes", 2, 2, float("inf")), "nodes[2][2]", "inf"),
    case(put("nodes", 3, 1, float("-inf")), "nodes[3][1]", "-inf"),
    case(put("nodes", 1, 1, "7"), "nodes[1][1]", "'7'"),
    case(put("nodes", 1, 1, None), "nodes[1][1]", "None"),
    case(put("nodes", 1, 1, True), "nodes[1][1]", "True"),
    case(put("nodes", 1, [300.0, 0.0]), "nodes[1]", "[300.0, 0.0]"),
    case(put("nodes", 1, [300.0, 0.0, 0.0, 1.0]), "nodes[1]", "[300.0, 0.0, 0.0, 1.0]"),
    case(put("nodes", 1, 300.0), "nodes[1]", "300.0"),
    case(put("nodes", 1, {"x": 1}), "nodes[1]", "{'x': 1}"),
    case(put("nodes", []), "nodes", "[]"),
    case(put("nodes", "abc"), "nodes", "'abc'"),
    # speed and budget
    case(put("speed_mps", 0.0), "speed_mps", "0.0"),
    case(put("speed_mps", 0), "speed_mps", "0"),
    case(put("speed_mps", -2.0), "speed_mps", "-2.0"),
    case(put("speed_mps", float("nan")), "speed_mps", "nan"),
    case(put("speed_mps", "2"), "speed_mps", "'2'"),
    case(put("time_budget_s", 0.0), "time_budget_s", "0.0"),
    case(put("time_budget_s", -10.0), "time_budget_s", "-10.0"),
    case(put("time_budget_s", float("inf")), "time_budget_s", "inf"),
    case(put("time_budget_s", True), "time_budget_s", "True"),
    case(put("plain_edge_weight", -1.0), "plain_edge_weight", "-1.0"),
    case(put("plain_edge_weight", float("nan")), "plain_edge_weight", "nan"),
    # task fields
    case(put("edges", 1, "task", "priority", 0), "edges[1].task.priority", "0"),
    case(put("edges", 1, "task", "priority", 11), "edges[1].task.priority", "11"),
    case(put("edges", 1, "task", "priority", 0.5), "edges[1].task.priority", "0.5"),
    case(put("edges", 1, "task", "priority", 10.5), "edges[1].task.priority", "10.5"),
    case(put("edges", 1, "task", "risk", 0), "edges[1].task.risk", "0"),
    case(put("edges", 1, "task", "risk", 101), "edges[1].task.risk", "101"),
    case(put("edges", 1, "task", "risk", -5.0), "edges[1].task.risk", "-5.0"),
    case(put("edges", 3, "task", "duration_s", -1.0), "edges[3].task.duration_s", "-1.0"),
    case(put("edges", 3, "task", "duration_s", float("nan")), "edges[3].task.duration_s", "nan"),
    case(drop("edges", 1, "task", "risk"), "edges[1].task.risk", "None"),
    case(put("edges", 1, "task", 7), "edges[1].task", "7"),
    case(put("edges", 1, "task", [6, 30, 60]), "edges[1].task", "[6, 30, 60]"),
    # explicit weight
    case(put("edges", 3, "weight", -2.5), "edges[3].weight", "-2.5"),
    case(put("edges", 0, "weight", -0.001), "edges[0].weight", "-0.001"),
    case(put("edges", 0, "weight", float("inf")), "edges[0].weight", "inf"),
    case(put("edges", 0, "weight", "1"), "edges[0].weight", "'1'"),
    # self-loops and duplicates
    case(put("edges", 2, "u", 4), "edges[2].v", "4"),
    case(add_edge({"u": 3, "v": 3, "task": None}), "edges[6].v", "3"),
    case(add_edge({"u": 0, "v": 1, "task": None}), "edges[6].v", "1"),
    case(add_edge({"u": 1, "v": 0, "task": None}), "edges[6].v", "0"),
    case(add_edge({"u": 4, "v": 2, "task": None, "weight": 3.0}), "edges[6].v", "2"),
    case(put("edges", 5, {"u": 2, "v": 1, "task": None}), "edges[5].v", "1"),
    # unknown fields
    case(put("colour", "red"), "colour", "'red'"),
    case(put("time_budget", 600.0), "time_budget", "600.0"),
    case(put("edges", 1, "colour", "blue"), "edges[1].colour", "'blue'"),
    case(put("edges", 0, "wieght", 3.0), "edges[0].wieght", "3.0"),
    case(put("edges", 1, "task", "colour", "green"), "edges[1].task.colour", "'green'"),
    case(put("edges", 3, "task", "duration", 30.0), "edges[3].task.duration", "30.0"),
    # missing required fields
    case(drop("nodes"), "nodes", "None"),
    case(drop("edges", 0, "u"), "edges[0].u", "None"),
    case(drop("edges", 4, "v"), "edges[4].v", "None"),
    case(drop("start"), "start", "None"),
    case(drop("goal"), "goal", "None"),
    case(drop("time_budget_s"), "time_budget_s", "None"),
    case(drop("speed_mps"), "speed_mps", "None"),
    # the structure of edges
    case(put("edges", {"u": 0, "v": 1}), "edges", "{'u': 0, 'v': 1}"),
    case(put("edges", 2, [2, 4]), "edges[2]", "[2, 4]"),
    # excluded edges
    case(put("excluded_edges", [[0, 4]]), "excluded_edges[0]", "[0, 4]"),
    case(put("excluded_edges", [[0, 1], [3, 4]]), "excluded_edges[1]", "[3, 4]"),
    case(put("excluded_edges", [[2, 2]]), "excluded_edges[0]", "[2, 2]"),
    case(put("excluded_edges", [[0, 99]]), "excluded_edges[0]", "[0, 99]"),
    case(put("excluded_edges", [[-1, 0]]), "excluded_edges[0]", "[-1, 0]"),
    case(put("excluded_edges", "0-1"), "excluded_edges", "'0-1'"),
    case(put("excluded_edges", {"0": 1}), "excluded_edges", "{'0': 1}"),
    case(put("excluded_edges", 3), "excluded_edges", "3"),
    case(put("excluded_edges", [0, 1]), "excluded_edges[0]", "0"),
    case(put("excluded_edges", [[0]]), "excluded_edges[0]", "[0]"),
    case(put("excluded_edges", [[0, 1, 2]]), "excluded_edges[0]", "[0, 1, 2]"),
    case(put("excluded_edges", [[0, "1"]]), "excluded_edges[0]", "[0, '1']"),
    case(put("excluded_edges", [[0, 1.0]]), "excluded_edges[0]", "[0, 1.0]"),
    case(put("excluded_edges", [[True, 0]]), "excluded_edges[0]", "[True, 0]"),
]


@pytest.mark.parametrize(("mutation", "field", "value_text"), BAD_CASES)
def test_bad_input_names_field_and_value(mutation: Mutation, field: str, value_text: str) -> None:
    doc = valid_doc()
    mutation(doc)
    with pytest.raises(InputError) as info:
        route_problem_from_dict(doc)
    assert info.value.field == field
    text = str(info.value)
    assert value_text in text
    assert text.startswith(f"{field} = {value_text}: "), text
    assert "\n" not in text


def test_bad_cases_leave_the_valid_document_valid() -> None:
    """The table mutates copies: the document it starts from is valid."""
    route_problem_from_dict(valid_doc())


@pytest.mark.parametrize("data", [None, [], "nodes", 3, [[0.0, 0.0, 0.0]]])
def test_a_document_that_is_not_a_table(data: object) -> None:
    with pytest.raises(InputError) as info:
        route_problem_from_dict(data)
    assert info.value.field == "<root>"
    assert repr(data) in str(info.value)


def test_input_error_is_a_value_error() -> None:
    doc = valid_doc()
    doc["start"] = 9
    with pytest.raises(ValueError, match=r"^start = 9: must be a node index in \[0, 4\]$"):
        route_problem_from_dict(doc)


def test_parsing_does_not_change_the_document() -> None:
    doc = valid_doc()
    doc["excluded_edges"] = [[1, 0]]
    before = copy.deepcopy(doc)
    route_problem_from_dict(doc)
    assert doc == before


def test_a_mis_shaped_exclusion_mask_is_an_error_not_ignored() -> None:
    problem = route_problem_from_dict(valid_doc())
    with pytest.raises(ValueError, match="excluded has shape"):
        replace(problem, excluded=np.zeros(problem.edge_count + 1, dtype=bool))


# -- directed times -----------------------------------------------------------------------------
def directed_doc() -> Doc:
    doc = valid_doc()
    for e, edge in enumerate(doc["edges"]):
        edge["travel_s"] = 100.0 + e
        edge["travel_back_s"] = 200.0 + e
    return doc


def test_travel_back_s_gives_each_direction_its_own_time() -> None:
    p = route_problem_from_dict(directed_doc())
    assert p.directed
    durations = np.array([0.0, 60.0, 0.0, 30.0, 0.0, 0.0])
    np.testing.assert_allclose(p.times_s, 100.0 + np.arange(6) + durations)
    np.testing.assert_allclose(p.times_back_s, 200.0 + np.arange(6) + durations)
    assert p.time_of_s(1, 2) == 161.0
    assert p.time_of_s(2, 1) == 261.0
    assert_same_problem(route_problem_from_dict(p.to_dict()), p)
    np.testing.assert_array_equal(route_problem_from_dict(p.to_dict()).times_back_s, p.times_back_s)
    # Re-routing keeps both directions.
    np.testing.assert_array_equal(p.rerouted(1, [(0, 1)], 300.0).times_back_s, p.times_back_s)


def test_without_travel_back_s_both_directions_take_the_same_time() -> None:
    p = route_problem_from_dict(valid_doc())
    assert not p.directed
    np.testing.assert_array_equal(p.times_back_s, p.times_s)
    assert p.time_of_s(2, 1) == p.time_of_s(1, 2)


def test_travel_back_s_without_travel_s_or_on_some_edges_only_is_an_error() -> None:
    doc = valid_doc()
    doc["edges"][2]["travel_back_s"] = 10.0
    with pytest.raises(InputError) as err:
        route_problem_from_dict(doc)
    assert err.value.field == "edges[2].travel_back_s"
    doc = directed_doc()
    del doc["edges"][4]["travel_back_s"]
    with pytest.raises(InputError) as err:
        route_problem_from_dict(doc)
    assert err.value.field == "edges[4].travel_back_s"
    doc = directed_doc()
    doc["edges"][0]["travel_back_s"] = -1.0
    with pytest.raises(InputError) as err:
        route_problem_from_dict(doc)
    assert err.value.field == "edges[0].travel_back_s"
