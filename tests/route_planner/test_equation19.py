"""Eq. 18-19: DE's donor and mutant in ``services/route_planner/de.py`` on hand-built populations.

    donor_i  = sum_k (lambda_k / sum_j lambda_j) x_{r_k}      lambda ~ U[0, 1], k = 1..3   (eq. 19)
    mutant_i = donor_i + F_i (x_{r_1} - x_{r_2})              F_i ~ U(F_min, F_max)         (eq. 18)

The population and the three partners of each individual are set by hand (the partner draw,
``_others``, is replaced); the weights come from the solver's generator.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from auv_mission.common.route_problem import RouteProblem
from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.services.route_planner.de import DifferentialEvolution
from auv_mission.services.route_planner.routes import RouteGraph


def triangle() -> RouteProblem:
    """Three waypoints, three plain edges: individuals of three keys."""
    return RouteProblem(
        nodes_m=np.array([[0.0, 0.0, 0.0], [1000.0, 0.0, 0.0], [2000.0, 500.0, 0.0]]),
        edges=np.array([[0, 1], [1, 2], [0, 2]], dtype=np.int64),
        weights=np.ones(3),
        has_task=np.zeros(3, dtype=bool),
        priority=np.zeros(3),
        risk_pct=np.zeros(3),
        duration_s=np.zeros(3),
        start=0,
        goal=2,
        time_budget_s=1e4,
        speed_mps=2.0,
    )


def solver_with(
    monkeypatch: pytest.MonkeyPatch,
    keys: NDArray[np.float64],
    partners: NDArray[np.int64],
    scale: tuple[float, float],
    seed: int,
) -> DifferentialEvolution:
    config = replace(RoutePlannerConfig(), population=len(keys), scale_factor=scale, crossover_rate=1.0)
    solver = DifferentialEvolution(RouteGraph.from_problem(triangle()), config, np.random.default_rng(0))
    solver.keys = keys.copy()
    solver.rng = np.random.default_rng(seed)
    monkeypatch.setattr(solver, "_others", lambda: partners.copy())
    return solver


KEYS = np.array(
    [
        [0.10, 0.90, 0.40],
        [0.70, 0.20, 0.55],
        [0.35, 0.60, 0.05],
        [0.95, 0.45, 0.80],
        [0.25, 0.15, 0.65],
    ]
)
PARTNERS = np.array([[1, 2, 3], [2, 3, 4], [3, 4, 0], [4, 0, 1], [0, 1, 2]], dtype=np.int64)


def test_mutant_is_the_lambda_weighted_donor_plus_the_scaled_difference(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """With F fixed at 0.5, each mutant worked out key by key; the weights are the first draw
    of the solver's generator (``U[0, 1)``, three per individual)."""
    seed, f = 17, 0.5
    solver = solver_with(monkeypatch, KEYS, PARTNERS, (f, f), seed)
    mutant, trial = solver._offspring()
    lam = np.random.default_rng(seed).random((len(KEYS), 3))
    for i, (r1, r2, r3) in enumerate(PARTNERS.tolist()):
        total = lam[i, 0] + lam[i, 1] + lam[i, 2]
        for q in range(KEYS.shape[1]):
            donor = (lam[i, 0] * KEYS[r1, q] + lam[i, 1] * KEYS[r2, q] + lam[i, 2] * KEYS[r3, q]) / total
            assert mutant[i, q] == pytest.approx(donor + f * (KEYS[r1, q] - KEYS[r2, q]), rel=1e-12)
    np.testing.assert_array_equal(trial, mutant)  # CR = 1: every key from the mutant (eq. 20)
    np.testing.assert_array_equal(solver.keys, KEYS)  # the parents are not touched


def test_donor_weights_are_non_negative_and_sum_to_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """F = 0, so the mutant is the donor. Partners at the unit vectors: the donor is the weight
    vector itself, a point of the simplex. Three equal partners: the donor is that vector."""
    e1, e2, e3 = np.eye(3)
    same = np.array([0.25, 0.6, 0.9])
    keys = np.array([[0.5, 0.5, 0.5], e1, e2, e3, same, same, same])
    partners = np.array(
        [[1, 2, 3], [4, 5, 6], [0, 4, 5], [0, 1, 2], [3, 1, 2], [4, 0, 6], [4, 5, 0]], dtype=np.int64
    )
    assert all(i not in row and len(set(row)) == 3 for i, row in enumerate(partners.tolist()))
    for seed in range(20):
        solver = solver_with(monkeypatch, keys, partners, (0.0, 0.0), seed)
        donor, _ = solver._offspring()
        weights = donor[0]
        assert (weights >= 0.0).all()
        assert (weights <= 1.0).all()
        assert float(weights.sum()) == pytest.approx(1.0, abs=1e-12)
        lam = np.random.default_rng(seed).random((len(keys), 3))
        np.testing.assert_allclose(weights, lam[0] / lam[0].sum(), rtol=1e-12)
        # Row 4 has the unit vectors in another order: its weights permute with them.
        np.testing.assert_allclose(donor[4], lam[4][[1, 2, 0]] / lam[4].sum(), rtol=1e-12)
        np.testing.assert_allclose(donor[1], same, rtol=1e-12)
        # Every donor lies within its partners' range, key by key (a convex combination).
        for i, row in enumerate(partners):
            assert (donor[i] >= keys[row].min(axis=0) - 1e-12).all()
            assert (donor[i] <= keys[row].max(axis=0) + 1e-12).all()


def test_scale_factor_is_one_draw_per_individual_within_its_bounds(monkeypatch: pytest.MonkeyPatch) -> None:
    """The same generator state with F in [0.2, 0.8] and with F = 0: the two mutants differ by
    ``F_i (x_r1 - x_r2)``, one ``F_i`` for all keys of an individual."""
    seed = 4
    spread, _ = solver_with(monkeypatch, KEYS, PARTNERS, (0.2, 0.8), seed)._offspring()
    donor, _ = solver_with(monkeypatch, KEYS, PARTNERS, (0.0, 0.0), seed)._offspring()
    difference = KEYS[PARTNERS[:, 0]] - KEYS[PARTNERS[:, 1]]
    assert (np.abs(difference) > 0.01).all()
    factors = (spread - donor) / difference
    f = factors[:, :1]
    np.testing.assert_allclose(factors, np.broadcast_to(f, factors.shape), rtol=1e-9)
    assert ((f >= 0.2) & (f <= 0.8)).all()
    assert len(np.unique(np.round(f, 12))) == len(KEYS)
