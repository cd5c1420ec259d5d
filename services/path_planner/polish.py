"""A constrained polish of a B-spline path (our addition to section 3): the limits of eq. 14 as
constraints rather than weighted penalties.

Minimise the travel time ``T`` of the path of eq. 8 sampled at ``M`` uniform parameters, over its
inner control points, subject to every limit of section 3.3 at every piece or sample:

    v_min <= v <= v_max,  u <= u_max,  |theta| <= theta_max,  |psi'| <= psi'_max   (each piece, eq. 10-11)
    the current does not beat the vehicle (``s > 0`` in eq. 6's ground speed)
    |p - c_o| >= r_o + h   (each sample, the nearest obstacle; ``h`` as in cost.py)
    off land (a signed distance to the land raster), z_min <= z <= z_max, inside the bounds

Depth and the bounds are bounds on the control points (the curve lies in their convex hull).
Solved as an exterior penalty with L-BFGS-B (scipy's core ``setulb``) for ``K`` starts at once
(:meth:`Polisher.run_lockstep`; :meth:`Polisher.run` is the case ``K = 1``), or with a numpy
L-BFGS over the batch (:meth:`Polisher.run_batch`). SLSQP on the same constraints was tried and
dropped (5-10 ms per iteration for some hundred constraints, and from a start that breaks a
limit it often wandered off). Gradients are exact chain rules through the B-spline basis of
per-piece derivatives: a piece's kinematics (eq. 6, 7, 9-11) depend only on its two end points
and the current at its midpoint, so analytic derivatives with respect to the piece vector and
the current (forward mode through eq. 6-11), with the current's Jacobian (eq. 5, differentiated
in closed form: :meth:`LambField.velocity_and_jacobian`), give every derivative in one pass.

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
from scipy.optimize import _lbfgsb

from auv_mission.common.deadlines import passed
from auv_mission.common.kinematics import midpoint_times_s
from auv_mission.common.path_problem import PathProblem
from auv_mission.services.path_planner.bspline import basis_matrix

PENALTY_WEIGHTS = (1e2, 1e4, 1e6)
"""The exterior penalty's weights, one L-BFGS-B run each (:meth:`Polisher.run`)."""
QUANTITIES = ("time_s", "sway", "surge", "pitch", "yaw", "ground", "disc")
"""The per-piece quantities of :func:`pieces`, in the order of its arrays."""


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
    """Per piece, for the :data:`QUANTITIES` (time, sway, surge, pitch, yaw, ground speed ``s``
    and eq. 6's discriminant): ``value (7, N)`` and the derivatives with respect to the piece's
    start ``d_a (7, N, 3)`` and end ``d_b (7, N, 3)``."""

    value: NDArray[np.float64]
    d_a: NDArray[np.float64]
    d_b: NDArray[np.float64]

    def __getattr__(self, name: str) -> NDArray[np.float64]:
        if name in QUANTITIES:
            return np.asarray(self.value[QUANTITIES.index(name)], dtype=np.float64)
        raise AttributeError(name)


def pieces(
    speed: float,
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    cu: NDArray[np.float64],
    cv: NDArray[np.float64],
    jacobian: NDArray[np.float64] | None = None,
) -> Pieces:
    """The vehicle on the straight pieces ``a -> b`` ``(N, 3)`` in the current ``(cu, cv)`` at
    their midpoints, as ``along_path`` (eq. 6, 7, 9-11) but defined (clamped) where the current
    beats the vehicle, with exact derivatives: forward mode over the 5 directions (piece vector
    ``p = b - a`` along x, y, z; current u, v), then ``d/da = -d/dp + J^T d/dc / 2`` and ``d/db =
    d/dp + J^T d/dc / 2`` with the current's Jacobian ``J (2, 2, N)`` at the midpoint (eq. 5; none:
    a uniform current)."""
    p = b - a
    n = len(p)
    length = np.sqrt(np.einsum("nd,nd->n", p, p))
    safe = np.maximum(length, 1e-9)
    tangent = (p / safe[:, None]).T  # (3, N)
    # Tangents of everything over the directions (p_x, p_y, p_z, c_u, c_v): (5, N) each.
    d_t = np.zeros((5, 3, n))
    d_t[:3] = (np.eye(3)[:, :, None] - tangent[None, :, :] * tangent[:, None, :]) / safe
    tx, ty, tz = tangent
    along = cu * tx + cv * ty
    d_along = cu * d_t[:, 0] + cv * d_t[:, 1]
    d_along[3] += tx
    d_along[4] += ty
    disc = along * along - (cu * cu + cv * cv) + speed * speed  # eq. 6
    d_disc = 2.0 * along * d_along
    d_disc[3] -= 2.0 * cu
    d_disc[4] -= 2.0 * cv
    root = np.sqrt(np.maximum(disc, 1e-6))
    s = along + root
    d_s = d_along + (disc > 1e-6) * d_disc / (2.0 * root)
    ground = np.maximum(s, 1e-3)
    d_g = (s > 1e-3) * d_s
    wx, wy, wz = ground * tx - cu, ground * ty - cv, ground * tz  # water-relative velocity
    d_wx = d_g * tx + ground * d_t[:, 0]
    d_wx[3] -= 1.0
    d_wy = d_g * ty + ground * d_t[:, 1]
    d_wy[4] -= 1.0
    d_wz = d_g * tz + ground * d_t[:, 2]
    yaw = np.arctan2(wx, wy)
    d_yaw = (wy * d_wx - wx * d_wy) / np.maximum(wx * wx + wy * wy, 1e-300)
    ratio = np.clip(wz / speed, -1.0, 1.0)
    pitch = -np.arcsin(ratio)
    d_pitch = (np.abs(wz / speed) < 1.0) * -d_wz / (speed * np.sqrt(np.maximum(1.0 - ratio * ratio, 1e-300)))
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    d_time = np.zeros((5, n))
    d_time[:3] = tangent / ground
    d_time -= (length / (ground * ground)) * d_g
    across = cu * sy + cv * cy
    values = np.stack(
        [length / ground, cu * cy - cv * sy, speed + across * cp, pitch, yaw, s, disc]
    )  # eq. 7, 10-11: time, sway, surge, pitch, yaw
    tangents = np.empty((7, 5, n))
    tangents[0] = d_time
    np.multiply(-across, d_yaw, out=tangents[1])  # sway
    tangents[1, 3] += cy
    tangents[1, 4] -= sy
    tangents[2] = ((cu * cy - cv * sy) * cp) * d_yaw - (across * sp) * d_pitch  # surge
    tangents[2, 3] += sy * cp
    tangents[2, 4] += cy * cp
    tangents[3], tangents[4], tangents[5], tangents[6] = d_pitch, d_yaw, d_s, d_disc
    d_p = tangents[:, :3].transpose(0, 2, 1)  # (7, N, 3)
    d_mid = np.zeros_like(d_p)
    if jacobian is not None:  # d/dm = J^T d/dc, halved: either end moves the midpoint by half
        t_u, t_v = 0.5 * tangents[:, 3], 0.5 * tangents[:, 4]  # (7, N)
        d_mid[..., 0] = t_u * jacobian[0, 0] + t_v * jacobian[1, 0]
        d_mid[..., 1] = t_u * jacobian[0, 1] + t_v * jacobian[1, 1]
    return Pieces(value=values, d_a=d_mid - d_p, d_b=d_mid + d_p)


def _wrap(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray((angle + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


MEMORY = 8
"""Correction pairs kept per start by :meth:`Polisher.run_batch` (L-BFGS)."""
ARMIJO = 1e-4
"""Sufficient decrease of :meth:`Polisher.run_batch`'s backtracking line search."""


class Polisher:
    """The penalty polish of the inner control points of one problem (module docstring), for
    ``K`` starts at once (our addition): the penalty, its gradient and the L-BFGS steps are numpy
    arrays over the starts, so ``K`` starts cost one batch of piece evaluations per round instead
    of ``K`` scipy calls; :meth:`run` polishes one start (``K = 1``).

    ``deadline_s`` (a ``time.monotonic()`` instant, ``None``: none) is checked once per round
    (each batch of objective values); once it has passed the polish stops, every start at its last
    accepted iterate, the remaining penalty weights skipped, and :attr:`stopped` is set."""

    def __init__(
        self,
        problem: PathProblem,
        inner: int,
        samples: int,
        final_spacing_m: float,
        margins: PolishMargins | None = None,
        deadline_s: float | None = None,
    ) -> None:
        self.problem = problem
        self.deadline_s = deadline_s
        self.stopped = False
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
        if (
            problem.seabed_m is not None
        ):  # over a seabed: no deeper than its shallowest water less the clearance
            water = problem.seabed_m[problem.seabed_m > problem.seabed_clearance_m]
            floor = float(water.min()) - problem.seabed_clearance_m if water.size else z_low
            z_high = max(min(z_high, floor), z_low)
        self.low = np.array([b[0, 0], b[1, 0], z_low])
        self.span = np.maximum(np.array([b[0, 1], b[1, 1], z_high]) - self.low, 1e-9)
        self.half_step = 0.5 * final_spacing_m
        self.speed_scale = max(problem.speed_mps, 0.1)
        self.land = _land_distance(problem) if problem.has_land else None
        # The piecewise limits of sway, surge, pitch, ground speed and discriminant (eq. 6, 10-11)
        # as g = c0 + c1 d + c2 d^2 >= 0 in d = q - centre: two-sided ones
        # 1 - ((q - centre) / half)^2, one-sided ones (sign q + offset) / scale.
        speed, scale = problem.speed_mps, self.speed_scale

        def two_sided(low: float, high: float, margin: float) -> tuple[float, float, float, float]:
            half = max(0.5 * (high - low) - margin, 1e-9)
            return 0.5 * (low + high), 1.0, 0.0, -1.0 / half**2

        def one_sided(sign: float, offset: float, scale: float) -> tuple[float, float, float, float]:
            return 0.0, offset / scale, sign / scale, 0.0

        m = self.margins
        terms = [
            two_sided(lim.v_min_mps, lim.v_max_mps, m.speed_mps),  # sway
            one_sided(-1.0, lim.u_max_mps - m.speed_mps, scale),  # surge
            two_sided(-lim.theta_max_rad, lim.theta_max_rad, m.pitch_rad),  # pitch
            one_sided(1.0, -0.02 * speed, scale),  # ground speed
            one_sided(1.0, -0.01 * speed**2, speed**2),  # discriminant
        ]
        self.rows = [QUANTITIES.index(q) for q in ("sway", "surge", "pitch", "ground", "disc")]
        self.centre, self.c0, self.c1, self.c2 = (
            np.array(c)[:, None, None] for c in zip(*terms, strict=True)
        )

    # -- the unit box of the control points -------------------------------------------------
    def to_unit(self, inner_m: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(np.clip((inner_m - self.low) / self.span, 0.0, 1.0).ravel(), dtype=np.float64)

    def to_metres(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(self.low + x.reshape(self.n, 3) * self.span, dtype=np.float64)

    def points(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(self.basis @ self.to_metres(x) + self.fixed, dtype=np.float64)

    def to_metres_batch(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(self.low + x.reshape(len(x), self.n, 3) * self.span, dtype=np.float64)

    # -- the penalty and its gradient ------------------------------------------------------
    def penalty(
        self,
        x: NDArray[np.float64],
        w: float,
        t0: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Per start ``(K,)``: ``T / T0 + w sum(min(g, 0)^2)`` (the constraints ``g >= 0`` of the
        module docstring, each normalised), its gradient ``(K, 3 n)`` over the unit box and the
        time ``T`` (eq. 6-7 summed over the pieces)."""
        p, lim, m = self.problem, self.problem.limits, self.margins
        count = len(x)
        pts = self.basis @ self.to_metres_batch(x) + self.fixed  # (K, M, 3)
        k = pts.shape[1] - 1
        a, b = pts[:, :-1].reshape(-1, 3), pts[:, 1:].reshape(-1, 3)
        mid = 0.5 * (a + b)
        at_s = midpoint_times_s(pts, p.speed_mps, p.depart_s).reshape(-1)  # a changing current's time
        cu, cv, jac = p.currents.velocity_and_jacobian(mid[:, 0], mid[:, 1], at_s)  # eq. 5
        q = pieces(p.speed_mps, a, b, cu, cv, jac)
        v = q.value.reshape(7, count, k)
        va, vb = q.d_a.reshape(7, count, k, 3), q.d_b.reshape(7, count, k, 3)
        t, ta, tb = v[0], va[0], vb[0]
        time = t.sum(axis=1)
        value = time / t0
        grad = np.zeros_like(pts)  # d value / d sample point
        grad[:, :-1] += ta / t0[:, None, None]
        grad[:, 1:] += tb / t0[:, None, None]
        # Sway, surge, pitch, ground speed, discriminant: g = c0 + c1 d + c2 d^2 (__init__).
        rows = self.rows
        dq = v[rows] - self.centre
        g = self.c0 + (self.c1 + self.c2 * dq) * dq  # (5, K, k)
        broken = np.minimum(g, 0.0)
        if broken.any():
            value = value + w * np.einsum("qkr,qkr->k", broken, broken)
            f = 2.0 * w * broken * (self.c1 + 2.0 * self.c2 * dq)
            grad[:, :-1] += np.einsum("qkr,qkrd->krd", f, va[rows])
            grad[:, 1:] += np.einsum("qkr,qkrd->krd", f, vb[rows])

        def add(g: NDArray[np.float64], parts: list[tuple[NDArray[np.float64], int]]) -> None:
            nonlocal value
            broken = np.minimum(g, 0.0)
            if not broken.any():
                return
            value = value + w * np.einsum("kr,kr->k", broken, broken)
            for gp, offset in parts:
                grad[:, offset : offset + g.shape[1]] += 2.0 * w * broken[..., None] * gp

        # Yaw rate between pieces j and j + 1: wrap(yaw_j+1 - yaw_j) / tau, tau = (t_j + t_j+1) / 2.
        if k >= 2:
            yaw, ya, yb = v[4], va[4], vb[4]
            tau = np.maximum(0.5 * (t[:, 1:] + t[:, :-1]), 1e-6)
            rate = _wrap(yaw[:, 1:] - yaw[:, :-1]) / tau
            bound = lim.yaw_rate_max_rps * (1.0 - m.yaw_rate_frac)
            broken = np.minimum(1.0 - (rate / bound) ** 2, 0.0)
            if broken.any():
                value = value + w * np.einsum("kr,kr->k", broken, broken)
                r3, tau3 = rate[..., None], tau[..., None]
                g0 = (-ya[:, :-1] - r3 * 0.5 * ta[:, :-1]) / tau3
                g1 = (ya[:, 1:] - yb[:, :-1] - r3 * 0.5 * (tb[:, :-1] + ta[:, 1:])) / tau3
                g2 = (yb[:, 1:] - r3 * 0.5 * tb[:, 1:]) / tau3
                f3 = (2.0 * w * broken * (-2.0 * rate / bound**2))[..., None]
                grad[:, : k - 1] += f3 * g0
                grad[:, 1:k] += f3 * g1
                grad[:, 2 : k + 1] += f3 * g2
        inner = pts[:, 1:-1]
        if len(p.obstacle_radii_m) and inner.shape[1]:
            delta = inner[:, :, None, :] - p.obstacle_centers_m[None, None]  # (K, M-2, O, 3)
            d = np.maximum(np.sqrt(np.einsum("kmod,kmod->kmo", delta, delta)), 1e-9)
            # Between two of these samples the curve can bow towards a centre by about
            # step^2 / (8 r) (the sagitta of a circle of radius r): kept away by that too.
            steps = pts[:, 1:] - pts[:, :-1]
            step_sq = np.einsum("kmd,kmd->km", steps, steps).max(axis=1)  # (K,)
            sag = step_sq[:, None] / (8.0 * p.obstacle_radii_m)  # (K, O)
            gap = d - p.obstacle_radii_m - self.half_step - m.clearance_m - sag[:, None, :]
            near = np.argmin(gap / p.obstacle_radii_m, axis=2)  # (K, M-2)
            flat = np.arange(near.size) * len(p.obstacle_radii_m) + near.ravel()
            r = p.obstacle_radii_m[near]
            g_near = gap.reshape(-1)[flat].reshape(near.shape)
            d_near = d.reshape(-1)[flat].reshape(near.shape)
            delta_near = delta.reshape(-1, 3)[flat].reshape(*near.shape, 3)
            add(g_near / r, [(delta_near / (d_near * r)[..., None], 1)])
        if self.land is not None and inner.shape[1]:
            distance, gradient = self.land(inner.reshape(-1, 3))
            add(
                distance.reshape(count, -1) / 100.0,
                [(gradient.reshape(count, -1, 3) / 100.0, 1)],
            )
        chained = (self.basis.T @ grad) * self.span  # (K, n, 3)
        return value, chained.reshape(count, -1), time

    def run(
        self,
        inner_m: NDArray[np.float64],
        iterations: int,
        weights: tuple[float, ...] = PENALTY_WEIGHTS,
        evaluations: int = 0,
    ) -> NDArray[np.float64]:
        """The polished inner control points ``(n, 3)`` from ``inner_m``: L-BFGS-B on
        ``T / T0 + w * sum(min(g, 0)^2)`` (the constraints ``g >= 0`` of the module docstring,
        normalised) for each of the growing weights ``w`` in turn, at most ``iterations``
        iterations (and ``evaluations``) each: :meth:`run_lockstep` with one start. An exterior
        penalty: its small leftover violation of the tightened limits is within the margins, so
        the path keeps the limits themselves."""
        start = np.asarray(inner_m, dtype=float).reshape(1, self.n, 3)
        return np.asarray(self.run_lockstep(start, iterations, weights, evaluations)[0], dtype=np.float64)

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
            if self._deadline_passed():
                break
            f, g, _ = self.penalty(x, w, t0)
            self.evaluations += count
            s_mem = np.zeros((count, MEMORY, dim))
            y_mem = np.zeros((count, MEMORY, dim))
            rho = np.zeros((count, MEMORY))
            active = np.ones(count, dtype=bool)
            for _ in range(iterations):
                idx = np.flatnonzero(active)
                if len(idx) == 0 or self._deadline_passed():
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
        evaluations: int = 0,
    ) -> NDArray[np.float64]:
        """The polished inner control points ``(K, n, 3)`` of the starts ``(K, n, 3)``: for each
        growing weight ``w``, L-BFGS-B (scipy's reverse-communication core ``setulb`` with
        scipy's default settings, as ``scipy.optimize.minimize``) on each start, at most
        ``iterations`` iterations and (``evaluations > 0``) at most that many objective values,
        when it goes back to its last iterate; the ``K`` runs in lock step: whenever some of them
        ask for the objective, all of those are evaluated in one :meth:`penalty` batch."""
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
                    "evaluations": 0,
                }
                for _ in range(count)
            ]
            running = list(range(count))
            while running:
                if self._deadline_passed():  # each start back at its last accepted iterate
                    for i in running:
                        xs[i][:] = state[i].get("accepted", x[i])
                    break
                want = [
                    i
                    for i in running
                    if _advance(state[i], xs[i], f[i], g[i], bounds, iterations, evaluations)
                ]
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
            if self.stopped:
                break
        return self.to_metres_batch(x)

    def _deadline_passed(self) -> bool:
        """Whether :attr:`deadline_s` has passed (then :attr:`stopped` is set)."""
        if passed(self.deadline_s):
            self.stopped = True
        return self.stopped


LBFGSB = {"memory": 10, "factr": 1e7, "pgtol": 1e-5, "maxls": 20}
"""scipy's L-BFGS-B defaults (``maxcor``, ``ftol / eps``, ``gtol``, ``maxls``), for the lock step."""


def _advance(
    st: dict[str, Any],
    x: NDArray[np.float64],
    f: NDArray[np.float64],
    g: NDArray[np.float64],
    bounds: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int32]],
    iterations: int,
    evaluations: int = 0,
) -> bool:
    """One L-BFGS-B run (scipy's ``setulb``, reverse communication) on until it wants the
    objective at ``x`` (true) or stops: converged, failed, ``iterations`` iterations done, or
    (``evaluations > 0``) that many objective values asked for, when ``x`` is set back to the last
    iterate."""
    low, high, nbd = bounds
    if "accepted" not in st:
        st["accepted"] = x.copy()
    while True:
        _lbfgsb.setulb(
            LBFGSB["memory"], x, low, high, nbd, f, g, LBFGSB["factr"], LBFGSB["pgtol"], st["wa"],
            st["iwa"], st["task"], st["lsave"], st["isave"], st["dsave"], LBFGSB["maxls"], st["ln_task"],
        )  # fmt: skip
        code = int(st["task"][0])
        if code == 3:  # wants f and g at x
            st["evaluations"] += 1
            if 0 < evaluations < st["evaluations"]:
                x[:] = st["accepted"]
                return False
            return True
        if code != 1:  # converged, or stopped
            return False
        st["iterations"] += 1  # a new iterate
        st["accepted"] = x.copy()
        if st["iterations"] >= iterations:
            return False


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
