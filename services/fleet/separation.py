"""Separation between a fleet's vehicles, measured on their flown tracks (issue 15), pure.

Two vehicles lose separation when, at the same mission time, they are closer than
``separation_m`` (3-D distance). Each track is the vehicle's positions at its own times, held
between samples (a vehicle waiting at a waypoint stays there) and absent before its first sample
and after its last (not yet launched, or recovered at its goal). Positions within ``exempt_m`` of
an exempt point (a shared start or goal: the launch and recovery area) are not counted.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Track:
    """A vehicle's positions ``(T, 3)`` at increasing mission times ``(T,)``."""

    times_s: NDArray[np.float64]
    positions_m: NDArray[np.float64]

    def at(self, times_s: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Positions at ``times_s`` (the last sample at or before each, held), and where the
        vehicle is in the water (from its first sample to its last)."""
        i = np.clip(np.searchsorted(self.times_s, times_s, side="right") - 1, 0, len(self.times_s) - 1)
        present = (times_s >= self.times_s[0]) & (times_s <= self.times_s[-1])
        return self.positions_m[i], present


@dataclass(frozen=True)
class Separation:
    """The least distance between two vehicles present at the same time (``inf``: never two at
    once), and the losses: ``(time_s, vehicle_a, vehicle_b, distance_m)`` at each sample time
    where a pair is closer than the separation."""

    min_m: float
    losses: list[tuple[float, str, str, float]]


def separation(
    tracks: dict[str, Track],
    separation_m: float,
    period_s: float = 1.0,
    exempt_points_m: NDArray[np.float64] | None = None,
    exempt_m: float = 0.0,
) -> Separation:
    """Every pair of ``tracks`` compared every ``period_s`` over the mission (module docstring)."""
    if len(tracks) < 2:
        return Separation(float("inf"), [])
    start = min(float(t.times_s[0]) for t in tracks.values())
    end = max(float(t.times_s[-1]) for t in tracks.values())
    grid = np.arange(start, end + period_s, period_s)
    exempt = (
        np.zeros((0, 3))
        if exempt_points_m is None
        else np.asarray(exempt_points_m, dtype=float).reshape(-1, 3)
    )
    states = {}
    for name, track in tracks.items():
        where, present = track.at(grid)
        if len(exempt) and exempt_m > 0.0:
            near = np.linalg.norm(where[:, None, :] - exempt[None], axis=2).min(axis=1) < exempt_m
            present &= ~near
        states[name] = (where, present)
    least, losses = float("inf"), []
    for a, b in itertools.combinations(sorted(states), 2):
        (pa, ina), (pb, inb) = states[a], states[b]
        both = ina & inb
        if not both.any():
            continue
        d = np.linalg.norm(pa - pb, axis=1)
        least = min(least, float(d[both].min()))
        for k in np.flatnonzero(both & (d < separation_m)):
            losses.append((float(grid[k]), a, b, float(d[k])))
    return Separation(least, sorted(losses))


def measured(
    logs: dict[str, list[tuple[float, list[float]]]],
    separation_m: float,
    period_s: float,
    exempt_points_m: NDArray[np.float64] | None = None,
) -> dict[str, object]:
    """``summary.json``'s ``separation`` from each vehicle's states ``(time_s, position_m)``:
    :func:`separation` with the area within ``separation_m`` of the exempt points (default: where
    each track begins and ends, the launch and recovery) left out."""
    tracks = {
        name: Track(np.array([t for t, _ in log]), np.array([p for _, p in log]))
        for name, log in logs.items()
        if log
    }
    if exempt_points_m is None:
        exempt_points_m = np.array([t.positions_m[i] for t in tracks.values() for i in (0, -1)]).reshape(
            -1, 3
        )
    apart = separation(tracks, separation_m, period_s, exempt_points_m, separation_m)
    return {
        "separation_m": separation_m,
        "min_m": apart.min_m if np.isfinite(apart.min_m) else None,
        "losses": len(apart.losses),
        "first_losses": [list(loss) for loss in apart.losses[:10]],
    }
