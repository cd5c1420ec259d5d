"""Random current fields as in the paper (12 Lamb vortices, eq. 5) and the vehicle's estimate.

The paper draws "a random distribution of 12 Lamb vortices" without giving ranges; ours are in
:class:`auv_mission.common.scenario.CurrentsConfig` and docs/world.md. The one rule that matters for the
planners is that the current never beats the vehicle: the sum is capped at ``max_speed_mps``.
"""

from __future__ import annotations

import numpy as np

from auv_mission.common.currents import LAMB_PEAK_FACTOR, LambField
from auv_mission.common.scenario import CurrentsConfig

CAP_GRID = 200
"""Points per side of the grid on which the field's peak speed is checked against the cap."""


def true_field(cfg: CurrentsConfig, width_m: float, height_m: float, rng: np.random.Generator) -> LambField:
    """The true current: the listed vortices, or ``cfg.count`` random ones (capped, see above)."""
    if cfg.vortices:
        return LambField(
            np.array([v.center_m for v in cfg.vortices], dtype=float),
            np.array([v.radius_m for v in cfg.vortices], dtype=float),
            np.array([v.strength_m2ps for v in cfg.vortices], dtype=float),
            cfg.uniform_mps,
        )
    margin = cfg.center_margin_m
    centers = np.column_stack(
        [
            rng.uniform(-margin, width_m + margin, cfg.count),
            rng.uniform(-margin, height_m + margin, cfg.count),
        ]
    )
    radii = rng.uniform(*cfg.radius_m, cfg.count)
    peaks = rng.uniform(*cfg.peak_speed_mps, cfg.count)
    sense = rng.choice([-1.0, 1.0], cfg.count)
    field = LambField(centers, radii, sense * peaks * radii / LAMB_PEAK_FACTOR, cfg.uniform_mps)
    peak = field.max_speed_on_grid(np.linspace(0.0, width_m, CAP_GRID), np.linspace(0.0, height_m, CAP_GRID))
    if peak > cfg.max_speed_mps > 0.0 or cfg.max_speed_mps == 0.0:
        field = field.scaled(cfg.max_speed_mps / peak if peak > 0.0 else 0.0)
    return field


def estimated_field(truth: LambField, cfg: CurrentsConfig, rng: np.random.Generator) -> LambField:
    """What the vehicle knows of ``truth``: every vortex with Gaussian errors on its parameters.

    Centres move by ``N(0, estimate_center_sigma_m)`` per axis; radii and strengths are scaled by
    ``1 + N(0, sigma)`` with the relative sigmas (radii kept positive).
    """
    k = truth.count
    centers = truth.centers_m + rng.normal(0.0, cfg.estimate_center_sigma_m, (k, 2))
    radii = truth.radii_m * np.maximum(1.0 + rng.normal(0.0, cfg.estimate_radius_sigma, k), 0.1)
    strengths = truth.strengths_m2ps * (1.0 + rng.normal(0.0, cfg.estimate_strength_sigma, k))
    return LambField(centers, radii, strengths, truth.uniform_mps)
