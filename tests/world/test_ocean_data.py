"""Currents from NetCDF files (issue 16): files written here as ocean models write them (CF
attributes, HYCOM's packed shorts, Copernicus Marine's names, one with time) are read back to
the field they hold; what a file gets wrong is a clear error."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import netCDF4
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auv_mission.common.currents import GriddedField
from auv_mission.common.geo import LocalFrame
from auv_mission.common.path_problem import currents_from_dict
from auv_mission.common.scenario import Scenario
from auv_mission.common.validation import InputError
from auv_mission.services.world.model import currents_of
from auv_mission.services.world.ocean_data import OceanFile, read_currents

FRAME = LocalFrame(-34.85, 138.40, 10_000.0, 10_000.0)
"""The paper scenario's box, off Port Adelaide."""
LAT = np.arange(-35.0, -34.69, 0.04)  # 1/25 degree, beyond the box on every side
LON = np.arange(138.25, 138.56, 0.04)
DAY_S = 86_400.0


def east(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """A field linear in latitude and longitude (bilinear interpolation gives it exactly)."""
    return 0.3 + 2.0 * (lon - 138.4) - 1.0 * (lat + 34.85)


def north(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    return -0.2 + 1.5 * (lat + 34.85) + 0.5 * (lon - 138.4)


def write(
    path: Path,
    names: tuple[str, str] = ("u", "v"),
    standard: bool = True,
    packed: bool = False,
    depths: list[float] | None = None,
    hours: list[float] | None = None,
    units: str = "m/s",
    lat_name: str = "lat",
    lon_name: str = "lon",
    scale_in_time: list[float] | None = None,
) -> Path:
    """A NetCDF-4 file of the linear field on the grid (``hours``: a time axis, the field times
    ``scale_in_time``; ``depths``: layers, the field times 1, 1/2, 1/4, ...)."""
    with netCDF4.Dataset(path, "w") as ds:
        dims: list[str] = []
        if hours is not None:
            ds.createDimension("time", len(hours))
            t = ds.createVariable("time", "f8", ("time",))
            t.units, t.standard_name, t.calendar = "hours since 2026-03-01 00:00:00", "time", "standard"
            t[:] = hours
            dims.append("time")
        if depths is not None:
            ds.createDimension("depth", len(depths))
            d = ds.createVariable("depth", "f8", ("depth",))
            d.units, d.positive = "m", "down"
            d[:] = depths
            dims.append("depth")
        ds.createDimension(lat_name, len(LAT))
        ds.createDimension(lon_name, len(LON))
        la = ds.createVariable(lat_name, "f8", (lat_name,))
        la.units = "degrees_north"
        la[:] = LAT
        lo = ds.createVariable(lon_name, "f8", (lon_name,))
        lo.units = "degrees_east"
        lo[:] = LON
        dims += [lat_name, lon_name]
        glat, glon = np.meshgrid(LAT, LON, indexing="ij")
        for name, value, standard_name in (
            (names[0], east(glat, glon), "eastward_sea_water_velocity"),
            (names[1], north(glat, glon), "northward_sea_water_velocity"),
        ):
            layers = value[None] * (0.5 ** np.arange(len(depths)))[:, None, None] if depths else value
            times = scale_in_time if scale_in_time is not None else [1.0] * (len(hours) if hours else 0)
            data = np.stack([layers * k for k in times]) if hours is not None else layers
            if packed:  # HYCOM: shorts, 1 mm/s, -30000 for no data
                var = ds.createVariable(name, "i2", tuple(dims), fill_value=-30000)
                var.scale_factor, var.add_offset = 0.001, 0.0
                var.set_auto_maskandscale(True)
            else:
                var = ds.createVariable(name, "f4", tuple(dims), fill_value=np.float32(-9999.0))
            var.units = units
            if standard:
                var.standard_name = standard_name
            var[:] = data
    return path


def at(field: GriddedField, lat: np.ndarray, lon: np.ndarray, time_s: float = 0.0) -> np.ndarray:
    x, y = FRAME.to_local(lat, lon)
    return np.stack(field.velocity(x, y, time_s))


POINTS_LAT = np.array([-34.85, -34.88, -34.82, -34.895])
POINTS_LON = np.array([138.40, 138.36, 138.44, 138.35])


def test_a_cf_file_found_by_standard_name_is_read_back_to_its_field(tmp_path: Path) -> None:
    field = read_currents(OceanFile(str(write(tmp_path / "cf.nc", names=("east_vel", "north_vel")))), FRAME)
    assert field.steady
    got = at(field, POINTS_LAT, POINTS_LON)
    np.testing.assert_allclose(got[0], east(POINTS_LAT, POINTS_LON), atol=1e-5)
    np.testing.assert_allclose(got[1], north(POINTS_LAT, POINTS_LON), atol=1e-5)
    assert field.x_m[0] <= 0.0 <= 10_000.0 <= field.x_m[-1]  # cut to the box and a cell round it
    assert len(field.x_m) < len(LON)


def test_hycom_packed_shorts_are_unpacked_and_no_data_is_still_water(tmp_path: Path) -> None:
    path = write(
        tmp_path / "hycom.nc", names=("water_u", "water_v"), standard=False, packed=True, depths=[0.0, 10.0]
    )
    with netCDF4.Dataset(path, "a") as ds:  # one grid point of land: no data in any layer
        ds["water_u"][:, 4, 6] = np.ma.masked
    raw = netCDF4.Dataset(path)
    raw.set_auto_maskandscale(False)
    assert raw["water_u"].dtype == np.int16  # packed as HYCOM packs
    raw.close()
    field = read_currents(OceanFile(str(path), depth_m=0.0), FRAME)
    got = at(field, POINTS_LAT, POINTS_LON)
    np.testing.assert_allclose(got[0], east(POINTS_LAT, POINTS_LON), atol=2e-3)  # 1 mm/s packing
    mid = read_currents(OceanFile(str(path), depth_m=5.0), FRAME)  # halfway to the half-speed layer
    np.testing.assert_allclose(
        at(mid, POINTS_LAT, POINTS_LON)[1], 0.75 * north(POINTS_LAT, POINTS_LON), atol=2e-3
    )
    assert np.isfinite(field.u_mps).all()
    assert at(field, LAT[4:5], LON[6:7])[0] == pytest.approx(0.0)  # still water there


def test_copernicus_names_and_a_longitude_of_0_to_360(tmp_path: Path) -> None:
    path = write(
        tmp_path / "cmems.nc", names=("uo", "vo"), standard=False, lat_name="latitude", lon_name="longitude"
    )
    field = read_currents(OceanFile(str(path)), FRAME)
    np.testing.assert_allclose(at(field, POINTS_LAT, POINTS_LON)[0], east(POINTS_LAT, POINTS_LON), atol=1e-5)


def test_a_file_with_time_is_interpolated_in_time_from_its_first_time_or_the_start_given(
    tmp_path: Path,
) -> None:
    path = write(tmp_path / "tide.nc", hours=[0.0, 6.0, 12.0], scale_in_time=[1.0, -1.0, 1.0])
    field = read_currents(OceanFile(str(path)), FRAME)
    assert not field.steady
    np.testing.assert_allclose(field.times_s, [0.0, 6 * 3600.0, 12 * 3600.0])
    lat, lon = POINTS_LAT[:1], POINTS_LON[:1]
    u0 = east(lat, lon)
    np.testing.assert_allclose(at(field, lat, lon, 0.0)[0], u0, atol=1e-5)
    np.testing.assert_allclose(at(field, lat, lon, 3 * 3600.0)[0], 0.0, atol=1e-5)  # slack water
    np.testing.assert_allclose(at(field, lat, lon, 6 * 3600.0)[0], -u0, atol=1e-5)  # turned
    np.testing.assert_allclose(at(field, lat, lon, DAY_S)[0], u0, atol=1e-5)  # held after the last
    later = read_currents(OceanFile(str(path), start="2026-03-01T06:00:00Z"), FRAME)
    np.testing.assert_allclose(at(later, lat, lon, 0.0)[0], -u0, atol=1e-5)


@pytest.mark.parametrize(
    ("change", "field_name", "words"),
    [
        ({"names": ("a", "b"), "standard": False}, "currents.netcdf", "holds no sea water velocity"),
        ({"units": "cm/s"}, "currents.netcdf:u.units", "metres per second"),
    ],
)
def test_a_file_without_velocities_or_in_other_units_is_a_clear_error(
    tmp_path: Path, change: dict[str, object], field_name: str, words: str
) -> None:
    path = write(tmp_path / "bad.nc", **change)  # type: ignore[arg-type]
    with pytest.raises(InputError) as error:
        read_currents(OceanFile(str(path)), FRAME)
    assert error.value.field == field_name
    assert words in str(error.value)


def test_a_grid_that_does_not_cover_the_box_and_a_missing_file_are_clear_errors(tmp_path: Path) -> None:
    path = write(tmp_path / "cf.nc")
    far = LocalFrame(-34.85, 138.40, 60_000.0, 10_000.0)  # 60 km wide: beyond the grid's longitudes
    with pytest.raises(InputError, match="does not cover the map box") as error:
        read_currents(OceanFile(str(path)), far)
    assert error.value.field == "currents.netcdf:lon"
    with pytest.raises(InputError, match="no such file"):
        read_currents(OceanFile(str(tmp_path / "none.nc")), FRAME)
    (tmp_path / "text.nc").write_text("not a NetCDF file")
    with pytest.raises(InputError, match="cannot be read as NetCDF"):
        read_currents(OceanFile(str(tmp_path / "text.nc")), FRAME)


def test_a_scenario_takes_its_current_from_the_file_and_the_truth_from_another(tmp_path: Path) -> None:
    forecast = write(tmp_path / "forecast.nc")
    truth = write(tmp_path / "truth.nc", hours=[0.0, 12.0], scale_in_time=[2.0, 2.0])
    base = Scenario()
    scenario = replace(base, currents=replace(base.currents, netcdf=str(forecast), netcdf_truth=str(truth)))
    true, known = currents_of(scenario, FRAME)
    x, y = FRAME.to_local(POINTS_LAT, POINTS_LON)
    np.testing.assert_allclose(true.velocity(x, y)[0], 2.0 * known.velocity(x, y)[0], atol=1e-5)


def test_the_world_current_command_prints_the_field_at_a_place_and_time(tmp_path: Path) -> None:
    path = write(tmp_path / "tide.nc", hours=[0.0, 6.0], scale_in_time=[1.0, -1.0])
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        f'[map]\ncenter_lat_deg = -34.85\ncenter_lon_deg = 138.40\n\n[currents]\nnetcdf = "{path}"\n'
    )
    lat, lon = -34.86, 138.41

    def ask(*more: str) -> dict[str, float]:
        command = [
            "world",
            "current",
            "--scenario",
            str(scenario),
            "--lat",
            str(lat),
            "--lon",
            str(lon),
            *more,
        ]
        out = subprocess.run(
            [sys.executable, "-m", "auv_mission", *command, "--json"], capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr
        answer: dict[str, float] = json.loads(out.stdout)
        return answer

    first, turned = ask(), ask("--time-s", str(6 * 3600.0))
    assert set(first) == {"u_mps", "v_mps"}
    assert first["u_mps"] == pytest.approx(float(east(np.array(lat), np.array(lon))), abs=1e-5)
    assert turned["v_mps"] == pytest.approx(-first["v_mps"], abs=1e-5)
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "auv_mission",
            "world",
            "current",
            "--scenario",
            str(scenario),
            "--lat",
            "-36",
            "--lon",
            "138.4",
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert "--lat" in out.stderr
    assert "Traceback" not in out.stderr


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_jacobian_of_a_gridded_field_is_its_derivative(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x_m, y_m = np.cumsum(rng.uniform(200, 900, 6)), np.cumsum(rng.uniform(200, 900, 5))
    field = GriddedField(
        x_m, y_m, np.array([0.0, 600.0]), rng.normal(0, 0.5, (2, 5, 6)), rng.normal(0, 0.5, (2, 5, 6))
    )
    x = rng.uniform(x_m[0] + 5, x_m[-1] - 5, 50)
    y = rng.uniform(y_m[0] + 5, y_m[-1] - 5, 50)
    t = float(rng.uniform(0, 600))
    u, v, jac = field.velocity_and_jacobian(x, y, t)
    h = 1e-3
    for k, (dx, dy) in enumerate(((h, 0.0), (0.0, h))):
        up, vp = field.velocity(x + dx, y + dy, t)
        um, vm = field.velocity(x - dx, y - dy, t)
        slope_u, slope_v = (up - um) / (2 * h), (vp - vm) / (2 * h)
        smooth = np.abs(slope_u - jac[0, k]) < 1e-6  # a cell edge between the two: a kink, skipped
        assert smooth.mean() > 0.9
        np.testing.assert_allclose(jac[1, k][smooth], slope_v[smooth], atol=1e-6)
    np.testing.assert_allclose(np.stack([u, v]), np.stack(field.velocity(x, y, t)))


def test_a_gridded_field_travels_in_a_path_problem_and_comes_back_the_same() -> None:
    rng = np.random.default_rng(3)
    field = GriddedField(
        np.array([0.0, 500.0, 1000.0]),
        np.array([0.0, 800.0]),
        np.array([0.0, 3600.0]),
        rng.normal(0, 0.3, (2, 2, 3)),
        rng.normal(0, 0.3, (2, 2, 3)),
    )
    back = currents_from_dict(field.to_dict())
    assert isinstance(back, GriddedField)
    for name in ("x_m", "y_m", "times_s", "u_mps", "v_mps"):
        np.testing.assert_array_equal(getattr(back, name), getattr(field, name))
    with pytest.raises(InputError) as error:
        currents_from_dict({"grid": {**field.to_dict()["grid"], "u_mps": [[1.0]]}})  # type: ignore[dict-item]
    assert error.value.field == "currents.grid.u_mps"
