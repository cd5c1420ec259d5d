"""The exact route planner's solver: connectivity cuts at the root, then MIP rounds (HiGHS).

The program is :mod:`exact`'s (a binary ``y_a`` per direction of each usable edge, flow balance,
each node entered at most once, the budget, the same objective with its tie-break), solved
with highspy instead of ``scipy.optimize.milp`` so that the model stays in one solver, rows are
added to it, and a known route is handed to it as a start. Three things on top:

1. **Two-node subtour cuts up front**: ``y_ij + y_ji <= x_i`` and ``<= x_j`` for each edge
   (``x_v = in(v)``, the start counts as visited): an edge's two directions can only be used,
   even fractionally, as far as its ends are visited (the plain "each edge once" row is kept).
2. **Root cut loop**: the linear relaxation is solved, its violated connectivity cuts
   (:mod:`cuts`: pieces apart from the start, then minimum cuts from the start to each
   visited node) added, and solved again (dual simplex from the last basis) until none is
   violated or the bound stalls.
3. **MIP rounds**: the program with all cuts so far, as a MIP, started from the best route known
   (Differential Evolution's unless ``warm_start`` is off, then each round's best). A solution
   whose arcs close cycles apart from the path gets their cuts (one per node of each cycle,
   also for every other cyclic solution HiGHS met in that round) and the MIP is solved again.
   A solution that is one simple path and proved optimal ends it.

``rounds`` counts every relaxation solved (linear and MIP).

The program is :class:`ArcModel` (directed: one variable per direction of each edge, so times
may differ by direction). An undirected program (a ``z_e`` per edge and an ``x_v`` per node, cuts
``z(delta(S)) >= 2 x_k``) was measured slower on the 100-waypoint problems and removed
(docs/route_planner.md).
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from typing import Any

import highspy
import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix, vstack

from auv_mission.services.route_planner.cuts import (
    Cut,
    cut_row,
    split_arcs,
    violated_cuts,
)

INF = highspy.kHighsInf
ROOT_STALL_ROUNDS = 5
ROOT_STALL = 1e-4
"""The root loop stops once its bound improved by less than this (relative) in the last
``ROOT_STALL_ROUNDS`` rounds: the cuts left are for the MIP rounds to find."""


@dataclass
class ArcModel:
    """The arcs, the objective and the base rows of the program."""

    tail: NDArray[np.int64]
    head: NDArray[np.int64]
    times: NDArray[np.float64]
    cost: NDArray[np.float64]
    """Minimised: minus (weight + tie-break)."""
    start: int
    goal: int
    n: int
    known: set[tuple[int, bytes]] = field(default_factory=set)

    @property
    def m(self) -> int:
        return len(self.tail)

    def lower(self) -> NDArray[np.float64]:
        return np.zeros(self.m)

    def upper(self) -> NDArray[np.float64]:
        upper = np.ones(self.m)
        upper[(self.head == self.start) | (self.tail == self.goal)] = 0.0
        return upper

    def separate(self, y: NDArray[np.float64]) -> list[Cut]:
        return violated_cuts(self.tail, self.head, y, self.start, self.n)

    def split(self, y: NDArray[np.float64]) -> tuple[list[int], list[Cut]]:
        """The path of an integer solution, and the cuts of its cycles (one per node)."""
        path, cycles = split_arcs(np.flatnonzero(y > 0.5), self.tail, self.head, self.start, self.goal)
        return path, cycle_cuts(cycles, self.n)

    def base_rows(self, budget_s: float) -> tuple[csr_matrix, NDArray[np.float64], NDArray[np.float64]]:
        n, m, start, goal = self.n, self.m, self.start, self.goal
        cols = np.arange(m)
        out_m = csr_matrix((np.ones(m), (self.tail, cols)), shape=(n, m))
        in_m = csr_matrix((np.ones(m), (self.head, cols)), shape=(n, m))
        balance = np.zeros(n)
        balance[start] += 1.0
        balance[goal] -= 1.0
        in_cap = np.ones(n)
        in_cap[start] = 0.0
        out_cap = np.ones(n)
        out_cap[goal] = 0.0
        half = m // 2
        pair = np.concatenate([np.arange(half)] * 2)
        once = csr_matrix((np.ones(m), (pair, cols)), shape=(half, m))
        # y_ij + y_ji - in(i) <= 0 for each end i of each edge but the start.
        ends = np.concatenate([self.tail[:half], self.head[:half]])
        edges = np.concatenate([np.arange(half)] * 2)
        keep = ends != start
        ends, edges = ends[keep], edges[keep]
        rows = np.arange(len(ends))
        pick = csr_matrix((np.ones(len(ends)), (rows, ends)), shape=(len(ends), n))
        both = csr_matrix(
            (np.ones(2 * len(ends)), (np.concatenate([rows, rows]), np.concatenate([edges, edges + half]))),
            shape=(len(ends), m),
        )
        pairs = both - pick @ in_m
        matrix = vstack([out_m - in_m, in_m, out_m, once, pairs, csr_matrix(self.times[np.newaxis, :])])
        lower = np.concatenate(
            [balance, np.zeros(n), np.zeros(n), np.zeros(half), np.full(len(ends), -INF), [-INF]]
        )
        upper = np.concatenate([balance, in_cap, out_cap, np.ones(half), np.zeros(len(ends)), [budget_s]])
        return matrix.tocsr(), lower, upper

    def new_rows(self, cuts: list[Cut]) -> tuple[csr_matrix, NDArray[np.float64]] | None:
        """The rows of the cuts not added before (``None``: no new one)."""
        indptr, indices, values = [0], [], []
        for cut in cuts:
            key = (cut[1], np.packbits(cut[0]).tobytes())
            if key in self.known:
                continue
            self.known.add(key)
            cols, coefs = cut_row(cut, self.tail, self.head)
            indices.append(cols)
            values.append(coefs)
            indptr.append(indptr[-1] + len(cols))
        if len(indptr) == 1:
            return None
        matrix = csr_matrix(
            (np.concatenate(values), np.concatenate(indices), np.array(indptr)),
            shape=(len(indptr) - 1, self.m),
        )
        return matrix, np.zeros(matrix.shape[0])

    def route_vector(self, route: list[int]) -> NDArray[np.float64] | None:
        """``y`` of a route, or ``None`` if it uses an arc the program does not have."""
        index = {(int(t), int(h)): a for a, (t, h) in enumerate(zip(self.tail, self.head, strict=True))}
        y = np.zeros(self.m)
        for step in itertools.pairwise(route):
            arc = index.get((int(step[0]), int(step[1])))
            if arc is None:
                return None
            y[arc] = 1.0
        return y


def stalled(bounds: list[float]) -> bool:
    """Whether the root loop's bound improved by less than :data:`ROOT_STALL` (relative) over the
    last :data:`ROOT_STALL_ROUNDS` rounds."""
    return len(bounds) > ROOT_STALL_ROUNDS and (
        bounds[-1 - ROOT_STALL_ROUNDS] - bounds[-1] < ROOT_STALL * abs(bounds[-1])
    )


def cycle_cuts(cycles: list[list[int]], n: int) -> list[Cut]:
    cuts: list[Cut] = []
    for cycle in cycles:
        inside = np.zeros(n, dtype=bool)
        inside[cycle] = True
        cuts.extend((inside, int(k)) for k in cycle)
    return cuts


def _highs(model: ArcModel, budget_s: float) -> highspy.Highs:
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    matrix, row_lower, row_upper = model.base_rows(budget_s)
    lp = highspy.HighsLp()
    lp.num_col_ = model.m
    lp.num_row_ = matrix.shape[0]
    lp.col_cost_ = model.cost
    lp.col_lower_ = model.lower()
    lp.col_upper_ = model.upper()
    lp.row_lower_ = row_lower
    lp.row_upper_ = row_upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.num_col_ = model.m
    lp.a_matrix_.num_row_ = matrix.shape[0]
    lp.a_matrix_.start_ = matrix.indptr.astype(np.int32)
    lp.a_matrix_.index_ = matrix.indices.astype(np.int32)
    lp.a_matrix_.value_ = matrix.data.astype(float)
    h.passModel(lp)
    return h


def _add_rows(h: highspy.Highs, rows: csr_matrix, upper: NDArray[np.float64]) -> None:
    count = rows.shape[0]
    h.addRows(
        count,
        np.full(count, -INF),
        upper,
        rows.nnz,
        rows.indptr[:-1].astype(np.int32),
        rows.indices.astype(np.int32),
        rows.data.astype(float),
    )


def _solution(y: NDArray[np.float64]) -> highspy.HighsSolution:
    solution = highspy.HighsSolution()
    solution.col_value = [float(v) for v in y]
    solution.value_valid = True
    return solution


@dataclass(frozen=True)
class Outcome:
    """What :func:`solve` found: the best route (``None``: none), whether it is proved optimal,
    the relaxations solved, the cuts added and a message."""

    route: list[int] | None
    optimal: bool
    rounds: int
    cuts: int
    message: str
    stats: dict[str, Any] = field(default_factory=dict)


class _Search:
    """One solve: the HiGHS model, the best route so far, the counts."""

    def __init__(
        self,
        model: ArcModel,
        budget_s: float,
        time_limit_s: float,
        max_rounds: int,
        start_route: list[int] | None,
    ) -> None:
        self.model, self.max_rounds = model, max_rounds
        self.started = time.monotonic()
        self.deadline = self.started + time_limit_s
        self.h = _highs(model, budget_s)
        self.best = model.route_vector(start_route) if start_route else None
        self.rounds = self.cuts = 0
        self.stats: dict[str, Any] = {}

    def left(self) -> float:
        return self.deadline - time.monotonic()

    def more(self) -> bool:
        return self.rounds < self.max_rounds and self.left() > 0.0

    def run(self) -> highspy.HighsModelStatus:
        self.h.setOptionValue("time_limit", max(self.left(), 1e-3))
        self.h.run()
        self.rounds += 1
        return self.h.getModelStatus()

    def add(self, cuts: list[Cut]) -> bool:
        """Add the cuts not added before; whether there was one."""
        rows = self.model.new_rows(cuts)
        if rows is None:
            return False
        _add_rows(self.h, *rows)
        self.cuts += rows[0].shape[0]
        return True

    def finish(self, optimal: bool, message: str) -> Outcome:
        route = None if self.best is None else self.model.split(self.best)[0]
        self.stats["wall_s"] = time.monotonic() - self.started
        return Outcome(route, optimal, self.rounds, self.cuts, message, self.stats)

    def root(self) -> Outcome | None:
        """The linear relaxation's cut loop; an outcome if that already ends the search."""
        m = self.model
        bounds: list[float] = []
        while self.more():
            status = self.run()
            if status == highspy.HighsModelStatus.kInfeasible:
                return self.finish(True, "no route within the budget")
            if status != highspy.HighsModelStatus.kOptimal:
                return self.finish(False, STOPPED)
            bounds.append(-self.h.getInfo().objective_function_value)
            y = np.asarray(self.h.getSolution().col_value)
            if stalled(bounds) or not self.add(m.separate(y)):
                break
        self.stats |= {"root_bound": bounds[-1] if bounds else None, "root_rounds": self.rounds}
        self.stats["root_s"] = time.monotonic() - self.started
        return None

    def consider(self, y: NDArray[np.float64]) -> list[Cut]:
        """Keep the path part of an integer solution if it is the best route yet; the cuts of
        its cycles (one per node of each)."""
        m = self.model
        path, cuts = m.split(y)
        if path[-1] == m.goal:
            path_y = m.route_vector(path)
            if path_y is not None and (self.best is None or m.cost @ path_y < m.cost @ self.best - 1e-12):
                self.best = path_y
        return cuts

    def mip(self, mip_rel_gap: float) -> Outcome:
        """MIP rounds until a proved optimum that is one path, or the limits."""
        m, h = self.model, self.h
        h.changeColsIntegrality(
            m.m, np.arange(m.m, dtype=np.int32), np.full(m.m, highspy.HighsVarType.kInteger)
        )
        h.setOptionValue("mip_rel_gap", mip_rel_gap)
        seen: list[NDArray[np.float64]] = []

        def on_solution(event: Any) -> None:
            seen.append(np.array(event.data_out.mip_solution[: m.m]))

        h.cbMipSolution.subscribe(on_solution)
        while self.more():
            if self.best is not None:
                h.setSolution(_solution(self.best))
            seen.clear()
            status = self.run()
            if status == highspy.HighsModelStatus.kInfeasible:
                return self.finish(True, "no route within the budget")
            solution = h.getSolution()
            found = np.asarray(solution.col_value) if solution.value_valid else None
            cuts = [cut for y in ([found] if found is not None else []) + seen for cut in self.consider(y)]
            if found is not None and status == highspy.HighsModelStatus.kOptimal:
                path, cycle_rows = m.split(found)
                if not cycle_rows:
                    self.best = m.route_vector(path)
                    self.stats["mip_rounds"] = self.rounds - self.stats["root_rounds"]
                    return self.finish(True, "optimal")
            if not self.add(cuts) and status == highspy.HighsModelStatus.kOptimal:
                # Should not happen (an optimal solution's cycles are new): say so, not loop.
                return self.finish(False, "stopped: a cyclic optimum gave no new cut")
        self.stats["mip_rounds"] = self.rounds - self.stats.get("root_rounds", 0)
        return self.finish(False, STOPPED)


STOPPED = "stopped at the time or round limit: best route so far"


def solve(
    model: ArcModel,
    budget_s: float,
    time_limit_s: float,
    max_rounds: int,
    start_route: list[int] | None,
    mip_rel_gap: float,
) -> Outcome:
    """Root cut loop, then MIP rounds (module docstring)."""
    search = _Search(model, budget_s, time_limit_s, max_rounds, start_route)
    return search.root() or search.mip(mip_rel_gap)
