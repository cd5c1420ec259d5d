"""The path cost of eq. 13-14 for whole populations of sampled paths.

``C = T + sum_i Q_i * violation_i``: the travel time through the current (at constant thrust time
is energy; the paper's length ``L`` is the still-water case of it) plus weighted violations. Each
violation is a mean over the path's samples (or pieces), in natural units:

| term | measure |
| --- | --- |
| ``depth`` | metres outside [z_min, z_max] |
| ``surge`` | m/s over u_max |
| ``sway`` | m/s outside [v_min, v_max] |
| ``pitch`` | radians over theta_max |
| ``yaw_rate`` | rad/s over the yaw-rate limit |
| ``current`` | share of pieces where the current beats the vehicle |
| ``land`` | share of samples on land or outside the bounds |
| ``obstacle`` | mean penetration ``(r + h - d) / r`` into the deepest obstacle (``h``: half a step) |

The weights ``Q`` make one metre, one m/s or one sample's worth of collision cost far more than
any travel time, so the optimiser trades time only among paths that break nothing. A path is
*safe* when its depth, current, land and obstacle terms are all zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.kinematics import along_path
from auv_mission.common.path_problem import PathProblem

TERMS = ("depth", "surge", "sway", "pitch", "yaw_rate", "current", "land", "obstacle")
WEIGHTS = np.array([1e3, 1e4, 1e4, 1e4, 1e5, 1e6, 1e6, 1e6])
"""Q of eq. 14 per term, seconds per unit of violation."""
SAFETY = np.array([t in ("depth", "current", "land", "obstacle") for t in TERMS])


@dataclass(frozen=True, eq=False)
class PathCosts:
    """Per path ``(P,)``: time, violations ``(P, len(TERMS))`` and the cost of eq. 14."""

    time_s: NDArray[np.float64]
    length_m: NDArray[np.float64]
    violations: NDArray[np.float64]
    cost: NDArray[np.float64]

    @property
    def violation(self) -> NDArray[np.float64]:
        """The total weighted violation (docs/contracts.md's ``violation``)."""
        return np.asarray(self.violations @ WEIGHTS, dtype=np.float64)

    @property
    def safe(self) -> NDArray[np.bool_]:
        return np.asarray((self.violations[:, SAFETY] <= 0.0).all(axis=1), dtype=bool)


class PathEvaluator:
    """Evaluates populations of sampled paths against one problem (the land grid is built once)."""

    def __init__(self, problem: PathProblem) -> None:
        self.problem = problem
        self.land, self.x0, self.y0 = problem.land_grid

    def on_land(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether each sample ``(..., 3)`` is on land or outside the horizontal bounds."""
        p = self.problem
        (x0, x1), (y0, y1) = p.bounds_m[0], p.bounds_m[1]
        x, y = points[..., 0], points[..., 1]
        outside = (x < x0) | (x > x1) | (y < y0) | (y > y1)
        rows, cols = self.land.shape
        col = np.clip(((x - self.x0) // p.cell_m).astype(np.intp), 0, cols - 1)
        row = np.clip(((y - self.y0) // p.cell_m).astype(np.intp), 0, rows - 1)
        return np.asarray(outside | self.land[row, col], dtype=bool)

    def penetration(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """The deepest relative penetration ``max(0, (r + h - d) / r)`` into any obstacle, per sample.

        ``h`` is half the path's longest step between samples: a sample that keeps ``r + h`` away
        from a centre keeps the whole straight step to its neighbour outside ``r``, so a path
        cannot slip through an obstacle between its samples.
        """
        p = self.problem
        if len(p.obstacle_radii_m) == 0:
            return np.zeros(points.shape[:-1])
        step = np.diff(points, axis=-2)
        half_step = 0.5 * np.sqrt(np.einsum("...d,...d->...", step, step).max(axis=-1))[..., None, None]
        centers = p.obstacle_centers_m
        # |x - c|^2 = |x|^2 + |c|^2 - 2 x.c, one matrix product for all samples and obstacles.
        d_sq = np.einsum("...d,...d->...", points, points)[..., np.newaxis] + (centers * centers).sum(axis=1)
        d = np.sqrt(np.maximum(d_sq - 2.0 * (points @ centers.T), 0.0))  # (..., M, K)
        depth = (p.obstacle_radii_m + half_step - d) / p.obstacle_radii_m
        return np.asarray(np.maximum(depth.max(axis=-1), 0.0), dtype=np.float64)

    def evaluate(self, points: NDArray[np.float64]) -> PathCosts:
        """Costs of the sampled paths ``(P, M, 3)`` (module docstring)."""
        p, lim = self.problem, self.problem.limits
        k = along_path(points, p.currents, p.speed_mps, p.depart_s)
        z = points[..., 2]
        v = np.zeros((points.shape[0], len(TERMS)))
        deepest = p.deepest_m(points[..., 0], points[..., 1])  # the depth limit, or the seabed's
        v[:, 0] = (np.maximum(lim.z_min_m - z, 0.0) + np.maximum(z - deepest, 0.0)).mean(axis=1)
        ok = k.feasible
        v[:, 1] = np.where(ok, np.maximum(k.surge_mps - lim.u_max_mps, 0.0), 0.0).mean(axis=1)
        sway = np.maximum(lim.v_min_mps - k.sway_mps, 0.0) + np.maximum(k.sway_mps - lim.v_max_mps, 0.0)
        v[:, 2] = np.where(ok, sway, 0.0).mean(axis=1)
        v[:, 3] = np.where(ok, np.maximum(np.abs(k.pitch_rad) - lim.theta_max_rad, 0.0), 0.0).mean(axis=1)
        if k.yaw_rate_rps.shape[1]:
            over = np.maximum(np.abs(k.yaw_rate_rps) - lim.yaw_rate_max_rps, 0.0)
            v[:, 4] = over.mean(axis=1)
        v[:, 5] = (~ok).mean(axis=1)
        # The end samples are the given waypoints (checked on input); a conservative raster cell
        # around one must not make every path unsafe.
        v[:, 6] = self.on_land(points[:, 1:-1]).mean(axis=1) if points.shape[1] > 2 else 0.0
        v[:, 7] = self.penetration(points).mean(axis=1)
        # Travel time; a piece the current makes impossible counts at a tenth of the speed.
        slow = k.piece_length_m / (0.1 * p.speed_mps)
        time_s = np.where(ok, k.piece_time_s, slow).sum(axis=1)
        cost = time_s + v @ WEIGHTS
        return PathCosts(time_s=time_s, length_m=k.length_m, violations=v, cost=cost)
