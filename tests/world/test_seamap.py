"""The real map: GSHHG shoreline, raster values, coastal band, navigable water."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from auv_mission.common.geo import LocalFrame
from auv_mission.common.validation import InputError
from auv_mission.services.world import coastline
from auv_mission.services.world.seamap import COAST_BAND_MAX_VALUE, SeaMap, rasterise

FRAME = LocalFrame(-34.85, 138.49, 10_000.0, 10_000.0)


@pytest.fixture(scope="module")
def shore() -> coastline.Coastline:
    return coastline.load()


@pytest.fixture(scope="module")
def seamap(shore: coastline.Coastline) -> SeaMap:
    land = [ring for level, ring in shore.to_local(FRAME) if level == 1]
    return rasterise(FRAME, land, cell_m=50.0, coast_band_m=150.0)


@pytest.mark.parametrize(
    ("place", "lat", "lon"),
    [
        ("Adelaide city centre (Victoria Square)", -34.9285, 138.6007),
        ("Woodville", -34.880, 138.530),
        ("Port Adelaide", -34.846, 138.505),
    ],
)
def test_known_land(shore: coastline.Coastline, place: str, lat: float, lon: float) -> None:
    assert shore.is_land(np.array([lat]), np.array([lon]))[0], place


@pytest.mark.parametrize(
    ("place", "lat", "lon"),
    [
        ("Gulf St Vincent, 4 km off Semaphore", -34.850, 138.450),
        ("off the end of Semaphore jetty", -34.838, 138.470),
        ("mid-gulf", -34.950, 138.200),
    ],
)
def test_known_water(shore: coastline.Coastline, place: str, lat: float, lon: float) -> None:
    assert not shore.is_land(np.array([lat]), np.array([lon]))[0], place


def test_raster_matches_the_known_points(seamap: SeaMap) -> None:
    x, y = FRAME.to_local([-34.880, -34.846, -34.850, -34.838], [138.530, 138.505, 138.450, 138.470])
    np.testing.assert_array_equal(seamap.value_at(x, y), [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(seamap.is_navigable(x, y), [False, False, True, True])


def test_raster_shape_values_and_band(seamap: SeaMap) -> None:
    assert seamap.shape == (200, 200)
    values = seamap.values
    land = values == 0.0
    band = (values > 0.0) & (values < 1.0)
    assert land.any()
    assert band.any()
    assert (values == 1.0).any()
    assert values[band].max() <= COAST_BAND_MAX_VALUE
    # Every band cell lies within the band width of land; every water cell beyond it.
    to_land_m = ndimage.distance_transform_edt(~land) * 50.0 - 25.0
    assert to_land_m[band].max() < 150.0
    assert to_land_m[values == 1.0].min() >= 150.0
    # Value rises with the distance to the shore.
    assert np.corrcoef(to_land_m[band], values[band])[0, 1] > 0.99


def test_navigable_water_is_one_connected_region_of_water(seamap: SeaMap) -> None:
    assert np.all(seamap.values[seamap.navigable] == 1.0)
    _, regions = ndimage.label(seamap.navigable)
    assert regions == 1
    assert seamap.counts()["navigable"] > 10_000  # the gulf half of the box


def test_outside_the_raster_is_not_water(seamap: SeaMap) -> None:
    assert seamap.value_at([-1.0, 10_001.0], [500.0, 500.0]).tolist() == [0.0, 0.0]
    assert not seamap.is_navigable([-1.0], [500.0])[0]


def test_synthetic_square_island() -> None:
    frame = LocalFrame(0.0, 0.0, 1000.0, 1000.0)
    island = np.array([[400.0, 400.0], [600.0, 400.0], [600.0, 600.0], [400.0, 600.0]])
    m = rasterise(frame, [island], cell_m=10.0, coast_band_m=30.0)
    assert m.value_at(500.0, 500.0) == 0.0
    assert 0.0 < m.value_at(615.0, 500.0) <= 0.3  # 15 m off the shore: in the band
    assert m.value_at(645.0, 500.0) == 1.0
    # A cell size that does not divide the box still covers it.
    assert rasterise(frame, [island], cell_m=300.0, coast_band_m=0.0).shape == (4, 4)


def _write_gshhg(folder: Path, polygons: list[tuple[int, np.ndarray]]) -> None:
    """A tiny data set in the gshhs_f.dat / gshhsmeta_f.dat layout."""
    offset = 0
    meta: list[str] = []
    with open(folder / "gshhs_f.dat", "wb") as data:
        for level, ring in polygons:
            raw = ring.astype("<f4").tobytes()
            data.write(raw)
            south, north = ring[:, 1].min(), ring[:, 1].max()
            meta.append(f"{level} 1.0 {len(ring)} {south:.5f} {north:.5f} {offset} {len(raw)} {len(meta)}")
            offset += len(raw)
    (folder / "gshhsmeta_f.dat").write_text("\n".join(meta) + "\n")


def test_extract_clips_polygons_to_the_region(tmp_path: Path) -> None:
    big = np.array([[10.0, 10.0], [12.0, 10.0], [12.0, 12.0], [10.0, 12.0]])
    far = np.array([[50.0, 50.0], [51.0, 50.0], [51.0, 51.0]])
    lake = np.array([[10.6, 10.6], [10.8, 10.6], [10.8, 10.8], [10.6, 10.8]])
    _write_gshhg(tmp_path, [(1, big), (1, far), (2, lake)])
    extract = coastline.extract((11.0, 13.0, 11.0, 13.0), tmp_path)
    assert extract.polygon_count == 1
    assert extract.levels.tolist() == [1]
    ring = extract.polygons()[0]
    assert ring[:, 0].min() == pytest.approx(11.0)
    assert ring[:, 1].max() == pytest.approx(12.0)
    assert extract.is_land(np.array([11.5, 12.5]), np.array([11.5, 11.5])).tolist() == [True, False]
    saved = tmp_path / "extract.npz"
    extract.save(saved)
    again = coastline.load(saved)
    np.testing.assert_allclose(again.lonlat, extract.lonlat, atol=1e-5)
    assert again.region == (11.0, 13.0, 11.0, 13.0)


def test_extract_errors(tmp_path: Path) -> None:
    _write_gshhg(tmp_path, [(1, np.array([[10.0, 10.0], [12.0, 10.0], [12.0, 12.0]]))])
    with pytest.raises(coastline.CoastlineDataError, match="no GSHHG polygon"):
        coastline.extract((40.0, 41.0, 40.0, 41.0), tmp_path)
    with pytest.raises(InputError, match="west < east"):  # bad input (exit 2), not bad data
        coastline.extract((41.0, 40.0, 40.0, 41.0), tmp_path)
    with pytest.raises(coastline.CoastlineDataError, match="cannot read"):
        coastline.load(tmp_path / "missing.npz")


def test_builtin_extract_covers_the_default_box(shore: coastline.Coastline) -> None:
    assert shore.covers(FRAME)
    assert not shore.covers(LocalFrame(-33.0, 138.49, 10_000.0, 10_000.0))


def test_scanline_fill_matches_matplotlib_point_in_polygon(shore: coastline.Coastline) -> None:
    from matplotlib.path import Path as MplPath

    from auv_mission.common.geometry import land_mask

    rings = [ring for level, ring in shore.to_local(FRAME) if level == 1]
    x = (np.arange(137, dtype=np.float64) + 0.5) * 73.0  # a cell size that lines up with nothing
    y = (np.arange(151, dtype=np.float64) + 0.5) * 66.0
    gx, gy = np.meshgrid(x, y)
    points = np.column_stack([gx.ravel(), gy.ravel()])
    expected = np.zeros(len(points), dtype=bool)
    for ring in rings:
        expected |= MplPath(ring).contains_points(points)
    np.testing.assert_array_equal(land_mask(rings, x, y), expected.reshape(gy.shape))
