"""The route problem of docs/contracts.md: read, validated and held as arrays.

The world writes it, the route planners solve it, the vehicle sends it again (from where it is,
without the edges already used, with the time that is left) when it re-routes (section 4.3).

A problem may also carry ``"excluded_edges": [[u, v], ...]``: edges a route must
not use (those already flown). Edge weights are the problem's own: an edge's explicit
``"weight"``, else eq. 3 (``priority / risk`` for a task edge, ``plain_edge_weight`` otherwise).
Edge times are eq. 3 too: ``length / speed + duration``, or ``travel_s + duration`` from ``u`` to
``v`` and ``travel_back_s + duration`` from ``v`` to ``u`` where the problem gives them (a current
makes an edge's two directions take different times).

Size limits (docs/contracts.md, "Size limits"), checked before the nodes and edges are read: a
problem over one is refused with an :class:`InputError` naming the field, the value and the
limit. The planners hold dense node x node matrices and population x node keys, so memory grows
with the square of the nodes; the limits stand well above the project's problems (the paper's
30-50 waypoints, benchmarks/exact.py's 500, the Tsiligirides sets' complete graphs of up to 66
nodes and 2145 edges).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.validation import Fields, InputError, check_vector

MAX_NODES = 2000
"""At most this many nodes (each dense node x node matrix of the planners: 32 MB)."""
MAX_EDGES = 50_000
"""At most this many edges (a complete graph of 316 nodes), and as many ``excluded_edges``."""
MAX_DE_KEYS = 2_000_000
"""A ``route.request``'s DE population times the problem's nodes (times its vehicles) is at most
this (each population x node array: 16 MB; the paper's 100 x 50 is 5000)."""
MAX_VEHICLES = 64
"""At most this many ``vehicles`` in a team problem."""


@dataclass(frozen=True, eq=False)
class FleetVehicle:
    """One vehicle of a team problem (the team orienteering problem): its name, its start and goal
    waypoints, its time budget, and the edges it may not use on top of the problem's
    ``excluded`` (those it has flown itself)."""

    name: str
    start: int
    goal: int
    time_budget_s: float
    excluded: NDArray[np.bool_] | None = None

    def to_dict(self, edges: NDArray[np.int64]) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name,
            "start": self.start,
            "goal": self.goal,
            "time_budget_s": self.time_budget_s,
        }
        if self.excluded is not None and self.excluded.any():
            out["excluded_edges"] = [[int(u), int(v)] for u, v in edges[self.excluded]]
        return out


@dataclass(frozen=True)
class Task:
    """Eq. 1: priority in [1, 10], risk in (0, 100] percent, duration in seconds."""

    priority: float
    risk_pct: float
    duration_s: float

    def to_dict(self) -> dict[str, float]:
        return {"priority": self.priority, "risk": self.risk_pct, "duration_s": self.duration_s}


@dataclass(frozen=True, eq=False)
class RouteProblem:
    """A route problem as arrays. Edge ``e`` joins ``edges[e, 0]`` and ``edges[e, 1]`` (undirected).

    ``priority``/``risk_pct``/``duration_s`` are 0 on plain edges (``has_task`` False).
    """

    nodes_m: NDArray[np.float64]
    edges: NDArray[np.int64]
    weights: NDArray[np.float64]
    has_task: NDArray[np.bool_]
    priority: NDArray[np.float64]
    risk_pct: NDArray[np.float64]
    duration_s: NDArray[np.float64]
    start: int
    goal: int
    time_budget_s: float
    speed_mps: float
    plain_edge_weight: float = 1.0
    excluded: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    travel_s: NDArray[np.float64] | None = None
    """Optional travel time of each edge (without the task); default: length over speed (eq. 3)."""
    travel_back_s: NDArray[np.float64] | None = None
    """Optional travel time of each edge from ``v`` to ``u`` (with ``travel_s``: from ``u`` to ``v``);
    default: the same as ``travel_s`` (an undirected time)."""
    vehicles: tuple[FleetVehicle, ...] = ()
    """A team problem's vehicles (none: one vehicle, ``start``/``goal``/``time_budget_s``). With
    vehicles, ``start``, ``goal`` and ``time_budget_s`` are the first vehicle's."""

    def __post_init__(self) -> None:
        if self.excluded.size == 0:  # the default: nothing excluded
            object.__setattr__(self, "excluded", np.zeros(len(self.edges), dtype=bool))
        elif self.excluded.shape != (len(self.edges),):
            raise ValueError(f"excluded has shape {self.excluded.shape}, the problem {len(self.edges)} edges")
        if self.travel_back_s is not None and self.travel_s is None:
            raise ValueError("travel_back_s is given without travel_s")

    @property
    def node_count(self) -> int:
        return len(self.nodes_m)

    @property
    def edge_count(self) -> int:
        return len(self.edges)

    @property
    def lengths_m(self) -> NDArray[np.float64]:
        a, b = self.nodes_m[self.edges[:, 0]], self.nodes_m[self.edges[:, 1]]
        return np.asarray(np.linalg.norm(a - b, axis=1), dtype=np.float64)

    @property
    def times_s(self) -> NDArray[np.float64]:
        """Eq. 3: ``t_ij = d_ij / |v| + delta_ij`` (``travel_s`` in place of ``d_ij / |v|`` if given)."""
        travel = self.lengths_m / self.speed_mps if self.travel_s is None else self.travel_s
        return np.asarray(travel + self.duration_s, dtype=np.float64)

    @property
    def times_back_s(self) -> NDArray[np.float64]:
        """Eq. 3's ``t_ji``: each edge from ``v`` to ``u`` (``travel_back_s``, else :attr:`times_s`)."""
        if self.travel_back_s is None:
            return self.times_s
        return np.asarray(self.travel_back_s + self.duration_s, dtype=np.float64)

    @property
    def directed(self) -> bool:
        """Whether an edge's two directions may take different times (``travel_back_s`` given)."""
        return self.travel_back_s is not None

    def time_of_s(self, u: int, v: int) -> float:
        """The time of the edge joining ``u`` and ``v``, flown from ``u`` to ``v``."""
        e = int(np.flatnonzero(self.edge_mask([(u, v)]))[0])
        return float((self.times_s if int(self.edges[e, 0]) == u else self.times_back_s)[e])

    @property
    def team(self) -> bool:
        """Whether this is a team problem (a ``vehicles`` list: routes for all at once)."""
        return bool(self.vehicles)

    def for_vehicle(self, k: int) -> RouteProblem:
        """Vehicle ``k``'s own one-vehicle problem: its start, goal and budget, the problem's
        excluded edges and its own."""
        v = self.vehicles[k]
        excluded = self.excluded if v.excluded is None else self.excluded | v.excluded
        return replace(
            self, start=v.start, goal=v.goal, time_budget_s=v.time_budget_s, excluded=excluded, vehicles=()
        )

    def rerouted(self, start: int, used_edges: list[tuple[int, int]], time_left_s: float) -> RouteProblem:
        """The problem from ``start`` with ``used_edges`` excluded and ``time_left_s`` to go (4.3)."""
        excluded = self.excluded | self.edge_mask(used_edges)
        return replace(self, start=start, time_budget_s=time_left_s, excluded=excluded)

    def edge_mask(self, pairs: list[tuple[int, int]]) -> NDArray[np.bool_]:
        """Which edges join one of the node ``pairs`` (either direction)."""
        keys = {(min(u, v), max(u, v)) for u, v in pairs}
        lo = np.minimum(self.edges[:, 0], self.edges[:, 1])
        hi = np.maximum(self.edges[:, 0], self.edges[:, 1])
        return np.array([(int(a), int(b)) in keys for a, b in zip(lo, hi, strict=True)], dtype=bool)

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of docs/contracts.md (with every edge's explicit weight)."""
        edges = []
        for e, (u, v) in enumerate(self.edges):
            task = (
                Task(float(self.priority[e]), float(self.risk_pct[e]), float(self.duration_s[e])).to_dict()
                if self.has_task[e]
                else None
            )
            edges.append({"u": int(u), "v": int(v), "task": task, "weight": float(self.weights[e])})
            if self.travel_s is not None:
                edges[-1]["travel_s"] = float(self.travel_s[e])
            if self.travel_back_s is not None:
                edges[-1]["travel_back_s"] = float(self.travel_back_s[e])
        out: dict[str, Any] = {
            "nodes": [[round(float(c), 3) for c in p] for p in self.nodes_m],
            "edges": edges,
        }
        if self.team:
            out["vehicles"] = [v.to_dict(self.edges) for v in self.vehicles]
        else:
            out |= {"start": self.start, "goal": self.goal, "time_budget_s": self.time_budget_s}
        out |= {"speed_mps": self.speed_mps, "plain_edge_weight": self.plain_edge_weight}
        if self.excluded.any():
            out["excluded_edges"] = [[int(u), int(v)] for u, v in self.edges[self.excluded]]
        return out


def route_problem_from_dict(data: object) -> RouteProblem:
    """Validate the JSON document of docs/contracts.md; a bad field raises :class:`InputError`."""
    root = Fields(data)
    raw_nodes = root.raw("nodes")
    if not isinstance(raw_nodes, list) or not raw_nodes:
        raise InputError("nodes", raw_nodes, "must be a non-empty list of [x, y, z]")
    _check_sizes(root)
    nodes = np.array([check_vector(f"nodes[{i}]", p, 3) for i, p in enumerate(raw_nodes)], dtype=float)
    n = len(nodes)
    plain = root.number("plain_edge_weight", 1.0, ge=0.0)
    raw_edges = root.tables("edges")
    edges = np.zeros((len(raw_edges), 2), dtype=np.int64)
    weights = np.zeros(len(raw_edges))
    has_task = np.zeros(len(raw_edges), dtype=bool)
    priority, risk, duration, travel, back = (np.zeros(len(raw_edges)) for _ in range(5))
    explicit_travel = np.zeros(len(raw_edges), dtype=bool)
    explicit_back = np.zeros(len(raw_edges), dtype=bool)
    seen: dict[tuple[int, int], int] = {}
    for e, item in enumerate(raw_edges):
        u = _node_index(item, "u", n)
        v = _node_index(item, "v", n)
        if u == v:
            raise InputError(item.name("v"), v, "must differ from u (no self-loops)")
        key = (min(u, v), max(u, v))
        if key in seen:
            raise InputError(item.name("v"), v, f"edge {u}-{v} is already edges[{seen[key]}]")
        seen[key] = e
        edges[e] = (u, v)
        task = item.raw("task", None)
        if task is not None:
            t = Fields(task, item.name("task"))
            priority[e] = t.number("priority", ge=1.0, le=10.0)
            risk[e] = t.number("risk", gt=0.0, le=100.0)
            duration[e] = t.number("duration_s", ge=0.0)
            t.done()
            has_task[e] = True
        explicit = item.raw("weight", None)
        if explicit is not None:
            weights[e] = item.number("weight", ge=0.0)
        else:
            weights[e] = priority[e] / risk[e] if has_task[e] else plain
        if item.raw("travel_s", None) is not None:
            travel[e] = item.number("travel_s", gt=0.0)
            explicit_travel[e] = True
        if item.raw("travel_back_s", None) is not None:
            if not explicit_travel[e]:
                raise InputError(
                    item.name("travel_back_s"), item.raw("travel_back_s"), "needs travel_s beside it"
                )
            back[e] = item.number("travel_back_s", gt=0.0)
            explicit_back[e] = True
        item.done()
    for name, given in (("travel_s", explicit_travel), ("travel_back_s", explicit_back)):
        if given.any() and not given.all():
            missing = int(np.flatnonzero(~given)[0])
            raise InputError(f"edges[{missing}].{name}", None, f"give {name} on every edge or on none")
    excluded = _excluded(root, seen, len(edges))
    vehicles = _vehicles(root, seen, n, len(edges))
    start, goal, budget = _start_goal_budget(root, vehicles, n)
    problem = RouteProblem(
        nodes_m=nodes,
        edges=edges,
        weights=weights,
        has_task=has_task,
        priority=priority,
        risk_pct=risk,
        duration_s=duration,
        start=start,
        goal=goal,
        time_budget_s=budget,
        speed_mps=root.number("speed_mps", gt=0.0),
        plain_edge_weight=plain,
        excluded=excluded,
        travel_s=travel if explicit_travel.any() else None,
        travel_back_s=back if explicit_back.any() else None,
        vehicles=vehicles,
    )
    root.done()
    return problem


def _check_sizes(root: Fields) -> None:
    """At most :data:`MAX_NODES` nodes, :data:`MAX_EDGES` edges and as many excluded edges."""
    for key, limit in (("nodes", MAX_NODES), ("edges", MAX_EDGES), ("excluded_edges", MAX_EDGES)):
        value = root.raw(key, [])
        if isinstance(value, list) and len(value) > limit:
            raise InputError(key, f"{len(value)} items", f"at most {limit} are allowed")


def _start_goal_budget(root: Fields, vehicles: tuple[FleetVehicle, ...], n: int) -> tuple[int, int, float]:
    """The top-level start, goal and budget; a team problem's first vehicle's."""
    if vehicles:
        return vehicles[0].start, vehicles[0].goal, vehicles[0].time_budget_s
    return _node_index(root, "start", n), _node_index(root, "goal", n), root.number("time_budget_s", gt=0.0)


def _vehicles(root: Fields, seen: dict[tuple[int, int], int], n: int, count: int) -> tuple[FleetVehicle, ...]:
    """The optional ``vehicles`` of a team problem (then no top-level start, goal or budget)."""
    if root.raw("vehicles", None) is None:
        return ()
    tables = root.tables("vehicles")
    if not tables:
        raise InputError("vehicles", [], "must list at least one vehicle (or be left out)")
    if len(tables) > MAX_VEHICLES:
        raise InputError("vehicles", f"{len(tables)} items", f"at most {MAX_VEHICLES} are allowed")
    for key in ("start", "goal", "time_budget_s"):
        if root.raw(key, None) is not None:
            raise InputError(key, root.raw(key), "give it per vehicle: the problem has a vehicles list")
    vehicles: list[FleetVehicle] = []
    for i, item in enumerate(tables):
        name = item.raw("name", f"vehicle{i + 1}")
        if not isinstance(name, str) or not name or any(c in name for c in "/*?$#@ "):
            raise InputError(item.name("name"), name, "must be a plain name (no '/', wildcard, '@' or space)")
        if any(v.name == name for v in vehicles):
            raise InputError(item.name("name"), name, "is the name of another vehicle")
        start, goal = _node_index(item, "start", n), _node_index(item, "goal", n)
        budget = item.number("time_budget_s", gt=0.0)
        own = _excluded(item, seen, count)
        item.done()
        vehicles.append(FleetVehicle(name, start, goal, budget, own if own.any() else None))
    return tuple(vehicles)


def _excluded(root: Fields, seen: dict[tuple[int, int], int], count: int) -> NDArray[np.bool_]:
    """The optional ``excluded_edges`` (the edges already flown, for re-routing) as a mask."""
    excluded = np.zeros(count, dtype=bool)
    raw_excluded = root.raw("excluded_edges", [])
    if not isinstance(raw_excluded, list):
        raise InputError(root.name("excluded_edges"), raw_excluded, "must be a list of [u, v] pairs")
    for i, pair in enumerate(raw_excluded):
        name = root.name(f"excluded_edges[{i}]")
        if not (isinstance(pair, list) and len(pair) == 2 and all(type(p) is int for p in pair)):
            raise InputError(name, pair, "must be a pair of node indices [u, v]")
        found = seen.get((min(pair), max(pair)))
        if found is None:
            raise InputError(name, pair, "is not an edge of the problem")
        excluded[found] = True
    return excluded


def _node_index(table: Fields, key: str, count: int) -> int:
    value = table.raw(key)
    if not isinstance(value, int) or isinstance(value, bool):
        raise InputError(table.name(key), value, "must be a node index (an integer)")
    if not 0 <= value < count:
        raise InputError(table.name(key), value, f"must be a node index in [0, {count - 1}]")
    return value
