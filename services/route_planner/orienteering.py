"""Orienteering problems (scored nodes, Tsiligirides 1984 format) as route problems.

The route planner's prizes sit on edges (eq. 15-17), an orienteering problem's on nodes: each
scored node ``i`` gets a twin ``i'`` at the same place, and the edge ``i - i'`` is a task edge
whose weight is the node's score, of length 0. The graph is complete over all nodes (originals
and twins) with Euclidean lengths, the speed is 1 and no edge has a task time (eq. 16's
``delta = 0``), so an edge's time is its length and the budget is the orienteering ``Tmax``.

The two problems have the same optimum: a route that collects ``i - i'`` has flown through
``i``'s place, and an orienteering route becomes a route by stepping onto each visited node's
twin at once (zero extra time). A simple path cannot collect a score twice.

File format (as distributed, e.g. ``benchmarks/data/orienteering/``): first line ``Tmax P``,
then one node a line, ``x y score``; the first node is the start, the last the end.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.route_problem import RouteProblem


@dataclass(frozen=True, eq=False)
class Orienteering:
    """Nodes ``xy (M, 2)`` with ``scores (M,)``; the route runs from node 0 to node ``M - 1``."""

    xy: NDArray[np.float64]
    scores: NDArray[np.float64]
    budget: float

    @property
    def node_count(self) -> int:
        return len(self.xy)


def read_orienteering(path: Path | str) -> Orienteering:
    """An instance file (module docstring); its first line's ``Tmax`` is the budget."""
    lines = [line.split() for line in Path(path).read_text().splitlines() if line.strip()]
    budget = float(lines[0][0])
    table = np.array([[float(v) for v in row[:3]] for row in lines[1:]], dtype=float)
    if table.ndim != 2 or table.shape[0] < 2:
        raise ValueError(f"{path}: needs a start and an end node after the first line")
    return Orienteering(table[:, :2], table[:, 2], budget)


def orienteering_route_problem(instance: Orienteering, budget: float | None = None) -> RouteProblem:
    """The route problem of ``instance`` (module docstring), at ``budget`` (default: its own).

    Nodes ``0 .. M-1`` are the instance's, in its order; then one twin per scored node (score
    > 0, start and end excepted), in the order of the scored nodes (:func:`twin_sources`).
    """
    m = instance.node_count
    scored = twin_sources(instance)
    xy = np.vstack([instance.xy, instance.xy[scored]])
    nodes = np.column_stack([xy, np.zeros(len(xy))])
    n = len(nodes)
    i, j = np.triu_indices(n, k=1)
    edges = np.column_stack([i, j]).astype(np.int64)
    twin = np.full(n, -1, dtype=np.int64)
    twin[scored] = m + np.arange(len(scored))
    has_task = twin[i] == j
    weights = np.zeros(len(edges))
    weights[has_task] = instance.scores[i[has_task]]
    return RouteProblem(
        nodes_m=nodes,
        edges=edges,
        weights=weights,
        has_task=has_task,
        priority=np.where(has_task, 1.0, 0.0),
        risk_pct=np.where(has_task, 1.0, 0.0),
        duration_s=np.zeros(len(edges)),
        start=0,
        goal=m - 1,
        time_budget_s=float(instance.budget if budget is None else budget),
        speed_mps=1.0,
        plain_edge_weight=0.0,
    )


def twin_sources(instance: Orienteering) -> NDArray[np.int64]:
    """The scored nodes that get a twin (score > 0; not the start, not the end)."""
    inner = np.arange(1, instance.node_count - 1)
    return inner[instance.scores[inner] > 0]


def visited(route: list[int], instance: Orienteering) -> list[int]:
    """The instance's nodes a route collects (those whose twin edge it flies), in route order."""
    m = instance.node_count
    scored = twin_sources(instance)
    out: list[int] = []
    for a, b in itertools.pairwise(route):
        lo, hi = min(a, b), max(a, b)
        if hi >= m and scored[hi - m] == lo:
            out.append(int(lo))
    return out


def orienteering_score(route: list[int], instance: Orienteering) -> float:
    """The orienteering score of a route problem's route: the scores of the nodes it collects."""
    return float(instance.scores[visited(route, instance)].sum())
