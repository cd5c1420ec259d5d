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


@dataclass(frozen=True, eq=False)
class LambField:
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

    def velocity(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(u_c, v_c)`` in m/s (east, north) at points of any (broadcast) shape, eq. 5."""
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
        self, x_m: ArrayLike, y_m: ArrayLike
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

    def velocity_at(self, points_m: ArrayLike) -> NDArray[np.float64]:
        """``(N, 2)`` current at ``(N, >=2)`` points (columns x, y; a z column is ignored)."""
        points = np.asarray(points_m, dtype=float)
        u, v = self.velocity(points[..., 0], points[..., 1])
        return np.stack([u, v], axis=-1)

    def on_grid(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(u, v)`` of shape ``(len(y_m), len(x_m))`` on the grid of 1-D axes ``x_m``, ``y_m``."""
        x = np.asarray(x_m, dtype=float)[np.newaxis, :]
        y = np.asarray(y_m, dtype=float)[:, np.newaxis]
        return self.velocity(x, y)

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
