"""Local metres and latitude/longitude."""

from __future__ import annotations

import numpy as np
import pytest

from auv_mission.common.geo import LocalFrame, radii_of_curvature_m

FRAME = LocalFrame(-34.85, 138.49, 10_000.0, 10_000.0)


def test_origin_is_the_south_west_corner() -> None:
    x, y = FRAME.to_local(-34.85, 138.49)
    assert (float(x), float(y)) == pytest.approx((5000.0, 5000.0))
    west, east, south, north = FRAME.bounds_deg()
    x, y = FRAME.to_local([south, north], [west, east])
    np.testing.assert_allclose(x, [0.0, 10_000.0], atol=1e-6)
    np.testing.assert_allclose(y, [0.0, 10_000.0], atol=1e-6)
    assert west < 138.49 < east
    assert south < -34.85 < north


def test_round_trip() -> None:
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1000, 11_000, 1000), rng.uniform(-1000, 11_000, 1000)
    lat, lon = FRAME.to_geographic(x, y)
    x2, y2 = FRAME.to_local(lat, lon)
    np.testing.assert_allclose(x2, x, atol=1e-6)
    np.testing.assert_allclose(y2, y, atol=1e-6)


def test_scale_matches_the_standard_meridian_arc_series() -> None:
    """Length of a degree of latitude: 111132.954 - 559.822 cos 2phi + 1.175 cos 4phi (WGS84)."""
    phi = np.radians(34.85)
    expected = 111_132.954 - 559.822 * np.cos(2 * phi) + 1.175 * np.cos(4 * phi)
    meridional, _ = radii_of_curvature_m(-34.85)
    assert np.radians(1.0) * meridional == pytest.approx(expected, abs=1.0)
    _, y0 = FRAME.to_local(-34.85, 138.49)
    _, y1 = FRAME.to_local(-33.85, 138.49)
    assert float(y1 - y0) == pytest.approx(expected, abs=1.0)
