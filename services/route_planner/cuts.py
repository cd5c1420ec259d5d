"""Separation of connectivity cuts for the exact route planner (:mod:`exact`).

Over arcs ``a = (tail, head)`` with values ``y_a`` (a solution of a relaxation), let
``x_v = sum_{a into v} y_a``, how much ``v`` is visited. A route is a path from the start, so
every set ``S`` of nodes without the start that holds a visited node ``k`` must be entered:

    y(delta_in(S)) >= x_k                       (the connectivity cut of ``(S, k)``)

which, with the flow balance, is the generalised subtour elimination constraint
``y(inside S) <= x(S) - x_k``. :func:`violated_cuts` finds violated ones:

- **components**: the support graph (arcs with ``y_a > 0``) split into pieces; a piece without
  the start is a violated cut for each of its nodes (for an integer solution: each cycle apart
  from the path);
- **minimum cuts** (fractional solutions): for each node ``k``, most visited first, the maximum
  flow from the start to ``k`` with capacities ``y``; less than ``x_k`` gives the violated cut of
  the minimum cut's sink side. Nodes that such a set already holds (and visited no more than
  ``k``) are skipped in that round.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, maximum_flow

SUPPORT = 1e-6
"""Arc values at most this count as zero."""
VIOLATION = 1e-4
"""A cut counts as violated when ``x_k - y(delta_in(S))`` exceeds this."""
FLOW_SCALE = 1_000_000
"""scipy's maximum flow takes integer capacities: ``y`` in millionths (rounded down)."""


Cut = tuple[NDArray[np.bool_], int]
"""A node set ``S`` (mask over all nodes) and the node ``k`` in it."""


def visits(head: NDArray[np.int64], y: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """``x_v``: the total value of the arcs into each node."""
    return np.bincount(head, weights=y, minlength=n).astype(float)


def cut_row(
    cut: Cut, tail: NDArray[np.int64], head: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The cut ``in(k) - y(delta_in(S)) <= 0`` as (arc indices, coefficients): ``+1`` on the
    arcs from inside ``S`` into ``k``, ``-1`` on the arcs from outside into ``S`` but not ``k``
    (arcs from outside into ``k`` cancel)."""
    inside, k = cut
    from_in, to_in = inside[tail], inside[head]
    plus = np.flatnonzero(from_in & (head == k))
    minus = np.flatnonzero(~from_in & to_in & (head != k))
    return np.concatenate([plus, minus]), np.concatenate([np.ones(len(plus)), -np.ones(len(minus))])


def component_cuts(
    tail: NDArray[np.int64], head: NDArray[np.int64], y: NDArray[np.float64], start: int, n: int
) -> list[Cut]:
    """For each piece of the support graph without the start: its cut for each visited node."""
    x = visits(head, y, n)
    support = y > SUPPORT
    graph = csr_matrix((np.ones(int(support.sum())), (tail[support], head[support])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    cuts: list[Cut] = []
    for piece in range(count):
        if piece == label[start]:
            continue
        inside = label == piece
        cuts.extend((inside, int(k)) for k in np.flatnonzero(inside & (x > SUPPORT)))
    return cuts


def min_cut_cuts(
    tail: NDArray[np.int64],
    head: NDArray[np.int64],
    y: NDArray[np.float64],
    start: int,
    n: int,
    least_visit: float = 1e-3,
) -> list[Cut]:
    """Violated cuts from maximum flows start -> ``k`` on the support graph (module docstring)."""
    x = visits(head, y, n)
    support = y > SUPPORT
    nodes = np.unique(np.concatenate([tail[support], head[support], [start]]))
    local = np.full(n, -1, dtype=np.int64)
    local[nodes] = np.arange(len(nodes))
    size = len(nodes)
    capacity = np.zeros((size, size), dtype=np.int64)
    np.add.at(
        capacity,
        (local[tail[support]], local[head[support]]),
        np.floor(y[support] * FLOW_SCALE).astype(np.int64),
    )
    graph = csr_matrix(capacity.astype(np.int32))
    source = int(local[start])
    covered = np.zeros(n, dtype=bool)
    cuts: list[Cut] = []
    for k in nodes[np.argsort(-x[nodes], kind="stable")]:
        if x[k] <= least_visit:
            break
        if k == start or covered[k]:
            continue
        result = maximum_flow(graph, source, int(local[k]))
        if result.flow_value >= (x[k] - VIOLATION) * FLOW_SCALE:
            continue
        residual = capacity - result.flow.toarray()
        reached = _reachable(residual > 0, source)
        inside = np.zeros(n, dtype=bool)
        inside[nodes[~reached]] = True
        entering = ~inside[tail] & inside[head]
        if x[k] - y[entering].sum() > VIOLATION:  # the cut in floats, not millionths
            cuts.append((inside, int(k)))
            covered |= inside & (x <= x[k])
    return cuts


def _reachable(arcs: NDArray[np.bool_], source: int) -> NDArray[np.bool_]:
    """Nodes reachable from ``source`` over a dense boolean adjacency matrix."""
    seen = np.zeros(len(arcs), dtype=bool)
    seen[source] = True
    frontier = seen.copy()
    while frontier.any():
        frontier = arcs[frontier].any(axis=0) & ~seen
        seen |= frontier
    return seen


def violated_cuts(
    tail: NDArray[np.int64],
    head: NDArray[np.int64],
    y: NDArray[np.float64],
    start: int,
    n: int,
    fractional: bool = True,
) -> list[Cut]:
    """Violated connectivity cuts of ``y``: the pieces apart from the start, else (if
    ``fractional``) the minimum cuts."""
    cuts = component_cuts(tail, head, y, start, n)
    if cuts or not fractional:
        return cuts
    return min_cut_cuts(tail, head, y, start, n)


def split_arcs(
    chosen: NDArray[np.int64], tail: NDArray[np.int64], head: NDArray[np.int64], start: int, goal: int
) -> tuple[list[int], list[list[int]]]:
    """The start-goal path and the cycles among the chosen arcs (of an integer solution)."""
    succ = {int(tail[a]): int(head[a]) for a in chosen}
    path = [start]
    while path[-1] != goal and path[-1] in succ:
        path.append(succ.pop(path[-1]))
    cycles = []
    while succ:
        first, nxt = succ.popitem()
        cycle = [first]
        while nxt != first:
            cycle.append(nxt)
            nxt = succ.pop(nxt)
        cycles.append(cycle)
    return path, cycles
