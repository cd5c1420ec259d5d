"""A mission in the formats operators' tools read (issue 16): GeoJSON, KML and a waypoint CSV.

Everything the system keeps in local metres (docs/contracts.md: ``x`` east, ``y`` north from the
box's south-west corner, ``z`` depth down) goes out in WGS84 latitude and longitude through the
box's :class:`~auv_mission.common.geo.LocalFrame`. What goes out (:class:`Layers`):

- the **waypoints** (start and goal marked) and the **tasks** (their edges, with priority, risk,
  duration and weight, and who did them);
- the **obstacles** (circles at their depth, with radius and when they appear);
- each **planned route** (waypoints in order, why and when it was planned, whether a later one
  replaced it) and each vehicle's **flown track** with the mission time of every point.

**GeoJSON** (RFC 7946): one ``FeatureCollection``; positions ``[longitude, latitude]`` (a track's
and a route's with a third value, the elevation: minus the depth, metres); polygons closed, the
outer ring counter-clockwise (the right-hand rule); every feature has a ``kind`` property.
**KML** 2.2: the same features as placemarks in folders (``altitudeMode`` absolute, negative below
the sea surface). **Waypoint CSV**: one row per waypoint of the route a vehicle flew, with its
latitude, longitude, depth and the mission time it got there (``eta_s``).

Sources: a recorded mission (MCAP), or on the command line a route problem (``world
route-problem``), a path problem, a path answer (``path --json``) or a route answer (``route
--json``, with its problem), placed by a scenario's map box.
"""

from __future__ import annotations

import csv
import io
import itertools
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.geo import LocalFrame
from auv_mission.common.route_problem import RouteProblem
from auv_mission.common.validation import InputError
from auv_mission.recording import Recording

DIGITS = 7
"""Decimal places of a degree kept (about 1 cm)."""
CIRCLE_POINTS = 48
"""Vertices of an obstacle's circle."""
KML_NS = "http://www.opengis.net/kml/2.2"


@dataclass(frozen=True)
class Route:
    """A planned route: its waypoints in order, why and when (s) it was planned, whether a later
    one replaced it."""

    vehicle: str
    nodes: list[int]
    reason: str = ""
    time_s: float | None = None
    discarded: bool = False


@dataclass(frozen=True)
class Track:
    """Where a vehicle was (``points_m (N, 3)``) at mission times ``times_s (N,)``."""

    vehicle: str
    times_s: NDArray[np.float64]
    points_m: NDArray[np.float64]


@dataclass
class Layers:
    """What an export holds, in local metres (module docstring)."""

    frame: LocalFrame
    problem: RouteProblem | None = None
    done_by: dict[tuple[int, int], str] = field(default_factory=dict)
    obstacles: list[tuple[NDArray[np.float64], float, float]] = field(default_factory=list)
    """``(centre (3,), radius_m, appear_time_s)``."""
    routes: list[Route] = field(default_factory=list)
    tracks: list[Track] = field(default_factory=list)
    paths: list[tuple[str, NDArray[np.float64], dict[str, Any]]] = field(default_factory=list)
    """Paths on their own (a path answer or problem): name, points ``(N, 3)``, properties."""
    arrivals: dict[str, list[tuple[int, float]]] = field(default_factory=dict)
    """Each vehicle's flown route: the waypoints it reached, in order, with the mission time."""

    # -- geometry in degrees ---------------------------------------------------------------
    def lonlat(self, points_m: Any, with_depth: bool = False) -> list[list[float]]:
        """``[lon, lat]`` (``with_depth``: ``[lon, lat, -depth]``) of local points ``(N, >=2)``."""
        p = np.asarray(points_m, dtype=float).reshape(-1, np.shape(points_m)[-1])
        lat, lon = self.frame.to_geographic(p[:, 0], p[:, 1])
        columns = [np.round(lon, DIGITS), np.round(lat, DIGITS)]
        if with_depth and p.shape[1] > 2:
            columns.append(np.round(-p[:, 2], 2))
        coords: list[list[float]] = np.column_stack(columns).tolist()
        return coords

    def circle(self, center_m: NDArray[np.float64], radius_m: float) -> list[list[float]]:
        """A closed counter-clockwise ring of :data:`CIRCLE_POINTS` vertices (right-hand rule)."""
        angle = np.linspace(0.0, 2.0 * np.pi, CIRCLE_POINTS + 1)  # counter-clockwise from east
        ring = np.column_stack(
            [center_m[0] + radius_m * np.cos(angle), center_m[1] + radius_m * np.sin(angle)]
        )
        coords = self.lonlat(ring)
        coords[-1] = coords[0]
        return coords


# -- sources ---------------------------------------------------------------------------------
def from_recording(recording: Recording) -> Layers:
    """A recorded mission's layers: the world it flew (from the world's replies), each vehicle's
    routes, flown track (its states) and arrivals (its edge events)."""
    from auv_mission.common.scenario_reader import scenario_from_toml
    from auv_mission.replay import fleet_summaries, last_message, recorded_vehicle, scene, vehicles

    names = vehicles(recording) or [recorded_vehicle(recording)]
    world = scene(recording, names[0])
    load = last_message(recording, f"auv/{names[0]}/world/load/request")
    scenario = scenario_from_toml(load.body["scenario_toml"], load.body.get("seed"))
    m = scenario.map
    layers = Layers(LocalFrame(m.center_lat_deg, m.center_lon_deg, m.width_m, m.height_m), world.graph)
    for center, radius, appear in zip(
        world.obstacle_centers_m, world.obstacle_radii_m, world.obstacle_appear_s, strict=True
    ):
        layers.obstacles.append((center, float(radius), float(appear)))
    summaries = fleet_summaries(recording)
    for name in names:
        summary = summaries.get(name, {})
        for r in summary.get("routes", []):
            if r.get("nodes"):
                layers.routes.append(
                    Route(
                        name, list(r["nodes"]), r.get("reason", ""), r.get("time_s"), bool(r.get("discarded"))
                    )
                )
        states = [s.message for s in recording.messages if s.key == f"auv/{name}/vehicle/state"]
        flown = [(s.time_s, s.body["position_m"]) for s in states if s is not None and s.time_s is not None]
        if flown:
            times = np.array([t for t, _ in flown], dtype=float)
            layers.tracks.append(
                Track(name, times, np.array([p for _, p in flown], dtype=float).reshape(-1, 3))
            )
        layers.arrivals[name] = _arrivals(recording, name, world.graph)
        for e in summary.get("edges", []):
            if e.get("task") and e.get("arrived", True):
                layers.done_by[(min(e["u"], e["v"]), max(e["u"], e["v"]))] = name
    return layers


def _arrivals(recording: Recording, name: str, problem: RouteProblem) -> list[tuple[int, float]]:
    """The waypoints ``name`` reached in order, with the mission time: its start, then the end
    of each edge it flew (its ``start`` and ``edge`` events)."""
    out: list[tuple[int, float]] = []
    for m in recording.messages:
        if m.key != f"auv/{name}/vehicle/events" or (e := m.message) is None:
            continue
        kind, detail = e.body["kind"], e.body["detail"]
        if kind == "start":
            out = [(int(detail.get("start", problem.start)), float(e.time_s or 0.0))]
        elif kind == "edge":
            out.append((int(detail["edge"][1]), float(e.time_s or 0.0)))
    return out


def from_route_problem(
    problem: RouteProblem, frame: LocalFrame, routes: list[list[int]] | None = None
) -> Layers:
    """A route problem's waypoints and tasks, with the routes of an answer if given."""
    layers = Layers(frame, problem)
    for k, nodes in enumerate(routes or []):
        if nodes:
            layers.routes.append(
                Route(f"route{k + 1}" if len(routes or []) > 1 else "route", list(nodes), "answer")
            )
    return layers


def from_path(points_m: Any, frame: LocalFrame, properties: dict[str, Any]) -> Layers:
    """A path (an answer's points, or a problem's start and goal) as one line."""
    points = np.asarray(points_m, dtype=float).reshape(-1, 3)
    return Layers(frame, paths=[("path", points, properties)])


# -- GeoJSON ---------------------------------------------------------------------------------
def _feature(geometry: dict[str, Any], properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _bbox(frame: LocalFrame) -> list[float]:
    west, east, south, north = frame.bounds_deg()
    return [round(west, DIGITS), round(south, DIGITS), round(east, DIGITS), round(north, DIGITS)]


def geojson(layers: Layers) -> dict[str, Any]:
    """The layers as an RFC 7946 ``FeatureCollection`` (module docstring)."""
    features: list[dict[str, Any]] = []
    west, east, south, north = layers.frame.bounds_deg()
    box = [[west, south], [east, south], [east, north], [west, north], [west, south]]  # counter-clockwise
    box_ring = [[round(x, DIGITS), round(y, DIGITS)] for x, y in box]
    features.append(_feature({"type": "Polygon", "coordinates": [box_ring]}, {"kind": "map-box"}))
    p = layers.problem
    if p is not None:
        features += _problem_features(layers, p)
    for center, radius, appear in layers.obstacles:
        features.append(
            _feature(
                {"type": "Polygon", "coordinates": [layers.circle(center, radius)]},
                {
                    "kind": "obstacle",
                    "radius_m": radius,
                    "depth_m": float(center[2]),
                    "appear_time_s": appear,
                },
            )
        )
    for r in layers.routes:
        if p is None:
            continue
        features.append(
            _feature(
                {"type": "LineString", "coordinates": layers.lonlat(p.nodes_m[r.nodes], with_depth=True)},
                {
                    "kind": "planned-route",
                    "vehicle": r.vehicle,
                    "nodes": r.nodes,
                    "reason": r.reason,
                    "time_s": r.time_s,
                    "discarded": r.discarded,
                },
            )
        )
    for t in layers.tracks:
        if len(t.times_s) < 2:
            continue
        features.append(
            _feature(
                {"type": "LineString", "coordinates": layers.lonlat(t.points_m, with_depth=True)},
                {
                    "kind": "flown-track",
                    "vehicle": t.vehicle,
                    "times_s": np.round(t.times_s, 3).tolist(),
                    "depth_m": np.round(t.points_m[:, 2], 2).tolist(),
                    "start_time_s": float(t.times_s[0]),
                    "end_time_s": float(t.times_s[-1]),
                },
            )
        )
    for name, points, properties in layers.paths:
        features.append(
            _feature(
                {"type": "LineString", "coordinates": layers.lonlat(points, with_depth=True)},
                {"kind": name, "depth_m": np.round(points[:, 2], 2).tolist(), **properties},
            )
        )
    return {"type": "FeatureCollection", "bbox": _bbox(layers.frame), "features": features}


def _problem_features(layers: Layers, p: RouteProblem) -> list[dict[str, Any]]:
    out = []
    starts = {p.start} | {v.start for v in p.vehicles}
    goals = {p.goal} | {v.goal for v in p.vehicles}
    for i, (point, coords) in enumerate(zip(p.nodes_m, layers.lonlat(p.nodes_m), strict=True)):
        role = "start" if i in starts else "goal" if i in goals else "waypoint"
        if i in starts and i in goals:
            role = "start-goal"
        out.append(
            _feature(
                {"type": "Point", "coordinates": coords},
                {"kind": "waypoint", "waypoint": i, "role": role, "depth_m": round(float(point[2]), 2)},
            )
        )
    for e in np.flatnonzero(p.has_task):
        u, v = int(p.edges[e, 0]), int(p.edges[e, 1])
        out.append(
            _feature(
                {"type": "LineString", "coordinates": layers.lonlat(p.nodes_m[[u, v]], with_depth=True)},
                {
                    "kind": "task",
                    "edge": [u, v],
                    "priority": float(p.priority[e]),
                    "risk_pct": float(p.risk_pct[e]),
                    "duration_s": float(p.duration_s[e]),
                    "weight": float(p.weights[e]),
                    "done_by": layers.done_by.get((min(u, v), max(u, v))),
                },
            )
        )
    return out


# -- KML -------------------------------------------------------------------------------------
def kml(layers: Layers) -> str:
    """The features of :func:`geojson` as a KML 2.2 document, one folder per kind."""
    ET.register_namespace("", KML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    document = ET.SubElement(root, f"{{{KML_NS}}}Document")
    ET.SubElement(document, f"{{{KML_NS}}}name").text = "auv-mission"
    folders: dict[str, ET.Element] = {}
    for feature in geojson(layers)["features"]:
        kind = feature["properties"]["kind"]
        if kind not in folders:
            folders[kind] = ET.SubElement(document, f"{{{KML_NS}}}Folder")
            ET.SubElement(folders[kind], f"{{{KML_NS}}}name").text = kind
        _placemark(folders[kind], feature)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def _coordinates(points: list[list[float]]) -> str:
    return " ".join(
        ",".join(f"{v:g}" if k == 2 else f"{v:.{DIGITS}f}" for k, v in enumerate(p)) for p in points
    )


def _placemark(folder: ET.Element, feature: dict[str, Any]) -> None:
    k = f"{{{KML_NS}}}"
    props, geometry = feature["properties"], feature["geometry"]
    mark = ET.SubElement(folder, f"{k}Placemark")
    label = next((props[key] for key in ("vehicle", "waypoint", "edge") if props.get(key) is not None), "")
    ET.SubElement(mark, f"{k}name").text = f"{props['kind']} {label}".strip()
    data = ET.SubElement(mark, f"{k}ExtendedData")
    for key, value in props.items():
        if isinstance(value, list) and len(value) > 20:
            continue  # per-point arrays (times, depths) stay in the GeoJSON
        item = ET.SubElement(data, f"{k}Data", name=key)
        ET.SubElement(item, f"{k}value").text = "" if value is None else str(value)
    kind = geometry["type"]
    if kind == "Point":
        shape = ET.SubElement(mark, f"{k}Point")
        ET.SubElement(shape, f"{k}coordinates").text = _coordinates([geometry["coordinates"]])
    elif kind == "LineString":
        shape = ET.SubElement(mark, f"{k}LineString")
        ET.SubElement(shape, f"{k}altitudeMode").text = "absolute"
        ET.SubElement(shape, f"{k}coordinates").text = _coordinates(geometry["coordinates"])
    else:
        shape = ET.SubElement(mark, f"{k}Polygon")
        ring = ET.SubElement(ET.SubElement(shape, f"{k}outerBoundaryIs"), f"{k}LinearRing")
        ET.SubElement(ring, f"{k}coordinates").text = _coordinates(geometry["coordinates"][0])


# -- waypoint CSV ----------------------------------------------------------------------------
WAYPOINT_COLUMNS = ("latitude", "longitude", "depth_m", "eta_s")


def waypoints_csv(layers: Layers, vehicle: str | None = None) -> str:
    """The route ``vehicle`` flew (default: the first), one row per waypoint reached:
    :data:`WAYPOINT_COLUMNS` (``eta_s``: the mission time it got there). A route answer (no
    flight): its waypoints, ``eta_s`` from the problem's edge times."""
    p = layers.problem
    if p is None:
        raise InputError("input", "a path", "has no waypoints: export a recording or a route problem")
    rows = _reached(layers, p, vehicle)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(WAYPOINT_COLUMNS)
    for node, eta in rows:
        lat, lon = layers.frame.to_geographic(p.nodes_m[node, 0], p.nodes_m[node, 1])
        writer.writerow(
            [
                f"{float(lat):.{DIGITS}f}",
                f"{float(lon):.{DIGITS}f}",
                f"{p.nodes_m[node, 2]:.2f}",
                f"{eta:.1f}",
            ]
        )
    return out.getvalue()


def _reached(layers: Layers, p: RouteProblem, vehicle: str | None) -> list[tuple[int, float]]:
    if layers.arrivals:
        names = list(layers.arrivals)
        name = vehicle or names[0]
        if name not in layers.arrivals:
            raise InputError("--vehicle", vehicle, f"is not a vehicle of the recording ({', '.join(names)})")
        return layers.arrivals[name]
    if not layers.routes:
        raise InputError("input", "a route problem", "has no route: give --route ROUTE.json (route --json)")
    nodes = layers.routes[0].nodes
    edge_of = {(min(a, b), max(a, b)): e for e, (a, b) in enumerate(p.edges.tolist())}
    times, back = p.times_s, p.times_back_s
    eta, out = 0.0, [(nodes[0], 0.0)]
    for a, b in itertools.pairwise(nodes):
        e = edge_of.get((min(a, b), max(a, b)))
        if e is None:
            raise InputError("route.nodes", [a, b], "is not an edge of the problem")
        eta += float((times if int(p.edges[e, 0]) == a else back)[e])
        out.append((b, eta))
    return out
