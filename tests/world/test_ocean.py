"""Random current fields (12 Lamb vortices) and the vehicle's estimate."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from auv_mission.common.currents import lamb_peak_speed_mps
from auv_mission.common.scenario import CurrentsConfig, VortexSpec
from auv_mission.services.world.ocean import estimated_field, true_field


def test_random_field_as_in_the_paper() -> None:
    cfg = CurrentsConfig()
    field = true_field(cfg, 10_000.0, 10_000.0, np.random.default_rng(5))
    assert field.count == 12
    assert ((field.radii_m >= 300.0) & (field.radii_m <= 1000.0)).all()
    assert (field.centers_m >= -1000.0).all()
    assert (field.centers_m <= 11_000.0).all()
    assert (np.sign(field.strengths_m2ps) != 0).all()
    peak = field.max_speed_on_grid(np.linspace(0, 10_000, 400), np.linspace(0, 10_000, 400))
    assert peak <= cfg.max_speed_mps * 1.02  # checked on a 200 x 200 grid; a finer one may see 2% more


@pytest.mark.parametrize("seed", range(20))
def test_cap_keeps_the_current_below_the_vehicle(seed: int) -> None:
    cfg = replace(CurrentsConfig(), peak_speed_mps=(0.8, 1.5), max_speed_mps=0.9)
    field = true_field(cfg, 10_000.0, 10_000.0, np.random.default_rng(seed))
    peak = field.max_speed_on_grid(np.linspace(0, 10_000, 200), np.linspace(0, 10_000, 200))
    assert peak == pytest.approx(0.9, rel=1e-9)  # strong vortices: scaled down exactly to the cap
    # Each vortex alone stays within the range it was drawn from (before the scaling).
    assert (lamb_peak_speed_mps(field.strengths_m2ps, field.radii_m) <= 1.5 + 1e-9).all()


def test_listed_vortices_are_used_as_given() -> None:
    cfg = replace(CurrentsConfig(), vortices=(VortexSpec((100.0, 200.0), 300.0, -800.0),))
    field = true_field(cfg, 1000.0, 1000.0, np.random.default_rng(0))
    assert field.count == 1
    assert field.centers_m.tolist() == [[100.0, 200.0]]
    assert field.strengths_m2ps.tolist() == [-800.0]


def test_estimate_is_close_but_not_equal() -> None:
    cfg = CurrentsConfig()
    truth = true_field(cfg, 10_000.0, 10_000.0, np.random.default_rng(1))
    known = estimated_field(truth, cfg, np.random.default_rng(2))
    assert known.count == truth.count
    offsets = np.linalg.norm(known.centers_m - truth.centers_m, axis=1)
    assert 0.0 < offsets.mean() < 4 * cfg.estimate_center_sigma_m
    exact = estimated_field(
        truth,
        replace(cfg, estimate_center_sigma_m=0.0, estimate_radius_sigma=0.0, estimate_strength_sigma=0.0),
        np.random.default_rng(2),
    )
    np.testing.assert_array_equal(exact.centers_m, truth.centers_m)
    np.testing.assert_array_equal(exact.strengths_m2ps, truth.strengths_m2ps)
