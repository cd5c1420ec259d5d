"""The map raster of section 2: water 1, land 0, a coastal band of uncertain cells in [0, 0.3].

The paper clusters its map of Gulf St Vincent into water (1) and coastal/uncertain areas (a value
between 0 and 0.3). Here the clusters come from the real shoreline:

- **land (0):** cell centres inside a GSHHG land polygon (level 1). Lakes and ponds lie inside
  land polygons, so they count as land too: the vehicle cannot reach them.
- **coastal band (0, 0.3]:** sea cells whose centre lies within ``coast_band_m`` of the shore
  (the nearest land cell's edge, from a Euclidean distance transform of the raster). The value
  grows linearly with that distance, ``0.3 * d / coast_band_m``: a cell right at the shore is
  almost land, one at the band's outer edge is the most trustworthy of the uncertain cells.
- **water (1):** every other sea cell.

Waypoints go only on *navigable* cells: water cells (value 1) of the largest 4-connected water
region, so every waypoint can be reached from every other without crossing land or the band.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from auv_mission.common.geo import LocalFrame
from auv_mission.common.geometry import land_mask

COAST_BAND_MAX_VALUE = 0.3
"""The largest value of an uncertain coastal cell (section 2)."""


@dataclass(frozen=True, eq=False)
class SeaMap:
    """A raster over ``frame``: ``values[row, col]``, row 0 at the south, col 0 at the west.

    Cell ``(row, col)`` covers ``x in [col*cell_m, (col+1)*cell_m)``, the same in ``y``.
    """

    frame: LocalFrame
    cell_m: float
    coast_band_m: float
    values: NDArray[np.float32]
    navigable: NDArray[np.bool_]
    seabed_m: NDArray[np.float32] | None = None
    """The seabed's depth at each cell's centre (m, positive down), with ``map.bathymetry``."""

    @property
    def shape(self) -> tuple[int, int]:
        rows, cols = self.values.shape
        return int(rows), int(cols)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the raster, for plotting."""
        rows, cols = self.shape
        return 0.0, cols * self.cell_m, 0.0, rows * self.cell_m

    def cell_of(
        self, x_m: ArrayLike, y_m: ArrayLike
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """``(row, col, inside)`` of each point; ``row``/``col`` are clipped where outside."""
        x = np.asarray(x_m, dtype=float)
        y = np.asarray(y_m, dtype=float)
        rows, cols = self.shape
        col = np.floor(x / self.cell_m).astype(np.intp)
        row = np.floor(y / self.cell_m).astype(np.intp)
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
        return np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1), inside

    def value_at(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float32]:
        """The map value at each point (0 outside the raster: out of bounds is not water)."""
        row, col, inside = self.cell_of(x_m, y_m)
        return np.where(inside, self.values[row, col], np.float32(0.0))

    def is_navigable(self, x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.bool_]:
        """Whether each point is on a navigable water cell."""
        row, col, inside = self.cell_of(x_m, y_m)
        return inside & self.navigable[row, col]

    def counts(self) -> dict[str, int]:
        """How many cells are land, coastal band, water, and navigable."""
        return {
            "land": int(np.count_nonzero(self.values == 0.0)),
            "coast_band": int(np.count_nonzero((self.values > 0.0) & (self.values < 1.0))),
            "water": int(np.count_nonzero(self.values == 1.0)),
            "navigable": int(np.count_nonzero(self.navigable)),
        }


def rasterise(
    frame: LocalFrame,
    land_polygons_m: list[NDArray[np.float64]],
    cell_m: float = 50.0,
    coast_band_m: float = 150.0,
) -> SeaMap:
    """The :class:`SeaMap` of ``frame`` from land polygons in local metres (module docstring)."""
    cols = int(np.ceil(frame.width_m / cell_m - 1e-9))
    rows = int(np.ceil(frame.height_m / cell_m - 1e-9))
    x_c = (np.arange(cols, dtype=np.float64) + 0.5) * cell_m
    y_c = (np.arange(rows, dtype=np.float64) + 0.5) * cell_m
    land = land_mask(land_polygons_m, x_c, y_c)
    values = np.ones((rows, cols), dtype=np.float32)
    values[land] = 0.0
    if land.any() and coast_band_m > 0.0:
        to_shore_m = ndimage.distance_transform_edt(~land) * cell_m - cell_m / 2.0
        band = ~land & (to_shore_m < coast_band_m)
        values[band] = COAST_BAND_MAX_VALUE * np.clip(to_shore_m[band] / coast_band_m, 0.0, 1.0)
    return SeaMap(
        frame=frame,
        cell_m=cell_m,
        coast_band_m=coast_band_m,
        values=values,
        navigable=largest_region(values == 1.0),
    )


def with_seabed(seamap: SeaMap, depth_m: NDArray[np.float64], clearance_m: float) -> SeaMap:
    """``seamap`` over a seabed (issue 16): cells where the seabed is shallower than
    ``clearance_m`` (or not known) are land; the navigable water is the largest region left."""
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.shape != seamap.shape:
        raise ValueError(f"seabed raster {depth.shape} is not the map's {seamap.shape}")
    shallow = ~(depth >= clearance_m)
    values = seamap.values.copy()
    values[shallow] = 0.0
    return SeaMap(
        seamap.frame,
        seamap.cell_m,
        seamap.coast_band_m,
        values,
        largest_region(values == 1.0),
        np.where(shallow, np.float32(0.0), depth),
    )


def largest_region(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The largest 4-connected region of ``mask`` (all False if ``mask`` is empty)."""
    labels, count = ndimage.label(mask)
    if count == 0:
        return np.zeros_like(mask)
    sizes = np.bincount(labels.ravel())[1:]
    return np.asarray(labels == (int(np.argmax(sizes)) + 1), dtype=bool)
