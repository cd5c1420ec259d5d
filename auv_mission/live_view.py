"""The live view (issue 16): ``serve foxglove --port P``, what ``up --foxglove`` and ``run
--foxglove`` start: the mission on the bus served over the Foxglove WebSocket protocol.

A bus client subscribes to ``auv/**`` as the recorder does and hands each message, decoded, to
the same conversion as ``export foxglove`` (:mod:`auv_mission.foxglove_export`: the same topics
and Foxglove schemas, in frame ``map``), whose channels log to a WebSocket server of the Foxglove
SDK (``foxglove.start_server``). Foxglove (the app, or any client of the protocol) connects to
``ws://HOST:PORT`` and sees the map, the currents, the graph, the obstacles, the routes, the
paths and the vehicle while it flies; one that joins mid-mission gets the latest map, currents,
graph, obstacles and route when it subscribes (:data:`LATCHED`). A message that does not
decode, or that the conversion cannot draw, is skipped (and counted); the view never stops the
mission.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

from auv_mission.common.bus import PREFIX, Bus, BusOptions
from auv_mission.common.messages import MessageError, decode
from auv_mission.foxglove_export import _Exporter, _sdk

DEFAULT_PORT = 8765
"""Foxglove's usual WebSocket port."""
LATCHED = ("/map", "/currents", "/graph", "/obstacles/true", "/route")
"""Topics sent once a mission (or seldom): a client that subscribes later gets the latest again."""


class LiveView:
    """The conversion of :mod:`auv_mission.foxglove_export` feeding a live server's context."""

    def __init__(self, context: Any) -> None:
        self.exporter = _Exporter(None, context)
        self.handlers = self.exporter.handlers()
        self.lock = threading.Lock()
        self.skipped = 0

    def on_subscribe(self, client: Any, channel: Any) -> None:
        """A client subscribed (the Foxglove SDK's ``ServerListener``; said in the log): a latched
        topic's latest message is logged again, so a client that joins mid-mission sees the map
        at once."""
        topic = str(channel.topic)
        print(f"foxglove: a client subscribed to {topic}", file=sys.stderr, flush=True)
        with self.lock:
            if topic in LATCHED and topic in self.exporter.last:
                message, ns = self.exporter.last[topic]
                self.exporter.channels[topic].log(message, log_time=ns)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        """Nothing to do (the ``ServerListener`` protocol)."""

    def feed(self, key: str, payload: bytes, log_time_ns: int) -> None:
        """One bus message: drawn if Foxglove shows its type, else skipped."""
        try:
            message = decode(payload)
        except MessageError:
            self.skipped += 1
            return
        handler = self.handlers.get(message.type)
        if handler is None:
            return
        with self.lock:
            try:
                handler(message.body, log_time_ns, key)
            except (KeyError, TypeError, ValueError):  # a body it cannot draw: the view goes on
                self.skipped += 1


def main(
    options: BusOptions, stop: threading.Event, host: str = "127.0.0.1", port: int = DEFAULT_PORT
) -> int:
    """Serve the live view on ``host:port`` until ``stop`` is set (module docstring)."""
    foxglove, _, _ = _sdk()
    context = foxglove.Context()
    view = LiveView(context)
    server = foxglove.start_server(
        name="auv-mission", host=host, port=port, context=context, server_listener=view
    )
    try:
        with Bus(options) as bus:
            feed = bus.subscribe(f"{PREFIX}/**", lambda key, payload: view.feed(key, payload, time.time_ns()))
            with feed, bus.announce("foxglove"):
                stop.wait()
    finally:
        server.stop()
    return 0
