"""The vehicle simulator: a path flown through the true current, land and obstacles."""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import pytest
from numpy.typing import NDArray

from auv_mission.common.currents import LambField
from auv_mission.services.vehicle.flight import MAX_STEP_M, Flight, Terrain, densify, fly, positions_at

CELL_M = 100.0
SPEED = 2.0


def still(uniform_mps: tuple[float, float] = (0.0, 0.0)) -> LambField:
    return LambField(np.zeros((0, 2)), np.zeros(0), np.zeros(0), uniform_mps)


def terrain(
    currents: LambField | None = None,
    navigable: NDArray[np.bool_] | None = None,
    obstacles: Sequence[tuple[tuple[float, float, float], float, float]] = (),
) -> Terrain:
    """A 3 km x 3 km box of open water (30 x 30 cells of 100 m) unless told otherwise."""
    nav = np.ones((30, 30), dtype=bool) if navigable is None else navigable
    return Terrain(
        currents=still() if currents is None else currents,
        navigable=nav,
        cell_m=CELL_M,
        obstacle_centers_m=np.array([o[0] for o in obstacles], dtype=float).reshape(-1, 3),
        obstacle_radii_m=np.array([o[1] for o in obstacles], dtype=float),
        obstacle_appear_s=np.array([o[2] for o in obstacles], dtype=float),
    )


def steps_m(flight: Flight) -> NDArray[np.float64]:
    return np.asarray(np.linalg.norm(np.diff(flight.points_m, axis=0), axis=1), dtype=np.float64)


def test_still_water_time_is_length_over_speed() -> None:
    path = np.array([[150.0, 150.0, 5.0], [1150.0, 150.0, 5.0], [1150.0, 2150.0, 45.0]])
    flight = fly(path, terrain(), SPEED, 0.0)
    length = 1000.0 + float(np.hypot(2000.0, 40.0))
    assert flight.outcome == "arrived"
    assert flight.arrived
    assert flight.duration_s == pytest.approx(length / SPEED, rel=1e-12)
    assert flight.length_m == pytest.approx(length, rel=1e-12)
    np.testing.assert_array_equal(flight.points_m[0], path[0])
    np.testing.assert_array_equal(flight.points_m[-1], path[-1])
    assert flight.infeasible_pieces == 0
    assert flight.max_sway_mps == pytest.approx(0.0, abs=1e-12)
    assert flight.max_surge_mps == pytest.approx(SPEED)
    assert flight.max_pitch_rad == pytest.approx(np.arctan2(40.0, 2000.0))
    assert flight.depth_range_m == (5.0, 45.0)
    assert np.all(np.diff(flight.times_s) > 0.0)


@pytest.mark.parametrize("current", [(0.6, 0.0), (0.5, 0.8), (-0.9, 0.3), (0.0, -1.2)])
def test_uniform_current_gives_the_closed_form_ground_speed(current: tuple[float, float]) -> None:
    path = np.array([[200.0, 1500.0, 10.0], [2800.0, 1500.0, 10.0]])  # due east: T = (1, 0, 0)
    flight = fly(path, terrain(currents=still(current)), SPEED, 0.0)
    c = np.array(current)
    along = c[0]
    s = along + np.sqrt(along**2 - c @ c + SPEED**2)
    assert flight.outcome == "arrived"
    assert flight.duration_s == pytest.approx(2600.0 / s, rel=1e-12)
    # The body sway is the current across the heading; |sway| <= |c|.
    assert flight.max_sway_mps <= np.hypot(*current) + 1e-12
    if current[1] == 0.0:
        assert flight.max_sway_mps == pytest.approx(0.0, abs=1e-12)
        assert flight.duration_s == pytest.approx(2600.0 / (SPEED + current[0]), rel=1e-12)


def test_a_current_that_beats_the_vehicle_is_flown_at_a_tenth_of_the_speed() -> None:
    path = np.array([[200.0, 1500.0, 10.0], [1200.0, 1500.0, 10.0]])
    flight = fly(path, terrain(currents=still((0.0, 2.5))), SPEED, 0.0)
    assert flight.outcome == "arrived"
    assert flight.infeasible_pieces == len(flight.points_m) - 1 == 100
    assert flight.duration_s == pytest.approx(1000.0 / (0.1 * SPEED), rel=1e-12)


def test_a_land_cell_stops_the_flight_at_its_first_sample() -> None:
    nav = np.ones((30, 30), dtype=bool)
    nav[14:17, 12] = False  # a wall of land at x in [1200, 1300)
    path = np.array([[205.0, 1550.0, 10.0], [2805.0, 1550.0, 10.0]])
    flight = fly(path, terrain(navigable=nav), SPEED, 0.0)
    assert flight.outcome == "land"
    assert not flight.arrived
    x = flight.points_m[:, 0]
    assert 1200.0 <= x[-1] < 1200.0 + MAX_STEP_M  # the first sample on land is the last kept
    assert np.all(x[:-1] < 1200.0)
    assert flight.end_time_s == pytest.approx((x[-1] - 205.0) / SPEED, rel=1e-12)
    assert len(flight.times_s) == len(flight.points_m)


def test_leaving_the_raster_counts_as_land() -> None:
    path = np.array([[2900.0, 1500.0, 0.0], [3200.0, 1500.0, 0.0]])
    flight = fly(path, terrain(), SPEED, 0.0)
    assert flight.outcome == "land"
    assert 3000.0 <= flight.points_m[-1, 0] < 3000.0 + MAX_STEP_M


def test_an_obstacle_present_when_the_vehicle_gets_there_stops_it() -> None:
    path = np.array([[200.0, 1500.0, 20.0], [2800.0, 1500.0, 20.0]])
    obstacle = ((1500.0, 1500.0, 20.0), 100.0, 300.0)  # reached at ~ (1400 - 200) / 2 = 600 s
    flight = fly(path, terrain(obstacles=[obstacle]), SPEED, 0.0)
    assert flight.outcome == "obstacle"
    assert flight.obstacle_index == 0
    assert 1400.0 < flight.points_m[-1, 0] <= 1400.0 + MAX_STEP_M
    assert np.all(flight.points_m[:-1, 0] <= 1400.0)
    assert flight.to_dict()["outcome"] == "obstacle"


def test_an_obstacle_that_appears_after_the_vehicle_passed_does_not() -> None:
    path = np.array([[200.0, 1500.0, 20.0], [2800.0, 1500.0, 20.0]])
    obstacle = ((1500.0, 1500.0, 20.0), 100.0, 800.0)  # the vehicle is past it at ~ 700 s
    flight = fly(path, terrain(obstacles=[obstacle]), SPEED, 0.0)
    assert flight.outcome == "arrived"
    assert flight.obstacle_index is None
    # The same obstacle, the same path, starting later: now it is there.
    late = fly(path, terrain(obstacles=[obstacle]), SPEED, 500.0)
    assert late.outcome == "obstacle"


def test_an_obstacle_below_the_path_is_no_collision() -> None:
    path = np.array([[200.0, 1500.0, 5.0], [2800.0, 1500.0, 5.0]])
    flight = fly(path, terrain(obstacles=[((1500.0, 1500.0, 80.0), 50.0, 0.0)]), SPEED, 0.0)
    assert flight.arrived


def test_start_time_offsets_every_time() -> None:
    path = np.array([[200.0, 200.0, 0.0], [900.0, 1300.0, 30.0], [2000.0, 1400.0, 10.0]])
    t = terrain(currents=LambField(np.array([[1000.0, 1000.0]]), np.array([600.0]), np.array([2000.0])))
    first = fly(path, t, SPEED, 0.0)
    later = fly(path, t, SPEED, 1234.5)
    assert later.times_s[0] == 1234.5
    assert later.start_time_s == 1234.5
    np.testing.assert_allclose(later.times_s - 1234.5, first.times_s, rtol=0, atol=1e-9)
    assert later.duration_s == pytest.approx(first.duration_s, rel=1e-12)
    assert later.end_time_s == pytest.approx(1234.5 + first.duration_s, rel=1e-12)
    # A vortex current changes the time: the flight is not simply length / speed.
    assert abs(first.duration_s - first.length_m / SPEED) > 1.0
    assert first.max_yaw_rate_rps > 0.0


def test_positions_at_interpolates_and_clamps() -> None:
    path = np.array([[100.0, 100.0, 0.0], [1100.0, 100.0, 20.0]])
    flight = fly(path, terrain(), SPEED, 100.0)
    end = flight.end_time_s
    at = positions_at(flight, [0.0, 100.0, 100.0 + end / 4, (100.0 + end) / 2, end, end + 500.0])
    assert at.shape == (6, 3)
    np.testing.assert_allclose(at[0], path[0])
    np.testing.assert_allclose(at[1], path[0])
    np.testing.assert_allclose(at[3], (path[0] + path[1]) / 2, atol=1e-9)
    np.testing.assert_allclose(at[4], path[1])
    np.testing.assert_allclose(at[5], path[1])
    quarter = (100.0 + end / 4 - 100.0) / (end - 100.0)
    np.testing.assert_allclose(at[2], path[0] + quarter * (path[1] - path[0]), atol=1e-9)
    assert positions_at(flight, 150.0).shape == (1, 3)


def test_a_coarse_polyline_is_densified_to_ten_metre_steps() -> None:
    path = np.array([[100.0, 100.0, 0.0], [2345.0, 2100.0, 60.0]])
    flight = fly(path, terrain(), SPEED, 0.0)
    steps = steps_m(flight)
    length = float(np.linalg.norm(path[1] - path[0]))
    assert len(flight.points_m) == int(np.ceil(length / MAX_STEP_M)) + 1
    assert steps.max() <= MAX_STEP_M + 1e-9
    np.testing.assert_allclose(steps, length / len(steps))
    # The samples lie on the segment.
    direction = (path[1] - path[0]) / length
    offsets = flight.points_m - path[0]
    across = offsets - np.outer(offsets @ direction, direction)
    assert np.abs(across).max() < 1e-9


def test_densify_keeps_vertices_and_drops_repeats() -> None:
    path = np.array([[0.0, 0.0, 0.0], [25.0, 0.0, 0.0], [25.0, 0.0, 0.0], [25.0, 5.0, 0.0]])
    dense = densify(path)
    assert len(dense) == 1 + 3 + 1
    np.testing.assert_array_equal(dense[[0, 3, 4]], path[[0, 1, 3]])
    with pytest.raises(ValueError, match="shape"):
        densify(np.zeros((3, 2)))


def test_to_dict_is_json_scalars() -> None:
    flight = fly(np.array([[100.0, 100.0, 0.0], [300.0, 100.0, 0.0]]), terrain(), SPEED, 10.0)
    summary = json.loads(json.dumps(flight.to_dict()))
    assert summary["arrived"] is True
    assert summary["duration_s"] == pytest.approx(100.0)
    assert summary["end_time_s"] == pytest.approx(110.0)
    assert summary["depth_range_m"] == [0.0, 0.0]


def test_bad_input_is_refused() -> None:
    path = np.array([[100.0, 100.0, 0.0], [300.0, 100.0, 0.0]])
    with pytest.raises(ValueError, match="speed_mps"):
        fly(path, terrain(), 0.0, 0.0)
    with pytest.raises(ValueError, match="differ in length"):
        Terrain(still(), np.ones((2, 2), bool), 10.0, np.zeros((1, 3)), np.zeros(2), np.zeros(1))
