"""A time-optimal grid planner with the same kinematics: the Firefly planner's yardstick.

The bounds are covered by square cells (``cell_m``, default 25 m); the vehicle may move from a
cell centre to any of its 16 neighbours (the 8 adjacent and the 8 a knight's move away). A move
costs the time to fly it through the current at its midpoint
(:func:`auv_mission.common.kinematics.along_path`,
the vehicle holding its water speed and steering along the move) and does not exist where the
current beats the vehicle, where the current along or across it pushes surge or sway past the
vehicle's limits (the limits the Firefly planner pays for; dropped if no path keeps them), or
where the move's cells or its midpoint (a knight's move: its quarter points too) are on land or within an
obstacle (obstacles taken as vertical cylinders of their radius plus half a cell: the grid plans
in the horizontal plane, depth running linearly from start to goal). Dijkstra (scipy) gives the
fastest chain of moves from the start's cell to the goal's; the path is that chain, from the exact
start to the exact goal.

Bounded work (docs/contracts.md, "Size limits"): a box that would hold more than
:data:`MAX_GRID_CELLS` cells of the asked size is covered by coarser cells, the smallest that
keep within it (:func:`grid_cell_m`: the grid is the planner's own tool, so it coarsens rather
than refuses; the problem's land raster is the caller's and is refused when too fine). Given a
``deadline_s`` (a ``time.monotonic()`` instant), building the grid checks it between the moves
and raises :class:`DeadlineError` once it has passed.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from auv_mission.common.deadlines import DeadlineError, passed
from auv_mission.common.kinematics import along_path
from auv_mission.common.path_problem import PathProblem
from auv_mission.services.path_planner.cost import PathEvaluator

MOVES = np.array(
    [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (1, -1),
        (-1, 1),
        (-1, -1),
        (1, 2),
        (2, 1),
        (-1, 2),
        (-2, 1),
        (1, -2),
        (2, -1),
        (-1, -2),
        (-2, -1),
    ]
)


MAX_GRID_CELLS = 262_144
"""At most this many cells (512 x 512) in a grid of the grid planner, the grid seed and the
corridors: about 1.5 kB of memory per cell while it is built (a 10 km x 10 km box at 25 m, the
largest leg of the project's scenarios, holds 160 000 and takes about 320 MB)."""


def grid_cell_m(problem: PathProblem, cell_m: float) -> float:
    """``cell_m``, or the smallest coarser cell (in steps of 1 %) whose grid over the problem's
    box keeps within :data:`MAX_GRID_CELLS` cells."""
    (x0, x1), (y0, y1) = problem.bounds_m[0], problem.bounds_m[1]
    width, height = float(x1 - x0), float(y1 - y0)

    def cells(c: float) -> int:
        return max(int(np.floor(width / c)), 1) * max(int(np.floor(height / c)), 1)

    if cells(cell_m) <= MAX_GRID_CELLS:
        return cell_m
    cell = max(cell_m, math.sqrt(width * height / MAX_GRID_CELLS))
    while cells(cell) > MAX_GRID_CELLS:
        cell *= 1.01
    return cell


RIDGE = 0.01
"""Two corridors of :func:`corridor_paths` are told apart by a rise of this share of the
fastest time between them along the bisector."""


def grid_path(
    problem: PathProblem, cell_m: float = 25.0, keep_limits: bool = True, deadline_s: float | None = None
) -> NDArray[np.float64] | None:
    """The fastest grid path ``(M, 3)`` from start to goal, or ``None`` if there is none.

    ``keep_limits``: only moves within the surge and sway limits (if that leaves no path, the
    fastest path that breaks them is returned). ``cell_m`` coarsened by :func:`grid_cell_m`;
    :class:`DeadlineError` once ``deadline_s`` passes.
    """
    grid = _Grid(problem, cell_m, keep_limits, deadline_s)
    dist, pred = dijkstra(grid.graph, directed=True, indices=grid.s_cell, return_predecessors=True)
    if not np.isfinite(dist[grid.g_cell]):
        return grid_path(problem, cell_m, False, deadline_s) if keep_limits else None
    chain = [grid.g_cell]
    while chain[-1] != grid.s_cell:
        chain.append(int(pred[chain[-1]]))
    return grid.polyline(chain[::-1])


def corridor_paths(
    problem: PathProblem,
    cell_m: float = 50.0,
    count: int = 4,
    slack: float = 1.3,
    deadline_s: float | None = None,
) -> list[NDArray[np.float64]]:
    """Up to ``count`` fastest grid paths ``(M, 3)`` that pass on different sides of the vortices
    and obstacles between start and goal (our addition: homotopy-diverse starts for the polish).

    Every path from start to goal crosses the perpendicular bisector of the start-goal line. One
    Dijkstra from the start and one to the goal (on the reversed moves) give, for each cell ``c``
    on the bisector, the fastest path through ``c``: ``T_s(c) + T_g(c)``. Along the bisector this
    time has a local minimum in each corridor between two obstacles or strong vortices; the
    fastest path through each of the ``count`` best minima (at most ``slack`` times the fastest)
    is returned, fastest first. The limits as in :func:`grid_path` (dropped if no path keeps them);
    the cell and ``deadline_s`` too.
    """
    grid = _Grid(problem, cell_m, True, deadline_s)
    ds, ps = dijkstra(grid.graph, directed=True, indices=grid.s_cell, return_predecessors=True)
    if not np.isfinite(ds[grid.g_cell]):
        grid = _Grid(problem, cell_m, False, deadline_s)
        ds, ps = dijkstra(grid.graph, directed=True, indices=grid.s_cell, return_predecessors=True)
        if not np.isfinite(ds[grid.g_cell]):
            return []
    dg, pg = dijkstra(grid.graph.T.tocsr(), directed=True, indices=grid.g_cell, return_predecessors=True)
    total = ds + dg
    # The bisector's cells, in order along it.
    mid = 0.5 * (problem.start_m[:2] + problem.goal_m[:2])
    along = problem.goal_m[:2] - problem.start_m[:2]
    normal = np.array([-along[1], along[0]]) / max(float(np.linalg.norm(along)), 1e-9)
    xy = np.column_stack([grid.gx.ravel(), grid.gy.ravel()])
    offset = (xy - mid) @ (along / max(float(np.linalg.norm(along)), 1e-9))
    on_line = np.flatnonzero(np.abs(offset) <= 0.5 * grid.cell)
    position = (xy[on_line] - mid) @ normal
    order = on_line[np.argsort(position)]
    profile = total[order]
    best = float(profile.min()) if len(profile) else np.inf
    if not np.isfinite(best):
        return []
    padded = np.concatenate([[np.inf], profile, [np.inf]])
    minima = [
        i
        for i in range(len(profile))
        if np.isfinite(profile[i])
        and profile[i] <= padded[i]
        and profile[i] < padded[i + 2]
        and profile[i] <= slack * best
    ]
    minima.sort(key=lambda i: profile[i])
    # Two minima are different corridors only if the time between them rises by a ridge (and
    # the path through one does not cross the bisector again at the other).
    ridge = RIDGE * best
    chosen: list[int] = []
    used: set[int] = set()
    out: list[NDArray[np.float64]] = []
    for i in minima:
        if len(out) >= count:
            break
        cell = int(order[i])
        if cell in used or not all(
            profile[min(i, j) : max(i, j) + 1].max() > max(profile[i], profile[j]) + ridge for j in chosen
        ):
            continue
        head = [cell]
        while head[-1] != grid.s_cell:
            head.append(int(ps[head[-1]]))
        tail = [cell]
        while tail[-1] != grid.g_cell:
            tail.append(int(pg[tail[-1]]))
        chain = head[::-1] + tail[1:]
        chosen.append(i)
        used.update(chain)
        out.append(grid.polyline(chain))
    return out


class _Grid:
    """The cells, moves and move times of :func:`grid_path` (module docstring)."""

    def __init__(
        self, problem: PathProblem, cell_m: float, keep_limits: bool, deadline_s: float | None = None
    ) -> None:
        self.problem = problem
        cell_m = grid_cell_m(problem, cell_m)
        (x0, x1), (y0, y1) = problem.bounds_m[0], problem.bounds_m[1]
        cols = max(int(np.floor((x1 - x0) / cell_m)), 1)
        rows = max(int(np.floor((y1 - y0) / cell_m)), 1)
        self.cell = cell_m
        cx = x0 + (np.arange(cols) + 0.5) * (x1 - x0) / cols
        cy = y0 + (np.arange(rows) + 0.5) * (y1 - y0) / rows
        gx, gy = np.meshgrid(cx, cy)
        self.gx, self.gy = gx, gy
        evaluator = PathEvaluator(problem)
        blocked = _blocked(problem, evaluator, gx, gy, cell_m)
        self.s_cell = _cell(problem.start_m, x0, y0, x1, y1, rows, cols)
        self.g_cell = _cell(problem.goal_m, x0, y0, x1, y1, rows, cols)
        blocked.ravel()[[self.s_cell, self.g_cell]] = False  # the waypoints are valid (checked on input)
        r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        tails, heads, times = [], [], []
        for dc, dr in MOVES:
            if passed(deadline_s):
                raise DeadlineError(f"the deadline passed while the {cell_m:g} m grid was built")
            r2, c2 = r + dr, c + dc
            ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
            ok[ok] &= ~blocked[r[ok], c[ok]] & ~blocked[r2[ok], c2[ok]]
            a, b = (r[ok], c[ok]), (r2[ok], c2[ok])
            start = np.column_stack([gx[a], gy[a]])
            end = np.column_stack([gx[b], gy[b]])
            ok_mid = np.ones(len(start), dtype=bool)
            knight = abs(dc) + abs(dr) == 3  # a knight's move crosses two cells besides its ends
            for f in (0.25, 0.5, 0.75) if knight else (0.5,):
                point = start + f * (end - start)
                ok_mid &= ~_blocked(problem, evaluator, point[:, 0], point[:, 1], cell_m)
            moves = np.zeros((len(start), 2, 3))
            moves[:, 0, :2], moves[:, 1, :2] = start, end
            k = along_path(moves, problem.currents, problem.speed_mps, problem.depart_s)
            good = ok_mid & k.feasible[:, 0]
            if keep_limits:
                lim = problem.limits
                good &= (k.surge_mps[:, 0] <= lim.u_max_mps) & (k.sway_mps[:, 0] >= lim.v_min_mps)
                good &= k.sway_mps[:, 0] <= lim.v_max_mps
            time = k.piece_time_s[:, 0]
            tails.append(a[0][good] * cols + a[1][good])
            heads.append(b[0][good] * cols + b[1][good])
            times.append(time[good])
        n = rows * cols
        self.graph = csr_matrix(
            (np.concatenate(times), (np.concatenate(tails), np.concatenate(heads))), shape=(n, n)
        )

    def polyline(self, cells: list[int]) -> NDArray[np.float64]:
        """The chain of cells as a path from the exact start to the exact goal, depth linear."""
        problem = self.problem
        index = np.array(cells)
        xy = np.column_stack([self.gx.ravel()[index], self.gy.ravel()[index]])
        xy[0], xy[-1] = problem.start_m[:2], problem.goal_m[:2]
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        z = problem.start_m[2] + (problem.goal_m[2] - problem.start_m[2]) * along / max(along[-1], 1e-9)
        return np.column_stack([xy, z])


def _cell(
    point: NDArray[np.float64], x0: float, y0: float, x1: float, y1: float, rows: int, cols: int
) -> int:
    col = min(int((point[0] - x0) / (x1 - x0) * cols), cols - 1)
    row = min(int((point[1] - y0) / (y1 - y0) * rows), rows - 1)
    return row * cols + col


def _blocked(
    problem: PathProblem,
    evaluator: PathEvaluator,
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    cell_m: float,
) -> NDArray[np.bool_]:
    """Land, or within an obstacle's radius plus half a cell (horizontally)."""
    points = np.stack([x, y, np.zeros_like(x)], axis=-1)
    out = evaluator.on_land(points) if problem.has_land else np.zeros(np.shape(x), dtype=bool)
    for center, radius in zip(problem.obstacle_centers_m, problem.obstacle_radii_m, strict=True):
        out |= np.hypot(x - center[0], y - center[1]) < radius + 0.5 * cell_m
    return np.asarray(out, dtype=bool)
