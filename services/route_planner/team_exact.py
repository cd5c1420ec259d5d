"""The exact team planner: the team orienteering problem of :mod:`team` as one MIP (HiGHS).

Per vehicle ``k`` the one-vehicle program of :mod:`exact` / :mod:`branch_cut` (a binary
``y_{k,a}`` per direction ``a`` of each usable edge that can lie on a route of ``k`` within its
budget; flow from its start to its goal; each node entered at most once; each edge once; its
budget; the two-node cuts), and across the fleet:

- ``z_e in [0, 1]`` per edge of positive weight, ``z_e <= sum_k (y_{k,e,fwd} + y_{k,e,back})``:
  ``z_e`` is 1 only where some vehicle flies ``e``, and its weight counts once;
- each task edge flown by at most one vehicle: ``sum_k (y_{k,e,fwd} + y_{k,e,back}) <= 1``.

Objective: ``max sum w_e z_e + sum_k eps_k sum_a t_a y_{k,a}`` with ``eps_k = 1e-4 / (K T_k)``
(:data:`exact.TIE_BREAK` over the fleet: the most weight, then the most of the budgets used).

Solved as :mod:`branch_cut` solves one vehicle's: connectivity cuts separated per vehicle on the
linear relaxation (:func:`cuts.violated_cuts`) until none is violated or the bound stalls, then
MIP rounds started from team DE's routes, each vehicle's cycles cut and the MIP solved again,
until a proved optimum in which every vehicle's arcs form one path. Under the time limit the best
team met (DE's, or the path parts of a MIP solution) comes back with ``optimal`` false.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import highspy
import numpy as np
from numpy.typing import NDArray
from scipy.sparse import block_diag, csr_matrix, hstack, vstack

from auv_mission.services.route_planner.branch_cut import INF, ArcModel, _add_rows, _solution, stalled
from auv_mission.services.route_planner.exact import MIP_REL_GAP, TIE_BREAK, _arcs, _native_stdout_silenced
from auv_mission.services.route_planner.routes import TIME_TOLERANCE_S
from auv_mission.services.route_planner.team import Team, TeamGraph

STOPPED = "stopped at the time or round limit: best team so far"


@dataclass(frozen=True)
class TeamExactResult:
    routes: Team
    optimal: bool
    rounds: int
    cuts: int
    message: str
    bound: float = np.inf
    """An upper bound of the team's weight (the least of the relaxations' and the MIP rounds'
    dual bounds; every cut is valid): how far a team found within the limits may be from the
    optimum when it is not proved."""


@dataclass
class _Program:
    """The columns: each vehicle's arcs (``blocks``, at ``offsets``), then the ``z`` of ``edges``."""

    blocks: list[ArcModel]
    arc_edges: list[NDArray[np.int64]]
    offsets: NDArray[np.int64]
    edges: NDArray[np.int64]
    weights: NDArray[np.float64]

    @property
    def columns(self) -> int:
        return int(self.offsets[-1]) + len(self.edges)

    def block(self, y: NDArray[np.float64], k: int) -> NDArray[np.float64]:
        return y[self.offsets[k] : self.offsets[k + 1]]

    def vector(self, team: Team) -> NDArray[np.float64] | None:
        """The columns of a team of routes (``None`` if a route uses an arc the program lacks)."""
        y = np.zeros(self.columns)
        used = np.zeros(0, dtype=np.int64)
        for k, (model, route) in enumerate(zip(self.blocks, team, strict=True)):
            part = model.route_vector(route)
            if part is None:
                return None
            y[self.offsets[k] : self.offsets[k + 1]] = part
            used = np.concatenate([used, self.arc_edges[k][part > 0.5]])
        y[int(self.offsets[-1]) :] = np.isin(self.edges, used).astype(float)
        return y


def _program(team: TeamGraph) -> _Program:
    p = team.problem
    blocks, arc_edges = [], []
    for graph in team.graphs:
        g = graph.problem
        tail, head, edge, times = _arcs(graph, g.times_s, g.times_back_s)
        cost = -(TIE_BREAK / (team.k * g.time_budget_s)) * times
        blocks.append(ArcModel(tail, head, times, cost, g.start, g.goal, g.node_count))
        arc_edges.append(edge)
    offsets = np.cumsum([0, *(b.m for b in blocks)])
    edges = np.unique(np.concatenate(arc_edges))  # a team has at least one vehicle
    edges = edges[p.weights[edges] > 0.0]
    return _Program(blocks, arc_edges, offsets, edges, p.weights[edges])


def _model(program: _Program, team: TeamGraph) -> highspy.Highs:
    """The program of the module docstring as a HiGHS model (the cuts come later)."""
    p = team.problem
    budgets = [g.problem.time_budget_s + TIME_TOLERANCE_S for g in team.graphs]
    parts = [b.base_rows(budget) for b, budget in zip(program.blocks, budgets, strict=True)]
    base = block_diag([m for m, _, _ in parts], format="csr")
    ncols, nz = program.columns, len(program.edges)
    # Usage of each edge across the fleet: U[e, col] = 1 on every arc of e in every block.
    cols = np.arange(int(program.offsets[-1]))
    arc_edge = np.concatenate(program.arc_edges)
    usage = csr_matrix((np.ones(len(cols)), (arc_edge, cols)), shape=(p.edge_count, int(program.offsets[-1])))
    link = hstack([-usage[program.edges], csr_matrix(np.eye(nz))], format="csr") if nz else None
    task_edges = np.flatnonzero(p.has_task & (np.asarray(usage.sum(axis=1)).ravel() > 0))
    once = hstack([usage[task_edges], csr_matrix((len(task_edges), nz))], format="csr")
    rows = [hstack([base, csr_matrix((base.shape[0], nz))], format="csr"), once]
    lower = [np.concatenate([lo for _, lo, _ in parts]), np.full(len(task_edges), -INF)]
    upper = [np.concatenate([up for _, _, up in parts]), np.ones(len(task_edges))]
    if link is not None:
        rows.append(link)
        lower.append(np.full(nz, -INF))
        upper.append(np.zeros(nz))
    if (twins := _twins(team)).size:
        # Interchangeable vehicles (the same start, goal, budget and edges): the first of each
        # pair does at least the task weight of the second (symmetry breaking; no optimum lost).
        task_weight = np.where(p.has_task[arc_edge], p.weights[arc_edge], 0.0)
        order = np.zeros((len(twins), ncols))
        for row, (a, b) in enumerate(twins):
            lo, hi = program.offsets[a], program.offsets[a + 1]
            order[row, lo:hi] = -task_weight[lo:hi]
            lo, hi = program.offsets[b], program.offsets[b + 1]
            order[row, lo:hi] = task_weight[lo:hi]
        rows.append(csr_matrix(order))
        lower.append(np.full(len(twins), -INF))
        upper.append(np.zeros(len(twins)))
    matrix = vstack(rows, format="csr")
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = ncols, matrix.shape[0]
    lp.col_cost_ = np.concatenate([*(b.cost for b in program.blocks), -program.weights])
    lp.col_lower_ = np.zeros(ncols)
    lp.col_upper_ = np.concatenate([*(b.upper() for b in program.blocks), np.ones(nz)])
    lp.row_lower_, lp.row_upper_ = np.concatenate(lower), np.concatenate(upper)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = ncols, matrix.shape[0]
    lp.a_matrix_.start_ = matrix.indptr.astype(np.int32)
    lp.a_matrix_.index_ = matrix.indices.astype(np.int32)
    lp.a_matrix_.value_ = matrix.data.astype(float)
    h.passModel(lp)
    return h


def _twins(team: TeamGraph) -> NDArray[np.int64]:
    """Pairs ``(a, b)`` of consecutive interchangeable vehicles (same start, goal, budget and
    usable edges), ``a`` before ``b``."""
    pairs = []
    for b in range(1, team.k):
        x, y = team.graphs[b - 1].problem, team.graphs[b].problem
        if (x.start, x.goal, x.time_budget_s) == (y.start, y.goal, y.time_budget_s) and np.array_equal(
            x.excluded, y.excluded
        ):
            pairs.append((b - 1, b))
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


class _Search:
    def __init__(self, team: TeamGraph, time_limit_s: float, max_rounds: int, start: Team | None) -> None:
        self.team, self.max_rounds = team, max_rounds
        self.deadline = time.monotonic() + time_limit_s
        self.program = _program(team)
        self.h = _model(self.program, team)
        self.best: Team | None = start if start and self.program.vector(start) is not None else None
        self.rounds = self.cuts = 0
        self.bound = np.inf

    def more(self) -> bool:
        return self.rounds < self.max_rounds and time.monotonic() < self.deadline

    def run(self) -> highspy.HighsModelStatus:
        self.h.setOptionValue("time_limit", max(self.deadline - time.monotonic(), 1e-3))
        self.h.run()
        self.rounds += 1
        return self.h.getModelStatus()

    def add(self, y: NDArray[np.float64], integer: bool) -> bool:
        """The violated cuts of each vehicle's part of ``y`` (its cycles, when ``integer``) not
        added before, shifted to its columns; whether there was one."""
        added = False
        for k, model in enumerate(self.program.blocks):
            part = self.program.block(y, k)
            cuts = model.split(part)[1] if integer else model.separate(part)
            rows = model.new_rows(cuts)
            if rows is None:
                continue
            matrix, upper = rows
            shifted = csr_matrix(
                (matrix.data, matrix.indices + int(self.program.offsets[k]), matrix.indptr),
                shape=(matrix.shape[0], self.program.columns),
            )
            _add_rows(self.h, shifted, upper)
            self.cuts += matrix.shape[0]
            added = True
        return added

    def consider(self, y: NDArray[np.float64]) -> bool:
        """Keep the path parts of an integer solution if they beat the best team; whether every
        vehicle's arcs were one path."""
        paths, whole = [], True
        for k, model in enumerate(self.program.blocks):
            path, cycle_cuts = model.split(self.program.block(y, k))
            whole = whole and not cycle_cuts
            paths.append(path if path[-1] == model.goal else [])
        value = self.team.value(paths)
        if value[0] > -np.inf and (self.best is None or value > self.team.value(self.best)):
            self.best = paths
        return whole

    def finish(self, optimal: bool, message: str) -> TeamExactResult:
        bound = self.team.value(self.best)[0] if optimal and self.best else self.bound
        return TeamExactResult(self.best or [], optimal, self.rounds, self.cuts, message, bound)

    def _bound(self, mip: bool) -> None:
        """Keep the bound of the round just solved (the objective is the weight negated)."""
        info = self.h.getInfo()
        value = -(info.mip_dual_bound if mip else info.objective_function_value)
        if np.isfinite(value):
            self.bound = min(self.bound, value)

    def solve(self) -> TeamExactResult:
        return self._root() or self._mip()

    def _root(self) -> TeamExactResult | None:
        """The linear relaxation's cut loop; a result if that already ends the search."""
        bounds: list[float] = []
        while self.more():  # the root: the linear relaxation's cut loop
            status = self.run()
            if status == highspy.HighsModelStatus.kInfeasible:
                return self.finish(True, "no team of routes within the budgets")
            if status != highspy.HighsModelStatus.kOptimal:
                return self.finish(False, STOPPED)
            bounds.append(-self.h.getInfo().objective_function_value)
            self._bound(mip=False)
            if stalled(bounds) or not self.add(np.asarray(self.h.getSolution().col_value), integer=False):
                break
        return None

    def _mip(self) -> TeamExactResult:
        """MIP rounds until a proved optimum whose routes are paths, or the limits."""
        y_cols = int(self.program.offsets[-1])
        self.h.changeColsIntegrality(
            y_cols, np.arange(y_cols, dtype=np.int32), np.full(y_cols, highspy.HighsVarType.kInteger)
        )
        self.h.setOptionValue("mip_rel_gap", MIP_REL_GAP)
        seen: list[NDArray[np.float64]] = []

        def on_solution(event: Any) -> None:
            seen.append(np.array(event.data_out.mip_solution[: self.program.columns]))

        self.h.cbMipSolution.subscribe(on_solution)
        while self.more():
            seen.clear()
            if self.best is not None:
                start = self.program.vector(self.best)
                if start is not None:
                    self.h.setSolution(_solution(start))
            status = self.run()
            if status == highspy.HighsModelStatus.kInfeasible:
                return self.finish(True, "no team of routes within the budgets")
            self._bound(mip=True)
            solution = self.h.getSolution()
            if not solution.value_valid:
                continue
            y = np.asarray(solution.col_value)
            whole = self.consider(y)
            if whole and status == highspy.HighsModelStatus.kOptimal:
                return self.finish(True, "optimal")
            # The cycles of every solution met in the round, not only the last (fewer rounds).
            for other in seen:
                self.consider(other)
                self.add(other, integer=True)
            if not self.add(y, integer=True) and not seen and status == highspy.HighsModelStatus.kOptimal:
                return self.finish(False, "stopped: a cyclic optimum gave no new cut")
        return self.finish(False, STOPPED)


def solve_team_exact(
    team: TeamGraph, time_limit_s: float = 60.0, max_rounds: int = 1000, start: Team | None = None
) -> TeamExactResult:
    """The optimal team (module docstring), or the best found within ``time_limit_s``; ``start``:
    a known team (team DE's) the MIP starts from (only a start: the proof does not depend on it)."""
    for graph, vehicle in zip(team.graphs, team.problem.vehicles, strict=True):
        p = graph.problem
        if p.start != p.goal and graph.to_goal_s[p.start] > p.time_budget_s + TIME_TOLERANCE_S:
            return TeamExactResult(
                [], True, 0, 0, f"vehicle {vehicle.name} cannot reach its goal within its budget"
            )
    if time_limit_s <= 0.0 or max_rounds < 1:
        return TeamExactResult([], False, 0, 0, "stopped at the time or round limit: no team")
    with _native_stdout_silenced():
        return _Search(team, time_limit_s, max_rounds, start).solve()
