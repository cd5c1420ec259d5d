"""The world service on the bus: one :class:`World` per vehicle, built on request.

``auv/<vehicle>/world/load`` builds the world of a scenario (TOML text) for that vehicle; the other
topics answer from it: the map, the current estimate (never the truth), the route problem of the
whole mission, the truth (for the vehicle simulator only) and sonar pings. A ping's contacts are
also published on ``auv/<vehicle>/world/contacts``. The noise of a ping is drawn from a stream of
the scenario seed and the ping's time, so the same ping gives the same contacts in any order.
"""

from __future__ import annotations

import threading
import zlib
from collections.abc import Callable
from typing import Any

import numpy as np

from auv_mission.common.bus import QUERIES, Bus, BusOptions, Handler, Handlers, key
from auv_mission.common.messages import (
    Message,
    SonarContacts,
    SonarPing,
    WorldCurrents,
    WorldGraph,
    WorldLoad,
    WorldLoaded,
    WorldMap,
    WorldTruth,
)
from auv_mission.common.scenario_reader import scenario_from_toml
from auv_mission.common.validation import InputError, check_number
from auv_mission.services.world.model import World, build_world
from auv_mission.services.world.obstacles import sonar_contacts

SERVICE = "world"
SONAR_STREAM = zlib.crc32(b"sonar")

Publish = Callable[[str, Message], None]


class WorldService:
    """The worlds of the vehicles, by name, and the handlers that answer from them."""

    def __init__(self, publish: Publish | None = None) -> None:
        self._publish = publish
        self._worlds: dict[str, World] = {}
        self._lock = threading.Lock()

    def load(self, request: Message, key_expr: str) -> Message:
        """world.load -> world.loaded: build the scenario's world and keep it for the vehicle."""
        vehicle = vehicle_of(key_expr)
        body = request.of(WorldLoad)
        scenario = scenario_from_toml(body.scenario_toml, body.seed)
        world = build_world(scenario)
        self.put(vehicle, world)
        return request.answer(
            WorldLoaded(scenario=scenario.name, seed=scenario.seed, summary=_plain(world.summary()))
        )

    def map(self, request: Message, key_expr: str) -> Message:
        """empty -> world.map: the land polygons (local metres) and the raster."""
        world = self.world(key_expr)
        land = [
            np.asarray(ring, dtype=np.float64)
            for level, ring in world.coastline.to_local(world.frame)
            if level == 1
        ]
        return request.answer(
            WorldMap(
                width_m=float(world.frame.width_m),
                height_m=float(world.frame.height_m),
                cell_m=float(world.seamap.cell_m),
                land=land,
                values=np.asarray(world.seamap.values, dtype=np.float32),
                navigable=np.asarray(world.seamap.navigable, dtype=bool),
                seabed_m=world.seamap.seabed_m,
            )
        )

    def currents(self, request: Message, key_expr: str) -> Message:
        """empty -> world.currents: the vehicle's ESTIMATE of the current."""
        world = self.world(key_expr)
        return request.answer(WorldCurrents(currents=world.currents_known.to_dict()))

    def graph(self, request: Message, key_expr: str) -> Message:
        """empty -> world.graph: the route problem of the whole mission and its task edges."""
        world = self.world(key_expr)
        return request.answer(
            WorldGraph(
                problem=world.route_problem().to_dict(),
                task_edges=[[int(u), int(v)] for u, v in world.task_edges()],
            )
        )

    def truth(self, request: Message, key_expr: str) -> Message:
        """empty -> world.truth: the true current, navigable raster and obstacles (simulator only)."""
        world = self.world(key_expr)
        obstacles = world.obstacles
        return request.answer(
            WorldTruth(
                currents=world.currents.to_dict(),
                navigable=np.asarray(world.seamap.navigable, dtype=bool),
                cell_m=float(world.seamap.cell_m),
                obstacle_centers_m=np.asarray(obstacles.centers_m, dtype=np.float64).reshape(-1, 3),
                obstacle_radii_m=np.asarray(obstacles.radii_m, dtype=np.float64),
                obstacle_appear_s=np.asarray(obstacles.appear_time_s, dtype=np.float64),
                seabed_m=world.seamap.seabed_m,
            )
        )

    def sonar(self, request: Message, key_expr: str) -> Message:
        """sonar.ping -> sonar.contacts at the ping's ``time_s``; also published on world/contacts."""
        vehicle = vehicle_of(key_expr)
        world = self.world(key_expr)
        position = np.array(request.of(SonarPing).position_m)
        if request.time_s is None:
            raise InputError("time_s", None, "a sonar ping needs the mission time it fires at")
        time_s = check_number("time_s", request.time_s, ge=0.0)
        scenario = world.scenario
        rng = np.random.default_rng(
            np.random.SeedSequence(scenario.seed, spawn_key=(SONAR_STREAM, round(time_s * 1000)))
        )
        contacts = sonar_contacts(world.obstacles, position, time_s, scenario.sonar, rng)
        reply = request.answer(
            SonarContacts(
                ids=np.asarray(contacts.ids, dtype=np.int64),
                centers_m=np.asarray(contacts.centers_m, dtype=np.float64).reshape(-1, 3),
                radii_m=np.asarray(contacts.radii_m, dtype=np.float64),
            )
        )
        if self._publish is not None:
            self._publish(key(vehicle, SERVICE, "contacts"), reply)
        return reply

    def put(self, vehicle: str, world: World) -> None:
        """Keep ``world`` as the world of ``vehicle`` (what ``load`` does once it is built)."""
        with self._lock:
            self._worlds[vehicle] = world

    def world(self, key_expr: str) -> World:
        """The world loaded for the vehicle of ``key_expr``, else an error naming the vehicle."""
        vehicle = vehicle_of(key_expr)
        with self._lock:
            world = self._worlds.get(vehicle)
        if world is None:
            raise InputError("vehicle", vehicle, f"no world loaded: query auv/{vehicle}/world/load first")
        return world


def vehicle_of(key_expr: str) -> str:
    """The vehicle of a concrete key ``auv/<vehicle>/world/<topic>`` (its second chunk)."""
    chunks = key_expr.split("/")
    if len(chunks) != 4 or chunks[2] != SERVICE or not chunks[1]:
        raise InputError("key", key_expr, f"must be auv/<vehicle>/{SERVICE}/<topic>")
    if "*" in chunks[1] or "$" in chunks[1]:
        raise InputError("vehicle", chunks[1], "must be one vehicle's name, not a wildcard")
    return chunks[1]


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars, arrays and tuples turned into plain Python (msgpack-able)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def handlers(service: WorldService | None = None) -> Handlers:
    """Each topic's handler and the request types it accepts (from :data:`auv_mission.common.bus.QUERIES`)."""
    s = service if service is not None else WorldService()
    table: dict[str, Handler] = {
        "load": s.load,
        "map": s.map,
        "currents": s.currents,
        "graph": s.graph,
        "truth": s.truth,
        "sonar": s.sonar,
    }
    return {topic: (handler, (QUERIES[(SERVICE, topic)][0],)) for topic, handler in table.items()}


def main(options: BusOptions, stop: threading.Event) -> int:
    """The service's life (docs/architecture.md): configure, declare, serve until ``stop``, drain,
    undeclare, close."""
    with Bus(options) as bus:
        service = WorldService(publish=bus.publish)  # configure: no world until a vehicle loads one
        with bus.declared(SERVICE, handlers(service), exclusive=True):  # declare every topic, then announce
            stop.wait()  # active
    return 0  # token and queryables undeclared, answers under way drained, session closed
