"""B-spline paths (eq. 8)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from auv_mission.services.path_planner.bspline import basis_matrix, clamped_knots, curves


@settings(max_examples=30, deadline=None)
@given(inner=st.integers(0, 8), samples=st.integers(2, 200), seed=st.integers(0, 2**31 - 1))
def test_curves_join_the_waypoints_and_match_scipy(inner: int, samples: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    start, goal = rng.uniform(0, 3500, 3), rng.uniform(0, 3500, 3)
    control = rng.uniform(0, 3500, (4, inner, 3))
    points = curves(control, start, goal, samples)
    assert points.shape == (4, samples, 3)
    np.testing.assert_allclose(points[:, 0], np.broadcast_to(start, (4, 3)), atol=1e-9)
    np.testing.assert_allclose(points[:, -1], np.broadcast_to(goal, (4, 3)), atol=1e-9)
    full = np.concatenate([start[None], control[1], goal[None]])
    k = min(3, len(full) - 1)
    reference = BSpline(clamped_knots(len(full), k), full, k)(np.linspace(0, 1, samples))
    np.testing.assert_allclose(points[1], reference, atol=1e-8)


def test_basis_is_a_partition_of_unity_and_cached() -> None:
    b = basis_matrix(7, 101)
    np.testing.assert_allclose(b.sum(axis=1), 1.0)
    assert (b >= -1e-15).all()
    assert basis_matrix(7, 101) is b
    with pytest.raises(ValueError, match="read-only"):
        b[0, 0] = 2.0
    with pytest.raises(ValueError, match="at least 2"):
        basis_matrix(1, 10)


def test_evenly_spaced_control_points_on_the_line_give_the_line() -> None:
    start, goal = np.array([100.0, 200.0, 10.0]), np.array([2100.0, 1200.0, 60.0])
    inner = np.linspace(start, goal, 7)[1:-1]
    points = curves(inner, start, goal, 60)[0]
    direction = (goal - start) / np.linalg.norm(goal - start)
    offsets = points - start
    across = offsets - np.outer(offsets @ direction, direction)
    np.testing.assert_allclose(across, 0.0, atol=1e-9)
    assert np.all(np.diff(offsets @ direction) > 0)  # moves steadily from start to goal
