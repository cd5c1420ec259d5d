"""Currents from an ocean model's NetCDF file (issue 16), read into a :class:`GriddedField`.

The file follows the CF conventions as ocean models write them (HYCOM, Copernicus Marine, ROMS
extracted to a regular grid): eastward and northward sea water velocity on a regular
latitude/longitude grid, optionally with depth and time. It is read with **xarray** on the
**netCDF4** backend (Unidata's reference library: NetCDF-3 and NetCDF-4/HDF5 files, CF decoding of
packed values and times through xarray); xarray's decoding does what a hand-written reader gets
wrong: ``scale_factor`` and ``add_offset`` unpack HYCOM's shorts, ``_FillValue`` and
``missing_value`` become no data, CF time units become datetimes.

- **Velocities** are found by ``standard_name`` (``eastward_sea_water_velocity``,
  ``northward_sea_water_velocity``, or the ``surface_``/``baroclinic_`` variants), else by the
  usual names (:data:`NAME_PAIRS`: HYCOM ``water_u``/``water_v``, Copernicus ``uo``/``vo``, ROMS
  ``u_eastward``/``v_northward``), or as the scenario names them. Their ``units`` must be metres
  per second (``m/s``, ``m s-1``, ...); none given is taken as m/s.
- **Coordinates**: latitude and longitude by ``standard_name``, ``units`` (``degrees_north``,
  ``degrees_east``) or name; 1-D, regular or not, either order; longitudes in 0-360 or
  -180-180. Depth (``positive`` down, or a name like ``depth``) is interpolated linearly to
  ``depth_m`` (held at the top and bottom layers). Time (CF-decoded) becomes mission time from
  ``start`` (default: the file's first time).
- The grid must cover the map box; it is cut to the box and one cell around it, and projected to
  the box's local metres (:class:`~auv_mission.common.geo.LocalFrame`: an equirectangular
  projection, so a regular grid stays regular). No data (land) is still water.

Everything that is wrong with a file is an :class:`InputError` naming the field (the scenario's
``currents.netcdf`` and the variable) and the value.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.currents import GriddedField
from auv_mission.common.geo import LocalFrame
from auv_mission.common.validation import InputError

STANDARD_NAMES = (
    ("eastward_sea_water_velocity", "northward_sea_water_velocity"),
    ("surface_eastward_sea_water_velocity", "surface_northward_sea_water_velocity"),
    ("baroclinic_eastward_sea_water_velocity", "baroclinic_northward_sea_water_velocity"),
)
"""CF standard names of the east and north velocity, in the order they are looked for."""
NAME_PAIRS = (
    ("water_u", "water_v"),  # HYCOM
    ("uo", "vo"),  # Copernicus Marine
    ("u_eastward", "v_northward"),  # ROMS (rotated to east/north)
    ("u", "v"),
)
"""Variable names of the east and north velocity when no standard name says."""
METRES_PER_SECOND = {"m/s", "m s-1", "m s^-1", "m s**-1", "m.s-1", "m sec-1", "meter/second", "meters/second"}
"""``units`` spellings of m/s (compared without case and surrounding blanks)."""
LAT_NAMES = ("lat", "latitude", "nav_lat", "y")
LON_NAMES = ("lon", "longitude", "nav_lon", "x")
DEPTH_NAMES = ("depth", "z", "lev", "level", "deptht", "s_rho")
TIME_NAMES = ("time", "t", "ocean_time", "time_counter")


@dataclass(frozen=True)
class OceanFile:
    """What the scenario says of a file: where, the velocity names (``""``: found), the depth to
    read at, and the time of mission time 0 (``""``: the file's first time; ISO 8601, UTC)."""

    path: str
    u_name: str = ""
    v_name: str = ""
    depth_m: float = 0.0
    start: str = ""
    field_name: str = "currents.netcdf"


def read_currents(source: OceanFile, frame: LocalFrame) -> GriddedField:
    """The current of ``source`` over ``frame``'s box (module docstring)."""
    import xarray as xr

    path = Path(source.path)
    if not path.is_file():
        raise InputError(source.field_name, source.path, "no such file")
    try:
        dataset = xr.open_dataset(path, engine="netcdf4", mask_and_scale=True, decode_times=True)
    except (OSError, ValueError) as exc:
        raise InputError(source.field_name, source.path, f"cannot be read as NetCDF ({exc})") from None
    with dataset:
        u_name, v_name = _velocity_names(dataset, source)
        u, v = dataset[u_name], dataset[v_name]
        for name, var in ((u_name, u), (v_name, v)):
            _check_units(source, name, var)
        if u.dims != v.dims:
            raise InputError(
                f"{source.field_name}:{v_name}", v.dims, f"must have the dimensions of {u_name} {u.dims}"
            )
        dims = _dims(dataset, source, u_name, u)
        return _gridded(source, frame, dataset, u, v, dims)


def _velocity_names(dataset: Any, source: OceanFile) -> tuple[str, str]:
    """The east and north velocity variables (module docstring)."""
    names = list(dataset.data_vars)
    if source.u_name or source.v_name:
        for given in (source.u_name, source.v_name):
            if given not in dataset.variables:
                raise InputError(
                    source.field_name, given, f"has no such variable (it has {', '.join(names)})"
                )
        return source.u_name, source.v_name
    by_standard = {str(dataset[n].attrs.get("standard_name", "")): n for n in names}
    for east, north in STANDARD_NAMES:
        if east in by_standard and north in by_standard:
            return by_standard[east], by_standard[north]
    for east, north in NAME_PAIRS:
        if east in names and north in names:
            return east, north
    raise InputError(
        source.field_name,
        source.path,
        "holds no sea water velocity: no variables with standard_name eastward_sea_water_velocity"
        f" and northward_sea_water_velocity, nor named water_u/water_v, uo/vo or u_eastward/v_northward"
        f" (it has {', '.join(names) or 'none'}); name them with currents.netcdf_u and netcdf_v",
    )


def _check_units(source: OceanFile, name: str, var: Any) -> None:
    units = var.attrs.get("units", var.encoding.get("units"))
    if units is None:
        return
    if str(units).strip().lower() not in METRES_PER_SECOND:
        raise InputError(f"{source.field_name}:{name}.units", units, "must be metres per second (m/s, m s-1)")


@dataclass(frozen=True)
class _Dims:
    lat: str
    lon: str
    depth: str | None
    time: str | None


def _find(dataset: Any, dims: tuple[str, ...], names: tuple[str, ...], test: Any) -> str | None:
    for dim in dims:
        coord = dataset[dim] if dim in dataset.variables else None
        if coord is not None and test(coord.attrs):
            return dim
    for dim in dims:
        if dim.lower() in names:
            return dim
    return None


def _dims(dataset: Any, source: OceanFile, name: str, var: Any) -> _Dims:
    """Which of the velocity's dimensions is latitude, longitude, depth and time."""
    dims = tuple(str(d) for d in var.dims)

    def units(*wanted: str) -> Any:
        return lambda a: (
            str(a.get("units", "")).lower() in wanted or str(a.get("standard_name", "")) in wanted
        )

    lat = _find(dataset, dims, LAT_NAMES, units("degrees_north", "degree_north", "degrees_n", "latitude"))
    lon = _find(dataset, dims, LON_NAMES, units("degrees_east", "degree_east", "degrees_e", "longitude"))
    depth = _find(
        dataset,
        dims,
        DEPTH_NAMES,
        lambda a: str(a.get("positive", "")).lower() == "down" or str(a.get("standard_name", "")) == "depth",
    )
    time = _find(
        dataset,
        dims,
        TIME_NAMES,
        lambda a: str(a.get("standard_name", "")) == "time" or str(a.get("axis", "")).upper() == "T",
    )
    if lat is None or lon is None:
        raise InputError(
            f"{source.field_name}:{name}",
            list(dims),
            "needs latitude and longitude dimensions (a regular grid: 1-D lat and lon coordinates)",
        )
    other = set(dims) - {lat, lon, depth, time}
    if other:
        raise InputError(
            f"{source.field_name}:{name}",
            list(dims),
            f"has dimensions that are not lat, lon, depth or time: {sorted(other)}",
        )
    return _Dims(lat, lon, depth, time)


def _axis(dataset: Any, source: OceanFile, dim: str) -> NDArray[np.float64]:
    if dim not in dataset.variables:
        raise InputError(source.field_name, dim, "the dimension has no coordinate values")
    values = np.asarray(dataset[dim].values, dtype=float).reshape(-1)
    if not np.all(np.isfinite(values)):
        raise InputError(f"{source.field_name}:{dim}", values[:6].tolist(), "must be finite")
    return values


def _gridded(source: OceanFile, frame: LocalFrame, dataset: Any, u: Any, v: Any, dims: _Dims) -> GriddedField:
    """The velocities cut to the box, at the depth, as mission time, in local metres."""
    order = [d for d in (dims.time, dims.depth, dims.lat, dims.lon) if d is not None]
    uu = np.asarray(u.transpose(*order).values, dtype=float)
    vv = np.asarray(v.transpose(*order).values, dtype=float)
    if dims.time is None:
        uu, vv = uu[np.newaxis], vv[np.newaxis]
    times_s = _times(dataset, source, dims.time)
    if dims.depth is not None:
        depths = _axis(dataset, source, dims.depth)
        uu, vv = _at_depth(uu, depths, source.depth_m), _at_depth(vv, depths, source.depth_m)
    lat, lon = _axis(dataset, source, dims.lat), _axis(dataset, source, dims.lon)
    west, east, south, north, shift = _covered(source.field_name, dims, lat, lon, frame)
    ilat, ilon = np.argsort(lat), np.argsort(lon)
    lat, lon = lat[ilat], lon[ilon]
    uu, vv = uu[:, ilat][:, :, ilon], vv[:, ilat][:, :, ilon]
    rows = _span(lat, south, north)
    cols = _span(lon, west, east)
    lat, lon = lat[rows], lon[cols]
    uu, vv = uu[:, rows][:, :, cols], vv[:, rows][:, :, cols]
    x_m, _ = frame.to_local(np.full_like(lon, frame.center_lat_deg), lon - shift)
    _, y_m = frame.to_local(lat, np.full_like(lat, frame.center_lon_deg))
    try:
        return GriddedField(x_m, y_m, times_s, uu, vv)
    except ValueError as exc:
        raise InputError(source.field_name, source.path, str(exc)) from None


def _covered(
    field_name: str, dims: _Dims, lat: NDArray[np.float64], lon: NDArray[np.float64], frame: LocalFrame
) -> tuple[float, float, float, float, float]:
    """The map box ``(west, east, south, north)`` in the file's longitudes, and the shift
    (360 for a 0-360 file and a box west of Greenwich, else 0); an error naming the coordinate
    when the grid does not cover it."""
    west, east, south, north = frame.bounds_deg()
    shift = 360.0 if lon.max() > 180.0 and west < 0.0 else 0.0
    west, east = west + shift, east + shift
    for name, axis, low, high in ((dims.lat, lat, south, north), (dims.lon, lon, west, east)):
        if axis.min() > low or axis.max() < high:
            raise InputError(
                f"{field_name}:{name}",
                [round(float(axis.min()), 4), round(float(axis.max()), 4)],
                f"does not cover the map box ({round(low, 4)} to {round(high, 4)})",
            )
    return west, east, south, north, shift


def _span(axis: NDArray[np.float64], low: float, high: float) -> NDArray[np.intp]:
    """The indices of the ascending ``axis`` from the last point at or below ``low`` to the
    first at or above ``high`` (the box and one cell around it)."""
    first = max(int(np.searchsorted(axis, low, side="right")) - 1, 0)
    last = min(int(np.searchsorted(axis, high, side="left")), len(axis) - 1)
    return np.arange(first, last + 1)


def _at_depth(
    values: NDArray[np.float64], depths: NDArray[np.float64], depth_m: float
) -> NDArray[np.float64]:
    """``(time, depth, lat, lon)`` values linearly at ``depth_m`` (held at the top and bottom
    layers; a layer without data there is taken from the nearest layer that has it)."""
    order = np.argsort(depths)
    depths, values = depths[order], values[:, order]
    if len(depths) == 1:
        return values[:, 0]
    k = int(np.clip(np.searchsorted(depths, depth_m, side="right") - 1, 0, len(depths) - 2))
    w = float(np.clip((depth_m - depths[k]) / (depths[k + 1] - depths[k]), 0.0, 1.0))
    upper, lower = values[:, k], values[:, k + 1]
    upper = np.where(np.isnan(upper), lower, upper)
    lower = np.where(np.isnan(lower), upper, lower)
    return np.asarray(upper + w * (lower - upper))


def _times(dataset: Any, source: OceanFile, dim: str | None) -> NDArray[np.float64]:
    """Mission time (s) of each of the file's times: from ``source.start``, else its first."""
    if dim is None:
        return np.zeros(1)
    raw = dataset[dim].values
    if np.issubdtype(raw.dtype, np.datetime64):
        stamps = raw.astype("datetime64[ns]").astype(np.int64) / 1e9
    elif np.issubdtype(raw.dtype, np.number):
        stamps = np.asarray(raw, dtype=float)  # undecoded: seconds, as given
    else:
        raise InputError(f"{source.field_name}:{dim}", str(raw[:3]), "times must be CF times or numbers")
    if source.start:
        try:
            start = np.datetime64(source.start.rstrip("Z"), "ns").astype(np.int64) / 1e9
        except ValueError:
            raise InputError("currents.netcdf_start_time", source.start, "must be an ISO 8601 time") from None
        if not np.issubdtype(raw.dtype, np.datetime64):
            raise InputError("currents.netcdf_start_time", source.start, "the file's times are not CF times")
        offset = float(start)
    else:
        offset = float(stamps.min())
    times = np.asarray(stamps - offset, dtype=float)
    if np.any(np.diff(times) <= 0.0):
        raise InputError(f"{source.field_name}:{dim}", times[:6].tolist(), "times must be strictly ascending")
    return times


SEABED_STANDARD_NAMES = {
    "sea_floor_depth_below_geoid": 1.0,
    "sea_floor_depth_below_sea_surface": 1.0,
    "sea_floor_depth_below_mean_sea_level": 1.0,
    "height_above_mean_sea_level": -1.0,
    "height_above_reference_ellipsoid": -1.0,
    "altitude": -1.0,
}
"""CF standard names of a seabed grid and their sign (1: depth, positive down; -1: elevation)."""
SEABED_NAMES = {
    "elevation": -1.0,
    "z": -1.0,
    "height": -1.0,
    "topo": -1.0,
    "band1": -1.0,
    "depth": 1.0,
    "bathymetry": 1.0,
    "h": 1.0,
    "deptho": 1.0,
}
"""Variable names of a seabed grid (GEBCO ``elevation``, ETOPO ``z``, ROMS ``h``, Copernicus
``deptho``) and their sign, when no standard name says; ``positive = "down"`` or ``"up"`` wins."""


def read_seabed(
    path: str, variable: str, frame: LocalFrame, cell_m: float, shape: tuple[int, int]
) -> NDArray[np.float64]:
    """The seabed's depth (m, positive down; ``NaN``: no data) at the centres of the map's cells
    (``shape`` rows x columns, ``cell_m`` wide, row 0 at the south) from a NetCDF grid on
    latitude and longitude: GEBCO-style elevation (negative below the sea) or depth positive down
    (module :data:`SEABED_NAMES`), interpolated bilinearly."""
    import xarray as xr
    from scipy.interpolate import RegularGridInterpolator

    field_name = "map.bathymetry"
    if not Path(path).is_file():
        raise InputError(field_name, path, "no such file")
    try:
        dataset = xr.open_dataset(path, engine="netcdf4", mask_and_scale=True)
    except (OSError, ValueError) as exc:
        raise InputError(field_name, path, f"cannot be read as NetCDF ({exc})") from None
    source = OceanFile(path, field_name=field_name)
    with dataset:
        name, sign = _seabed_variable(dataset, variable, path)
        var = dataset[name]
        dims = _dims(dataset, source, name, var)
        if dims.depth is not None or dims.time is not None:
            raise InputError(
                f"{field_name}:{name}", list(var.dims), "must be a 2-D grid of latitude and longitude"
            )
        units = str(var.attrs.get("units", "m")).strip().lower()
        if units not in {"m", "meter", "meters", "metre", "metres"}:
            raise InputError(f"{field_name}:{name}.units", units, "must be metres")
        values = sign * np.asarray(var.transpose(dims.lat, dims.lon).values, dtype=float)
        lat, lon = _axis(dataset, source, dims.lat), _axis(dataset, source, dims.lon)
    shift = _covered(field_name, dims, lat, lon, frame)[4]
    ilat, ilon = np.argsort(lat), np.argsort(lon)
    interpolate = RegularGridInterpolator((lat[ilat], lon[ilon]), values[ilat][:, ilon], bounds_error=False)
    rows, cols = shape
    x, y = np.meshgrid((np.arange(cols) + 0.5) * cell_m, (np.arange(rows) + 0.5) * cell_m)
    cell_lat, cell_lon = frame.to_geographic(x, y)
    at = np.column_stack([cell_lat.ravel(), cell_lon.ravel() + shift])
    return np.asarray(interpolate(at).reshape(rows, cols))


def _seabed_variable(dataset: Any, variable: str, path: str) -> tuple[str, float]:
    """The seabed variable and its sign (1: depth, -1: elevation)."""
    names = list(dataset.data_vars)
    if variable:
        if variable not in dataset.variables:
            raise InputError(
                "map.bathymetry_variable", variable, f"is not a variable of the file ({', '.join(names)})"
            )
        chosen = [variable]
    else:
        chosen = [n for n in names if str(dataset[n].attrs.get("standard_name", "")) in SEABED_STANDARD_NAMES]
        chosen += [n for n in names if n.lower() in SEABED_NAMES]
    if not chosen:
        raise InputError(
            "map.bathymetry",
            path,
            "holds no seabed grid: no variable named elevation, z, depth, h or deptho, nor a sea"
            f" floor standard name (it has {', '.join(names) or 'none'}); name it with"
            " map.bathymetry_variable",
        )
    name = chosen[0]
    attrs = dataset[name].attrs
    positive = str(attrs.get("positive", "")).lower()
    if positive in ("down", "up"):
        return name, 1.0 if positive == "down" else -1.0
    standard = str(attrs.get("standard_name", ""))
    return name, SEABED_STANDARD_NAMES.get(standard, SEABED_NAMES.get(name.lower(), -1.0))
