"""Separation measured on flown tracks: held positions, launch and recovery, exempt areas."""

from __future__ import annotations

import numpy as np
import pytest

from auv_mission.services.fleet.separation import Track, separation


def line(t0: float, t1: float, a: list[float], b: list[float], step_s: float = 10.0) -> Track:
    times = np.arange(t0, t1 + 1e-9, step_s)
    f = (times - t0) / (t1 - t0)
    return Track(times, np.array(a) + f[:, None] * (np.array(b) - np.array(a)))


def test_crossing_tracks_lose_separation_only_where_close_at_the_same_time() -> None:
    east = line(0.0, 1000.0, [0.0, 500.0, 10.0], [2000.0, 500.0, 10.0])  # (1000, 500) at t = 500
    north = line(0.0, 1000.0, [1000.0, -500.0, 10.0], [1000.0, 1500.0, 10.0])  # there at t = 500
    apart = separation({"a": east, "b": north}, 50.0, period_s=1.0)
    assert apart.min_m == pytest.approx(0.0, abs=1e-6)
    times = [t for t, *_ in apart.losses]
    assert min(times) > 480.0
    assert max(times) < 520.0
    late = line(600.0, 1600.0, [1000.0, -500.0, 10.0], [1000.0, 1500.0, 10.0])  # 100 s later
    assert separation({"a": east, "b": late}, 50.0).losses == []


def test_a_vehicle_counts_only_while_in_the_water_and_outside_the_exempt_area() -> None:
    first = line(0.0, 500.0, [0.0, 0.0, 0.0], [1000.0, 0.0, 0.0])
    second = line(600.0, 1100.0, [0.0, 0.0, 0.0], [1000.0, 0.0, 0.0])  # launched after the first is home
    assert separation({"a": first, "b": second}, 50.0).min_m == np.inf
    together = line(0.0, 500.0, [0.0, 30.0, 0.0], [1000.0, 30.0, 0.0])
    assert len(separation({"a": first, "b": together}, 50.0).losses) > 0
    start_only = line(0.0, 10.0, [0.0, 30.0, 0.0], [0.0, 30.0, 0.0])  # waits at the shared start
    apart = separation(
        {"a": first, "b": start_only}, 50.0, exempt_points_m=np.array([[0.0, 0.0, 0.0]]), exempt_m=50.0
    )
    assert apart.losses == []
