"""The grid planner: the Firefly planner's time-optimal yardstick."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from auv_mission.common.path_problem import path_problem_from_dict
from auv_mission.services.path_planner.cost import PathEvaluator
from auv_mission.services.path_planner.grid import grid_path
from auv_mission.services.path_planner.planner import MAX_SPACING_M, plan_path

BASE: dict[str, Any] = {
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
}


def test_still_water_is_within_the_16_connected_metrication_error() -> None:
    problem = path_problem_from_dict(BASE)
    result = plan_path(problem, planner="grid")
    straight = float(np.linalg.norm(problem.goal_m - problem.start_m)) / 2.0
    assert straight <= result.time_s <= straight * 1.03  # 16 directions: at most ~2.7% longer
    assert result.safe
    assert np.linalg.norm(np.diff(result.points, axis=0), axis=1).max() <= MAX_SPACING_M + 1e-9


def test_grid_goes_around_obstacles_and_land() -> None:
    document = {
        **BASE,
        "obstacles": [{"center": [1700.0, 1600.0, 15.0], "radius_m": 300.0}],
        "land": [[[2300.0, 0.0], [3500.0, 0.0], [3500.0, 1500.0], [2600.0, 1200.0]]],
    }
    problem = path_problem_from_dict(document)
    result = plan_path(problem, planner="grid")
    assert result.safe, result.reason
    d = np.linalg.norm(result.points[:, None, :2] - problem.obstacle_centers_m[None, :, :2], axis=2)
    assert (d >= problem.obstacle_radii_m[None]).all()
    assert not PathEvaluator(problem).on_land(result.points).any()


def test_grid_uses_a_favourable_current() -> None:
    still = plan_path(path_problem_from_dict(BASE), planner="grid")
    helped = plan_path(
        path_problem_from_dict({**BASE, "currents": {"uniform_mps": [0.3, 0.28]}}), planner="grid"
    )
    assert helped.time_s < 0.9 * still.time_s


def test_no_grid_path_is_reported() -> None:
    document = {**BASE, "land": [[[0.0, 1500.0], [3500.0, 1500.0], [3500.0, 1700.0], [0.0, 1700.0]]]}
    result = plan_path(path_problem_from_dict(document), planner="grid")
    assert not result.safe
    assert "no grid path" in result.reason
    assert result.violation > 0.0


def test_unknown_planner() -> None:
    with pytest.raises(ValueError, match="unknown planner"):
        plan_path(path_problem_from_dict(BASE), planner="nope")


def test_grid_keeps_the_sway_limit_by_tacking_across_a_strong_current() -> None:
    # 0.7 m/s east across a north-east leg: the straight line needs 0.6 m/s of sway (limit 0.5),
    # so the limit-keeping grid path tacks; in a uniform current each move's sway is exact.
    problem = path_problem_from_dict({**BASE, "currents": {"uniform_mps": [0.7, 0.0]}})
    straight = plan_path(problem, planner="grid")
    assert straight.violations["sway"] == 0.0
    assert straight.violations["surge"] == 0.0
    free = grid_path(problem, keep_limits=False)
    assert free is not None
    ignoring = PathEvaluator(problem).evaluate(free[np.newaxis])
    assert ignoring.violations[0, 2] > 0.0  # the fastest path without limits breaks the sway limit
    assert ignoring.time_s[0] < straight.time_s


def test_grid_falls_back_to_breaking_the_limits_when_no_path_keeps_them() -> None:
    # 0.8 m/s east with the goal due north: every northward track needs more than 0.5 m/s of sway.
    problem = path_problem_from_dict(
        {**BASE, "goal": [200.0, 3000.0, 20.0], "currents": {"uniform_mps": [0.8, 0.0]}}
    )
    result = plan_path(problem, planner="grid")
    assert result.safe
    assert result.violations["sway"] > 0.0


def _walled_map(gap_rows: tuple[int, int] = (56, 66)) -> dict[str, Any]:
    """A 50 m raster with a 200 m wall at x in [1500, 1700) m, open only for rows in ``gap_rows``."""
    blocked = [[0] * 70 for _ in range(70)]
    for row in range(70):
        if not gap_rows[0] <= row < gap_rows[1]:
            blocked[row][30:34] = [1, 1, 1, 1]
    return {"origin_m": [0.0, 0.0], "cell_m": 50.0, "blocked": blocked}


def test_paths_keep_out_of_the_blocked_cells_of_a_map() -> None:
    problem = path_problem_from_dict({**BASE, "map": _walled_map()})
    results = [plan_path(problem, planner="grid")]
    results += [plan_path(problem, np.random.default_rng(seed)) for seed in range(4)]
    assert results[0].safe, results[0].reason  # the time-optimal grid path finds the gap
    assert sum(r.safe for r in results[1:]) >= 2  # so do most Firefly runs (the vehicle asks the grid else)
    for result in results:
        blocked = problem.map_blocked_at(result.points[:, 0], result.points[:, 1])
        if result.safe:  # a path that says it is safe never enters a blocked cell
            assert not blocked.any()
            # The only way through the wall is the gap, 2800-3300 m north.
            crossing = result.points[np.argmin(np.abs(result.points[:, 0] - 1600.0))]
            assert 2800.0 <= crossing[1] <= 3300.0
        else:
            assert "land" in result.reason


@pytest.mark.parametrize(
    ("bad", "field"),
    [
        ({"origin_m": [0.0, 0.0], "cell_m": 50.0, "blocked": []}, "map.blocked"),
        ({"origin_m": [0.0, 0.0], "cell_m": 50.0, "blocked": [[0, 1], [0]]}, "map.blocked[1]"),
        ({"origin_m": [0.0, 0.0], "cell_m": 50.0, "blocked": [[0, 2]]}, "map.blocked[0]"),
        ({"origin_m": [0.0, 0.0], "cell_m": -1.0, "blocked": [[0]]}, "map.cell_m"),
        ({"origin_m": [0.0], "cell_m": 50.0, "blocked": [[0]]}, "map.origin_m"),
    ],
)
def test_a_bad_map_names_its_field(bad: dict[str, Any], field: str) -> None:
    from auv_mission.common.validation import InputError

    with pytest.raises(InputError) as err:
        path_problem_from_dict({**BASE, "map": bad})
    assert err.value.field.startswith(field)


def test_a_waypoint_in_a_blocked_map_cell_is_bad_input() -> None:
    from auv_mission.common.validation import InputError

    wall = _walled_map()
    wall["blocked"][4][4] = 1  # the start, (200, 200), is in cell (4, 4)
    with pytest.raises(InputError) as err:
        path_problem_from_dict({**BASE, "map": wall})
    assert err.value.field == "start"
