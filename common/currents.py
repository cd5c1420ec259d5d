"""The static ocean current of eq. 5: a superposition of Lamb (Lamb-Oseen) vortices.

One vortex with centre ``S0 = (x0, y0)``, radius ``l`` (metres) and strength ``Im`` (circulation,
m^2/s) moves the water at ``S = (x, y)`` with

    u_c = -Im (y - y0) / (2 pi |S - S0|^2) * (1 - exp(-|S - S0|^2 / l^2))
    v_c =  Im (x - x0) / (2 pi |S - S0|^2) * (1 - exp(-|S - S0|^2 / l^2))      (eq. 5)

counter-clockwise for ``Im > 0``. At the centre the flow is still (the limit of the bracket over
``|S - S0|^2`` is ``1 / l^2``). Its speed peaks at ``r = 1.1209 l`` with
``LAMB_PEAK_FACTOR * Im / l``. Each vortex is divergence-free, so the sum is too. The field is
horizontal and the same at every depth (section 2). A constant ``uniform_mps`` stream may be added
(a tidal drift; zero in the paper's setting).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

LAMB_PEAK_FACTOR = 0.10156833757707781
"""``max_s (1 - exp(-s^2)) / (2 pi s)``: a vortex's peak speed is this times strength/radius."""


TINY_R2 = 1e-200
"""Squared distances below this (m^2) are taken as this: keeps eq. 5 finite at a vortex centre."""


def lamb_peak_speed_mps(strength_m2ps: ArrayLike, radius_m: ArrayLike) -> NDArray[np.float64]:
    """The largest speed one Lamb vortex reaches (at 1.1209 radii from its centre)."""
    peak = LAMB_PEAK_FACTOR * np.abs(np.asarray(strength_m2ps, float)) / np.asarray(radius_m, float)
    return np.asarray(peak, dtype=np.float64)


class _Sampling:
    """What every field offers on top of its ``velocity``: at points, on a grid."""

    def velocity(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: ArrayLike = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        raise NotImplementedError

    def velocity_at(self, points_m: ArrayLike, time_s: ArrayLike = 0.0) -> NDArray[np.float64]:
        """``(N, 2)`` current at ``(N, >=2)`` points (columns x, y; a z column is ignored)."""
        points = np.asarray(points_m, dtype=float)
        u, v = self.velocity(points[..., 0], points[..., 1], time_s)
        return np.stack([u, v], axis=-1)

    def on_grid(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: float = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(u, v)`` of shape ``(len(y_m), len(x_m))`` on the grid of 1-D axes ``x_m``, ``y_m``."""
        x = np.asarray(x_m, dtype=float)[np.newaxis, :]
        y = np.asarray(y_m, dtype=float)[:, np.newaxis]
        return self.velocity(x, y, time_s)


@dataclass(frozen=True, eq=False)
class LambField(_Sampling):
    """Vortex centres ``(K, 2)`` in metres, radii ``(K,)`` in metres, strengths ``(K,)`` in m^2/s."""

    centers_m: NDArray[np.float64]
    radii_m: NDArray[np.float64]
    strengths_m2ps: NDArray[np.float64]
    uniform_mps: tuple[float, float] = field(default=(0.0, 0.0))

    def __post_init__(self) -> None:
        centers = np.asarray(self.centers_m, dtype=float).reshape(-1, 2)
        radii = np.asarray(self.radii_m, dtype=float).reshape(-1)
        strengths = np.asarray(self.strengths_m2ps, dtype=float).reshape(-1)
        if not len(centers) == len(radii) == len(strengths):
            raise ValueError(
                f"vortex arrays differ in length: {len(centers)} centres, "
                f"{len(radii)} radii, {len(strengths)} strengths"
            )
        if np.any(radii <= 0.0) or not np.all(np.isfinite(radii)):
            raise ValueError(f"vortex radii must be finite and > 0, got {radii.tolist()}")
        object.__setattr__(self, "centers_m", centers)
        object.__setattr__(self, "radii_m", radii)
        object.__setattr__(self, "strengths_m2ps", strengths)

    @property
    def count(self) -> int:
        return len(self.radii_m)

    @property
    def steady(self) -> bool:
        """Eq. 5's field is the same at every time."""
        return True

    def describe(self) -> str:
        """A few words for figures and summaries."""
        return f"{self.count} vortices"

    def velocity(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: ArrayLike = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(u_c, v_c)`` in m/s (east, north) at points of any (broadcast) shape, eq. 5 (the
        same at every ``time_s``)."""
        x = np.asarray(x_m, dtype=float)
        y = np.asarray(y_m, dtype=float)
        shape = np.broadcast_shapes(x.shape, y.shape)
        u = np.full(shape, self.uniform_mps[0])
        v = np.full(shape, self.uniform_mps[1])
        for (x0, y0), radius, strength in zip(self.centers_m, self.radii_m, self.strengths_m2ps, strict=True):
            dx = x - x0
            dy = y - y0
            r2 = np.maximum(dx * dx + dy * dy, TINY_R2)
            # (1 - exp(-r^2/l^2)) / r^2 with expm1, exact down to r^2 = TINY_R2 where it is 1/l^2
            # to machine precision; at the centre itself dx = dy = 0, so the flow is still.
            scale = np.expm1(r2 * (-1.0 / (radius * radius)))
            scale /= r2
            scale *= -strength / (2.0 * np.pi)
            u -= scale * dy
            v += scale * dx
        return u, v

    def velocity_and_jacobian(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: ArrayLike = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The current of eq. 5 and its spatial derivatives in one pass, at ``N`` points (1-D
        ``x_m``, ``y_m``): ``u, v`` ``(N,)`` in m/s and the Jacobian ``(2, 2, N)``
        ``[[du/dx, du/dy], [dv/dx, dv/dy]]`` in 1/s, all vortices at once.

        With ``q = r^2 / l^2``, ``k = -Im / (2 pi)`` and ``f = k expm1(-q) / r^2`` (eq. 5: ``u =
        -f dy``, ``v = f dx``), ``df/d(r^2) = k / l^4 * (-(1 + expm1(-q)) q - expm1(-q)) / q^2``, a
        series ``1/2 - q/3 + q^2/8`` below ``q = 1e-3`` (where the closed form cancels).
        """
        x = np.asarray(x_m, dtype=float).reshape(-1, 1)
        y = np.asarray(y_m, dtype=float).reshape(-1, 1)
        dx = x - self.centers_m[:, 0]  # (N, V)
        dy = y - self.centers_m[:, 1]
        inv_l2 = 1.0 / (self.radii_m * self.radii_m)
        k = -self.strengths_m2ps / (2.0 * np.pi)
        r2 = np.maximum(dx * dx + dy * dy, TINY_R2)
        q = r2 * inv_l2
        e = np.expm1(-q)
        f = k * e / r2
        qs = np.maximum(q, 1e-3)  # where q < 1e-3 the series is taken instead
        closed = (-(1.0 + e) * qs - e) / (qs * qs)
        series = 0.5 - q / 3.0 + q * q / 8.0
        h = 2.0 * k * inv_l2 * inv_l2 * np.where(q < 1e-3, series, closed)  # d f / d x = h dx
        hdx = h * dx
        hdy = h * dy
        u = self.uniform_mps[0] - np.einsum("nv,nv->n", f, dy)
        v = self.uniform_mps[1] + np.einsum("nv,nv->n", f, dx)
        jac = np.empty((2, 2, len(u)))
        cross = np.einsum("nv,nv->n", hdx, dy)
        fsum = f.sum(axis=1)
        jac[0, 0] = -cross
        jac[0, 1] = -(np.einsum("nv,nv->n", hdy, dy) + fsum)
        jac[1, 0] = np.einsum("nv,nv->n", hdx, dx) + fsum
        jac[1, 1] = cross
        return u, v, jac

    def max_speed_on_grid(self, x_m: ArrayLike, y_m: ArrayLike) -> float:
        """The largest current speed over the grid of axes ``x_m``, ``y_m``, m/s."""
        u, v = self.on_grid(x_m, y_m)
        return float(np.sqrt(u * u + v * v).max(initial=0.0))

    def scaled(self, factor: float) -> LambField:
        """The same vortices with every strength (and the uniform stream) times ``factor``."""
        return LambField(
            self.centers_m,
            self.radii_m,
            self.strengths_m2ps * factor,
            (self.uniform_mps[0] * factor, self.uniform_mps[1] * factor),
        )

    def to_dict(self) -> dict[str, object]:
        """The ``currents`` object of docs/contracts.md's path problem."""
        out: dict[str, object] = {
            "lamb_vortices": [
                {"center": [float(c[0]), float(c[1])], "radius_m": float(r), "strength": float(s)}
                for c, r, s in zip(self.centers_m, self.radii_m, self.strengths_m2ps, strict=True)
            ]
        }
        if self.uniform_mps != (0.0, 0.0):
            out["uniform_mps"] = [float(self.uniform_mps[0]), float(self.uniform_mps[1])]
        return out


class CurrentField(Protocol):
    """What the planners and the simulator ask of a current: eq. 5's :class:`LambField` (steady)
    or a :class:`GriddedField` from an ocean model (issue 16), possibly changing in time.
    ``time_s`` is mission time (s); a steady field ignores it."""

    @property
    def steady(self) -> bool:
        """Whether the field is the same at every time."""
        ...

    def velocity(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: ArrayLike = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...

    def velocity_and_jacobian(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: ArrayLike = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...

    def velocity_at(self, points_m: ArrayLike, time_s: ArrayLike = 0.0) -> NDArray[np.float64]: ...

    def on_grid(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: float = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...

    def max_speed_on_grid(self, x_m: ArrayLike, y_m: ArrayLike) -> float: ...

    def describe(self) -> str: ...

    def to_dict(self) -> dict[str, object]: ...


def _cells(
    axis: NDArray[np.float64], at: NDArray[np.float64]
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """For each of ``at``, the cell ``i`` of the ascending ``axis`` it lies in and its weight
    ``w`` in ``[0, 1]`` toward ``axis[i + 1]`` (held at the ends outside the axis)."""
    if len(axis) == 1:
        return np.zeros(at.shape, dtype=np.intp), np.zeros(at.shape)
    i = np.clip(np.searchsorted(axis, at, side="right") - 1, 0, len(axis) - 2)
    w = np.clip((at - axis[i]) / (axis[i + 1] - axis[i]), 0.0, 1.0)
    return i.astype(np.intp), w


_Axis = tuple[NDArray[np.intp], NDArray[np.float64]]
"""Each point's cell along one axis and its weight toward the cell's far end (:func:`_cells`)."""


def _bilinear(
    corners: list[NDArray[np.float64]], wx: NDArray[np.float64], wy: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The bilinear interpolant of a cell's corners ``(c00, c01, c10, c11)`` (row, column) at
    weights ``wx``, ``wy``: along x at the cell's low and high row, and the value between them."""
    c00, c01, c10, c11 = corners
    low = c00 + wx * (c01 - c00)
    high = c10 + wx * (c11 - c10)
    return low, high, low + wy * (high - low)


@dataclass(frozen=True, eq=False)
class GriddedField(_Sampling):
    """A current given on a regular grid (an ocean model's output, :mod:`~auv_mission.services.
    world.ocean_data`): ascending axes ``x_m (nx,)``, ``y_m (ny,)`` (local metres) and ``times_s
    (nt,)`` (mission time, one time for a steady field), east and north velocities ``(nt, ny,
    nx)`` in m/s. Interpolated bilinearly in space and linearly in time; outside the grid, held
    at its edge values and at its first and last time. No data (``NaN``: land) is still water."""

    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    times_s: NDArray[np.float64]
    u_mps: NDArray[np.float64]
    v_mps: NDArray[np.float64]

    def __post_init__(self) -> None:
        axes = {}
        for name in ("x_m", "y_m", "times_s"):
            axis = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if not len(axis) or not np.all(np.isfinite(axis)) or np.any(np.diff(axis) <= 0.0):
                raise ValueError(f"{name} must be finite and strictly ascending, got {axis[:6].tolist()}")
            axes[name] = axis
            object.__setattr__(self, name, axis)
        if len(axes["x_m"]) < 2 or len(axes["y_m"]) < 2:
            raise ValueError("a gridded current needs at least 2 x 2 points")
        shape = (len(axes["times_s"]), len(axes["y_m"]), len(axes["x_m"]))
        for name in ("u_mps", "v_mps"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != shape:
                raise ValueError(f"{name} has shape {values.shape}, the axes need (times, y, x) = {shape}")
            object.__setattr__(self, name, np.nan_to_num(values, nan=0.0))

    @property
    def steady(self) -> bool:
        return len(self.times_s) == 1

    def _corners(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: ArrayLike
    ) -> tuple[tuple[int, ...], list[NDArray[np.float64]], _Axis, _Axis]:
        """The four corner values of each point's cell (``u`` then ``v``, blended in time) and
        its cell and weight along x and along y."""
        x, y, t = np.broadcast_arrays(
            np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float), np.asarray(time_s, dtype=float)
        )
        shape = x.shape
        ix, wx = _cells(self.x_m, x.reshape(-1))
        iy, wy = _cells(self.y_m, y.reshape(-1))
        it, wt = _cells(self.times_s, t.reshape(-1))
        nx, ny = len(self.x_m), len(self.y_m)
        nt1 = min(1, len(self.times_s) - 1)
        corners = []
        for values in (self.u_mps.reshape(-1), self.v_mps.reshape(-1)):
            for dy, dx in ((0, 0), (0, 1), (1, 0), (1, 1)):
                cell = (iy + dy) * nx + ix + dx
                now, then = values[it * nx * ny + cell], values[(it + nt1) * nx * ny + cell]
                corners.append(now + wt * (then - now))
        return shape, corners, (ix, wx), (iy, wy)

    def velocity(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: ArrayLike = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(u, v)`` in m/s (east, north) at points and times of any (broadcast) shape."""
        shape, c, (_, wx), (_, wy) = self._corners(x_m, y_m, time_s)
        u, v = (_bilinear(corners, wx, wy)[2].reshape(shape) for corners in (c[:4], c[4:]))
        return u, v

    def velocity_and_jacobian(
        self, x_m: ArrayLike, y_m: ArrayLike, time_s: ArrayLike = 0.0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """As :meth:`LambField.velocity_and_jacobian`: ``u, v`` ``(N,)`` and the spatial
        Jacobian ``(2, 2, N)`` of the bilinear interpolant (zero outside the grid)."""
        x = np.asarray(x_m, dtype=float).reshape(-1)
        y = np.asarray(y_m, dtype=float).reshape(-1)
        _, c, (ix, wx), (iy, wy) = self._corners(x, y, time_s)
        inside_x = (x >= self.x_m[0]) & (x <= self.x_m[-1])
        inside_y = (y >= self.y_m[0]) & (y <= self.y_m[-1])
        hx = self.x_m[ix + 1] - self.x_m[ix]
        hy = self.y_m[iy + 1] - self.y_m[iy]
        jac = np.empty((2, 2, len(x)))
        speeds = []
        for k, corners in enumerate((c[:4], c[4:])):
            c00, c01, c10, c11 = corners
            low, high, value = _bilinear(corners, wx, wy)
            speeds.append(value)
            jac[k, 0] = np.where(inside_x, ((1.0 - wy) * (c01 - c00) + wy * (c11 - c10)) / hx, 0.0)
            jac[k, 1] = np.where(inside_y, (high - low) / hy, 0.0)
        return speeds[0], speeds[1], jac

    def max_speed_on_grid(self, x_m: ArrayLike, y_m: ArrayLike) -> float:
        """The largest speed over the grid of axes ``x_m``, ``y_m`` at any of the field's times
        (the interpolant peaks at the grid's own points, so those within the axes' span)."""
        xs, ys = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
        cols = (self.x_m >= xs.min()) & (self.x_m <= xs.max())
        rows = (self.y_m >= ys.min()) & (self.y_m <= ys.max())
        peak = max(float(np.hypot(*self.on_grid(xs, ys, t)).max(initial=0.0)) for t in self.times_s)
        speed = np.hypot(self.u_mps, self.v_mps)[:, rows][:, :, cols]
        return max(peak, float(speed.max(initial=0.0)))

    def describe(self) -> str:
        """A few words for figures and summaries."""
        times = (
            "steady"
            if self.steady
            else f"{len(self.times_s)} times over {self.times_s[-1] - self.times_s[0]:.0f} s"
        )
        return f"gridded {len(self.x_m)} x {len(self.y_m)}, {times}"

    def to_dict(self) -> dict[str, object]:
        """The ``currents`` object of docs/contracts.md's path problem (a ``grid``)."""
        return {
            "grid": {
                "x_m": self.x_m.tolist(),
                "y_m": self.y_m.tolist(),
                "times_s": self.times_s.tolist(),
                "u_mps": self.u_mps.tolist(),
                "v_mps": self.v_mps.tolist(),
            }
        }
