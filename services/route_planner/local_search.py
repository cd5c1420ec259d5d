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
  nodes (every such path expanded at once, level by level), tried when nothing above improves;
- **shortening**: 2-opt (a stretch reversed) and or-opt (1-3 nodes moved elsewhere) moves that
  keep which nodes the route visits and save time; applied until none is left, then exchanges
  again, kept if the result beats the route (the classic orienteering heuristics, Tsiligirides
  1984, Chao, Golden and Wasil 1996: shorten the route, then insert);
- **kick** (for iterated local search): random stretches cut out, for the search to rebuild.

Each round evaluates every move as arrays, applies the best that keeps the route a simple path
within the budget and improves the objective (or, at equal objective, uses more of the budget:
eq. 17's tie-break), and stops when none does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.services.route_planner.routes import (
    TIME_TOLERANCE_S,
    RouteGraph,
    objective_value,
    strictly_better,
)

MAX_PAIR_SIDE = 300
"""Moves per side (time-freeing, gaining) considered for pairs: at most 300 x 300 pairs a round."""


MAX_DEEP_PATHS = 4000
"""Paths kept per level of a deep exchange (a sparse graph of the paper's size rarely has more; a
complete graph has millions)."""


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
    """Every segment exchange of the route (module docstring), all places at once as arrays.

    Moves that cannot be within the budget, alone or with the most time-freeing move of at most
    one new node, are left out (in a complete graph most two-node detours are).
    """
    w, t, rp = graph.weight, graph.time_s, graph.risk_per_priority
    nodes = np.asarray(route)
    length = len(nodes)
    on_route = np.zeros(graph.n, dtype=bool)
    on_route[nodes] = True
    free = np.flatnonzero(~on_route)
    steps = np.stack([w[nodes[:-1], nodes[1:]], t[nodes[:-1], nodes[1:]], rp[nodes[:-1], nodes[1:]]])
    prefix = np.concatenate([np.zeros((3, 1)), np.cumsum(steps, axis=1)], axis=1)
    lo = np.concatenate([np.arange(length - 1 - r) for r in range(3)]).astype(np.int64)
    hi = lo + np.concatenate([np.full(max(length - 1 - r, 0), r + 1) for r in range(3)]).astype(np.int64)
    base_w, base_t, base_r = (prefix[:, hi] - prefix[:, lo])[:, :, None]
    a, b = nodes[lo][:, None], nodes[hi][:, None]
    slack = graph.budget_s + TIME_TOLERANCE_S - prefix[1, -1]
    parts: list[Moves] = []
    # k = 0: a -> b directly (removed > 0)
    direct = np.flatnonzero((hi - lo > 1) & np.isfinite(t[nodes[lo], nodes[hi]]))
    minus = np.full(direct.size, -1, np.int64)
    if direct.size:
        aa, bb = nodes[lo[direct]], nodes[hi[direct]]
        parts.append(
            Moves(
                w[aa, bb] - base_w[direct, 0],
                t[aa, bb] - base_t[direct, 0],
                rp[aa, bb] - base_r[direct, 0],
                lo[direct],
                hi[direct],
                minus,
                minus,
            )
        )
    if free.size:
        # k = 1: a -> x -> b
        ta, tb = t[a, free[None, :]], t[free[None, :], b]  # (places, free)
        dt1 = ta + tb - base_t
        pi, xi = np.nonzero(np.isfinite(dt1))
        x = free[xi]
        aa, bb = nodes[lo[pi]], nodes[hi[pi]]
        minus = np.full(pi.size, -1, np.int64)
        parts.append(
            Moves(
                w[aa, x] + w[x, bb] - base_w[pi, 0],
                dt1[pi, xi],
                rp[aa, x] + rp[x, bb] - base_r[pi, 0],
                lo[pi],
                hi[pi],
                x,
                minus,
            )
        )
        freed = -min((float(p.dt.min(initial=0.0)) for p in parts), default=0.0)
        # k = 2: a -> x -> y -> b; t(x, y) >= 0, so a -> x and y -> b alone must fit
        bound = slack + max(freed, 0.0) + base_t[:, 0]
        pi, xi = np.nonzero(ta + tb.min(axis=1, keepdims=True) <= bound[:, None])
        if pi.size:
            x = free[xi]
            dt2 = ta[pi, xi][:, None] + t[x[:, None], free[None, :]] + tb[pi] - base_t[pi, 0][:, None]
            si, yi = np.nonzero(dt2 <= slack + max(freed, 0.0))
            pi, x, y = pi[si], x[si], free[yi]
            aa, bb = nodes[lo[pi]], nodes[hi[pi]]
            parts.append(
                Moves(
                    w[aa, x] + w[x, y] + w[y, bb] - base_w[pi, 0],
                    dt2[si, yi],
                    rp[aa, x] + rp[x, y] + rp[y, bb] - base_r[pi, 0],
                    lo[pi],
                    hi[pi],
                    x,
                    y,
                )
            )
    if not parts:
        empty, none = np.zeros(0), np.zeros(0, dtype=np.int64)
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
    max_paths: int = MAX_DEEP_PATHS,
) -> list[int] | None:
    """The best improving replacement of a stretch ``route[lo..hi]`` (``hi - lo <= span``) by any
    simple path of at most ``depth`` inner nodes, found by expanding every path from
    ``route[lo]`` at once (arrays of paths, level by level; at most ``max_paths`` a level, those
    of most weight). ``None`` if nothing improves."""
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
            keep = np.flatnonzero(total_t - (prefix[1, top] - prefix[1, lo]) + pt <= budget)  # else no fit
            if keep.size > max_paths:  # a dense graph: only the paths of most weight, then least time
                keep = keep[np.lexsort((pt[keep], -pw[keep]))[:max_paths]]
            pi = pi[keep]
            paths = np.column_stack([paths[pi], nxt[keep]])
            pw, pt, pr, nxt = pw[keep], pt[keep], pr[keep], nxt[keep]
            reach = np.maximum(reach[pi], np.where(position[nxt] > lo, position[nxt], lo))
    return best_route


def _two_opt_moves(route: list[int], graph: RouteGraph) -> tuple[NDArray[Any], ...]:
    """Every 2-opt move: ``(.., a, b, .., c, d, ..)`` to ``(.., a, c, .., b, d, ..)`` (the stretch
    ``b .. c`` reversed: its own edges keep their weight, and their time too unless the problem
    times each direction, :func:`_reversal_s`). Arrays over ``(i, j)``, ``a = route[i]``,
    ``c = route[j]``: ``dw, dt, dr, i, j`` (``inf`` time where ``a - c`` or ``b - d`` is not an edge)."""
    w, t, rp = graph.weight, graph.time_s, graph.risk_per_priority
    nodes = np.asarray(route)
    i, j = np.triu_indices(len(nodes) - 1, k=2)
    a, b, c, d = nodes[i], nodes[i + 1], nodes[j], nodes[j + 1]
    flip = _reversal_s(nodes, graph)
    return (
        w[a, c] + w[b, d] - w[a, b] - w[c, d],
        t[a, c] + t[b, d] - t[a, b] - t[c, d] + flip[j] - flip[i + 1],
        rp[a, c] + rp[b, d] - rp[a, b] - rp[c, d],
        i,
        j,
    )


def _reversal_s(nodes: NDArray[np.int64], graph: RouteGraph) -> NDArray[np.float64]:
    """Prefix sums of what flying each step of the route the other way adds to its time:
    ``out[k] - out[m]`` for the stretch ``nodes[m .. k]`` reversed (all 0 when both directions of
    every edge take the same time)."""
    t = graph.time_s
    back = t[nodes[1:], nodes[:-1]] - t[nodes[:-1], nodes[1:]]
    return np.concatenate([[0.0], np.cumsum(back)])


def _or_opt_moves(route: list[int], graph: RouteGraph) -> tuple[NDArray[Any], ...]:
    """The or-opt moves that save time: a stretch ``route[i .. i+s-1]`` (``s`` = 1-3 inner nodes)
    taken out (``route[i-1] - route[i+s]`` joined) and put between ``route[j]`` and
    ``route[j+1]`` elsewhere, as it was or reversed. Flat arrays ``dw, dt, dr, i, s, j, reversed``."""
    w, t, rp = graph.weight, graph.time_s, graph.risk_per_priority
    nodes = np.asarray(route)
    length = len(nodes)
    # Every (i, s) at once: the stretch route[i .. i+s-1] is inner (route[i+s] exists).
    s = np.concatenate([np.full(max(length - 1 - k, 0), k) for k in range(1, 4)]).astype(np.int64)
    i = np.concatenate([np.arange(1, length - k) for k in range(1, 4)]).astype(np.int64)
    if i.size == 0:
        return tuple(np.zeros(0) for _ in range(7))
    j = np.arange(length - 1)
    rj, rj1 = nodes[j], nodes[j + 1]
    p, q, f, last = nodes[i - 1], nodes[i + s], nodes[i], nodes[i + s - 1]
    out_t = t[p, q] - t[p, f] - t[last, q]
    apart = (j[None, :] <= i[:, None] - 2) | (j[None, :] >= i[:, None] + s[:, None])
    head = np.stack([f, last])[:, :, None]  # (reversed, stretch, 1)
    tail = np.stack([last, f])[:, :, None]
    flip = _reversal_s(nodes, graph)
    turned = np.stack([np.zeros(len(i)), flip[i + s - 1] - flip[i]])[:, :, None]  # the stretch reversed
    dt = out_t[None, :, None] + t[rj[None, None, :], head] + t[tail, rj1[None, None, :]] - t[rj, rj1] + turned
    rev, ii, jj = np.nonzero(apart[None] & (dt < -1e-9))
    h, tl, x, y = head[rev, ii, 0], tail[rev, ii, 0], rj[jj], rj1[jj]
    pp, qq, ff, ll = p[ii], q[ii], f[ii], last[ii]
    # out: p - f and last - q, in: p - q; out: x - y, in: x - head and tail - y
    dw = w[pp, qq] - w[pp, ff] - w[ll, qq] + w[x, h] + w[tl, y] - w[x, y]
    dr = rp[pp, qq] - rp[pp, ff] - rp[ll, qq] + rp[x, h] + rp[tl, y] - rp[x, y]
    return dw, dt[rev, ii, jj], dr, i[ii], s[ii], j[jj], rev


def _shorten(
    route: list[int], graph: RouteGraph, objective: str, phi: tuple[float, float], max_rounds: int = 200
) -> list[int]:
    """The route made shorter by 2-opt and or-opt moves (the order of its nodes changes, not which
    nodes it visits) while its objective at equal time does not drop: the best time saving
    first, until none is left. This frees time for insertions (the classic orienteering
    heuristics: Tsiligirides 1984, Chao, Golden and Wasil 1996), even where eq. 17's tie-break
    alone would prefer the longer route."""
    route = list(route)
    for _ in range(max_rounds):
        a, b = np.asarray(route[:-1]), np.asarray(route[1:])
        weight = float(graph.weight[a, b].sum())
        time_s = float(graph.time_s[a, b].sum())
        risk = float(graph.risk_per_priority[a, b].sum())
        now = float(objective_value(weight, time_s, risk, graph, objective, phi))
        tol = 1e-9 * max(abs(now), 1.0)
        best_dt, best_route = -1e-9, None
        two = _two_opt_moves(route, graph)
        orr = _or_opt_moves(route, graph)
        for kind, (dw, dt, dr, *where) in (("2-opt", two), ("or-opt", orr)):
            if dt.size == 0:
                continue
            keep = objective_value(weight + dw, time_s, risk + dr, graph, objective, phi) >= now - tol
            saving = np.where(keep & np.isfinite(dt), dt, np.inf)
            k = int(np.argmin(saving))
            if saving[k] < best_dt:
                best_dt = float(saving[k])
                best_route = _apply_reorder(route, kind, [int(v[k]) for v in where])
        if best_route is None:
            return route
        route = best_route
    return route


def _apply_reorder(route: list[int], kind: str, where: list[int]) -> list[int]:
    if kind == "2-opt":
        i, j = where
        return [*route[: i + 1], *route[j:i:-1], *route[j + 1 :]]
    i, s, j, rev = where
    stretch = route[i : i + s]
    if rev:
        stretch = stretch[::-1]
    rest = [*route[:i], *route[i + s :]]
    at = j + 1 if j < i else j + 1 - s  # route[j] is rest[at - 1]
    return [*rest[:at], *stretch, *rest[at:]]


def _totals(
    route: list[int], graph: RouteGraph, objective: str, phi: tuple[float, float]
) -> tuple[float, float]:
    """``(objective, time)`` of a route, to compare with :func:`routes.strictly_better`'s order."""
    a, b = np.asarray(route[:-1], dtype=np.int64), np.asarray(route[1:], dtype=np.int64)
    time_s = float(graph.time_s[a, b].sum())
    value = objective_value(
        float(graph.weight[a, b].sum()),
        time_s,
        float(graph.risk_per_priority[a, b].sum()),
        graph,
        objective,
        phi,
    )
    return float(value), time_s


def _climb(
    route: list[int],
    graph: RouteGraph,
    objective: str,
    phi: tuple[float, float],
    max_rounds: int,
) -> tuple[list[int], int]:
    """Best-improvement segment exchanges and pairs of them until none improves."""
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
            return route, rounds
        for m in sorted(pair, key=lambda k: -int(moves.lo[k])):  # the later place first
            route = _apply(route, int(moves.lo[m]), int(moves.hi[m]), int(moves.x[m]), int(moves.y[m]))
    return route, max_rounds


def improve(
    route: list[int],
    graph: RouteGraph,
    objective: str = "weight",
    phi: tuple[float, float] = (1.0, 1.0),
    max_rounds: int = 500,
    deep: bool = True,
    shorten: bool = True,
) -> tuple[list[int], int]:
    """The route after best-improvement local search; also the number of moves applied.

    Segment exchanges and pairs until none improves; then ``shorten`` (:func:`_shorten`, 2-opt
    and or-opt) and exchanges again, kept if the result beats the route (eq. 17's order); then
    ``deep`` (:func:`_deep_exchange`); and so on until nothing improves.
    """
    if len(route) < 2:
        return list(route), 0
    route, total = _climb(route, graph, objective, phi, max_rounds)
    while total < max_rounds:
        here = _totals(route, graph, objective, phi)
        if shorten:
            short = _shorten(route, graph, objective, phi)
            if short != route:
                candidate, moves = _climb(short, graph, objective, phi, max_rounds - total)
                total += moves + 1
                if strictly_better(_totals(candidate, graph, objective, phi), here):
                    route = candidate
                    continue
        if not deep:
            break
        now, _ = here
        deeper = _deep_exchange(route, graph, objective, phi, now, 1e-9 * max(abs(now), 1.0))
        if deeper is None:
            break
        route, moves = _climb(deeper, graph, objective, phi, max_rounds - total)
        total += moves + 1
    return route, total


def kick(route: list[int], graph: RouteGraph, rng: np.random.Generator, drops: int = 2) -> list[int]:
    """The route with ``drops`` random stretches of 1-4 inner nodes cut out (``a .. b`` replaced
    by the edge ``a - b`` where there is one): the perturbation of iterated local search, which
    then lets :func:`improve` rebuild the route differently."""
    route = list(route)
    for _ in range(drops):
        if len(route) < 3:
            break
        lo = int(rng.integers(0, len(route) - 2))
        for removed in rng.permutation(np.arange(1, min(4, len(route) - 2 - lo) + 1)):
            hi = lo + int(removed) + 1
            if np.isfinite(graph.time_s[route[lo], route[hi]]):
                route = [*route[: lo + 1], *route[hi:]]
                break
    return route
