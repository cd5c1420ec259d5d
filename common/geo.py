"""Local east/north metres and geographic coordinates.

The operating field is a box of a few kilometres, so the system works in a local tangent-plane
frame: ``x`` east and ``y`` north in metres from the box's south-west corner, ``z`` depth in
metres, positive down (docs/contracts.md). The conversion is an equirectangular projection about the
box centre with the WGS84 radii of curvature at the centre latitude: over a 10 km box it keeps
distances to within about 2 parts in 10^5 (well under a metre), far below the 50 m map cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

WGS84_A_M = 6_378_137.0
"""WGS84 semi-major axis, metres."""
WGS84_E2 = 6.694_379_990_14e-3
"""WGS84 first eccentricity squared."""


def radii_of_curvature_m(lat_deg: float) -> tuple[float, float]:
    """Meridional (north-south) and prime-vertical (east-west) radii of curvature, metres."""
    s2 = np.sin(np.radians(lat_deg)) ** 2
    w = np.sqrt(1.0 - WGS84_E2 * s2)
    meridional = WGS84_A_M * (1.0 - WGS84_E2) / w**3
    prime_vertical = WGS84_A_M / w
    return float(meridional), float(prime_vertical)


@dataclass(frozen=True)
class LocalFrame:
    """A box of ``width_m`` x ``height_m`` centred on (``center_lat_deg``, ``center_lon_deg``).

    Local coordinates have their origin at the box's south-west corner.
    """

    center_lat_deg: float
    center_lon_deg: float
    width_m: float
    height_m: float

    @property
    def _metres_per_deg(self) -> tuple[float, float]:
        """(metres per degree of latitude, metres per degree of longitude) at the centre."""
        meridional, prime_vertical = radii_of_curvature_m(self.center_lat_deg)
        per_lat = np.radians(1.0) * meridional
        per_lon = np.radians(1.0) * prime_vertical * np.cos(np.radians(self.center_lat_deg))
        return float(per_lat), float(per_lon)

    def to_local(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Latitude/longitude in degrees to local ``(x_m, y_m)``."""
        per_lat, per_lon = self._metres_per_deg
        x_m = (np.asarray(lon_deg, dtype=float) - self.center_lon_deg) * per_lon + self.width_m / 2
        y_m = (np.asarray(lat_deg, dtype=float) - self.center_lat_deg) * per_lat + self.height_m / 2
        return x_m, y_m

    def to_geographic(
        self, x_m: ArrayLike, y_m: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Local ``(x_m, y_m)`` to ``(lat_deg, lon_deg)``."""
        per_lat, per_lon = self._metres_per_deg
        lat = self.center_lat_deg + (np.asarray(y_m, dtype=float) - self.height_m / 2) / per_lat
        lon = self.center_lon_deg + (np.asarray(x_m, dtype=float) - self.width_m / 2) / per_lon
        return lat, lon

    def bounds_deg(self, margin_m: float = 0.0) -> tuple[float, float, float, float]:
        """``(west, east, south, north)`` in degrees of the box grown by ``margin_m``."""
        lat, lon = self.to_geographic(
            [-margin_m, self.width_m + margin_m], [-margin_m, self.height_m + margin_m]
        )
        return float(lon[0]), float(lon[1]), float(lat[0]), float(lat[1])
