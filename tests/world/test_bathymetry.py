"""A seabed from a NetCDF grid (issue 16): GEBCO-style elevation or depth positive down; cells
shallower than the clearance count as land, waypoints and paths keep the clearance above the
seabed, and a vehicle deeper than it runs aground."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from auv_mission.common.currents import LambField
from auv_mission.common.path_problem import path_problem_from_dict
from auv_mission.common.scenario import Scenario
from auv_mission.common.validation import InputError
from auv_mission.services.path_planner.planner import plan_path
from auv_mission.services.vehicle.flight import Terrain, fly
from auv_mission.services.world.model import build_world

LAT = np.arange(-34.95, -34.749, 0.005)
LON = np.arange(138.38, 138.601, 0.005)


def write_gebco(path: Path, depth_of: object, as_depth: bool = False) -> Path:
    """A GEBCO-like grid (``elevation``, int16 metres, negative below the sea), or ``depth``
    positive down; ``depth_of(lat, lon)`` gives the seabed's depth."""
    glat, glon = np.meshgrid(LAT, LON, indexing="ij")
    depth = np.asarray(depth_of(glat, glon))  # type: ignore[operator]
    with netCDF4.Dataset(path, "w") as ds:
        for name, values, units in (("lat", LAT, "degrees_north"), ("lon", LON, "degrees_east")):
            ds.createDimension(name, len(values))
            var = ds.createVariable(name, "f8", (name,))
            var.units = units
            var[:] = values
        if as_depth:
            var = ds.createVariable("depth", "f4", ("lat", "lon"))
            var.positive, var.units = "down", "m"
            var[:] = depth
        else:
            var = ds.createVariable("elevation", "i2", ("lat", "lon"))
            var.units, var.standard_name = "m", "height_above_mean_sea_level"
            var[:] = np.round(-depth)
    return path


def bank(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """30 m of water, with a 3 m bank over the box's western third."""
    return np.where(lon < 138.47, 3.0, 30.0)


def scenario_over(path: Path, clearance_m: float = 5.0) -> Scenario:
    base = Scenario(seed=2)
    return replace(base, map=replace(base.map, bathymetry=str(path), seabed_clearance_m=clearance_m))


@pytest.mark.parametrize("as_depth", [False, True])
def test_a_bank_shallower_than_the_clearance_is_land_and_waypoints_keep_above_the_seabed(
    tmp_path: Path, as_depth: bool
) -> None:
    world = build_world(scenario_over(write_gebco(tmp_path / "gebco.nc", bank, as_depth)))
    sea = world.seamap
    assert sea.seabed_m is not None
    x_c = (np.arange(sea.shape[1]) + 0.5) * sea.cell_m
    _lat, lon = world.frame.to_geographic(x_c, np.full_like(x_c, 5000.0))
    west = lon < 138.465
    assert not sea.navigable[:, west].any()  # the bank counts as land
    plain = build_world(Scenario(seed=2))
    assert sea.navigable.sum() < plain.seamap.navigable.sum()
    row, col, _ = sea.cell_of(world.nodes_m[:, 0], world.nodes_m[:, 1])
    assert (world.nodes_m[:, 2] <= sea.seabed_m[row, col] - 5.0 + 1e-9).all()  # waypoints above it


def test_a_path_keeps_the_clearance_above_the_seabed_and_goes_round_a_shoal() -> None:
    rows, cols = 40, 40  # 50 m cells over 2 km: 30 m of water, a 3 m shoal in the middle
    seabed = np.full((rows, cols), 30.0)
    seabed[10:30, 15:25] = 3.0
    problem = path_problem_from_dict(
        {
            "start": [100.0, 1000.0, 20.0],
            "goal": [1900.0, 1000.0, 20.0],
            "speed_mps": 2.0,
            "bounds": {"x_m": [0.0, 2000.0], "y_m": [0.0, 2000.0], "z_m": [0.0, 100.0]},
            "currents": LambField(np.zeros((0, 2)), np.zeros(0), np.zeros(0)).to_dict(),
            "seabed": {
                "origin_m": [0.0, 0.0],
                "cell_m": 50.0,
                "depth_m": seabed.tolist(),
                "clearance_m": 5.0,
            },
        }
    )
    result = plan_path(problem, np.random.default_rng(0))
    assert result.feasible
    p = result.points
    assert (p[:, 2] <= problem.deepest_m(p[:, 0], p[:, 1]) + 1e-9).all()
    col, row = (p[:, 0] // 50).astype(int).clip(0, 39), (p[:, 1] // 50).astype(int).clip(0, 39)
    assert not (seabed[row, col] < 5.0).any()  # round the shoal, not over it
    deep = dict(problem.to_dict())
    deep["start"], deep["goal"] = [100.0, 1000.0, 28.0], [1900.0, 1000.0, 28.0]
    with_start_too_deep = path_problem_from_dict(deep)
    broken = plan_path(with_start_too_deep, np.random.default_rng(0))
    assert not broken.feasible  # 28 m over 30 m of water breaks the 5 m clearance
    assert any(b["limit"] == "depth" for b in broken.binding)


def test_a_vehicle_deeper_than_the_seabed_runs_aground() -> None:
    seabed = np.full((10, 10), 20.0, dtype=np.float32)
    terrain = Terrain(
        LambField(np.zeros((0, 2)), np.zeros(0), np.zeros(0)),
        np.ones((10, 10), dtype=bool),
        50.0,
        np.zeros((0, 3)),
        np.zeros(0),
        np.zeros(0),
        seabed,
    )
    shallow = fly(np.array([[25.0, 25.0, 10.0], [475.0, 25.0, 10.0]]), terrain, 2.0, 0.0)
    assert shallow.outcome == "arrived"
    dives = fly(np.array([[25.0, 25.0, 10.0], [475.0, 25.0, 30.0]]), terrain, 2.0, 0.0)
    assert dives.outcome == "land"


def test_a_seabed_file_without_a_seabed_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "nothing.nc"
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("lat", 2)
        ds.createVariable("temperature", "f4", ("lat",))[:] = [1.0, 2.0]
    with pytest.raises(InputError, match="holds no seabed grid") as error:
        build_world(scenario_over(path))
    assert error.value.field == "map.bathymetry"
