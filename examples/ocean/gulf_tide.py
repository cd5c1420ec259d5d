"""Write a HYCOM-style NetCDF file of a tidal current over Gulf St Vincent (docs/ocean-data.md).

    .venv/bin/python examples/ocean/gulf_tide.py [OUT.nc]

A stand-in for a forecast downloaded from an ocean model, laid out as HYCOM's files are
(``water_u``/``water_v`` as packed shorts of 1 mm/s, ``_FillValue`` -30000, depth layers, hourly
times, CF attributes), so that a mission can fly through a current that turns: the gulf's
semidiurnal (M2, 12.42 h) tidal stream along its axis (towards 20 degrees, flooding north), 0.45
m/s at its strongest, weaker towards the eastern shore and with depth. Mission time 0 is the file's
first time, an hour and a half before slack water, so the stream turns in the first two hours.
"""

from __future__ import annotations

import sys
from pathlib import Path

import netCDF4
import numpy as np

M2_S = 12.42 * 3600.0
AXIS_DEG = 20.0  # the stream runs along the gulf, towards 20 degrees (north-north-east) on the flood
PEAK_MPS = 0.45


def write(path: Path) -> Path:
    lat = np.arange(-35.00, -34.70, 1.0 / 25.0)  # 1/25 degree, about HYCOM's 1/12 degree refined
    lon = np.arange(138.30, 138.68, 1.0 / 25.0)
    depth = np.array([0.0, 10.0, 20.0, 30.0])
    hours = np.arange(0.0, 6.01, 1.0)
    phase = np.cos(2.0 * np.pi * (hours * 3600.0 / M2_S) + np.pi / 2.0 - 2.0 * np.pi * 1.5 * 3600.0 / M2_S)
    _, glon = np.meshgrid(lat, lon, indexing="ij")
    shore = np.clip((138.62 - glon) / 0.25, 0.3, 1.0)  # weaker towards the eastern shore
    speed = (
        PEAK_MPS * phase[:, None, None, None] * (1.0 - depth / 60.0)[None, :, None, None] * shore[None, None]
    )
    axis = np.radians(AXIS_DEG)
    with netCDF4.Dataset(path, "w") as ds:
        ds.Conventions, ds.title = "CF-1.6", "Gulf St Vincent M2 tidal stream (synthetic, HYCOM layout)"
        for name, values, attrs in (
            (
                "time",
                hours,
                {"units": "hours since 2026-06-01 00:00:00", "standard_name": "time", "calendar": "standard"},
            ),
            ("depth", depth, {"units": "m", "positive": "down", "standard_name": "depth"}),
            ("lat", lat, {"units": "degrees_north", "standard_name": "latitude"}),
            ("lon", lon, {"units": "degrees_east", "standard_name": "longitude"}),
        ):
            ds.createDimension(name, len(values))
            var = ds.createVariable(name, "f8", (name,))
            var.setncatts(attrs)
            var[:] = values
        for name, part, standard in (
            ("water_u", np.sin(axis), "eastward_sea_water_velocity"),
            ("water_v", np.cos(axis), "northward_sea_water_velocity"),
        ):
            var = ds.createVariable(name, "i2", ("time", "depth", "lat", "lon"), fill_value=np.int16(-30000))
            var.setncatts(
                {"units": "m/s", "standard_name": standard, "scale_factor": 0.001, "add_offset": 0.0}
            )
            var[:] = speed * part
    return path


if __name__ == "__main__":
    out = write(Path(sys.argv[1] if len(sys.argv) > 1 else "scenarios/data/gulf-tide.nc"))
    print(f"wrote {out}")
