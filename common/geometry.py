"""Plane geometry shared by the services: filling polygons on a grid.

The world rasterises the coastline with it, and the path planner the ``land`` polygons of a path
problem, so both see the same cells.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def land_mask(
    polygons_m: list[NDArray[np.float64]], x_m: NDArray[np.float64], y_m: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """Whether each grid point ``(y_m[r], x_m[c])`` lies inside any of the polygons.

    An even-odd scanline fill, vectorised over every (edge, row) crossing: each edge toggles, on
    every row whose centre it spans (half-open in y, so a vertex counts once), the cells right of
    where it crosses; the running parity along the row is "inside". Same answer as a
    point-in-polygon test of every cell centre (tests check it against matplotlib's), at a cost
    that grows with the crossings rather than cells x vertices. ``x_m``, ``y_m`` ascending.
    """
    rows, cols = len(y_m), len(x_m)
    land = np.zeros((rows, cols), dtype=bool)
    for ring in polygons_m:
        toggles = np.zeros((rows, cols + 1), dtype=np.int32)
        a = ring
        b = np.roll(ring, -1, axis=0)
        low = np.minimum(a[:, 1], b[:, 1])
        high = np.maximum(a[:, 1], b[:, 1])
        first = np.searchsorted(y_m, low, side="left")
        count = np.searchsorted(y_m, high, side="left") - first
        edge = np.repeat(np.arange(len(ring)), count)
        if edge.size == 0:
            continue
        offsets = np.cumsum(count) - count
        row = first[edge] + (np.arange(edge.size) - offsets[edge])
        y = y_m[row]
        xa, ya, xb, yb = a[edge, 0], a[edge, 1], b[edge, 0], b[edge, 1]
        x_cross = xa + (y - ya) * (xb - xa) / (yb - ya)
        np.add.at(toggles, (row, np.searchsorted(x_m, x_cross, side="right")), 1)
        land ^= (np.cumsum(toggles[:, :cols], axis=1) & 1).astype(bool)
    return land
