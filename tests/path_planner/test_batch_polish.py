"""The polish for many starts at once and its homotopy-diverse starts (issue 13, item 2): the
batched penalty is the one-start penalty row by row with the right gradient, the lock-step
L-BFGS-B treats each start as if it ran alone, the corridor grid paths pass an obstacle on both
sides, and each addition can be switched off."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from auv_mission.common.currents import LambField
from auv_mission.common.path_problem import PathProblem, path_problem_from_dict
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.services.path_planner.bspline import fit_inner
from auv_mission.services.path_planner.cost import PathEvaluator
from auv_mission.services.path_planner.grid import corridor_paths
from auv_mission.services.path_planner.limits import check
from auv_mission.services.path_planner.planner import MAX_SPACING_M, _distinct, fine_samples, plan_path
from auv_mission.services.path_planner.polish import Polisher, pieces

BASE: dict[str, Any] = {
    "start": [200.0, 200.0, 10.0],
    "goal": [3200.0, 3000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 3500.0], "y_m": [0.0, 3500.0], "z_m": [0.0, 100.0]},
}


def problem_with_obstacle() -> PathProblem:
    return path_problem_from_dict(
        {
            **BASE,
            "currents": {
                "lamb_vortices": [{"center": [1500.0, 1400.0], "radius_m": 400.0, "strength": 2500.0}]
            },
            "obstacles": [{"center": [1700.0, 1600.0, 15.0], "radius_m": 300.0}],
            "limits": {"v_min_mps": -0.3, "v_max_mps": 0.3},
        }
    )


def side(path: np.ndarray, problem: PathProblem) -> float:
    """Where the path crosses the start-goal bisector, along its normal (m)."""
    mid = 0.5 * (problem.start_m[:2] + problem.goal_m[:2])
    along = (problem.goal_m - problem.start_m)[:2]
    along /= np.linalg.norm(along)
    normal = np.array([-along[1], along[0]])
    offset = (path[:, :2] - mid) @ along
    i = int(np.argmin(np.abs(offset)))
    return float((path[i, :2] - mid) @ normal)


def test_corridor_paths_pass_an_obstacle_on_both_sides() -> None:
    problem = problem_with_obstacle()
    paths = corridor_paths(problem, 50.0, 4)
    assert len(paths) >= 2
    sides = [side(p, problem) for p in paths]
    assert min(sides) < -300.0
    assert max(sides) > 300.0
    for p in paths:
        np.testing.assert_allclose(p[[0, -1]], np.stack([problem.start_m, problem.goal_m]))
    lengths = [np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in paths]
    assert lengths[0] == pytest.approx(min(lengths), rel=0.1)


def test_the_batched_penalty_is_the_one_start_penalty_with_its_gradient() -> None:
    problem = problem_with_obstacle()
    polisher = Polisher(problem, 9, 60, MAX_SPACING_M)
    starts = np.stack([fit_inner(p, 9) for p in corridor_paths(problem, 50.0, 2)])
    x = np.stack([polisher.to_unit(s) for s in starts])
    t0 = np.array([1500.0, 1600.0])
    value, grad, time = polisher.penalty(x, 1e4, t0)
    for k in range(len(x)):
        alone = polisher.penalty(x[k : k + 1], 1e4, t0[k : k + 1])
        assert alone[0][0] == pytest.approx(value[k], rel=1e-9)
        np.testing.assert_allclose(alone[1][0], grad[k], rtol=1e-7, atol=1e-9)
    rng = np.random.default_rng(3)
    step = rng.normal(0.0, 1e-5, x.shape)
    up = polisher.penalty(x + step, 1e4, t0)[0]
    down = polisher.penalty(x - step, 1e4, t0)[0]
    np.testing.assert_allclose((up - down) / 2.0, np.einsum("kd,kd->k", grad, step), rtol=2e-2)
    assert np.all(time > 0.0)


def test_lockstep_polishes_each_start_as_if_alone() -> None:
    problem = problem_with_obstacle()
    polisher = Polisher(problem, 9, 60, MAX_SPACING_M)
    starts = np.stack([fit_inner(p, 9) for p in corridor_paths(problem, 50.0, 2)])
    together = polisher.run_lockstep(starts, 15)
    for k in range(len(starts)):
        alone = polisher.run_lockstep(starts[k : k + 1], 15)[0]
        np.testing.assert_allclose(alone, together[k], atol=1e-6)


def test_the_polish_keeps_the_limits_from_grid_starts() -> None:
    problem = problem_with_obstacle()
    polisher = Polisher(problem, 9, 100, MAX_SPACING_M)
    starts = np.stack([fit_inner(p, 9) for p in corridor_paths(problem, 50.0, 2)])
    evaluator = PathEvaluator(problem)
    for method in (polisher.run_lockstep, polisher.run_batch):
        polished = method(starts, 30)
        judged = [check(fine_samples(c, problem), evaluator) for c in polished]
        assert any(j.feasible for j in judged)


def test_distinct_swarm_members_differ() -> None:
    problem = problem_with_obstacle()
    rng = np.random.default_rng(0)
    base = rng.uniform(0.0, 3500.0, (1, 5, 3))
    control = np.concatenate([base, base + 1.0, base + 500.0, base + 2.0])
    taken = _distinct(control, problem, 3)
    assert len(taken) == 2
    np.testing.assert_allclose(taken[1], base[0] + 500.0)


@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"batch_polish": "numpy"},
        {"batch_polish": "off", "corridor_starts": 0, "swarm_starts": 0, "polish_refine": 0},
        {"corridor_starts": 0, "swarm_starts": 0, "polish_refine": 0},
    ],
)
def test_each_setting_gives_an_honest_plan(settings: dict[str, Any]) -> None:
    problem = problem_with_obstacle()
    config = replace(PathPlannerConfig(), polish_iterations=10, **settings)
    result = plan_path(problem, np.random.default_rng(0), config)
    judged = check(result.points, PathEvaluator(problem))
    assert judged.feasible == result.feasible
    assert result.safe


def test_the_current_and_its_jacobian_in_one_pass() -> None:
    """eq. 5 and its closed-form derivatives: the same current as ``velocity``, the derivatives
    as central differences, divergence-free, finite at a vortex centre."""
    rng = np.random.default_rng(5)
    field = LambField(
        centers_m=rng.uniform(0.0, 3500.0, (12, 2)),
        radii_m=rng.uniform(150.0, 500.0, 12),
        strengths_m2ps=rng.uniform(-3000.0, 3000.0, 12),
    )
    x, y = rng.uniform(0.0, 3500.0, 500), rng.uniform(0.0, 3500.0, 500)
    x[0], y[0] = field.centers_m[0]
    x[1], y[1] = field.centers_m[1] + 1e-3
    u, v, jac = field.velocity_and_jacobian(x, y)
    u0, v0 = field.velocity(x, y)
    np.testing.assert_allclose(u, u0, atol=1e-14)
    np.testing.assert_allclose(v, v0, atol=1e-14)
    assert np.all(np.isfinite(jac))
    h = 1e-3
    dx = (np.array(field.velocity(x + h, y)) - np.array(field.velocity(x - h, y))) / (2 * h)
    dy = (np.array(field.velocity(x, y + h)) - np.array(field.velocity(x, y - h))) / (2 * h)
    scale = np.abs(jac).max()
    np.testing.assert_allclose(jac[:, 0], dx, atol=1e-6 * scale)
    np.testing.assert_allclose(jac[:, 1], dy, atol=1e-6 * scale)
    np.testing.assert_allclose(jac[0, 0] + jac[1, 1], 0.0, atol=1e-12 * scale)


def test_the_piece_derivatives_are_exact() -> None:
    """The forward-mode derivatives of eq. 6-11 per piece against central differences."""
    problem = problem_with_obstacle()
    rng = np.random.default_rng(2)
    a = rng.uniform([1000.0, 1000.0, 0.0], [2000.0, 2000.0, 100.0], (40, 3))
    b = a + rng.normal(0.0, 30.0, (40, 3)) * np.array([1.0, 1.0, 0.2])
    field, speed = problem.currents, problem.speed_mps

    def at(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        mid = 0.5 * (a + b)
        u, v, jac = field.velocity_and_jacobian(mid[:, 0], mid[:, 1])
        return pieces(speed, a, b, u, v, jac).value

    mid = 0.5 * (a + b)
    q = pieces(speed, a, b, *field.velocity_and_jacobian(mid[:, 0], mid[:, 1]))
    h = 1e-4
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = h
        for end, exact in ((0, q.d_a), (1, q.d_b)):
            up = at(a + e, b) if end == 0 else at(a, b + e)
            down = at(a - e, b) if end == 0 else at(a, b - e)
            numeric = (up - down) / (2 * h)
            numeric[4] = ((up[4] - down[4] + np.pi) % (2 * np.pi) - np.pi) / (2 * h)  # yaw wraps
            scale = np.abs(numeric).max(axis=1, keepdims=True) + 1e-12
            np.testing.assert_allclose(exact[..., axis] / scale, numeric / scale, atol=1e-5)
