"""A current that changes in time (issue 16) through the path planner, the expected times and
the simulator: each takes the current at the time the vehicle is there, so a tide that turns
turns the path."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from auv_mission.common.currents import GriddedField
from auv_mission.common.kinematics import along_path
from auv_mission.common.path_problem import path_problem_from_dict
from auv_mission.services.path_planner.planner import plan_path

SIX_HOURS_S = 6 * 3600.0


def tide() -> GriddedField:
    """East-going water north of y = 1000 m and west-going south of it, turning after six
    hours (a linear shear, strongest at the box's edges)."""
    x, y = np.array([0.0, 3500.0]), np.array([0.0, 1000.0, 2000.0])
    flood = np.broadcast_to(np.array([-0.8, 0.0, 0.8])[:, None], (3, 2))
    return GriddedField(x, y, np.array([0.0, SIX_HOURS_S]), np.stack([flood, -flood]), np.zeros((2, 3, 2)))


def test_a_tide_that_turns_turns_the_path() -> None:
    problem = path_problem_from_dict(
        {
            "start": [200.0, 1000.0, 10.0],
            "goal": [3200.0, 1000.0, 10.0],
            "speed_mps": 2.0,
            "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 2000.0], "z_m": [0.0, 100.0]},
            "currents": tide().to_dict(),
        }
    )
    flood = plan_path(replace(problem, depart_s=0.0), np.random.default_rng(1))
    ebb = plan_path(replace(problem, depart_s=SIX_HOURS_S), np.random.default_rng(1))
    assert flood.feasible
    assert ebb.feasible
    assert flood.points[:, 1].mean() > 1100.0  # rides the east-going water to the north
    assert ebb.points[:, 1].mean() < 900.0  # after the turn, to the south
    straight = np.linspace(problem.start_m, problem.goal_m, 50)
    still = along_path(straight, problem.currents, 2.0, 3 * 3600.0).piece_time_s.sum()  # slack water
    assert flood.time_s < still - 60.0
    assert ebb.time_s < still - 60.0


def test_a_leg_takes_as_long_as_the_current_then_makes_it() -> None:
    """A uniform stream east that turns west: the same leg east is quick before, slow after, and
    set off between, it meets both."""
    field = GriddedField(
        np.array([0.0, 5000.0]),
        np.array([0.0, 5000.0]),
        np.array([0.0, 3600.0, 7200.0]),
        np.stack([np.full((2, 2), 0.5), np.full((2, 2), 0.5), np.full((2, 2), -0.5)]),
        np.zeros((3, 2, 2)),
    )
    leg = np.linspace([0.0, 100.0, 10.0], [4000.0, 100.0, 10.0], 200)
    quick = along_path(leg, field, 1.5, 0.0).piece_time_s.sum()
    slow = along_path(leg, field, 1.5, 7200.0).piece_time_s.sum()
    assert abs(quick - 2000.0) < 1.0
    assert abs(slow - 4000.0) < 1.0
    # Set off at 3600 s: the stream weakens from +0.5 to -0.5 over the next hour as it flies.
    between = along_path(leg, field, 1.5, 3600.0).piece_time_s.sum()
    assert 2000.0 < between < 4000.0
