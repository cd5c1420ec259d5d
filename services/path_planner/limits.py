"""Whether a sampled path keeps every limit of section 3.3, and where the limits bind.

A path is *feasible* when every term of eq. 14 (:data:`cost.TERMS`: depth, surge, sway, pitch,
yaw rate, current, land, obstacle) is zero on the very samples that are returned. For each limit
the sample or piece that comes closest to it (or breaks it most) is reported as one JSON-friendly
entry ``{"limit", "at_m", "value", "bound", "broken"}``:

| limit | value | bound |
| --- | --- | --- |
| ``depth`` | depth z, m | z_min or z_max |
| ``surge`` | surge u, m/s | u_max |
| ``sway`` | sway v, m/s | v_min or v_max |
| ``pitch`` | abs(pitch), rad | theta_max |
| ``yaw_rate`` | abs(yaw rate), rad/s | the yaw-rate limit |
| ``current`` | current speed where it beats the vehicle, m/s | the vehicle's speed |
| ``land`` | samples on land or outside the bounds | 0 |
| ``obstacle`` | distance to the obstacle's centre, m | its radius plus half the longest step |

``at_m`` is the sample (or the piece's midpoint). Entries are listed for limits that are broken
(``broken`` true) or binding (within :data:`ACTIVE` of the bound, ``broken`` false).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.kinematics import along_path, midpoint_times_s
from auv_mission.services.path_planner.cost import TERMS, PathEvaluator

ACTIVE = 0.01
"""A limit binds where the path comes within this share of it (obstacles: of the radius)."""


@dataclass(frozen=True)
class LimitCheck:
    """The check of one sampled path: ``feasible`` and the binding or broken limits."""

    feasible: bool
    violations: dict[str, float]
    binding: list[dict[str, Any]] = field(default_factory=list)


def _entry(limit: str, at: NDArray[np.float64], value: float, bound: float, broken: bool) -> dict[str, Any]:
    return {
        "limit": limit,
        "at_m": [round(float(v), 3) for v in at],
        "value": float(value),
        "bound": float(bound),
        "broken": bool(broken),
    }


def check(points: NDArray[np.float64], evaluator: PathEvaluator) -> LimitCheck:
    """Check the path ``points`` ``(M, 3)`` exactly as eq. 14 judges it (module docstring)."""
    p, lim = evaluator.problem, evaluator.problem.limits
    costs = evaluator.evaluate(points[np.newaxis])
    terms = {name: float(v) for name, v in zip(TERMS, costs.violations[0], strict=True)}
    broken = {name for name, v in terms.items() if v > 0.0}
    out: list[dict[str, Any]] = []
    k = along_path(points, p.currents, p.speed_mps, p.depart_s)
    mid = 0.5 * (points[1:] + points[:-1])
    ok = k.feasible[0]

    def worst(
        limit: str, excess: NDArray[np.float64], values: NDArray[np.float64], bounds: Any, at: Any
    ) -> None:
        """``excess``: value over the bound per sample (negative inside), scaled to the bound."""
        if len(excess) == 0:
            return
        i = int(np.argmax(excess))
        if limit in broken or excess[i] > -ACTIVE:
            bound = bounds[i] if np.ndim(bounds) else bounds
            out.append(_entry(limit, at[i], values[i], bound, limit in broken))

    z = points[:, 2]
    deepest = p.deepest_m(points[:, 0], points[:, 1])  # the depth limit, or the seabed's
    depth_bound = np.where(deepest - z < z - lim.z_min_m, deepest, lim.z_min_m)
    span_z = max(lim.z_max_m - lim.z_min_m, 1e-9)
    worst("depth", np.maximum(z - deepest, lim.z_min_m - z) / span_z, z, depth_bound, points)
    surge, sway = k.surge_mps[0], k.sway_mps[0]
    worst("surge", np.where(ok, (surge - lim.u_max_mps) / lim.u_max_mps, -np.inf), surge, lim.u_max_mps, mid)
    sway_bound = np.where(sway >= 0.0, lim.v_max_mps, lim.v_min_mps)
    sway_excess = np.where(sway >= 0.0, sway - lim.v_max_mps, lim.v_min_mps - sway)
    scale_v = max(lim.v_max_mps - lim.v_min_mps, 1e-9) / 2.0
    worst("sway", np.where(ok, sway_excess / scale_v, -np.inf), sway, sway_bound, mid)
    pitch = np.abs(k.pitch_rad[0])
    worst(
        "pitch",
        np.where(ok, (pitch - lim.theta_max_rad) / lim.theta_max_rad, -np.inf),
        pitch,
        lim.theta_max_rad,
        mid,
    )
    rate = np.abs(k.yaw_rate_rps[0])
    worst(
        "yaw_rate",
        (rate - lim.yaw_rate_max_rps) / lim.yaw_rate_max_rps,
        rate,
        lim.yaw_rate_max_rps,
        points[1:-1],
    )
    if "current" in broken:
        cu, cv = p.currents.velocity(mid[:, 0], mid[:, 1], midpoint_times_s(points, p.speed_mps, p.depart_s))
        speed = np.hypot(cu, cv)
        worst("current", np.where(ok, -np.inf, speed), speed, p.speed_mps, mid)
    if "land" in broken:
        on = evaluator.on_land(points[1:-1])
        i = int(np.argmax(on))
        out.append(_entry("land", points[1 + i], float(on.sum()), 0.0, True))
    if len(p.obstacle_radii_m):
        step = np.diff(points, axis=0)
        half = 0.5 * float(np.sqrt(np.einsum("md,md->m", step, step).max())) if len(step) else 0.0
        d = np.linalg.norm(points[:, None, :] - p.obstacle_centers_m[None], axis=2)  # (M, K)
        need = p.obstacle_radii_m + half
        excess = ((need - d) / p.obstacle_radii_m).max(axis=1)
        which = ((need - d) / p.obstacle_radii_m).argmax(axis=1)
        rows = np.arange(len(points))
        worst("obstacle", excess, d[rows, which], need[which], points)
    return LimitCheck(feasible=not broken, violations=terms, binding=out)
