"""The Firefly path planner: straight in still water, safe around obstacles and land, seeded."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from auv_mission.common.path_problem import path_problem_from_dict
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.services.path_planner.cost import PathEvaluator
from auv_mission.services.path_planner.planner import MAX_SPACING_M, plan_path

BASE: dict[str, Any] = {
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
}
FAST = replace(PathPlannerConfig(), population=40, iterations=40)


def test_still_water_gives_the_straight_line_and_distance_over_speed() -> None:
    problem = path_problem_from_dict(BASE)
    result = plan_path(problem, np.random.default_rng(0))
    straight = float(np.linalg.norm(problem.goal_m - problem.start_m))
    assert result.time_s == pytest.approx(straight / 2.0, rel=1e-6)
    assert result.length_m == pytest.approx(straight, rel=1e-6)
    assert result.violation == 0.0
    assert result.safe
    direction = (problem.goal_m - problem.start_m) / straight
    offsets = result.points - problem.start_m
    across = offsets - np.outer(offsets @ direction, direction)
    assert np.abs(across).max() < 1.0


def test_samples_are_at_most_10_m_apart_and_join_the_waypoints() -> None:
    problem = path_problem_from_dict(BASE)
    result = plan_path(problem, np.random.default_rng(1), FAST)
    steps = np.linalg.norm(np.diff(result.points, axis=0), axis=1)
    assert steps.max() <= MAX_SPACING_M
    np.testing.assert_allclose(result.points[0], problem.start_m)
    np.testing.assert_allclose(result.points[-1], problem.goal_m)


@pytest.mark.parametrize("seed", range(4))
def test_a_safe_path_never_enters_an_obstacle_or_land(seed: int) -> None:
    document = {
        **BASE,
        "obstacles": [
            {"center": [1700.0, 1600.0, 15.0], "radius_m": 300.0},
            {"center": [900.0, 700.0, 12.0], "radius_m": 150.0},
        ],
        "land": [[[2300.0, 0.0], [3500.0, 0.0], [3500.0, 1500.0], [2600.0, 1200.0]]],
    }
    problem = path_problem_from_dict(document)
    result = plan_path(problem, np.random.default_rng(seed))
    assert result.safe, result.reason
    d = np.linalg.norm(result.points[:, None, :] - problem.obstacle_centers_m[None], axis=2)
    assert (d >= problem.obstacle_radii_m[None]).all()
    assert not PathEvaluator(problem).on_land(result.points).any()
    z = result.points[:, 2]
    assert ((z >= 0.0) & (z <= 100.0)).all()
    for alternative in result.alternatives:
        np.testing.assert_allclose(alternative[[0, -1]], result.points[[0, -1]])


def test_a_following_current_shortens_the_time() -> None:
    still = plan_path(path_problem_from_dict(BASE), np.random.default_rng(0), FAST)
    helped = plan_path(
        path_problem_from_dict({**BASE, "currents": {"uniform_mps": [0.3, 0.28]}}),
        np.random.default_rng(0),
        FAST,
    )
    assert helped.time_s < still.time_s * 0.9


def test_same_seed_same_path() -> None:
    document = {**BASE, "obstacles": [{"center": [1700.0, 1600.0, 15.0], "radius_m": 300.0}]}
    a = plan_path(path_problem_from_dict(document), np.random.default_rng(5), FAST)
    b = plan_path(path_problem_from_dict(document), np.random.default_rng(5), FAST)
    np.testing.assert_array_equal(a.points, b.points)
    assert a.time_s == b.time_s


def test_no_feasible_path_is_reported_not_hung() -> None:
    # A wall of land across the whole box between start and goal.
    document = {**BASE, "land": [[[0.0, 1500.0], [3500.0, 1500.0], [3500.0, 1700.0], [0.0, 1700.0]]]}
    result = plan_path(path_problem_from_dict(document), np.random.default_rng(0), FAST)
    assert not result.safe
    assert result.violation > 0.0
    assert "land" in result.reason
