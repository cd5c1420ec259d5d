"""A constrained polish of a B-spline path (our addition to section 3): the limits of eq. 14 as
constraints rather than weighted penalties.

Minimise the travel time ``T`` of the path of eq. 8 sampled at ``M`` uniform parameters, over its
inner control points, subject to every limit of section 3.3 at every piece or sample:

    v_min <= v <= v_max,  u <= u_max,  |theta| <= theta_max,  |psi'| <= psi'_max   (each piece, eq. 10-11)
    the current does not beat the vehicle (``s > 0`` in eq. 6's ground speed)
    |p - c_o| >= r_o + h   (each sample, the nearest obstacle; ``h`` as in cost.py)
    off land (a signed distance to the land raster), z_min <= z <= z_max, inside the bounds

Depth and the bounds are bounds on the control points (the curve lies in their convex hull).
Solved as an exterior penalty with L-BFGS-B (scipy) from a start path (Firefly's best, a fitted
grid path), or for many starts at once (:class:`BatchPolisher`: scipy's L-BFGS-B core in lock
step, or a numpy L-BFGS over the batch). SLSQP on the same constraints was tried and dropped
(5-10 ms per iteration for some hundred constraints, and from a start that breaks a limit it
often wandered off). Gradients are exact chain rules through the B-spline basis of per-piece
derivatives: a piece's kinematics (eq. 6, 7, 9-11) depend only on its two end points, so one
batch of 7 evaluations of all pieces (the pieces, and each end point moved by a small step along
each axis) gives every derivative, whatever the number of control points.

The polish tightens each limit by a small margin (``PolishMargins``), so that the same curve
sampled by arc length for the vehicle (a little differently from the ``M`` samples here) keeps
every limit too; the planner checks the returned samples and says so when one is broken.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt
from scipy.optimize import _lbfgsb, minimize

from auv_mission.common.path_problem import PathProblem
from auv_mission.services.path_planner.bspline import basis_matrix

PENALTY_WEIGHTS = (1e2, 1e4, 1e6)
"""The exterior penalty's weights, one L-BFGS-B run each (:meth:`Polisher.run`)."""
STEP_M = 1e-3
"""Finite-difference step of the per-piece derivatives, metres."""


@dataclass(frozen=True)
class PolishMargins:
    """How far inside each limit the polished path stays (the returned samples differ a little
    from the ones the polish sees)."""

    speed_mps: float = 2e-3
    """sway and surge"""
    pitch_rad: float = 1e-3
    yaw_rate_frac: float = 0.02
    """of the yaw-rate limit"""
    clearance_m: float = 0.5
    """beyond the obstacle radius plus the returned path's half step"""


@dataclass(frozen=True, eq=False)
class Pieces:
    """Per piece ``(K,)``: time, sway, surge, pitch, yaw, ground speed and eq. 6's discriminant."""

    time_s: NDArray[np.float64]
    sway: NDArray[np.float64]
    surge: NDArray[np.float64]
    pitch: NDArray[np.float64]
    yaw: NDArray[np.float64]
    ground: NDArray[np.float64]
    disc: NDArray[np.float64]


def pieces(
    speed: float,
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    cu: NDArray[np.float64],
    cv: NDArray[np.float64],
) -> Pieces:
    """The vehicle on the straight pieces ``a -> b`` ``(K, 3)`` in the current ``(cu, cv)`` at their
    midpoints, as ``along_path`` (eq. 6, 7, 9-11) but defined (clamped) where the current beats
    the vehicle, so that derivatives exist."""
    piece = b - a
    length = np.sqrt(np.einsum("kd,kd->k", piece, piece))
    tangent = piece / np.maximum(length, 1e-9)[:, None]
    along = cu * tangent[:, 0] + cv * tangent[:, 1]
    disc = along * along - (cu * cu + cv * cv) + speed * speed
    s = along + np.sqrt(np.maximum(disc, 1e-6))
    ground = np.maximum(s, 1e-3)
    wx, wy, wz = ground * tangent[:, 0] - cu, ground * tangent[:, 1] - cv, ground * tangent[:, 2]
    yaw = np.arctan2(wx, wy)
    pitch = -np.arcsin(np.clip(wz / speed, -1.0, 1.0))
    cy, sy, cp = np.cos(yaw), np.sin(yaw), np.cos(pitch)
    return Pieces(
        time_s=length / ground,
        sway=cu * cy - cv * sy,
        surge=speed + (cu * sy + cv * cy) * cp,
        pitch=pitch,
        yaw=yaw,
        ground=s,
        disc=disc,
    )


def _wrap(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray((angle + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


class Polisher:
    """The penalty polish of the inner control points of one problem, one start at a time
    (module docstring); :class:`BatchPolisher` polishes many at once."""

    def __init__(
        self,
        problem: PathProblem,
        inner: int,
        samples: int,
        final_spacing_m: float,
        margins: PolishMargins | None = None,
    ) -> None:
        self.problem = problem
        self.n = inner
        self.samples = samples
        self.margins = margins or PolishMargins()
        basis = basis_matrix(inner + 2, samples)
        self.basis = basis[:, 1:-1]  # (M, n)
        self.fixed = np.outer(basis[:, 0], problem.start_m) + np.outer(basis[:, -1], problem.goal_m)
        lim = problem.limits
        b = problem.bounds_m
        z_low = max(lim.z_min_m, b[2, 0]) if b[2, 1] > b[2, 0] else lim.z_min_m
        z_high = min(lim.z_max_m, b[2, 1]) if b[2, 1] > b[2, 0] else lim.z_max_m
        if z_high < z_low:
            z_low, z_high = lim.z_min_m, lim.z_max_m
        self.low = np.array([b[0, 0], b[1, 0], z_low])
        self.span = np.maximum(np.array([b[0, 1], b[1, 1], z_high]) - self.low, 1e-9)
        self.half_step = 0.5 * final_spacing_m
        self.speed_scale = max(problem.speed_mps, 0.1)
        self.land = _land_distance(problem) if problem.has_land else None
        self._cache: tuple[bytes, dict[str, Any]] | None = None

    # -- the unit box of the control points -------------------------------------------------
    def to_unit(self, inner_m: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(np.clip((inner_m - self.low) / self.span, 0.0, 1.0).ravel(), dtype=np.float64)

    def to_metres(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(self.low + x.reshape(self.n, 3) * self.span, dtype=np.float64)

    def points(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(self.basis @ self.to_metres(x) + self.fixed, dtype=np.float64)

    # -- constraints and their derivatives -------------------------------------------------
    def _evaluate(self, x: NDArray[np.float64]) -> dict[str, Any]:
        """Time, its gradient and, per kind of limit, the constraint values ``(R,)`` (``>= 0`` when
        kept) with their derivatives per sample (chained to the control points on demand)."""
        key = x.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        p, lim, m = self.problem, self.problem.limits, self.margins
        pts = self.points(x)
        a, b = pts[:-1], pts[1:]
        k = len(a)
        # The pieces, then each end moved by STEP_M along x, y, z: one batch of 7 K pieces.
        eye = np.eye(3) * STEP_M
        a_all = np.concatenate([a] + [a + e for e in eye] + [a] * 3)
        b_all = np.concatenate([b] * 4 + [b + e for e in eye])
        # Moving either end by e moves the midpoint by e / 2: the current at 3 midpoints (x, y;
        # it does not change with depth) serves all 7.
        mid = 0.5 * (a + b)
        cu, cv = p.currents.velocity(
            np.concatenate([mid[:, 0], mid[:, 0] + 0.5 * STEP_M, mid[:, 0]]),
            np.concatenate([mid[:, 1], mid[:, 1], mid[:, 1] + 0.5 * STEP_M]),
        )
        pick = np.array([0, 1, 2, 0, 1, 2, 0])  # which midpoint each of the 7 batches has
        cu, cv = cu.reshape(3, k)[pick].ravel(), cv.reshape(3, k)[pick].ravel()
        q = pieces(p.speed_mps, a_all, b_all, cu, cv)
        grads: dict[str, tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]] = {}
        for name in ("time_s", "sway", "surge", "pitch", "yaw", "ground", "disc"):
            v = getattr(q, name).reshape(7, k)
            d = v[1:] - v[0]
            if name == "yaw":
                d = _wrap(d)
            d = d / STEP_M
            grads[name] = (v[0], d[:3].T, d[3:].T)  # value, d/da (K, 3), d/db (K, 3)
        kinds: dict[str, tuple[NDArray[np.float64], list[tuple[NDArray[np.float64], int]]]] = {}

        def piecewise(name: str, sign: float, offset: float, scale: float) -> None:
            """``(sign * q + offset) / scale >= 0`` on every piece."""
            v, ga, gb = grads[name]
            kinds[name] = ((sign * v + offset) / scale, [(sign * ga / scale, 0), (sign * gb / scale, 1)])

        def two_sided(name: str, low: float, high: float, margin: float) -> None:
            """``low + margin <= q <= high - margin`` as ``1 - ((q - mid) / half)^2 >= 0``."""
            v, ga, gb = grads[name]
            mid, half = 0.5 * (low + high), max(0.5 * (high - low) - margin, 1e-9)
            f = 2.0 * (v - mid) / half**2
            kinds[name] = (1.0 - ((v - mid) / half) ** 2, [(-f[:, None] * ga, 0), (-f[:, None] * gb, 1)])

        two_sided("sway", lim.v_min_mps, lim.v_max_mps, m.speed_mps)
        piecewise("surge", -1.0, lim.u_max_mps - m.speed_mps, self.speed_scale)
        two_sided("pitch", -lim.theta_max_rad, lim.theta_max_rad, m.pitch_rad)
        piecewise("ground", 1.0, -0.02 * p.speed_mps, self.speed_scale)
        piecewise("disc", 1.0, -0.01 * p.speed_mps**2, p.speed_mps**2)
        # Yaw rate between pieces k and k + 1: wrap(yaw_k+1 - yaw_k) / tau, tau = (t_k + t_k+1) / 2.
        if k >= 2:
            yaw, ya, yb = grads["yaw"]
            t, ta, tb = grads["time_s"]
            tau = np.maximum(0.5 * (t[1:] + t[:-1]), 1e-6)
            rate = _wrap(yaw[1:] - yaw[:-1]) / tau
            g0 = (-ya[:-1] - rate[:, None] * 0.5 * ta[:-1]) / tau[:, None]
            g1 = (ya[1:] - yb[:-1] - rate[:, None] * 0.5 * (tb[:-1] + ta[1:])) / tau[:, None]
            g2 = (yb[1:] - rate[:, None] * 0.5 * tb[1:]) / tau[:, None]
            bound = lim.yaw_rate_max_rps * (1.0 - m.yaw_rate_frac)
            f = (-2.0 * rate / bound**2)[:, None]
            kinds["yaw_rate"] = (1.0 - (rate / bound) ** 2, [(f * g0, 0), (f * g1, 1), (f * g2, 2)])
        inner = pts[1:-1]
        if len(p.obstacle_radii_m) and len(inner):
            delta = inner[:, None, :] - p.obstacle_centers_m[None]
            d = np.maximum(np.linalg.norm(delta, axis=2), 1e-9)
            # Between two of these samples the curve can bow towards a centre by about
            # step^2 / (8 r) (the sagitta of a circle of radius r): kept away by that too.
            step = float(np.sqrt(np.einsum("kd,kd->k", b - a, b - a).max()))
            sag = step * step / (8.0 * p.obstacle_radii_m)
            gap = d - p.obstacle_radii_m - self.half_step - m.clearance_m - sag
            near = np.argmin(gap / p.obstacle_radii_m, axis=1)
            rows = np.arange(len(inner))
            r = p.obstacle_radii_m[near]
            kinds["obstacle"] = (gap[rows, near] / r, [(delta[rows, near] / (d[rows, near] * r)[:, None], 1)])
        if self.land is not None and len(inner):
            distance, gradient = self.land(inner)
            kinds["land"] = (distance / 100.0, [(gradient / 100.0, 1)])
        t, ta, tb = grads["time_s"]
        per_sample = np.zeros((k + 1, 3))
        per_sample[:-1] += ta
        per_sample[1:] += tb
        time_jac = ((self.basis.T @ per_sample) * self.span).ravel()
        out = {"time": float(t.sum()), "time_jac": time_jac, "kinds": kinds}
        self._cache = (key, out)
        return out

    def run(
        self, inner_m: NDArray[np.float64], iterations: int, weights: tuple[float, ...] = PENALTY_WEIGHTS
    ) -> NDArray[np.float64]:
        """The polished inner control points ``(n, 3)`` from ``inner_m``: L-BFGS-B on
        ``T / T0 + w * sum(min(g, 0)^2)`` (the constraints ``g >= 0`` of the module docstring,
        normalised) for each of the growing weights ``w`` in turn, at most ``iterations``
        iterations each. An exterior penalty: its small leftover violation of the tightened
        limits is within the margins, so the path keeps the limits themselves."""
        x = self.to_unit(inner_m)
        t0 = max(self._evaluate(x)["time"], 1e-6)
        self.evaluations = 0
        for w in weights:

            def fun(v: NDArray[np.float64], w: float = w) -> tuple[float, NDArray[np.float64]]:
                self.evaluations += 1
                e = self._evaluate(v)
                value = e["time"] / t0
                grad = np.zeros((self.samples, 3))  # d penalty / d sample point
                for g, per_point in e["kinds"].values():
                    broken = np.minimum(g, 0.0)
                    value += w * float(broken @ broken)
                    for gp, offset in per_point:
                        grad[offset : offset + len(g)] += 2.0 * w * broken[:, None] * gp
                chained = ((self.basis.T @ grad) * self.span).ravel()
                return value, e["time_jac"] / t0 + chained

            result = minimize(
                fun,
                x,
                jac=True,
                method="L-BFGS-B",
                bounds=[(0.0, 1.0)] * len(x),
                options={"maxiter": iterations},
            )
            found = np.asarray(result.x, dtype=np.float64)
            if np.all(np.isfinite(found)):
                x = np.clip(found, 0.0, 1.0)
        return self.to_metres(x)


def _land_distance(problem: PathProblem) -> Any:
    """A signed distance to the land raster (m, positive off land), bilinear between cell
    centres, and its gradient; less a cell and a half-diagonal, so a sample it keeps at 0 or more
    stays out of the cells the cost counts as land."""
    land, x0, y0 = problem.land_grid
    cell = problem.cell_m
    outside = distance_transform_edt(~land) * cell
    inside = distance_transform_edt(land) * cell
    signed = np.where(land, -inside, outside) - math.sqrt(0.5) * cell - 0.5 * cell
    gy, gx = np.gradient(signed, cell)
    rows, cols = land.shape

    def at(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        fx = np.clip((points[:, 0] - x0) / cell - 0.5, 0.0, cols - 1.000001)
        fy = np.clip((points[:, 1] - y0) / cell - 0.5, 0.0, rows - 1.000001)
        c0, r0 = np.floor(fx).astype(int), np.floor(fy).astype(int)
        c1, r1 = np.minimum(c0 + 1, cols - 1), np.minimum(r0 + 1, rows - 1)
        tx, ty = fx - c0, fy - r0

        def lerp(grid: NDArray[np.float64]) -> NDArray[np.float64]:
            top = grid[r0, c0] * (1 - tx) + grid[r0, c1] * tx
            bottom = grid[r1, c0] * (1 - tx) + grid[r1, c1] * tx
            return np.asarray(top * (1 - ty) + bottom * ty, dtype=np.float64)

        grad = np.stack([lerp(gx), lerp(gy), np.zeros(len(points))], axis=1)
        return lerp(signed), grad

    return at


MEMORY = 8
"""Correction pairs kept per start by :meth:`BatchPolisher.run` (L-BFGS)."""
ARMIJO = 1e-4
"""Sufficient decrease of :meth:`BatchPolisher.run`'s backtracking line search."""


class BatchPolisher(Polisher):
    """The polish of :class:`Polisher` for ``K`` starts at once (our addition): the penalty, its
    gradient and the L-BFGS steps are numpy arrays over the starts, so ``K`` starts cost one
    batch of piece evaluations per iteration instead of ``K`` scipy calls."""

    def penalty(
        self, x: NDArray[np.float64], w: float, t0: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Per start ``(K,)``: ``T / T0 + w sum(min(g, 0)^2)`` (the constraints ``g >= 0`` of the
        module docstring, normalised as in :class:`Polisher`), its gradient ``(K, 3 n)`` over the
        unit box and the time ``T`` (eq. 6-7 summed over the pieces)."""
        p, lim, m = self.problem, self.problem.limits, self.margins
        count = len(x)
        pts = self.basis @ self.to_metres_batch(x) + self.fixed  # (K, M, 3)
        k = pts.shape[1] - 1
        a, b = pts[:, :-1].reshape(-1, 3), pts[:, 1:].reshape(-1, 3)
        eye = np.eye(3) * STEP_M
        a_all = np.concatenate([a] + [a + e for e in eye] + [a] * 3)
        b_all = np.concatenate([b] * 4 + [b + e for e in eye])
        mid = 0.5 * (a + b)
        cu, cv = p.currents.velocity(
            np.concatenate([mid[:, 0], mid[:, 0] + 0.5 * STEP_M, mid[:, 0]]),
            np.concatenate([mid[:, 1], mid[:, 1], mid[:, 1] + 0.5 * STEP_M]),
        )
        pick = np.array([0, 1, 2, 0, 1, 2, 0])
        size = count * k
        cu, cv = cu.reshape(3, size)[pick].ravel(), cv.reshape(3, size)[pick].ravel()
        q = pieces(p.speed_mps, a_all, b_all, cu, cv)
        names = ("time_s", "sway", "surge", "pitch", "yaw", "ground", "disc")
        v = np.stack([getattr(q, name) for name in names]).reshape(len(names), 7, count, k)
        d = v[:, 1:] - v[:, :1]
        d[4] = _wrap(d[4])
        d = d.transpose(0, 2, 3, 1) / STEP_M  # (names, K, k, 6): d/da x, y, z, d/db x, y, z
        grads = {name: (v[i, 0], d[i, ..., :3], d[i, ..., 3:]) for i, name in enumerate(names)}
        t, ta, tb = grads["time_s"]
        time = t.sum(axis=1)
        value = time / t0
        grad = np.zeros_like(pts)  # d value / d sample point
        grad[:, :-1] += ta / t0[:, None, None]
        grad[:, 1:] += tb / t0[:, None, None]

        def add(g: NDArray[np.float64], parts: list[tuple[NDArray[np.float64], int]]) -> None:
            nonlocal value
            broken = np.minimum(g, 0.0)
            if not broken.any():
                return
            value = value + w * np.einsum("kr,kr->k", broken, broken)
            for gp, offset in parts:
                grad[:, offset : offset + g.shape[1]] += 2.0 * w * broken[..., None] * gp

        def piecewise(name: str, sign: float, offset: float, scale: float) -> None:
            v, ga, gb = grads[name]
            add((sign * v + offset) / scale, [(sign * ga / scale, 0), (sign * gb / scale, 1)])

        def two_sided(name: str, low: float, high: float, margin: float) -> None:
            v, ga, gb = grads[name]
            centre, half = 0.5 * (low + high), max(0.5 * (high - low) - margin, 1e-9)
            f = (2.0 * (v - centre) / half**2)[..., None]
            add(1.0 - ((v - centre) / half) ** 2, [(-f * ga, 0), (-f * gb, 1)])

        two_sided("sway", lim.v_min_mps, lim.v_max_mps, m.speed_mps)
        piecewise("surge", -1.0, lim.u_max_mps - m.speed_mps, self.speed_scale)
        two_sided("pitch", -lim.theta_max_rad, lim.theta_max_rad, m.pitch_rad)
        piecewise("ground", 1.0, -0.02 * p.speed_mps, self.speed_scale)
        piecewise("disc", 1.0, -0.01 * p.speed_mps**2, p.speed_mps**2)
        if k >= 2:
            yaw, ya, yb = grads["yaw"]
            tau = np.maximum(0.5 * (t[:, 1:] + t[:, :-1]), 1e-6)
            rate = _wrap(yaw[:, 1:] - yaw[:, :-1]) / tau
            r3, tau3 = rate[..., None], tau[..., None]
            g0 = (-ya[:, :-1] - r3 * 0.5 * ta[:, :-1]) / tau3
            g1 = (ya[:, 1:] - yb[:, :-1] - r3 * 0.5 * (tb[:, :-1] + ta[:, 1:])) / tau3
            g2 = (yb[:, 1:] - r3 * 0.5 * tb[:, 1:]) / tau3
            bound = lim.yaw_rate_max_rps * (1.0 - m.yaw_rate_frac)
            f = -2.0 * r3 / bound**2
            add(1.0 - (rate / bound) ** 2, [(f * g0, 0), (f * g1, 1), (f * g2, 2)])
        inner = pts[:, 1:-1]
        if len(p.obstacle_radii_m) and inner.shape[1]:
            delta = inner[:, :, None, :] - p.obstacle_centers_m[None, None]  # (K, M-2, O, 3)
            d = np.maximum(np.sqrt(np.einsum("kmod,kmod->kmo", delta, delta)), 1e-9)
            steps = pts[:, 1:] - pts[:, :-1]
            step_sq = np.einsum("kmd,kmd->km", steps, steps).max(axis=1)  # (K,)
            sag = step_sq[:, None] / (8.0 * p.obstacle_radii_m)  # (K, O)
            gap = d - p.obstacle_radii_m - self.half_step - m.clearance_m - sag[:, None, :]
            near = np.argmin(gap / p.obstacle_radii_m, axis=2)  # (K, M-2)
            kk, mm = np.indices(near.shape)
            r = p.obstacle_radii_m[near]
            g_near, d_near, delta_near = gap[kk, mm, near], d[kk, mm, near], delta[kk, mm, near]
            add(g_near / r, [(delta_near / (d_near * r)[..., None], 1)])
        if self.land is not None and inner.shape[1]:
            distance, gradient = self.land(inner.reshape(-1, 3))
            add(
                distance.reshape(count, -1) / 100.0,
                [(gradient.reshape(count, -1, 3) / 100.0, 1)],
            )
        chained = (self.basis.T @ grad) * self.span  # (K, n, 3)
        return value, chained.reshape(count, -1), time

    def to_metres_batch(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(self.low + x.reshape(len(x), self.n, 3) * self.span, dtype=np.float64)

    def run_batch(
        self,
        starts_m: NDArray[np.float64],
        iterations: int,
        weights: tuple[float, ...] = PENALTY_WEIGHTS,
    ) -> NDArray[np.float64]:
        """The polished inner control points ``(K, n, 3)`` of the starts ``(K, n, 3)``: for each
        growing weight ``w``, at most ``iterations`` projected L-BFGS steps (:data:`MEMORY` pairs,
        a backtracking Armijo line search, steps clipped to the unit box) on every start at
        once; a start stops when its line search finds no decrease."""
        x = np.clip((np.asarray(starts_m, float) - self.low) / self.span, 0.0, 1.0).reshape(len(starts_m), -1)
        count, dim = x.shape
        self.evaluations = 0
        t0 = np.maximum(self.penalty(x, 0.0, np.ones(count))[2], 1e-6)
        for w in weights:
            f, g, _ = self.penalty(x, w, t0)
            self.evaluations += count
            s_mem = np.zeros((count, MEMORY, dim))
            y_mem = np.zeros((count, MEMORY, dim))
            rho = np.zeros((count, MEMORY))
            active = np.ones(count, dtype=bool)
            for _ in range(iterations):
                idx = np.flatnonzero(active)
                if len(idx) == 0:
                    break
                xi, gi = x[idx], g[idx]
                free = ~(((xi <= 0.0) & (gi > 0.0)) | ((xi >= 1.0) & (gi < 0.0)))
                qv = gi * free
                alphas = np.zeros((len(idx), MEMORY))
                for j in range(MEMORY):  # newest first
                    alphas[:, j] = rho[idx, j] * np.einsum("kd,kd->k", s_mem[idx, j], qv)
                    qv = qv - alphas[:, j, None] * y_mem[idx, j]
                yy = np.einsum("kd,kd->k", y_mem[idx, 0], y_mem[idx, 0])
                sy = np.einsum("kd,kd->k", s_mem[idx, 0], y_mem[idx, 0])
                first = np.max(np.abs(gi * free), axis=1)
                known = (rho[idx, 0] > 0.0) & (yy > 0.0)
                gamma = np.where(known, sy / np.maximum(yy, 1e-300), 0.01 / np.maximum(first, 1e-12))
                r = gamma[:, None] * qv
                for j in range(MEMORY - 1, -1, -1):
                    beta = rho[idx, j] * np.einsum("kd,kd->k", y_mem[idx, j], r)
                    r = r + (alphas[:, j] - beta)[:, None] * s_mem[idx, j]
                d = -r * free
                descent = np.einsum("kd,kd->k", gi, d) < 0.0
                if not descent.all():
                    steep = -(gi * free) * (0.01 / np.maximum(first, 1e-12))[:, None]
                    d[~descent] = steep[~descent]
                    rho[idx[~descent]] = 0.0
                step = np.ones(len(idx))
                new_x, new_f, new_g = xi.copy(), f[idx].copy(), gi.copy()
                done = np.zeros(len(idx), dtype=bool)
                pending = np.arange(len(idx))
                for _ls in range(10):
                    trial = np.clip(xi[pending] + step[pending, None] * d[pending], 0.0, 1.0)
                    ft, gt, _ = self.penalty(trial, w, t0[idx[pending]])
                    self.evaluations += len(pending)
                    decrease = ARMIJO * np.einsum("kd,kd->k", gi[pending], trial - xi[pending])
                    ok = np.isfinite(ft) & (ft <= f[idx[pending]] + decrease)
                    hit = pending[ok]
                    new_x[hit], new_f[hit], new_g[hit], done[hit] = trial[ok], ft[ok], gt[ok], True
                    pending = pending[~ok]
                    if len(pending) == 0:
                        break
                    step[pending] *= 0.25
                s_new, y_new = new_x - xi, new_g - gi
                sy_new = np.einsum("kd,kd->k", s_new, y_new)
                s_mem[idx] = np.roll(s_mem[idx], 1, axis=1)
                y_mem[idx] = np.roll(y_mem[idx], 1, axis=1)
                rho[idx] = np.roll(rho[idx], 1, axis=1)
                s_mem[idx, 0], y_mem[idx, 0] = s_new, y_new
                rho[idx, 0] = np.where(sy_new > 1e-12, 1.0 / np.maximum(sy_new, 1e-12), 0.0)
                gain = f[idx] - new_f
                x[idx], f[idx], g[idx] = new_x, new_f, new_g
                active[idx] = done & (gain > 1e-10 * np.maximum(np.abs(new_f), 1.0))
        return self.to_metres_batch(x)

    def run_lockstep(
        self,
        starts_m: NDArray[np.float64],
        iterations: int,
        weights: tuple[float, ...] = PENALTY_WEIGHTS,
    ) -> NDArray[np.float64]:
        """As :meth:`Polisher.run` for each start ``(K, n, 3)`` (the same L-BFGS-B, scipy's
        reverse-communication core ``setulb`` with scipy's default settings), the ``K`` runs in
        lock step: whenever some of them ask for the objective, all of those are evaluated in
        one :meth:`penalty` batch."""
        x = np.clip((np.asarray(starts_m, float) - self.low) / self.span, 0.0, 1.0).reshape(len(starts_m), -1)
        count, dim = x.shape
        self.evaluations = 0
        t0 = np.maximum(self.penalty(x, 0.0, np.ones(count))[2], 1e-6)
        bounds = (np.zeros(dim), np.ones(dim), np.full(dim, 2, dtype=np.int32))
        memory = LBFGSB["memory"]
        for w in weights:
            xs = [x[i].copy() for i in range(count)]
            f = [np.array(0.0) for _ in range(count)]
            g = [np.zeros(dim) for _ in range(count)]
            state = [
                {
                    "wa": np.zeros(2 * memory * dim + 5 * dim + 11 * memory * memory + 8 * memory),
                    "iwa": np.zeros(3 * dim, dtype=np.int32),
                    "task": np.zeros(2, dtype=np.int32),
                    "ln_task": np.zeros(2, dtype=np.int32),
                    "lsave": np.zeros(4, dtype=np.int32),
                    "isave": np.zeros(44, dtype=np.int32),
                    "dsave": np.zeros(29),
                    "iterations": 0,
                }
                for _ in range(count)
            ]
            running = list(range(count))
            while running:
                want = [i for i in running if _advance(state[i], xs[i], f[i], g[i], bounds, iterations)]
                running = want
                if want:
                    values, grads, _ = self.penalty(np.stack([xs[i] for i in want]), w, t0[want])
                    self.evaluations += len(want)
                    for j, i in enumerate(want):
                        finite = bool(np.isfinite(values[j]))
                        f[i] = np.array(values[j] if finite else 1e300)
                        g[i] = grads[j].copy() if finite else np.zeros(dim)
            for i in range(count):
                if np.all(np.isfinite(xs[i])):
                    x[i] = np.clip(xs[i], 0.0, 1.0)
        return self.to_metres_batch(x)


LBFGSB = {"memory": 10, "factr": 1e7, "pgtol": 1e-5, "maxls": 20}
"""scipy's L-BFGS-B defaults (``maxcor``, ``ftol / eps``, ``gtol``, ``maxls``), for the lock step."""


def _advance(
    st: dict[str, Any],
    x: NDArray[np.float64],
    f: NDArray[np.float64],
    g: NDArray[np.float64],
    bounds: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int32]],
    iterations: int,
) -> bool:
    """One L-BFGS-B run (scipy's ``setulb``, reverse communication) on until it wants the
    objective at ``x`` (true) or stops: converged, failed, or ``iterations`` iterations done."""
    low, high, nbd = bounds
    while True:
        _lbfgsb.setulb(
            LBFGSB["memory"], x, low, high, nbd, f, g, LBFGSB["factr"], LBFGSB["pgtol"], st["wa"],
            st["iwa"], st["task"], st["lsave"], st["isave"], st["dsave"], LBFGSB["maxls"], st["ln_task"],
        )  # fmt: skip
        code = int(st["task"][0])
        if code == 3:  # wants f and g at x
            return True
        if code != 1:  # converged, or stopped
            return False
        st["iterations"] += 1  # a new iterate
        if st["iterations"] >= iterations:
            return False
