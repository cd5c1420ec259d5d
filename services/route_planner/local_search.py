"""Local improvement of a route: segment exchanges, alone and in pairs.

DE finds the region of a good route; the last few tasks are usually a detour or two away, often
paid for by shortening the route somewhere else. The neighbourhood of a route
``(s, ..., a, ..., b, ..., g)``:

- **segment exchange**: the ``r`` nodes between ``a`` and ``b`` (``r`` = 0, 1 or 2) are replaced by
  ``k`` nodes not on the route (``k`` = 0, 1 or 2): inserting a detour (r=0), dropping one (k=0),
  swapping nodes (r, k >= 1);
- **pair**: two exchanges at non-overlapping places at once, one that frees time and one that
  spends it, so the route can give up a little here to gain more there;
- **deep exchange**: a stretch of up to 6 steps replaced by any simple path of up to 5 inner
  nodes (every such path expanded at once, level by level), tried when nothing above improves.

Each round evaluates every move as arrays, applies the best that keeps the route a simple path
within the budget and improves the objective (or, at equal objective, uses more of the budget:
eq. 17's tie-break), and stops when none does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from auv_mission.services.route_planner.routes import TIME_TOLERANCE_S, RouteGraph, objective_value

MAX_PAIR_SIDE = 300
"""Moves per side (time-freeing, gaining) considered for pairs: at most 300 x 300 pairs a round."""


@dataclass(frozen=True, eq=False)
class Moves:
    """Segment exchanges as arrays: change of weight, time and risk/priority sum; the route
    positions ``lo < hi`` of the kept end nodes ``a``, ``b``; the new nodes ``x``, ``y`` (-1: none)."""

    dw: NDArray[np.float64]
    dt: NDArray[np.float64]
    dr: NDArray[np.float64]
    lo: NDArray[np.int64]
    hi: NDArray[np.int64]
    x: NDArray[np.int64]
    y: NDArray[np.int64]

    @classmethod
    def concat(cls, parts: list[Moves]) -> Moves:
        return cls(
            *(
                np.concatenate([getattr(p, f) for p in parts])
                for f in ("dw", "dt", "dr", "lo", "hi", "x", "y")
            )
        )

    def __len__(self) -> int:
        return len(self.dw)

    def take(self, index: NDArray[np.int64]) -> Moves:
        return Moves(*(getattr(self, f)[index] for f in ("dw", "dt", "dr", "lo", "hi", "x", "y")))


def _segment_moves(route: list[int], graph: RouteGraph) -> Moves:
    """Every segment exchange of the route (module docstring)."""
    w, t, rp = graph.weight, graph.time_s, graph.risk_per_priority
    nodes = np.asarray(route)
    on_route = np.zeros(graph.n, dtype=bool)
    on_route[nodes] = True
    free = np.flatnonzero(~on_route)
    step_w = w[nodes[:-1], nodes[1:]]
    step_t = t[nodes[:-1], nodes[1:]]
    step_r = rp[nodes[:-1], nodes[1:]]
    parts: list[Moves] = []
    none = np.array([], dtype=np.int64)
    for lo in range(len(route) - 1):
        a = route[lo]
        near_a = free[np.isfinite(t[a, free])]
        for removed in range(3):
            hi = lo + removed + 1
            if hi >= len(route):
                break
            b = route[hi]
            base_w, base_t, base_r = step_w[lo:hi].sum(), step_t[lo:hi].sum(), step_r[lo:hi].sum()
            if removed > 0 and np.isfinite(t[a, b]):  # k = 0: a -> b directly
                parts.append(
                    _moves([w[a, b] - base_w], [t[a, b] - base_t], [rp[a, b] - base_r], lo, hi, [-1], [-1])
                )
            if near_a.size == 0:
                continue
            xs = near_a[np.isfinite(t[near_a, b])]  # k = 1: a -> x -> b
            if xs.size:
                parts.append(
                    _moves(
                        w[a, xs] + w[xs, b] - base_w,
                        t[a, xs] + t[xs, b] - base_t,
                        rp[a, xs] + rp[xs, b] - base_r,
                        lo,
                        hi,
                        xs,
                        np.full_like(xs, -1),
                    )
                )
            near_b = free[np.isfinite(t[free, b])]  # k = 2: a -> x -> y -> b
            if near_b.size:
                xi, yi = np.nonzero(
                    np.isfinite(t[np.ix_(near_a, near_b)]) & (near_a[:, None] != near_b[None, :])
                )
                x, y = near_a[xi], near_b[yi]
                if x.size:
                    parts.append(
                        _moves(
                            w[a, x] + w[x, y] + w[y, b] - base_w,
                            t[a, x] + t[x, y] + t[y, b] - base_t,
                            rp[a, x] + rp[x, y] + rp[y, b] - base_r,
                            lo,
                            hi,
                            x,
                            y,
                        )
                    )
    if not parts:
        empty = np.zeros(0)
        return Moves(empty, empty, empty, none, none, none, none)
    return Moves.concat(parts)


def _moves(dw: object, dt: object, dr: object, lo: int, hi: int, x: object, y: object) -> Moves:
    x_arr = np.asarray(x, dtype=np.int64)
    k = len(x_arr)
    return Moves(
        np.asarray(dw, dtype=float),
        np.asarray(dt, dtype=float),
        np.asarray(dr, dtype=float),
        np.full(k, lo, np.int64),
        np.full(k, hi, np.int64),
        x_arr,
        np.asarray(y, dtype=np.int64),
    )


def _apply(route: list[int], lo: int, hi: int, x: int, y: int) -> list[int]:
    middle = [v for v in (x, y) if v >= 0]
    return [*route[: lo + 1], *middle, *route[hi:]]


def _choose(gain: NDArray[np.float64], dt: NDArray[np.float64], ok: NDArray[np.bool_], tol: float) -> int:
    """The best improving move, else the tie that uses the most extra time; -1 if none."""
    improving = ok & (gain > tol)
    if improving.any():
        return int(np.argmax(np.where(improving, gain, -np.inf)))
    ties = ok & (np.abs(gain) <= tol) & (dt > 1e-9)
    if ties.any():
        return int(np.argmax(np.where(ties, dt, -np.inf)))
    return -1


def _best_pair(
    moves: Moves,
    totals: tuple[float, float, float],
    now: float,
    graph: RouteGraph,
    objective: str,
    phi: tuple[float, float],
    tol: float,
) -> tuple[int, int] | None:
    """The best improving pair: one move that frees time with one that gains, apart."""
    weight, time_s, risk = totals
    budget = graph.budget_s + TIME_TOLERANCE_S
    freeing = np.flatnonzero(moves.dt < 0.0)
    gaining = np.flatnonzero(moves.dw > 0.0)
    if freeing.size == 0 or gaining.size == 0:
        return None
    freeing = freeing[np.argsort(moves.dt[freeing] - 1e-3 * moves.dw[freeing])[:MAX_PAIR_SIDE]]
    gaining = gaining[np.argsort(-moves.dw[gaining])[:MAX_PAIR_SIDE]]
    f, g = moves.take(freeing), moves.take(gaining)
    apart = (f.hi[:, None] <= g.lo[None, :]) | (g.hi[None, :] <= f.lo[:, None])
    fx, fy, gx, gy = f.x[:, None], f.y[:, None], g.x[None, :], g.y[None, :]
    distinct = ((fx < 0) | ((fx != gx) & (fx != gy))) & ((fy < 0) | ((fy != gx) & (fy != gy)))
    dt = f.dt[:, None] + g.dt[None, :]
    value = objective_value(
        weight + f.dw[:, None] + g.dw[None, :],
        time_s + dt,
        risk + f.dr[:, None] + g.dr[None, :],
        graph,
        objective,
        phi,
    )
    ok = apart & distinct & (time_s + dt <= budget)
    best = _choose((value - now).ravel(), dt.ravel(), ok.ravel(), tol)
    if best < 0:
        return None
    i, j = np.unravel_index(best, ok.shape)
    return int(freeing[i]), int(gaining[j])


def _deep_exchange(
    route: list[int],
    graph: RouteGraph,
    objective: str,
    phi: tuple[float, float],
    now: float,
    tol: float,
    depth: int = 5,
    span: int = 6,
) -> list[int] | None:
    """The best improving replacement of a stretch ``route[lo..hi]`` (``hi - lo <= span``) by any
    simple path of at most ``depth`` inner nodes, found by expanding every path from
    ``route[lo]`` at once (arrays of paths, level by level). ``None`` if nothing improves."""
    t, w, rp = graph.time_s, graph.weight, graph.risk_per_priority
    nodes = np.asarray(route)
    steps = np.stack([w[nodes[:-1], nodes[1:]], t[nodes[:-1], nodes[1:]], rp[nodes[:-1], nodes[1:]]])
    prefix = np.concatenate([np.zeros((3, 1)), np.cumsum(steps, axis=1)], axis=1)  # (3, L)
    total_w, total_t, total_r = prefix[:, -1]
    budget = graph.budget_s + TIME_TOLERANCE_S
    position = np.full(graph.n, -1)
    position[nodes] = np.arange(len(route))
    best_value, best_route = now + tol, None
    for lo in range(len(route) - 2):
        top = min(len(route) - 1, lo + span)
        # Inner nodes may be off the route or in route[lo+1 .. top-1]; a path to route[hi] may
        # only use those of the window before hi (checked per path below).
        allowed = (position < 0) | ((position > lo) & (position < top))
        paths = np.array([[route[lo]]])
        pw, pt, pr = np.zeros(1), np.zeros(1), np.zeros(1)
        reach = np.full(1, lo)  # furthest window position a path uses
        for level in range(depth + 1):
            last = paths[:, -1]
            # Close at each window end b = route[hi] the path can step onto.
            for hi in range(lo + 2, top + 1):
                b = route[hi]
                ok = np.isfinite(t[last, b]) & (reach < hi)
                if not ok.any():
                    continue
                new_w = total_w - (prefix[0, hi] - prefix[0, lo]) + pw + w[last, b]
                new_t = total_t - (prefix[1, hi] - prefix[1, lo]) + pt + t[last, b]
                new_r = total_r - (prefix[2, hi] - prefix[2, lo]) + pr + rp[last, b]
                value = np.where(
                    ok & (new_t <= budget),
                    objective_value(new_w, new_t, new_r, graph, objective, phi),
                    -np.inf,
                )
                k = int(np.argmax(value))
                if value[k] > best_value:
                    best_value = float(value[k])
                    best_route = [*route[:lo], *paths[k].tolist(), *route[hi:]]
            if level == depth:
                break
            # Extend every path by every allowed neighbour not on it.
            step = np.isfinite(t[last]) & allowed[np.newaxis, :]
            on_path = np.zeros((len(paths), graph.n), dtype=bool)
            np.put_along_axis(on_path, paths, True, axis=1)
            step &= ~on_path
            pi, nxt = np.nonzero(step)
            if pi.size == 0:
                break
            pw = pw[pi] + w[last[pi], nxt]
            pt = pt[pi] + t[last[pi], nxt]
            pr = pr[pi] + rp[last[pi], nxt]
            keep = total_t - (prefix[1, top] - prefix[1, lo]) + pt <= budget  # cannot fit anywhere
            paths = np.column_stack([paths[pi], nxt])[keep]
            pw, pt, pr, nxt = pw[keep], pt[keep], pr[keep], nxt[keep]
            reach = np.maximum(reach[pi][keep], np.where(position[nxt] > lo, position[nxt], lo))
    return best_route


def improve(
    route: list[int],
    graph: RouteGraph,
    objective: str = "weight",
    phi: tuple[float, float] = (1.0, 1.0),
    max_rounds: int = 500,
    deep: bool = True,
) -> tuple[list[int], int]:
    """The route after best-improvement local search; also the number of moves applied.

    ``deep``: when no exchange or pair improves, try :func:`_deep_exchange` before stopping.
    """
    route = list(route)
    budget = graph.budget_s + TIME_TOLERANCE_S
    for rounds in range(max_rounds):
        moves = _segment_moves(route, graph)
        if len(moves) == 0:
            return route, rounds
        a, b = np.asarray(route[:-1]), np.asarray(route[1:])
        totals = (
            float(graph.weight[a, b].sum()),
            float(graph.time_s[a, b].sum()),
            float(graph.risk_per_priority[a, b].sum()),
        )
        weight, time_s, risk = totals
        now = float(objective_value(weight, time_s, risk, graph, objective, phi))
        tol = 1e-9 * max(abs(now), 1.0)
        value = objective_value(weight + moves.dw, time_s + moves.dt, risk + moves.dr, graph, objective, phi)
        best = _choose(value - now, moves.dt, time_s + moves.dt <= budget, tol)
        if best >= 0:
            route = _apply(
                route, int(moves.lo[best]), int(moves.hi[best]), int(moves.x[best]), int(moves.y[best])
            )
            continue
        pair = _best_pair(moves, totals, now, graph, objective, phi, tol)
        if pair is None:
            deeper = _deep_exchange(route, graph, objective, phi, now, tol) if deep else None
            if deeper is None:
                return route, rounds
            route = deeper
            continue
        for m in sorted(pair, key=lambda k: -int(moves.lo[k])):  # the later place first
            route = _apply(route, int(moves.lo[m]), int(moves.hi[m]), int(moves.x[m]), int(moves.y[m]))
    return route, max_rounds
