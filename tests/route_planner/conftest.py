"""Random route problems for the route planner's tests."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np

from auv_mission.common.route_problem import RouteProblem


def random_problem(
    seed: int,
    nodes: int = 8,
    extra_edges: int = 6,
    tasks: int = 3,
    budget_factor: float = 1.6,
    speed_mps: float = 2.0,
) -> RouteProblem:
    """A connected random graph in a 2 km box: a random spanning tree plus ``extra_edges``.

    The budget is ``budget_factor`` times the shortest start-goal time, so there is room for
    detours but not for everything.
    """
    rng = np.random.default_rng(seed)
    xyz = np.column_stack([rng.uniform(0, 2000, (nodes, 2)), rng.uniform(0, 100, nodes)])
    pairs = {(min(i, int(rng.integers(0, i))), i) for i in range(1, nodes)}
    candidates = [(i, j) for i in range(nodes) for j in range(i + 1, nodes) if (i, j) not in pairs]
    for k in rng.permutation(len(candidates))[:extra_edges]:
        pairs.add(candidates[k])
    edges = np.array(sorted(pairs), dtype=np.int64)
    has_task = np.zeros(len(edges), dtype=bool)
    has_task[rng.choice(len(edges), size=min(tasks, len(edges)), replace=False)] = True
    priority = np.where(has_task, rng.uniform(1, 10, len(edges)), 0.0)
    risk = np.where(has_task, 100.0 - rng.uniform(0, 100, len(edges)), 0.0)
    duration = np.where(has_task, rng.uniform(20, 200, len(edges)), 0.0)
    weights = np.where(has_task, 1.0 + priority * (1 - risk / 100), 1.0)
    start, goal = 0, nodes - 1
    lengths = np.linalg.norm(xyz[edges[:, 0]] - xyz[edges[:, 1]], axis=1)
    graph = nx.Graph()
    graph.add_weighted_edges_from(
        (int(u), int(v), float(t)) for (u, v), t in zip(edges, lengths / speed_mps + duration, strict=True)
    )
    shortest = nx.shortest_path_length(graph, start, goal, weight="weight")
    return RouteProblem(
        nodes_m=xyz,
        edges=edges,
        weights=weights,
        has_task=has_task,
        priority=priority,
        risk_pct=risk,
        duration_s=duration,
        start=start,
        goal=goal,
        time_budget_s=float(shortest) * budget_factor + 1.0,
        speed_mps=speed_mps,
    )


def brute_force_best(problem: RouteProblem) -> tuple[float, float]:
    """(weight, time) of the best route by enumerating every simple start-goal path."""
    times = problem.times_s
    graph = nx.Graph()
    for e, (u, v) in enumerate(problem.edges):
        if not problem.excluded[e]:
            graph.add_edge(int(u), int(v), w=float(problem.weights[e]), t=float(times[e]))
    best = (-np.inf, -np.inf)
    if problem.start not in graph or problem.goal not in graph:
        return best
    for path in nx.all_simple_paths(graph, problem.start, problem.goal):
        steps = list(itertools.pairwise(path))
        t = sum(graph.edges[s]["t"] for s in steps)
        if t <= problem.time_budget_s + 1e-6:
            w = sum(graph.edges[s]["w"] for s in steps)
            if w > best[0] + 1e-9 or (abs(w - best[0]) <= 1e-9 and t > best[1]):
                best = (w, t)
    return best
