"""Eq. 12: the Firefly move of ``services/path_planner/firefly.py: optimise``, on hand-built swarms.

As the code implements it (the unit box of the bounds, the whole swarm at once):

    x_i <- clip(x_i + mean_{j brighter} [beta0 exp(-gamma L_ij^2) (x_j - x_i)]
                + alpha0 kappa^t N(0, I) / sqrt(3 n), 0, 1)

with ``L_ij`` the distance in the unit box, ``kappa ~ U(damping)`` drawn once, and the brightest
firefly put back when its move made it worse (elitism). The start swarm is replaced by a
hand-built one and the path costs by a script, so the expected positions are worked out here
from the formula alone.

Note: the docstring of ``firefly.py`` at the last commit and docs/path_planner.md write the random
term as ``alpha_t N(0, 1)``; the code divides it by ``sqrt(3 n)`` (the number of coordinates).
These tests check the code.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from auv_mission.common.path_problem import PathProblem, path_problem_from_dict
from auv_mission.common.scenario import PathPlannerConfig
from auv_mission.services.path_planner import firefly
from auv_mission.services.path_planner.cost import TERMS, PathCosts, PathEvaluator

LOW = np.array([0.0, 0.0, 0.0])
SPAN = np.array([1000.0, 2000.0, 100.0])


def box_problem() -> PathProblem:
    """Bounds 1000 x 2000 x 100 m: the unit box is not the metre box."""
    return path_problem_from_dict(
        {
            "start": [100.0, 100.0, 10.0],
            "goal": [900.0, 1900.0, 90.0],
            "speed_mps": 2.0,
            "bounds": {"x_m": [0.0, 1000.0], "y_m": [0.0, 2000.0], "z_m": [0.0, 100.0]},
        }
    )


class ScriptedEvaluator(PathEvaluator):
    """Answers each call of :meth:`evaluate` with the next cost vector of a script."""

    def __init__(self, problem: PathProblem, script: list[list[float]]) -> None:
        super().__init__(problem)
        self.script = [np.array(c, dtype=np.float64) for c in script]
        self.shapes: list[tuple[int, ...]] = []

    def evaluate(self, points: NDArray[np.float64]) -> PathCosts:
        cost = self.script[len(self.shapes)]
        self.shapes.append(points.shape)
        count = len(cost)
        return PathCosts(
            time_s=cost.copy(),
            length_m=np.zeros(count),
            violations=np.zeros((count, len(TERMS))),
            cost=cost.copy(),
        )


def use_swarm(monkeypatch: pytest.MonkeyPatch, swarm: NDArray[np.float64]) -> None:
    """Replace the start swarm of ``optimise`` by ``swarm`` (unit box, ``(P, 3 n)``)."""

    def initial_swarm(
        start: NDArray[np.float64],
        goal: NDArray[np.float64],
        low: NDArray[np.float64],
        span: NDArray[np.float64],
        n: int,
        population: int,
        rng: np.random.Generator,
    ) -> NDArray[np.float64]:
        assert swarm.shape == (population, 3 * n)
        np.testing.assert_array_equal(low, LOW)
        np.testing.assert_array_equal(span, SPAN)
        return swarm.copy()

    monkeypatch.setattr(firefly, "initial_swarm", initial_swarm)


def config(
    control_points: int,
    population: int,
    iterations: int,
    alpha0: float,
    beta0: float = 2.0,
    gamma: float = 1.0,
    damping: tuple[float, float] = (0.95, 0.97),
) -> PathPlannerConfig:
    return replace(
        PathPlannerConfig(),
        control_points=control_points,
        population=population,
        iterations=iterations,
        alpha0=alpha0,
        beta0=beta0,
        gamma=gamma,
        damping=damping,
        grid_seed_cell_m=0.0,
    )


def metres(unit: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """A unit-box firefly ``(3 n,)`` as control points ``(n, 3)`` in metres."""
    return np.asarray(LOW + unit.reshape(n, 3) * SPAN, dtype=np.float64)


def attraction_step(
    x: NDArray[np.float64], cost: list[float], beta0: float, gamma: float
) -> NDArray[np.float64]:
    """Eq. 12's attraction, one firefly and one brighter partner at a time, averaged."""
    out = x.copy()
    for i in range(len(x)):
        brighter = [j for j in range(len(x)) if cost[j] < cost[i]]
        if not brighter:
            continue
        pull = np.zeros(x.shape[1])
        for j in brighter:
            distance_sq = sum((x[j, q] - x[i, q]) ** 2 for q in range(x.shape[1]))
            pull += beta0 * math.exp(-gamma * distance_sq) * (x[j] - x[i])
        out[i] = x[i] + pull / len(brighter)
    return out


# One control point (3 numbers) per firefly, in the unit box.
SWARM = np.array(
    [
        [0.20, 0.30, 0.40],  # cost 3: two brighter
        [0.05, 0.50, 0.50],  # cost 1: the brightest
        [0.80, 0.10, 0.60],  # cost 4: three brighter
        [0.15, 0.52, 0.48],  # cost 2: one brighter, pulled past x = 0 (clipped)
    ]
)
COSTS = [3.0, 1.0, 4.0, 2.0]


@pytest.mark.parametrize(("beta0", "gamma"), [(2.0, 1.0), (1.0, 3.0), (0.5, 0.2)])
def test_without_randomness_one_iteration_is_the_mean_attraction_of_the_brighter(
    monkeypatch: pytest.MonkeyPatch, beta0: float, gamma: float
) -> None:
    use_swarm(monkeypatch, SWARM)
    after = [2.5, 0.5, 3.5, 1.5]  # every firefly better: no elitism, same order
    evaluator = ScriptedEvaluator(box_problem(), [COSTS, after])
    cfg = config(control_points=1, population=4, beta0=beta0, gamma=gamma, alpha0=0.0, iterations=1)
    result = firefly.optimise(evaluator, cfg, np.random.default_rng(0))

    raw = attraction_step(SWARM, COSTS, beta0, gamma)
    expected = np.clip(raw, 0.0, 1.0)
    if beta0 == 2.0:
        assert raw[3, 0] < 0.0  # the clip to the unit box is exercised
        assert expected[3, 0] == 0.0
    np.testing.assert_array_equal(expected[1], SWARM[1])  # the brightest does not move
    order = np.argsort(after, kind="stable")  # the result comes brightest first
    for rank, row in enumerate(order):
        np.testing.assert_allclose(result.control_m[rank], metres(expected[row], 1), rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(result.costs.cost, np.sort(after))
    assert result.history == [1.0, 0.5]
    assert result.iterations == 1
    assert evaluator.shapes == [(4, firefly.SEARCH_SAMPLES, 3)] * 2


def test_the_mean_over_brighter_fireflies_not_the_sum(monkeypatch: pytest.MonkeyPatch) -> None:
    """The dimmest firefly has three brighter ones: its step is a third of the summed pulls."""
    use_swarm(monkeypatch, SWARM)
    evaluator = ScriptedEvaluator(box_problem(), [COSTS, [2.5, 0.5, 3.5, 1.5]])
    cfg = config(control_points=1, population=4, beta0=0.3, gamma=1.0, alpha0=0.0, iterations=1)
    result = firefly.optimise(evaluator, cfg, np.random.default_rng(0))
    summed = sum(
        0.3 * math.exp(-float(np.sum((SWARM[j] - SWARM[2]) ** 2))) * (SWARM[j] - SWARM[2]) for j in (0, 1, 3)
    )
    moved = (result.control_m[3].ravel() - LOW) / SPAN  # the dimmest comes last
    np.testing.assert_allclose(moved, SWARM[2] + summed / 3.0, rtol=1e-12)
    assert not np.allclose(moved, SWARM[2] + summed)


def test_equal_brightness_does_not_attract(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only strictly brighter fireflies attract: a swarm of equal costs stands still."""
    use_swarm(monkeypatch, SWARM)
    evaluator = ScriptedEvaluator(box_problem(), [[1.0] * 4, [1.0] * 4])
    cfg = config(control_points=1, population=4, alpha0=0.0, iterations=1)
    result = firefly.optimise(evaluator, cfg, np.random.default_rng(0))
    for rank in range(4):
        np.testing.assert_allclose(result.control_m[rank], metres(SWARM[rank], 1), rtol=1e-12)


# Two control points (6 numbers) per firefly, away from the box's faces.
SWARM6 = np.array(
    [
        [0.30, 0.40, 0.50, 0.60, 0.45, 0.55],
        [0.50, 0.50, 0.50, 0.50, 0.50, 0.50],
        [0.65, 0.35, 0.40, 0.55, 0.60, 0.45],
        [0.45, 0.60, 0.35, 0.40, 0.50, 0.65],
    ]
)


@pytest.mark.parametrize("seed", [3, 11])
def test_with_beta0_zero_the_step_is_only_the_random_term(monkeypatch: pytest.MonkeyPatch, seed: int) -> None:
    """Two iterations: ``alpha0 kappa^t N(0, I) / sqrt(3 n)`` for ``t = 0, 1``, clipped to the box.

    The draws are those of a generator with the same seed, in the code's order: ``kappa`` once,
    then one normal vector per firefly per iteration.
    """
    use_swarm(monkeypatch, SWARM6)
    script = [COSTS, [2.5, 0.5, 3.5, 1.5], [2.4, 0.4, 3.4, 1.4]]  # never worse: no elitism
    evaluator = ScriptedEvaluator(box_problem(), script)
    alpha0, damping = 0.4, (0.95, 0.97)
    cfg = config(control_points=2, population=4, beta0=0.0, alpha0=alpha0, damping=damping, iterations=2)
    result = firefly.optimise(evaluator, cfg, np.random.default_rng(seed))

    draws = np.random.default_rng(seed)
    kappa = draws.uniform(*damping)
    x = SWARM6.copy()
    for t in range(2):
        x = np.clip(x + alpha0 * kappa**t * draws.normal(0.0, 1.0, x.shape) / math.sqrt(6), 0.0, 1.0)
    order = np.argsort(script[-1], kind="stable")
    for rank, row in enumerate(order):
        np.testing.assert_allclose(result.control_m[rank], metres(x[row], 2), rtol=1e-12, atol=1e-9)
    # The brightest moved too: with no brighter partner it takes the random step alone.
    assert not np.allclose(result.control_m[0], metres(SWARM6[1], 2))


def test_elitism_puts_back_the_brightest_and_only_the_brightest(monkeypatch: pytest.MonkeyPatch) -> None:
    use_swarm(monkeypatch, SWARM6)
    after = [2.0, 9.0, 5.0, 1.5]  # the brightest (row 1) got worse, and so did row 2
    evaluator = ScriptedEvaluator(box_problem(), [COSTS, after])
    alpha0, seed = 0.4, 5
    cfg = config(control_points=2, population=4, beta0=0.0, alpha0=alpha0, iterations=1)
    result = firefly.optimise(evaluator, cfg, np.random.default_rng(seed))

    draws = np.random.default_rng(seed)
    draws.uniform(*cfg.damping)
    moved = np.clip(SWARM6 + alpha0 * draws.normal(0.0, 1.0, SWARM6.shape) / math.sqrt(6), 0.0, 1.0)
    # Final costs: row 1 back at its old 1.0; rows 0, 2, 3 keep their moves (2.0, 5.0, 1.5).
    np.testing.assert_array_equal(result.costs.cost, [1.0, 1.5, 2.0, 5.0])
    np.testing.assert_allclose(result.control_m[0], metres(SWARM6[1], 2), rtol=1e-12)
    np.testing.assert_allclose(result.control_m[1], metres(moved[3], 2), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(result.control_m[2], metres(moved[0], 2), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(result.control_m[3], metres(moved[2], 2), rtol=1e-12, atol=1e-9)
    assert result.history == [1.0, 1.0]
