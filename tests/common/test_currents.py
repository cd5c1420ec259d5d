"""Eq. 5: the Lamb-vortex current field."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auv_mission.common.currents import LAMB_PEAK_FACTOR, LambField, lamb_peak_speed_mps


def single(x0: float = 0.0, y0: float = 0.0, radius: float = 100.0, strength: float = 1000.0) -> LambField:
    return LambField(np.array([[x0, y0]]), np.array([radius]), np.array([strength]))


def test_eq5_against_hand_computed_values() -> None:
    field = single()
    # At (100, 0): r^2 = 1e4, bracket = (1 - e^-1) / 1e4; v = 1000 * 100 * bracket / (2 pi).
    u, v = field.velocity(100.0, 0.0)
    assert float(u) == pytest.approx(0.0, abs=1e-15)
    assert float(v) == pytest.approx(1000 * 100 * (1 - np.exp(-1.0)) / 1e4 / (2 * np.pi), rel=1e-12)
    assert float(v) == pytest.approx(1.0060511, rel=1e-7)
    # At (0, 50): r^2 = 2500, u = -1000 * 50 * (1 - e^-0.25) / 2500 / (2 pi) = -0.704099.
    u, v = field.velocity(0.0, 50.0)
    assert float(u) == pytest.approx(-0.7040990, rel=1e-6)
    assert float(v) == pytest.approx(0.0, abs=1e-15)


def test_positive_strength_turns_counter_clockwise_and_centre_is_still() -> None:
    field = single(x0=500.0, y0=200.0)
    u, v = field.velocity(np.array([600.0, 500.0, 400.0, 500.0]), np.array([200.0, 300.0, 200.0, 200.0]))
    assert v[0] > 0
    assert u[1] < 0
    assert v[2] < 0
    assert u[3] == 0.0
    assert v[3] == 0.0
    assert np.isfinite(u).all()


def test_superposition_is_the_sum_of_the_vortices() -> None:
    a = single(0.0, 0.0, 120.0, 900.0)
    b = single(300.0, -50.0, 250.0, -1500.0)
    both = LambField(
        np.vstack([a.centers_m, b.centers_m]),
        np.concatenate([a.radii_m, b.radii_m]),
        np.concatenate([a.strengths_m2ps, b.strengths_m2ps]),
        uniform_mps=(0.1, -0.2),
    )
    x, y = np.meshgrid(np.linspace(-500, 800, 17), np.linspace(-400, 400, 13))
    ua, va = a.velocity(x, y)
    ub, vb = b.velocity(x, y)
    u, v = both.velocity(x, y)
    np.testing.assert_allclose(u, ua + ub + 0.1, atol=1e-12)
    np.testing.assert_allclose(v, va + vb - 0.2, atol=1e-12)


def test_peak_speed_factor() -> None:
    field = single(radius=250.0, strength=2000.0)
    r = np.linspace(1.0, 2000.0, 200_001)
    u, v = field.velocity(r, 0.0)
    speed = np.hypot(u, v)
    assert speed.max() == pytest.approx(LAMB_PEAK_FACTOR * 2000.0 / 250.0, rel=1e-9)
    assert r[np.argmax(speed)] == pytest.approx(1.1209 * 250.0, rel=1e-3)
    assert float(lamb_peak_speed_mps(-2000.0, 250.0)) == pytest.approx(speed.max(), rel=1e-9)


def test_grid_shape_and_point_forms_agree() -> None:
    rng = np.random.default_rng(3)
    field = LambField(rng.uniform(0, 1000, (5, 2)), rng.uniform(50, 300, 5), rng.uniform(-900, 900, 5))
    x = np.linspace(0, 1000, 7)
    y = np.linspace(0, 500, 4)
    u, v = field.on_grid(x, y)
    assert u.shape == (4, 7)
    points = np.array([[x[2], y[3], 40.0]])
    np.testing.assert_allclose(field.velocity_at(points)[0], [u[3, 2], v[3, 2]], rtol=1e-12)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    count=st.integers(1, 12),
)
def test_field_is_divergence_free(seed: int, count: int) -> None:
    """du/dx + dv/dy = 0 by central differences, relative to the field's shear."""
    rng = np.random.default_rng(seed)
    field = LambField(
        rng.uniform(0, 3500, (count, 2)), rng.uniform(100, 800, count), rng.uniform(-3000, 3000, count)
    )
    x, y = np.meshgrid(np.linspace(0, 3500, 40), np.linspace(0, 3500, 40))
    h = 0.01
    du_dx = (field.velocity(x + h, y)[0] - field.velocity(x - h, y)[0]) / (2 * h)
    dv_dy = (field.velocity(x, y + h)[1] - field.velocity(x, y - h)[1]) / (2 * h)
    du_dy = (field.velocity(x, y + h)[0] - field.velocity(x, y - h)[0]) / (2 * h)
    shear = np.abs(du_dy).max()
    assert np.abs(du_dx + dv_dy).max() <= 1e-6 * max(shear, 1e-9) + 1e-10


def test_rejects_bad_vortices() -> None:
    with pytest.raises(ValueError, match="radii"):
        LambField(np.zeros((1, 2)), np.array([0.0]), np.array([1.0]))
    with pytest.raises(ValueError, match="differ in length"):
        LambField(np.zeros((2, 2)), np.array([1.0]), np.array([1.0]))


def test_to_dict_is_the_path_problem_currents_object() -> None:
    field = single(10.0, 20.0, 300.0, 800.0)
    assert field.to_dict() == {
        "lamb_vortices": [{"center": [10.0, 20.0], "radius_m": 300.0, "strength": 800.0}]
    }
