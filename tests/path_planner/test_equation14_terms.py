"""Eq. 14 term by term: ``services/path_planner/cost.py: PathEvaluator.evaluate``.

Each case is a hand-built sampled path (not a planned one) that breaks exactly one limit of the
paper's vehicle (section 3.3: depth 0-100 m, surge 2.7 m/s, sway +-0.5 m/s, pitch 20 deg, yaw
rate 17 deg/s) or one safety rule (a current that beats the vehicle, land, an obstacle) by an
amount worked out here by hand. That term must equal it, in natural units and as the mean over
the path's samples or pieces (module docstring of cost.py), every other term must be exactly 0,
and the cost must be the travel time plus that term times its weight ``Q`` (``C = T + sum Q f``).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from auv_mission.common.currents import LAMB_PEAK_FACTOR
from auv_mission.common.path_problem import PathProblem, path_problem_from_dict
from auv_mission.services.path_planner.cost import TERMS, WEIGHTS, PathCosts, PathEvaluator

SPEED = 2.0
U_MAX, V_MAX = 2.7, 0.5
THETA_MAX = math.radians(20.0)
YAW_RATE_MAX = math.radians(17.0)
SAFETY_TERMS = {"depth", "current", "land", "obstacle"}


def problem(size_m: float = 20000.0, **extra: Any) -> PathProblem:
    """A path problem with the paper's limits (no ``limits`` given: the defaults)."""
    document: dict[str, Any] = {
        "start": [100.0, 100.0, 50.0],
        "goal": [size_m - 100.0, size_m - 100.0, 50.0],
        "speed_mps": SPEED,
        "bounds": {"x_m": [0.0, size_m], "y_m": [0.0, size_m], "z_m": [0.0, 100.0]},
        **extra,
    }
    return path_problem_from_dict(document)


def uniform(east: float, north: float) -> dict[str, Any]:
    return {"currents": {"uniform_mps": [east, north]}}


def east_line(x0: float, x1: float, samples: int, y: float = 1000.0, z: float = 50.0) -> NDArray[np.float64]:
    x = np.linspace(x0, x1, samples)
    return np.column_stack([x, np.full(samples, y), np.full(samples, z)])


def evaluate(p: PathProblem, points: NDArray[np.float64]) -> PathCosts:
    return PathEvaluator(p).evaluate(points[np.newaxis])


def assert_only(costs: PathCosts, term: str, value: float, time_s: float) -> None:
    """``term`` is ``value``, every other term exactly 0, and ``C = T + Q value``."""
    terms = dict(zip(TERMS, costs.violations[0].tolist(), strict=True))
    assert terms[term] == pytest.approx(value, rel=1e-9, abs=1e-12)
    assert value > 0.0
    assert {k: v for k, v in terms.items() if k != term} == dict.fromkeys(set(TERMS) - {term}, 0.0)
    assert float(costs.time_s[0]) == pytest.approx(time_s, rel=1e-9)
    q = float(WEIGHTS[TERMS.index(term)])
    assert float(costs.cost[0]) == pytest.approx(time_s + q * value, rel=1e-9)
    assert bool(costs.safe[0]) == (term not in SAFETY_TERMS)


def test_a_path_that_breaks_nothing_has_no_violation() -> None:
    costs = evaluate(problem(), east_line(1000.0, 2000.0, 11))
    np.testing.assert_array_equal(costs.violations, 0.0)
    assert float(costs.cost[0]) == pytest.approx(1000.0 / SPEED, rel=1e-12)


def test_depth_below_z_max_is_the_mean_excess_over_the_samples() -> None:
    """z from 90 to 130 m in 4 m steps over 1 km (pitch 2.3 deg): excess 0,0,0,2,6,...,30 m."""
    points = east_line(1000.0, 2000.0, 11)
    points[:, 2] = np.linspace(90.0, 130.0, 11)
    excess = [max(90.0 + 4.0 * k - 100.0, 0.0) for k in range(11)]
    assert sum(excess) == 128.0
    assert_only(evaluate(problem(), points), "depth", 128.0 / 11, math.hypot(1000.0, 40.0) / SPEED)


def test_depth_above_z_min_is_the_height_above_the_surface() -> None:
    points = east_line(1000.0, 2000.0, 11, z=-5.0)
    assert_only(evaluate(problem(), points), "depth", 5.0, 1000.0 / SPEED)


def test_surge_over_u_max_in_a_following_current() -> None:
    """1 m/s along an eastward leg: surge V + c = 3.0 m/s, 0.3 over the limit on every piece."""
    costs = evaluate(problem(**uniform(1.0, 0.0)), east_line(1000.0, 2000.0, 11))
    assert_only(costs, "surge", 3.0 - U_MAX, 1000.0 / (SPEED + 1.0))


def test_surge_is_a_mean_over_the_pieces() -> None:
    """East with the 1 m/s current (surge 3.0), then back west against it (surge 1.0): half the
    pieces break the limit. The turn takes 67 s, far below the yaw-rate limit."""
    there = east_line(1000.0, 2000.0, 11)
    back = east_line(2000.0, 1000.0, 11)[1:]
    costs = evaluate(problem(**uniform(1.0, 0.0)), np.vstack([there, back]))
    assert_only(costs, "surge", (3.0 - U_MAX) * 10 / 20, 1000.0 / 3.0 + 1000.0 / 1.0)


@pytest.mark.parametrize("north_mps", [1.2, -1.2])
def test_sway_outside_its_limits_in_a_cross_current(north_mps: float) -> None:
    """1.2 m/s across an eastward leg: the vehicle crabs, ground speed sqrt(V^2 - c^2) = 1.6, and
    sway is the current along body y, ``-c s / V`` = -+0.96 m/s: 0.46 outside [-0.5, 0.5]."""
    c = north_mps
    s = math.sqrt(SPEED**2 - c**2)
    sway = -c * s / SPEED
    assert abs(sway) == pytest.approx(0.96)
    assert SPEED - c * c / SPEED < U_MAX  # the surge is V + c.x_b = V - c^2 / V
    costs = evaluate(problem(**uniform(0.0, c)), east_line(1000.0, 2000.0, 11))
    assert_only(costs, "sway", abs(sway) - V_MAX, 1000.0 / s)


@pytest.mark.parametrize("down", [True, False])
def test_pitch_over_theta_max_on_a_30_degree_leg(down: bool) -> None:
    """A 30 deg dive (or climb) in still water: |pitch| - 20 deg = 10 deg on every piece."""
    rise = 100.0 * math.tan(math.radians(30.0))
    points = east_line(1000.0, 1100.0, 11)
    points[:, 2] = np.linspace(20.0, 20.0 + rise, 11) if down else np.linspace(20.0 + rise, 20.0, 11)
    assert_only(evaluate(problem(), points), "pitch", math.radians(10.0), math.hypot(100.0, rise) / SPEED)


def test_yaw_rate_over_its_limit_on_a_tight_arc() -> None:
    """A regular polygon on a 4 m circle, 20 deg a piece: the yaw turns 20 deg over the time
    between two piece midpoints, one chord ``2 R sin(10 deg)`` at the water speed."""
    radius, step = 4.0, math.radians(20.0)
    angles = np.arange(11) * step
    points = np.column_stack(
        [1000.0 + radius * np.cos(angles), 1000.0 + radius * np.sin(angles), np.full(11, 50.0)]
    )
    chord = 2.0 * radius * math.sin(step / 2.0)
    rate = step / (chord / SPEED)
    assert rate > YAW_RATE_MAX
    assert_only(evaluate(problem(), points), "yaw_rate", rate - YAW_RATE_MAX, 10 * chord / SPEED)


def test_current_term_is_the_share_of_pieces_the_current_makes_impossible() -> None:
    """Radially out of one strong Lamb vortex (peak 4 m/s at 112 m): the flow is across the leg,
    so a piece is impossible where the current exceeds V. Six short pieces near the core are,
    three long ones far out (current 0.06-0.30 m/s) are not."""
    x0, y0, radius = 5000.0, 5000.0, 100.0
    strength = 4.0 * radius / LAMB_PEAK_FACTOR
    offsets = [50.0, 70.0, 90.0, 110.0, 130.0, 150.0, 170.0, 4000.0, 8000.0, 12000.0]
    points = np.array([[x0 + r, y0, 50.0] for r in offsets])
    vortex = {"lamb_vortices": [{"center": [x0, y0], "radius_m": radius, "strength": strength}]}

    def speed_at(r: float) -> float:  # eq. 5 on the line through the centre: all of it across
        return strength / (2.0 * math.pi * r) * (1.0 - math.exp(-(r * r) / radius**2))

    time_s, impossible = 0.0, 0
    for a, b in itertools.pairwise(offsets):
        c = speed_at(0.5 * (a + b))
        if c > SPEED:
            impossible += 1
            time_s += (b - a) / (0.1 * SPEED)  # priced at a tenth of the speed
        else:
            assert c * math.sqrt(SPEED**2 - c**2) / SPEED < V_MAX  # crabbing, within the sway limit
            time_s += (b - a) / math.sqrt(SPEED**2 - c**2)
    assert impossible == 6
    costs = evaluate(problem(currents=vortex), points)
    assert_only(costs, "current", impossible / (len(offsets) - 1), time_s)


def test_land_term_is_the_share_of_inner_samples_on_land() -> None:
    """A land square 420-780 m under a leg sampled every 100 m from x = 50: of the 9 inner
    samples, x = 450, 550, 650, 750 are on it (the end samples are never counted)."""
    land = [[[420.0, 420.0], [780.0, 420.0], [780.0, 780.0], [420.0, 780.0]]]
    points = east_line(50.0, 1050.0, 11, y=600.0)
    assert_only(evaluate(problem(2000.0, land=land), points), "land", 4 / 9, 1000.0 / SPEED)


def test_land_term_counts_inner_samples_outside_the_bounds() -> None:
    """A leg from x = 1400 to 2400 m in a 2 km box: inner samples 2100, 2200, 2300 are outside."""
    points = east_line(1400.0, 2400.0, 11)
    assert_only(evaluate(problem(2000.0), points), "land", 3 / 9, 1000.0 / SPEED)


def test_obstacle_term_is_the_mean_deepest_relative_penetration() -> None:
    """Samples every 100 m (half a step h = 50 m) past a sphere of 100 m 30 m off the leg and
    through a sphere of 50 m: per sample ``max(0, max_k (r_k + h - d_k) / r_k)``."""
    spheres = [((1000.0, 1030.0, 50.0), 100.0), ((1300.0, 1000.0, 50.0), 50.0)]
    obstacles = [{"center": list(c), "radius_m": r} for c, r in spheres]
    points = east_line(500.0, 1500.0, 11)
    half_step = 50.0
    per_sample = []
    for x, y, z in points.tolist():
        depths = [(r + half_step - math.dist((x, y, z), c)) / r for c, r in spheres]
        per_sample.append(max(0.0, *depths))
    # 0.456 at x = 900 and 1100, 1.2 at 1000 (the big sphere), 2.0 at 1300 (the small one).
    assert per_sample[8] == pytest.approx(2.0)
    assert per_sample[5] == pytest.approx(1.2)
    value = sum(per_sample) / len(per_sample)
    assert_only(evaluate(problem(obstacles=obstacles), points), "obstacle", value, 1000.0 / SPEED)
