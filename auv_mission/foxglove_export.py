"""``auv-mission export foxglove IN.mcap OUT.mcap``: a recorded mission in Foxglove's own schemas.

Foxglove does not decode msgpack, so the mission is written again with the Foxglove SDK
(``foxglove-sdk``: its message types and channels, protobuf-encoded, schema names
``foxglove.Grid``, ``foxglove.SceneUpdate``, ``foxglove.PoseInFrame``), at the recorded log
times, in one frame ``map`` (local metres, x east, y north, z up: depth is drawn below 0):

| topic | schema | from |
| --- | --- | --- |
| ``/map`` | ``foxglove.Grid`` | the world's map raster (0 land, 1 water, between: coast) |
| ``/currents`` | ``foxglove.SceneUpdate`` | arrows of the current estimate the vehicle used |
| ``/graph`` | ``foxglove.SceneUpdate`` | the waypoint graph, task edges in orange |
| ``/obstacles/true`` | ``foxglove.SceneUpdate`` | the true obstacles (the simulator's) |
| ``/obstacles/known`` | ``foxglove.SceneUpdate`` | each sonar contact, as the vehicle saw it |
| ``/route`` | ``foxglove.SceneUpdate`` | the route in force (each new one replaces it) |
| ``/paths`` | ``foxglove.SceneUpdate`` | every planned path |
| ``/vehicle/pose`` | ``foxglove.PoseInFrame`` | the vehicle, heading along its track |
| ``/vehicle/track`` | ``foxglove.SceneUpdate`` | the flown track so far |
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from auv_mission.common.messages import Body
from auv_mission.common.path_problem import currents_from_dict
from auv_mission.recording import Recording

FRAME = "map"
TOPICS = {
    "/map": "foxglove.Grid",
    "/currents": "foxglove.SceneUpdate",
    "/graph": "foxglove.SceneUpdate",
    "/obstacles/true": "foxglove.SceneUpdate",
    "/obstacles/known": "foxglove.SceneUpdate",
    "/route": "foxglove.SceneUpdate",
    "/paths": "foxglove.SceneUpdate",
    "/vehicle/pose": "foxglove.PoseInFrame",
    "/vehicle/track": "foxglove.SceneUpdate",
}


def _sdk() -> tuple[Any, Any, Any]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import foxglove
        import foxglove.channels as channels
        import foxglove.messages as messages
    return foxglove, channels, messages


class _Exporter:
    """One pass over a recording, one method per message type that Foxglove gets to see."""

    def __init__(self, out: Path | None = None, context: Any = None) -> None:
        """Write to the MCAP file ``out``, or (``None``) log to ``context``'s sinks (a live
        server's: :mod:`auv_mission.live_view`)."""
        foxglove, ch, self.m = _sdk()
        self.context = context if context is not None else foxglove.Context()
        self.writer = (
            None if out is None else foxglove.open_mcap(out, allow_overwrite=True, context=self.context)
        )
        self.channels = {
            topic: getattr(ch, schema.split(".")[1] + "Channel")(topic, context=self.context)
            for topic, schema in TOPICS.items()
        }
        self.counts = dict.fromkeys(TOPICS, 0)
        self.last: dict[str, tuple[Any, int]] = {}
        """The latest message of each topic and its log time (the live view sends it again)."""
        self.nodes: np.ndarray | None = None
        self.track: list[list[float]] = []
        self.paths = 0
        self.size_m = (10_000.0, 10_000.0)  # until the map says

    # -- building blocks -----------------------------------------------------------------
    def color(self, r: float, g: float, b: float, a: float = 1.0) -> Any:
        return self.m.Color(r=r, g=g, b=b, a=a)

    def point(self, p: Any) -> Any:
        return self.m.Point3(x=float(p[0]), y=float(p[1]), z=-float(p[2]) if len(p) > 2 else 0.0)

    def pose(self, p: Any, yaw_rad: float = 0.0) -> Any:
        m, half = self.m, 0.5 * yaw_rad
        return m.Pose(
            position=m.Vector3(x=float(p[0]), y=float(p[1]), z=-float(p[2]) if len(p) > 2 else 0.0),
            orientation=m.Quaternion(x=0.0, y=0.0, z=float(np.sin(half)), w=float(np.cos(half))),
        )

    def stamp(self, ns: int) -> Any:
        return self.m.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

    def line(self, points: Any, rgba: Any, thickness: float, kind: str = "LineStrip") -> Any:
        return self.m.LinePrimitive(
            type=getattr(self.m.LinePrimitiveLineType, kind),
            thickness=thickness,
            scale_invariant=True,
            points=[self.point(p) for p in points],
            color=rgba,
        )

    def sphere(self, center: Any, radius_m: float, rgba: Any) -> Any:
        size = self.m.Vector3(x=2 * radius_m, y=2 * radius_m, z=2 * radius_m)
        return self.m.SpherePrimitive(pose=self.pose(center), size=size, color=rgba)

    def scene(self, entity_id: str, ns: int, **primitives: Any) -> Any:
        entity = self.m.SceneEntity(timestamp=self.stamp(ns), frame_id=FRAME, id=entity_id, **primitives)
        return self.m.SceneUpdate(entities=[entity])

    def log(self, topic: str, message: Any, ns: int) -> None:
        self.channels[topic].log(message, log_time=ns)
        self.counts[topic] += 1
        self.last[topic] = (message, ns)

    # -- one method per message type -----------------------------------------------------
    def world_map(self, body: Body, ns: int, key: str) -> None:
        m = self.m
        values = np.ascontiguousarray(np.asarray(body["values"], dtype=np.float32))
        cell = float(body["cell_m"])
        field = m.PackedElementField(name="value", offset=0, type=m.PackedElementFieldNumericType.Float32)
        grid = m.Grid(
            timestamp=self.stamp(ns),
            frame_id=FRAME,
            pose=self.pose((0.0, 0.0, 0.0)),
            column_count=int(values.shape[1]),
            cell_size=m.Vector2(x=cell, y=cell),
            row_stride=int(values.shape[1]) * 4,
            cell_stride=4,
            fields=[field],
            data=values.tobytes(),
        )
        self.log("/map", grid, ns)
        self.size_m = (float(body["width_m"]), float(body["height_m"]))

    def world_currents(self, body: Body, ns: int, key: str) -> None:
        field = currents_from_dict(body["currents"])
        gx, gy = np.meshgrid(np.linspace(0.0, self.size_m[0], 25), np.linspace(0.0, self.size_m[1], 25))
        u, v = field.velocity(gx, gy)
        arrows = [
            self.m.ArrowPrimitive(
                pose=self.pose((x, y, 0.0), float(np.arctan2(b, a))),
                shaft_length=float(200.0 * np.hypot(a, b)),
                shaft_diameter=12.0,
                head_length=40.0,
                head_diameter=30.0,
                color=self.color(0.2, 0.45, 0.8, 0.8),
            )
            for x, y, a, b in zip(gx.ravel(), gy.ravel(), u.ravel(), v.ravel(), strict=True)
        ]
        self.log("/currents", self.scene("currents", ns, arrows=arrows), ns)

    def world_graph(self, body: Body, ns: int, key: str) -> None:
        problem = body["problem"]
        nodes = self.nodes = np.asarray(problem["nodes"], dtype=float)
        ends = [(e["task"] is not None, nodes[e["u"]], nodes[e["v"]]) for e in problem["edges"]]
        plain = [p for task, a, b in ends if not task for p in (a, b)]
        tasks = [p for task, a, b in ends if task for p in (a, b)]
        lines = [self.line(plain, self.color(0.5, 0.5, 0.5, 0.6), 1.5, "LineList")]
        if tasks:
            lines.append(self.line(tasks, self.color(1.0, 0.55, 0.0), 3.0, "LineList"))
        spheres = [self.sphere(p, 30.0, self.color(0, 0, 0, 0.8)) for p in nodes]
        self.log("/graph", self.scene("graph", ns, lines=lines, spheres=spheres), ns)

    def world_truth(self, body: Body, ns: int, key: str) -> None:
        centers = np.asarray(body["obstacle_centers_m"], dtype=float).reshape(-1, 3)
        radii = np.asarray(body["obstacle_radii_m"], dtype=float)
        red = self.color(0.8, 0.2, 0.2, 0.35)
        spheres = [self.sphere(c, float(r), red) for c, r in zip(centers, radii, strict=True)]
        self.log("/obstacles/true", self.scene("true", ns, spheres=spheres), ns)

    def sonar_contacts(self, body: Body, ns: int, key: str) -> None:
        if not key.endswith("/reply"):  # the same contacts are also published on world/contacts
            return
        centers = np.asarray(body["centers_m"], dtype=float).reshape(-1, 3)
        yellow = self.color(1.0, 0.85, 0.1, 0.5)
        for i, c, r in zip(body["ids"], centers, body["radii_m"], strict=True):
            self.log(
                "/obstacles/known",
                self.scene(f"obstacle-{int(i)}", ns, spheres=[self.sphere(c, float(r), yellow)]),
                ns,
            )

    def route_reply(self, body: Body, ns: int, key: str) -> None:
        route = [int(n) for n in body["nodes"]]
        if route and self.nodes is not None:
            lines = [self.line(self.nodes[route], self.color(0.0, 0.8, 0.9), 4.0)]
            self.log("/route", self.scene("route", ns, lines=lines), ns)

    def path_reply(self, body: Body, ns: int, key: str) -> None:
        lines = [self.line(np.asarray(body["points"], dtype=float), self.color(0.55, 0.2, 0.8), 2.0)]
        self.log("/paths", self.scene(f"path-{self.paths}", ns, lines=lines), ns)
        self.paths += 1

    def vehicle_state(self, body: Body, ns: int, key: str) -> None:
        here = [float(x) for x in body["position_m"]]
        last = self.track[-1] if self.track else None
        yaw = float(np.arctan2(here[1] - last[1], here[0] - last[0])) if last else 0.0
        self.track.append(here)
        pose = self.m.PoseInFrame(timestamp=self.stamp(ns), frame_id=FRAME, pose=self.pose(here, yaw))
        self.log("/vehicle/pose", pose, ns)
        if len(self.track) % 10 == 1:
            lines = [self.line(self.track, self.color(0.05, 0.15, 0.5), 3.0)]
            self.log("/vehicle/track", self.scene("track", ns, lines=lines), ns)

    def handlers(self) -> dict[str, Any]:
        """The method for each message type Foxglove gets to see (by ``TYPE``)."""
        return {
            "world.map": self.world_map,
            "world.currents": self.world_currents,
            "world.graph": self.world_graph,
            "world.truth": self.world_truth,
            "sonar.contacts": self.sonar_contacts,
            "route.reply": self.route_reply,
            "path.reply": self.path_reply,
            "vehicle.state": self.vehicle_state,
        }


def export(recording: Recording, out: Path) -> dict[str, int]:
    """Write ``out`` (module docstring); returns how many messages went to each topic."""
    exporter = _Exporter(out)
    handlers = exporter.handlers()
    try:
        for rec in sorted(recording.messages, key=lambda r: r.log_time_ns):
            handler = handlers.get(rec.type)
            message = rec.message if handler is not None else None
            if handler is not None and message is not None:
                handler(message.body, rec.log_time_ns, rec.key)
    finally:
        if exporter.writer is not None:
            exporter.writer.close()
    return exporter.counts
