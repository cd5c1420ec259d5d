"""A whole mission through a current read from a NetCDF file that turns within the mission
(issue 16): the vehicle is on time, and its expected edge times are the legs through the
current as it is when each route is planned."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import netCDF4
import numpy as np

from auv_mission.common.expected_times import straight_leg_times_s
from auv_mission.common.geo import LocalFrame
from auv_mission.common.scenario import Scenario
from auv_mission.inprocess import fly_in_process
from auv_mission.services.world.model import build_world

PERIOD_S = 4 * 3600.0
"""A short tide, so that it turns within a two-hour mission."""


def write_tide(path: Path) -> Path:
    """A CF file over the paper's box: a stream of 0.5 m/s along the gulf (north-north-east)
    that turns every two hours, half-hourly for three hours, HYCOM names."""
    lat, lon = np.arange(-34.95, -34.74, 0.025), np.arange(138.38, 138.61, 0.025)
    hours = np.arange(0.0, 3.01, 0.5)
    phase = np.cos(2.0 * np.pi * hours * 3600.0 / PERIOD_S)
    with netCDF4.Dataset(path, "w") as ds:
        for name, values, units in (
            ("time", hours, "hours since 2026-06-01"),
            ("lat", lat, "degrees_north"),
            ("lon", lon, "degrees_east"),
        ):
            ds.createDimension(name, len(values))
            var = ds.createVariable(name, "f8", (name,))
            var.units = units
            var[:] = values
        for name, speed in (("water_u", 0.2), ("water_v", 0.45)):
            var = ds.createVariable(name, "f4", ("time", "lat", "lon"))
            var.units = "m/s"
            var[:] = speed * phase[:, None, None] * np.ones((len(hours), len(lat), len(lon)))
    return path


def test_a_mission_through_a_turning_tide_prices_its_edges_at_the_time_it_plans(tmp_path: Path) -> None:
    base = Scenario(seed=4)
    scenario = replace(
        base,
        currents=replace(base.currents, netcdf=str(write_tide(tmp_path / "tide.nc"))),
        mission=replace(base.mission, time_budget_s=3600.0),  # a short mission: the test is about the times
    )
    summary = fly_in_process(scenario)
    assert summary["success"]
    world = build_world(scenario)
    assert not world.currents.steady
    m = scenario.map
    assert world.frame == LocalFrame(m.center_lat_deg, m.center_lon_deg, m.width_m, m.height_m)
    problem = world.route_problem()
    first = summary["routes"][0]
    edges = {(min(a, b), max(a, b)): e for e, (a, b) in enumerate(problem.edges.tolist())}

    def priced(route: dict[str, object], time_s: float) -> np.ndarray:
        there, back = straight_leg_times_s(problem, world.currents_known, depart_s=time_s)
        nodes = list(route["nodes"])  # type: ignore[call-overload]
        out = []
        for a, b in itertools.pairwise(nodes):
            e = edges[(min(a, b), max(a, b))]
            out.append((there if int(problem.edges[e, 0]) == a else back)[e] + problem.duration_s[e])
        return np.array(out)

    times = np.array(first["edge_times_s"])
    np.testing.assert_allclose(times, priced(first, 0.0), rtol=1e-6)  # the tide at the start
    assert np.abs(times - priced(first, PERIOD_S / 2)).max() > 10.0  # not the turned tide
