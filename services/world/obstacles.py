"""Uncertain obstacles (section 2) and the sonar that sees them.

The world holds the *true* obstacles: spheres with a centre, a radius and the time they appear
(0 for those there from the start; later for the paper's sudden changes). The vehicle knows only
what the sonar reported:

- :func:`sonar_contacts`: every present obstacle whose surface is within the sonar range of the
  vehicle gives a contact with its centre and radius blurred by Gaussian noise. Data association
  is taken as solved: a contact carries the id of the obstacle it came from.
- :class:`auv_mission.common.tracks.ObstacleTracks` (the vehicle's knowledge, so in ``common``): the running
  estimate per obstacle and its uncertainty radius, which planners avoid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auv_mission.common.scenario import ObstaclesConfig, SonarConfig
from auv_mission.common.tracks import Contacts, ObstacleTracks
from auv_mission.common.validation import InputError
from auv_mission.services.world.seamap import SeaMap


@dataclass(frozen=True, eq=False)
class Obstacles:
    """``centers_m (K, 3)``, ``radii_m (K,)``, ``appear_time_s (K,)``; obstacle ids are row indices."""

    centers_m: NDArray[np.float64]
    radii_m: NDArray[np.float64]
    appear_time_s: NDArray[np.float64]

    @classmethod
    def none(cls) -> Obstacles:
        return cls(np.zeros((0, 3)), np.zeros(0), np.zeros(0))

    @property
    def count(self) -> int:
        return len(self.radii_m)

    def present(self, time_s: float) -> NDArray[np.bool_]:
        """Which obstacles exist at ``time_s``."""
        return np.asarray(self.appear_time_s <= time_s, dtype=bool)

    def inside(self, points_m: ArrayLike, time_s: float, margin_m: float = 0.0) -> NDArray[np.bool_]:
        """Whether each of the ``(N, 3)`` points is inside a present obstacle grown by ``margin_m``."""
        points = np.asarray(points_m, dtype=float).reshape(-1, 3)
        here = self.present(time_s)
        if not here.any():
            return np.zeros(len(points), dtype=bool)
        d = np.linalg.norm(points[:, np.newaxis, :] - self.centers_m[here][np.newaxis], axis=2)
        return np.asarray(np.any(d < self.radii_m[here] + margin_m, axis=1), dtype=bool)


def sonar_contacts(
    obstacles: Obstacles,
    vehicle_m: ArrayLike,
    time_s: float,
    cfg: SonarConfig,
    rng: np.random.Generator,
) -> Contacts:
    """What the sonar sees from ``vehicle_m (3,)`` at ``time_s`` (module docstring)."""
    position = np.asarray(vehicle_m, dtype=float).reshape(3)
    to_surface = np.linalg.norm(obstacles.centers_m - position, axis=1) - obstacles.radii_m
    seen = np.flatnonzero(obstacles.present(time_s) & (to_surface <= cfg.range_m))
    noise = rng.normal(0.0, cfg.position_sigma_m, (len(seen), 3))
    radii = obstacles.radii_m[seen] + rng.normal(0.0, cfg.radius_sigma_m, len(seen))
    return Contacts(
        time_s=time_s,
        ids=seen.astype(np.int64),
        centers_m=obstacles.centers_m[seen] + noise,
        radii_m=np.maximum(radii, 1.0),
    )


def random_obstacles(
    cfg: ObstaclesConfig,
    nodes_m: NDArray[np.float64],
    edges: NDArray[np.int64],
    seamap: SeaMap,
    rng: np.random.Generator,
    max_tries: int = 200,
) -> Obstacles:
    """The listed obstacles, or ``cfg.count`` random ones near the graph's edges (see config).

    Candidates are drawn in batches and kept when their centre is on navigable water and they
    stay ``cfg.clearance_m`` clear of every waypoint (horizontally); ``sudden`` of them get an
    appearance time. Fewer than ``count`` after ``max_tries`` batches is an error.
    """
    if cfg.obstacles:
        return Obstacles(
            np.array([o.center_m for o in cfg.obstacles], dtype=float),
            np.array([o.radius_m for o in cfg.obstacles], dtype=float),
            np.array([o.appear_time_s for o in cfg.obstacles], dtype=float),
        )
    if cfg.count == 0:
        return Obstacles.none()
    if len(edges) == 0:
        raise InputError("obstacles.count", cfg.count, "random obstacles need a graph with edges")
    kept_centers: list[NDArray[np.float64]] = []
    kept_radii: list[NDArray[np.float64]] = []
    batch = 4 * cfg.count
    for _ in range(max_tries):
        pick = edges[rng.integers(0, len(edges), batch)]
        a, b = nodes_m[pick[:, 0], :2], nodes_m[pick[:, 1], :2]
        along = rng.uniform(0.0, 1.0, (batch, 1))
        direction = b - a
        normal = np.column_stack([-direction[:, 1], direction[:, 0]])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-9)
        xy = a + along * direction + normal * rng.normal(0.0, cfg.lateral_sigma_m, (batch, 1))
        radii = rng.uniform(*cfg.radius_m, batch)
        depth = rng.uniform(*cfg.depth_m, batch)
        to_node = np.linalg.norm(xy[:, np.newaxis, :] - nodes_m[np.newaxis, :, :2], axis=2).min(axis=1)
        ok = seamap.is_navigable(xy[:, 0], xy[:, 1]) & (to_node >= radii + cfg.clearance_m)
        kept_centers.append(np.column_stack([xy, depth])[ok])
        kept_radii.append(radii[ok])
        if sum(len(r) for r in kept_radii) >= cfg.count:
            break
    centers = np.concatenate(kept_centers)[: cfg.count]
    radii = np.concatenate(kept_radii)[: cfg.count]
    if len(radii) < cfg.count:
        raise InputError(
            "obstacles.count",
            cfg.count,
            f"only {len(radii)} fit on water clear of the waypoints (clearance_m = {cfg.clearance_m:g})",
        )
    appear = np.zeros(cfg.count)
    sudden = rng.choice(cfg.count, size=cfg.sudden, replace=False)
    appear[sudden] = rng.uniform(*cfg.appear_time_s, cfg.sudden)
    return Obstacles(centers, radii, appear)


__all__ = ["Contacts", "ObstacleTracks", "Obstacles", "random_obstacles", "sonar_contacts"]
