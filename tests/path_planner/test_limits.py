"""Paths within every limit of section 3.3 (issue 13): a reply keeps every limit on the very
points it returns, or says ``feasible`` false and names the limit that is broken; points at most
10 m apart; a problem no path can solve is reported as such."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auv_mission.common.path_problem import PathProblem, path_problem_from_dict
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.services.path_planner.bspline import by_arc_length, points_at
from auv_mission.services.path_planner.cost import TERMS, PathEvaluator
from auv_mission.services.path_planner.limits import check
from auv_mission.services.path_planner.planner import MAX_SPACING_M, PathResult, plan_path

BASE: dict[str, Any] = {
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
}
FAST = replace(PathPlannerConfig(), population=20, iterations=20, polish_iterations=10)
KEYS = {"limit", "at_m", "value", "bound", "broken"}


def vortex(strength: float) -> dict[str, Any]:
    return {"center": [1500.0, 1400.0], "radius_m": 400.0, "strength": strength}


def assert_honest(result: PathResult, problem: PathProblem) -> None:
    """Feasible means every term of eq. 14 is zero on the returned points; otherwise a broken
    limit is named, with where and by how much."""
    judged = PathEvaluator(problem).evaluate(result.points[np.newaxis])
    terms = dict(zip(TERMS, judged.violations[0].tolist(), strict=True))
    assert terms == pytest.approx(result.violations, abs=0.0)
    for entry in result.binding:
        assert set(entry) == KEYS
        assert len(entry["at_m"]) == 3
        assert entry["limit"] in TERMS
    broken = {b["limit"] for b in result.binding if b["broken"]}
    if result.feasible:
        assert all(v == 0.0 for v in terms.values()), terms
        assert not broken
    else:
        assert broken, result.binding
        assert broken == {name for name, v in terms.items() if v > 0.0}
    steps = np.linalg.norm(np.diff(result.points, axis=0), axis=1)
    assert steps.max() <= MAX_SPACING_M
    np.testing.assert_allclose(result.points[[0, -1]], np.stack([problem.start_m, problem.goal_m]))


def test_a_vortex_and_obstacles_give_a_path_within_every_limit() -> None:
    problem = path_problem_from_dict(
        {
            **BASE,
            "currents": {"lamb_vortices": [vortex(3000.0)]},
            "obstacles": [{"center": [2200.0, 2100.0, 15.0], "radius_m": 200.0}],
        }
    )
    result = plan_path(problem, np.random.default_rng(0), FAST)
    assert result.feasible, result.binding
    assert_honest(result, problem)


def test_a_binding_sway_limit_is_kept_and_reported_where_it_binds() -> None:
    # 0.61 m/s east across a north-east leg: the straight line needs 0.4999 m/s of sway.
    problem = path_problem_from_dict({**BASE, "currents": {"uniform_mps": [0.61, 0.0]}})
    result = plan_path(problem, np.random.default_rng(1), FAST)
    assert result.feasible, result.binding
    assert_honest(result, problem)
    sway = [b for b in result.binding if b["limit"] == "sway"]
    assert sway
    assert not sway[0]["broken"]
    assert abs(sway[0]["value"]) <= 0.5
    assert abs(sway[0]["value"]) >= 0.5 * 0.99


def test_a_current_stronger_than_the_vehicle_across_the_box_is_infeasible() -> None:
    # 2.5 m/s east, the vehicle 2 m/s, the goal due north: no piece can head west of north-east
    # or so, yet the path must come back west to the start's x: every path has such pieces.
    problem = path_problem_from_dict(
        {**BASE, "goal": [200.0, 3000.0, 20.0], "currents": {"uniform_mps": [2.5, 0.0]}}
    )
    result = plan_path(problem, np.random.default_rng(0), FAST)
    assert not result.feasible
    assert "current" in {b["limit"] for b in result.binding if b["broken"]}
    assert_honest(result, problem)


def test_a_yaw_rate_limit_no_path_around_an_obstacle_can_keep_is_infeasible() -> None:
    # An obstacle on the straight line; a yaw-rate limit of 1e-5 rad/s allows about 1 degree of
    # turning over the whole leg, too little to get around it.
    problem = path_problem_from_dict(
        {
            **BASE,
            "obstacles": [{"center": [1700.0, 1600.0, 15.0], "radius_m": 400.0}],
            "limits": {"yaw_rate_max_rps": 1e-5},
        }
    )
    result = plan_path(problem, np.random.default_rng(0), FAST)
    assert not result.feasible
    assert {b["limit"] for b in result.binding if b["broken"]} & {"yaw_rate", "obstacle"}
    assert_honest(result, problem)


@pytest.mark.parametrize("planner", ["firefly", "grid"])
def test_the_grid_planner_and_the_papers_firefly_are_judged_the_same_way(planner: str) -> None:
    problem = path_problem_from_dict(
        {
            **BASE,
            "currents": {"lamb_vortices": [vortex(4000.0)]},
        }
    )
    paper = replace(FAST, additions=False)
    assert_honest(plan_path(problem, np.random.default_rng(2), paper, planner=planner), problem)


def test_arc_length_samples_lie_on_the_curve_evenly_and_at_most_the_spacing_apart() -> None:
    rng = np.random.default_rng(3)
    start, goal = np.array([0.0, 0.0, 0.0]), np.array([3000.0, 500.0, 50.0])
    inner = np.array([[100.0, 2000.0, 10.0], [150.0, 2100.0, 20.0], [2900.0, 0.0, 30.0]])
    points = by_arc_length(inner, start, goal, 10.0)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert steps.max() <= 10.0
    assert steps.min() >= 0.9 * steps.max()  # even, unlike uniform parameter samples
    dense = points_at(inner, start, goal, np.linspace(0.0, 1.0, 20001))
    for p in points[rng.choice(len(points), 20)]:
        assert np.linalg.norm(dense - p, axis=1).min() < 0.5


@st.composite
def problems(draw: st.DrawFn) -> PathProblem:
    """A 3 km box with a uniform stream, up to two vortices and up to two obstacles off the ends."""
    start = [draw(st.floats(100, 2900)), draw(st.floats(100, 2900)), draw(st.floats(0, 100))]
    goal = [draw(st.floats(100, 2900)), draw(st.floats(100, 2900)), draw(st.floats(0, 100))]
    vortices = [
        {
            "center": [draw(st.floats(0, 3000)), draw(st.floats(0, 3000))],
            "radius_m": draw(st.floats(150, 500)),
            "strength": draw(st.floats(-4000, 4000)),
        }
        for _ in range(draw(st.integers(0, 2)))
    ]
    obstacles = []
    for _ in range(draw(st.integers(0, 2))):
        center = [draw(st.floats(300, 2700)), draw(st.floats(300, 2700)), draw(st.floats(0, 100))]
        radius = draw(st.floats(50, 250))
        if min(math.dist(center, start), math.dist(center, goal)) > radius + 20.0:
            obstacles.append({"center": center, "radius_m": radius})
    limits = {"v_max_mps": draw(st.floats(0.2, 0.5)), "yaw_rate_max_rps": draw(st.floats(0.005, 0.3))}
    limits["v_min_mps"] = -limits["v_max_mps"]
    return path_problem_from_dict(
        {
            "start": start,
            "goal": goal,
            "speed_mps": 2.0,
            "bounds": {"x_m": [0.0, 3000.0], "y_m": [0.0, 3000.0], "z_m": [0.0, 100.0]},
            "currents": {
                "lamb_vortices": vortices,
                "uniform_mps": [draw(st.floats(-0.6, 0.6)), draw(st.floats(-0.6, 0.6))],
            },
            "obstacles": obstacles,
            "limits": limits,
        }
    )


@settings(max_examples=12, deadline=None)
@given(problem=problems(), seed=st.integers(0, 2**31 - 1))
def test_every_reply_is_within_every_limit_or_says_which_it_breaks(problem: PathProblem, seed: int) -> None:
    result = plan_path(problem, np.random.default_rng(seed), FAST)
    assert_honest(result, problem)
    assert check(result.points, PathEvaluator(problem)).feasible == result.feasible
