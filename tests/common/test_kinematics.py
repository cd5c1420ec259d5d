"""The vehicle along a path through the current (eq. 6-11)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auv_mission.common.currents import LambField
from auv_mission.common.kinematics import along_path

STILL = LambField(np.zeros((0, 2)), np.zeros(0), np.zeros(0))


def uniform(east: float, north: float) -> LambField:
    return LambField(np.zeros((0, 2)), np.zeros(0), np.zeros(0), uniform_mps=(east, north))


def line(
    start: tuple[float, float, float], goal: tuple[float, float, float], samples: int = 50
) -> np.ndarray:
    return np.linspace(start, goal, samples)


def test_still_water_gives_distance_over_speed() -> None:
    path = line((0.0, 0.0, 10.0), (3000.0, 4000.0, 10.0))
    k = along_path(path, STILL, 2.0)
    assert k.time_s[0] == pytest.approx(5000.0 / 2.0)
    assert k.length_m[0] == pytest.approx(5000.0)
    np.testing.assert_allclose(k.ground_speed_mps, 2.0)
    np.testing.assert_allclose(k.surge_mps, 2.0)
    np.testing.assert_allclose(k.sway_mps, 0.0, atol=1e-12)
    np.testing.assert_allclose(k.yaw_rad, np.arctan2(3000.0, 4000.0))  # from north towards east
    np.testing.assert_allclose(k.yaw_rate_rps, 0.0, atol=1e-12)
    assert k.feasible.all()


def test_following_and_opposing_current() -> None:
    east = line((0.0, 0.0, 0.0), (1000.0, 0.0, 0.0))
    west = line((1000.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    field = uniform(0.5, 0.0)
    assert along_path(east, field, 2.0).time_s[0] == pytest.approx(1000.0 / 2.5)
    assert along_path(west, field, 2.0).time_s[0] == pytest.approx(1000.0 / 1.5)
    np.testing.assert_allclose(along_path(east, field, 2.0).surge_mps, 2.5)


@settings(max_examples=50, deadline=None)
@given(
    heading=st.floats(0.0, 2 * np.pi),
    current_dir=st.floats(0.0, 2 * np.pi),
    current=st.floats(0.0, 1.9),
)
def test_uniform_current_matches_the_closed_form(heading: float, current_dir: float, current: float) -> None:
    """s = c.T + sqrt(V^2 - |c x T|^2), and the sway is the current across the heading."""
    v = 2.0
    tangent = np.array([np.cos(heading), np.sin(heading)])
    c = current * np.array([np.cos(current_dir), np.sin(current_dir)])
    path = line((0.0, 0.0, 5.0), (1000.0 * tangent[0], 1000.0 * tangent[1], 5.0), 5)
    k = along_path(path, uniform(float(c[0]), float(c[1])), v)
    along = float(c @ tangent)
    across = float(c[0] * tangent[1] - c[1] * tangent[0])
    expected = along + np.sqrt(v * v - across * across)
    assert k.feasible.all()
    np.testing.assert_allclose(k.ground_speed_mps, expected, rtol=1e-9)
    assert k.time_s[0] == pytest.approx(1000.0 / expected, rel=1e-9)
    # The vehicle's water velocity has magnitude V and points along its yaw.
    w = expected * tangent - c
    assert float(np.linalg.norm(w)) == pytest.approx(v, rel=1e-9)
    np.testing.assert_allclose(k.yaw_rad, np.arctan2(w[0], w[1]), atol=1e-9)
    # Ground velocity in body axes: |(surge, sway)| is the ground speed.
    np.testing.assert_allclose(np.hypot(k.surge_mps, k.sway_mps), expected, rtol=1e-9)


def test_cross_current_stronger_than_the_vehicle_is_infeasible() -> None:
    path = line((0.0, 0.0, 0.0), (1000.0, 0.0, 0.0))
    k = along_path(path, uniform(0.0, 2.5), 2.0)
    assert not k.feasible.any()
    assert np.isinf(k.time_s[0])
    # A following current faster than the vehicle is fine; a head current that strong is not.
    assert along_path(path, uniform(2.5, 0.0), 2.0).feasible.all()
    assert not along_path(path, uniform(-2.5, 0.0), 2.0).feasible.any()


def test_pitch_of_a_descent_in_still_water() -> None:
    path = line((0.0, 0.0, 0.0), (1000.0, 0.0, 100.0))  # going down 100 m over 1 km
    k = along_path(path, STILL, 2.0)
    np.testing.assert_allclose(k.pitch_rad, -np.arctan2(100.0, 1000.0))
    np.testing.assert_allclose(k.heave_mps, 0.0, atol=1e-12)
    assert k.time_s[0] == pytest.approx(np.hypot(1000.0, 100.0) / 2.0)


def test_yaw_rate_on_a_circle() -> None:
    radius, v = 500.0, 2.0
    angles = np.linspace(0.0, np.pi, 721)
    path = np.column_stack([radius * np.cos(angles), radius * np.sin(angles), np.zeros_like(angles)])
    k = along_path(path, STILL, v)
    np.testing.assert_allclose(np.abs(k.yaw_rate_rps), v / radius, rtol=1e-3)


def test_population_shape_and_rejects_bad_speed() -> None:
    paths = np.stack([line((0.0, 0.0, 0.0), (100.0 * (i + 1), 0.0, 0.0), 11) for i in range(4)])
    k = along_path(paths, STILL, 1.0)
    assert k.piece_time_s.shape == (4, 10)
    assert k.yaw_rate_rps.shape == (4, 9)
    np.testing.assert_allclose(k.time_s, [100.0, 200.0, 300.0, 400.0])
    with pytest.raises(ValueError, match="speed_mps"):
        along_path(paths, STILL, 0.0)
