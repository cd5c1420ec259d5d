"""Reading a scenario: a TOML file or text, or a parsed table, validated against the declarations
of :mod:`auv_mission.common.scenario`.

Reading validates everything: an unknown field, a wrong type, a non-finite number, a value out of
its declared range or an interval with ``low > high`` (:func:`auv_mission.common.declared.read`),
then the rules that join fields or sections (a task on an edge that does not exist,
``graph.start == graph.goal``, a depth outside the vehicle's limits, ...): each raises
:class:`auv_mission.common.validation.InputError` naming the dotted field and the value (exit code 2).
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any

from auv_mission.common.declared import read
from auv_mission.common.scenario import Scenario
from auv_mission.common.validation import InputError


def load_scenario(path: Path | str | None = None, seed: int | None = None) -> Scenario:
    """Read a scenario file (``None``: the paper's default); ``seed`` overrides the file's."""
    if path is None:
        scenario = Scenario()
    else:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise InputError("--scenario", str(path), "no such file") from exc
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError("--scenario", str(path), f"cannot be read ({exc})") from exc
        except tomllib.TOMLDecodeError as exc:
            raise InputError("--scenario", str(path), f"is not valid TOML ({exc})") from exc
        scenario = scenario_from_dict(data)
    return seeded(scenario, seed, "--seed")


def scenario_from_toml(
    text: str, seed: int | None = None, field_name: str = "body.scenario_toml"
) -> Scenario:
    """The scenario of a TOML text (empty: the paper's), with the seed overridden if given.

    What a request carries (``world.load``, ``mission.start``); errors name ``field_name``.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(field_name, str(exc).splitlines()[0], "not valid TOML") from None
    return seeded(scenario_from_dict(data), seed, "body.seed")


def seeded(scenario: Scenario, seed: int | None, field_name: str) -> Scenario:
    """``scenario`` with its seed overridden (``None``: kept); a bad seed names ``field_name``."""
    if seed is None:
        return scenario
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(field_name, seed, "must be an integer >= 0")
    return dataclasses.replace(scenario, seed=seed)


def scenario_from_dict(data: object) -> Scenario:
    """A :class:`Scenario` from the parsed TOML document (validated, see module docstring)."""
    scenario = read(Scenario, _with_derived_defaults(data))
    check_rules(scenario)
    return scenario


def section(name: str, cls: type[Any], table: object) -> Any:
    """One section's table (a request's ``[route_planner]`` config, say) as its declared class;
    errors name ``name.field``."""
    return read(cls, table, name)


def _with_derived_defaults(data: object) -> object:
    """Defaults that depend on another field: ``obstacles.sudden`` is 2, or ``count`` if less."""
    if not isinstance(data, dict):
        return data
    obstacles = data.get("obstacles")
    if isinstance(obstacles, dict) and "sudden" not in obstacles and isinstance(obstacles.get("count"), int):
        return {**data, "obstacles": {**obstacles, "sudden": min(2, max(obstacles["count"], 0))}}
    return data


def check_rules(s: Scenario) -> None:
    """The rules that join fields or sections (module docstring)."""
    _check_map(s)
    _check_counts(s)
    _check_graph(s)
    _check_depths(s)
    _check_start_goal(s)
    _check_listed_tasks(s)
    _check_in_box(s)


def _check_map(s: Scenario) -> None:
    m = s.map
    if m.cell_m > min(m.width_m, m.height_m) / 4:
        raise InputError("map.cell_m", m.cell_m, "must be at most a quarter of the box size")
    if (m.width_m / m.cell_m) * (m.height_m / m.cell_m) > 25_000_000:
        raise InputError("map.cell_m", m.cell_m, "gives over 25 million cells: too fine")


def _check_counts(s: Scenario) -> None:
    if s.obstacles.sudden > s.obstacles.count:
        raise InputError(
            "obstacles.sudden", s.obstacles.sudden, f"must be <= obstacles.count ({s.obstacles.count})"
        )
    if s.vehicle.z_min_m >= s.vehicle.z_max_m:
        raise InputError("vehicle.z_max_m", s.vehicle.z_max_m, f"must be > z_min_m ({s.vehicle.z_min_m:g})")


def _check_graph(s: Scenario) -> None:
    g = s.graph
    if g.edges and not g.nodes:
        raise InputError("graph.edges", list(g.edges[0]), "needs graph.nodes as well")
    if g.nodes and not g.edges:
        raise InputError("graph.nodes", f"{len(g.nodes)} nodes", "needs graph.edges as well")
    for i, (u, v) in enumerate(g.edges):
        for end in (u, v):
            if end >= len(g.nodes):
                raise InputError(
                    f"graph.edges[{i}]", [u, v], f"node {end} does not exist ({len(g.nodes)} nodes)"
                )
        if u == v:
            raise InputError(f"graph.edges[{i}]", [u, v], "must join two different nodes")


def _check_depths(s: Scenario) -> None:
    for label, (low, high) in (
        ("graph.depth_m", s.graph.depth_m),
        ("obstacles.depth_m", s.obstacles.depth_m),
    ):
        if low < s.vehicle.z_min_m or high > s.vehicle.z_max_m:
            raise InputError(
                label,
                [low, high],
                f"must lie within the vehicle's depth limits [{s.vehicle.z_min_m:g}, {s.vehicle.z_max_m:g}]",
            )


def _check_start_goal(s: Scenario) -> None:
    n_nodes = len(s.graph.nodes)
    for label, index in (("graph.start", s.graph.start), ("graph.goal", s.graph.goal)):
        if index is not None and n_nodes and index >= n_nodes:
            raise InputError(label, index, f"node does not exist ({n_nodes} nodes)")
        if index is not None and not n_nodes and index >= s.graph.waypoints[0]:
            raise InputError(label, index, f"must be < graph.waypoints ({s.graph.waypoints[0]})")
    if s.graph.start is not None and s.graph.start == s.graph.goal:
        raise InputError("graph.goal", s.graph.goal, "must differ from graph.start")


def _check_listed_tasks(s: Scenario) -> None:
    if s.tasks.tasks and not s.graph.edges:
        raise InputError("tasks.tasks", "listed tasks", "need a listed graph (graph.nodes and graph.edges)")
    edge_set = {frozenset(e) for e in s.graph.edges}
    seen: set[frozenset[int]] = set()
    for i, task in enumerate(s.tasks.tasks):
        key = frozenset(task.edge)
        if key not in edge_set:
            raise InputError(f"tasks.tasks[{i}].edge", list(task.edge), "is not an edge of graph.edges")
        if key in seen:
            raise InputError(f"tasks.tasks[{i}].edge", list(task.edge), "already has a task")
        seen.add(key)
    if s.tasks.risk_pct[1] <= 0.0:
        raise InputError("tasks.risk_pct", list(s.tasks.risk_pct), "must allow a risk above 0")


def _check_in_box(s: Scenario) -> None:
    for i, o in enumerate(s.obstacles.obstacles):
        if not 0.0 <= o.center_m[0] <= s.map.width_m or not 0.0 <= o.center_m[1] <= s.map.height_m:
            raise InputError(
                f"obstacles.obstacles[{i}].center_m", list(o.center_m), "must lie in the map box"
            )
    for i, node in enumerate(s.graph.nodes):
        if not (0.0 <= node[0] <= s.map.width_m and 0.0 <= node[1] <= s.map.height_m):
            raise InputError(f"graph.nodes[{i}]", list(node), "must lie in the map box")
        if not s.vehicle.z_min_m <= node[2] <= s.vehicle.z_max_m:
            raise InputError(
                f"graph.nodes[{i}]", list(node), "depth must lie within the vehicle's depth limits"
            )
