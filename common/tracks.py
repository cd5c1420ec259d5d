"""What the vehicle knows of the obstacles: sonar contacts and the tracks built from them.

A :class:`Contacts` is one sonar ping (the world service makes them from the true obstacles, see
``services/world/obstacles.py``); :class:`ObstacleTracks` is the vehicle's running estimate per
obstacle, its mean and an uncertainty radius that grows with the time since it was last seen
(section 2: the uncertainty "grows by time in a circular format"). Planners avoid
``radius + uncertainty``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.scenario import SonarConfig


@dataclass(frozen=True, eq=False)
class Contacts:
    """One sonar ping: ``ids (M,)``, noisy ``centers_m (M, 3)`` and ``radii_m (M,)`` at ``time_s``."""

    time_s: float
    ids: NDArray[np.int64]
    centers_m: NDArray[np.float64]
    radii_m: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class ObstacleTracks:
    """The vehicle's knowledge of the obstacles, one row per obstacle ever seen.

    ``sums_m (T, 4)`` holds the sums of the contacts' centre (x, y, z) and radius, ``counts (T,)``
    their number, ``last_seen_s (T,)`` the time of the latest.
    """

    ids: NDArray[np.int64]
    sums_m: NDArray[np.float64]
    counts: NDArray[np.int64]
    last_seen_s: NDArray[np.float64]

    @classmethod
    def empty(cls) -> ObstacleTracks:
        return cls(np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0, np.int64), np.zeros(0))

    @property
    def centers_m(self) -> NDArray[np.float64]:
        return self.sums_m[:, :3] / self.counts[:, np.newaxis]

    @property
    def radii_m(self) -> NDArray[np.float64]:
        return self.sums_m[:, 3] / self.counts

    def update(self, contacts: Contacts) -> ObstacleTracks:
        """The tracks with one more ping folded in (a new row for a first-seen obstacle)."""
        ids = np.union1d(self.ids, contacts.ids).astype(np.int64)
        sums = np.zeros((len(ids), 4))
        counts = np.zeros(len(ids), np.int64)
        last = np.full(len(ids), -np.inf)
        old = np.searchsorted(ids, self.ids)
        sums[old], counts[old], last[old] = self.sums_m, self.counts, self.last_seen_s
        new = np.searchsorted(ids, contacts.ids)
        sums[new] += np.column_stack([contacts.centers_m, contacts.radii_m])
        counts[new] += 1
        last[new] = contacts.time_s
        return ObstacleTracks(ids, sums, counts, last)

    def uncertainty_m(self, time_s: float, cfg: SonarConfig) -> NDArray[np.float64]:
        """The uncertainty radius of each track at ``time_s`` (module docstring)."""
        fresh = cfg.sigmas * cfg.position_sigma_m / np.sqrt(self.counts)
        return fresh + cfg.uncertainty_growth_mps * np.maximum(time_s - self.last_seen_s, 0.0)

    def avoid_radii_m(self, time_s: float, cfg: SonarConfig) -> NDArray[np.float64]:
        """Radius plus uncertainty: what a planner must keep out of."""
        return self.radii_m + self.uncertainty_m(time_s, cfg)
