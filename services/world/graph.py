"""The waypoint graph with prioritised tasks (eq. 1-4) and its route problem (docs/contracts.md).

- **Waypoints (eq. 4):** uniform over the navigable water of the map, depth uniform in a range;
  or (``graph.layout = "gaussian"``, section 5's "Gaussian distribution on the problem search
  space") Gaussian about the navigable water's centroid, truncated to navigable water.
- **Edges (the connection rule):** the Delaunay triangulation of the waypoints' horizontal
  positions gives candidate edges; one is kept when it is at most ``max_edge_m`` long and its
  straight segment stays on navigable water. If that leaves the graph in pieces, the shortest
  water-clear segments between pieces (of any length) are added, Kruskal-style, until it is
  connected. Waypoints that no clear segment can reach are drawn again.
- **Tasks (eq. 1):** on distinct random edges, priority ``U(1, 10)``, risk ``U(0, 100]`` percent,
  duration ``U(20, 200)`` s; with ``tasks.seed`` the attributes come from a stream of their own,
  the same for every mission (section 5's "fixed set of 15 tasks"), and only the edges are random.
- **Weight and time (eq. 3):** ``t_ij = d_ij / |v| + delta_ij``. The weight model is a choice,
  see :func:`edge_weight`.
"""

from __future__ import annotations

from collections.abc import Callable

import networkx as nx
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import Delaunay, QhullError

from auv_mission.common.route_problem import RouteProblem, Task
from auv_mission.common.scenario import GraphConfig, TasksConfig
from auv_mission.common.validation import InputError
from auv_mission.services.world.seamap import SeaMap


def edge_weight(task: Task | None, model: str, plain_edge_weight: float = 1.0) -> float:
    """The weight of an edge (eq. 3 and the default that honours its stated intent).

    ``"paper"``: eq. 3 as printed, ``priority / risk`` for a task edge. With risk ~ U(0, 100) that
    is below a plain edge's weight of 1 for about 94% of tasks, so maximising it avoids tasks,
    against the paper's text ("weighted with a value more than one") and aim.

    ``"intent"`` (default): ``plain + priority * (1 - risk / 100)``, the plain edge's weight plus
    the task's priority times its chance of success. Every task edge with risk below 100%
    outweighs a plain edge; weight rises with priority and falls with risk. A task certain to fail
    (risk 100%) adds nothing.
    """
    if task is None:
        return plain_edge_weight
    if model == "paper":
        return task.priority / task.risk_pct
    if model == "intent":
        return plain_edge_weight + task.priority * (1.0 - task.risk_pct / 100.0)
    raise ValueError(f"unknown weight model {model!r}")


def sample_waypoints(
    seamap: SeaMap, count: int, depth_m: tuple[float, float], rng: np.random.Generator
) -> NDArray[np.float64]:
    """``(count, 3)`` points uniform over navigable water (rejection sampling, eq. 4)."""
    share = np.count_nonzero(seamap.navigable) / seamap.navigable.size
    if share == 0.0:
        raise InputError("map.center_lat_deg/center_lon_deg", "the box", "holds no navigable water")
    x_max, y_max = seamap.frame.width_m, seamap.frame.height_m
    found: list[NDArray[np.float64]] = []
    total = 0
    while total < count:
        batch = int(np.ceil((count - total) / share * 1.5)) + 8
        xy = rng.uniform((0.0, 0.0), (x_max, y_max), (batch, 2))
        xy = xy[seamap.is_navigable(xy[:, 0], xy[:, 1])]
        found.append(xy)
        total += len(xy)
    xy = np.concatenate(found)[:count]
    return np.column_stack([xy, rng.uniform(*depth_m, count)])


def water_spread(seamap: SeaMap) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(centroid, std)``, each ``[x, y]`` in metres, of the navigable cells' centres."""
    rows, cols = np.nonzero(seamap.navigable)
    if len(rows) == 0:
        raise InputError("map.center_lat_deg/center_lon_deg", "the box", "holds no navigable water")
    xy = (np.column_stack([cols, rows]) + 0.5) * seamap.cell_m
    return xy.mean(axis=0), xy.std(axis=0)


def sample_gaussian_waypoints(
    seamap: SeaMap,
    count: int,
    depth_m: tuple[float, float],
    center_m: NDArray[np.float64],
    sigma_m: NDArray[np.float64],
    rng: np.random.Generator,
    max_draws: int = 1_000_000,
) -> NDArray[np.float64]:
    """``(count, 3)`` points: ``x, y ~ N(center_m, diag(sigma_m^2))`` kept where they fall on
    navigable water (a Gaussian truncated to the water, by rejection), depth uniform in ``depth_m``.

    Raises :class:`InputError` naming ``graph.gaussian_center_m`` when fewer than one draw in
    ``max_draws / count`` lands on navigable water (a cloud on land or outside the box).
    """
    found: list[NDArray[np.float64]] = []
    total = drawn = 0
    share = 1.0
    while total < count:
        if drawn >= max_draws:
            raise InputError(
                "graph.gaussian_center_m",
                [float(c) for c in center_m],
                f"with sigma {[float(s) for s in sigma_m]} m only {total} of {drawn} draws fell on"
                " navigable water: move the centre onto the water or widen graph.gaussian_sigma_m",
            )
        batch = min(int(np.ceil((count - total) / share * 1.5)) + 8, max_draws)
        xy = rng.normal(center_m, sigma_m, (batch, 2))
        xy = xy[seamap.is_navigable(xy[:, 0], xy[:, 1])]
        found.append(xy)
        total += len(xy)
        drawn += batch
        share = max(total / drawn, count / max_draws)
    xy = np.concatenate(found)[:count]
    return np.column_stack([xy, rng.uniform(*depth_m, count)])


def segments_clear(seamap: SeaMap, a_m: NDArray[np.float64], b_m: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether each straight segment ``a_m[i] -> b_m[i]`` stays on navigable water.

    Sampled every quarter cell along the horizontal projection, vectorised over all segments.
    """
    a, b = a_m[:, :2], b_m[:, :2]
    lengths = np.linalg.norm(b - a, axis=1)
    samples = np.maximum(np.ceil(lengths / (seamap.cell_m / 4.0)).astype(np.int64), 1) + 1
    owner = np.repeat(np.arange(len(a)), samples)
    starts = np.cumsum(samples) - samples
    frac = (np.arange(owner.size) - starts[owner]) / (samples[owner] - 1)
    points = a[owner] + frac[:, np.newaxis] * (b - a)[owner]
    ok = seamap.is_navigable(points[:, 0], points[:, 1])
    return np.logical_and.reduceat(ok, starts) if len(a) else np.zeros(0, dtype=bool)


def delaunay_edges(xy: NDArray[np.float64]) -> NDArray[np.int64]:
    """The unique undirected edges ``(E, 2)``, ``u < v``, of the Delaunay triangulation."""
    try:
        simplices = Delaunay(xy).simplices
    except QhullError:  # all on a line, or too few: fall back to every pair
        return np.array([(i, j) for i in range(len(xy)) for j in range(i + 1, len(xy))], dtype=np.int64)
    pairs = np.concatenate([simplices[:, [0, 1]], simplices[:, [1, 2]], simplices[:, [0, 2]]])
    return np.unique(np.sort(pairs, axis=1), axis=0).astype(np.int64)


def connect(
    nodes_m: NDArray[np.float64], seamap: SeaMap, max_edge_m: float
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The edges by the connection rule (module docstring) and the nodes left unreachable.

    Returns ``(edges (E, 2), stranded)``: ``stranded`` holds the nodes of every piece but the
    largest when no clear segment joins the pieces (empty when the graph is connected).
    """
    n = len(nodes_m)
    candidates = delaunay_edges(nodes_m[:, :2])
    lengths = np.linalg.norm(nodes_m[candidates[:, 0]] - nodes_m[candidates[:, 1]], axis=1)
    short = candidates[lengths <= max_edge_m]
    edges = short[segments_clear(seamap, nodes_m[short[:, 0]], nodes_m[short[:, 1]])]
    graph = nx.Graph()
    graph.add_nodes_from(range(n))
    graph.add_edges_from(map(tuple, edges))
    if nx.is_connected(graph):
        return edges, np.zeros(0, np.int64)
    iu, ju = np.triu_indices(n, k=1)
    pair_lengths = np.linalg.norm(nodes_m[iu] - nodes_m[ju], axis=1)
    order = np.argsort(pair_lengths, kind="stable")
    iu, ju = iu[order], ju[order]
    clear = segments_clear(seamap, nodes_m[iu], nodes_m[ju])
    pieces = nx.utils.UnionFind(range(n))
    for component in nx.connected_components(graph):
        pieces.union(*component)
    added = []
    for i, j in zip(iu[clear].tolist(), ju[clear].tolist(), strict=True):
        if pieces[i] != pieces[j]:
            pieces.union(i, j)
            added.append((i, j))
    graph.add_edges_from(added)
    largest = max(nx.connected_components(graph), key=len)
    stranded = np.array(sorted(set(range(n)) - largest), dtype=np.int64)
    all_edges = np.concatenate([edges, np.array(added, dtype=np.int64).reshape(-1, 2)])
    return all_edges, stranded


def generate_nodes_and_edges(
    cfg: GraphConfig, seamap: SeaMap, rng: np.random.Generator, max_rounds: int = 50
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Waypoints and edges by the rule above; the listed ones when the scenario gives them."""
    if cfg.nodes:
        nodes = np.array(cfg.nodes, dtype=float)
        wet = seamap.is_navigable(nodes[:, 0], nodes[:, 1])
        if not wet.all():
            i = int(np.flatnonzero(~wet)[0])
            raise InputError(f"graph.nodes[{i}]", cfg.nodes[i], "is not on navigable water")
        edges = np.array(cfg.edges, dtype=np.int64).reshape(-1, 2)
        graph = nx.Graph()
        graph.add_nodes_from(range(len(nodes)))
        graph.add_edges_from(map(tuple, edges))
        if not nx.is_connected(graph):
            raise InputError(
                "graph.edges", f"{len(edges)} edges", f"leave the {len(nodes)} nodes disconnected"
            )
        return nodes, np.sort(edges, axis=1)
    count = int(rng.integers(cfg.waypoints[0], cfg.waypoints[1] + 1))
    sample = waypoint_sampler(cfg, seamap)
    nodes = sample(count, rng)
    for _ in range(max_rounds):
        edges, stranded = connect(nodes, seamap, cfg.max_edge_m)
        if len(stranded) == 0:
            return nodes, edges
        nodes[stranded] = sample(len(stranded), rng)
    raise InputError(
        "graph.waypoints",
        count,
        f"no connected graph after {max_rounds} redraws: the water is too fragmented for straight edges",
    )


def waypoint_sampler(
    cfg: GraphConfig, seamap: SeaMap
) -> Callable[[int, np.random.Generator], NDArray[np.float64]]:
    """``sample(count, rng)``: ``(count, 3)`` waypoints by ``cfg.layout`` (module docstring)."""
    if cfg.layout == "uniform":
        return lambda count, rng: sample_waypoints(seamap, count, cfg.depth_m, rng)
    centroid, spread = water_spread(seamap)
    center = np.array(cfg.gaussian_center_m if cfg.gaussian_center_m is not None else centroid, dtype=float)
    sigma = np.array(cfg.gaussian_sigma_m if cfg.gaussian_sigma_m is not None else spread, dtype=float)
    return lambda count, rng: sample_gaussian_waypoints(seamap, count, cfg.depth_m, center, sigma, rng)


def assign_tasks(
    edges: NDArray[np.int64],
    cfg: TasksConfig,
    rng: np.random.Generator,
    fixed_rng: np.random.Generator | None = None,
) -> dict[tuple[int, int], Task]:
    """Tasks on distinct random edges (eq. 1), or the listed ones. Keys are ``(u, v)``, ``u < v``.

    The edges are drawn from ``rng``; the tasks' priority, risk and duration from ``fixed_rng``
    when given (one fixed set of tasks for every mission, ``tasks.seed``), else from ``rng`` too.
    """
    if cfg.tasks:
        return {(min(t.edge), max(t.edge)): Task(t.priority, t.risk_pct, t.duration_s) for t in cfg.tasks}
    if cfg.count > len(edges):
        raise InputError("tasks.count", cfg.count, f"exceeds the graph's {len(edges)} edges")
    chosen = rng.choice(len(edges), size=cfg.count, replace=False)
    draw = rng if fixed_rng is None else fixed_rng
    priority = draw.uniform(*cfg.priority, cfg.count)
    # U(0, 100]: 100 - U[0, 100) never gives a zero risk (eq. 3 divides by it).
    low, high = cfg.risk_pct
    risk = high - draw.uniform(0.0, high - low, cfg.count)
    duration = draw.uniform(*cfg.duration_s, cfg.count)
    return {
        (int(edges[e, 0]), int(edges[e, 1])): Task(float(p), float(r), float(d))
        for e, p, r, d in zip(chosen, priority, risk, duration, strict=True)
    }


def task_graph(
    nodes_m: NDArray[np.float64],
    edges: NDArray[np.int64],
    tasks: dict[tuple[int, int], Task],
    speed_mps: float,
    weight_model: str,
    plain_edge_weight: float,
) -> nx.Graph:
    """The networkx graph: node ``pos`` (x, y, z); edge ``length_m``, ``task``, ``weight``, ``time_s``."""
    graph = nx.Graph()
    for i, p in enumerate(nodes_m):
        graph.add_node(i, pos=(float(p[0]), float(p[1]), float(p[2])))
    for u, v in edges:
        key = (int(min(u, v)), int(max(u, v)))
        task = tasks.get(key)
        length = float(np.linalg.norm(nodes_m[key[0]] - nodes_m[key[1]]))
        graph.add_edge(
            *key,
            length_m=length,
            task=task,
            weight=edge_weight(task, weight_model, plain_edge_weight),
            time_s=length / speed_mps + (task.duration_s if task else 0.0),
        )
    return graph


def choose_start_goal(
    nodes_m: NDArray[np.float64], cfg: GraphConfig, rng: np.random.Generator
) -> tuple[int, int]:
    """The scenario's start and goal, or a random pair at least ``min_start_goal_m`` apart."""
    n = len(nodes_m)
    d = np.linalg.norm(nodes_m[:, np.newaxis, :2] - nodes_m[np.newaxis, :, :2], axis=2)
    if cfg.start is not None and cfg.goal is not None:
        return cfg.start, cfg.goal
    if cfg.start is not None:
        return cfg.start, int(np.argmax(d[cfg.start]))
    if cfg.goal is not None:
        return int(np.argmax(d[cfg.goal])), cfg.goal
    far = np.argwhere(np.triu(d >= cfg.min_start_goal_m, k=1))
    if len(far) == 0:
        i, j = np.unravel_index(int(np.argmax(d)), (n, n))
        pair = (int(i), int(j))
    else:
        i, j = far[rng.integers(0, len(far))]
        pair = (int(i), int(j))
    return pair if rng.random() < 0.5 else (pair[1], pair[0])


def route_problem(
    graph: nx.Graph,
    start: int,
    goal: int,
    time_budget_s: float,
    speed_mps: float,
    plain_edge_weight: float,
) -> RouteProblem:
    """The route problem of docs/contracts.md; every edge carries the world's explicit weight."""
    nodes = np.array([graph.nodes[i]["pos"] for i in range(graph.number_of_nodes())], dtype=float)
    edges = sorted(graph.edges(data=True))
    tasks = [data["task"] for _, _, data in edges]
    return RouteProblem(
        nodes_m=nodes,
        edges=np.array([(u, v) for u, v, _ in edges], dtype=np.int64).reshape(-1, 2),
        weights=np.array([data["weight"] for _, _, data in edges], dtype=float),
        has_task=np.array([t is not None for t in tasks], dtype=bool),
        priority=np.array([t.priority if t else 0.0 for t in tasks]),
        risk_pct=np.array([t.risk_pct if t else 0.0 for t in tasks]),
        duration_s=np.array([t.duration_s if t else 0.0 for t in tasks]),
        start=start,
        goal=goal,
        time_budget_s=time_budget_s,
        speed_mps=speed_mps,
        plain_edge_weight=plain_edge_weight,
    )
