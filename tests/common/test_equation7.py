"""Eq. 7: the body-axis rotation and the body velocities of ``common/kinematics.py: along_path``.

The paper's rotation from the body frame {b} to NED {n} (roll zero), columns the body axes in
(north, east, down):

    R = [[cos psi cos theta, -sin psi, cos psi sin theta],
         [sin psi cos theta,  cos psi, sin psi sin theta],
         [-sin theta,         0,       cos theta        ]]

Each case builds the vehicle's attitude (yaw ``psi`` from north towards east, pitch ``theta``
nose up) and a horizontal uniform current ``c`` by hand, lays a straight path along the ground
velocity ``V x_b + c`` the vehicle would fly with that attitude, and checks what ``along_path``
recovers: yaw, pitch, ground speed, and ``(u, v, w) = R^T (V x_b + c)``, with
``[X', Y', Z'] = R [u, v, w]`` (eq. 7 itself). The expected values never come from the module
under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from auv_mission.common.currents import LambField
from auv_mission.common.kinematics import PathKinematics, along_path

SPEED = 2.0


def rotation_ned(yaw_rad: float, pitch_rad: float) -> NDArray[np.float64]:
    """Eq. 7's ``R`` (body to NED, roll zero), typed in as printed."""
    cy, sy, cp, sp = math.cos(yaw_rad), math.sin(yaw_rad), math.cos(pitch_rad), math.sin(pitch_rad)
    return np.array(
        [
            [cy * cp, -sy, cy * sp],
            [sy * cp, cy, sy * sp],
            [-sp, 0.0, cp],
        ]
    )


def ned_to_end(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """(north, east, down) to the project's (east, north, down)."""
    return np.array([v[1], v[0], v[2]])


def fly(
    yaw_deg: float, pitch_deg: float, current_en: tuple[float, float], samples: int = 6
) -> tuple[PathKinematics, NDArray[np.float64], NDArray[np.float64]]:
    """``along_path`` on the straight path the vehicle flies with this attitude in this current.

    Returns the kinematics, ``R`` and the ground velocity in NED.
    """
    r = rotation_ned(math.radians(yaw_deg), math.radians(pitch_deg))
    current_ned = np.array([current_en[1], current_en[0], 0.0])
    ground_ned = SPEED * r[:, 0] + current_ned  # V x_b + c
    step = ned_to_end(ground_ned) * 100.0  # 100 s of flight per piece
    start = np.array([5000.0, 5000.0, 500.0])
    points = start + np.arange(samples)[:, None] * step
    field = LambField(np.zeros((0, 2)), np.zeros(0), np.zeros(0), uniform_mps=current_en)
    return along_path(points, field, SPEED), r, ground_ned


def assert_pieces(values: NDArray[np.float64], expected: float, atol: float = 1e-12) -> None:
    np.testing.assert_allclose(values, expected, rtol=0.0, atol=atol)


def assert_yaw(values: NDArray[np.float64], expected_rad: float) -> None:
    """Yaw equal up to whole turns (``atan2`` may give -pi for +pi)."""
    difference = np.angle(np.exp(1j * (values - expected_rad)))
    np.testing.assert_allclose(difference, 0.0, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("yaw_deg", "pitch_deg"), [(0.0, 0.0), (90.0, 0.0), (-135.0, 0.0), (40.0, 15.0), (200.0, -10.0)]
)
def test_still_water_is_pure_surge_at_the_water_speed(yaw_deg: float, pitch_deg: float) -> None:
    k, _, _ = fly(yaw_deg, pitch_deg, (0.0, 0.0))
    assert_pieces(k.surge_mps, SPEED)
    assert_pieces(k.sway_mps, 0.0)
    assert_pieces(k.heave_mps, 0.0)
    assert_yaw(k.yaw_rad, math.radians(yaw_deg))
    assert_pieces(k.pitch_rad, math.radians(pitch_deg))
    assert_pieces(k.ground_speed_mps, SPEED)


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 90.0, 135.0, -100.0])
@pytest.mark.parametrize("pitch_deg", [0.0, 12.0, -15.0])
@pytest.mark.parametrize("across_mps", [0.8, -0.6])
def test_a_current_exactly_across_the_heading_is_pure_sway(
    yaw_deg: float, pitch_deg: float, across_mps: float
) -> None:
    """A horizontal current along the body y axis (starboard, ``(-sin psi, cos psi)`` north-east)."""
    psi = math.radians(yaw_deg)
    current = (across_mps * math.cos(psi), -across_mps * math.sin(psi))  # east, north
    k, _, _ = fly(yaw_deg, pitch_deg, current)
    assert_pieces(k.surge_mps, SPEED)
    assert_pieces(k.sway_mps, across_mps)
    assert_pieces(k.heave_mps, 0.0)
    assert_yaw(k.yaw_rad, psi)
    assert_pieces(k.pitch_rad, math.radians(pitch_deg))
    # The ground speed is |V x_b + c| = sqrt(V^2 + c^2): the two are perpendicular.
    assert_pieces(k.ground_speed_mps, math.hypot(SPEED, across_mps))


@pytest.mark.parametrize("yaw_deg", [0.0, 45.0, 135.0, -100.0, 180.0])
@pytest.mark.parametrize("along_mps", [0.6, -0.9])
def test_a_current_along_the_heading_changes_only_the_surge(yaw_deg: float, along_mps: float) -> None:
    psi = math.radians(yaw_deg)
    current = (along_mps * math.sin(psi), along_mps * math.cos(psi))  # east, north
    k, _, _ = fly(yaw_deg, 0.0, current)
    assert_pieces(k.surge_mps, SPEED + along_mps)
    assert_pieces(k.sway_mps, 0.0)
    assert_pieces(k.heave_mps, 0.0)
    assert_yaw(k.yaw_rad, psi)
    assert_pieces(k.pitch_rad, 0.0)
    assert_pieces(k.ground_speed_mps, SPEED + along_mps)
    assert k.time_s[0] == pytest.approx(float(k.length_m[0]) / (SPEED + along_mps), rel=1e-12)


@pytest.mark.parametrize("pitch_deg", [12.0, -15.0])
def test_a_horizontal_current_along_a_pitched_heading_splits_into_surge_and_heave(pitch_deg: float) -> None:
    """Body x is tilted by theta: a current along the heading's horizontal direction gives
    ``u = V + c cos theta``, ``w = c sin theta`` and no sway."""
    psi, theta, c = math.radians(60.0), math.radians(pitch_deg), 0.7
    k, _, _ = fly(60.0, pitch_deg, (c * math.sin(psi), c * math.cos(psi)))
    assert_pieces(k.surge_mps, SPEED + c * math.cos(theta))
    assert_pieces(k.sway_mps, 0.0)
    assert_pieces(k.heave_mps, c * math.sin(theta))
    assert_pieces(k.pitch_rad, theta)


GENERAL = [
    (0.0, 0.0, (0.3, -0.5)),
    (30.0, 0.0, (-0.7, 0.2)),
    (135.0, 10.0, (0.4, 0.4)),
    (-100.0, 12.0, (0.3, -0.5)),
    (250.0, -18.0, (-0.9, -0.3)),
    (10.0, -5.0, (1.1, 0.6)),
]


@pytest.mark.parametrize(("yaw_deg", "pitch_deg", "current"), GENERAL)
def test_body_velocities_are_the_transposed_rotation_of_the_ground_velocity(
    yaw_deg: float, pitch_deg: float, current: tuple[float, float]
) -> None:
    k, r, ground_ned = fly(yaw_deg, pitch_deg, current)
    body = r.T @ ground_ned  # (u, v, w) = R^T [X', Y', Z']
    assert_pieces(k.surge_mps, float(body[0]))
    assert_pieces(k.sway_mps, float(body[1]))
    assert_pieces(k.heave_mps, float(body[2]))
    assert_yaw(k.yaw_rad, math.radians(yaw_deg))
    assert_pieces(k.pitch_rad, math.radians(pitch_deg))
    assert_pieces(k.ground_speed_mps, float(np.linalg.norm(ground_ned)))
    # Eq. 7 as printed: R times the body velocities the function returns is the ground velocity,
    # the path's direction times the ground speed.
    for i in range(k.surge_mps.shape[1]):
        uvw = np.array([k.surge_mps[0, i], k.sway_mps[0, i], k.heave_mps[0, i]])
        np.testing.assert_allclose(r @ uvw, ground_ned, rtol=0.0, atol=1e-12)
    # Surge and sway lie in the body x-y plane, so they carry the horizontal part of the current
    # in the body frame: at zero pitch |(u - V, v)| is |c| and w is 0.
    if pitch_deg == 0.0:
        assert_pieces(np.hypot(k.surge_mps - SPEED, k.sway_mps), math.hypot(*current))
        assert_pieces(k.heave_mps, 0.0)


def test_the_body_axes_of_eq_7_are_orthonormal_and_right_handed() -> None:
    """The hand-built rotation itself (a guard on the test's own reference)."""
    for yaw_deg, pitch_deg, _ in GENERAL:
        r = rotation_ned(math.radians(yaw_deg), math.radians(pitch_deg))
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-15)
        assert float(np.linalg.det(r)) == pytest.approx(1.0, abs=1e-15)
    # Yaw 90 deg, level: the nose points east, starboard south, the belly down.
    r = rotation_ned(math.radians(90.0), 0.0)
    np.testing.assert_allclose(ned_to_end(r[:, 0]), [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(ned_to_end(r[:, 1]), [0.0, -1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(ned_to_end(r[:, 2]), [0.0, 0.0, 1.0], atol=1e-15)
