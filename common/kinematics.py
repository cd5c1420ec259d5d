"""The vehicle along a path through the current (eq. 6, 7, 9-11), for whole populations of paths.

The vehicle holds its speed through the water, ``V``, and steers so that its ground track follows
the path. On a straight piece with unit tangent ``T`` (3-D, ``z`` down) in a horizontal current
``c``, its ground velocity is ``s T`` with ``|s T - c| = V``:

    s = c.T + sqrt((c.T)^2 - |c|^2 + V^2)

There is no such ``s > 0`` when the current across the path beats the vehicle (the square root's
argument is negative, or ``s <= 0``): that piece is infeasible. The vehicle points along its
water-relative velocity ``w = s T - c`` (no sideslip through the water), which gives its yaw
``psi`` and pitch ``theta`` (NED: yaw from north towards east, pitch positive nose up). With the
body axes of eq. 7's rotation, the ground velocity ``V x_b + c`` has the body components

    surge u = V + c.x_b,   sway v = c.y_b,   heave w = c.z_b

(the paper's eq. 10 adds vehicle and current velocity in the north-east frame; here the sum is
taken in the body axes, the same velocity in other components). In still water surge is
``V`` and sway 0; a current along the heading changes the surge, one across it is the sway.

Points are local metres (``x`` east, ``y`` north, ``z`` depth down); arrays of paths are
``(P, M, 3)``: ``P`` paths of ``M`` samples each, evaluated piece by piece at piece midpoints.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from auv_mission.common.currents import CurrentField


@dataclass(frozen=True)
class VehicleLimits:
    """The kinodynamic limits of section 3.3, the bounds of eq. 14, in SI units (angles in radians).

    Depth ``z`` within ``[z_min_m, z_max_m]`` (down positive), surge ``u <= u_max_mps``, sway
    ``v_min_mps <= v <= v_max_mps``, pitch ``|theta| <= theta_max_rad``, yaw rate
    ``|psi'| <= yaw_rate_max_rps``. The defaults are the paper's (section 3.3: 20 deg, 17 deg/s).
    """

    z_min_m: float = 0.0
    z_max_m: float = 100.0
    u_max_mps: float = 2.7
    v_min_mps: float = -0.5
    v_max_mps: float = 0.5
    theta_max_rad: float = math.radians(20.0)
    yaw_rate_max_rps: float = math.radians(17.0)

    def to_dict(self) -> dict[str, float]:
        """The path problem's ``limits`` object (docs/contracts.md)."""
        return {name: float(value) for name, value in asdict(self).items()}


@dataclass(frozen=True, eq=False)
class PathKinematics:
    """Per piece ``(P, M-1)``: ground speed, time, body velocities, attitude, feasibility.

    ``yaw_rate_rps`` is ``(P, M-2)``: the change of yaw between consecutive pieces over the time
    between their midpoints. ``time_s`` ``(P,)`` is the travel time (``inf`` if any piece is
    infeasible); ``length_m`` ``(P,)`` the 3-D length, ``piece_length_m`` ``(P, M-1)`` per piece.
    """

    ground_speed_mps: NDArray[np.float64]
    piece_time_s: NDArray[np.float64]
    surge_mps: NDArray[np.float64]
    sway_mps: NDArray[np.float64]
    heave_mps: NDArray[np.float64]
    yaw_rad: NDArray[np.float64]
    pitch_rad: NDArray[np.float64]
    yaw_rate_rps: NDArray[np.float64]
    feasible: NDArray[np.bool_]
    time_s: NDArray[np.float64]
    length_m: NDArray[np.float64]
    piece_length_m: NDArray[np.float64]


def ground_speed_mps(
    along_mps: NDArray[np.float64], current_sq: NDArray[np.float64], speed_mps: float
) -> NDArray[np.float64]:
    """``s = c.T + sqrt((c.T)^2 - |c|^2 + V^2)``; NaN where no positive ``s`` exists."""
    disc = along_mps * along_mps - current_sq + speed_mps * speed_mps
    root = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
    s = along_mps + root
    return np.where(s > 0.0, s, np.nan)


def midpoint_times_s(points_m: NDArray[np.float64], speed_mps: float, depart_s: float) -> NDArray[np.float64]:
    """When each piece's midpoint of the paths ``points_m (..., M, 3)`` is passed at the water
    speed alone, set off at ``depart_s``: the time a changing current is looked up at where
    the ground speed is not known (the path planner's limit report and its polish)."""
    length = np.linalg.norm(np.diff(points_m, axis=-2), axis=-1)
    return np.asarray(depart_s + (np.cumsum(length, axis=-1) - 0.5 * length) / speed_mps)


def current_along(
    field: CurrentField,
    mid_m: NDArray[np.float64],
    tangent: NDArray[np.float64],
    length_m: NDArray[np.float64],
    speed_mps: float,
    depart_s: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The current ``(P, M-1)`` at the midpoints ``mid_m (P, M-1, 3)`` of each path's pieces
    when the vehicle passes them. A steady field: where they are. A field that changes in time:
    first at the times the water speed alone would give, then again at the times the ground
    speed through that current gives (one correction: a piece takes seconds, a tide turns in
    hours, so the time left wrong is a second-order error)."""
    x, y = mid_m[..., 0], mid_m[..., 1]
    if field.steady:
        return field.velocity(x, y)
    piece_s = length_m / speed_mps
    for _ in range(2):
        at_s = depart_s + np.cumsum(piece_s, axis=-1) - 0.5 * piece_s
        cu, cv = field.velocity(x, y, at_s)
        along = cu * tangent[..., 0] + cv * tangent[..., 1]
        s = ground_speed_mps(along, cu * cu + cv * cv, speed_mps)
        piece_s = np.where(np.isfinite(s) & (s > 0.0), length_m / np.where(np.isfinite(s), s, 1.0), piece_s)
    return cu, cv


def along_path(
    points_m: ArrayLike, field: CurrentField, speed_mps: float, depart_s: float = 0.0
) -> PathKinematics:
    """The vehicle's motion along each path of ``points_m`` ``(P, M, 3)`` or ``(M, 3)``, set off
    at mission time ``depart_s``: a field that changes in time (issue 16) is taken at the time
    the vehicle passes each piece (:func:`current_along`)."""
    if speed_mps <= 0.0 or not np.isfinite(speed_mps):
        raise ValueError(f"speed_mps = {speed_mps}: must be a finite number > 0")
    points = np.asarray(points_m, dtype=float)
    if points.ndim == 2:
        points = points[np.newaxis]
    piece = np.diff(points, axis=1)  # (P, M-1, 3)
    length = np.sqrt(np.einsum("pmd,pmd->pm", piece, piece))
    safe = np.where(length > 0.0, length, 1.0)
    tangent = piece / safe[..., np.newaxis]
    mid = 0.5 * (points[:, 1:] + points[:, :-1])
    cu, cv = current_along(field, mid, tangent, length, speed_mps, depart_s)  # east, north
    along = cu * tangent[..., 0] + cv * tangent[..., 1]
    s = ground_speed_mps(along, cu * cu + cv * cv, speed_mps)
    feasible = np.isfinite(s) | (length == 0.0)
    s_or_v = np.where(np.isfinite(s), s, speed_mps)
    # Water-relative velocity w = s T - c (x east, y north, z down).
    wx = s_or_v * tangent[..., 0] - cu
    wy = s_or_v * tangent[..., 1] - cv
    wz = s_or_v * tangent[..., 2]
    yaw = np.arctan2(wx, wy)  # from north towards east
    pitch = -np.arcsin(np.clip(wz / speed_mps, -1.0, 1.0))  # nose up positive, z is down
    # Body axes of eq. 7 in (east, north, down) components.
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    surge = speed_mps + cu * sy * cp + cv * cy * cp
    sway = cu * cy - cv * sy
    heave = cu * sy * sp + cv * cy * sp
    piece_time = np.where(length > 0.0, length / np.where(np.isfinite(s), s, np.nan), 0.0)
    piece_time = np.where(feasible, piece_time, np.inf)
    turn = (np.diff(yaw, axis=1) + np.pi) % (2.0 * np.pi) - np.pi  # wrapped to [-pi, pi)
    between = 0.5 * (piece_time[:, 1:] + piece_time[:, :-1])
    with np.errstate(invalid="ignore", divide="ignore"):
        yaw_rate = np.where(between > 0.0, turn / between, 0.0)
    yaw_rate = np.where(np.isfinite(yaw_rate), yaw_rate, 0.0)
    return PathKinematics(
        ground_speed_mps=np.where(feasible, s_or_v, np.nan),
        piece_time_s=piece_time,
        surge_mps=surge,
        sway_mps=sway,
        heave_mps=heave,
        yaw_rad=yaw,
        pitch_rad=pitch,
        yaw_rate_rps=yaw_rate,
        feasible=feasible,
        time_s=piece_time.sum(axis=1),
        length_m=length.sum(axis=1),
        piece_length_m=length,
    )
