"""``auv-mission route PROBLEM.json``: what docs/contracts.md promises of it."""

from __future__ import annotations

import copy
import json
from itertools import pairwise
from pathlib import Path
from typing import Any

import pytest

from auv_mission.cli import main
from auv_mission.common.route_problem import RouteProblem, route_problem_from_dict

PLANNERS = ("de", "exact")
CONTRACT_KEYS = {"nodes", "weight", "time_s", "tasks", "feasible", "cpu_s", "optimal"}

SMALL: dict[str, Any] = {
    "nodes": [
        [0.0, 0.0, 0.0],
        [300.0, 0.0, 0.0],
        [300.0, 400.0, 0.0],
        [0.0, 400.0, 30.0],
        [600.0, 400.0, 40.0],
    ],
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
    # binds: 0-3-2-4 (weight 4.5, 532.6 s) fits, 0-3-2-1-4 (weight 4.7, 892.1 s) does not
    "time_budget_s": 600.0,
    "speed_mps": 2.0,
}
BEST_ROUTE = [0, 3, 2, 4]
BEST_WEIGHT = 4.5


def small(**changes: Any) -> dict[str, Any]:
    doc = copy.deepcopy(SMALL)
    doc.update(changes)
    return doc


def write(tmp_path: Path, doc: dict[str, Any], name: str = "problem.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def run_json(argv: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    """Run with ``--json``: exit 0 and exactly one JSON document (one line) on stdout."""
    assert main([*argv, "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.out.endswith("\n")
    assert captured.out.count("\n") == 1, captured.out
    doc = json.loads(captured.out)
    assert isinstance(doc, dict)
    return doc


def simple_paths(problem: RouteProblem) -> list[list[int]]:
    """Every simple path from start to goal (brute force: the problem is small)."""
    out: list[list[int]] = []

    def walk(path: list[int]) -> None:
        if path[-1] == problem.goal:
            out.append(path)
            return
        for u, v in problem.edges.tolist():
            for a, b in ((u, v), (v, u)):
                if a == path[-1] and b not in path:
                    walk([*path, b])

    walk([problem.start])
    return out


def edge_index(problem: RouteProblem, a: int, b: int) -> int:
    for e, (u, v) in enumerate(problem.edges.tolist()):
        if {u, v} == {a, b}:
            return e
    raise AssertionError(f"no edge {a}-{b}")


def totals(problem: RouteProblem, route: list[int]) -> tuple[float, float, int]:
    """(weight, time_s, tasks) of ``route`` summed by hand."""
    edges = [edge_index(problem, a, b) for a, b in pairwise(route)]
    return (
        float(sum(problem.weights[e] for e in edges)),
        float(sum(problem.times_s[e] for e in edges)),
        int(sum(bool(problem.has_task[e]) for e in edges)),
    )


def assert_valid_route(doc: dict[str, Any], problem: RouteProblem) -> None:
    route = doc["nodes"]
    assert doc["feasible"] is True
    assert all(type(v) is int for v in route)
    assert route[0] == problem.start
    assert route[-1] == problem.goal
    assert len(set(route)) == len(route), "a route visits no node twice"
    weight, time_s, tasks = totals(problem, route)
    assert doc["weight"] == pytest.approx(weight, rel=1e-9)
    assert doc["time_s"] == pytest.approx(time_s, rel=1e-9)
    assert doc["tasks"] == tasks
    assert doc["time_s"] <= problem.time_budget_s
    assert isinstance(doc["cpu_s"], float)
    assert doc["cpu_s"] >= 0.0


# --- the JSON document --------------------------------------------------------------------------


def test_brute_force_agrees_with_the_comment_on_small() -> None:
    """The fixture is what its comment says: the budget rules out the heaviest route."""
    problem = route_problem_from_dict(SMALL)
    fitting = [r for r in simple_paths(problem) if totals(problem, r)[1] <= problem.time_budget_s]
    best = max(fitting, key=lambda r: totals(problem, r)[0])
    assert best == BEST_ROUTE
    assert totals(problem, best)[0] == pytest.approx(BEST_WEIGHT)
    heaviest = max(simple_paths(problem), key=lambda r: totals(problem, r)[0])
    assert totals(problem, heaviest)[1] > problem.time_budget_s


@pytest.mark.parametrize("planner", PLANNERS)
def test_json_has_exactly_the_contract_keys(
    planner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, SMALL)
    doc = run_json(["route", str(path), "--planner", planner], capsys)
    assert set(doc) == CONTRACT_KEYS
    assert_valid_route(doc, route_problem_from_dict(SMALL))
    assert isinstance(doc["optimal"], bool)


def test_exact_planner_is_optimal_on_a_small_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, SMALL)
    doc = run_json(["route", str(path), "--planner", "exact"], capsys)
    assert doc["optimal"] is True
    assert doc["nodes"] == BEST_ROUTE
    assert doc["weight"] == pytest.approx(BEST_WEIGHT)
    assert doc["tasks"] == 1


def test_de_planner_never_claims_optimal(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, SMALL)
    doc = run_json(["route", str(path), "--planner", "de"], capsys)
    assert doc["optimal"] is False
    assert doc["weight"] <= BEST_WEIGHT + 1e-9


def test_de_is_the_default_planner(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, SMALL)
    default = run_json(["route", str(path)], capsys)
    de = run_json(["route", str(path), "--planner", "de"], capsys)
    assert default["optimal"] is False
    assert default["nodes"] == de["nodes"]


@pytest.mark.parametrize("planner", PLANNERS)
def test_excluded_edges_are_not_used(
    planner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = small(excluded_edges=[[3, 0]])
    path = write(tmp_path, doc)
    out = run_json(["route", str(path), "--planner", planner], capsys)
    problem = route_problem_from_dict(doc)
    assert_valid_route(out, problem)
    assert 3 not in out["nodes"]  # 0-3 was node 3's way in from the start
    if planner == "exact":
        assert out["nodes"] == [0, 1, 2, 4]
        assert out["weight"] == pytest.approx(2.2)


@pytest.mark.parametrize("planner", PLANNERS)
def test_a_larger_budget_allows_the_heavier_route(
    planner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = small(time_budget_s=1000.0)
    out = run_json(["route", str(write(tmp_path, doc)), "--planner", planner], capsys)
    assert_valid_route(out, route_problem_from_dict(doc))
    if planner == "exact":
        assert out["nodes"] == [0, 3, 2, 1, 4]
        assert out["weight"] == pytest.approx(4.7)
        assert out["tasks"] == 2


@pytest.mark.parametrize("planner", PLANNERS)
def test_a_route_taking_exactly_the_budget_is_feasible(
    planner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    problem = route_problem_from_dict(SMALL)
    doc = small(time_budget_s=totals(problem, BEST_ROUTE)[1])
    out = run_json(["route", str(write(tmp_path, doc)), "--planner", planner], capsys)
    assert out["feasible"] is True
    assert out["time_s"] <= doc["time_budget_s"]
    if planner == "exact":
        assert out["nodes"] == BEST_ROUTE


# --- infeasible problems ------------------------------------------------------------------------


def separate_goal() -> dict[str, Any]:
    """Nodes 5 and 6 joined to each other only; the goal is 6."""
    doc = small(goal=6, time_budget_s=1e6)
    doc["nodes"] += [[900.0, 900.0, 0.0], [950.0, 900.0, 0.0]]
    doc["edges"].append({"u": 5, "v": 6, "task": {"priority": 10.0, "risk": 1.0, "duration_s": 0.0}})
    return doc


INFEASIBLE = {
    "tiny-budget": small(time_budget_s=1.0),
    "just-short": small(time_budget_s=400.0),  # the fastest route 0-1-4 takes 400.8 s
    "separate-component": separate_goal(),
    "isolated-goal": small(nodes=[*SMALL["nodes"], [50.0, 50.0, 0.0]], goal=5),
    "no-edges": small(edges=[]),
    "excluded-cut": small(excluded_edges=[[1, 0], [0, 3]]),
}


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("name", sorted(INFEASIBLE))
def test_no_route_is_feasible_false_and_exit_0(
    name: str, planner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, INFEASIBLE[name])
    doc = run_json(["route", str(path), "--planner", planner], capsys)
    assert set(doc) == CONTRACT_KEYS
    assert doc["feasible"] is False
    assert doc["nodes"] == []


@pytest.mark.parametrize("planner", PLANNERS)
def test_no_route_in_human_output(planner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, INFEASIBLE["tiny-budget"])
    assert main(["route", str(path), "--planner", planner]) == 0
    captured = capsys.readouterr()
    assert "no feasible route" in captured.out


# --- bad input ----------------------------------------------------------------------------------


def assert_bad_input(argv: list[str], capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    """Exit 2, nothing on stdout, one line on stderr that holds every needle."""
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1, captured.err
    assert captured.err.endswith("\n")
    for needle in needles:
        assert needle in captured.err, captured.err
    return captured.err


@pytest.mark.parametrize("json_flag", [[], ["--json"]])
def test_missing_file(json_flag: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nowhere.json"
    assert_bad_input(
        ["route", str(missing), *json_flag], capsys, f"PROBLEM.json = '{missing}'", "no such file"
    )


@pytest.mark.parametrize("text", ["", "{", "not json", '{"nodes": [[0, 0, 0]],}', "\n\n{\n"])
def test_file_that_is_not_json(text: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "broken.json"
    path.write_text(text, encoding="utf-8")
    assert_bad_input(["route", str(path), "--json"], capsys, f"PROBLEM.json = '{path}'", "not valid JSON")


def test_file_that_is_not_utf8(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "latin1.json"
    path.write_bytes(b'{"nodes": "\xff\xfe"}')
    assert_bad_input(["route", str(path), "--json"], capsys, f"PROBLEM.json = '{path}'")


def test_a_directory_is_not_a_problem(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert_bad_input(["route", str(tmp_path), "--json"], capsys, f"PROBLEM.json = '{tmp_path}'")


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize(
    ("changes", "needle"),
    [
        ({"start": 99}, "start = 99"),
        ({"start": -1}, "start = -1"),
        ({"start": "0"}, "start = '0'"),
        ({"goal": True}, "goal = True"),
        ({"speed_mps": 0.0}, "speed_mps = 0.0"),
        ({"time_budget_s": -5.0}, "time_budget_s = -5.0"),
        ({"colour": "red"}, "colour = 'red'"),
    ],
)
def test_bad_problem(
    planner: str,
    changes: dict[str, Any],
    needle: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = write(tmp_path, small(**changes))
    assert_bad_input(["route", str(path), "--planner", planner, "--json"], capsys, needle)


def test_bad_edge_in_problem(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc = small()
    doc["edges"][2]["v"] = 5
    path = write(tmp_path, doc)
    assert_bad_input(["route", str(path), "--json"], capsys, "edges[2].v = 5")


def test_problem_that_is_not_a_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "list.json"
    path.write_text("[1, 2, 3]", encoding="utf-8")
    assert_bad_input(["route", str(path), "--json"], capsys, "[1, 2, 3]")


@pytest.mark.parametrize("planner", PLANNERS)
def test_negative_seed(planner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, SMALL)
    argv = ["route", str(path), "--planner", planner, "--seed", "-1", "--json"]
    assert_bad_input(argv, capsys, "--seed = -1")


@pytest.mark.parametrize("limit", ["0", "-3"])
@pytest.mark.parametrize("planner", PLANNERS)
def test_non_positive_time_limit(
    planner: str, limit: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, SMALL)
    argv = ["route", str(path), "--planner", planner, "--time-limit", limit, "--json"]
    assert_bad_input(argv, capsys, f"--time-limit = {float(limit)!r}")


@pytest.mark.parametrize("limit", ["nan"])
def test_non_finite_time_limit(limit: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, SMALL)
    argv = ["route", str(path), "--planner", "exact", "--time-limit", limit, "--json"]
    assert_bad_input(argv, capsys, "--time-limit = ", limit)


def test_unknown_planner_is_an_argparse_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, SMALL)
    with pytest.raises(SystemExit) as info:
        main(["route", str(path), "--planner", "greedy", "--json"])
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    last = captured.err.strip().splitlines()[-1]
    assert "--planner" in last
    assert "'greedy'" in last


@pytest.mark.parametrize("value", ["x", "1.5"])
def test_non_integer_seed_is_an_argparse_error(
    value: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, SMALL)
    with pytest.raises(SystemExit) as info:
        main(["route", str(path), "--seed", value])
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    last = captured.err.strip().splitlines()[-1]
    assert "--seed" in last
    assert value in last


# --- seeds, human output, the world's problem --------------------------------------------------


@pytest.mark.parametrize("seed", ["0", "7", "123456789"])
def test_same_seed_same_route(seed: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, SMALL)
    first = run_json(["route", str(path), "--seed", seed], capsys)
    second = run_json(["route", str(path), "--seed", seed], capsys)
    first.pop("cpu_s")
    second.pop("cpu_s")
    assert first == second


def test_default_seed_is_zero(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, SMALL)
    default = run_json(["route", str(path)], capsys)
    zero = run_json(["route", str(path), "--seed", "0"], capsys)
    assert default["nodes"] == zero["nodes"]
    assert default["weight"] == zero["weight"]


@pytest.mark.parametrize("planner", PLANNERS)
def test_human_output_mentions_route_and_weight(
    planner: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, SMALL)
    doc = run_json(["route", str(path), "--planner", planner, "--seed", "3"], capsys)
    assert main(["route", str(path), "--planner", planner, "--seed", "3"]) == 0
    captured = capsys.readouterr()
    out = captured.out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)
    lines = out.splitlines()
    route_lines = [line for line in lines if line.startswith("route")]
    assert route_lines
    assert route_lines[0].split()[1:] == [str(v) for v in doc["nodes"]]
    weight_lines = [line for line in lines if line.startswith("weight")]
    assert weight_lines
    assert f"{doc['weight']:.3f}" in weight_lines[0]
    assert planner in out


def test_world_route_problem_is_solved(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "sub" / "world-problem.json"
    assert main(["world", "route-problem", "--out", str(path)]) == 0
    capsys.readouterr()
    problem = route_problem_from_dict(json.loads(path.read_text(encoding="utf-8")))
    doc = run_json(["route", str(path)], capsys)
    assert set(doc) == CONTRACT_KEYS
    assert doc["feasible"] is True
    assert doc["optimal"] is False
    assert_valid_route(doc, problem)
    assert doc["tasks"] >= 1
