"""The vehicle simulator: a planned path flown through the TRUE world (paper eq. 6-11).

The planners see the vehicle's estimate of the current and the obstacles it knows of; the
vehicle flies through the truth. :func:`fly` takes a polyline (any spacing: it is first densified
so that no step exceeds :data:`MAX_STEP_M`) and moves along it piece by piece as
:func:`auv_mission.common.kinematics.along_path` does (eq. 6, 7, 9-11): the vehicle holds its speed through
the water ``V`` and steers so that its ground track follows the piece, and on a piece with unit
tangent ``T`` in the true current ``c`` its ground speed is

    s = c.T + sqrt((c.T)^2 - |c|^2 + V^2)

Where no positive ``s`` exists the current beats the vehicle; such a piece is flown at
``0.1 * V`` (as ``services/path_planner/cost.py`` prices it) and counted in
``Flight.infeasible_pieces``. Body velocities (surge, sway: eq. 10), pitch and yaw (eq. 9) and the
yaw rate come from the same function, for the report of limits.

A piece is a collision when its end sample is not navigable (land, or outside the raster) or is
inside a true obstacle sphere that is present when the vehicle reaches that sample
(``appear_s <= t``). The flight stops at the first collision sample (it is the last one kept);
the start sample is where the vehicle already is and is not checked.

Everything is vectorised over the samples. Points are local metres (``x`` east, ``y`` north,
``z`` depth down), times mission seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auv_mission.common.currents import CurrentField
from auv_mission.common.kinematics import along_path

MAX_STEP_M = 10.0
"""The longest step (m) between two samples the simulator flies; coarser input is densified."""

INFEASIBLE_SPEED_FACTOR = 0.1
"""A piece the current makes impossible is flown at this fraction of the water speed."""

OUTCOMES = ("arrived", "land", "obstacle")


@dataclass(frozen=True, eq=False)
class Terrain:
    """The truth the simulator flies through (what the world service's truth query returns).

    ``navigable`` ``(rows, cols)``: row 0 at the south, col 0 at the west; cell ``(r, c)`` covers
    ``x in [c*cell_m, (c+1)*cell_m)`` and ``y in [r*cell_m, (r+1)*cell_m)``; outside the raster is
    not navigable. Obstacles are spheres: ``obstacle_centers_m (K, 3)``, ``obstacle_radii_m (K,)``,
    each present from mission time ``obstacle_appear_s (K,)`` on (0: from the start).
    ``seabed_m`` (with ``map.bathymetry``): the seabed's depth per cell of ``navigable``; a point
    deeper than it has run aground, as on land.
    """

    currents: CurrentField
    navigable: NDArray[np.bool_]
    cell_m: float
    obstacle_centers_m: NDArray[np.float64]
    obstacle_radii_m: NDArray[np.float64]
    obstacle_appear_s: NDArray[np.float64]
    seabed_m: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        navigable = np.asarray(self.navigable, dtype=bool)
        if navigable.ndim != 2:
            raise ValueError(f"navigable must be a (rows, cols) raster, got shape {navigable.shape}")
        if not (np.isfinite(self.cell_m) and self.cell_m > 0.0):
            raise ValueError(f"cell_m = {self.cell_m}: must be a finite number > 0")
        centers = np.asarray(self.obstacle_centers_m, dtype=float).reshape(-1, 3)
        radii = np.asarray(self.obstacle_radii_m, dtype=float).reshape(-1)
        appear = np.asarray(self.obstacle_appear_s, dtype=float).reshape(-1)
        if not len(centers) == len(radii) == len(appear):
            raise ValueError(
                f"obstacle arrays differ in length: {len(centers)} centres, "
                f"{len(radii)} radii, {len(appear)} appear times"
            )
        object.__setattr__(self, "navigable", navigable)
        object.__setattr__(self, "cell_m", float(self.cell_m))
        object.__setattr__(self, "obstacle_centers_m", centers)
        object.__setattr__(self, "obstacle_radii_m", radii)
        object.__setattr__(self, "obstacle_appear_s", appear)

    def is_navigable(self, points_m: ArrayLike) -> NDArray[np.bool_]:
        """Whether each of the ``(N, >=2)`` points is on a navigable cell (False outside the raster)."""
        points = np.asarray(points_m, dtype=float)
        points = points.reshape(-1, points.shape[-1])
        rows, cols = self.navigable.shape
        col = np.floor(points[:, 0] / self.cell_m)
        row = np.floor(points[:, 1] / self.cell_m)
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows) & np.isfinite(col + row)
        r = np.where(inside, row, 0).astype(np.intp)
        c = np.where(inside, col, 0).astype(np.intp)
        return np.asarray(inside & self.navigable[r, c], dtype=bool)

    def aground(self, points_m: ArrayLike) -> NDArray[np.bool_]:
        """Whether each of the ``(N, 3)`` points lies below the seabed (never without one)."""
        points = np.asarray(points_m, dtype=float).reshape(-1, 3)
        if self.seabed_m is None:
            return np.zeros(len(points), dtype=bool)
        rows, cols = self.seabed_m.shape
        col = np.clip(np.floor(points[:, 0] / self.cell_m), 0, cols - 1).astype(np.intp)
        row = np.clip(np.floor(points[:, 1] / self.cell_m), 0, rows - 1).astype(np.intp)
        return np.asarray(points[:, 2] > self.seabed_m[row, col], dtype=bool)

    def obstacle_hit(self, points_m: ArrayLike, times_s: ArrayLike) -> NDArray[np.intp]:
        """Per point ``(N, 3)`` at mission time ``times_s (N,)``: the first obstacle it is inside, or -1.

        An obstacle counts only if present at that time (``appear_s <= t``); inside is strictly
        less than the radius from the centre.
        """
        points = np.asarray(points_m, dtype=float).reshape(-1, 3)
        times = np.broadcast_to(np.asarray(times_s, dtype=float), (len(points),))
        if not len(self.obstacle_radii_m) or not len(points):
            return np.full(len(points), -1, dtype=np.intp)
        offset = points[:, np.newaxis, :] - self.obstacle_centers_m[np.newaxis]  # (N, K, 3)
        dist2 = np.einsum("nkd,nkd->nk", offset, offset)
        inside = dist2 < self.obstacle_radii_m[np.newaxis] ** 2
        present = self.obstacle_appear_s[np.newaxis] <= times[:, np.newaxis]
        hit = inside & present
        return np.where(hit.any(axis=1), np.argmax(hit, axis=1), -1).astype(np.intp)


@dataclass(frozen=True, eq=False)
class Flight:
    """What the vehicle actually flew.

    ``points_m (N, 3)`` are the samples flown (all of them, or up to and including the collision
    sample) and ``times_s (N,)`` the mission time at each (``times_s[0]`` is the start time).
    ``outcome`` is ``"arrived"``, ``"land"`` or ``"obstacle"``; ``obstacle_index`` is the row of
    the obstacle hit (``None`` unless ``outcome == "obstacle"``). The limits are over the pieces
    flown: largest ``|sway|`` and surge (m/s; feasible pieces only), ``|pitch|`` (radians;
    feasible pieces only), ``|yaw rate|`` (rad/s) and the depth range (m) of the samples.
    """

    points_m: NDArray[np.float64]
    times_s: NDArray[np.float64]
    outcome: str
    infeasible_pieces: int
    max_sway_mps: float
    max_surge_mps: float
    max_pitch_rad: float
    max_yaw_rate_rps: float
    depth_range_m: tuple[float, float]
    obstacle_index: int | None = None

    @property
    def start_time_s(self) -> float:
        return float(self.times_s[0])

    @property
    def end_time_s(self) -> float:
        return float(self.times_s[-1])

    @property
    def duration_s(self) -> float:
        return self.end_time_s - self.start_time_s

    @property
    def arrived(self) -> bool:
        return self.outcome == "arrived"

    @property
    def length_m(self) -> float:
        """The 3-D length of the track flown, m."""
        return float(np.linalg.norm(np.diff(self.points_m, axis=0), axis=1).sum())

    def to_dict(self) -> dict[str, object]:
        """JSON-friendly scalars of the flight (not the sample arrays)."""
        return {
            "outcome": self.outcome,
            "arrived": self.arrived,
            "obstacle_index": self.obstacle_index,
            "start_time_s": self.start_time_s,
            "end_time_s": self.end_time_s,
            "duration_s": self.duration_s,
            "samples": len(self.times_s),
            "length_m": self.length_m,
            "end_m": [float(v) for v in self.points_m[-1]],
            "infeasible_pieces": self.infeasible_pieces,
            "max_sway_mps": self.max_sway_mps,
            "max_surge_mps": self.max_surge_mps,
            "max_pitch_rad": self.max_pitch_rad,
            "max_yaw_rate_rps": self.max_yaw_rate_rps,
            "depth_range_m": [self.depth_range_m[0], self.depth_range_m[1]],
        }


def densify(points_m: ArrayLike, max_step_m: float = MAX_STEP_M) -> NDArray[np.float64]:
    """The polyline ``(M, 3)`` with each segment cut into equal steps of at most ``max_step_m``.

    The input vertices are kept exactly; repeated (zero-length) vertices are dropped.
    """
    points = np.asarray(points_m, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"points_m must be (M >= 1, 3), got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("points_m must be finite")
    if not (np.isfinite(max_step_m) and max_step_m > 0.0):
        raise ValueError(f"max_step_m = {max_step_m}: must be a finite number > 0")
    segment = np.diff(points, axis=0)  # (M-1, 3)
    length = np.linalg.norm(segment, axis=1)
    steps = np.ceil(length / max_step_m).astype(np.intp)  # 0 for a repeated vertex
    which = np.repeat(np.arange(len(segment)), steps)  # segment of each new sample
    first = np.cumsum(steps) - steps
    k = np.arange(len(which)) - first[which] + 1  # 1 .. steps within its segment
    fraction = k / np.maximum(steps[which], 1)
    inner = points[which] + fraction[:, np.newaxis] * segment[which]
    inner = np.where((k == steps[which])[:, np.newaxis], points[which + 1], inner)  # exact vertices
    return np.concatenate([points[:1], inner])


def fly(points_m: ArrayLike, terrain: Terrain, speed_mps: float, start_time_s: float) -> Flight:
    """Fly the polyline ``points_m (M, 3)`` through ``terrain`` at water speed ``speed_mps``.

    The path is densified to steps of at most :data:`MAX_STEP_M`, flown piece by piece in the
    true current (eq. 9-11 through :func:`auv_mission.common.kinematics.along_path`), starting at mission time
    ``start_time_s``, and cut at the first collision sample (module docstring).
    """
    if not np.isfinite(start_time_s):
        raise ValueError(f"start_time_s = {start_time_s}: must be finite")
    if not (np.isfinite(speed_mps) and speed_mps > 0.0):
        raise ValueError(f"speed_mps = {speed_mps}: must be a finite number > 0")
    points = densify(points_m)
    kin = along_path(points, terrain.currents, speed_mps, float(start_time_s))
    feasible = kin.feasible[0]
    piece_length_m = kin.piece_length_m[0]
    slow_s = piece_length_m / (INFEASIBLE_SPEED_FACTOR * speed_mps)
    piece_time_s = np.where(feasible, kin.piece_time_s[0], slow_s)
    times = float(start_time_s) + np.concatenate([[0.0], np.cumsum(piece_time_s)])

    land = ~terrain.is_navigable(points[1:]) | terrain.aground(points[1:])  # the shore or the seabed
    hit = terrain.obstacle_hit(points[1:], times[1:])
    collision = land | (hit >= 0)
    outcome = "arrived"
    obstacle_index: int | None = None
    last = len(points) - 1  # index of the last sample flown
    if collision.any():
        first = int(np.argmax(collision))
        last = first + 1
        if land[first]:
            outcome = "land"
        else:
            outcome = "obstacle"
            obstacle_index = int(hit[first])

    pieces = slice(0, last)
    flown_ok = feasible[pieces]

    def largest(values: NDArray[np.float64]) -> float:
        return float(np.max(values, initial=0.0))

    yaw_rate = kin.yaw_rate_rps[0, : max(last - 1, 0)]
    depth = points[: last + 1, 2]
    return Flight(
        points_m=points[: last + 1],
        times_s=times[: last + 1],
        outcome=outcome,
        infeasible_pieces=int(np.count_nonzero(~flown_ok)),
        max_sway_mps=largest(np.abs(kin.sway_mps[0, pieces][flown_ok])),
        max_surge_mps=largest(kin.surge_mps[0, pieces][flown_ok]),
        max_pitch_rad=largest(np.abs(kin.pitch_rad[0, pieces][flown_ok])),
        max_yaw_rate_rps=largest(np.abs(yaw_rate)),
        depth_range_m=(float(depth.min()), float(depth.max())),
        obstacle_index=obstacle_index,
    )


def positions_at(flight: Flight, times_s: ArrayLike) -> NDArray[np.float64]:
    """``(len, 3)``: the flown track linearly interpolated at mission times (clamped to its ends)."""
    t = np.atleast_1d(np.asarray(times_s, dtype=float)).reshape(-1)
    out = np.empty((len(t), 3))
    for axis in range(3):  # three coordinates, each vectorised over the times
        out[:, axis] = np.interp(t, flight.times_s, flight.points_m[:, axis])
    return out


def stopped_at(flight: Flight, time_s: float, position_m: NDArray[np.float64]) -> Flight:
    """``flight`` as flown until ``time_s``, where the vehicle stopped at ``position_m`` (an obstacle
    seen ahead: the rest of the edge is planned again); its limits are the whole flight's."""
    kept = flight.times_s <= time_s
    return Flight(
        np.vstack([flight.points_m[kept], position_m]),
        np.append(flight.times_s[kept], time_s),
        "arrived",
        flight.infeasible_pieces,
        flight.max_sway_mps,
        flight.max_surge_mps,
        flight.max_pitch_rad,
        flight.max_yaw_rate_rps,
        flight.depth_range_m,
    )


def merged(flights: list[Flight]) -> Flight:
    """One flight of consecutive pieces (an edge flown, stopped, re-planned and flown on)."""
    if len(flights) == 1:
        return flights[0]
    last = flights[-1]
    return Flight(
        np.vstack([f.points_m for f in flights]),
        np.concatenate([f.times_s for f in flights]),
        last.outcome,
        sum(f.infeasible_pieces for f in flights),
        max(f.max_sway_mps for f in flights),
        max(f.max_surge_mps for f in flights),
        max(f.max_pitch_rad for f in flights),
        max(f.max_yaw_rate_rps for f in flights),
        (min(f.depth_range_m[0] for f in flights), max(f.depth_range_m[1] for f in flights)),
        last.obstacle_index,
    )
