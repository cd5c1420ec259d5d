"""Operator formats out (issue 16): a recorded mission (and a route problem or path answer on the
command line) as GeoJSON that keeps RFC 7946 (positions longitude first, closed rings turning
counter-clockwise) inside the map's box, the same as KML, and the flown route as a waypoint CSV."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from auv_mission import geo_export
from auv_mission.recording import read_recording
from auv_mission.replay import mission_summary

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "small-7.mcap"


def positions(geometry: dict[str, Any]) -> list[list[float]]:
    kind, coords = geometry["type"], geometry["coordinates"]
    if kind == "Point":
        return [coords]
    if kind == "LineString":
        return list(coords)
    return [p for ring in coords for p in ring]


def signed_area(ring: list[list[float]]) -> float:
    """The shoelace sum: positive for a counter-clockwise ring (in longitude, latitude)."""
    x, y = np.array(ring)[:, 0], np.array(ring)[:, 1]
    return float(0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def check_rfc7946(document: dict[str, Any]) -> None:
    """What RFC 7946 asks of what we write: the types, [lon, lat(, elevation)] positions,
    LineStrings of two or more positions, closed linear rings of four or more, outer rings
    counter-clockwise (section 3.1.6), a bbox [west, south, east, north] holding every position."""
    assert document["type"] == "FeatureCollection"
    west, south, east, north = document["bbox"]
    for feature in document["features"]:
        assert feature["type"] == "Feature"
        assert isinstance(feature["properties"], dict)
        geometry = feature["geometry"]
        assert geometry["type"] in {"Point", "LineString", "Polygon"}
        for p in positions(geometry):
            assert len(p) in (2, 3)
            lon, lat = p[0], p[1]
            assert west - 1e-7 <= lon <= east + 1e-7, (feature["properties"]["kind"], p)
            assert south - 1e-7 <= lat <= north + 1e-7, (feature["properties"]["kind"], p)
        if geometry["type"] == "LineString":
            assert len(geometry["coordinates"]) >= 2
        if geometry["type"] == "Polygon":
            outer = geometry["coordinates"][0]
            assert len(outer) >= 4
            assert outer[0] == outer[-1]
            assert signed_area(outer) > 0.0  # the right-hand rule


@pytest.fixture(scope="module")
def layers() -> geo_export.Layers:
    return geo_export.from_recording(read_recording(GOLDEN))


def test_a_recording_exports_as_rfc7946_geojson_inside_the_map_box(layers: geo_export.Layers) -> None:
    document = geo_export.geojson(layers)
    check_rfc7946(document)
    west, east, south, north = layers.frame.bounds_deg()
    assert document["bbox"] == pytest.approx([west, south, east, north], abs=1e-6)
    assert 138.0 < west < east < 139.0
    assert -35.0 < south < north < -34.0
    kinds = [f["properties"]["kind"] for f in document["features"]]
    for kind in ("map-box", "waypoint", "task", "obstacle", "planned-route", "flown-track"):
        assert kind in kinds
    track = next(f for f in document["features"] if f["properties"]["kind"] == "flown-track")
    times = track["properties"]["times_s"]
    assert len(times) == len(track["geometry"]["coordinates"])
    assert times == sorted(times)
    assert all(p[2] <= 0.0 for p in track["geometry"]["coordinates"])  # elevation: below the surface
    task = next(f for f in document["features"] if f["properties"]["kind"] == "task")
    assert {"priority", "risk_pct", "duration_s", "weight", "edge"} <= set(task["properties"])
    obstacle = next(f for f in document["features"] if f["properties"]["kind"] == "obstacle")
    assert {"radius_m", "depth_m", "appear_time_s"} <= set(obstacle["properties"])


def test_the_track_lies_where_the_vehicle_was(layers: geo_export.Layers) -> None:
    """A state's position (local metres) and the track's point (degrees) are the same place."""
    track = layers.tracks[0]
    lat, lon = layers.frame.to_geographic(track.points_m[:, 0], track.points_m[:, 1])
    document = geo_export.geojson(layers)
    line = next(f for f in document["features"] if f["properties"]["kind"] == "flown-track")
    coords = np.array(line["geometry"]["coordinates"])
    np.testing.assert_allclose(coords[:, 0], lon, atol=1e-7)
    np.testing.assert_allclose(coords[:, 1], lat, atol=1e-7)
    x, y = layers.frame.to_local(coords[:, 1], coords[:, 0])
    np.testing.assert_allclose(np.column_stack([x, y]), track.points_m[:, :2], atol=0.02)  # 7 digits: ~1 cm


def test_kml_holds_the_same_features(layers: geo_export.Layers) -> None:
    text = geo_export.kml(layers)
    root = ET.fromstring(text.encode())
    ns = {"k": geo_export.KML_NS}
    marks = root.findall(".//k:Placemark", ns)
    assert len(marks) == len(geo_export.geojson(layers)["features"])
    for coordinates in root.findall(".//k:coordinates", ns):
        for triple in coordinates.text.split():  # type: ignore[union-attr]
            lon, lat = map(float, triple.split(",")[:2])
            assert 138.0 < lon < 139.0
            assert -35.0 < lat < -34.0


def test_the_waypoint_csv_is_the_route_flown_with_its_times(layers: geo_export.Layers) -> None:
    rows = list(csv.DictReader(io.StringIO(geo_export.waypoints_csv(layers))))
    summary = mission_summary(read_recording(GOLDEN))
    assert list(rows[0]) == ["latitude", "longitude", "depth_m", "eta_s"]
    flown = [e for e in summary["edges"] if e.get("arrived", True)]
    assert len(rows) == len(flown) + 1  # the start, then the end of each edge flown
    etas = [float(r["eta_s"]) for r in rows]
    assert etas == sorted(etas)
    assert etas[-1] == pytest.approx(summary["end_time_s"], abs=1.0)
    problem = layers.problem
    assert problem is not None
    last = problem.nodes_m[flown[-1]["v"]]
    lat, lon = layers.frame.to_geographic(last[0], last[1])
    assert float(rows[-1]["latitude"]) == pytest.approx(float(lat), abs=1e-6)
    assert float(rows[-1]["longitude"]) == pytest.approx(float(lon), abs=1e-6)
    assert float(rows[-1]["depth_m"]) == pytest.approx(float(last[2]), abs=0.01)


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "auv_mission", *args], capture_output=True, text=True)


def test_the_export_commands_on_a_recording_and_on_a_route_problem(tmp_path: Path) -> None:
    out = run("export", "geojson", str(GOLDEN), str(tmp_path / "m.geojson"))
    assert out.returncode == 0, out.stderr
    check_rfc7946(json.loads((tmp_path / "m.geojson").read_text()))
    assert run("export", "kml", str(GOLDEN), str(tmp_path / "m.kml")).returncode == 0
    assert run("export", "waypoints", str(GOLDEN), str(tmp_path / "m.csv")).returncode == 0
    problem = tmp_path / "problem.json"
    assert run("world", "route-problem", "--out", str(problem)).returncode == 0
    route = run("route", str(problem), "--json")
    (tmp_path / "route.json").write_text(route.stdout)
    out = run(
        "export",
        "geojson",
        str(problem),
        str(tmp_path / "p.geojson"),
        "--route",
        str(tmp_path / "route.json"),
    )
    assert out.returncode == 0, out.stderr
    document = json.loads((tmp_path / "p.geojson").read_text())
    check_rfc7946(document)
    assert any(f["properties"]["kind"] == "planned-route" for f in document["features"])
    csv_out = run(
        "export", "waypoints", str(problem), str(tmp_path / "p.csv"), "--route", str(tmp_path / "route.json")
    )
    assert csv_out.returncode == 0, csv_out.stderr
    rows = list(csv.DictReader(io.StringIO((tmp_path / "p.csv").read_text())))
    assert len(rows) == len(json.loads(route.stdout)["nodes"])


def test_bad_inputs_are_clear_errors(tmp_path: Path) -> None:
    (tmp_path / "odd.json").write_text('{"hello": 1}')
    out = run("export", "geojson", str(tmp_path / "odd.json"), str(tmp_path / "o.geojson"))
    assert out.returncode == 2
    assert "IN" in out.stderr
    assert "Traceback" not in out.stderr
    out = run("export", "waypoints", str(GOLDEN), str(tmp_path / "w.csv"), "--vehicle", "auv9")
    assert out.returncode == 2
    assert "--vehicle" in out.stderr
